"""Speed, work and accuracy of the plant FMUs against scipy and against compiled textbook solvers.

Every timing is the median of ``--repeat`` runs of each contestant, interleaved (A B C A B C ...)
after one untimed warm-up run of each (whose results give the accuracy and choose the
matched-accuracy references); every time is printed next to its accuracy and, for an FMU, next
to its kernel's counters. The counters come from a second build of the same sources with
``cosim.build.COUNTER_FLAGS`` (``cosim build --counters``), used for counting only; the timings use
the normal build. Both are built into build/bench_plants/ (kept there, rebuilt when a source changes);
``--no-build`` times fmus/*.fmu as they are instead.

1. Workloads:
   BouncingBall   m=1, g=9.81, e=0.8, h0=1, v0=0 for 10 s: 52 impacts accumulating at
                  t_inf = t1 + 2 v1 / (g (1 - e)) = 4.0637 s, then rest on the floor;
   CircleBilliard unit disk, e=1, u=0, x0=0.1, y0=-0.2, vx0=0.7, vy0=0.4 for 1000 impacts;
   TwoLinkArm     the plant's defaults (theta0 = (0.9, -1.6) rad at rest, tau = 0, no wall) with
                  en = 1, for 4 s: 7 impacts of the end effector on the ground, flights that are
                  not polynomials, the energy conserved.
   Contestants:
   scipy      ``solve_ivp`` (RK45, the Dormand-Prince 5(4) pair of the FMU kernel) with a terminal
              event on the gap, the impact law applied to the event state, restart. rtol is swept
              (atol = 1e-2 rtol); the loosest rtol whose accuracy is within 2x of FMU (a)'s, or
              the most accurate, is the matched-accuracy reference of the speed-ups; the same with
              ``t_eval`` on the 0.01 s grid is FMU (a)'s like-for-like partner.
              Ball: restarts stop once the post-impact velocity is below sqrt(2 g zeno_gap) (the
              next bounce would rise less than the FMU's zeno_gap, 1e-10 m): it rests, the tail
              2 v+ / (g (1 - e)) added to its rest time. Billiard: v+ = v- - 2 (v-.n) n, n = p/|p|.
              Arm: Newton's law v+ = v- - (1 + e) (W v-) / (W M^-1 W^T) M^-1 W^T.
   C ref      benchmarks/plants_ref.c, compiled at run time, the floor: the ball's flights in
              closed form with impacts at the exact roots; the billiard's straight flights and
              reflections; the arm by a textbook Dormand-Prince 5(4) (no dense output) whose
              crossing steps are bisected on their length, its rtol swept and matched as scipy's.
   FMU (a)    ``cosim.master.simulate_plant``, one doStep per 0.01 s, rollback event location.
   FMU (b)    one doStep over the whole horizon (the kernel alone).
   FMU (b')   doSteps of 1 s without rollback.
   FMU (c)    ``simulate_plant`` on a 1 s grid.
   Accuracy: ball, max |t_k - closed form| over the first 30 impacts and the last event (the
   accumulation) against t_inf; billiard, max |t_k - exact| over all impacts (t_k = t_1 + (k-1) T,
   checked against a reflection-by-reflection computation) and the energy drift; arm, max |t_k -
   reference| over its impacts, max |q, v at 4 s - reference| and the energy drift, the reference
   being solve_ivp(DOP853, rtol=1e-13, atol=1e-15) with events (its distance to RK45 at 1e-12 and
   to the C ref at 1e-12 is printed). Variants that see only the end state report what they see.
2. Communication points served from the dense output: fixed-grid doSteps without rollback at
   1e-5 .. 1 s (counter build): accepted integrator steps / those of one doStep over the horizon
   (target <= 2 at every step); and benchmarks/step_host.c, a plain C host, at 1e-4 s on the ball
   with this tree's FMU and with the baseline commit's (a git worktree with its own FMU, default
   53aefe5): wall time of its stepping loop, baseline / this tree (target >= 20).
3. No re-integration after a rollback: the master with event location (``simulate_plant``) at
   1e-3 .. 1 s against the fixed-grid doSteps of 2. at the same step, same counter FMU: rhs and
   evaluations / those of plain stepping (target <= 1.5 at every step).

Nothing here asserts on time: it prints what it measures.

    .venv/bin/python benchmarks/bench_plants.py [--repeat N] [--no-build] [--baseline REV]
    .venv/bin/python benchmarks/bench_plants.py --quick      # a smoke run: 100 billiard impacts, one run each
"""
from __future__ import annotations

import argparse
import contextlib
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from ctypes import c_longlong, c_void_p
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Callable

import numpy as np
import scipy
from scipy.integrate import solve_ivp

import fmpy

from _common import (ROOT, BaselineUnavailable, baseline_tree, compile_c, compile_step_host, interleaved,
                     run_step_host, step_host_command)

sys.path.insert(0, str(ROOT))

from cosim.build import COUNTER_FLAGS, build_model, compute_guid, fmu_guid, sources_of  # noqa: E402
from cosim.components import FMUComponent  # noqa: E402
from cosim.contract import KERNEL_COUNTERS  # noqa: E402
from cosim.fmu import FMU  # noqa: E402
from cosim.master import simulate_plant  # noqa: E402

