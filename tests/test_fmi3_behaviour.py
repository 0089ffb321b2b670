"""The FMI 3.0 BouncingBall seen from outside our code: fmpy's simulate_fmu and its FMU3Slave.

Closed forms (dropped from rest at h0, F = 0, restitution e): the first impact at
t_1 = sqrt(2 h0 / g) with the speed V = sqrt(2 g h0); flight k (after impact k) starts at e^k V and
lasts 2 e^k V / g = 2 e^k t_1, so impact k is at

    t_k = t_1 + sum_{j=1}^{k-1} 2 e^j t_1 = t_1 (1 + 2 e (1 - e^(k-1)) / (1 - e)),

with v = -e^(k-1) V just before it and +e^k V just after it; the impacts accumulate at
t_inf = t_1 (1 + 2 e / (1 - e)). The kernel locates the impacts until the next bounce would rise
less than zeno_gap (e^(2k) h0 < zeno_gap) and sums the rest: the contact closes at t_inf.

What is checked: with early return and event mode there are two rows at every event, the
pre-event values (read before fmi3EnterEventMode) and the post-event ones, at the closed-form
impact times; without early return the FMU is the FMI 2.0 one bit for bit; FMU states (got, set,
serialized) in Step Mode and in Event Mode give the same run again bit for bit, and foreign,
corrupted or truncated states are refused; an input set in Event Mode acts from the event time;
the accumulation ends at t_inf in both FMI versions.
"""
from __future__ import annotations

import math

import fmpy
import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from cosim.build import ROOT, build_model, fmu_path

from conftest import ball_impact_time

# g as in plant_src/bouncing_ball/model.toml; every value is passed explicitly, so that the closed
# forms below hold whatever the defaults
M, G, E, H0, ZENO_GAP = 1.0, 9.81, 0.8, 1.0, 1e-10
START = {"m": M, "g": G, "e": E, "h0": H0, "v0": 0.0, "zeno_gap": ZENO_GAP}
T1 = math.sqrt(2.0 * H0 / G)
V = math.sqrt(2.0 * G * H0)
T_INF = T1 * (1.0 + 2.0 * E / (1.0 - E))
# impacts located: up to and including the first whose rebound would rise less than zeno_gap
N_LOCATED = next(k for k in range(1, 10_000) if E ** (2 * k) * H0 < ZENO_GAP)
STEP = 0.01
FMI3_ERROR = 3

# bounds, each 10-100 times the error measured (in the comment)
TIME_TOL = 1e-12          # impact times against t_k: measured 1.6e-14 s
SPEED_TOL = 5e-14         # pre/post speeds against e^k V (relative to V): measured 1.8e-15
HEIGHT_TOL = 5e-14        # h on both rows of an impact: measured 2.0e-15 m
FLIGHT_TOL = 5e-14        # h(t), v(t) of a flight from an event against its closed form: measured 1.8e-15
T_INF_TOL = 1e-12         # the contact closed against t_inf: measured 2.8e-14 s

def impact_time(k: int) -> float:
    return ball_impact_time(k, E, H0, G)


@pytest.fixture(scope="module")
def ball() -> dict[int, str]:
    """FMI version -> BouncingBall.fmu (fmus/ and fmus/fmi3/, built if not up to date)."""
    build_model(ROOT / "plant_src" / "bouncing_ball", ROOT / "fmus")
    paths = {v: fmu_path(ROOT / "fmus", "BouncingBall", v) for v in (2, 3)}
    for v, p in paths.items():
        assert p.exists(), f"{p} was not built: `python -m cosim build` makes fmus/fmi3/BouncingBall.fmu beside fmus/BouncingBall.fmu"
    assert fmpy.read_model_description(str(paths[3])).fmiVersion == "3.0"
    return {v: str(p) for v, p in paths.items()}


@pytest.fixture(scope="module")
def unzipped(ball, tmp_path_factory) -> dict[int, str]:
    out = {}
    for v, p in ball.items():
        d = tmp_path_factory.mktemp(f"ball{v}")
        fmpy.extract(p, str(d))
        out[v] = str(d)
    return out


