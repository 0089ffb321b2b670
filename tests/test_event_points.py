"""Event points of the master, in numbers: several event kinds at one instant on two contacts of
one plant delivered together, both samples of an impact (side -1 shows what acted up to the event,
side +1 what follows it) through the FMI 2.0 and the FMI 3.0 path, and the record's connection
check failing just outside its bound.

The arm's numbers are checked against its mechanics written here from its Lagrangian (model.toml:
M(theta2), the potential of the two links, the end effector's kinematics), integrated by scipy;
the ball's against free fall and Newton's law.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from blocks import SampledPush, TorqueLog
from cosim.build import fmu_path
from cosim.components import BlockComponent, FMUComponent
from cosim.contract import EventKind
from cosim.fmu import FMU
from cosim.master import Connection, Master

# ---------------------------------------------------------------- TwoLinkArm, independently

L1 = L2 = 0.5
M1 = M2 = 1.0
I1 = I2 = 1.0
G_ARM = 9.8        # model.toml's g (the Siconos example's), not the ball's GBALL


def arm_mass(q):
    c2 = math.cos(q[1])
    m22 = I2 + M2 * L2 ** 2 / 4
    m12 = m22 + M2 * L1 * L2 * c2 / 2
    m11 = M1 * L1 ** 2 / 4 + I1 + I2 + M2 * (L1 ** 2 + L2 ** 2 / 4 + L1 * L2 * c2)
    return np.array([[m11, m12], [m12, m22]])


def arm_rhs(q, v, tau):
    """tau - (dM/dt) v + 1/2 d(v^T M v)/dq - dV/dq: M depends on theta2 only."""
    s2 = math.sin(q[1])
    dM = np.array([[-M2 * L1 * L2 * s2, -M2 * L1 * L2 * s2 / 2], [-M2 * L1 * L2 * s2 / 2, 0.0]])   # dM/dtheta2
    c1, c12 = math.cos(q[0]), math.cos(q[0] + q[1])
    dV = G_ARM * np.array([M1 * L1 / 2 * c1 + M2 * (L1 * c1 + L2 / 2 * c12), M2 * L2 / 2 * c12])
    return np.asarray(tau) - v[1] * dM @ v + np.array([0.0, 0.5 * v @ dM @ v]) - dV


def tip(q):
    a = q[0] + q[1]
    return np.array([L1 * math.cos(q[0]) + L2 * math.cos(a), L1 * math.sin(q[0]) + L2 * math.sin(a)])


def tip_jacobian(q):
    """d(x, y)/d(theta1, theta2)."""
    a = q[0] + q[1]
    return np.array([[-L1 * math.sin(q[0]) - L2 * math.sin(a), -L2 * math.sin(a)],
                     [L1 * math.cos(q[0]) + L2 * math.cos(a), L2 * math.cos(a)]])


def sliding_acceleration(q, v, tau):
    """The tip held on the ground y = 0: M a = rhs + W^T lambda with W a + (d2y/dq2)(v, v) = 0."""
    W = tip_jacobian(q)[1]
    Mi = np.linalg.inv(arm_mass(q))
    rhs = arm_rhs(q, v, tau)
    curv = -L1 * math.sin(q[0]) * v[0] ** 2 - L2 * math.sin(q[0] + q[1]) * (v[0] + v[1]) ** 2
    lam = -(W @ Mi @ rhs + curv) / (W @ Mi @ W)
    return Mi @ (rhs + W * lam), lam


def slide_to_wall(q0, v0, tau, x_w):
    """The tip sliding on the ground until x = x_w: the time, and (q, v) then."""
    def wall(t, y):
        return x_w - tip(y[:2])[0]
    wall.terminal = True
    sol = solve_ivp(lambda t, y: np.r_[y[2:], sliding_acceleration(y[:2], y[2:], tau)[0]], (0.0, 1.0),
                    np.r_[q0, v0], method="DOP853", rtol=1e-13, atol=1e-14, events=wall)
    assert sol.status == 1, "the tip does not reach the wall"
    y = sol.y_events[0][0]
    return sol.t_events[0][0], y[:2], y[2:]


def wall_impulse_only(q, v, e):
    """Moreau's law at the wall with the ground closed, when the ground takes no impulse: the
    velocity after it (the caller checks that the ground's normal velocity then leaves, W_g v+ >= 0,
    which makes P_g = 0 the solution of the impact LCP)."""
    J = tip_jacobian(q)
    w_wall = -J[0]                                  # gap x_w - x
    Mi = np.linalg.inv(arm_mass(q))
    P = -(1 + e) * (w_wall @ v) / (w_wall @ Mi @ w_wall)
    return v + Mi @ w_wall * P


def elbow_below(x):
    """Joint angles with the tip at (x, 0), link 1 below the ground line and link 2 coming up to
    the tip (only the tip touches in this model). l1 = l2: theta1 = -theta2 / 2."""
    t2 = math.acos((x * x - L1 ** 2 - L2 ** 2) / (2 * L1 * L2))
    return np.array([-t2 / 2, t2])


def arm_sliding_into_wall(x0, vx0, x_w, en, tau):
    """TwoLinkArm with its tip on the ground at x0 sliding at vx0 toward the wall at x_w, torques
    tau from a TorqueLog block."""
    q0 = elbow_below(x0)
    v0 = np.linalg.solve(tip_jacobian(q0), [vx0, 0.0])       # tip velocity along the ground
    params = dict(en=en, wall=True, x_w=x_w, theta10=q0[0], theta20=q0[1], omega10=v0[0], omega20=v0[1])
    return q0, v0, params


def run_arm(open_fmu, params, tau, stop, step):
    arm = FMUComponent("arm", open_fmu("TwoLinkArm"), params)
    log = TorqueLog(tau1=tau[0], tau2=tau[1])
    master = Master({"arm": arm, "log": BlockComponent("log", log)},
                    [Connection("log.tau1", "arm.tau1", "connections[0]"),
                     Connection("log.tau2", "arm.tau2", "connections[1]")], step,
                    record=["arm.omega1", "arm.omega2", "arm.omega1_pre", "arm.omega2_pre", "arm.x", "arm.vy",
                            "arm.on_ground", "arm.closed_wall", "arm.energy"])
    return master.run(0.0, stop), log


def test_impact_closing_and_detachment_at_one_instant_on_two_contacts(open_fmu):
    """The arm's tip slides on the ground (closed) into the wall (e_n = 0) with the torques pushing
    it on: the wall's impulse alone stops the tip's x velocity and lifts it off the ground (the
    ground takes no impulse), the contact LCP then closes the wall and lets the ground go. Three
    kernel events, two contacts, one instant: impact on the wall, contact closed on the wall,
    detachment on the ground; one event point, one call of the block with all three."""
    # fails if the master splits an instant's events (one event point or one Block.event call per
    # event: more than two samples, or three calls), drops or duplicates them (e.g. StepReport.later
    # built as found["first"] + found["last"] without the t_last != t_first test: six events), or
    # if the kernel forgets the masks of earlier kinds at the same instant (record_event clearing
    # first_contacts) or no longer settles the contacts after an impact (impact() without
    # decide_contacts: no closing, no detachment)
    x0, vx0, x_w, tau = 0.5, 1.0, 0.51, (6.0, -5.0)
    q0, v0, params = arm_sliding_into_wall(x0, vx0, x_w, 0.0, tau)
    t_hit, q, v_minus = slide_to_wall(q0, v0, tau, x_w)
    v_plus = wall_impulse_only(q, v_minus, 0.0)
    lift = tip_jacobian(q)[1] @ v_plus
    assert lift > 0.05                                    # so P_ground = 0 is the impact LCP's answer
    assert sliding_acceleration(q, v_minus, tau)[1] > 0.5    # the ground held up to the impact

    r, log = run_arm(open_fmu, params, tau, stop=0.03, step=0.02)
    arm_events = [e for e in r.events if e.component == "arm"]
    assert sorted((e.kind, e.contact) for e in arm_events) == sorted(
        [(EventKind.IMPACT, "wall"), (EventKind.CLOSED, "wall"), (EventKind.DETACHED, "ground")])
    t_ev = arm_events[0].t
    assert all(e.t == t_ev for e in arm_events)
    assert abs(t_ev - t_hit) <= 1e-12, (t_ev, t_hit)
    # the block: once at the start, once with the three events
    assert [t for t, _ in log.calls] == [0.0, t_ev]
    assert sorted(log.calls[1][1]) == sorted(arm_events)
    # exactly two samples at t_ev: before (pre-impact velocities) and after
    rows = np.flatnonzero(r.time == t_ev)
    assert list(r.side[rows]) == [-1, 1] and list(r.held[rows]) == [True, False]
    before, after = rows
    np.testing.assert_allclose([r["arm.omega1"][before], r["arm.omega2"][before]], v_minus, rtol=0, atol=1e-12)
    np.testing.assert_allclose([r["arm.omega1"][after], r["arm.omega2"][after]], v_plus, rtol=0, atol=1e-12)
    assert abs(r["arm.vy"][after] - lift) <= 1e-12
    assert (r["arm.on_ground"][after], r["arm.closed_wall"][after]) == (0, 1)
    assert r.connection_mismatch() is None


def test_an_elastic_wall_impact_lifts_the_tip_off_the_ground(open_fmu):
    """The same slide without torques and with e_n = 1: the wall's impulse (the ground takes none)
    lifts the tip off the ground at 0.16 m/s. Moreau's law: the ground contact opens at the impact
    (a detachment at the same instant) and the kinetic energy is kept."""
    # failed before the kernel released a closed contact that an impact sets leaving: no detachment,
    # the tip's vertical velocity projected to 0 and 0.082 J of 1.87 J of kinetic energy lost
    x0, vx0, x_w, tau = 0.6, 1.0, 0.61, (0.0, 0.0)
    q0, v0, params = arm_sliding_into_wall(x0, vx0, x_w, 1.0, tau)
    t_hit, q, v_minus = slide_to_wall(q0, v0, tau, x_w)
    v_plus = wall_impulse_only(q, v_minus, 1.0)
    lift = tip_jacobian(q)[1] @ v_plus
    assert lift > 0.1
    r, _ = run_arm(open_fmu, params, tau, stop=0.015, step=0.01)
    arm_events = [e for e in r.events if e.component == "arm"]
    assert sorted((e.kind, e.contact) for e in arm_events) == sorted(
        [(EventKind.IMPACT, "wall"), (EventKind.DETACHED, "ground")])
    assert all(abs(e.t - t_hit) <= 1e-12 for e in arm_events)
    after = np.flatnonzero(r.time == arm_events[0].t)[-1]
    assert abs(r["arm.vy"][after] - lift) <= 1e-12
    # frictionless sliding without torque and an elastic impact: the energy of the start
    assert abs(r["arm.energy"][after] - r["arm.energy"][0]) <= 1e-12


def ground_rise(q, v, tau, lift):
    """How high the tip rises off the ground at `lift` m/s under the free acceleration at (q, v)."""
    W = tip_jacobian(q)[1]
    curvature = -L1 * np.sin(q[0]) * v[0] ** 2 - L2 * np.sin(q[0] + q[1]) * (v[0] + v[1]) ** 2
    acc = W @ np.linalg.solve(arm_mass(q), arm_rhs(q, v, tau)) + curvature
    assert acc < 0
    return lift ** 2 / (2 * -acc)


@pytest.mark.parametrize("factor", [1 - 1e-6, 1 + 1e-6])
def test_a_closed_contact_set_leaving_detaches_only_if_its_flight_rises_above_zeno_gap(open_fmu, factor):
    """The elastic wall impact of the sliding arm, with zeno_gap just below and just above the
    rise of the tip's flight off the ground (from the post-impact state, computed here): below, the
    ground detaches and the energy is kept; above, the flight is below resolution, the contact
    stays closed and the tip's normal velocity is projected away with its kinetic energy
    1/2 w+^2 / (W M^-1 W^T)."""
    # fails if the kernel detaches whatever the rise (no zeno_gap rule), or measures the rise with
    # the pre-impact velocities (24 % higher here: both factors would detach)
    x0, vx0, x_w, tau = 0.6, 1.0, 0.61, (0.0, 0.0)
    q0, v0, params = arm_sliding_into_wall(x0, vx0, x_w, 1.0, tau)
    t_hit, q, v_minus = slide_to_wall(q0, v0, tau, x_w)
    v_plus = wall_impulse_only(q, v_minus, 1.0)
    W = tip_jacobian(q)[1]
    lift = W @ v_plus
    params["zeno_gap"] = factor * ground_rise(q, v_plus, tau, lift)
    r, _ = run_arm(open_fmu, params, tau, stop=0.015, step=0.01)
    kinds = sorted((e.kind, e.contact) for e in r.events if e.component == "arm")
    after = np.flatnonzero(np.abs(r.time - t_hit) <= 1e-12)[-1]
    if factor < 1:
        assert kinds == sorted([(EventKind.IMPACT, "wall"), (EventKind.DETACHED, "ground")])
        assert abs(r["arm.vy"][after] - lift) <= 1e-12 and r["arm.on_ground"][after] == 0
        assert abs(r["arm.energy"][after] - r["arm.energy"][0]) <= 1e-12
    else:
        lost = 0.5 * lift ** 2 / (W @ np.linalg.solve(arm_mass(q), W))
        assert kinds == [(EventKind.IMPACT, "wall")]
        assert abs(r["arm.vy"][after]) <= 1e-12 and r["arm.on_ground"][after] == 1
        assert abs(r["arm.energy"][0] - r["arm.energy"][after] - lost) <= 1e-12


# ---------------------------------------------------------------- BouncingBall, both rows of an impact

H0, E, GBALL = 1.0, 0.8, 9.81


def drop_ball(fmus, fmi=2, push=None, stop=2.0, step=0.05):
    """BouncingBall (its FMI `fmi` FMU) dropped from H0, pushed by a block from its sampled h and v
    (by default SampledPush: no force before 0.5 s, after the first impact at 0.45 s)."""
    push = push or SampledPush()
    with FMU(fmu_path(fmus["BouncingBall"].parent, "BouncingBall", fmi)) as fmu:
        comps = {"ball": FMUComponent("ball", fmu, {"h0": H0, "e": E, "g": GBALL}),
                 "push": BlockComponent("push", push)}
        connections = [Connection("ball.h", "push.h", "connections[0]"), Connection("ball.v", "push.v", "connections[1]"),
                       Connection("push.F", "ball.F", "connections[2]")]
        master = Master(comps, connections, step, record=["ball.h", "ball.v", "ball.v_pre"])
        return master.run(0.0, stop), push


@pytest.mark.parametrize("fmi", [2, 3])
def test_both_samples_of_an_impact(fmus, fmi):
    """At every located impact of the ball, as FMI 2.0 (rolled back and stepped to it: v_pre) and as
    FMI 3.0 (returning early: the values read before event mode): the sample before it shows
    the flight's v_pre in closed form (-sqrt(2 g h0) at the first, at t = sqrt(2 h0 / g), then the
    flight under the held forces), the block's output and every input as they were on the previous
    sample; the sample after it shows h = 0, v = -e v_pre and the block's inputs equal to the
    ball's outputs."""
    # fails if the master records the sample before an event without the pre-impact velocities
    # (self._row(set(), rows[-1]): v there is -e v_pre), without the held-outputs branch for blocks
    # (push.F there is the block's output at the event time, k_t (t_ev - t_prev) away from what it
    # held), or exchanges before that sample (push.v there is the post-impact velocity); as FMI 3.0
    # also if the values before the event are not kept (pre_reader reading the current ones) or
    # are read after fmi3EnterEventMode's update (v there is -e v_pre)
    r, push = drop_ball(fmus, fmi)
    assert r.rollbacks == (0 if fmi == 3 else 3)
    impacts = [e.t for e in r.events if e.component == "ball" and e.kind == EventKind.IMPACT]
    assert len(impacts) == 3
    worst = dict.fromkeys(("t1", "v_pre", "h", "newton"), 0.0)
    for k, t_ev in enumerate(impacts):
        rows = np.flatnonzero(r.time == t_ev)
        assert list(r.side[rows]) == [-1, 1] and list(r.held[rows]) == [True, False]
        before, after = rows
        prev = before - 1
        assert r.time[prev] < t_ev and r.side[prev] == 0
        # the pre-impact velocity in closed form: free fall to the first impact, then the flight
        # from the previous impact's row after under the recorded force, held over each step (m = 1)
        if k == 0:
            worst["t1"] = abs(t_ev - math.sqrt(2 * H0 / GBALL))
            v_pre = -math.sqrt(2 * GBALL * H0)
        else:
            start = np.flatnonzero(r.time == impacts[k - 1])[-1]
            v_pre = r["ball.v"][start] + sum((r["ball.F"][j] - GBALL) * (r.time[j + 1] - r.time[j])
                                             for j in range(start, before))
        assert v_pre < -1.0
        # before: that velocity, what the block held, the inputs that acted
        worst["v_pre"] = max(worst["v_pre"], abs(r["ball.v"][before] - v_pre))
        assert r["push.F"][before] == r["push.F"][prev]
        for name in ("push.h", "push.v", "ball.F"):
            assert r[name][before] == r[name][prev], name
        # after: on the ground, Newton's law from the closed-form v_pre, and the block's inputs are
        # the ball's outputs there
        worst["h"] = max(worst["h"], abs(r["ball.h"][after]))
        worst["newton"] = max(worst["newton"], abs(r["ball.v"][after] + E * v_pre))
        assert r["push.h"][after] == r["ball.h"][after] and r["push.v"][after] == r["ball.v"][after]
        if k > 0:
            # the held-outputs branch matters here: the block's output at t_ev from the same inputs
            # is not what it held
            u_prev = {"h": r["push.h"][prev], "v": r["push.v"][prev]}
            assert abs(push.output(t_ev, u_prev)["F"] - r["push.F"][prev]) > 1e-3
    print(f"\nFMI {fmi}: " + ", ".join(f"{k} {x:.3g}" for k, x in worst.items()))
    # measured: 5.6e-17 s, 8.9e-16 m/s, 2.8e-16 m, 4.4e-16 m/s (velocities of 3-4 m/s: a few ulps)
    assert worst["t1"] <= 1e-15 and worst["v_pre"] <= 1e-14 and worst["h"] <= 1e-14 and worst["newton"] <= 1e-14