OUTPUT_STEP = 0.01
COARSE_STEP = 1.0
SWEEP = [1e-3, 1e-6, 1e-8, 1e-10, 1e-12]
C_SWEEP = [1e-6, 1e-8, 1e-10, 1e-12]       # the C ref's rtol for the arm
MATCH_FACTOR = 2.0
TARGET = 50.0                               # speed-up against scipy, the project's target
DENSE_STEPS = [1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0]
DENSE_TARGET = 2.0
HOST_STEP = 1e-4
HOST_TARGET = 20.0
ROLLBACK_STEPS = [1e-3, 1e-2, 1e-1, 1.0]
ROLLBACK_TARGET = 1.5
BASELINE = "53aefe5"    # the commit before dense-output serving and replay (the "today")
PLANTS = {"BouncingBall": "bouncing_ball", "CircleBilliard": "circle_billiard", "TwoLinkArm": "two_link_arm"}
BUILD_DIR = ROOT / "build" / "bench_plants"
COUNTERS = [name for name, _ in KERNEL_COUNTERS]


@dataclass
class Run:
    """What a contestant computed: the impact times it knows (NaN for those it only counted),
    their number, the last event instant, the state at the stop time, and its work."""
    times: np.ndarray
    n: int
    t_last: float = math.nan
    final: dict = field(default_factory=dict)
    rhs: int | None = None          # right-hand side evaluations (scipy's nfev, the C ref's count)
    seconds: float | None = None    # the C ref's own timing of its solve
    steps: int | None = None        # doSteps (the FMU variants)
    rollbacks: int | None = None


# ====================================================================== builds and counters

def build_plants(kind: str, flags: list[str]) -> dict[str, Path]:
    """The three plants built from this tree into build/bench_plants/<kind> (up to date: kept)."""
    out = BUILD_DIR / kind
    return {name: build_model(ROOT / "plant_src" / d, out, build_root=out / "stage", extra_flags=flags)[0]
            for name, d in PLANTS.items()}


def shipped_plants() -> dict[str, Path]:
    """fmus/*.fmu as they are (--no-build), with a warning for one not built from the sources here."""
    fmus = {name: ROOT / "fmus" / f"{name}.fmu" for name in PLANTS}
    for name, d in PLANTS.items():
        model = ROOT / "plant_src" / d
        if fmu_guid(fmus[name]) != compute_guid(model / "model.toml", sources_of(model, "plant")):
            print(f"warning: fmus/{name}.fmu is not built from the sources of this tree (run `make fmus`)")
    return fmus


def read_counters(fmu: FMU) -> np.ndarray:
    """The instance's kernel counters since instantiation or its last fmi2Reset (cosim_counters, in a
    counter build only), in the order of cosim.contract.KERNEL_COUNTERS."""
    buf = (c_longlong * len(COUNTERS))()
    n = fmu.slave.dll.cosim_counters(c_void_p(fmu.slave.component), buf, len(COUNTERS))
    if n != len(COUNTERS):
        raise RuntimeError(f"{fmu.path}: cosim_counters gave {n} counters, cosim.contract names {len(COUNTERS)}")
    return np.array(buf[:], dtype=np.int64)


def counted(path: Path, variant: Callable[[FMU], Run]) -> tuple[Run, dict]:
    """A variant's run on a fresh instance of a counter build and what its kernel did meanwhile
    (fresh, because fmi2Reset zeroes the counters as well: they count since instantiation or reset)."""
    fmu = FMU(path)
    try:
        before = read_counters(fmu)
        run = variant(fmu)
        return run, dict(zip(COUNTERS, (read_counters(fmu) - before).tolist()))
    finally:
        fmu.close()


def ratio(a: float, b: float) -> float:
    return a / b if b else math.inf if a else math.nan


def fmt_counters(c: dict) -> str:
    return (f"{c['accepted']}/{c['trials']}/{c['replayed']}/{c['served']} rhs {c['rhs']} "
            f"ev {c['evaluations']}")


COUNTER_LEGEND = ("kernel counters (counter build): accepted/trials/replayed/served steps, "
                  "rhs evaluations, mechanics evaluations")


# ====================================================================== FMU variants

def master_run(fmu: FMU, params: dict, stop: float, step: float, final: list[str]) -> Run:
    """simulate_plant with rollback event location (every impact a communication point)."""
    fmu.initialize(parameters=params)
    res = simulate_plant(fmu, stop, step, outputs=[*final, "impacts"])
    return Run(res.impact_times(), int(res["impacts"][-1]), max((e.t for e in res.events), default=math.nan),
               {n: fmu.get(n) for n in final}, steps=res.steps, rollbacks=res.rollbacks)


def one_step(fmu: FMU, params: dict, stop: float, final: list[str]) -> Run:
    fmu.initialize(parameters=params)
    fmu.step(0.0, stop)
    n = fmu.get("impacts")
    return Run(np.full(n, np.nan), n, fmu.get("t_event"), {k: fmu.get(k) for k in final}, steps=1, rollbacks=0)


