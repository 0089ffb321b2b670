"""Speed of the plant FMUs against a straightforward scipy ``solve_ivp``-with-events reference.

Two workloads, each run in this one process so the ratios compare like with like:

1. BouncingBall (m=1, g=9.81, e=0.8, h0=1, v0=0) for 10 s, through the accumulation of impacts at
   t_inf = t1 + 2 v1 / (g (1 - e)) = 4.0637 s and the rest on the floor after it;
2. CircleBilliard (unit disk, e=1, u=0, x0=0.1, y0=-0.2, vx0=0.7, vy0=0.4) for 1000 impacts.

Contestants:

scipy      ``solve_ivp`` (RK45, same Dormand-Prince 5(4) pair as the FMU kernel) with a terminal
           event on the gap (direction -1), the impact law applied to the event state, restart.
           Ball: restarts stop once the post-impact velocity is below sqrt(2 g zeno_gap), i.e. the
           next bounce would rise less than the FMU's ``zeno_gap`` (1e-10 m); the ball then rests
           at h = 0 and the remaining tail 2 v+ / (g (1 - e)) is added to give its rest time.
           Billiard: reflection v+ = v- - 2 (v-.n) n, n = p / |p| at the event state.
           rtol is swept; the loosest rtol (atol = 1e-2 rtol) whose accuracy is within 2x of the
           FMU's event-located run (a), or better, is the matched-accuracy reference for the
           speed-ups (events only, no output samples). The same run with ``t_eval`` on the
           0.01 s grid is shown as well, the like-for-like partner of (a).
FMU (a)    ``cosim.master.simulate_plant`` with one doStep per 0.01 s output interval and
           rollback event location (every impact becomes a communication point).
FMU (b)    one doStep over the whole horizon (kernel speed alone); t_event/impacts read at the end.
FMU (b')   doSteps of 1 s without rollback; impacts/t_event read after each step.
FMU (c)    ``simulate_plant`` on a coarse 1 s grid: rollback event location, few output samples.

Accuracy: ball, max |t_k - closed form| over the first 30 impacts and the error of the
accumulation (rest) time; billiard, max |t_k - exact| over the 1000 impacts against the closed
form t_k = t_1 + (k-1) T (checked against a numpy reflection-by-reflection computation) and the
energy drift. Variants that only see the end state report the last event's error instead.

Each FMU run includes ``initialize`` (reset, parameters, initialization mode), not the one-off
unzip and instantiation. Times are the best of several runs (time.perf_counter). Nothing here
asserts on time: it prints what it measures.

    .venv/bin/python benchmarks/bench_plants.py [--repeat N] [--no-build]
"""
from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np
import scipy
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import fmpy  # noqa: E402

from cosim.contract import KERNEL_KINDS, EventKind, mask_output  # noqa: E402
from cosim.fmu import FMU  # noqa: E402
from cosim.master import simulate_plant  # noqa: E402

OUTPUT_STEP = 0.01
COARSE_STEP = 1.0
SWEEP = [1e-3, 1e-6, 1e-8, 1e-10, 1e-12]
MATCH_FACTOR = 2.0
TARGET = 50.0


def best_of(fn, repeat: int, budget: float = 20.0):
    """Best wall time of ``fn()`` over up to ``repeat`` runs (at least 3, fewer extra runs once
    ``budget`` seconds are spent), and the value of its last run."""
    best, spent, n = np.inf, 0.0, 0
    while n < max(3, repeat) and (n < 3 or spent < budget):
        t0 = time.perf_counter()
        value = fn()
        dt = time.perf_counter() - t0
        best, spent, n = min(best, dt), spent + dt, n + 1
    return best, value


# ====================================================================== BouncingBall

BALL = dict(m=1.0, g=9.81, e=0.8, h0=1.0, v0=0.0)
BALL_STOP = 10.0
N_BALL_CHECK = 30
ZENO_GAP = 1e-10  # the FMU's default zeno_gap parameter


def ball_closed_form(n: int):
    """Impact times t_k (k = 1..n) and the accumulation time of the ball dropped from rest."""
    g, e, h0 = BALL["g"], BALL["e"], BALL["h0"]
    t1 = np.sqrt(2.0 * h0 / g)
    v1 = e * g * t1                      # speed after the first impact
    flights = 2.0 * v1 * e ** np.arange(n - 1) / g
    times = t1 + np.concatenate([[0.0], np.cumsum(flights)])
    return times, t1 + 2.0 * v1 / (g * (1.0 - e))


