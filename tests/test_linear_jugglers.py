"""Linear jugglers (B. Brogliato, M. Mabrouk and A. Zavala-Rio, "On the controllability of linear
juggling mechanical systems", Systems & Control Letters 55, 350-367, 2006): Moreau's impact law
(eq. 4) against the kernel, the reachable sets of the impacting pair (Ex. 1, App. B and C, Lemma 7),
and Problem 1 solved two ways for n = 2."""
import numpy as np
import pytest
from scipy.optimize import least_squares

from cosim import analysis
from cosim.master import simulate_plant

M1, M2 = 0.3, 1.7
A_BACKLASH = np.array([[1.0, -1.0], [-1.0, 1.0]])


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("e", [0.0, 0.6, 1.0])
def test_moreau_impact_law(seed, e):
    """After a simple impact on constraint i: A^i q'+ = -e A^i q'-, the jump is along M^-1 A^iT with
    p >= 0; no jump when A^i q'- >= 0 (the plate pusher's A, random masses and velocities)."""
    rng = np.random.default_rng(seed)
    th1, th2 = rng.uniform(0.1, 3.0, 2)
    A = np.array([[np.cos(th1), np.sin(th1), -1, 0], [np.cos(th2), np.sin(th2), 0, -1]])
    M = np.diag(rng.uniform(0.5, 2.0, 4))
    for i in (0, 1):
        v = rng.normal(size=4)
        if A[i] @ v >= 0:
            v -= (A[i] @ v + 0.5) * A[i] / (A[i] @ A[i])
        vp, p = analysis.moreau_impact(M, A, e, v, i)
        assert abs(A[i] @ vp + e * (A[i] @ v)) < 1e-12
        jump = M @ (vp - v)
        np.testing.assert_allclose(jump, p * A[i], atol=1e-12)
        assert p > 0
        vp2, p2 = analysis.moreau_impact(M, A, e, vp if e > 0 else vp + 0.1 * A[i], i)
        assert p2 == 0.0 and np.array_equal(vp2, vp if e > 0 else vp + 0.1 * A[i])


@pytest.mark.parametrize("e", [0.0, 0.6, 1.0])
@pytest.mark.parametrize("wall", [1, 2])
def test_kernel_impact_on_the_pair_is_moreaus_law(open_fmu, e, wall):
    """The BacklashPair FMU, the object flying into a wall of the robot moving at constant speed:
    the kernel's post-impact velocities are eq. (4)'s, and the object's is backlash_impact's."""
    pair = open_fmu("BacklashPair")
    v_obj, v_rob = (0.2, 0.9) if wall == 1 else (0.9, 0.2)
    q2 = 0.0
    q1 = q2 + 0.03 if wall == 1 else q2 + 0.07           # 3 cm from the wall it will hit (L = 0.1)
    pair.initialize(parameters={"m1": M1, "m2": M2, "e": e, "L": 0.1, "q10": q1, "q20": q2,
                                "v10": v_obj, "v20": v_rob})
    r = simulate_plant(pair, 0.2, 0.01)
    i = np.flatnonzero(r.time == r.impact_times()[0])[-1]
    pre = np.array([r["v1_pre"][i], r["v2_pre"][i]])
    post = np.array([r["v1"][i], r["v2"][i]])
    expected, p = analysis.moreau_impact(np.diag([M1, M2]), A_BACKLASH, e, pre, wall - 1)
    np.testing.assert_allclose(post, expected, atol=1e-12)
    assert abs(post[0] - analysis.backlash_impact(v_obj, v_rob, M1, M2, e)) < 1e-12
    assert abs(r[f"impulse_{'left' if wall == 1 else 'right'}"][i] - p) < 1e-12


