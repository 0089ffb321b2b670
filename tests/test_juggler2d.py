"""The two DOF juggler and the kangaroo (B. Brogliato and A. Zavala-Rio, "On the control of
complementary-slackness juggling mechanical systems", IEEE Transactions on Automatic Control 45(2),
235-246, 2000, eqs. 5-10, 32-36, 40) against cosim.analysis: restitution matrix, partial impact
Poincare map, Lemma 3, vertex impacts."""
import numpy as np
import pytest

from cosim import analysis
from cosim.master import simulate_plant

G, M1, I2 = 9.81, 0.1, 1.0


@pytest.fixture
def juggler(open_fmu):
    return open_fmu("Juggler2D")


def test_restitution_matrix_at_the_origin_is_diag_1_minus_e_1():
    for e in (0.0, 0.4, 1.0):
        E = analysis.juggler2d_restitution(0.0, 0.0, 0.0, M1, I2, e)
        np.testing.assert_allclose(E, np.diag([1.0, -e, 1.0]), atol=1e-15)


def test_at_the_pivot_the_bars_rotation_does_not_reach_the_ball(juggler):
    for theta in (0.0, 0.3, -0.2):
        E = analysis.juggler2d_restitution(0.0, 0.0, theta, M1, I2, 0.7)
        np.testing.assert_allclose(E[:2, 2], 0.0, atol=1e-15)
    posts, t1, theta_hit = [], np.sqrt(2 / G), 0.15
    for omega0 in (0.0, 0.5, -1.3):        # the ball falls on the pivot of a bar spinning at omega0,
        juggler.initialize(parameters={    # started so that it is at theta_hit when the ball arrives
            "x0": 0.0, "y0": 1.0, "omega0": omega0, "theta0": theta_hit - omega0 * t1, "e": 0.7})
        r = simulate_plant(juggler, 0.5, 0.05)
        i = np.searchsorted(r.time, r.impact_times()[0])
        posts.append((r["vx"][i], r["vy"][i]))
    np.testing.assert_allclose(posts, [posts[0]] * 3, atol=1e-12)
    # the ball alone bounces off the tilted bar: v+ = v- - (1 + e) (v-.n) n
    n = np.array([-np.sin(theta_hit), np.cos(theta_hit)])
    v_pre = np.array([0.0, -G * t1])
    np.testing.assert_allclose(posts[0], v_pre - 1.7 * (v_pre @ n) * n, atol=1e-12)


def test_one_flight_and_one_impact_of_map_34_equal_the_fmu(juggler):
    """The bar turns freely (u1 = 0); the ball strikes it twice. From the state at the first impact
    and the abscissa of the second, map (34) predicts the second impact: as the FMU does."""
    juggler.initialize(parameters={"x0": 0.3, "y0": 1.0, "vx0": 0.2, "theta0": 0.1, "omega0": 0.3,
                                   "e": 0.8, "m1": M1, "I2": I2})
    r = simulate_plant(juggler, 2.0, 0.05)
    t = r.impact_times()
    assert len(t) >= 2
    k, k1 = (np.flatnonzero(r.time == x)[-1] for x in t[:2])
    pre = (r["vx_pre"][k], r["vy_pre"][k])
    v_next, y_next, d = analysis.juggler2d_map(pre, r["omega_pre"][k], r["x"][k], r["y"][k], r["x"][k1],
                                               M1, I2, 0.8)
    assert abs(d - (t[1] - t[0])) < 1e-9
    assert abs(y_next - r["y"][k1]) < 1e-9
    np.testing.assert_allclose(v_next, (r["vx_pre"][k1], r["vy_pre"][k1]), atol=1e-9)
    # and theta(k) is the bar's angle through the impact point, eq. (9)
    assert abs(analysis.bar_angle(r["x"][k], r["y"][k]) - r["theta"][k]) < 1e-9


