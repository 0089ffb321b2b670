"""The master's contract with its components, in numbers: a foreign FMU's indicator crossing and
a block's time events in one run, FMU states the caller owns, a record that shows the values that
acted, a block's outputs computed once per communication point, and a block that fails named
with the time and the connection it feeds.

Each test says in a comment why it fails on the code before the rewrite of the master, the
components and the event contract. The new exception cosim.errors.SimulationError is imported
inside the tests that need it, so that the others run without it.
"""
import math
import re

import numpy as np
import pytest

from blocks import Clock, Gain, Ramp, SampledGain
from conftest import write_scenario
from cosim.components import BlockComponent, FMUComponent
from cosim.contract import EventKind
from cosim.master import Connection, Master


def feedback_loop(open_fmu, h0: float, k: float, step: float, stop: float):
    """BouncingBall (e = 0.5) pushed by F = k h, h sampled by a SampledGain block; both ends of both
    connections recorded. Returns the master and its result."""
    comps = {"ball": FMUComponent("ball", open_fmu("BouncingBall"), {"h0": h0, "e": 0.5}),
             "gain": BlockComponent("gain", SampledGain(k=k))}
    connections = [Connection("ball.h", "gain.y", "connections[0]"), Connection("gain.u", "ball.F", "connections[1]")]
    master = Master(comps, connections, step, record=["ball.h", "gain.y", "gain.u", "ball.F"])
    return master, master.run(0.0, stop)


def test_indicator_crossing_and_time_events_in_one_run(open_fmu):
    """CompliantBall dropped from h0 crosses h = 0 at sqrt(2 h0 / g) (free fall: its RK4 is exact);
    the Clock's three time events, one of them 4.5 ms after the touchdown, are logged at their times."""
    # failed before this change: IndexError in FMUComponent.event_inside (master.py probes the coincidence after
    # a time event with {} as the indicator values before the probe step)
    h0, g, times = 1.0, 9.81, (0.123, 0.456, 0.789)
    ball = FMUComponent("ball", open_fmu("CompliantBall"), {"h0": h0, "g": g}, indicators={"h": -1},
                        indicator_tol=1e-10)
    master = Master({"ball": ball, "clock": BlockComponent("clock", Clock(times=times))}, [], 0.05,
                    record=["ball.h", "clock.n"])
    r = master.run(0.0, 0.8)
    crossings = [e for e in r.events if e.kind == EventKind.CROSSING]
    assert [(e.component, e.contact) for e in crossings] == [("ball", "h")]
    assert abs(crossings[0].t - math.sqrt(2 * h0 / g)) <= 1e-10
    clock_events = [(e.t, e.contact) for e in r.events if e.component == "clock" and e.kind == EventKind.TIME]
    assert clock_events == [(t, None) for t in times]
    assert r["clock.n"][-1] == 3


def test_states_are_snapshots_the_caller_owns(open_fmu):
    """A state taken at 0.1 s survives a second one taken at 0.3 s: each restores its own h, v."""
    # failed before this change: AssertionError, set_state(s1) gives h, v at 0.3 s (get_state returns the
    # component's one rollback buffer, which the second call overwrites); free_state is new
    ball = FMUComponent("ball", open_fmu("BouncingBall"))
    read = ball.reader(["h", "v"])
    ball.initialize(0.0)
    ball.step(0.0, 0.1)
    at_01, s1 = read(), ball.get_state()
    ball.step(0.1, 0.2)
    at_03, s2 = read(), ball.get_state()
    assert at_01 != at_03                      # the snapshots differ, so restoring one can fail
    ball.set_state(s1)
    assert read() == at_01
    ball.set_state(s2)
    assert read() == at_03
    ball.free_state(s1)
    ball.free_state(s2)


def test_recorded_block_output_is_the_input_it_applied(open_fmu):
    """F = -0.5 h with h sampled, on a ball dropped from 1 m that hits the floor near 0.44 s: at
    every row (grid points, both sides of the impact) the recorded gain.u is the ball's input F."""
    # failed before: gain.u and ball.F differed by up to 0.18 N at grid points (setting the sampled
    # input gain.y after ball.F was set threw the cached outputs away: the record showed k h(t), the
    # ball got k h(t - step)); fails again if a sampled write resets the block's outputs
    _, r = feedback_loop(open_fmu, h0=1.0, k=-0.5, step=0.1, stop=0.6)
    np.testing.assert_array_equal(r["gain.u"], r["ball.F"])
    assert [e.kind for e in r.events if e.component == "ball"] == [EventKind.IMPACT]


def test_block_outputs_are_computed_once_per_communication_point(open_fmu):
    """8 steps of 0.125 s, no event but the start (the ball starts 100 m up): output() once at each
    of the 8 points after the start, and twice at the start, an event point (before the blocks
    see the others' initial outputs, and after): 10 calls."""
    # failed before: 19 calls (1 at the start, 1 more after the start event, then 2 per step:
    # setting the sampled input gain.y threw the outputs computed for ball.F away and the record
    # computed them again); fails again if a sampled write resets the block's outputs
    n = 8
    master, r = feedback_loop(open_fmu, h0=100.0, k=-0.1, step=0.125, stop=1.0)
    assert len(r.time) == n + 1 and not any(e.component == "ball" for e in r.events)
    assert master.components["gain"].block.calls == n + 2


# step 1/7 s: the block first fails at 4/7 s, a time that shows whether 6 digits are printed
FAULTY = """
connections = ["faulty.force -> ball.F"]
[scenario]
title = "a controller that fails"
paper = "none"
[time]
stop = 1.0
step = 0.14285714285714285
[components.ball]
fmu = "BouncingBall"
parameters = { h0 = 100.0 }
[components.faulty]
block = "tests/blocks.py:BLOCK"
parameters = { t_fail = 0.5 }
"""
T_FAIL = 4 * 0.14285714285714285