@pytest.mark.parametrize("e", [0.0, 0.6, 1.0])
def test_one_impact_outcomes_fall_in_the_quadrants_of_app_b_and_c(e):
    """Sampled outcomes of one impact (any flight time, any approaching robot velocity) lie in the
    quadrant of their wall: [q, inf) x (-inf, v) for the right wall when v > 0, etc."""
    rng = np.random.default_rng(7)
    for _ in range(2000):
        q, v = rng.normal(), rng.normal()
        wall = int(rng.integers(1, 3))
        dt = rng.exponential(1.0)
        v_rob = v + (1 if wall == 1 else -1) * rng.exponential(2.0)     # approaching
        a, b = q + v * dt, analysis.backlash_impact(v, v_rob, M1, M2, e)
        assert analysis.backlash_reachable(q, v, a, b, wall)
        # and just outside the quadrant it is not: behind the object, or on the other wall's side
        eps = 1e-6
        assert not analysis.backlash_reachable(q, v, q - eps * np.sign(v), b, wall)
        assert not analysis.backlash_reachable(q, v, a, v + (eps if wall == 2 else -eps), wall)


@pytest.mark.parametrize("e", [0.0, 0.6, 1.0])
def test_the_lcp_solver_finds_the_quadrant_boundaries(e):
    """Bisection on the target velocity b with the LCP of App. B (51), solved by the kernel's
    Lemke: the boundary is b = v, for both walls."""
    for v in (-1.3, 0.4, 2.0):
        for wall in (1, 2):
            lo, hi = v - 5.0, v + 5.0
            inside_low = analysis.backlash_reachable_lcp(v, lo, M1, M2, e, wall)
            assert inside_low == (wall == 2) and analysis.backlash_reachable_lcp(v, hi, M1, M2, e, wall) == (wall == 1)
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                if analysis.backlash_reachable_lcp(v, mid, M1, M2, e, wall) == inside_low:
                    lo = mid
                else:
                    hi = mid
            assert abs(0.5 * (lo + hi) - v) < 1e-12


@pytest.mark.parametrize("e", [0.0, 0.6, 1.0])
def test_the_lcp_minimizer_matches_a_bounded_least_squares_by_scipy(e):
    """App. B (51): the robot velocity x* from the LCP in the multiplier (the kernel's Lemke) and
    scipy's L-BFGS-B on min 1/2 (k x + (1 - k) v - b)^2 with the approach bound agree; mu > 0
    exactly when the bound is active (x* = v)."""
    from scipy.optimize import minimize
    k = (1 + e) * M2 / (M1 + M2)
    rng = np.random.default_rng(3)
    for v, b in rng.uniform(-2, 2, size=(40, 2)):
        for wall in (1, 2):
            x, mu = analysis.backlash_lcp(v, b, M1, M2, e, wall)
            bounds = [(None, v)] if wall == 2 else [(v, None)]
            ref = minimize(lambda y: 0.5 * (k * y[0] + (1 - k) * v - b) ** 2, [v], bounds=bounds,
                           method="L-BFGS-B", options={"ftol": 1e-15, "gtol": 1e-12}).x[0]
            assert abs(x - ref) < 1e-6, (v, b, wall)
            assert (mu > 0) == (abs(x - v) < 1e-12) and mu >= 0


def test_lcp_rejects_what_the_kernel_solver_cannot_take():
    with pytest.raises(ValueError, match="square of the size of q: Mat is 2x2, q has 3"):
        analysis.lcp(np.eye(2), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="the kernel's solver takes 1 to 16"):
        analysis.lcp(np.eye(17), np.ones(17))
    with pytest.raises(ValueError, match="finite"):
        analysis.lcp(np.eye(2), [np.nan, 1.0])


@pytest.mark.parametrize("e", [0.0, 0.6, 1.0])
def test_every_target_of_a_grid_is_reached_in_at_most_three_impacts(e):
    starts = [(0.5, -0.3), (-0.2, 0.8), (0.0, 0.0), (1.0, 1e-3)]
    targets = [(a, b) for a in np.linspace(-2, 2, 9) for b in np.linspace(-2, 2, 9)]
    for q, v in starts:
        for a, b in targets:
            plan = analysis.backlash_plan(q, v, a, b)
            assert len(plan) <= 3
            states = analysis.backlash_run_plan(q, v, plan, M1, M2, e)
            qa, vb, _ = states[-1] if states else (q, v, None)
            assert abs(qa - a) < 1e-12 and abs(vb - b) < 1e-12, (q, v, a, b)
    # the detour of App. C: behind the object, it takes two impacts
    assert len(analysis.backlash_plan(0.5, -0.3, 1.5, 0.2)) == 2