def test_lemma3_reduces_to_the_one_dof_map_29():
    for m1, m2, e in ((0.1, 1.0, 0.8), (0.5, 0.3, 0.0), (2.0, 1.0, 1.0)):
        A, B = analysis.lemma3_matrices([[m1]], [[m2]], [1.0], [-1.0], e)
        v1, v2 = -3.1, 0.7
        assert abs((A @ [v1] + B @ [v2])[0] - analysis.juggler1d_map(v1, v2, m1, m2, e)) < 1e-15
        assert analysis.controllable(A, B) == (True, 1)


def test_lemma3_on_the_two_dof_juggler():
    """alpha = 0, Y locked: q1 = (x, y), q2 = theta. With one face and M1 = m1 I, B* and A* B*
    both lie along the face's normal, so (A*, B*) has rank 1 < n1 = 2 wherever the impact is: the
    sufficient criterion of Lemma 3 does not hold for the two DOF juggler with alpha = 0, as the
    paper says after Lemma 3; at the pivot B* = 0 (theta' does not reach the ball)."""
    for x, theta in ((0.3, 0.0), (0.3, 0.2), (-0.5, -0.4)):
        grad = analysis.juggler2d_gradient(x, x * np.tan(theta), theta)
        A, B = analysis.lemma3_matrices(np.diag([M1, M1]), [[I2]], grad[:2], grad[2:], 0.8)
        assert np.linalg.matrix_rank(B) == 1
        assert analysis.controllable(A, B) == (False, 1)
        assert abs(B[0, 0] * grad[1] - B[1, 0] * grad[0]) < 1e-14     # B* parallel to the normal
    grad = analysis.juggler2d_gradient(0.0, 0.0, 0.2)
    _, B = analysis.lemma3_matrices(np.diag([M1, M1]), [[I2]], grad[:2], grad[2:], 0.8)
    np.testing.assert_allclose(B, 0.0, atol=1e-15)


@pytest.mark.parametrize("omega0, e", [(0.0, 0.5), (0.4, 0.5), (-0.7, 0.9), (0.4, 0.0)])
def test_vertex_impact_solves_the_two_contact_lcp(juggler, omega0, e):
    """A ball falling on the wedge's vertex strikes both faces at once; the kernel's LCP must give
    0 <= P _|_ W q'+ + e W q'- >= 0 and lose -1/2 (1-e)/(1+e) dq^T M dq of kinetic energy."""
    alpha = 0.3
    juggler.initialize(parameters={"x0": 0.0, "y0": 1.0, "alpha": alpha, "wedge": True, "omega0": omega0, "e": e,
                                   "m1": M1, "I2": I2})
    r = simulate_plant(juggler, 0.6, 0.05)
    i = np.flatnonzero(r.time == r.impact_times()[0])[-1]
    names = ("vx", "vy", "omega")
    pre = np.array([r[n + "_pre"][i] for n in names])
    post = np.array([r[n][i] for n in names])
    P = np.array([r["impulse_face1"][i], r["impulse_face2"][i]])
    theta = r["theta"][i]
    W = np.array([analysis.juggler2d_gradient(0.0, 0.0, theta, 0.0, a) for a in (alpha, -alpha)])
    M = np.diag([M1, M1, I2])
    np.testing.assert_allclose(M @ (post - pre), W.T @ P, atol=1e-12)
    s = W @ post + e * (W @ pre)
    assert np.all(P >= 0) and np.all(s >= -1e-12) and np.all(np.abs(P * s) < 1e-12)
    dq = post - pre
    dT = 0.5 * post @ M @ post - 0.5 * pre @ M @ pre
    assert abs(dT + 0.5 * (1 - e) / (1 + e) * dq @ M @ dq) < 1e-12
    if omega0 == 0.0:
        assert abs(P[0] - P[1]) < 1e-12 and abs(post[0]) < 1e-12      # symmetric: straight up


def test_kangaroo_keeps_its_horizontal_velocity_through_every_impact(open_fmu):
    """The foot's contact is frictionless (eq. 40): the constraint's gradient has no x component,
    so M^-1 grad h has none either (x is decoupled in the mass matrix) and the kernel's impact LCP
    and velocity projection must leave x' exactly as it was; x(t) stays the straight line x0 + vx0 t.
    A kernel that projected in the wrong metric, or a plant with a coupled mass matrix, fails this."""
    k = open_fmu("Kangaroo")
    k.initialize(parameters={"vx0": 0.5, "e": 0.5, "y0": 1.0, "theta10": -1.2})
    r = simulate_plant(k, 3.0, 0.01)
    assert r["impacts"][-1] >= 5
    np.testing.assert_allclose(r["vx"], 0.5, rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["x"], 0.5 * r.time, atol=1e-12)