def test_connection_mismatch_fails_just_outside_its_bound(fmus):
    """None for the run of the ball; an input off by 1e-12 on the sample after an impact is that
    connection at that time, 1e-12 off; so is an input off by 1e-12 on the sample before an impact
    (it must be the one of the previous sample), and a block's output there (it must be what the
    block held)."""
    # fails if connection_mismatch compares with a tolerance (np.isclose, err > 1e-11 ...), skips
    # the samples after events, does not check the inputs on held samples (compares them with
    # themselves), or does not check the held outputs of blocks there
    r, _ = drop_ball(fmus)
    assert r.connection_mismatch() is None
    t_ev = next(e.t for e in r.events if e.component == "ball" and e.kind == EventKind.IMPACT)
    before, after = np.flatnonzero(r.time == t_ev)
    clean = r.values.copy()

    def mismatch_with(signal, row):
        """connection_mismatch() with one recorded value of `signal` raised by 1e-12."""
        r.values = clean.copy()
        r.values[row, r.names.index(signal)] += 1e-12
        t, connection, err = r.connection_mismatch()
        value = clean[row, r.names.index(signal)]
        assert t == t_ev and abs(err - 1e-12) <= 2 * np.spacing(max(abs(value), 1.0)) and err > 0.9e-12
        return connection

    assert mismatch_with("push.v", after) == "connections[1] (ball.v -> push.v)"
    assert mismatch_with("ball.F", before) == "connections[2] (push.F -> ball.F)"
    assert mismatch_with("push.F", before) == "connections[2] (push.F -> ball.F)"
