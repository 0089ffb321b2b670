"""FMUComponent on the FMI 3.0 BouncingBall: early return at each impact, the values just before
it (read before Event Mode) and after it, against the closed form of the free flight between
Newton impacts, and against the FMI 2.0 FMU of the same sources stepped as the master steps it
(to the event it reported, after a rollback)."""
import math

import pytest

from cosim.build import ROOT, build_model, fmu_path
from cosim.components import QUIET, FMI3Component, FMUComponent
from cosim.contract import Event, EventKind
from cosim.errors import SimulationError
from cosim.fmu import FMU, FMUError

G, E, H0, M = 9.81, 0.8, 1.0, 1.0
V1 = math.sqrt(2 * G * H0)          # the speed at the first impact
T1 = math.sqrt(2 * H0 / G)          # the first impact
T2 = T1 + 2 * E * V1 / G            # the second: a flight up and down at E V1
TOL = 1e-13                         # 30 times the largest error measured against the closed form (3e-15)
PARAMETERS = {"e": E, "h0": H0, "g": G, "m": M}


@pytest.fixture(scope="module")
def ball_fmus(tmp_path_factory):
    """The BouncingBall's FMI 2.0 and FMI 3.0 FMUs, built from the same sources."""
    out = tmp_path_factory.mktemp("fmus")
    build_model(ROOT / "plant_src" / "bouncing_ball", out, build_root=out / "build")
    return {version: fmu_path(out, "BouncingBall", version) for version in (2, 3)}


@pytest.fixture
def ball(ball_fmus):
    """ball(version, **fmu_options) -> an initialized FMUComponent reading h and v at every point."""
    opened = []

    def _open(version, **options):
        comp = FMUComponent("ball", FMU(ball_fmus[version], instance_name=f"ball{len(opened)}", **options), PARAMETERS)
        comp.plan_reads(["h", "v"])
        comp.initialize(0.0, 10.0)
        opened.append(comp)
        return comp

    yield _open
    for comp in opened:
        comp.close()


def step_to_first_event(comp, t, h):
    """An FMI 2.0 step as the master takes it: the step, and where it reported an event inside it,
    a rollback and the step to that event."""
    saved = comp.get_state()
    report = comp.step(t, h)
    if report.later and report.later[0].t < t + h:
        comp.set_state(saved)
        report = comp.step(t, report.later[0].t - t)
    comp.free_state(saved)
    return report


def test_fmi3_returns_early_at_each_impact_with_the_values_before_and_after_it(ball):
    b = ball(3)
    assert isinstance(b, FMI3Component) and b.returns_early and b.can_interpolate_inputs
    before, after = b.pre_reader(["h", "v"]), b.reader(["h", "v"])
    energy_before, energy = b.pre_reader(["energy"]), b.reader(["energy"])     # energy: not planned until now
    report = b.step(0.0, 1.0)
    print(f"\nfirst impact: reached - T1 = {b.reached - T1:.3g} s, v before + V1 = {before()[1] + V1:.3g}, "
          f"v after - e V1 = {after()[1] - E * V1:.3g} m/s")
    assert abs(b.reached - T1) <= TOL
    assert report.at_start == () and report.later == (Event(b.reached, "ball", EventKind.IMPACT, "floor"),)
    (h_before, v_before), (h_after, v_after) = before(), after()
    assert abs(v_before + V1) <= TOL and abs(v_after - E * V1) <= TOL
    assert abs(h_before) <= TOL and h_after == h_before
    # both sides of the impact in the energy too: m g h0 before it, e^2 m g h0 after it
    assert abs(energy_before()[0] - M * G * H0) <= TOL and abs(energy()[0] - E * E * M * G * H0) <= TOL
    t1 = b.reached
    report = b.step(t1, 1.0)
    print(f"second impact: reached - T2 = {b.reached - T2:.3g} s, v before + e V1 = {before()[1] + E * V1:.3g}, "
          f"v after - e^2 V1 = {after()[1] - E * E * V1:.3g} m/s")
    assert abs(b.reached - T2) <= TOL
    assert report.later == (Event(b.reached, "ball", EventKind.IMPACT, "floor"),)
    assert abs(before()[1] + E * V1) <= TOL and abs(after()[1] - E * E * V1) <= TOL
    # a step shorter than the next flight (2 e^2 V1 / g = 0.58 s): to its end, no event, nothing before it
    t2 = b.reached
    assert b.step(t2, 0.1) is QUIET and b.reached == t2 + 0.1
    assert before() == after()
    tau = b.reached - t2
    assert abs(after()[1] - (E * E * V1 - G * tau)) <= TOL