class Plain:
    """doSteps on a fixed grid k * step without rollback, through the master's component (one
    snapshot of the outputs per step). An impact time is read from t_event when a step held
    exactly one impact (NaN where it held several)."""

    def __init__(self, fmu: FMU, params: dict, final: list[str]):
        self.fmu, self.final = fmu, final
        self.comp = FMUComponent("plain", fmu, params)
        self.comp.plan_reads(["impacts", "t_event", *final])
        self.read = self.comp.reader(["impacts", "t_event"])

    def __call__(self, stop: float, step: float) -> Run:
        comp, read = self.comp, self.read
        comp.initialize(0.0, stop)
        times, n, t, t_last = [], 0, 0.0, math.nan
        steps = max(1, round(stop / step))
        for k in range(1, steps + 1):
            t_next = stop if k == steps else k * step
            if comp.step(t, t_next - t).later:
                m, t_last = read()
                if m > n:
                    times += [t_last if m == n + 1 else math.nan] * (m - n)
                    n = m
            t = t_next
        return Run(np.array(times), n, t_last, dict(zip(self.final, comp.reader(self.final)())), steps=steps,
                   rollbacks=0)


def fmu_variants(w: "Workload") -> dict[str, Callable[[FMU], Run]]:
    plains = {}     # one component per FMU instance, made once

    def plain(fmu: FMU) -> Run:
        if fmu not in plains:
            plains[fmu] = Plain(fmu, w.params, w.final)
        return plains[fmu](w.stop, COARSE_STEP)
    return {f"FMU (a) master {OUTPUT_STEP:g} s": partial(master_run, params=w.params, stop=w.stop, step=OUTPUT_STEP,
                                                        final=w.final),
            "FMU (b) one doStep": partial(one_step, params=w.params, stop=w.stop, final=w.final),
            f"FMU (b') {COARSE_STEP:g} s doSteps": plain,
            f"FMU (c) master {COARSE_STEP:g} s": partial(master_run, params=w.params, stop=w.stop, step=COARSE_STEP,
                                                        final=w.final)}


# ====================================================================== C reference

def run_ref(exe: str, args: list[str]) -> Run:
    """plants_ref's solve (its arguments after the executable) as a Run."""
    out = subprocess.run([exe, *args], check=True, capture_output=True, text=True).stdout.splitlines()
    head = dict(line.split() for line in out if line.split()[0] in ("seconds", "runs", "impacts", "rhs"))
    times = np.array([float(line.split()[1]) for line in out if line.startswith("t ")])
    final = {line.split()[1]: float(line.split()[2]) for line in out if line.startswith("final ")}
    t_last = final.pop("t_rest", times[-1] if len(times) else math.nan)
    return Run(times, int(head["impacts"]), t_last, final, rhs=int(head["rhs"]) if "rhs" in head else None,
               seconds=float(head["seconds"]))


# ====================================================================== workloads

@dataclass
class Workload:
    title: str
    params: dict            # the FMU's parameters (and inputs) for it
    stop: float
    final: list[str]        # the FMU outputs that make the state at the stop time
    accuracy: Callable[[Run], tuple[float, str]]    # (the figure matched, the text printed)
    scipy: Callable[..., Run]                       # (rtol, samples=None)
    refs: dict[str, list[str]]                      # label -> plants_ref arguments
    run_ref: Callable[[list[str]], Run]             # plants_ref with those arguments and SECONDS
    notes: list[str] = field(default_factory=list)


def grid_in(t0: float, t1: float, step: float):
    """The output grid points k * step in (t0, t1]."""
    return np.arange(np.floor(t0 / step) + 1, np.floor(t1 / step) + 1) * step


def max_err(times: np.ndarray, exact: np.ndarray) -> tuple[float, str]:
    """max |t_k - exact_k| over the impacts known; a suffix when some were only counted."""
    k = min(len(times), len(exact))
    known = np.isfinite(times[:k])
    err = float(np.max(np.abs(times[:k][known] - exact[:k][known]))) if known.any() else math.nan
    return err, "" if known.all() else f" ({known.sum()} known)"


# ------------------------------------------------------------ BouncingBall

BALL = dict(m=1.0, g=9.81, e=0.8, h0=1.0, v0=0.0)
BALL_STOP = 10.0
N_BALL_CHECK = 30
ZENO_GAP = 1e-10  # the FMU's default zeno_gap parameter


def ball_closed_form():
    """Impact times t_k of the ball dropped from rest until the post-impact velocity is below
    sqrt(2 g zeno_gap) (as scipy's and the C ref's), and the accumulation time t_inf."""
    g, e, h0 = BALL["g"], BALL["e"], BALL["h0"]
    t1 = np.sqrt(2.0 * h0 / g)
    v1 = e * g * t1                      # speed after the first impact
    n = 1 + int(np.ceil(np.log(np.sqrt(2.0 * g * ZENO_GAP) / v1) / np.log(e)))
    flights = 2.0 * v1 * e ** np.arange(n - 1) / g
    return t1 + np.concatenate([[0.0], np.cumsum(flights)]), t1 + 2.0 * v1 / (g * (1.0 - e))


BALL_TIMES, T_INF = ball_closed_form()


def ball_accuracy(run: Run) -> tuple[float, str]:
    err, known = max_err(run.times[:N_BALL_CHECK], BALL_TIMES[:N_BALL_CHECK])
    acc = f"t_last-t_inf={run.t_last - T_INF:+.1e}"
    if math.isnan(err):
        return abs(run.t_last - T_INF), f"{run.n} imp, {acc}"
    return err, f"{run.n} imp, max|dt_k|={err:.1e}{known}, {acc}"