def test_kangaroo_hop_scenario():
    """scenarios/kangaroo_hop.toml: the swinging leg makes it hop (lift-offs, landings whose impacts
    accumulate), x' stays 0.5 m/s to 1e-14 through all of it, and eq. (40)'s theta3 has
    theta3'' = l1 lambda cos(theta1) = 0 in flight."""
    from cosim.build import ROOT
    from cosim.scenario import Scenario
    sc = Scenario(ROOT / "scenarios" / "kangaroo_hop.toml")
    r = sc.run()
    checks = sc.evaluate(r)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    assert np.max(np.abs(r["plant.vx"] - 0.5)) < 1e-14
    # the angular coordinate of eq. (40): theta3'' = l1 lambda cos(theta1) = 0 in flight
    # (theta3 linear in time over every flight), while the hip torque swings the leg
    flight = (r["plant.on_ground"] == 0) & (r["plant.gap_ground"] > 1e-3)
    edges = np.flatnonzero(np.diff(np.r_[0, flight.astype(int), 0]))
    segments = [(a, b) for a, b in zip(edges[::2], edges[1::2]) if b - a >= 20]
    assert len(segments) >= 2
    for a, b in segments:
        t, th3 = r.time[a:b], r["plant.theta3"][a:b]
        fit = np.polyval(np.polyfit(t, th3, 1), t)
        assert np.abs(th3 - fit).max() < 1e-9 * (1 + np.abs(th3).max()), (r.time[a], r.time[b - 1])
    assert np.ptp(r["leg.u"][flight]) > 0.1         # the torque acts in flight: theta3 is not trivially still


def test_juggling_through_target_points():
    """scenarios/juggler2d_targets.toml: map (34) solved for theta'(k) at each impact, a cubic bar
    motion, viability checked: the ball goes through each target point (to 5e-15 m in x, 5e-13 m
    in y, the bar's angle through it to 2e-12 rad), each impact comes when the flight before it was
    planned to end (to 6e-15 s), and there is no impact that was not planned; bounds 30-100 times
    these."""
    from cosim.build import ROOT
    from cosim.scenario import Scenario
    sc = Scenario(ROOT / "scenarios" / "juggler2d_targets.toml")
    r = sc.run()
    checks = sc.evaluate(r)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    impacts = [t for t, c, k, _ in r.events if k == "impact"]
    assert len(impacts) == 11 and r["plant.impacts"][-1] == 11       # the first strike and ten targets
    block = sc.data["components"]["controller"]["parameters"]
    rows = [np.flatnonzero(r.time == t)[-1] for t in impacts[1:]]
    tx = np.resize(block["targets_x"], 10)
    ty = np.resize(block["targets_y"], 10)
    np.testing.assert_allclose(r["plant.x"][rows], tx, rtol=0, atol=2e-13)
    np.testing.assert_allclose(r["plant.y"][rows], ty, rtol=0, atol=2e-11)
    # and at each impact the bar is where the plan put it: the angle through the target point
    np.testing.assert_allclose(r["plant.theta"][rows], np.arctan(ty / tx), rtol=0, atol=1e-10)
    # planned against located: each plan (at the start and at each impact) ends at the next impact
    planned = r["controller.t_next"][[np.flatnonzero(r.time == t)[-1] for t in impacts[:-1]]]
    np.testing.assert_allclose(planned, impacts[1:], rtol=0, atol=5e-13)


