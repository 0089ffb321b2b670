"""Points served from the dense output, and steps replayed after a rollback.

The issue: "a communication point inside the last accepted step, with unchanged inputs, is served
from the dense output; a step retaken after a rollback to a state already stepped from, with the
same inputs, replays what was computed." Both are meant to be exact: the state at a point must not
depend on the communication grid, nor on whether a step was computed or replayed. And they are
meant to pay: the integrator's work must not grow with a finer grid, nor with the master's
rollbacks.

The plant is BouncingBall (e = 0.8, h0 = 1 m): 52 impacts, the k-th at the closed form of
tests/test_bouncing_ball.py, accumulating at t_inf = 4.0637 s, then rest. Communication points are
t_k = k T / n exactly (the step t_(k+1) - t_k is exact, so that t_k + step = t_(k+1)).
"""
from ctypes import c_longlong, c_void_p

import numpy as np
import pytest

from cosim.build import COUNTER_FLAGS, ROOT, build_model
from cosim.contract import KERNEL_COUNTERS
from cosim.fmu import FMU
from cosim.master import simulate_plant

G, E = 9.81, 0.8
STATE = ("h", "v", "v_pre", "lambda", "impacts", "t_event", "in_contact")
COUNTERS = [name for name, _ in KERNEL_COUNTERS]


def closed_form_impacts(e=E, h0=1.0, n=60):
    """Impact instants and the accumulation point (tests/test_bouncing_ball.py)."""
    t1 = np.sqrt(2 * h0 / G)
    v1 = e * G * t1
    flights = 2 * v1 * e ** np.arange(n - 1) / G
    return np.concatenate([[t1], t1 + np.cumsum(flights)]), t1 + 2 * v1 / (G * (1 - e))


def state(fmu):
    return tuple(fmu.get(n) for n in STATE)


def grid_run(path, n, T, every=None, stop_time=None):
    """doSteps 0 -> T in n steps with the stop time T (or stop_time) set; returns {t: state} at the
    whole seconds and the (impacts, t_event) after every step."""
    with FMU(path) as fmu:
        fmu.initialize(parameters={"e": E}, stop_time=stop_time or T)
        slave = fmu.slave
        vr_imp, vr_te = [fmu.variable("impacts").valueReference], [fmu.variable("t_event").valueReference]
        at, reports = {}, []
        for k in range(n):
            t0, t1 = k * T / n, (k + 1) * T / n
            slave.doStep(t0, t1 - t0)
            reports.append((slave.getInteger(vr_imp)[0], slave.getReal(vr_te)[0]))
            if t1 == int(t1):
                at[int(t1)] = state(fmu)
    return at, reports


GRIDS = {1e-4: 60000, 1e-3: 6000, 1e-2: 600, 0.1: 60, 1.0: 6, 6.0: 1}   # communication step: doSteps over 6 s


@pytest.fixture(scope="module")
def grid_runs(fmus):
    return {h: grid_run(fmus["BouncingBall"], n, 6.0) for h, n in GRIDS.items()}


def test_every_grid_reports_the_closed_form_impacts(grid_runs):
    # guards: the impact count and the time of the last event after every doStep, at every grid
    # from 1e-4 s to one doStep of 6 s: t_event is the closed-form instant of impact number
    # `impacts` (to 1e-12 s), or t_inf once the accumulation has closed the contact; 52 impacts
    t_k, t_inf = closed_form_impacts()
    for h, (_, reports) in grid_runs.items():
        worst = 0.0
        for impacts, t_event in reports:
            if impacts == 0:
                continue
            expected = t_inf if t_event > t_k[impacts - 1] + 1e-9 else t_k[impacts - 1]
            worst = max(worst, abs(t_event - expected))
        assert worst <= 1e-12, f"grid {h} s: an event off its closed form by {worst:.3g} s"
        assert reports[-1] == (52, pytest.approx(t_inf, abs=1e-12))


