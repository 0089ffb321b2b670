"""Event points of the master, in numbers: several event kinds at one instant on two contacts of
one plant delivered together, and the record's connection check failing just outside its bound
(both samples of an impact, through the FMI 2.0 and the FMI 3.0 path: test_event_rows.py).

The arm's numbers are checked against its mechanics written from its Lagrangian in
tests/arm_mechanics.py (M(theta2), the potential of the two links, the end effector's
kinematics), integrated by scipy.
"""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from arm_mechanics import L1, L2, mass, normal_curvature, rhs, tip, tip_jacobian
from blocks import TorqueLog
from conftest import drop_ball
from cosim.components import BlockComponent, FMUComponent
from cosim.contract import EventKind
from cosim.master import Connection, Master

# ---------------------------------------------------------------- TwoLinkArm (tests/arm_mechanics.py)


def sliding_acceleration(q, v, tau):
    """The tip held on the ground y = 0: M a = rhs + W^T lambda with W a + (d2y/dq2)(v, v) = 0."""
    W = tip_jacobian(q)[1]
    Mi = np.linalg.inv(mass(q))
    force = rhs(q, v, tau)
    lam = -(W @ Mi @ force + normal_curvature(q, v)) / (W @ Mi @ W)
    return Mi @ (force + W * lam), lam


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
    Mi = np.linalg.inv(mass(q))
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
    acc = W @ np.linalg.solve(mass(q), rhs(q, v, tau)) + normal_curvature(q, v)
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
        lost = 0.5 * lift ** 2 / (W @ np.linalg.solve(mass(q), W))
        assert kinds == [(EventKind.IMPACT, "wall")]
        assert abs(r["arm.vy"][after]) <= 1e-12 and r["arm.on_ground"][after] == 1
        assert abs(r["arm.energy"][0] - r["arm.energy"][after] - lost) <= 1e-12


# ---------------------------------------------------------------- BouncingBall (both rows of its impacts: test_event_rows.py)


def test_connection_mismatch_fails_just_outside_its_bound(open_fmu):
    """None for the run of the ball; an input off by 1e-12 on the sample after an impact is that
    connection at that time, 1e-12 off; so is an input off by 1e-12 on the sample before an impact
    (it must be the one of the previous sample), and a block's output there (it must be what the
    block held)."""
    # fails if connection_mismatch compares with a tolerance (np.isclose, err > 1e-11 ...), skips
    # the samples after events, does not check the inputs on held samples (compares them with
    # themselves), or does not check the held outputs of blocks there
    r, _ = drop_ball(open_fmu)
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
