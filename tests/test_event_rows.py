"""Both rows of an event against closed forms, through the FMI 2.0 path (the plant rolled back and
stepped to the event: every output y read from its `<y>_pre`, the value with the pre-impact
velocities, and the discrete outputs without one taken from the previous sample) and the FMI 3.0
one (the plant returning early: its values read before event mode).

A block's output: the row before an event shows what the block held since the last point (its law
at that point, from the inputs it sampled at the point before), the row after it the law at the
event from the inputs after the event: at an impact of the BouncingBall (h = 0, v = -e v_pre) and
at the block's own time event, inside a flight whose state is the closed form of a body under a
held force.

The arm's end effector (TwoLinkArm, scenarios/arm_cyclic_pdplus.toml: 85 impacts on the ground
under the PD+ supervisor): the row before each impact is the flight up to it (integrated here by
scipy from the previous row under the torques that acted), the row after it Newton's frictionless
impact law in the kinetic metric, written from the arm's Lagrangian in tests/arm_mechanics.py
(M(q), the ground's gap y(q) and its gradient row W):
    q'+ = q'- - (1 + e) M^-1 W^T (W q'-) / (W M^-1 W^T),  so  W q'+ = -e W q'-,
    J_t q'+ = J_t q'- - (1 + e) (J_t M^-1 W^T) (W q'-) / (W M^-1 W^T),
    T+ - T- = -(1 - e^2)/2 (W q'-)^2 / (W M^-1 W^T),
with e = e_n = 0.7, and e = 0 at the last impact of each accumulation: once the next bounce would
rise less than zeno_gap, the kernel sums the remaining bounces (a geometric series of flight times,
2 w+ / (|a| (1 - e)) in all) instead of simulating them, takes that impact as plastic (the tip's
normal velocity to 0) and holds the contact, reported closed at the accumulation point.
"""
import math

import numpy as np
import pytest

from arm_mechanics import E_N, frictionless_impact, flight, mass, potential, tip, tip_jacobian
from blocks import SampledPush, SwitchedPush
from conftest import E, GBALL, H0, drop_ball
from cosim.build import ROOT
from cosim.contract import Event, EventKind
from cosim.scenario import Scenario

# ---------------------------------------------------------------- a block's output on both rows

K_T, K_V, K_H, T_ON = (SampledPush.parameters[k] for k in ("k_t", "k_v", "k_h", "t_on"))
T_SWITCH, C1 = (SwitchedPush.parameters[k] for k in ("t_switch", "c1"))   # inside the first flight after the impact at 0.45 s


def push_law(t, h, v, switched=True):
    """The force of SampledPush at t from the inputs (h, v): 0 before t_on, then
    k_t (t - t_on) - k_v v + k_h h; SwitchedPush's (`switched`) c1 more from t_switch on."""
    return (0.0 if t < T_ON else K_T * (t - T_ON) - K_V * v + K_H * h) + (C1 if switched and t >= T_SWITCH else 0.0)