def grid_in(t0: float, t1: float, step: float):
    """The output grid points k * step in (t0, t1]."""
    return np.arange(np.floor(t0 / step) + 1, np.floor(t1 / step) + 1) * step


def ball_scipy(rtol: float, atol: float, samples: float | None = None):
    """Flight by solve_ivp with a terminal event on h, Newton's law v+ = -e v-, restart; rest once
    the post-impact velocity is below sqrt(2 g zeno_gap). Returns (impact times, rest time).
    With ``samples`` the solution is also returned on that output grid (t_eval)."""
    g, e = BALL["g"], BALL["e"]
    v_rest = np.sqrt(2.0 * g * ZENO_GAP)

    def rhs(t, y):
        return [y[1], -g]

    def floor(t, y):
        return y[0]
    floor.terminal, floor.direction = True, -1

    t, y, impacts, out = 0.0, [BALL["h0"], BALL["v0"]], [], []
    while t < BALL_STOP:
        t_eval = grid_in(t, BALL_STOP, samples) if samples else None
        sol = solve_ivp(rhs, (t, BALL_STOP), y, rtol=rtol, atol=atol, events=floor, t_eval=t_eval)
        out.append(sol.y)
        if sol.status != 1:              # reached the stop time in flight
            return np.array(impacts), np.inf
        t = sol.t_events[0][0]
        v_plus = -e * sol.y_events[0][0][1]
        impacts.append(t)
        if v_plus < v_rest:              # the rest of the series is below resolution: rest
            return np.array(impacts), t + 2.0 * v_plus / (g * (1.0 - e))
        y = [0.0, v_plus]
    return np.array(impacts), np.inf


def ball_fmu_grid(fmu: FMU, step: float):
    fmu.initialize(parameters=BALL)
    res = simulate_plant(fmu, BALL_STOP, step, outputs=["h", "v", "impacts", "in_contact"])
    closed = [e.t for e in res.events if e.kind == EventKind.CLOSED]
    return dict(impacts=res.impact_times(), t_rest=closed[0] if closed else np.inf, steps=res.steps,
                rollbacks=res.rollbacks, final=(fmu.get("h"), fmu.get("v"), fmu.get("in_contact")))


def fmu_plain_steps(fmu: FMU, parameters: dict, stop: float, step: float):
    """doSteps of ``step`` without rollback; the impact time is read from t_event whenever a
    step held exactly one impact (NaN where it held several). Returns (those times, the number
    of impacts and t_event at the end)."""
    fmu.initialize(parameters=parameters)
    times, n, k, t = [], 0, 1, 0.0
    while t < stop:
        t_next = min(k * step, stop)
        fmu.step(t, t_next - t)
        m = fmu.get("impacts")
        if m > n:
            times += [fmu.get("t_event") if m == n + 1 else np.nan] * (m - n)
            n = m
        t, k = t_next, k + 1
    return np.array(times), n, fmu.get("t_event")


def ball_fmu_one_step(fmu: FMU):
    fmu.initialize(parameters=BALL)
    fmu.step(0.0, BALL_STOP)
    closing = next(k for k in KERNEL_KINDS if k.kind == EventKind.CLOSED)
    closed = fmu.get(mask_output("last", closing))     # the contacts closed at the step's last event
    return dict(n=fmu.get("impacts"), t_event=fmu.get("t_event"), kind="contact closed" if closed else "other",
                final=(fmu.get("h"), fmu.get("v"), fmu.get("in_contact")))


# ====================================================================== CircleBilliard

BILLIARD = dict(x0=0.1, y0=-0.2, vx0=0.7, vy0=0.4)
N_IMPACTS = 1000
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


def billiard_reflections(n: int):
    """The same by straight flights and reflections, one impact after the other (numpy float64):
    next impact where |p + v t| = 1, then v+ = v- - 2 (v-.n) n with n = p / |p|."""
    p = np.array([BILLIARD["x0"], BILLIARD["y0"]])
    v = np.array([BILLIARD["vx0"], BILLIARD["vy0"]])
    t, out = 0.0, np.empty(n)
    for k in range(n):
        a, b, c = v @ v, p @ v, p @ p - 1.0
        d = np.sqrt(b * b - a * c)
        dt = (-b + d) / a if b <= 0.0 else -c / (b + d)   # the positive root, without cancellation
        t += dt
        p = p + v * dt
        p /= np.hypot(p[0], p[1])
        v = v - 2.0 * (v @ p) * p
        out[k] = t
    return out