def ball_scipy(rtol: float, samples: float | None = None) -> Run:
    """Flight by solve_ivp with a terminal event on h, Newton's law v+ = -e v-, restart; rest once
    the post-impact velocity is below sqrt(2 g zeno_gap). With ``samples`` the solution is also
    computed on that output grid (t_eval)."""
    g, e = BALL["g"], BALL["e"]
    v_rest = np.sqrt(2.0 * g * ZENO_GAP)

    def rhs(t, y):
        return [y[1], -g]

    def floor(t, y):
        return y[0]
    floor.terminal, floor.direction = True, -1

    t, y, impacts, nfev = 0.0, [BALL["h0"], BALL["v0"]], [], 0
    while t < BALL_STOP:
        t_eval = grid_in(t, BALL_STOP, samples) if samples else None
        sol = solve_ivp(rhs, (t, BALL_STOP), y, rtol=rtol, atol=1e-2 * rtol, events=floor, t_eval=t_eval)
        nfev += sol.nfev
        if sol.status != 1:              # reached the stop time in flight
            return Run(np.array(impacts), len(impacts), impacts[-1] if impacts else math.nan,
                       dict(h=sol.y[0, -1], v=sol.y[1, -1]), rhs=nfev)
        t = sol.t_events[0][0]
        v_plus = -e * sol.y_events[0][0][1]
        impacts.append(t)
        if v_plus < v_rest:              # the rest of the series is below resolution: rest
            return Run(np.array(impacts), len(impacts), t + 2.0 * v_plus / (g * (1.0 - e)), dict(h=0.0, v=0.0),
                       rhs=nfev)
        y = [0.0, v_plus]
    return Run(np.array(impacts), len(impacts), impacts[-1], dict(h=0.0, v=0.0), rhs=nfev)


def ball_workload(run_ref: Callable[[list[str]], Run]) -> Workload:
    args = [BALL["g"], BALL["e"], BALL["h0"], BALL["v0"], BALL_STOP, ZENO_GAP]
    return Workload(f"BouncingBall {BALL_STOP:g} s", BALL, BALL_STOP, ["h", "v"], ball_accuracy,
                    ball_scipy, {"C ref, closed form": ["ball", *map(repr, args)]}, run_ref,
                    [f"closed form: {len(BALL_TIMES)} impacts (the last with v+ < sqrt(2 g zeno_gap)), "
                     f"t_inf = {T_INF:.6f} s"])


# ------------------------------------------------------------ CircleBilliard

BILLIARD = dict(x0=0.1, y0=-0.2, vx0=0.7, vy0=0.4)
E0_BILLIARD = 0.5 * (BILLIARD["vx0"] ** 2 + BILLIARD["vy0"] ** 2)


def billiard_closed_form(n: int):
    """Exact impact times in the unit disk with u = 0, in extended precision.

    The first flight solves |p0 + v0 t| = 1. Speed and angular momentum l = x vy - y vx are
    conserved, so every later chord lies at distance d = |l| / |v| from the centre: length
    2 sqrt(1 - d^2), flight time T = 2 sqrt(1 - d^2) / |v|, hence t_k = t_1 + (k - 1) T."""
    L = np.longdouble
    p = np.array([BILLIARD["x0"], BILLIARD["y0"]], dtype=L)
    v = np.array([BILLIARD["vx0"], BILLIARD["vy0"]], dtype=L)
    a, b, c = v @ v, p @ v, p @ p - 1
    t1 = (-b + np.sqrt(b * b - a * c)) / a
    l = p[0] * v[1] - p[1] * v[0]
    T = 2 * np.sqrt(1 - l * l / a) / np.sqrt(a)
    return t1 + np.arange(n, dtype=L) * T, float(T)


def billiard_scipy(rtol: float, samples: float | None = None, n: int = 1000) -> Run:
    """Flight by solve_ivp with a terminal event on the gap (1 - x^2 - y^2) / 2, reflection of the
    event state's velocity on n = p / |p|, restart."""
    def rhs(t, y):
        return [y[2], y[3], 0.0, 0.0]

    def circle(t, y):
        return 0.5 * (1.0 - y[0] * y[0] - y[1] * y[1])
    circle.terminal, circle.direction = True, -1

    t, nfev = 0.0, 0
    y = np.array([BILLIARD["x0"], BILLIARD["y0"], BILLIARD["vx0"], BILLIARD["vy0"]])
    impacts = np.empty(n)
    for k in range(n):
        t_eval = grid_in(t, t + 10.0, samples) if samples else None
        sol = solve_ivp(rhs, (t, t + 10.0), y, rtol=rtol, atol=1e-2 * rtol, events=circle, t_eval=t_eval)
        nfev += sol.nfev
        if sol.status != 1:
            raise RuntimeError(f"scipy billiard: no impact within 10 s after t = {t}")
        t = sol.t_events[0][0]
        y = sol.y_events[0][0].copy()
        nrm = y[:2] / np.hypot(y[0], y[1])
        y[2:] -= 2.0 * (y[2:] @ nrm) * nrm
        impacts[k] = t
    return Run(impacts, n, t, dict(energy=0.5 * (y[2] ** 2 + y[3] ** 2)), rhs=nfev)