def test_problem_1_two_ways_for_n_2():
    """One impact from (q, v): the constrained equations in closed form (flight time
    dt = (a - q)/v >= 0, robot velocity from the inverted impact law, approach condition) and a
    forward shooting on (dt, v_robot) with scipy's least squares find the same inputs, and agree
    on which targets are reachable."""
    e = 0.6
    rng = np.random.default_rng(3)
    for _ in range(200):
        q, v = rng.normal(), rng.normal()
        a, b = rng.normal(), rng.normal()
        for wall in (1, 2):
            closed = analysis.backlash_reachable(q, v, a, b, wall)

            def residual(x):
                dt, v_rob = x
                return [q + v * dt - a, analysis.backlash_impact(v, v_rob, M1, M2, e) - b]
            sol = least_squares(residual, [abs(a - q) / max(abs(v), 1e-3), b], xtol=1e-15, ftol=1e-15, gtol=1e-15)
            dt, v_rob = sol.x
            shot = (np.max(np.abs(sol.fun)) < 1e-9 and dt >= -1e-12
                    and ((v_rob > v) if wall == 1 else (v_rob < v)))
            assert shot == closed, (q, v, a, b, wall)
            if closed:
                assert abs(dt - (a - q) / v) < 1e-9
                assert abs(v_rob - analysis.backlash_robot_velocity(v, b, M1, M2, e)) < 1e-9


def test_steering_the_pair_to_targets_in_cosimulation():
    """scenarios/backlash_steer.toml: each target (a, b) is reached (to 1.3e-13 m and 4.3e-12 m/s),
    with as many impacts as planned (one for the target ahead, two for each detour of App. C), at
    the times the free flights between them fix (to 1.2e-11 s), and none else; bounds 25-75 times
    these."""
    from cosim.build import ROOT
    from cosim.scenario import Scenario
    sc = Scenario(ROOT / "scenarios" / "backlash_steer.toml")
    r = sc.run()
    checks = sc.evaluate(r)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    located = r.at_events("plant", "impact")
    assert len(located) == r["steer.impacts_planned"][-1] == r["plant.impacts"][-1] == 5
    params = sc.data["components"]["steer"]["parameters"]
    last_of_each = [located[0], located[2], located[4]]
    for (t, row), a, b in zip(last_of_each, params["targets_a"], params["targets_b"]):
        assert abs(r["plant.q1"][row] - a) < 1e-11 and abs(r["plant.v1"][row] - b) < 1e-10
    # the object flies freely between impacts: each impact comes when its flight from the previous
    # one's position and post-impact velocity reaches the position where the next impact is located
    # (from the start at q1 = 0.05, v1 = 0.3), so the times are the free flights' and the count is
    # the plan's; an impact that was not planned would add a located impact and end a flight early
    q, v, t_prev, by_free_flight = 0.05, 0.3, 0.0, []
    for _, row in located:
        t_prev += (r["plant.q1"][row] - q) / v
        by_free_flight.append(t_prev)
        q, v = r["plant.q1"][row], r["plant.v1"][row]
    np.testing.assert_allclose([t for t, _ in located], by_free_flight, rtol=0, atol=3e-10)