def test_the_state_at_whole_seconds_does_not_depend_on_the_grid(grid_runs):
    # guards: served points: the impact counts equal and the state (h, v, v_pre, lambda, t_event,
    # in_contact) equal to 1e-12 at t = 1 .. 6 s whatever the communication step
    ref, _ = grid_runs[1.0]
    for h, (at, _) in grid_runs.items():
        for t, s in at.items():
            assert s[STATE.index("impacts")] == ref[t][STATE.index("impacts")], (h, t)
            diff = max(abs(float(a) - float(b)) for a, b in zip(s, ref[t]))
            assert diff <= 1e-12, f"grid {h} s, t = {t} s: state off the 1 s grid's by {diff:.3g}"


def test_the_state_at_whole_seconds_is_the_same_bit_for_bit(grid_runs):
    # guards: the claim as made, exactness: serving from the dense output gives bit for bit what a
    # step ending at the point would, so every grid (one doStep of 6 s included) has the same state
    # at the common points
    ref, _ = grid_runs[1.0]
    for h, (at, _) in grid_runs.items():
        for t, s in at.items():
            differ = {n: (a, b) for n, a, b in zip(STATE, s, ref[t]) if a != b}
            assert not differ, f"grid {h} s, t = {t} s differs from the 1 s grid: {differ}"