def billiard_workload(n: int, run_ref: Callable[[list[str]], Run]) -> Workload:
    exact, T = billiard_closed_form(n)
    exact64 = exact.astype(float)
    refl = run_ref(["billiard", *map(repr, BILLIARD.values()), str(n), "0"])

    def accuracy(run: Run) -> tuple[float, str]:
        de = run.final["energy"] - E0_BILLIARD
        err, known = max_err(run.times, exact64)
        if run.n != n:
            return math.inf, f"{run.n} impacts, not {n}"
        if math.isnan(err):
            err, known = abs(run.t_last - exact64[-1]), " (the last)"
        return err, f"max|dt_k|={err:.1e}{known}, dE={de:+.0e}"

    stop = float(exact[-1]) + 0.5 * T       # halfway between impact n and n + 1
    return Workload(f"CircleBilliard {n}", BILLIARD, stop, ["energy"], accuracy,
                    partial(billiard_scipy, n=n), {"C ref, reflections": ["billiard", *map(repr, BILLIARD.values()),
                                                                         str(n)]}, run_ref,
                    [f"exact: t_k = t_1 + (k-1) T, t_1 = {float(exact[0]):.15f} s, T = {T:.15f} s, "
                     f"t_{n} = {float(exact[-1]):.12f} s (stop {stop:.3f} s); the C reflections deviate from it "
                     f"by max {np.max(np.abs(refl.times - exact64)):.1e} s"])


# ------------------------------------------------------------ TwoLinkArm

ARM = dict(l1=0.5, l2=0.5, m1=1.0, m2=1.0, I1=1.0, I2=1.0, g=9.8, en=1.0,
           theta10=0.9, theta20=-1.6, omega10=0.0, omega20=0.0, tau1=0.0, tau2=0.0)
ARM_STOP = 4.0
ARM_STATE = ["theta1", "theta2", "omega1", "omega2"]


def arm_mass(q):
    l1, l2, m1, m2 = ARM["l1"], ARM["l2"], ARM["m1"], ARM["m2"]
    c2 = math.cos(q[1])
    m22 = ARM["I2"] + m2 * l2 * l2 / 4.0
    m12 = m22 + m2 * l1 * l2 * c2 / 2.0
    m11 = m1 * l1 * l1 / 4.0 + ARM["I1"] + ARM["I2"] + m2 * (l1 * l1 + l2 * l2 / 4.0 + l1 * l2 * c2)
    return m11, m12, m22


def arm_rhs(t, y):
    """y = (theta1, theta2, omega1, omega2); plant_src/two_link_arm/model.c's M and F."""
    l1, l2, m1, m2, g = ARM["l1"], ARM["l2"], ARM["m1"], ARM["m2"], ARM["g"]
    m11, m12, m22 = arm_mass(y)
    h, c12 = m2 * l1 * l2 * math.sin(y[1]), math.cos(y[0] + y[1])
    f1 = ARM["tau1"] + h * (y[2] * y[3] + y[3] * y[3] / 2.0) - g * (l1 * math.cos(y[0]) * (m2 + m1 / 2.0)
                                                                     + m2 * l2 * c12 / 2.0)
    f2 = ARM["tau2"] - h * y[2] * y[2] / 2.0 - g * m2 * l2 * c12 / 2.0
    det = m11 * m22 - m12 * m12
    return [y[2], y[3], (m22 * f1 - m12 * f2) / det, (m11 * f2 - m12 * f1) / det]


def arm_gap(t, y):
    return ARM["l1"] * math.sin(y[0]) + ARM["l2"] * math.sin(y[0] + y[1])


arm_gap.terminal, arm_gap.direction = True, -1


def arm_energy(y) -> float:
    l1, l2, m1, m2, g = ARM["l1"], ARM["l2"], ARM["m1"], ARM["m2"], ARM["g"]
    m11, m12, m22 = arm_mass(y)
    kinetic = 0.5 * (m11 * y[2] ** 2 + 2.0 * m12 * y[2] * y[3] + m22 * y[3] ** 2)
    s1, s12 = math.sin(y[0]), math.sin(y[0] + y[1])
    return kinetic + g * (m1 * l1 / 2.0 * s1 + m2 * (l1 * s1 + l2 / 2.0 * s12))


def arm_scipy(rtol: float, samples: float | None = None, method: str = "RK45", atol: float | None = None) -> Run:
    """solve_ivp with a terminal event on the end effector's height, Newton's law, restart."""
    e, l1, l2 = ARM["en"], ARM["l1"], ARM["l2"]
    t, y = 0.0, np.array([ARM["theta10"], ARM["theta20"], ARM["omega10"], ARM["omega20"]])
    impacts, nfev = [], 0
    while True:
        t_eval = grid_in(t, ARM_STOP, samples) if samples else None
        sol = solve_ivp(arm_rhs, (t, ARM_STOP), y, method=method, rtol=rtol, atol=1e-2 * rtol if atol is None else atol,
                        events=arm_gap, t_eval=t_eval)
        nfev += sol.nfev
        if sol.status != 1:
            y = sol.y[:, -1]
            return Run(np.array(impacts), len(impacts), impacts[-1] if impacts else math.nan,
                       {**dict(zip(ARM_STATE, y)), "energy": arm_energy(y)}, rhs=nfev)
        t, y = sol.t_events[0][0], sol.y_events[0][0].copy()
        impacts.append(t)
        m11, m12, m22 = arm_mass(y)
        w1, w2 = l1 * math.cos(y[0]) + l2 * math.cos(y[0] + y[1]), l2 * math.cos(y[0] + y[1])
        det = m11 * m22 - m12 * m12
        mw1, mw2 = (m22 * w1 - m12 * w2) / det, (m11 * w2 - m12 * w1) / det       # M^-1 W^T
        p = (1.0 + e) * (w1 * y[2] + w2 * y[3]) / (w1 * mw1 + w2 * mw2)
        y[2] -= p * mw1
        y[3] -= p * mw2


