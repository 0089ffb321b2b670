"""TwoLinkArm (J.-M. Bourgeot and B. Brogliato, "Tracking control of complementarity Lagrangian
systems", International Journal of Bifurcation and Chaos 15(6), 1839-1866, 2005, Sec. 5; parameters
of the Siconos example): the kernel on a plant with a nonlinear inertia matrix, M12 != 0. Energy
balance of the model itself, Moreau's impact law's energy loss (eq. 4), and the jump of the
tangential coordinate (eq. 36)."""
import numpy as np
import pytest

from arm_mechanics import LINKS as P, mass, potential, tip_jacobian
from cosim.fmu import FMUError
from cosim.master import simulate_plant


def test_the_falling_arm_conserves_energy_with_elastic_impacts(open_fmu):
    """No torque, e_n = 1: the mechanical energy (kinetic in M(q) + potential) is constant through
    flight and impacts, which checks M, the Coriolis terms and gravity against each other."""
    arm = open_fmu("TwoLinkArm")
    arm.initialize(parameters={**P, "en": 1.0})
    r = simulate_plant(arm, 2.0, 0.01, outputs=["energy", "y", "theta1", "theta2", "omega1", "omega2"])
    assert r["impacts"][-1] >= 1
    assert np.ptp(r["energy"]) / abs(r["energy"][0]) < 1e-9
    assert r["y"].min() > -1e-12
    # and the FMU's energy output is the energy of the state, computed on its own (tests/arm_mechanics.py):
    # kinetic 1/2 w^T M(theta2) w, potential g (m1 l1/2 sin th1 + m2 (l1 sin th1 + l2/2 sin(th1 + th2)))
    q, w = np.c_[r["theta1"], r["theta2"]], np.c_[r["omega1"], r["omega2"]]
    kinetic = np.array([0.5 * wi @ mass(qi) @ wi for qi, wi in zip(q, w)])
    np.testing.assert_allclose(r["energy"], kinetic + np.array([potential(qi) for qi in q]), rtol=0, atol=1e-12)
    assert np.ptp(kinetic) > 0.1                     # the energy moves between the two forms


@pytest.mark.parametrize("en", [0.0, 0.4, 0.7])
def test_impact_loses_the_energy_of_eq_4_and_jumps_the_tangent_as_eq_36(open_fmu, en):
    arm = open_fmu("TwoLinkArm")
    arm.initialize(parameters={**P, "en": en})
    r = simulate_plant(arm, 1.5, 0.01)
    i = np.flatnonzero(r.time == r.impact_times()[0])[-1]
    t1, t2 = r["theta1"][i], r["theta2"][i]
    pre = np.array([r["omega1_pre"][i], r["omega2_pre"][i]])
    post = np.array([r["omega1"][i], r["omega2"][i]])
    M = mass((t1, t2))
    dq = post - pre
    dT = 0.5 * post @ M @ post - 0.5 * pre @ M @ pre
    # eq. (4): T+ - T- = -1/2 (1 - e)/(1 + e) dq^T M dq
    assert abs(dT + 0.5 * (1 - en) / (1 + en) * dq @ M @ dq) < 1e-12
    # eq. (36) in q = (y, x): M_task = J^-T M J^-1; dy' = -(1 + e) y'-, dx' = (1 + e) M22^-1 M12 y'-
    J = tip_jacobian((t1, t2))[::-1]         # d(y, x)/d(theta1, theta2): q = (y, x) of Sec. 5, normal first
    Jinv = np.linalg.inv(J)
    Mt = Jinv.T @ M @ Jinv
    yd_pre, xd_pre = J @ pre
    yd_post, xd_post = J @ post
    assert yd_pre < 0
    assert abs((yd_post - yd_pre) + (1 + en) * yd_pre) < 1e-12
    assert abs((xd_post - xd_pre) - (1 + en) * Mt[0, 1] / Mt[1, 1] * yd_pre) < 1e-12
    assert abs(Mt[0, 1]) > 0.01                      # the coupling the paper's analysis is about