def test_a_target_at_the_objects_own_position_is_a_detour_not_a_zero_length_flight():
    """Targets (0.4, -0.5) then (0.4, 0.5): when the second comes the object sits at a = 0.4 moving
    away (v = -0.5), so it is behind, not reached; the plan takes positive-duration flights and the
    run reaches it. After the last target the robot escorts the object: its velocity stays b to the
    end of a run far longer than the plan, with no further impact."""
    from cosim.build import ROOT
    from cosim.scenario import Scenario
    sc = Scenario(ROOT / "scenarios" / "backlash_steer.toml",
                  overrides={"steer": {"targets_a": [0.4, 0.4], "targets_b": [-0.5, 0.5]}})
    sc.stop = 8.0
    r = sc.run()
    located = r.at_events("plant", "impact")
    times = [t for t, _ in located]
    assert len(located) == r["steer.impacts_planned"][-1] == 3 and np.all(np.diff(times) > 1e-3)
    t_last, row = located[-1]
    assert abs(r["plant.q1"][row] - 0.4) < 1e-6 and abs(r["plant.v1"][row] - 0.5) < 1e-6
    after = r.time > t_last + 1e-9
    assert np.abs(r["plant.v1"][after] - 0.5).max() < 1e-9 and r.time[-1] == 8.0


TH1, TH2, E_PLATES = 0.9, 2.2, 0.5


def jacobian_fd(fun, x, h=1e-6):
    x = np.asarray(x, dtype=float)
    cols = []
    for j in range(len(x)):
        dx = np.zeros_like(x)
        dx[j] = h
        cols.append((np.asarray(fun(x + dx)) - np.asarray(fun(x - dx))) / (2 * h))
    return np.column_stack(cols)


def test_eq19_is_the_jacobian_of_the_two_impact_map():
    """The composition of two impacts of eq. (4) (plate 2, then plate 1), differentiated by finite
    differences in the plates' pre-impact velocities x4, is eq. (19); columns 1 and 4 are zero
    (plate 1 is not struck first, plate 2 not second)."""
    M, A, _ = analysis.plate_pusher_matrices(TH1, TH2)
    v1 = np.array([0.2, -0.1])
    x4 = np.array([0.0, 1.5, 1.2, 0.0])            # both impacts approach: A^2 q'- < 0, A^1 q'- < 0

    def v3(x):
        return analysis.impact_sequence(M, A, E_PLATES, v1, [x[0:2], x[2:4]], [1, 0], 2)
    J = jacobian_fd(v3, x4)
    np.testing.assert_allclose(J, analysis.plate_pusher_eq19(TH1, TH2, E_PLATES), atol=1e-9)
    np.testing.assert_allclose(J[:, [0, 3]], 0.0, atol=1e-12)


def two_impact_run(open_fmu, w1, w2):
    """The PlatePusher FMU: the puck at rest at the origin; plate 2 (velocity w2) strikes it,
    then plate 1 (velocity w1) does; returns the puck's velocity after the two impacts."""
    plates = open_fmu("PlatePusher")
    plates.initialize(parameters={"theta1": TH1, "theta2": TH2, "e": E_PLATES, "vx0": 0.2, "vy0": -0.1,
                                  "zeta10": -0.6, "zeta20": -0.1, "w10": w1, "w20": w2})
    r = simulate_plant(plates, 1.5, 0.05, outputs=["vx", "vy", "impulse_plate1", "impulse_plate2"])
    located = r.impact_times()
    assert len(located) == 2, located
    first = np.flatnonzero(r.time == located[0])[-1]
    assert r["impulse_plate2"][first] > 0 and r["impulse_plate1"][first] == 0.0   # plate 2 first
    return np.array([r["vx"][-1], r["vy"][-1]])


def test_eq19_against_finite_differences_of_the_simulated_two_impact_map(open_fmu):
    """The same Jacobian from the FMU: each plate moves at a constant velocity, so a change of
    plate 1's velocity is a change of zeta1'(2) and zeta1'(3) together: the finite difference is
    column 1 + column 3 of eq. (19), and plate 2's is column 2 + column 4."""
    J19 = analysis.plate_pusher_eq19(TH1, TH2, E_PLATES)
    w1, w2, h = 1.2, 1.5, 1e-5
    d1 = (two_impact_run(open_fmu, w1 + h, w2) - two_impact_run(open_fmu, w1 - h, w2)) / (2 * h)
    d2 = (two_impact_run(open_fmu, w1, w2 + h) - two_impact_run(open_fmu, w1, w2 - h)) / (2 * h)
    np.testing.assert_allclose(d1, J19[:, 0] + J19[:, 2], atol=1e-6)
    np.testing.assert_allclose(d2, J19[:, 1] + J19[:, 3], atol=1e-6)