def test_lemma7_reduces_to_eq_23_of_the_one_dof_juggler():
    """Eq. (45) (minus sign restored) for q1 = y1, q2 = y2, h = y1 - y2 is the corrected eq. (23):
    y2'* = (1+m)/(1+e) y1'* + (m-e)/(1+e) sqrt(y1'(t_k+)^2 - 2 g (y* - y(k))), m = m1/m2,
    the square root being -y1'(t_{k+1}-); and it is what the dead-beat block plans."""
    from cosim.build import ROOT
    from cosim.scenario import load_module
    deadbeat = load_module(ROOT / "controllers" / "juggler_deadbeat.py")
    for m1, m2, e in ((0.1, 1.0, 0.8), (0.5, 0.3, 0.0), (2.0, 1.0, 1.0)):
        m = m1 / m2
        v1_star, v1_pre = 2.0, -3.3
        v2 = analysis.lemma7_robot_velocity([[m1]], [[m2]], [1.0], [-1.0], e, [v1_star], [v1_pre])[0]
        assert abs(v2 - ((1 + m) / (1 + e) * v1_star + (m - e) / (1 + e) * (-v1_pre))) < 1e-13
        # and the 1-DOF map (29) then gives back the wanted post-impact velocity
        assert abs(analysis.juggler1d_map(v1_pre, v2, m1, m2, e) - v1_star) < 1e-13
        # the block's y2'* for a flight arriving at -v1_pre = sqrt(v1+^2 - 2 g dy)
        d, ys, v1s, v2s, A, B = deadbeat.deadbeat_plan(0.0, 4.0, 0.5, m1, m2, G, e, 1.0, v1_star, 0.05)
        v_arrive = 4.0 - G * d
        v2_45 = analysis.lemma7_robot_velocity([[m1]], [[m2]], [1.0], [-1.0], e, [v1s], [v_arrive])[0]
        assert abs(v2s - v2_45) < 1e-12


def test_ball_at_rest_on_a_tilted_bar_slides_without_chatter(open_fmu):
    """A heavy bar (I2 = 1e8) held at theta = 0.2: the ball put at rest on it slides down along it
    in persistent contact, frictionless: s(t) = s0 - g sin(theta) t^2 / 2 along the bar, no impact,
    contact closed throughout, lambda = m1 g cos(theta)."""
    j = open_fmu("Juggler2D")
    th, s0 = 0.2, 0.4
    j.initialize(parameters={"I2": 1e8, "theta0": th, "x0": s0 * np.cos(th), "y0": s0 * np.sin(th),
                             "m1": M1, "e": 0.5})
    r = simulate_plant(j, 0.5, 0.01)
    assert r["impacts"][-1] == 0 and not r.events
    assert np.all(r["closed_face1"] == 1)
    s = r["x"] * np.cos(th) + r["y"] * np.sin(th)
    np.testing.assert_allclose(s, s0 - G * np.sin(th) * r.time ** 2 / 2, atol=1e-6)
    np.testing.assert_allclose(r["lambda_face1"], M1 * G * np.cos(th), rtol=1e-6)
    assert np.max(np.abs(r["gap_face1"])) < 1e-12


@pytest.mark.parametrize("wedge, alpha", [(True, 0.0), (False, 0.3)])
def test_wedge_and_alpha_must_agree(juggler, wedge, alpha):
    # guards: the second face is switched off by the Boolean `wedge` (it was a gap of 1e9 at
    # alpha == 0); a wedge without an angle or an angle without a wedge is refused in one sentence
    from cosim.fmu import FMUError
    with pytest.raises(FMUError) as err:
        juggler.initialize(parameters={"wedge": wedge, "alpha": alpha})
    assert ("needs alpha > 0" if wedge else "needs wedge = true") in str(err.value)


def test_flat_bar_second_face_never_acts(juggler):
    # guards: with wedge = false face2 does not exist for the kernel: a ball dropped on the bar
    # (the faces coincide geometrically) bounces on face1 alone, and face2 reports its geometry
    # (the same gap as face1) without ever closing or being struck
    juggler.initialize(parameters={"x0": 0.2, "y0": 1.0, "e": 0.8})
    r = simulate_plant(juggler, 2.0, 0.01)
    struck = [c for t, _, kind, c in r.events if kind == "impact"]
    assert len(struck) >= 3 and set(struck) == {"face1"}
    np.testing.assert_array_equal(r["gap_face2"], r["gap_face1"])
    assert np.all(r["closed_face2"] == 0)