def event_rows(t: np.ndarray) -> np.ndarray:
    """Indices i of the rows before an event: row i and row i + 1 have the same time."""
    return np.flatnonzero(t[1:] == t[:-1])


def bits(x) -> bytes:
    return np.asarray(x, dtype=np.float64).tobytes()


# ---------------------------------------------------------------- fmpy.simulate_fmu

def test_event_mode_rows_at_every_impact(ball):
    res = fmpy.simulate_fmu(ball[3], start_values=START, stop_time=4.5, output_interval=STEP,
                            early_return_allowed=True, use_event_mode=True,
                            output=["h", "v", "impacts", "in_contact", "lambda"])
    t, h, v, n = res["time"], res["h"], res["v"], res["impacts"]
    pre = event_rows(t)
    assert len(pre) >= 30, f"only {len(pre)} events recorded"
    # one pre and one post row per event, never three
    assert np.all(np.diff(pre) >= 2), "three rows at one instant"
    dt, dv, dh = [], [], []
    for k in range(1, 31):
        i = pre[k - 1]
        assert (n[i], n[i + 1]) == (k - 1, k), f"impact {k}: counter {n[i]} -> {n[i + 1]}"
        dt.append(abs(t[i] - impact_time(k)))
        dv += [abs(v[i] + E ** (k - 1) * V) / V, abs(v[i + 1] - E ** k * V) / V]
        dh += [abs(h[i]), abs(h[i + 1])]
        assert not res["in_contact"][i] and not res["in_contact"][i + 1], f"impact {k}: the contact closed"
    print(f"\nfirst 30 impacts: max |t - t_k| = {max(dt):.2e} s, max |v - v_k| / V = {max(dv):.2e} (pre and "
          f"post rows), max |h| = {max(dh):.2e} m")
    assert max(dt) <= TIME_TOL, f"impact times: max |t - t_k| = {max(dt):.3e} s"
    assert max(dv) <= SPEED_TOL, f"pre/post velocities: max relative error {max(dv):.3e}"
    assert max(dh) <= HEIGHT_TOL, f"h at the impacts: max {max(dh):.3e} m"
    # the rows between events are on the grid, as the FMI 2.0 FMU's are
    grid = np.setdiff1d(np.arange(len(t)), np.r_[pre, pre + 1])
    k = np.round(t[grid] / STEP)
    assert np.max(np.abs(t[grid] - k * STEP)) <= 1e-12, "a row off the grid that is no event"


def test_without_early_return_the_fmu_is_the_fmi2_one(ball):
    kw = dict(start_values=START, stop_time=6.0, output_interval=STEP)
    r3 = fmpy.simulate_fmu(ball[3], **kw)
    r2 = fmpy.simulate_fmu(ball[2], **kw)
    assert set(r3.dtype.names) == set(r2.dtype.names), (sorted(r3.dtype.names), sorted(r2.dtype.names))
    assert len(r2) == len(r3) == 601
    for name in r2.dtype.names:
        a, b = np.asarray(r2[name], dtype=np.float64), np.asarray(r3[name], dtype=np.float64)
        if bits(a) != bits(b):
            i = int(np.flatnonzero(a.view(np.uint64) != b.view(np.uint64))[0])
            raise AssertionError(f"{name} at t = {r2['time'][i]!r}: FMI 2 {a[i]!r}, FMI 3 {b[i]!r}")
    assert r2["impacts"][-1] == N_LOCATED and r2["in_contact"][-1]


# ---------------------------------------------------------------- FMU3Slave by hand

