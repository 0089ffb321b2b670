"""The master's FMI 3.0 path: components that return early at their events (event mode) instead of
save, roll back and step again.

Two independent paths must agree: each scenario's `fmi3` variant (its FMUs' FMI 3.0 builds) and its
FMI 2.0 run (rollback to every located event): the same events, at the same times to 1e-12 s, with
every check of the scenario holding, and no rollback at all in the FMI 3.0 run. The rows on both
sides of each event come from two mechanisms (the FMI 2.0 plant's `<v>_pre` outputs, the FMI 3.0
FMU's values read before fmi3EnterEventMode) and must agree too; on the bouncing ball they are
checked against the closed form.
"""
import math

import numpy as np
import pytest

from cosim.contract import EventKind
from cosim.master import AFTER, BEFORE
from cosim.scenario import Scenario

from conftest import ball_impact_time, ball_scenario, foreign_ball_scenario, write_scenario

SCENARIOS = ["billiard_pentagon", "juggler1d_deadbeat", "arm_cyclic_pdplus"]


@pytest.fixture(scope="module")
def runs(fmus):
    out = {}
    for name in SCENARIOS:
        path = f"scenarios/{name}.toml"
        fmi3 = Scenario(path, "fmi3")
        out[name] = (Scenario(path).run(), fmi3.run(), fmi3)
    return out


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_fmi3_variant_holds_every_check_without_a_rollback(runs, name):
    fmi2, fmi3, scenario = runs[name]
    failed = [str(c) for c in scenario.evaluate(fmi3) if not c.passed]
    assert failed == []
    assert fmi3.rollbacks == 0 and fmi2.rollbacks > 0
    assert len(fmi3.events) > 8


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_fmi3_events_are_the_fmi2_ones_to_1e_12(runs, name):
    fmi2, fmi3, _ = runs[name]
    assert [(e.component, e.kind, e.contact) for e in fmi3.events] == [(e.component, e.kind, e.contact) for e in fmi2.events]
    worst = max(abs(a.t - b.t) for a, b in zip(fmi2.events, fmi3.events))
    assert worst <= 1e-12, f"event times differ by {worst:.3g} s"


def test_both_rows_of_every_billiard_impact_agree_between_the_versions(runs):
    """The row before each impact shows the pre-impact velocity (FMI 2: v_pre; FMI 3: read before
    event mode), the row after it the post-impact one: equal in both runs (the FMI 2 one with the
    same C controller, its `fmu` variant), and the speed is kept (e = 1) while the normal component
    is reversed. Every other row is the same in both to 1e-12."""
    fmi3 = runs["billiard_pentagon"][1]
    fmi2 = Scenario("scenarios/billiard_pentagon.toml", "fmu").run()
    # the same points; an FMI 2 point at an event is the master's time of it, which may be an ulp from
    # the FMU's own (the step there ends at t + (t_event - t)), an FMI 3 one is lastSuccessfulTime
    assert np.array_equal(fmi2.side, fmi3.side)
    np.testing.assert_allclose(fmi3.time, fmi2.time, rtol=0, atol=4 * np.finfo(float).eps * 10)
    rows = fmi2.side != BEFORE
    for name in ("plant.x", "plant.y", "plant.vx", "plant.vy", "controller.ux", "controller.uy"):
        np.testing.assert_allclose(fmi3[name][rows], fmi2[name][rows], rtol=0, atol=1e-12)
    for result in (fmi2, fmi3):
        assert result.side is not None
    rows = {}
    for key, result in (("2", fmi2), ("3", fmi3)):
        impacts = result.event_times("plant")
        before, after = [], []
        for t in impacts:
            at = np.flatnonzero(np.abs(result.time - t) <= 1e-9)
            sides = result.side[at]
            before.append(at[sides == BEFORE][-1])
            after.append(at[sides == AFTER][-1])
        rows[key] = (np.array(before), np.array(after), result)
    (b2, a2, r2), (b3, a3, r3) = rows["2"], rows["3"]
    assert len(b2) == len(b3) == 12        # two in the transient, then one at each integer from 1 to 10
    for name in ("plant.vx", "plant.vy", "plant.x", "plant.y"):
        np.testing.assert_allclose(r3[name][a3], r2[name][a2], rtol=0, atol=1e-12)
    for name in ("plant.vx", "plant.vy"):
        np.testing.assert_allclose(r3[name][b3], r2[name][b2], rtol=0, atol=1e-12)
    # An impact within the coincidence (1e-9 s) before a time event is at that event's point (t = 3, 4
    # here). The row before it shows the positions at the impact in FMI 3 (read before event mode),
    # and in FMI 2 those at the point (the plant went on past the impact, its v_pre kept): they
    # differ by the speed times that interval, and by no more.
    gap = np.abs(r3.time[b3] - np.array(r3.event_times("plant")))
    speed = np.hypot(r2["plant.vx"][a2], r2["plant.vy"][a2])
    for name in ("plant.x", "plant.y"):
        assert np.all(np.abs(r3[name][b3] - r2[name][b2]) <= speed * gap + 1e-12)
    # the impact law on the FMI 3 rows, whose row before holds the position at the impact itself
    for r, b, a in ((r3, b3, a3),):
        x, y = r["plant.x"][b], r["plant.y"][b]
        vb = np.c_[r["plant.vx"][b], r["plant.vy"][b]]
        va = np.c_[r["plant.vx"][a], r["plant.vy"][a]]
        normal = np.c_[x, y] / np.hypot(x, y)[:, None]
        np.testing.assert_allclose(np.hypot(*va.T), np.hypot(*vb.T), rtol=1e-12)
        np.testing.assert_allclose(np.sum(va * normal, 1), -np.sum(vb * normal, 1), rtol=0, atol=1e-12)
        assert np.all(np.sum(vb * normal, 1) > 0.1)      # it was moving out, into the wall