@pytest.mark.parametrize("fmi", [2, 3])
def test_a_blocks_output_before_and_after_its_time_event(open_fmu, fmi):
    """At t_switch (a time event of the block, the ball in flight): two rows; the one before shows
    the force the block held since the grid point before (its law there, from the inputs sampled at
    the point before that) and the ball's flight under it, v = v_j + (F - g) tau,
    h = h_j + v_j tau + (F - g) tau^2 / 2 (m = 1); the one after, the same ball and the law at
    t_switch from it with the new offset; the next point, the law there from the inputs sampled at
    the event."""
    # fails if the row before shows the block's output at the event (the held-outputs branch
    # disabled: its law at t_switch, k_t (t_switch - t_j) away), if the block's output after the
    # event is not computed again from the post-event inputs (the output computed before its
    # reaction: no c1), or if an exchange precedes the row before (ball.F there is the new force)
    r, _ = drop_ball(open_fmu, fmi, SwitchedPush())
    assert Event(T_SWITCH, "push", EventKind.TIME) in r.events
    at = np.flatnonzero(r.time == T_SWITCH)
    assert list(r.side[at]) == [-1, 1] and list(r.held[at]) == [True, False]
    before, after = at
    prev = before - 1
    assert r.side[prev] == 0 and abs(r.time[prev] - 0.8) <= 1e-15 and r.side[prev - 1] == 0
    F, h, v = r["push.F"], r["ball.h"], r["ball.v"]
    # before: the output held since the last point, what acted on the ball
    held = push_law(r.time[prev], h[prev - 1], v[prev - 1])
    assert abs(F[prev] - held) <= 1e-15 and F[before] == F[prev] and r["ball.F"][before] == F[prev]
    tau = T_SWITCH - r.time[prev]
    v_flight = v[prev] + (F[prev] - GBALL) * tau
    h_flight = h[prev] + v[prev] * tau + (F[prev] - GBALL) * tau ** 2 / 2
    err_v, err_h = abs(v[before] - v_flight), abs(h[before] - h_flight)
    # after: the ball as it was (no event of its own), the law at t_switch from it, with c1
    assert (h[after], v[after]) == (h[before], v[before])
    assert (r["push.h"][after], r["push.v"][after]) == (h[after], v[after])
    err_after = abs(F[after] - push_law(T_SWITCH, h[after], v[after]))
    assert r["ball.F"][after] == F[after] and abs(F[after] - F[before]) > C1 / 2
    # the next point: the law there from the inputs sampled at the event point
    nxt = after + 1
    assert r.side[nxt] == 0 and abs(r.time[nxt] - 0.85) <= 1e-15
    err_next = abs(F[nxt] - push_law(r.time[nxt], h[after], v[after]))
    print(f"\nFMI {fmi}: flight v {err_v:.3g} m/s, h {err_h:.3g} m; law after {err_after:.3g} N, next {err_next:.3g} N")
    # measured: 0, 1.1e-16 m, 0, 0 (a few ulps of forces of 1-3 N allowed)
    assert err_v <= 1e-14 and err_h <= 1e-14 and err_after <= 1e-14 and err_next <= 1e-14


@pytest.mark.parametrize("fmi", [2, 3])
@pytest.mark.parametrize("push", [SampledPush, SwitchedPush])
def test_both_rows_of_each_ball_impact(open_fmu, push, fmi):
    """At every located impact of the ball pushed by the block, as FMI 2.0 (rolled back and stepped
    to it: 3 rollbacks) and as FMI 3.0 (returning early: the values read before event mode, none):
    the row before shows the flight's v_pre in closed form (-sqrt(2 g h0) at the first, at
    t = sqrt(2 h0 / g), then the flight under the forces held over each step from the previous
    impact's row after), the force the block held since the previous point (its law there, from
    the inputs sampled at the point before) and every input as on the previous row; the row after
    shows h = 0, v = -e v_pre (Newton's law), the block's inputs equal to the ball's outputs and the
    block's law at the impact from the post-impact ball."""
    # fails if the master records the row before an event without the pre-impact velocities
    # (self._row(set(), rows[-1]): v there is -e v_pre; the kernel's v_pre taken after the impact),
    # without the held-outputs branch for blocks (push.F there is the block's law at the impact,
    # k_t (t_ev - t_prev) away from what it held), or exchanges before that row (push.v there is
    # the post-impact velocity), if the block's output after it comes from the pre-impact inputs;
    # as FMI 3.0 also if the values before the event are not kept (pre_reader reading the current
    # ones) or are read after fmi3EnterEventMode's update (v there is -e v_pre)
    switched = push is SwitchedPush
    r, _ = drop_ball(open_fmu, fmi, push())
    assert r.rollbacks == (0 if fmi == 3 else 3)
    impacts = r.event_times("ball", EventKind.IMPACT)
    assert len(impacts) == 3
    F, h, v = r["push.F"], r["ball.h"], r["ball.v"]
    worst = dict.fromkeys(("t1", "held", "v_pre", "h", "newton", "law_after"), 0.0)
    for k, t in enumerate(impacts):
        at = np.flatnonzero(r.time == t)
        assert list(r.side[at]) == [-1, 1] and list(r.held[at]) == [True, False]
        before, after = at
        prev = before - 1
        assert r.time[prev] < t and r.side[prev] == 0
        # before: what the block held (its law at the previous point), the inputs that acted
        assert F[before] == F[prev] and r["ball.F"][before] == F[prev]
        for name in ("push.h", "push.v", "ball.F"):
            assert r[name][before] == r[name][prev], name
        worst["held"] = max(worst["held"], abs(F[prev] - push_law(r.time[prev], h[prev - 1], v[prev - 1], switched)))
        if t > T_ON:         # the held-outputs branch matters: the block's law at the impact is not what it held
            assert abs(F[before] - push_law(t, h[prev], v[prev], switched)) > 1e-3
        # the pre-impact velocity in closed form: free fall to the first impact, then the flight
        # from the previous impact's row after under the recorded force, held over each step (m = 1)
        if k == 0:
            worst["t1"] = abs(t - math.sqrt(2 * H0 / GBALL))
            v_pre = -math.sqrt(2 * GBALL * H0)
        else:
            start = np.flatnonzero(r.time == impacts[k - 1])[-1]
            v_pre = v[start] + sum((r["ball.F"][j] - GBALL) * (r.time[j + 1] - r.time[j]) for j in range(start, before))
        assert v_pre < -1.0
        worst["v_pre"] = max(worst["v_pre"], abs(v[before] - v_pre))
        # after: on the ground, Newton's law, the block's inputs the ball's outputs, its law from them
        worst["h"] = max(worst["h"], abs(h[after]))
        worst["newton"] = max(worst["newton"], abs(v[after] + E * v_pre))
        assert r["push.h"][after] == h[after] and r["push.v"][after] == v[after]
        worst["law_after"] = max(worst["law_after"], abs(F[after] - push_law(t, 0.0, -E * v_pre, switched)))
    print(f"\nFMI {fmi}, {push.__name__}: " + ", ".join(f"{k} {x:.3g}" for k, x in worst.items()))
    # measured (SampledPush, SwitchedPush): 5.6e-17 s; 0 N; 8.9e-16 m/s; 2.8e-16, 1.3e-16 m;
    # 4.4e-16, 1.3e-15 m/s; 2.2e-16, 6.7e-16 N (velocities of 3-4 m/s, forces of 1-3 N: a few ulps)
    assert worst["t1"] <= 1e-15 and worst["held"] <= 1e-15 and worst["v_pre"] <= 1e-14
    assert worst["h"] <= 1e-15 and worst["newton"] <= 1e-14 and worst["law_after"] <= 1e-14


