"""Benchmark of the master's per-step overhead (printed ratios against targets; no assertion on time).

Every timing is the median of ``--repeat`` runs of each contestant, interleaved (A B C A B C ...)
in this one process, and is printed next to an agreement figure.

1. BouncingBall (e = 1: a bounce every 0.9 s, forever), 200 s on a 0.01 s grid (20 000 steps), all
   its Real and Integer outputs read after every step, driven by
   - ``fmpy.simulate_fmu`` (the FMU extracted and instantiated once, reset before each run),
   - the master on a fixed grid, and with events located,
   - benchmarks/step_host.c, a plain C host (compiled with gcc into a temporary directory), which
     times its stepping loop itself.
   A Python contestant's time is its whole run (initialization included) over its steps.
   Targets: master / fmpy per step <= 1/3; located / fixed-grid run <= 1.2; master / C host per
   step printed (the C host is the floor).
2. Scenarios, ``Scenario(path).run()`` (FMU extraction and instantiation included):
   scenarios/arm_cyclic_pdplus.toml, and scenarios/billiard_pentagon.toml with event location on,
   with only its time events (the controller's jumps) as communication points, and on a fixed
   grid; target: located / fixed-grid run <= 1.2.
3. arm_cyclic_pdplus at the commit before the event contract (``--baseline``, a git worktree with
   its own FMUs) and in this tree, each run in a fresh process, interleaved; target: half the time.

    .venv/bin/python benchmarks/bench_master.py             # builds the FMUs first if needed
    .venv/bin/python benchmarks/bench_master.py --repeat 9
    .venv/bin/python benchmarks/bench_master.py --quick     # a smoke test: 20 s of ball, one run each
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import fmpy
import numpy as np

from cosim.build import build_all
from cosim.components import FMUComponent
from cosim.fmu import FMU
from cosim.master import Master
from cosim.scenario import Scenario

from _common import (ROOT, BaselineUnavailable, baseline_tree, compile_step_host, interleaved, run_step_host,
                     step_host_command)
BASELINE = "22f393c"    # the commit before the event contract (issue 10's "today")


def ball_section(repeat: int, stop: float, tmp: Path) -> None:
    path, step, params = ROOT / "fmus" / "BouncingBall.fmu", 0.01, {"e": 1.0}
    md = fmpy.read_model_description(str(path))
    unzipdir = tmp / "BouncingBall"
    fmpy.extract(str(path), str(unzipdir))
    outputs = [v for v in md.modelVariables if v.causality == "output" and v.type in ("Real", "Integer")]
    names = [v.name for v in outputs]
    vr = {v.name: v.valueReference for v in md.modelVariables}

    comp = FMUComponent("ball", FMU(path), params)

    def master(locate):
        return lambda: Master({"ball": comp}, [], step, record=[f"ball.{n}" for n in names],
                              locate_events=locate).run(0.0, stop)

    slave = fmpy.fmi2.FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                                modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmpy")
    slave.instantiate()

    def fmpy_run():
        slave.reset()
        return fmpy.simulate_fmu(str(unzipdir), model_description=md, fmu_instance=slave, start_values=params,
                                 stop_time=stop, output_interval=step, output=names, terminate=False)

    host = step_host_command(compile_step_host(tmp), unzipdir, md, stop, step, params, outputs)
    runs = interleaved({"fmpy": fmpy_run, "fixed": master(False), "located": master(True),
                        "host": lambda: run_step_host(host)}, repeat)
    slave.freeInstance()
    comp.close()

    (t_fmpy, [*_, r_fmpy]), (t_fixed, [*_, fixed]), (t_loc, [*_, loc]) = runs["fmpy"], runs["fixed"], runs["located"]
    hosts = runs["host"][1]
    c = hosts[-1]
    us = {"fmpy": 1e6 * t_fmpy / (len(r_fmpy) - 1), "fixed": 1e6 * t_fixed / fixed.steps,
          "located": 1e6 * t_loc / loc.steps, "host": statistics.median(h["us_per_step"] for h in hosts)}
    last = np.searchsorted(fixed.time, r_fmpy["time"], side="right") - 1   # the master's (post-event) sample there
    h_fmpy = np.max(np.abs(r_fmpy["h"] - fixed["ball.h"][last]))
    c_diff = max(abs(c[vr[n]] - fixed[f"ball.{n}"][-1]) for n in names)
    print(f"1. BouncingBall, e = 1, {stop:g} s on a {step:g} s grid, {len(names)} Real and Integer outputs read "
          f"after every step; median of {repeat} interleaved runs")
    print(f"   {'contestant':30s} {'steps':>6s} {'median [s]':>10s} {'us/step':>8s}  agreement")
    rows = [("fmpy.simulate_fmu", len(r_fmpy) - 1, t_fmpy, us["fmpy"],
             f"max |h - master fixed's| = {h_fmpy:.1e} at its {len(r_fmpy)} sample times"),
            ("master, fixed grid", fixed.steps, t_fixed, us["fixed"],
             f"{fixed['ball.impacts'][-1]:.0f} impacts, {len(fixed.events)} events, {fixed.rollbacks} rollbacks"),
            ("master, events located", loc.steps, t_loc, us["located"],
             f"{loc['ball.impacts'][-1]:.0f} impacts, {len(loc.events)} events, {loc.rollbacks} rollbacks, "
             f"|h(stop) - fixed's| = {abs(loc['ball.h'][-1] - fixed['ball.h'][-1]):.1e}"),
            ("C host (step_host.c), loop", int(c["steps"]), us["host"] * c["steps"] * 1e-6, us["host"],
             f"{c[vr['impacts']]:.0f} impacts, max |final output - master fixed's| = {c_diff:.1e}")]
    for name, n, t, u, agreement in rows:
        print(f"   {name:30s} {n:6d} {t:10.3f} {u:8.2f}  {agreement}")
    print(f"   master / fmpy.simulate_fmu per step: {us['fixed'] / us['fmpy']:.2f} (target <= 0.33)")
    print(f"   located / fixed-grid run:            {t_loc / t_fixed:.2f} (target <= 1.2)")
    print(f"   master / C host per step:            {us['fixed'] / us['host']:.1f} "
          f"(no target: the C host is the floor)")


def scenario_section(repeat: int) -> None:
    arm = Scenario(ROOT / "scenarios" / "arm_cyclic_pdplus.toml")
    pentagon = ROOT / "scenarios" / "billiard_pentagon.toml"
    located = Scenario(pentagon)
    runs = {"arm_cyclic_pdplus": (arm, "arm.impacts"),
            "billiard_pentagon, located": (located, "plant.impacts"),
            "billiard_pentagon, time events": (located, "plant.impacts"),
            "billiard_pentagon, fixed grid": (Scenario(pentagon, locate_events=False), "plant.impacts")}
    contestants = {name: sc.run for name, (sc, _) in runs.items()}
    contestants["billiard_pentagon, time events"] = time_events_only(located)
    times = interleaved(contestants, repeat)
    print(f"\n2. Scenario(path).run(), median of {repeat} interleaved runs")
    print(f"   {'scenario':30s} {'steps':>6s} {'rollbacks':>9s} {'events':>6s} {'impacts':>7s} {'checks':>6s} "
          f"{'median [s]':>10s}")
    for name, (sc, impacts) in runs.items():
        t, [*_, r] = times[name]
        checks = sc.evaluate(r)
        checks = f"{sum(c.passed for c in checks)}/{len(checks)}"
        print(f"   {name:30s} {r.steps:6d} {r.rollbacks:9d} {len(r.events):6d} {r[impacts][-1]:7.0f} {checks:>6s} "
              f"{t:10.3f}")
    t_loc, t_time, t_fixed = (times[f"billiard_pentagon, {k}"][0] for k in ("located", "time events", "fixed grid"))
    print(f"   billiard_pentagon located / fixed-grid run: {t_loc / t_fixed:.2f} (target <= 1.2)")
    print(f"   billiard_pentagon located / time events only (the impacts' location alone): {t_loc / t_time:.2f}")


def time_events_only(sc: Scenario):
    """The scenario's run with its time events as communication points but no state event located
    (a fixed grid, `--no-event-location`, drops both)."""
    def run():
        master = sc.master()
        master.locate_events = False
        try:
            return master.run(sc.start, sc.stop)
        finally:
            for c in master.components.values():
                c.close()
    return run


def baseline_section(commit: str, repeat: int) -> None:
    """arm_cyclic_pdplus at `commit` (a git worktree with its own FMUs) and here, each run in a
    fresh process, interleaved: the speed-up against the code before, on the same machine now."""
    code = ("import time; from cosim.scenario import Scenario; sc = Scenario('scenarios/arm_cyclic_pdplus.toml'); "
            "t0 = time.perf_counter(); r = sc.run(); print(time.perf_counter() - t0, len(r.events), r.steps)")
    try:
        with baseline_tree(commit) as tree:
            def runner(where: Path):
                env = {**os.environ, "PYTHONPATH": str(where)}

                def run():
                    out = subprocess.run([sys.executable, "-c", code], cwd=where, env=env, capture_output=True,
                                         text=True, check=True).stdout.split()
                    return float(out[0]), int(out[1]), int(out[2])
                return run
            runs = {commit: runner(tree), "this tree": runner(ROOT)}
            res = {name: outs for name, (_, outs) in interleaved(runs, repeat).items()}
    except BaselineUnavailable as err:
        print(f"\n3. baseline {commit}: not available here ({err})")
        return
    med = {name: statistics.median(r[0] for r in v) for name, v in res.items()}
    print(f"\n3. arm_cyclic_pdplus in a fresh process, at {commit} and here, median of {repeat} interleaved runs")
    for name, v in res.items():
        print(f"   {name:12s} {med[name]:8.2f} s  ({v[-1][1]} events, {v[-1][2]} steps; runs {', '.join(f'{r[0]:.2f}' for r in v)})")
    print(f"   this tree / {commit}: {med['this tree'] / med[commit]:.2f} (target <= 0.5)")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, help="runs of each contestant (default 5, 1 with --quick)")
    ap.add_argument("--quick", action="store_true", help="20 s of ball instead of 200 s, one run of each")
    ap.add_argument("--baseline", default=BASELINE, help=f"the commit to compare arm_cyclic_pdplus with (default "
                                                         f"{BASELINE}; '' for none)")
    args = ap.parse_args()
    repeat = args.repeat or (1 if args.quick else 5)
    build_all(log=None)
    with tempfile.TemporaryDirectory(prefix="bench_master-") as tmp:
        ball_section(repeat, 20.0 if args.quick else 200.0, Path(tmp))
    scenario_section(repeat)
    if args.baseline:
        baseline_section(args.baseline, repeat)


if __name__ == "__main__":
    main()