G = 9.81


def test_the_ball_through_the_fmi3_master_against_the_closed_form(tmp_path, fmus):
    """BouncingBall (e = 0.8, h0 = 1) as FMI 3.0 through the master: every impact a point of its own
    at t_k = t_1 (1 + 2 e (1 - e^(k-1)) / (1 - e)), the row before with v = -e^(k-1) sqrt(2 g h0),
    the row after with +e^k sqrt(2 g h0); no rollback; the same times as the FMI 2.0 run."""
    r2, r3 = (write_scenario(tmp_path, ball_scenario("e = 0.8, h0 = 1.0", stop=3.0, step=0.01, fmi=v)).run() for v in (2, 3))
    e, v1 = 0.8, math.sqrt(2.0 * G)
    times = r3.event_times("ball")
    k = np.arange(1, len(times) + 1)
    assert len(times) == 6
    np.testing.assert_allclose(times, ball_impact_time(k, e, 1.0, G), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(times, r2.event_times("ball"))
    assert r3.rollbacks == 0 and r2.rollbacks == 6
    for j, t in enumerate(times):
        at = np.flatnonzero(r3.time == t)
        side = r3.side[at]
        assert list(side) == [BEFORE, AFTER]
        assert r3["ball.v"][at[0]] == pytest.approx(-e ** j * v1, abs=1e-12)
        assert r3["ball.v"][at[1]] == pytest.approx(e ** (j + 1) * v1, abs=1e-12)
        assert r3["ball.h"][at[0]] == pytest.approx(0.0, abs=1e-12)


def test_events_the_policy_steps_over_reach_the_point_after_them(tmp_path, fmus):
    """With min_interval longer than the flights, the FMI 3.0 FMU returns early at each impact and
    the master steps on without making it a point (as the FMI 2.0 run steps through it): every
    impact is logged at its closed-form time (the FMI 2.0 run, stepping through several, logs the
    first and last of each step, at the same times), and the grid points hold the same values."""
    r2, r3 = (write_scenario(tmp_path, ball_scenario("e = 0.5, h0 = 1.0", stop=3.0, step=0.25, fmi=v)
                             + "[events]\nmin_interval = 1.0\n").run() for v in (2, 3))
    impacts2, impacts3 = r2.event_times("ball"), r3.event_times("ball")
    e = 0.5
    k = np.arange(1, len(impacts3) + 1)
    np.testing.assert_allclose(impacts3, ball_impact_time(k, e, 1.0, G), rtol=0, atol=1e-12)
    assert len(impacts3) == r3["ball.impacts"][-1] > 10
    assert set(impacts2) <= set(impacts3) and len(impacts2) >= 4
    # the located ones are points; the others only logged
    points3 = set(r3.time[r3.side == AFTER])
    assert 0 < len(points3) < len(impacts3)
    grid = r3.side == 0
    np.testing.assert_allclose(r3["ball.h"][grid], r2["ball.h"][r2.side == 0], rtol=0, atol=1e-12)


def test_an_fmi_version_the_build_does_not_make_is_refused_with_a_sentence(tmp_path, fmus):
    from cosim.scenario_schema import ScenarioError
    text = ball_scenario("e = 0.8", fmi=4)
    with pytest.raises(ScenarioError, match=r"components.ball.fmi = 4: the FMI version of an FMU component, 2 or 3"):
        write_scenario(tmp_path, text)


TWO_BALLS = '''
connections = ["lift.F -> b.F"]
[scenario]
title = "two balls"
paper = "none: the closed form"
[time]
stop = {stop}
step = 0.01
[components.a]
fmu = "BouncingBall"
{fa}parameters = {{ e = 0.8, h0 = 1.0 }}
[components.b]
fmu = "BouncingBall"
{fb}parameters = {{ e = 0.8, h0 = {h0b!r} }}
[components.lift]
block = "{blocks}:Lifter"
parameters = {{ t_lift = {t_lift!r} }}
'''


@pytest.mark.parametrize("versions", [(2, 3), (3, 2), (3, 3)])
def test_two_plants_in_any_fmi_versions_give_the_fmi2_points(tmp_path, fmus, versions):
    """Ball a falls from 1 m; ball b starts at rest on the floor and is lifted off at t_lift (an
    event at a step's start, from new inputs), or falls from a height that strikes 5e-10 s after a
    (two events closer than the coincidence but of two components: two points). Every mix of FMI
    versions gives the points, events and rows of the FMI 2 + 2 run (to the ulps of event times)."""
    from pathlib import Path
    blocks = Path(__file__).parent / "blocks.py"
    t1 = math.sqrt(2.0 / G)
    for h0b, t_lift in ((0.0, 0.2555), (G / 2 * (t1 + 5e-10) ** 2, 10.0)):
        runs = []
        for fa, fb in ((2, 2), versions):
            text = TWO_BALLS.format(stop=0.6, h0b=h0b, t_lift=t_lift, blocks=blocks,
                                    fa="fmi = 3\n" if fa == 3 else "", fb="fmi = 3\n" if fb == 3 else "")
            runs.append(write_scenario(tmp_path, text).run())
        r2, r3 = runs
        assert [(e.component, e.kind) for e in r3.events] == [(e.component, e.kind) for e in r2.events]
        assert max(abs(a.t - b.t) for a, b in zip(r2.events, r3.events)) <= 1e-15
        assert list(r3.side) == list(r2.side)
        after = r2.side != BEFORE
        for name in ("a.h", "a.v", "b.h", "b.v"):
            np.testing.assert_allclose(r3[name][after], r2[name][after], rtol=0, atol=1e-12)
        assert r3.connection_mismatch() is None


def test_an_fmi_key_against_an_fmu_of_the_other_version_is_refused(tmp_path, fmus):
    from cosim.build import ROOT
    from cosim.scenario_schema import ScenarioError
    path = ROOT / "fmus" / "BouncingBall.fmu"
    text = ball_scenario("e = 0.8", fmi=3, fmu=str(path))
    with pytest.raises(ScenarioError, match=r"components.ball.fmi = 3, but .*BouncingBall.fmu is an FMI 2.0 FMU"):
        write_scenario(tmp_path, text).components()




def test_a_foreign_fmi3_fmu_with_indicators_is_bracketed_as_an_fmi2_one(tmp_path, fmus):
    """CompliantBall (its own RK4, none of our event outputs, no early return) in FMI 3.0: its
    declared indicator is bracketed by rollback as in FMI 2.0, the touchdown located within
    indicator_tol (1e-10 s) after sqrt(2 h0 / g) in both, and the crossings of the two runs the same
    to that tolerance."""
    r2 = write_scenario(tmp_path, foreign_ball_scenario()).run()
    r3 = write_scenario(tmp_path, foreign_ball_scenario(fmi=3)).run()
    t1 = math.sqrt(2 / G)
    c2 = [e.t for e in r2.events if e.kind == EventKind.CROSSING]
    c3 = [e.t for e in r3.events if e.kind == EventKind.CROSSING]
    assert len(c2) == len(c3) >= 1
    assert t1 <= c3[0] <= t1 + 1e-10 and t1 <= c2[0] <= t1 + 1e-10
    assert max(abs(a - b) for a, b in zip(c2, c3)) <= 1e-10
    assert r3.rollbacks >= 1 and r3.bracket_steps > 20