def faulty_scenario(tmp_path, block: str):
    """The FAULTY scenario with the given block of tests/blocks.py."""
    return write_scenario(tmp_path, FAULTY.replace("BLOCK", block))


def shows_time(message: str, t: float) -> bool:
    """Whether the message prints t to at least 6 significant digits."""
    half_unit = 0.5 * 10.0 ** (math.floor(math.log10(abs(t))) - 5)
    numbers = re.findall(r"\d+\.\d+(?:[eE][-+]?\d+)?", message)
    return any(abs(float(x) - t) <= half_unit for x in numbers)


@pytest.mark.parametrize("block", ["RaisesAfter", "NaNAfter"])
def test_a_failing_block_stops_the_run_naming_it(tmp_path, fmus, block):
    # failed before this change: ImportError (no cosim.errors.SimulationError). Behind it: RaisesAfter's
    # ZeroDivisionError escapes the master bare; NaNAfter's NaN reaches the ball and fails as
    # FMUError "ball: fmi2SetReal failed: 'F' is nan ...", naming neither the block nor its output
    from cosim.errors import SimulationError
    sc = faulty_scenario(tmp_path, block)
    with pytest.raises(SimulationError) as info:
        sc.run()
    message = str(info.value)
    assert "faulty" in message and "force" in message, message
    assert shows_time(message, T_FAIL), message
    assert "connections[0]" in message or "faulty.force -> ball.F" in message, message


def test_cosim_run_reports_a_failing_block_in_one_line(tmp_path, fmus, capsys):
    # failed before this change: ZeroDivisionError, the block's exception escapes cosim.cli.main with its traceback
    from cosim.cli import main
    sc = faulty_scenario(tmp_path, "RaisesAfter")
    status = main(["run", str(sc.path)])
    err = capsys.readouterr().err
    assert status != 0
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "faulty" in err and shows_time(err, T_FAIL), err


def test_a_direct_input_is_set_before_anyone_reads_the_outputs_that_depend_on_it():
    """A ramp feeds a gain (direct feedthrough) that feeds a sampler, listed so that the sampler
    comes first: at every point the sampler receives the gain's output of that point, u = -2 t,
    and the sampler's own output is that of the previous point."""
    # failed when the order of the exchange came from the components: the gain's output reached
    # the sampler before the ramp had set the gain's input (one step late, 0.2 off)
    comps = {"sampler": BlockComponent("sampler", SampledGain(k=1.0)),
             "gain": BlockComponent("gain", Gain(k=1.0)),
             "ramp": BlockComponent("ramp", Ramp(a=0.0, b=2.0))}
    master = Master(comps, [Connection("ramp.u", "gain.y", "k0"), Connection("gain.u", "sampler.y", "k1")], 0.1)
    r = master.run(0.0, 0.5)
    assert np.allclose(r["sampler.y"], -2.0 * r.time, rtol=0, atol=1e-15)
    assert np.array_equal(r["sampler.u"][1:], r["sampler.y"][:-1])
    assert r.connection_mismatch() is None


@pytest.mark.parametrize("t1, dt, merged", [(0.3, 5e-13, True), (0.3, 1e-12, True), (0.1, 1e-12, True),
                                             (0.3, 1.01e-12, False), (0.1, 1.01e-12, False)])
def test_time_events_closer_than_the_time_resolution_are_one_event_point(t1, dt, merged):
    """Two clocks dt apart: within the master's resolution eps = 1e-12 s (this run), one event point
    at the first with both time events delivered there once, and no sample at the second; just
    outside it, two event points."""
    # failed when the later clock announced its event again after the point (a third event, an
    # extra sample), and when the merge and the filter of _plan rounded differently (at t1 = 0.1
    # the second clock's event was lost)
    t2 = t1 + dt
    comps = {"a": BlockComponent("a", Clock(times=(t1,))), "b": BlockComponent("b", Clock(times=(t2,)))}
    r = Master(comps, [], 0.1).run(0.0, 0.5)
    seen = [(e.t, e.component, e.kind) for e in r.events]
    if merged:
        assert seen == [(t1, "a", EventKind.TIME), (t1, "b", EventKind.TIME)]
        assert not np.any(r.time == t2) and np.sum(r.time == t1) == 2
        assert [c.block.n for c in comps.values()] == [1, 1]
    else:
        assert seen == [(t1, "a", EventKind.TIME), (t2, "b", EventKind.TIME)]
        assert np.sum(r.time == t1) == 2 and np.sum(r.time == t2) == 2


def test_a_state_refreshed_in_place_and_freed_twice_is_one_state(open_fmu):
    """get_state(reuse=s) refreshes s in place (the master keeps its states over a run); freeing a
    state twice returns it to the pool once: the next two states are two buffers."""
    ball = FMUComponent("ball", open_fmu("BouncingBall"), {"h0": 1.0, "g": 9.81})
    ball.initialize(0.0, 1.0)
    s1 = ball.get_state()
    ball.step(0.0, 0.1)
    h1 = ball.get("h")
    assert ball.get_state(s1) is s1 and s1.time == 0.1 and abs(h1 - (1.0 - 9.81 * 0.1 ** 2 / 2)) <= 1e-15
    ball.step(0.1, 0.1)
    ball.set_state(s1)
    assert ball.get("h") == h1
    ball.free_state(s1)
    ball.free_state(s1)
    a, b = ball.get_state(), ball.get_state()
    assert a is s1 and b is not a
    ball.release()
