"""Event points of the master in the corner cases found in review: time events on and near grid
points, at the start, an impact just after a time event, foreign FMUs, the accumulation policy,
pre-event samples, and independence of the order of the components."""

import numpy as np
import pytest

from cosim.build import ROOT
from cosim.scenario import Scenario
from conftest import blocks_scenario, write_scenario

G = 9.81


scenario = write_scenario

# a ball with e = 0.8 from 1 m: 52 impacts accumulating at t_inf = 9 sqrt(2/g)
ACCUMULATING_BALL = """
[scenario]
title = "a bouncing ball"
paper = "none: the closed form of BouncingBall"
[time]
stop = 6.0
step = STEP
[events]
min_interval = MIN
[components.ball]
fmu = "BouncingBall"
parameters = { e = 0.8 }
"""


CLOCKED_BALL = """
connections = ["ball.h -> clock.y"]
[scenario]
title = "a falling ball and a clock"
paper = "none: a closed form"
[time]
start = START
stop = STOP
step = STEP
[components.ball]
fmu = "BouncingBall"
parameters = { h0 = H0, e = 0.5 }
[components.clock]
block = "tests/blocks.py:Clock"
parameters = { times = TIMES }
"""


def clocked(tmp_path, start=0.0, stop=1.0, step=0.1, h0=100.0, times="[0.5]"):
    text = CLOCKED_BALL.replace("START", repr(start)).replace("STOP", repr(stop)).replace("STEP", repr(step))
    return scenario(tmp_path, text.replace("H0", repr(h0)).replace("TIMES", times))


def test_time_event_one_ulp_after_a_grid_point_is_delivered_once_at_its_time(tmp_path, fmus):
    """start 0.3, step 0.3: the 9th grid point is 2.9999999999999996, the event at 3.0."""
    sc = clocked(tmp_path, start=0.3, stop=3.6, step=0.3, times="[3.0]")
    master = sc.master()
    r = master.run(sc.start, sc.stop)
    clock = master.components["clock"].block
    assert [t for t, *_ in clock.seen] == [3.0]
    assert [(t, k) for t, c, k, _ in r.events] == [(3.0, "time")]


def test_time_event_at_the_start_time_is_an_event(tmp_path, fmus):
    sc = clocked(tmp_path, start=0.3, stop=1.5, times="[0.3, 1.0]")
    master = sc.master()
    r = master.run(sc.start, sc.stop)
    assert [t for t, *_ in master.components["clock"].block.seen] == [0.3, 1.0]
    assert r["clock.n"][-1] == 2


@pytest.mark.parametrize("offset", [-5e-10, 5e-10])
def test_impact_within_the_coincidence_of_a_time_event_is_one_event_point(tmp_path, fmus, offset):
    """The ball lands at t1 = sqrt(2/g); a time event at t1 +- 5e-10 s (coincidence 1e-9): either
    way the clock is called once, seeing the impact and its time event together."""
    t1 = np.sqrt(2 / G)
    sc = clocked(tmp_path, stop=0.6, step=0.1, h0=1.0, times=f"[{float(t1 + offset)!r}]")
    master = sc.master()
    r = master.run(sc.start, sc.stop)
    seen = master.components["clock"].block.seen
    assert len(seen) == 1
    t, events, y = seen[0]
    assert abs(t - t1) <= 1e-9 and {(e.component, e.kind) for e in events} == {("ball", "impact"), ("clock", "time")}
    assert np.sum(np.abs(r.time - t1) < 1e-9) == 2          # the samples before and after it


def test_pre_event_sample_at_a_time_event_keeps_the_velocity(tmp_path, fmus):
    """At a time event nothing jumps: the sample before it equals the one after."""
    r = clocked(tmp_path, times="[0.55]").run()
    i = np.flatnonzero(r.time == 0.55)
    assert list(r.side[i]) == [-1, 1]
    assert r["ball.v"][i[0]] == r["ball.v"][i[1]] == pytest.approx(-G * 0.55, abs=1e-12)


FOREIGN = """
[scenario]
title = "a compliant ball, located by its gap"
paper = "none: a closed form"
[time]
stop = STOP
step = STEP
[events]
indicators = { ball = { h = -1 } }
[components.ball]
fmu = "CompliantBall"
parameters = { k = 1e3, c = 2.0 }
"""


def test_foreign_fmu_crossing_is_an_event_point(tmp_path, fmus):
    sc = scenario(tmp_path, FOREIGN.replace("STOP", "0.6").replace("STEP", "0.05"))
    r = sc.run()
    t1 = np.sqrt(2 / G)
    crossings = [e.t for e in r.events if e.component == "ball" and e.kind == "crossing" and e.contact == "h"]
    assert len(crossings) == 1 and 0 <= crossings[0] - t1 <= 1e-9
    assert list(r.side[np.abs(r.time - crossings[0]) < 1e-15]) == [-1, 1]