# The state where arm_transition_pdplus with tau0 = 4.8, depth_power = 1, t_takeoff = 9.75 failed at
# t = 29.50164 s: the supervisor had driven the arm through the stretched singularity theta2 = 0
# and folded it (theta2 = pi - 6e-11, the end effector at the shoulder, on the ground, leaving it
# at 223 m/s) with torques of 1e24 N m.
FOLDED = dict(theta10=-0.5703478205355829, theta20=3.141592653525758, omega10=207.68194241665284,
              omega20=-530.2094076300533)


@pytest.mark.parametrize("tau", [(0.0, 0.0), (-1e6, -1e6), (-4e4, 1e4)])
def test_the_folded_arm_leaving_the_ground_fast_steps_on(open_fmu, tau):
    """That state is no trouble for the kernel under any torque a controller could mean."""
    arm = open_fmu("TwoLinkArm")
    arm.initialize(parameters={**P, "en": 0.7, **FOLDED}, start_time=29.501640282716373)
    assert 0.0 < arm.get("y") < 1e-10 and arm.get("vy") > 200.0
    arm.set("tau1", tau[0])
    arm.set("tau2", tau[1])
    r = simulate_plant(arm, 29.502, 0.00035971728362582667, outputs=["y"])
    assert r["y"].min() > -1e-9 and arm.get("y") > 0.05


def test_a_diverged_controller_is_named_in_the_failure(open_fmu):
    """With the diverged torques the step cannot be integrated; the message gives them."""
    arm = open_fmu("TwoLinkArm")
    arm.initialize(parameters={**P, "en": 0.7, **FOLDED}, start_time=29.501640282716373)
    arm.set("tau1", -1.957868729085483e24)
    arm.set("tau2", -8.637675353840731e23)
    with pytest.raises(FMUError, match=r"inputs there: tau1 = -1\.96e\+24, tau2 = -8\.64e\+23"):
        arm.step(29.501640282716373, 0.00035971728362582667)


def pdplus_block(**kw):
    from cosim.build import ROOT
    from cosim.scenario import load_module
    return load_module(ROOT / "controllers" / "arm_pdplus.py").ArmPDPlus(**kw)


@pytest.mark.parametrize("state", [(0.9, -1.6, 0.3, -0.2), (0.4, 1.1, -1.0, 2.0)])
def test_the_controllers_task_model_is_the_plants(open_fmu, state):
    """Two implementations of the arm's dynamics, C in the FMU and Python in the PD+ block: the
    FMU's accelerations (fmi2GetRealOutputDerivatives) under a torque satisfy the block's
    joint model M th'' + C th' + G = tau and its task model M_t q'' + C_t q' + g_t = J^-T tau."""
    th1, th2, w1, w2 = state
    tau = np.array([1.3, -0.4])
    arm = open_fmu("TwoLinkArm")
    arm.initialize(parameters={"theta10": th1, "theta20": th2, "omega10": w1, "omega20": w2, "tau1": tau[0],
                               "tau2": tau[1]})
    acc = np.array([arm.output_derivative("omega1"), arm.output_derivative("omega2")])
    block = pdplus_block()
    th, om = np.array([th1, th2]), np.array([w1, w2])
    M, C, G, J, Jd = block.joint_model(th, om)
    np.testing.assert_allclose(M @ acc + C @ om + G, tau, atol=1e-12)
    Ji = np.linalg.inv(J)
    Mt, Ct, gt = Ji.T @ M @ Ji, Ji.T @ (C - M @ Ji @ Jd) @ Ji, Ji.T @ G
    qdd, qd = J @ acc + Jd @ om, J @ om
    np.testing.assert_allclose(Mt @ qdd + Ct @ qd + gt, Ji.T @ tau, atol=1e-12)
    # and C_t is Christoffel-consistent: d/dt M_t - 2 C_t is skew (by finite differences along the motion)
    h = 1e-6
    Mt_of = lambda x: (lambda M_, J_: np.linalg.inv(J_).T @ M_ @ np.linalg.inv(J_))(*[block.joint_model(x, om)[k] for k in (0, 3)])
    dMt = (Mt_of(th + h * om) - Mt_of(th - h * om)) / (2 * h)
    S = dMt - 2 * Ct
    np.testing.assert_allclose(S + S.T, 0.0, atol=1e-6)