# ---------------------------------------------------------------- the arm's end effector

ARM_IMPACTS, ACCUMULATIONS = 85, 4     # of the run, each accumulation ended by one plastic impact


@pytest.fixture(scope="module", params=[None, "fmi3"])
def arm_run(request, fmus):
    sc = Scenario(ROOT / "scenarios" / "arm_cyclic_pdplus.toml", request.param)
    sc.signals = sc.signals + ["arm.energy"]
    return request.param, sc.run()


def impact_rows(r):
    """(t, e, before, after) of every impact of the arm: e the restitution Newton's law takes there
    (0 at the last impact of an accumulation, which the contact's closing follows) and the rows on
    both sides of it (the row before - 1 is the one the step to it started from)."""
    arm = [e for e in r.events if e.component == "arm"]
    out = []
    for i, ev in enumerate(arm):
        if ev.kind != EventKind.IMPACT:
            continue
        following = next((x for x in arm[i + 1:] if x.t > ev.t), None)
        e = 0.0 if following is not None and following.kind == EventKind.CLOSED else E_N
        at = np.flatnonzero(r.time == ev.t)
        assert list(r.side[at]) == [-1, 1] and list(r.held[at]) == [True, False], ev
        out.append((ev.t, e, at[0], at[1]))
    return out


def joint(r, row):
    """The arm's joint angles q and velocities q' on a row."""
    return (np.array([r["arm.theta1"][row], r["arm.theta2"][row]]),
            np.array([r["arm.omega1"][row], r["arm.omega2"][row]]))