def test_foreign_fmu_crossing_at_the_end_of_a_step_leaves_it_at_the_step_end(tmp_path, fmus):
    """The crossing falls within the coincidence of a step's end: no rollback, and the FMU must
    be where the master thinks it is (it was once left at a bisection midpoint)."""
    t1 = np.sqrt(2 / G)
    step = (t1 + 5e-10) / 9
    sc = scenario(tmp_path, FOREIGN.replace("STOP", repr(float(12 * step))).replace("STEP", repr(float(step))))
    r = sc.run()
    assert r.time[-1] == pytest.approx(12 * step)
    crossings = [e.t for e in r.events if e.kind == "crossing" and e.contact == "h"]
    assert len(crossings) == 1 and abs(crossings[0] - t1) < 1e-9


def test_accumulation_policy_locates_the_first_impacts_not_each(tmp_path, fmus):
    """min_interval: impacts closer than 0.05 s to the previous located event are stepped over;
    the accumulation still ends at t_inf (the FMU resolves it inside its steps)."""
    every = scenario(tmp_path, ACCUMULATING_BALL.replace("MIN", "0.0").replace("STEP", "0.01")).run()
    sparse = scenario(tmp_path, ACCUMULATING_BALL.replace("MIN", "0.05").replace("STEP", "0.01")).run()
    t_inf = 9 * np.sqrt(2 / G)
    for r in (every, sparse):
        assert r["ball.impacts"][-1] == 52 and abs(r["ball.t_event"][-1] - t_inf) < 1e-9
    located = lambda r: [t for t, _, k, _ in r.events if k == "impact"]
    assert len(located(every)) == 52
    assert 5 < len(located(sparse)) < 30 and sparse.rollbacks < every.rollbacks
    assert abs(located(sparse)[0] - np.sqrt(2 / G)) < 1e-12


def test_accumulation_policy_still_locates_where_the_contact_closes(tmp_path, fmus):
    t_inf = 9 * np.sqrt(2 / G)
    for step in ("0.01", "0.1"):
        r = scenario(tmp_path, ACCUMULATING_BALL.replace("MIN", "0.05").replace("STEP", step)).run()
        closed = [t for t, c, k, _ in r.events if k == "contact closed"]
        assert len(closed) == 1 and abs(closed[0] - t_inf) < 1e-9, step
        assert np.any(np.abs(r.time - t_inf) < 1e-9), step


def test_the_order_of_the_components_does_not_matter(fmus):
    text = (ROOT / "scenarios" / "juggler1d_deadbeat.toml").read_text()
    i, j = text.index("[components.plant]"), text.index("[components.controller]")
    k = text.index("[record]")
    swapped = text[:i] + text[j:k] + text[i:j] + text[k:]
    a = Scenario(ROOT / "scenarios" / "juggler1d_deadbeat.toml").run()
    path = ROOT / "build" / "juggler1d_swapped.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(swapped)
    b = Scenario(path).run()
    assert np.array_equal(a.time, b.time)
    np.testing.assert_array_equal(a["plant.y1"], b["plant.y1"])


LIFTED_BALL = blocks_scenario('"lift.F -> ball.F"', """
    [components.ball]
    fmu = "BouncingBall"
    parameters = { h0 = 0.0, e = 0.5 }
    [components.lift]
    block = "tests/blocks.py:Lifter"
    parameters = { t_lift = 0.5, F1 = 19.62, F2 = 29.43 }
    """)


@pytest.mark.parametrize("pre_events", [True, False])
def test_a_contact_that_new_inputs_open_is_an_event_at_that_communication_point(tmp_path, fmus, pre_events):
    """At the time event t = 0.5 the force becomes 2 m g: the contact opens at once, at the start
    of the next step. The block sees the detachment at 0.5 itself and answers with 3 m g, so the
    flight is h = (F2/m - g)(t - 0.5)^2 / 2 = g (t - 0.5)^2 exactly; one detachment logged, at 0.5;
    a sample before and one after at 0.5 (one only, the after, without pre-event samples)."""
    sc = scenario(tmp_path, LIFTED_BALL)
    master = sc.master()
    master.record_pre_events = pre_events
    r = master.run(sc.start, sc.stop)
    assert master.components["lift"].block.seen == [0.5]
    assert [(t, c, k) for t, c, k, _ in r.events if k != "time"] == [(0.5, "ball", "detachment")]
    at = np.flatnonzero(r.time == 0.5)
    assert list(r.side[at]) == ([-1, 1] if pre_events else [1])
    assert r["lift.F"][at[-1]] == 29.43
    flying = r.time > 0.5
    np.testing.assert_allclose(r["ball.h"][flying], G * (r.time[flying] - 0.5) ** 2, rtol=1e-12, atol=1e-15)
    assert np.all(r["ball.h"][r.time <= 0.5] == 0.0)