def test_pdplus_tracks_the_lifted_circle_in_free_motion(fmus):
    """scenarios/arm_free_pdplus.toml: U_nc alone, no impact, V of eq. (17) decreasing."""
    from cosim.build import ROOT
    from cosim.scenario import Scenario
    sc = Scenario(ROOT / "scenarios" / "arm_free_pdplus.toml")
    r = sc.run()
    checks = sc.evaluate(r)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    V = r["pd.V"]
    k = [np.searchsorted(r.time, t) for t in (1.0, 3.0, 5.0, 7.0, 9.0, 11.0)]
    assert all(V[a] > V[b] for a, b in zip(k, k[1:]))


def _constrained(K_f, stop=None):
    from cosim.build import ROOT
    from cosim.scenario import Scenario
    sc = Scenario(ROOT / "scenarios" / "arm_constrained_force.toml", overrides={"pd": {"K_f": K_f}})
    if stop is not None:
        sc.stop = stop
    return sc, sc.run()


def test_constrained_phase_force_loop_contracts_by_K_f_per_sample(fmus):
    """U_c of eq. (18) with the force sampled: e_k = lambda_k - lambda_d = -K_f e_(k-1) (the
    tangential residual r is ~1e-5 here), from e_(-1) = K_f lambda_d (the force unknown, 0, when the
    law first acts), so e_0 = -K_f^2 lambda_d."""
    for K_f in (0.2, 0.5):
        _, r = _constrained(K_f, stop=0.01)
        e = r["arm.lambda"] - 5.0
        assert abs(e[0] + K_f ** 2 * 5.0) < 1e-6
        np.testing.assert_allclose(e[1:5] / e[:4], -K_f, rtol=1e-4)


def test_constrained_phase_force_error_is_divided_by_1_plus_K_f(fmus):
    """scenarios/arm_constrained_force.toml: the contact stays closed and the force is lambda_d
    (its checks); and the analysis (1 + K_f)(lambda - lambda_d) = -r, r set by the tangential
    tracking alone, holds across gains: (1 + K_f) e(K_f) is the same signal for K_f = 0, 0.5, 0.8
    to 1e-3 of its size, once the sampled loop has settled."""
    sc, r0 = _constrained(0.0)
    checks = sc.evaluate(r0)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    settled = r0.time > 0.5
    e0 = r0["arm.lambda"][settled] - 5.0
    assert 1e-6 < np.abs(e0).max() < 1e-3          # a residual to compare, not noise
    for K_f in (0.5, 0.8):
        sc, r = _constrained(K_f)
        assert all(c.passed for c in sc.evaluate(r))
        e = r["arm.lambda"][settled] - 5.0
        assert np.abs((1 + K_f) * e - e0).max() < 1e-3 * np.abs(e0).max()


def test_constrained_phase_rejects_a_force_gain_that_cannot_contract(fmus):
    from cosim.scenario import ScenarioError
    with pytest.raises(ScenarioError, match="arm_constrained_force.toml.*pd.*K_f = 1.2.*0 <= K_f < 1"):
        _constrained(1.2, stop=0.01)