def test_the_row_before_each_arm_impact_is_the_flight_up_to_it(arm_run):
    """The row before each impact is the state of the flight from the previous row under the
    torques that acted (the block's held output, the plant's inputs there), integrated by scipy:
    q and q'- (not q'+), the tip on the ground and approaching it."""
    # fails if the row before shows the post-impact velocities (the master's row without the struck
    # plant, the kernel's v_pre taken after the impact, an FMI 3.0 snapshot lost or taken after
    # event mode's update), or the supervisor's output at the impact instead of the one it held
    variant, r = arm_run
    rows = impact_rows(r)
    assert len(rows) == ARM_IMPACTS and sum(e == 0.0 for _, e, *_ in rows) == ACCUMULATIONS
    err, on_ground = 0.0, 0.0
    for t, e, before, after in rows:
        prev = before - 1
        assert r.side[prev] != -1 and r["arm.on_ground"][prev] == 0 and r.time[prev] < t
        tau = np.array([r["arm.tau1"][before], r["arm.tau2"][before]])
        assert list(tau) == [r["arm.tau1"][prev], r["arm.tau2"][prev]] == [r["pd.tau1"][before], r["pd.tau2"][before]]
        assert [r["pd.tau1"][after], r["pd.tau2"][after]] == [r["arm.tau1"][after], r["arm.tau2"][after]]
        q_f, v_f = flight(*joint(r, prev), tau, r.time[prev], t)
        q, v_minus = joint(r, before)
        err = max(err, np.max(np.abs(np.r_[q - q_f, v_minus - v_f])))
        on_ground = max(on_ground, abs(tip(q)[1]))
        assert tip_jacobian(q)[1] @ v_minus < 0
    print(f"\n{'FMI 3' if variant else 'FMI 2'}: {len(rows)} impacts, the row before off the flight by {err:.3g}, tip off the ground by {on_ground:.3g} m")
    assert err <= 1e-14 and on_ground <= 1e-14      # measured: 2.2e-16, 1.7e-16 m


def test_both_rows_of_each_arm_impact_obey_the_frictionless_impact_law(arm_run):
    """Between the rows of each impact: q the same, q'+ the closed form from q'-, so W q'+ = -e W q'-,
    the tip's tangential velocity and the kinetic energy as the law says; the tip velocity and the
    energy recorded after it are those of q'+, and before it those of q'- (FMI 2.0: from <y>_pre)."""
    # fails if either row shows the other side's velocities (the ratio W q'+ / W q'- is then -1 or
    # 1/e), or if the impact takes another restitution
    variant, r = arm_run
    worst = dict.fromkeys(("q'+", "W q'+", "J_t q'+", "T+ - T-", "tip v", "energy"), 0.0)
    rows = impact_rows(r)
    assert len(rows) == ARM_IMPACTS and sum(e == 0.0 for _, e, *_ in rows) == ACCUMULATIONS
    for t, e, before, after in rows:
        q, v_minus = joint(r, before)
        q_after, v_plus = joint(r, after)
        assert np.array_equal(q_after, q)
        law, tangential, loss = frictionless_impact(q, v_minus, e)
        J, M = tip_jacobian(q), mass(q)
        kinetic_minus, kinetic_plus = 0.5 * v_minus @ M @ v_minus, 0.5 * v_plus @ M @ v_plus
        worst["q'+"] = max(worst["q'+"], np.max(np.abs(v_plus - law)))
        worst["W q'+"] = max(worst["W q'+"], abs(J[1] @ v_plus + e * J[1] @ v_minus))
        worst["J_t q'+"] = max(worst["J_t q'+"], abs(J[0] @ v_plus - tangential))
        worst["T+ - T-"] = max(worst["T+ - T-"], abs(kinetic_plus - kinetic_minus + loss))
        # the tip's velocity and the energy, outputs of the plant, on both rows (FMI 2.0: <y>_pre)
        for row, velocity, kinetic in ((before, v_minus, kinetic_minus), (after, v_plus, kinetic_plus)):
            tip_v = np.array([r["arm.vx"][row], r["arm.vy"][row]])
            worst["tip v"] = max(worst["tip v"], np.max(np.abs(tip_v - J @ velocity)))
            worst["energy"] = max(worst["energy"], abs(r["arm.energy"][row] - kinetic - potential(q)))
    print(f"\n{'FMI 3' if variant else 'FMI 2'}: " + ", ".join(f"{k} {x:.3g}" for k, x in worst.items()))
    # measured: 1.1e-16 rad/s, 2.8e-17 and 4.9e-17 m/s, 1.4e-17 J, 6.9e-18 m/s, 0 J
    assert worst["q'+"] <= 1e-14 and worst["W q'+"] <= 2e-15 and worst["J_t q'+"] <= 2e-15
    assert worst["T+ - T-"] <= 1e-15 and worst["tip v"] <= 5e-16 and worst["energy"] <= 1e-14