class Ball3:
    """The FMI 3.0 BouncingBall stepped by hand on the grid k STEP: early return allowed, event
    mode used or not. A run is a list of rows (kind, time, every output): "point" at a grid
    point, "pre" and "post" on both sides of an event (event mode), "return" where a step
    returned early without event mode."""

    def __init__(self, unzipdir: str, event_mode: bool = True, name: str = "ball"):
        md = fmpy.read_model_description(unzipdir)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        outputs = [v for v in md.modelVariables if v.causality == "output"]
        self.reads = [(kind, [v.valueReference for v in outputs if v.type == kind]) for kind in ("Float64", "Int32", "Boolean")]
        self.names = [v.name for kind, _ in self.reads for v in outputs if v.type == kind]
        self.messages = []
        self.event_mode = event_mode
        self.slave = FMU3Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                               instanceName=name)
        self.slave.instantiate(eventModeUsed=event_mode, earlyReturnAllowed=True, logMessage=self._log)
        self.t, self.k, self.in_event = 0.0, 1, False

    def _log(self, env, status, category, message):
        self.messages.append((status, message.decode()))

    def initialize(self, params: dict, stop: float) -> None:
        for name, value in params.items():
            self.slave.setFloat64([self.vr[name]], [value])
        self.slave.enterInitializationMode(startTime=0.0, stopTime=stop)
        self.slave.exitInitializationMode()
        if self.event_mode:         # eventModeUsed: from initialization into Event Mode
            self.update_discrete_states()
            self.slave.enterStepMode()

    def values(self) -> tuple:
        get = {"Float64": self.slave.getFloat64, "Int32": self.slave.getInt32, "Boolean": self.slave.getBoolean}
        return tuple(x for kind, vrs in self.reads for x in get[kind](vrs, len(vrs)))

    def get(self, name: str) -> float:
        return self.values()[self.names.index(name)]

    def update_discrete_states(self) -> None:
        for _ in range(10):
            again, terminate, *_ = self.slave.updateDiscreteStates()
            assert not terminate
            if not again:
                return
        raise AssertionError("fmi3UpdateDiscreteStates still asks for an update after 10 calls")

    def advance(self, t_end: float) -> list:
        """Steps towards the grid point t_end: returns there, or (event mode) at an event, in
        Event Mode after the "pre" row."""
        rows = []
        while self.t < t_end - 1e-9:
            nxt = self.k * STEP
            event, terminate, early, last = self.slave.doStep(self.t, nxt - self.t)
            assert not terminate
            if early:
                assert self.t <= last < nxt, (self.t, last, nxt)
                self.t = last
            else:
                self.t, self.k = nxt, self.k + 1
            if event:
                assert self.event_mode, "eventHandlingNeeded without event mode"
                rows.append(("pre", self.t, self.values()))
                self.slave.enterEventMode()
                self.in_event = True
                return rows
            rows.append(("point" if not early else "return", self.t, self.values()))
        return rows

    def handle_event(self) -> list:
        """In Event Mode: the event applied, the "post" row, back to Step Mode."""
        self.update_discrete_states()
        row = ("post", self.t, self.values())
        self.slave.enterStepMode()
        self.in_event = False
        return [row]

    def run_to(self, t_end: float) -> list:
        rows = []
        while True:
            rows += self.advance(t_end)
            if not self.in_event:
                return rows
            rows += self.handle_event()

    def save(self):
        return self.slave.getFMUState(), self.t, self.k

    def restore(self, saved) -> None:
        state, self.t, self.k = saved
        self.slave.setFMUState(state)

    def close(self) -> None:
        self.slave.terminate()
        self.slave.freeInstance()


def same_rows(a: list, b: list, what: str) -> None:
    assert len(a) == len(b), f"{what}: {len(a)} rows, then {len(b)}"
    for x, y in zip(a, b):
        assert x[0] == y[0] and bits(x[1]) == bits(y[1]) and bits(x[2]) == bits(y[2]), f"{what}: {x} != {y}"


def events_of(rows: list) -> list[tuple]:
    """(time, pre values, post values) of every event of a run in event mode."""
    return [(a[1], a[2], b[2]) for a, b in zip(rows, rows[1:]) if a[0] == "pre" and b[0] == "post"]