def test_fmi2_stepped_to_its_events_after_a_rollback_reaches_the_same_instants(ball):
    b3, b2 = ball(3), ball(2)
    assert type(b2) is FMUComponent and not b2.returns_early
    names = ["h", "v"]
    read = {b: (b.pre_reader(names), b.reader(names)) for b in (b3, b2)}
    # the kernel locates, and applies, each impact the same way whether it returns before it
    # (FMI 3.0 event mode) or steps to it (FMI 2.0): the same numbers, bit for bit
    for _ in range(3):              # three impacts: T1, T2 and the third
        r3, r2 = b3.step(b3.reached, 1.0), step_to_first_event(b2, b2.reached, 1.0)
        assert [(e.kind, e.contact) for e in r3.later] == [(e.kind, e.contact) for e in r2.later] == [
            (EventKind.IMPACT, "floor")]
        assert b3.reached == b2.reached and r3 == r2
        assert [f() for f in read[b3]] == [f() for f in read[b2]]
        pre2, now2 = (f() for f in read[b2])
        assert pre2[1] < 0 < now2[1]           # FMI 2.0 reads v_pre before the impact, v after it


def test_fmi2_pre_reader_gives_v_pre_only_at_an_impact_at_the_step_end(ball):
    b = ball(2)
    before, after = b.pre_reader(["h", "v"]), b.reader(["h", "v"])
    b.step(0.0, 0.3)                        # free flight: the current values
    assert before() == after() and abs(after()[1] + G * 0.3) <= TOL
    saved = b.get_state()
    report = b.step(0.3, 1.0)               # an impact inside the step, not at its end
    assert report.later[0].kind == EventKind.IMPACT and report.later[0].t < 1.3 - 0.1
    assert before() == after()
    b.set_state(saved)
    b.step(0.3, report.later[0].t - 0.3)    # to the impact
    assert abs(b.reached - T1) <= TOL
    assert before()[1] == b.get("v_pre") and abs(before()[1] + V1) <= TOL and abs(after()[1] - E * V1) <= TOL
    b.free_state(saved)


def test_a_state_saved_in_event_mode_comes_back_in_event_mode_bit_identically(ball):
    b = ball(3)
    b.step(0.0, 1.0)                        # at the first impact, in Event Mode
    t1 = b.reached
    saved = b.get_state()
    names = ["h", "v", "impacts", "t_event", "t_step_event", "in_contact", "energy"]
    read, before = b.reader(names), b.pre_reader(["h", "v"])
    before_first = before()

    def run():
        reports = [b.step(t1, 1.0)]
        reports.append(b.step(b.reached, 0.05))
        return reports, b.reached, read(), before()

    first = run()
    b.set_state(saved)
    assert b.reached == t1 and before() == before_first    # the values before that impact came back with it
    second = run()                          # from Event Mode again: fmi3EnterStepMode, then the step
    assert first == second
    assert first[2][2] == 2                 # two impacts
    b.free_state(saved)