def arm_workload(run_ref: Callable[[list[str]], Run]) -> Workload:
    ref = arm_scipy(1e-13, method="DOP853", atol=1e-15)
    e0 = arm_energy([ARM["theta10"], ARM["theta20"], ARM["omega10"], ARM["omega20"]])

    def accuracy(run: Run) -> tuple[float, str]:
        de = run.final["energy"] - e0
        dq = max(abs(run.final[k] - ref.final[k]) for k in ARM_STATE)
        if run.n != ref.n:
            return math.inf, f"{run.n} impacts, not {ref.n}, dE={de:+.0e}"
        err, known = max_err(run.times, ref.times)
        if math.isnan(err):
            err, known = abs(run.t_last - ref.times[-1]), " (the last)"
        return err, f"max|dt_k|={err:.1e}{known}, |dy(T)|={dq:.0e}, dE={de:+.0e}"

    names = ["l1", "l2", "m1", "m2", "I1", "I2", "g"]
    state = [ARM[k] for k in ("theta10", "theta20", "omega10", "omega20")]
    refs = {f"C ref, RK45 rtol={rtol:.0e}": ["arm", repr(rtol), repr(ARM_STOP), repr(ARM["en"]), repr(ARM["tau1"]),
                                             repr(ARM["tau2"]), *map(repr, state), *(repr(ARM[k]) for k in names)]
            for rtol in C_SWEEP}
    rk45 = arm_scipy(1e-12)
    c12 = run_ref([*refs[f"C ref, RK45 rtol={C_SWEEP[-1]:.0e}"], "0"])
    return Workload(f"TwoLinkArm {ARM_STOP:g} s", ARM, ARM_STOP, [*ARM_STATE, "energy"], accuracy,
                    arm_scipy, refs, run_ref,
                    [f"en = {ARM['en']:g}, tau = 0, no wall; reference solve_ivp(DOP853, rtol=1e-13, atol=1e-15): "
                     f"{ref.n} impacts at {', '.join(f'{t:.4f}' for t in ref.times)} s, E = {e0:.6f} J;",
                     f"its distance to scipy RK45 at 1e-12: max|dt_k| = {max_err(rk45.times, ref.times)[0]:.1e} s, "
                     f"to the C ref at 1e-12: {max_err(c12.times, ref.times)[0]:.1e} s"])


# ====================================================================== 1. workloads

def pick_matched(errs: dict[str, float], target: float) -> str:
    """The first (loosest) contestant whose error is within MATCH_FACTOR of `target`; else the most accurate."""
    ok = [k for k, e in errs.items() if e <= MATCH_FACTOR * target]
    return ok[0] if ok else min(errs, key=errs.get)


def workload_section(w: Workload, fmu_t: FMU, counter_fmu: Path, repeat: int) -> list[str]:
    scipy_names = {f"scipy RK45 rtol={rtol:.0e}": rtol for rtol in SWEEP}
    variants = fmu_variants(w)
    contestants = {name: partial(w.scipy, rtol) for name, rtol in scipy_names.items()}
    contestants |= {name: partial(w.run_ref, [*args, "0.05"]) for name, args in w.refs.items()}
    contestants |= {name: partial(v, fmu_t) for name, v in variants.items()}
    warm = {name: fn() for name, fn in contestants.items()}           # untimed: the accuracy
    acc = {name: w.accuracy(run) for name, run in warm.items()}
    name_a = next(iter(variants))
    matched = pick_matched({k: acc[k][0] for k in scipy_names}, acc[name_a][0])
    matched_c = pick_matched({k: acc[k][0] for k in w.refs}, acc[name_a][0])
    like = f"scipy rtol={scipy_names[matched]:.0e} + {OUTPUT_STEP:g} s t_eval"
    contestants[like] = partial(w.scipy, scipy_names[matched], OUTPUT_STEP)
    warm[like] = contestants[like]()
    acc[like] = w.accuracy(warm[like])
    times = interleaved(contestants, repeat)
    wall = {name: (statistics.median(r.seconds for r in times[name][1]) if name in w.refs else times[name][0])
            for name in contestants}
    counts = {}
    for name, v in variants.items():
        run, c = counted(counter_fmu, v)
        same = run.n == warm[name].n and all(np.isclose(run.final[k], warm[name].final[k], rtol=0, atol=1e-12)
                                             for k in w.final)
        counts[name] = fmt_counters(c) + ("" if same else "  (the counter build's result differs!)")
    t_s, t_c = wall[matched], wall[matched_c]
    print(f"\n{w.title}: median of {repeat} interleaved runs after a warm-up; x scipy = t({matched}) / t, "
          f"t/C = t / t({matched_c})")
    for note in w.notes:
        print(f"  {note}")
    print(f"  {'contestant':<33} {'wall [ms]':>10} {'x scipy':>8} {'t/C':>8}  {'accuracy [s, J]':<57} work")
    order = [*scipy_names, like, *w.refs, *variants]
    for name in order:
        run = warm[name]
        mark = " <" if name in (matched, matched_c) else "  "
        if name in variants:
            work = f"{run.steps} doSteps, {run.rollbacks} rollbacks; {counts[name]}"
        else:
            work = f"rhs {run.rhs}" if run.rhs is not None else "no rhs (closed form)"
        print(f"  {name:<31}{mark} {1e3 * wall[name]:10.4g} {t_s / wall[name]:8.3g} {wall[name] / t_c:8.3g}  "
              f"{acc[name][1]:<57} {work}")
    print(f"  <: the matched-accuracy references (loosest within {MATCH_FACTOR:g}x of FMU (a)'s error "
          f"{acc[name_a][0]:.1e}, or the most accurate); {COUNTER_LEGEND}")
    name_b = list(variants)[1]
    return [f"{w.title}: scipy / FMU (a) = {t_s / wall[name_a]:.3g}, scipy / FMU (b) = {t_s / wall[name_b]:.3g} "
            f"(project target >= {TARGET:g}); FMU (a) / C ref = {wall[name_a] / t_c:.3g}, "
            f"FMU (b) / C ref = {wall[name_b] / t_c:.3g} (no target: the floor)"]