def refused(b: Ball3, data: bytes, what: str) -> str:
    """Deserializing `data` is refused with fmi3Error and a logged sentence; returns it."""
    seen = len(b.messages)
    with pytest.raises(FMICallException) as err:
        b.slave.deserializeFMUState(data)
    assert err.value.status == FMI3_ERROR, f"{what}: {err.value}"
    said = [m for s, m in b.messages[seen:] if s == FMI3_ERROR]
    assert said and len(said[-1].split()) >= 5, f"{what}: logged {b.messages[seen:]}"
    return said[-1]


def test_states_in_step_and_event_mode_give_the_run_again(unzipped):
    b = Ball3(unzipped[3])
    b.initialize(START, 3.0)
    b.run_to(0.3)
    in_step_mode = b.save()                       # Step Mode, before the first impact
    first = b.advance(1.5)                        # returns early at t_1, in Event Mode
    assert b.in_event and first[-1][0] == "pre" and abs(b.t - T1) <= TIME_TOL, (b.t, T1)
    in_event_mode = b.save()                      # the impact due, not applied
    after_event = b.handle_event() + b.run_to(1.5)
    ref = first + after_event
    assert len(events_of(ref)) == 2, "t_1 and t_2 before 1.5 s"

    b.restore(in_step_mode)                       # set in Step Mode
    same_rows(ref, b.run_to(1.5), "the state got in Step Mode, set again")
    b.advance(3.0)                                # in Event Mode at t_3: the state of t_1 set there
    assert b.in_event and abs(b.t - impact_time(3)) <= TIME_TOL
    b.restore(in_event_mode)
    same_rows(after_event, b.handle_event() + b.run_to(1.5), "the state got in Event Mode, set again")

    # serialized and deserialized: in this instance, and in another one
    data_step = b.slave.serializeFMUState(in_step_mode[0])
    data_event = b.slave.serializeFMUState(in_event_mode[0])
    b.restore((b.slave.deserializeFMUState(data_step), *in_step_mode[1:]))
    same_rows(ref, b.run_to(1.5), "the state serialized in Step Mode, deserialized")
    other = Ball3(unzipped[3], name="other")
    try:
        other.initialize(START, 3.0)
        other.advance(3.0)                        # its own first impact, in Event Mode
        other.restore((other.slave.deserializeFMUState(data_event), *in_event_mode[1:]))
        same_rows(after_event, other.handle_event() + other.run_to(1.5),
                  "the state serialized in Event Mode, deserialized in another instance")
    finally:
        other.close()

    # refused: a state of the FMI 2.0 FMU of the same model, one byte flipped, one byte short
    md2 = fmpy.read_model_description(unzipped[2])
    fmi2 = FMU2Slave(guid=md2.guid, unzipDirectory=unzipped[2], modelIdentifier=md2.coSimulation.modelIdentifier,
                     instanceName="fmi2")
    fmi2.instantiate()
    fmi2.setupExperiment(startTime=0.0, stopTime=3.0)
    fmi2.enterInitializationMode()
    fmi2.exitInitializationMode()
    fmi2.doStep(0.0, 0.3)
    data_fmi2 = fmi2.serializeFMUstate(fmi2.getFMUstate())
    fmi2.terminate()
    fmi2.freeInstance()
    flipped = bytearray(data_step)
    flipped[len(flipped) // 2] ^= 0x01
    said = {}
    for what, data in (("the FMI 2.0 FMU's state", data_fmi2), ("a state with one byte flipped", bytes(flipped)),
                       ("a state one byte short", data_step[:-1])):
        said[what] = refused(b, data, what)
        b.restore(in_step_mode)                   # the instance still works
        same_rows(ref, b.run_to(1.5), f"after refusing {what}")
    print("\n" + "\n".join(f"{what}: {m}" for what, m in said.items()))
    b.close()


def test_an_input_set_in_event_mode_acts_from_the_event(unzipped):
    """At the first impact, F = 2 m g set in Event Mode after the update: the ball leaves with
    e V and the acceleration F/m - g = g from t_1 on: h = e V s + g s^2 / 2, s = t - t_1."""
    F_up = 2.0 * M * G
    a = F_up / M - G
    for iterate in (False, True):   # with or without a second fmi3UpdateDiscreteStates after the input
        b = Ball3(unzipped[3])
        b.initialize(START, 1.0)
        b.advance(1.0)
        assert b.in_event and abs(b.t - T1) <= TIME_TOL
        b.update_discrete_states()
        assert abs(b.get("v") - E * V) <= SPEED_TOL * V
        b.slave.setFloat64([b.vr["F"]], [F_up])
        if iterate:
            b.update_discrete_states()
        t_event = b.t
        b.slave.enterStepMode()
        b.in_event = False
        rows = b.run_to(1.0)
        assert all(kind == "point" for kind, *_ in rows), "an event after the ball left for good"
        i_h, i_v = b.names.index("h"), b.names.index("v")
        s = np.array([t for _, t, _ in rows]) - t_event
        h = np.array([x[i_h] for *_, x in rows])
        v = np.array([x[i_v] for *_, x in rows])
        err_h = np.max(np.abs(h - (E * V * s + a * s * s / 2.0)))
        err_v = np.max(np.abs(v - (E * V + a * s)))
        print(f"\nF set in Event Mode at t_1 (second update: {iterate}): max |h - parabola| = {err_h:.2e} m, "
              f"max |v - line| = {err_v:.2e} m/s over {len(rows)} points")
        # had F acted from the next grid point only, h(1 s) would be off by a (0.46 - t_1)^2 / 2 = 3.5e-4 m
        assert err_h <= FLIGHT_TOL and err_v <= FLIGHT_TOL, (err_h, err_v)
        b.close()


def test_accumulation_ends_at_t_inf(ball, unzipped):
    fmi2 = fmpy.simulate_fmu(ball[2], start_values=START, stop_time=4.5, output_interval=STEP)
    t_fmi2 = float(fmi2["t_event"][-1])
    returns = {}
    for event_mode in (True, False):
        b = Ball3(unzipped[3], event_mode=event_mode)
        b.initialize(START, 4.5)
        rows = b.run_to(4.5)
        i = {n: b.names.index(n) for n in ("h", "v", "impacts", "in_contact", "lambda")}
        if event_mode:
            events = events_of(rows)
            times = [t for t, *_ in events]
            impacts = [e for e in events if e[2][i["impacts"]] > e[1][i["impacts"]]]
            assert len(impacts) == N_LOCATED and len(events) == N_LOCATED + 1, (len(impacts), len(events))
            t_last, pre, post = events[-1]
            # the contact closed: no impact there, both rows at rest on the floor, held by m g after it
            assert pre[i["impacts"]] == post[i["impacts"]] == N_LOCATED
            for x in (pre, post):
                assert abs(x[i["h"]]) <= HEIGHT_TOL and abs(x[i["v"]]) <= HEIGHT_TOL, x
            assert not pre[i["in_contact"]] and post[i["in_contact"]], (pre, post)
            assert abs(post[i["lambda"]] - M * G) <= 1e-12, post
        else:
            times = [t for kind, t, _ in rows if kind == "return"]
            assert len(times) == N_LOCATED + 1, len(times)
        returns[event_mode] = times
        rest = [x for kind, t, x in rows if kind == "point" and t > times[-1]]
        assert rest and all(x[i["h"]] == 0.0 and x[i["v"]] == 0.0 and x[i["in_contact"]] for x in rest)
        b.close()
    t_last = returns[True][-1]
    print(f"\ncontact closed at {t_last!r} s: |t - t_inf| = {abs(t_last - T_INF):.2e} s, |t - FMI 2's t_event| = "
          f"{abs(t_last - t_fmi2):.2e} s; early return with and without event mode: max |dt| = "
          f"{max(abs(x - y) for x, y in zip(returns[True], returns[False])):.2e} s over {len(returns[True])} events")
    assert abs(t_last - T_INF) <= T_INF_TOL, (t_last, T_INF)
    assert abs(t_last - t_fmi2) <= 1e-12, (t_last, t_fmi2)
    assert fmi2["impacts"][-1] == N_LOCATED
    assert max(abs(x - y) for x, y in zip(returns[True], returns[False])) <= TIME_TOL
