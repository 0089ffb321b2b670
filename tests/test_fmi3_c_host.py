"""The FMI 3.0 BouncingBall driven by a plain C99 host (tests/c_host/fmi3_host.c: dlopen, the FMI 3.0
functions written out from the standard, early return and event mode by hand), through an
accumulation of impacts and a detachment.

Closed forms (dropped from rest at h0, restitution e, V = sqrt(2 g h0), t_1 = sqrt(2 h0 / g)):
impact k at t_k = t_1 (1 + 2 e (1 - e^(k-1)) / (1 - e)) with v = -e^(k-1) V before it and e^k V
after it, up to the last located one (the first whose rebound would rise less than zeno_gap, whose
rebound is summed: v = 0 after it); the contact closed at t_inf = t_1 (1 + 2 e / (1 - e)); at rest
lambda = m g; an upward force F > m g set at t_F lifts the ball off at t_F (a detachment at the
start of the step, where the step returns at once), then h = a (t - t_F)^2 / 2, a = F / m - g.
The event times are checked against these and against the FMI 2.0 FMU's, located by the master
with rollback: two paths through the same kernel.
"""
from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path

import fmpy
import numpy as np
import pytest

from blocks import Lifter
from cosim.build import ROOT, build_model, fmu_path
from cosim.components import BlockComponent, FMUComponent
from cosim.contract import EventKind
from cosim.fmu import FMU
from cosim.master import Connection, Master

from conftest import ball_impact_time

HOST_SRC = Path(__file__).parent / "c_host" / "fmi3_host.c"
M, G, E, H0, ZENO_GAP = 1.0, 9.81, 0.8, 1.0, 1e-10     # g as in plant_src/bouncing_ball/model.toml
START = {"m": M, "g": G, "e": E, "h0": H0, "v0": 0.0, "zeno_gap": ZENO_GAP}
T1, V = math.sqrt(2.0 * H0 / G), math.sqrt(2.0 * G * H0)
T_INF = T1 * (1.0 + 2.0 * E / (1.0 - E))
N_LOCATED = next(k for k in range(1, 10_000) if E ** (2 * k) * H0 < ZENO_GAP)
T_LIFT, F_UP = 5.0, 2.0 * M * G          # a = F/m - g = g upward
STOP, STEP = 5.5, 0.01
OUTPUTS = ["h", "v", "lambda", "impacts", "in_contact"]

# bounds, each 10-100 times the error measured (in the comment)
TIME_TOL = 1e-12          # impact times against t_k: measured 2.8e-14 s
SPEED_TOL = 5e-14         # pre/post speeds against e^k V, relative to V: measured 1.8e-15
HEIGHT_TOL = 5e-14        # h on both rows of an impact: measured 2.0e-15 m
T_INF_TOL = 1e-12         # the contact closed against t_inf: measured 2.8e-14 s
LIFT_TOL = 2e-14          # h, v after the lift-off against the parabola: measured 4.4e-16
FMI2_TOL = 1e-12          # event times against the FMI 2.0 FMU's: measured 0

def impact_time(k: int) -> float:
    return ball_impact_time(k, E, H0, G)


@pytest.fixture(scope="module")
def fmi3_host(tmp_path_factory):
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "no C compiler (cc) on PATH: the C host test cannot run"
    exe = tmp_path_factory.mktemp("fmi3_host") / "fmi3_host"
    run = subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-Wpedantic", "-o", str(exe), str(HOST_SRC),
                          "-ldl"], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0 and not run.stderr.strip(), f"compiling fmi3_host.c failed:\n{run.stderr}"
    return exe


@pytest.fixture(scope="module")
def ball_paths() -> dict[int, Path]:
    """FMI version -> BouncingBall.fmu (fmus/ and fmus/fmi3/, built if not up to date)."""
    build_model(ROOT / "plant_src" / "bouncing_ball", ROOT / "fmus")
    paths = {v: fmu_path(ROOT / "fmus", "BouncingBall", v) for v in (2, 3)}
    for p in paths.values():
        assert p.exists(), f"{p} was not built (`python -m cosim build`)"
    return paths


def run_host(exe, path: Path, unzipdir: Path, params: dict, inputs: list, outputs: list, stop: float, step: float):
    """fmi3_host's points {"time": array, name: array} and events [(time, early, pre dict, post dict)]."""
    md = fmpy.read_model_description(str(path))
    assert md.fmiVersion == "3.0"
    var = {v.name: v for v in md.modelVariables}
    fmpy.extract(str(path), str(unzipdir))
    args = [str(exe), str(unzipdir), md.coSimulation.modelIdentifier, md.guid, repr(stop), repr(step)]
    for name, value in params.items():
        assert var[name].type == "Float64" and var[name].causality == "parameter", name
        args += ["-p", f"{var[name].valueReference}={value!r}"]
    for name, value, t in inputs:
        assert var[name].type == "Float64" and var[name].causality == "input", name
        args += ["-u", f"{var[name].valueReference}={value!r}@{t!r}"]
    flag = {"Float64": "-r", "Int32": "-i", "Boolean": "-b"}
    for name in outputs:
        args += [flag[var[name].type], str(var[name].valueReference)]
    run = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, f"fmi3_host exit {run.returncode}:\nstdout:\n{run.stdout[-3000:]}\nstderr:\n{run.stderr}"
    lines = run.stdout.splitlines()
    assert lines[0] == "# fmi3GetVersion=3.0", lines[0]
    n = len(outputs)
    points, events, applied = [], [], []
    for ln in lines:
        kind, *fields = ln.split(",")
        if kind == "point":
            points.append([float(x) for x in fields])
        elif kind == "event":
            x = [float(v) for v in fields]
            assert len(x) == 2 + 2 * n, ln
            events.append((x[0], int(x[1]), dict(zip(outputs, x[2:2 + n])), dict(zip(outputs, x[2 + n:]))))
        elif kind == "input":
            applied.append(float(fields[0]))
    assert applied == [t for *_, t in inputs], applied
    pts = np.array(points)
    return {"time": pts[:, 0], **{name: pts[:, j + 1] for j, name in enumerate(outputs)}}, events