def test_lemma4_one_impact_reachable_set_has_empty_interior():
    """Lemma 4 (n1 = 2 < 2 n1 = 4): from (q1, v1+), one impact reaches (q1 + v1+ dt, v2+(zeta')),
    a map of the flight time and of the robot's velocity zeta' = (w1, w2) into R^4. The other
    plate's velocity does not enter (its Jacobian column is zero: it is not struck), so the map has
    rank 2 = n1 at most: the reachable set has no interior in R^4."""
    M, A, _ = analysis.plate_pusher_matrices(TH1, TH2)
    q1, v1 = np.array([0.1, 0.3]), np.array([0.2, -0.1])
    for plate in (0, 1):
        def reach(x):
            dt, w1, w2 = x
            v2 = analysis.impact_sequence(M, A, E_PLATES, v1, [np.array([w1, w2])], [plate], 2)
            return np.concatenate([q1 + v1 * dt, v2])
        for dt, w in ((0.3, 1.4), (1.0, 2.0)):
            x = [dt, w, 0.3] if plate == 0 else [dt, 0.3, w]
            J = jacobian_fd(reach, x)
            other = 2 if plate == 0 else 1
            np.testing.assert_allclose(J[:, other], 0.0, atol=1e-12)
            assert np.linalg.matrix_rank(J, tol=1e-8) == 2


def test_reachable_set_points_like_fig4(tmp_path):
    """Fig. 4's points: each one generated forward (flight, then an approaching wall) lies in that
    wall's closed-form quadrant of App. B/C; each two-impact target lies in neither (it is behind
    the object); the quadrants are on the side of the motion (a < q for v < 0)."""
    q, v = 0.0, -0.5
    points = analysis.backlash_reachable_samples(q, v, M1, M2, 0.6, samples=500)
    for wall in (1, 2):
        a, b = points[wall]
        assert len(a) == 500 and np.all(a < q) and (np.all(b > v) if wall == 1 else np.all(b < v))
        assert all(analysis.backlash_reachable(q, v, x, y, wall) for x, y in zip(a, b))
    a, b = points["two"]
    assert len(a) > 100 and np.all(a >= q)
    assert not any(analysis.backlash_reachable(q, v, x, y, w) for x, y in zip(a, b) for w in (1, 2))
    path = analysis.plot_backlash_reachable(q, v, M1, M2, 0.6, tmp_path / "fig4.png", samples=500)
    assert path.stat().st_size > 20_000


def test_plates_steer_the_puck_to_a_target_velocity_in_two_planned_impacts():
    """scenarios/plate_pusher_two_impacts.toml: plate 2 strikes at t2 = 0.5 s, plate 1 at t3 = 1 s,
    with the velocities the inverted two-impact map asks for; the puck leaves with the target
    velocity (to 8e-16 m/s; bound 3e-14) and nothing else touches it."""
    from cosim.build import ROOT
    from cosim.scenario import Scenario
    sc = Scenario(ROOT / "scenarios" / "plate_pusher_two_impacts.toml")
    r = sc.run()
    checks = sc.evaluate(r)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    located = r.at_events("plant", "impact")
    np.testing.assert_allclose([t for t, _ in located], [0.5, 1.0], rtol=0, atol=1e-14)
    first, second = (row for _, row in located)
    assert r["plant.impulse_plate2"][first] > 0 and r["plant.impulse_plate1"][second] > 0
    np.testing.assert_allclose([r["plant.vx"][-1], r["plant.vy"][-1]], [-0.1, 0.7], rtol=0, atol=3e-14)