def test_transition_phase_accumulates_impacts_that_end_at_a_finite_t_inf(fmus):
    """scenarios/arm_transition_pdplus.toml (the supervisor of Fig. 8 on the way down): its checks
    hold; the impacts accumulate like a ball under a smooth force, successive flight durations
    shrinking by e_n = 0.7 (to 1e-3 once they are short); the plant's t_inf ("contact closed")
    agrees with the geometric sum of the remaining flights, t_N + dt_N e/(1 - e); at t_inf y = y' = 0
    and the supervisor switches to the constrained phase there, t_f = t_inf (Remark 4)."""
    from cosim.build import ROOT
    from cosim.scenario import Scenario
    sc = Scenario(ROOT / "scenarios" / "arm_transition_pdplus.toml")
    r = sc.run()
    checks = sc.evaluate(r)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    impacts = np.array([t for t, c, k, _ in r.events if c == "arm" and k == "impact"])
    closed = [t for t, c, k, _ in r.events if c == "arm" and k == "contact closed"]
    dt = np.diff(impacts)
    np.testing.assert_allclose(dt[-10:] / dt[-11:-1], 0.7, rtol=1e-3)
    t_inf = r["pd.t_inf"][-1]
    assert closed == [t_inf] and abs(t_inf - (impacts[-1] + dt[-1] * 0.7 / 0.3)) < 1e-2 * dt[-1]
    k = np.flatnonzero(r.time >= t_inf)[0]
    assert abs(r["arm.y"][k]) < 1e-12 and abs(r["arm.vy"][k]) < 1e-9
    assert r["pd.t_first_impact"][-1] == impacts[0] > 1.0
    phase = r["pd.phase"]
    assert set(phase[r.time < 1.0]) == {0.0} and set(phase[(r.time > impacts[0]) & (r.time < t_inf)]) == {2.0}
    assert set(phase[(r.time > 1.0) & (r.time < impacts[0])]) == {1.0} and set(phase[r.time > t_inf]) == {3.0}
    # V(tau_0) the supervisor took is V of eq. (17) on the circle at the arm's state at tau_0
    # (the plant's outputs in the sample before the time event), by the free-motion block
    at = np.flatnonzero((r.time == 1.0) & (r.side == -1))[0]
    u = {n: r[f"arm.{n}"][at] for n in ("theta1", "theta2", "omega1", "omega2")}
    assert abs(r["pd.V_tau0"][-1] - pdplus_block().lyapunov(1.0, u)) < 1e-12