def fmi2_event_times(path: Path) -> list[tuple[float, str]]:
    """(time, kind) of the FMI 2.0 BouncingBall's events, located by the master (rollback and a
    step to each), F = F_UP from T_LIFT on (a block's time event)."""
    comps = {"ball": FMUComponent("ball", FMU(path), dict(START)),
             "lift": BlockComponent("lift", Lifter(t_lift=T_LIFT, F1=F_UP, F2=F_UP))}
    try:
        r = Master(comps, [Connection("lift.F", "ball.F")], STEP).run(0.0, STOP)
    finally:
        for c in comps.values():
            c.close()
    return sorted((e.t, str(e.kind)) for e in r.events if e.component == "ball")


def test_c_host_accumulation_and_lift_off(fmi3_host, ball_paths, tmp_path):
    pts, events = run_host(fmi3_host, ball_paths[3], tmp_path / "bb3", START, [("F", F_UP, T_LIFT)], OUTPUTS,
                           STOP, STEP)
    t = pts["time"]
    assert abs(t[-1] - STOP) == 0.0 and len(t) == round(STOP / STEP) + 1, (t[-1], len(t))
    assert len(events) == N_LOCATED + 2, f"{len(events)} events: {N_LOCATED} impacts, the closing, the lift-off expected"
    assert all(early == 1 for _, early, *_ in events), "an event the host met at the end of a step, not by early return"

    # the impacts, both rows
    dt, dv, dh = [], [], []
    for k, (te, _, pre, post) in enumerate(events[:N_LOCATED], start=1):
        assert (pre["impacts"], post["impacts"]) == (k - 1, k), (k, pre, post)
        # the last one holds the contact (lambda = m g after it), reported closed at t_inf
        assert pre["in_contact"] == post["in_contact"] == 0, (k, pre, post)
        dh += [abs(pre["h"]), abs(post["h"])]
        dt.append(abs(te - impact_time(k)))
        v_post = E ** k * V if k < N_LOCATED else 0.0      # the last one's rebound is summed
        dv += [abs(pre["v"] + E ** (k - 1) * V) / V, abs(post["v"] - v_post) / V]
    # the contact closed at t_inf, at rest on both rows, held by m g after it
    t_close, _, pre, post = events[N_LOCATED]
    assert pre["impacts"] == post["impacts"] == N_LOCATED and (pre["in_contact"], post["in_contact"]) == (0, 1), (pre, post)
    assert all(x[n] == 0.0 for x in (pre, post) for n in ("h", "v")), (pre, post)
    assert abs(post["lambda"] - M * G) <= 1e-12, post
    # the lift-off at T_LIFT: in contact before, free after, at rest on both rows
    t_lift, _, pre, post = events[-1]
    assert (pre["in_contact"], post["in_contact"]) == (1, 0) and post["lambda"] == 0.0, (pre, post)
    assert all(x[n] == 0.0 for x in (pre, post) for n in ("h", "v")), (pre, post)
    # the points: at rest from t_inf to T_LIFT, then the parabola of a = F/m - g
    rest = (t > t_close) & (t <= T_LIFT)
    assert rest.sum() >= 90 and np.all(pts["h"][rest] == 0.0) and np.all(pts["v"][rest] == 0.0)
    assert np.max(np.abs(pts["lambda"][rest] - M * G)) <= 1e-12
    up = t > T_LIFT
    a, s = F_UP / M - G, t[up] - T_LIFT
    err_lift = max(np.max(np.abs(pts["h"][up] - a * s * s / 2.0)), np.max(np.abs(pts["v"][up] - a * s)))

    fmi2 = fmi2_event_times(ball_paths[2])
    host = [te for te, *_ in events]
    kinds = [str(EventKind.IMPACT)] * N_LOCATED + [str(EventKind.CLOSED), str(EventKind.DETACHED)]
    assert [k for _, k in fmi2] == kinds, fmi2
    d2 = max(abs(x - y) for x, (y, _) in zip(host, fmi2))
    print(f"\nC host, {len(events)} events: max |t_k - closed form| = {max(dt):.2e} s over {N_LOCATED} impacts, "
          f"max |v - e^k V| / V = {max(dv):.2e} and max |h| = {max(dh):.2e} m (pre and post rows), |t_close - t_inf| = {abs(t_close - T_INF):.2e} s, "
          f"t_lift - T_LIFT = {t_lift - T_LIFT:.1e} s, lift-off max |h, v - parabola| = {err_lift:.2e}, "
          f"max |t - FMI 2.0 master's| = {d2:.2e} s")
    assert max(dt) <= TIME_TOL, f"impact times: max |t - t_k| = {max(dt):.3e} s"
    assert max(dv) <= SPEED_TOL, f"pre/post velocities: max relative error {max(dv):.3e}"
    assert max(dh) <= HEIGHT_TOL, f"h at the impacts: max {max(dh):.3e} m"
    assert abs(t_close - T_INF) <= T_INF_TOL, (t_close, T_INF)
    assert t_lift == T_LIFT, t_lift
    assert err_lift <= LIFT_TOL, err_lift
    assert d2 <= FMI2_TOL, f"event times against the FMI 2.0 FMU's: {d2:.3e} s"