@pytest.mark.parametrize("e", [0.0, 0.6, 1.0])
def test_problem_1_by_the_constrained_equations_of_every_impact_sequence(e):
    """Lemma 1: for each of the 2^(n-1) wall sequences (n - 1 <= 3 impacts) the constrained
    equations are solved; each witness, run through the flight and impact maps (with the robot
    velocities from the inverted impact law), lands on the target; every target of the grid has a
    sequence (Lemma 7), and the one-impact sequences are exactly the App. B/C quadrants."""
    starts = [(0.5, -0.3), (-0.2, 0.8), (1.0, 1e-3)]
    targets = [(a, b) for a in np.linspace(-2, 2, 7) for b in np.linspace(-2, 2, 7)]
    for q, v in starts:
        for a, b in targets:
            sequences = analysis.backlash_reachable_in(q, v, a, b)
            assert sequences, (q, v, a, b)
            for walls in sequences:
                qk, vk = q, v
                for wall, (dt, v_next) in zip(walls, analysis.backlash_sequence_witness(q, v, a, b, walls)):
                    assert dt > 0
                    qk = qk + vk * dt
                    v_rob = analysis.backlash_robot_velocity(vk, v_next, M1, M2, e)
                    assert (v_rob > vk) if wall == 1 else (v_rob < vk)          # the wall approaches
                    vk = analysis.backlash_impact(vk, v_rob, M1, M2, e)
                assert abs(qk - a) < 1e-12 and abs(vk - b) < 1e-12
            for wall in (1, 2):
                assert ((wall,) in sequences) == analysis.backlash_reachable(q, v, a, b, wall)


def _sequence_feasible_on_a_grid(q, v, a, b, walls):
    """Brute force for Problem 1 with a fixed wall sequence: every combination of intermediate
    velocities on a grid that avoids the sample values, the approach condition at each wall, and
    whether positive flight times can carry a - q (the open cone spanned by the velocities)."""
    import itertools
    grid = np.arange(-3.0, 3.0, 0.1) + 0.05
    for middle in itertools.product(grid, repeat=len(walls) - 1):
        vel = [v, *middle, b]
        if not all((vel[j + 1] > vel[j]) if w == 1 else (vel[j + 1] < vel[j]) for j, w in enumerate(walls)):
            continue
        flights = vel[:-1]
        disp = a - q
        if (disp > 0 and max(flights) > 0) or (disp < 0 and min(flights) < 0) \
                or (disp == 0 and (max(flights) > 0 > min(flights) or not any(flights))):
            return True
    return False


def test_problem_1_sequence_witness_agrees_with_a_brute_force_search():
    """The exact backward-interval construction and a grid search over the intermediate
    velocities decide the same sequences feasible (values on a 0.5 lattice, grid off it, so the
    grid meets every open interval the construction allows), and every witness has dt > 0."""
    rng = np.random.default_rng(7)
    feasible = 0
    for _ in range(150):
        q, v, a, b = (rng.integers(-4, 5, size=4) * 0.5)
        for n in (1, 2, 3):
            walls = tuple(int(w) for w in rng.integers(1, 3, size=n))
            witness = analysis.backlash_sequence_witness(q, v, a, b, walls)
            assert (witness is not None) == _sequence_feasible_on_a_grid(q, v, a, b, walls), (q, v, a, b, walls)
            if witness is not None:
                vel = [v] + [vn for _, vn in witness]
                assert all(dt > 0 for dt, _ in witness) and vel[-1] == b
                assert abs(q + sum(vk * dt for vk, (dt, _) in zip(vel, witness)) - a) < 1e-12
                feasible += 1
    assert feasible > 100                       # the agreement is not only on refusals
    # the two cases review found wrongly refused
    assert analysis.backlash_sequence_witness(0, -1, 1, 2, (1, 2)) is not None
    assert analysis.backlash_sequence_witness(0, 1, 1, 0.2, (2, 1)) is not None