def test_an_input_set_in_event_mode_acts_from_the_event_time(ball):
    """F = 2 m g set after the impact: the ball rises from it at +g, h = e V1 tau + g tau^2 / 2,
    for FMI 3.0 (set in Event Mode) and FMI 2.0 (set after the step to the impact) alike."""
    tau = 0.2
    for version in (3, 2):
        b = ball(version)
        (b.step if version == 3 else lambda t, h: step_to_first_event(b, t, h))(0.0, 1.0)
        assert abs(b.reached - T1) <= TOL
        b.writer(["F"], False)([2 * M * G])
        t1 = b.reached
        assert b.step(t1, tau) is QUIET
        h, v = b.reader(["h", "v"])()
        print(f"\nFMI {version}: h - closed form = {h - (E * V1 * tau + G * tau ** 2 / 2):.3g} m")
        assert abs(h - (E * V1 * tau + G * tau ** 2 / 2)) <= TOL and abs(v - (E * V1 + G * tau)) <= TOL


def test_output_derivatives_at_an_event_leave_event_mode_first(ball):
    """fmi3GetOutputDerivatives is a Step Mode function: asked at an impact, the component leaves
    Event Mode, and the derivatives are those after the impact (h' = e V1, v' = -g)."""
    b = ball(3)
    assert b.provides_derivatives
    b.step(0.0, 1.0)
    assert abs(b.output_derivative("h") - E * V1) <= TOL and b.output_derivative("v") == -G
    assert b.step(b.reached, 1.0).later[0].kind == EventKind.IMPACT and abs(b.reached - T2) <= TOL


def test_fmi3_without_early_return_steps_as_the_fmi2_fmu(ball):
    b3, b2 = ball(3, early_return=False, event_mode=False), ball(2)
    assert isinstance(b3, FMI3Component) and not b3.returns_early
    names = ["h", "v", "v_pre", "impacts", "t_event", "t_step_event"]
    for t, h in [(0.0, 1.0), (1.0, 0.5), (1.5, 3.0)]:       # through the accumulation at 4.06 s
        assert b3.step(t, h) == b2.step(t, h)
        assert b3.reached == b2.reached == t + h
        assert b3.reader(names)() == b2.reader(names)()


def test_fmu_drives_event_mode_by_hand(ball_fmus):
    """FMU (fmi3): step says where it returned; event mode applies the impact; a serialized state
    restores another instance."""
    with FMU(ball_fmus[3]) as fmu, FMU(ball_fmus[3], instance_name="other") as other:
        assert fmu.fmi_version == "3.0" and fmu.event_mode_used and fmu.early_return_allowed
        assert (fmu.types["h"], fmu.types["impacts"], fmu.types["in_contact"]) == ("Real", "Integer", "Boolean")
        fmu.initialize(parameters=PARAMETERS, stop_time=10.0)
        said = fmu.step(0.0, 1.0)
        assert said.event_handling_needed and said.early_return and not said.terminate_simulation
        assert fmu.time == said.last_successful_time and abs(fmu.time - T1) <= TOL
        assert abs(fmu.get("v") + V1) <= TOL and fmu.get("impacts") == 0      # before the impact
        fmu.enter_event_mode()
        assert fmu.update_discrete_states() is False
        fmu.enter_step_mode()
        assert abs(fmu.get("v") - E * V1) <= TOL and fmu.get("impacts") == 1 and fmu.get("in_contact") is False
        data = fmu.serialize(fmu.get_state())
        other.initialize(parameters={"e": 0.3})
        other.set_state(other.deserialize(data, fmu.time))
        assert other.step(other.time, 1.0) == fmu.step(fmu.time, 1.0)
        assert other.get_many(["h", "v", "impacts"]) == fmu.get_many(["h", "v", "impacts"])


def test_fmi3_failures_name_the_fmi3_function(ball):
    b = ball(3)
    with pytest.raises(SimulationError, match=r"fmi3DoStep from t = 0\.5 s over 0\.1 s failed: .*\S"):
        b.step(0.5, 0.1)                    # the FMU is at t = 0
    with pytest.raises(FMUError, match=r"ball\d\.F: FMI 3\.0 has no input derivatives"):
        b.fmu.set_input_derivative("F", 1, 0.0)