# ====================================================================== 2. served from the dense output

def plain_table(w: Workload, counter_fmu: Path, steps: list[float]) -> dict[float, tuple[Run, dict]]:
    """Fixed-grid doSteps over the horizon at each step (and one doStep over all of it), counted."""
    return {h: counted(counter_fmu, lambda fmu: Plain(fmu, w.params, w.final)(w.stop, h)) for h in [w.stop, *steps]}


def dense_section(w: Workload, runs: dict[float, tuple[Run, dict]]) -> list[str]:
    one = runs[w.stop][1]["accepted"]
    print(f"\n  {w.title}: fixed-grid doSteps, no rollback (counter build); one doStep over {w.stop:g} s: "
          f"{fmt_counters(runs[w.stop][1])}")
    print(f"  {'comm. step [s]':>14} {'doSteps':>8} {'accepted':>8} {'trials':>7} {'served':>8} {'rhs':>6} "
          f"{'evaluations':>11} {'accepted/one':>12}  accuracy")
    worst = 0.0
    for h, (run, c) in runs.items():
        if h == w.stop:
            continue
        r = ratio(c["accepted"], one)
        worst = max(worst, r)
        print(f"  {h:14g} {run.steps:8d} {c['accepted']:8d} {c['trials']:7d} {c['served']:8d} {c['rhs']:6d} "
              f"{c['evaluations']:11d} {r:12.2f}  {w.accuracy(run)[1]}")
    return [f"{w.title}: max over {DENSE_STEPS[0]:g} .. {DENSE_STEPS[-1]:g} s of accepted integrator steps / "
            f"one doStep's = {worst:.2f} (target <= {DENSE_TARGET:g})"]


def host_section(exe: Path, current: Path, baseline: Path | None, label: str, repeat: int, tmp: Path) -> list[str]:
    """step_host at HOST_STEP on the ball, this tree's FMU and the baseline's, interleaved."""
    builds = {"this tree": current, **({label: baseline} if baseline else {})}
    cmds, vrs = {}, {}
    for name, path in builds.items():
        md = fmpy.read_model_description(str(path))
        unzipdir = tmp / f"host-{len(cmds)}"
        fmpy.extract(str(path), str(unzipdir))
        outputs = [v for v in md.modelVariables if v.name in ("h", "v", "t_event", "impacts")]
        vrs[name] = {v.name: v.valueReference for v in outputs}
        cmds[name] = partial(run_step_host, step_host_command(exe, unzipdir, md, BALL_STOP, HOST_STEP, BALL, outputs))
    runs = interleaved(cmds, repeat)
    med = {name: statistics.median(r["us_per_step"] * r["steps"] * 1e-6 for r in runs[name][1]) for name in builds}
    print(f"\n  C host (step_host.c) on BouncingBall, {HOST_STEP:g} s grid over {BALL_STOP:g} s, h, v, t_event, "
          f"impacts read after every step; median of {repeat} interleaved runs (its stepping loop)")
    finals = {}
    for name in builds:
        r, vr = runs[name][1][-1], vrs[name]
        finals[name] = (r[vr["h"]], r[vr["v"]])
        print(f"  {name:>12}: {1e3 * med[name]:9.2f} ms  {1e6 * med[name] / r['steps']:6.3f} us/step  "
              f"{r[vr['impacts']]:.0f} impacts (closed form {len(BALL_TIMES)}), last event at "
              f"t_inf{r[vr['t_event']] - T_INF:+.1e} s, h, v at {BALL_STOP:g} s = {finals[name][0]:.1e}, "
              f"{finals[name][1]:.1e}")
    if baseline:
        diff = max(abs(a - b) for a, b in zip(finals["this tree"], finals[label]))
        print(f"  max |h, v at {BALL_STOP:g} s, {label} - this tree| = {diff:.1e}")
        return [f"BouncingBall: C host wall time at {HOST_STEP:g} s, {label} / this tree = "
                f"{med[label] / med['this tree']:.2f} (target >= {HOST_TARGET:g})"]
    return []