def billiard_scipy(rtol: float, atol: float, n: int = N_IMPACTS, samples: float | None = None):
    """Flight by solve_ivp with a terminal event on the gap (1 - x^2 - y^2) / 2, reflection of the
    event state's velocity on n = p / |p|, restart. Returns (impact times, final energy).
    With ``samples`` the solution is also returned on that output grid (t_eval)."""
    def rhs(t, y):
        return [y[2], y[3], 0.0, 0.0]

    def circle(t, y):
        return 0.5 * (1.0 - y[0] * y[0] - y[1] * y[1])
    circle.terminal, circle.direction = True, -1

    t = 0.0
    y = np.array([BILLIARD["x0"], BILLIARD["y0"], BILLIARD["vx0"], BILLIARD["vy0"]])
    impacts, out = np.empty(n), []
    for k in range(n):
        t_eval = grid_in(t, t + 10.0, samples) if samples else None
        sol = solve_ivp(rhs, (t, t + 10.0), y, rtol=rtol, atol=atol, events=circle, t_eval=t_eval)
        out.append(sol.y)
        if sol.status != 1:
            raise RuntimeError(f"scipy billiard: no impact within 10 s after t = {t}")
        t = sol.t_events[0][0]
        y = sol.y_events[0][0].copy()
        nrm = y[:2] / np.hypot(y[0], y[1])
        y[2:] -= 2.0 * (y[2:] @ nrm) * nrm
        impacts[k] = t
    return impacts, 0.5 * (y[2] ** 2 + y[3] ** 2)


def billiard_fmu_grid(fmu: FMU, stop: float, step: float, outputs: list[str]):
    fmu.initialize(parameters=BILLIARD)
    res = simulate_plant(fmu, stop, step, outputs=outputs)
    return dict(impacts=res.impact_times(), energy=fmu.get("energy"), steps=res.steps, rollbacks=res.rollbacks)


def billiard_fmu_one_step(fmu: FMU, stop: float):
    fmu.initialize(parameters=BILLIARD)
    fmu.step(0.0, stop)
    return dict(n=fmu.get("impacts"), t_event=fmu.get("t_event"), energy=fmu.get("energy"))


# ====================================================================== report

def pick_matched(sweep: list[dict], target: float) -> dict:
    """The loosest rtol whose error is within MATCH_FACTOR of ours; else the most accurate."""
    ok = [s for s in sweep if s["err"] <= MATCH_FACTOR * target]
    return ok[0] if ok else min(sweep, key=lambda s: s["err"])


def fmt_ms(t: float) -> str:
    return f"{1e3 * t:10.3f}"