def test_transition_path_leaves_the_circle_C2_stops_on_the_ground_then_descends_by_A5():
    """q_d* of the supervisor in phase 1: at tau_0 it has the circle's value, slope and curvature;
    at tau_0 + delta both coordinates are at rest, q_1d* = 0 and q_2d* = x_d + x_d' delta/2 +
    x_d'' delta^2/12; after, q_1d* is (A.5) written out, -d (3 t'^2 - 2 t'^3), held at -d from
    tau_1 = tau_0 + delta + Delta; velocity and acceleration against central differences."""
    from cosim.build import ROOT
    from cosim.scenario import load_module
    sup = load_module(ROOT / "controllers" / "arm_supervisor.py").ArmSupervisor(tau0=4.8, delta=0.4, Delta=1.0,
                                                                               alpha=100.0, depth_power=0.5)
    sup.start(0.0)
    u = {"theta1": 0.72, "theta2": -1.45, "omega1": 0.01, "omega2": -0.02, "lambda": 0.0}
    sup.event(4.8, [], u)
    d = sup.depth
    assert sup.phase == 1 and abs(d - 100.0 * sup.V0 ** 0.5) < 1e-15 and sup.V0 > 0
    w = 2 * np.pi / 10.0
    circ = lambda t: (np.array([0.1 * np.sin(w * t), 0.65 + 0.1 * np.cos(w * t)]),
                      np.array([0.1 * w * np.cos(w * t), -0.1 * w * np.sin(w * t)]),
                      -w * w * np.array([0.1 * np.sin(w * t), 0.1 * np.cos(w * t)]))
    for got, want in zip(sup.targets(4.8)[1], circ(4.8)):
        np.testing.assert_allclose(got, want, atol=1e-14)
    x_stop = circ(4.8)[0][1] + circ(4.8)[1][1] * 0.2 + circ(4.8)[2][1] * 0.16 / 12
    q, v, a = sup.targets(5.2 - 1e-12)[1]     # the stop's end (A.5 then starts with -6 d/Delta^2)
    np.testing.assert_allclose(q, [0.0, x_stop], atol=1e-14)
    assert np.abs(v).max() < 1e-12 and np.abs(a).max() < 1e-9
    for tp in np.linspace(0.05, 0.95, 7):
        t = 5.2 + tp
        assert abs(sup.targets(t)[1][0][0] - (-d * (3 * tp ** 2 - 2 * tp ** 3))) < 1e-14 * d
    h = 1e-5
    for t in np.concatenate([np.linspace(4.81, 5.19, 5), np.linspace(5.25, 6.15, 5)]):
        (q, v, a), qp, qm = sup.targets(t)[1], sup.targets(t + h)[1][0], sup.targets(t - h)[1][0]
        np.testing.assert_allclose(v, (qp - qm) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(a, (qp - 2 * q + qm) / h ** 2, atol=1e-4)
    assert sup.targets(6.3)[1][0][0] == -d and sup.targets(6.3)[1][1][0] == 0.0
    assert sup.next_event(4.8) == 5.2 and sup.next_event(5.2) == 6.2


def test_take_off_happens_where_claim_4_says_and_never_comes_back(fmus):
    """scenarios/arm_takeoff.toml: lambda_d(t) is lowered from t = 2 s; the plant's contact LCP
    lets go at the first communication point where b of Claim 4 (eq. 25), computed by the block
    from its own model, is positive (two paths: C kernel, Python model), i.e. where lambda_d has
    reached 0 here, since tracking is exact (eq. 29 with q~_2 = 0); the contact force is >= 0 at every
    sample (complementarity, also at the point the inputs pull); after take-off y > 0 throughout."""
    from cosim.build import ROOT
    from cosim.scenario import Scenario
    sc = Scenario(ROOT / "scenarios" / "arm_takeoff.toml")
    r = sc.run()
    checks = sc.evaluate(r)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    assert r["arm.lambda"].min() >= 0.0
    (t_d,) = [t for t, c, k, _ in r.events if c == "arm" and k == "detachment"]
    grid = (r.side <= 0) & (r.time > 2.0) & (r.time <= t_d + 1e-12)   # with the sample before the event at t_d
    b = r["pd.b"][grid]
    assert np.all(b[:-1] < 0) and b[-1] > 0
    assert abs(r["pd.lambda_d_now"][grid][-1]) < 20.0 * 1e-3 + 1e-12   # within one sample of the ramp
    after = r.time > t_d + 2e-3
    assert r["arm.y"][after].min() > 0


def test_slotine_li_in_free_motion_obeys_the_rates_of_eq_42(fmus):
    """Variant slotine_li of scenarios/arm_free_pdplus.toml (eq. 41): its checks hold, and along
    the closed loop V2 of eq. (42) decreases at the rate V2' = -gamma1 (q~'^T q~' + gamma2^2 q~^T q~),
    here from the recorded V2 by central differences against the rate from the recorded state and
    the block's own kinematics (to 2 % where the rate is not negligible: the torque is held over
    each 1 ms step)."""
    from cosim.build import ROOT
    from cosim.scenario import Scenario, load_module
    sc = Scenario(ROOT / "scenarios" / "arm_free_pdplus.toml", variant="slotine_li")
    r = sc.run()
    checks = sc.evaluate(r)
    assert all(c.passed for c in checks), [str(c) for c in checks]
    law = load_module(ROOT / "controllers" / "arm_slotine_li.py").ArmSlotineLi(yc=0.3)
    grid = np.flatnonzero(r.side == 0)
    t, V = r.time[grid], r["pd.V"][grid]
    rate_fd = (V[2:] - V[:-2]) / (t[2:] - t[:-2])
    rate = []
    for k in grid[1:-1]:
        u = {n: r[f"arm.{n}"][k] for n in ("theta1", "theta2", "omega1", "omega2")}
        q, v, *_ = law.task(u)
        (qd_, vd, _), _ = law.targets(r.time[k])
        e, ed = q - qd_, v - vd
        rate.append(-law.gamma1 * (ed @ ed + law.gamma2 ** 2 * e @ e))
    rate = np.array(rate)
    big = np.abs(rate) > 1e-3 * np.abs(rate).max()
    assert big.sum() > 100 and np.all(rate <= 0)
    np.testing.assert_allclose(rate_fd[big], rate[big], rtol=2e-2)