# ====================================================================== 3. rollback

def rollback_section(w: Workload, counter_fmu: Path, plain: dict[float, tuple[Run, dict]]) -> list[str]:
    print(f"\n  {w.title}: simulate_plant (events located, rollbacks) / fixed-grid doSteps of 2. at the same step, "
          f"same counter FMU")
    print(f"  {'comm. step [s]':>14} {'doSteps':>8} {'rollbacks':>9} {'trials':>7} {'replayed':>8} {'rhs':>6} "
          f"{'rhs/plain':>9} {'ev/plain':>8}  accuracy")
    worst = worst_ev = 0.0
    for h in ROLLBACK_STEPS:
        run, c = counted(counter_fmu, partial(master_run, params=w.params, stop=w.stop, step=h, final=w.final))
        p = plain[h][1]
        r, r_ev = ratio(c["rhs"], p["rhs"]), ratio(c["evaluations"], p["evaluations"])
        worst, worst_ev = max(worst, r), max(worst_ev, r_ev)
        print(f"  {h:14g} {run.steps:8d} {run.rollbacks:9d} {c['trials']:7d} {c['replayed']:8d} {c['rhs']:6d} "
              f"{r:9.2f} {r_ev:8.2f}  {w.accuracy(run)[1]}")
    return [f"{w.title}: max over {ROLLBACK_STEPS[0]:g} .. {ROLLBACK_STEPS[-1]:g} s of rhs through the master / plain "
            f"stepping's = {worst:.2f}, evaluations = {worst_ev:.2f} (target <= {ROLLBACK_TARGET:g})"]


# ====================================================================== main

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, help="timed runs of each contestant, interleaved (default 5, 1 with --quick)")
    ap.add_argument("--quick", action="store_true", help="a smoke run: 100 billiard impacts, one timed run each")
    ap.add_argument("--no-build", action="store_true", help="time fmus/*.fmu as they are (the counter build is "
                                                            "still made in build/bench_plants/ if needed)")
    ap.add_argument("--baseline", default=BASELINE, help=f"the commit the C host's time is compared with (default "
                                                         f"{BASELINE}; '' for none)")
    args = ap.parse_args(argv)
    repeat = args.repeat or (1 if args.quick else 5)

    python = os.path.relpath(sys.executable, ROOT) if sys.executable.startswith(str(ROOT)) else sys.executable
    command = " ".join([python, os.path.relpath(__file__, ROOT), *(sys.argv[1:] if argv is None else argv)])
    print(f"$ {command}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"fmpy {fmpy.__version__}, {platform.machine()} {platform.system()}, {os.cpu_count()} cores")
    timing = shipped_plants() if args.no_build else build_plants("plain", [])
    counting = build_plants("counters", COUNTER_FLAGS)
    print("timed FMUs: " + ", ".join(os.path.relpath(p, ROOT) for p in timing.values())
          + "; counted: " + ", ".join(os.path.relpath(p, ROOT) for p in counting.values()))

    with tempfile.TemporaryDirectory(prefix="bench_plants-") as tmp:
        tmp = Path(tmp)
        exe = compile_c(ROOT / "benchmarks" / "plants_ref.c", tmp / "plants_ref", "-lm")
        ref = partial(run_ref, str(exe))
        fmus = {name: FMU(timing[name]) for name in PLANTS}
        try:
            workloads = {"BouncingBall": ball_workload(ref),
                         "CircleBilliard": billiard_workload(100 if args.quick else 1000, ref),
                         "TwoLinkArm": arm_workload(ref)}
            summary = {"1. speed-ups": [], "2. served from the dense output": [], "3. after a rollback": []}
            print("\n1. Workloads against scipy and a compiled reference")
            for name, w in workloads.items():
                summary["1. speed-ups"] += workload_section(w, fmus[name], counting[name], repeat)

            print("\n2. Communication points served from the dense output")
            plain = {name: plain_table(workloads[name], counting[name], DENSE_STEPS)
                     for name in ("BouncingBall", "TwoLinkArm")}
            for name, runs in plain.items():
                summary["2. served from the dense output"] += dense_section(workloads[name], runs)
            host = compile_step_host(tmp)
            with contextlib.ExitStack() as stack:
                baseline = None
                if args.baseline:
                    try:
                        ball_dir = f"plant_src/{PLANTS['BouncingBall']}"
                        tree = stack.enter_context(baseline_tree(args.baseline, [ball_dir]))
                        baseline = tree / "fmus" / "BouncingBall.fmu"
                    except BaselineUnavailable as err:
                        print(f"\n  baseline {args.baseline}: not available here ({err})")
                summary["2. served from the dense output"] += host_section(host, timing["BouncingBall"], baseline,
                                                                           args.baseline, repeat, tmp)

            print("\n3. No re-integration after a rollback")
            for name, runs in plain.items():
                summary["3. after a rollback"] += rollback_section(workloads[name], counting[name], runs)
            print(f"\nThe ratios against their targets ({command})")
            for section, lines in summary.items():
                print(f"  {section}")
                for line in lines:
                    print(f"    {line}")
        finally:
            for f in fmus.values():
                f.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