def print_sweep(name: str, sweep: list[dict], chosen: dict, what: str, ours: float):
    print(f"\n{name}: scipy solve_ivp(RK45) tolerance sweep (atol = 1e-2 rtol), {what}")
    for s in sweep:
        mark = "  <- matched-accuracy reference" if s is chosen else ""
        print(f"  rtol={s['rtol']:7.0e}  {fmt_ms(s['time'])} ms  err={s['err']:.2e}  {s['extra']}{mark}")
    ratio = ours / chosen["err"] if chosen["err"] > 0 else np.inf
    if ratio > MATCH_FACTOR:
        print(f"  note: the reference is MORE accurate than FMU (a) (err {ours:.2e}, {ratio:.0f}x larger); "
              f"no scipy tolerance is as coarse as ours")
    elif ratio < 1 / MATCH_FACTOR:
        print(f"  note: FMU (a) (err {ours:.2e}) is {1 / ratio:.0f}x more accurate than the best scipy run")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5, help="runs per measurement, the best is kept (>= 3)")
    ap.add_argument("--no-build", action="store_true", help="use fmus/*.fmu as they are")
    args = ap.parse_args(argv)

    if not args.no_build:
        from cosim.build import build_all
        build_all(log=None)
    print(f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}, "
          f"fmpy {fmpy.__version__}, {platform.machine()} {platform.system()}")
    rows = []   # (workload, variant, time, accuracy text, time of the scipy reference)

    # ------------------------------------------------------------ BouncingBall
    t_ref, t_inf = ball_closed_form(N_BALL_CHECK)
    ball = FMU(ROOT / "fmus" / "BouncingBall.fmu")
    try:
        ta, ra = best_of(lambda: ball_fmu_grid(ball, OUTPUT_STEP), args.repeat)
        tb, rb = best_of(lambda: ball_fmu_one_step(ball), max(args.repeat, 20))
        tp, (_, n_p, tev_p) = best_of(lambda: fmu_plain_steps(ball, BALL, BALL_STOP, COARSE_STEP), max(args.repeat, 20))
        tc, rc = best_of(lambda: ball_fmu_grid(ball, COARSE_STEP), args.repeat)
    finally:
        ball.close()
    err_a = np.max(np.abs(ra["impacts"][:N_BALL_CHECK] - t_ref))
    err_c = np.max(np.abs(rc["impacts"][:N_BALL_CHECK] - t_ref))
    sweep = []
    for rtol in SWEEP:
        t, (imp, t_rest) = best_of(lambda: ball_scipy(rtol, 1e-2 * rtol), args.repeat)
        sweep.append(dict(rtol=rtol, time=t, err=np.max(np.abs(imp[:N_BALL_CHECK] - t_ref)), t_rest=t_rest,
                          extra=f"{len(imp)} impacts, rest at t_inf{t_rest - t_inf:+.1e} s"))
    ref = pick_matched(sweep, err_a)
    ts, (imp_s, _) = best_of(lambda: ball_scipy(ref["rtol"], 1e-2 * ref["rtol"], samples=OUTPUT_STEP), args.repeat)
    err_s = np.max(np.abs(imp_s[:N_BALL_CHECK] - t_ref))
    print_sweep("BouncingBall", sweep, ref, f"err = max |t_k - closed form|, k = 1..{N_BALL_CHECK}", err_a)
    print(f"  FMU (a): {len(ra['impacts'])} impacts, contact closed at t_inf{ra['t_rest'] - t_inf:+.1e} s, "
          f"{ra['steps']} doSteps ({ra['rollbacks']} rollbacks); at 10 s h, v, in_contact = {ra['final']}")
    print(f"  FMU (b): impacts = {rb['n']}, last event (kind {rb['kind']}) at t_inf{rb['t_event'] - t_inf:+.1e} s; "
          f"at 10 s h, v, in_contact = {rb['final']}")
    print(f"  FMU (b'): impacts = {n_p}, last event at t_inf{tev_p - t_inf:+.1e} s")
    print(f"  FMU (c): {len(rc['impacts'])} impacts, {rc['steps']} doSteps ({rc['rollbacks']} rollbacks)")
    w = "BouncingBall 10 s"
    rows += [(w, f"scipy RK45 rtol={ref['rtol']:.0e}", ref["time"],
              f"max|dt_k|={ref['err']:.1e} |t_acc-t_inf|={abs(ref['t_rest'] - t_inf):.0e}", ref["time"]),
             (w, f"scipy + {OUTPUT_STEP} s t_eval", ts, f"max|dt_k|={err_s:.1e}", ref["time"]),
             (w, f"FMU (a) master {OUTPUT_STEP} s", ta,
              f"max|dt_k|={err_a:.1e} |t_acc-t_inf|={abs(ra['t_rest'] - t_inf):.0e}", ref["time"]),
             (w, "FMU (b) one doStep", tb, f"|t_acc-t_inf|={abs(rb['t_event'] - t_inf):.0e}", ref["time"]),
             (w, f"FMU (b') {COARSE_STEP:g} s doSteps", tp, f"|t_acc-t_inf|={abs(tev_p - t_inf):.0e}", ref["time"]),
             (w, f"FMU (c) master {COARSE_STEP:g} s", tc, f"max|dt_k|={err_c:.1e}", ref["time"])]

    # ------------------------------------------------------------ CircleBilliard
    exact, T = billiard_closed_form(N_IMPACTS)
    exact64 = exact.astype(float)
    refl = billiard_reflections(N_IMPACTS)
    stop = float(exact[-1]) + 0.5 * T       # halfway between impact 1000 and 1001
    bil = FMU(ROOT / "fmus" / "CircleBilliard.fmu")
    try:
        ta, ra = best_of(lambda: billiard_fmu_grid(bil, stop, OUTPUT_STEP, ["x", "y", "vx", "vy", "impacts", "energy"]),
                         args.repeat)
        tb, rb = best_of(lambda: billiard_fmu_one_step(bil, stop), max(args.repeat, 20))
        tp, (imp_p, n_p, _) = best_of(lambda: fmu_plain_steps(bil, BILLIARD, stop, COARSE_STEP), args.repeat)
        e_p = bil.get("energy")
        tc, rc = best_of(lambda: billiard_fmu_grid(bil, stop, COARSE_STEP, ["impacts", "energy"]), args.repeat)
    finally:
        bil.close()

    def imp_err(times):
        if len(times) != N_IMPACTS:
            return np.inf
        return np.max(np.abs(times - exact64))    # NaN (a step with 2 impacts) propagates
    err_a, err_c, err_p = imp_err(ra["impacts"]), imp_err(rc["impacts"]), imp_err(imp_p)
    sweep = []
    for rtol in SWEEP:
        t, (imp, energy) = best_of(lambda: billiard_scipy(rtol, 1e-2 * rtol), args.repeat)
        sweep.append(dict(rtol=rtol, time=t, err=imp_err(imp), dE=energy - E0_BILLIARD,
                          dev=np.max(np.abs(imp - ra["impacts"])) if len(ra["impacts"]) == N_IMPACTS else np.inf,
                          extra=f"energy drift {energy - E0_BILLIARD:+.1e} J"))
    for s in sweep:
        s["extra"] += f", max|t_scipy - t_FMU(a)| = {s['dev']:.1e} s"
    ref = pick_matched(sweep, err_a)
    ts, (imp_s, e_s) = best_of(lambda: billiard_scipy(ref["rtol"], 1e-2 * ref["rtol"], samples=OUTPUT_STEP),
                               args.repeat)
    print(f"\nCircleBilliard: exact impact times t_k = t_1 + (k-1) T, t_1 = {float(exact[0]):.15f} s, "
          f"T = {T:.15f} s, t_{N_IMPACTS} = {float(exact[-1]):.12f} s;")
    print(f"  numpy reflection-by-reflection (float64) deviates from it by max {np.max(np.abs(refl - exact64)):.1e} s")
    print_sweep("CircleBilliard", sweep, ref, f"err = max |t_k - exact|, k = 1..{N_IMPACTS}", err_a)
    print(f"  FMU (a): {len(ra['impacts'])} impacts, energy drift {ra['energy'] - E0_BILLIARD:+.1e} J, "
          f"{ra['steps']} doSteps ({ra['rollbacks']} rollbacks), stop = {stop:.3f} s")
    print(f"  FMU (b): impacts = {rb['n']}, last impact at t_{N_IMPACTS}{rb['t_event'] - exact64[-1]:+.1e} s, "
          f"energy drift {rb['energy'] - E0_BILLIARD:+.1e} J")
    print(f"  FMU (b'): impacts = {n_p}, energy drift {e_p - E0_BILLIARD:+.1e} J")
    print(f"  FMU (c): {len(rc['impacts'])} impacts, energy drift {rc['energy'] - E0_BILLIARD:+.1e} J, "
          f"{rc['steps']} doSteps ({rc['rollbacks']} rollbacks)")
    w = f"CircleBilliard {N_IMPACTS}"
    rows += [(w, f"scipy RK45 rtol={ref['rtol']:.0e}", ref["time"], f"max|dt_k|={ref['err']:.1e} dE={ref['dE']:+.0e}", ref["time"]),
             (w, f"scipy + {OUTPUT_STEP} s t_eval", ts,
              f"max|dt_k|={imp_err(imp_s):.1e} dE={e_s - E0_BILLIARD:+.0e}", ref["time"]),
             (w, f"FMU (a) master {OUTPUT_STEP} s", ta,
              f"max|dt_k|={err_a:.1e} dE={ra['energy'] - E0_BILLIARD:+.0e}", ref["time"]),
             (w, "FMU (b) one doStep", tb,
              f"|dt_1000|={abs(rb['t_event'] - exact64[-1]):.1e} dE={rb['energy'] - E0_BILLIARD:+.0e}", ref["time"]),
             (w, f"FMU (b') {COARSE_STEP:g} s doSteps", tp,
              f"max|dt_k|={err_p:.1e} dE={e_p - E0_BILLIARD:+.0e}", ref["time"]),
             (w, f"FMU (c) master {COARSE_STEP:g} s", tc,
              f"max|dt_k|={err_c:.1e} dE={rc['energy'] - E0_BILLIARD:+.0e}", ref["time"])]

    # ------------------------------------------------------------ table
    print(f"\nBest of >= 3 runs; speed-up = t(scipy, events only, matched accuracy) / t(variant); "
          f"project target >= {TARGET:g}x")
    head = f"{'workload':<19} {'variant':<23} {'wall [ms]':>10}  {'accuracy [s, J]':<38} {'speed-up':>9}"
    print(head)
    print("-" * len(head))
    for workload, variant, t, acc, t_scipy in rows:
        print(f"{workload:<19} {variant:<23} {fmt_ms(t)}  {acc:<38} {t_scipy / t:8.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