def juggler2d_ramp_run(path, n, slope=-9.0, T=1.0):
    """Juggler2D, ball resting on the table (x = 0.2 m), torque u1 = slope t given in
    initialization mode (so that the first doStep already has its inputs unchanged), n doSteps
    over T with the stop time T; the state at every tenth of T."""
    names = ("x", "y", "vx", "vy", "theta", "omega", "lambda_face1", "closed_face1", "t_event")
    with FMU(path) as fmu:
        slave = fmu.slave
        slave.setupExperiment(startTime=0.0, stopTime=T)
        for name, value in {"x0": 0.2, "y0": 0.0}.items():
            fmu.set(name, value)
        slave.enterInitializationMode()
        fmu.set_input_derivative("u1", 1, slope)
        slave.exitInitializationMode()
        at = {}
        for k in range(n):
            t0, t1 = k * T / n, (k + 1) * T / n
            slave.doStep(t0, t1 - t0)
            if (k + 1) % (n // 10) == 0:
                at[(k + 1) // (n // 10)] = tuple(fmu.get(x) for x in names)
    return at


def test_a_ramp_with_persistent_contact_and_detachment_does_not_depend_on_the_grid(fmus):
    # guards: serving with inputs that move (a polynomial, unchanged from initialization on) and a
    # closed contact whose multiplier is watched: Juggler2D's ball resting on the table, u1 = -9 t,
    # detaches at 0.7067 s; grids of 0.1, 0.01 and 0.001 s give the same state at every tenth of a
    # second and the same detachment time, bit for bit. (Set after initialization instead, the
    # first doStep sees changed inputs and cuts its step at its end: the grids then differ by up to
    # 4e-11 m in x and 1e-11 s in the detachment time, as the rule "with unchanged inputs" allows.)
    runs = [juggler2d_ramp_run(fmus["Juggler2D"], n) for n in (10, 100, 1000)]
    assert runs[0] == runs[1] == runs[2]
    t_detach = runs[0][10][-1]
    assert 0.70 < t_detach < 0.71 and not runs[0][10][-2]          # detached, and in flight at 1 s


# ====================================================================== replay after a rollback

def test_a_split_retake_after_restore_is_the_straight_run_bit_for_bit(open_fmu):
    # guards: replay: from a restored state, stepping 0 -> 0.37 -> 1 s (and other splits, one of
    # them at the located impact instant as a master's rollback steps to it) ends in the state of
    # the straight doStep 0 -> 1 s, bit for bit; also across the accumulation (0 -> 5 s)
    ball = open_fmu("BouncingBall")
    ball.initialize(parameters={"e": E}, stop_time=10.0)
    s0 = ball.get_state()
    ball.step(0.0, 1.0)
    straight = state(ball)
    t1 = ball.get("t_event")                       # the located first impact

    def retaken(split, end):
        """The state at `end` stepped from the restored s0 through the points of `split`."""
        ball.set_state(s0)
        points = [0.0] + split + [end]
        for a, b in zip(points, points[1:]):
            ball.step(a, b - a)
        return state(ball)

    for split in ([0.37], [t1], [0.2, t1, 0.6, 0.9], [0.1 * k for k in range(1, 10)]):
        assert retaken(split, 1.0) == straight, split
    straight5 = retaken([], 5.0)
    t_inf = closed_form_impacts()[1]
    for split in ([4.0], [4.06, t_inf, 4.5], [1.0, 2.0, 3.0, 4.0]):
        assert retaken(split, 5.0) == straight5, split
    ball.free_state(s0)


@pytest.mark.parametrize("change", ["value", "derivative"])
def test_no_replay_when_the_inputs_changed(open_fmu, change):
    # guards: replay keyed on the inputs: restored to t = 0 and given another input (F = 2 N, or
    # dF/dt = 3 N/s), the run differs from the recorded one and equals, bit for bit, a fresh
    # instance given the same input (no recorded step was used)
    ball = open_fmu("BouncingBall")
    ball.initialize(parameters={"e": E}, stop_time=10.0)
    s0 = ball.get_state()
    ball.step(0.0, 0.37)
    ball.step(0.37, 0.63)
    recorded = state(ball)

    def give(fmu):
        if change == "value":
            fmu.set("F", 2.0)
        else:
            fmu.set_input_derivative("F", 1, 3.0)
    ball.set_state(s0)
    give(ball)
    ball.step(0.0, 0.37)
    ball.step(0.37, 0.63)
    changed = state(ball)
    fresh = open_fmu("BouncingBall", instance_name="fresh")
    fresh.initialize(parameters={"e": E}, stop_time=10.0)
    give(fresh)
    fresh.step(0.0, 0.37)
    fresh.step(0.37, 0.63)
    assert changed == state(fresh)
    assert changed[STATE.index("h")] != recorded[STATE.index("h")]
    assert abs(changed[STATE.index("t_event")] - recorded[STATE.index("t_event")]) > 1e-3   # the impact moved
    ball.free_state(s0)


# ====================================================================== the counts

@pytest.fixture(scope="module")
def counter_ball(tmp_path_factory):
    """BouncingBall built with the kernel's counters (cosim_counters), into a temporary folder."""
    out = tmp_path_factory.mktemp("counters")
    fmu, _ = build_model(ROOT / "plant_src" / "bouncing_ball", out, build_root=out / "b", extra_flags=COUNTER_FLAGS)
    return fmu


def counters(fmu):
    buf = (c_longlong * len(COUNTERS))()
    n = fmu.slave.dll.cosim_counters(c_void_p(fmu.slave.component), buf, len(COUNTERS))
    assert n == len(COUNTERS)
    return dict(zip(COUNTERS, buf[:]))


def counted_grid(path, n, T):
    """A fresh counter-build instance stepped 0 -> T in n doSteps (stop time T): its counters and
    final state."""
    with FMU(path) as fmu:
        fmu.initialize(parameters={"e": E}, stop_time=T)
        slave = fmu.slave
        for k in range(n):
            t0, t1 = k * T / n, (k + 1) * T / n
            slave.doStep(t0, t1 - t0)
        return counters(fmu), state(fmu)


def test_counter_build_computes_what_the_shipped_build_does(fmus, counter_ball):
    # guards: the counts below describe the shipped binary: the counter build's state after 10
    # doSteps of 1 s equals the normal build's bit for bit
    _, counted_state = counted_grid(counter_ball, 10, 10.0)
    with FMU(fmus["BouncingBall"]) as fmu:
        fmu.initialize(parameters={"e": E}, stop_time=10.0)
        for k in range(10):
            fmu.step(float(k), 1.0)
        assert state(fmu) == counted_state


@pytest.mark.parametrize("T, steps", [(10.0, [1e-4, 1e-3, 1e-2, 0.1, 1.0]), (1.0, [1e-5])])
def test_a_finer_grid_costs_at_most_twice_the_steps_of_one_doStep(counter_ball, T, steps):
    # guards: serving from the dense output pays: accepted integrator steps over the horizon at
    # every communication step are at most 2x those of one doStep over it (reached: 1.25x at
    # c4b71bc, 81 against 65 over 10 s; 1.0x at 292b00a; 1.0x over 1 s); the points inside a step are
    # served (at 1e-4 s over 10 s, 99995 of 100000), and no trial is replayed (no rollback here).
    # 1e-5 s over 1 s only (1e5 doSteps; over 10 s they would take ~5 s)
    one, _ = counted_grid(counter_ball, 1, T)
    for h in steps:
        n = round(T / h)
        c, _ = counted_grid(counter_ball, n, T)
        # the target is 2x; what is reached is the same steps as one doStep (the step
        # sequence no longer depends on the grid), so that is asserted, with 2 steps of slack
        assert c["accepted"] <= 2 * one["accepted"] and c["accepted"] <= one["accepted"] + 2, (h, c, one)
        assert c["trials"] <= one["trials"] + 2, (h, c, one)
        assert c["replayed"] == 0
        assert c["served"] >= n - 10, (h, c)     # all but the points at a step's end or an event (5 measured)


@pytest.mark.parametrize("h", [1.0, 0.1])
def test_rollbacks_of_the_master_cost_no_right_hand_sides(counter_ball, h):
    # guards: replay pays: the master with event location (simulate_plant, a rollback to every
    # impact) at communication steps of 1 s and 0.1 s over 10 s evaluates the right-hand side at
    # most 1.5x as often as plain fixed-grid doSteps at the same step without rollback (reached:
    # 1.0x); the retaken steps are replayed, not computed
    plain, plain_state = counted_grid(counter_ball, round(10.0 / h), 10.0)
    with FMU(counter_ball) as fmu:
        fmu.initialize(parameters={"e": E}, stop_time=10.0)
        r = simulate_plant(fmu, 10.0, h)
        c = counters(fmu)
        final = state(fmu)
    assert r.rollbacks >= 52 and r["impacts"][-1] == 52
    assert c["rhs"] <= 1.5 * plain["rhs"], (c, plain)            # the target
    assert c["rhs"] <= plain["rhs"] + 15, (c, plain)             # reached: at most 12 more
    assert c["trials"] <= plain["trials"] + 2, (c, plain)
    assert c["replayed"] >= r.rollbacks
    # and the master's run ends where plain stepping does
    assert final[STATE.index("impacts")] == plain_state[STATE.index("impacts")]
    assert abs(final[STATE.index("t_event")] - plain_state[STATE.index("t_event")]) <= 1e-12


def test_a_retake_after_restore_is_replayed_and_a_changed_input_is_computed(counter_ball):
    # guards: the counters of (b): the split retake 0 -> 0.37 -> 1 s after a restore computes no
    # trial and no right-hand side (every step replayed), and after an input change replays none
    with FMU(counter_ball) as fmu:
        fmu.initialize(parameters={"e": E}, stop_time=10.0)
        s0 = fmu.get_state()
        fmu.step(0.0, 1.0)
        first = counters(fmu)
        fmu.set_state(s0)
        fmu.step(0.0, 0.37)
        fmu.step(0.37, 0.63)
        retake = {k: v - first[k] for k, v in counters(fmu).items()}
        assert retake["trials"] == 0 and retake["rhs"] == 0
        assert retake["replayed"] == retake["accepted"] == first["accepted"] > 0
        fmu.set_state(s0)
        fmu.set("F", 2.0)
        before = counters(fmu)
        fmu.step(0.0, 1.0)
        changed = {k: v - before[k] for k, v in counters(fmu).items()}
        assert changed["replayed"] == 0 and changed["trials"] > 0
        fmu.free_state(s0)
