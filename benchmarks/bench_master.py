"""Benchmark of the master (printed ratios, measured in one process; no assertion on time).

1. Per-step overhead: one BouncingBall FMU over the same grid, stepped by cosim's master (with
   and without event location) and by ``fmpy.simulate_fmu`` (the FMU extracted and instantiated
   once for both, all outputs recorded at every step). Target: master / fmpy <= 1.5.
2. The cost of event location on scenarios/billiard_pentagon.toml: steps, rollbacks, wall time
   and the tracking error at t >= 6 s, with location on and off.

    .venv/bin/python benchmarks/bench_master.py [--repeat N]
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import fmpy
import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def best(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    from cosim.build import build_all
    from cosim.components import FMUComponent
    from cosim.fmu import FMU
    from cosim.master import Master
    from cosim.scenario import Scenario

    build_all(log=None)
    path = ROOT / "fmus" / "BouncingBall.fmu"
    stop, step = 200.0, 0.01          # 20 000 steps; e = 1 keeps it bouncing (an event every 0.9 s)
    params = {"e": 1.0}

    ball = FMU(path)
    comp = FMUComponent("ball", ball, params)
    outputs = [v.name for v in ball.md.modelVariables if v.causality == "output"]

    def run_master(locate):
        m = Master({"ball": comp}, [], step, record=[f"ball.{n}" for n in outputs], locate_events=locate)
        return m.run(0.0, stop)

    md = ball.md
    fmpy_slave = fmpy.fmi2.FMU2Slave(guid=md.guid, unzipDirectory=str(ball.unzipdir),
                                     modelIdentifier=md.coSimulation.modelIdentifier, instanceName="fmpy")
    fmpy_slave.instantiate()

    def run_fmpy():
        fmpy_slave.reset()
        return fmpy.simulate_fmu(str(ball.unzipdir), model_description=md, fmu_instance=fmpy_slave,
                                 start_values=params, stop_time=stop, output_interval=step, output=outputs,
                                 terminate=False)

    t_fmpy, res_fmpy = best(run_fmpy, args.repeat)
    t_grid, res_grid = best(lambda: run_master(False), args.repeat)
    t_loc, res_loc = best(lambda: run_master(True), args.repeat)
    n_fmpy = len(res_fmpy) - 1
    print(f"1. one FMU, {stop:g} s on a {step:g} s grid, all {len(outputs)} outputs recorded (best of {args.repeat})")
    print(f"   {'driver':34s} {'steps':>7s} {'wall [s]':>9s} {'us/step':>8s} {'ratio':>6s}")
    rows = [("fmpy.simulate_fmu", n_fmpy, t_fmpy),
            ("cosim master, fixed grid", res_grid.steps, t_grid),
            ("cosim master, events located", res_loc.steps, t_loc)]
    for name, n, t in rows:
        print(f"   {name:34s} {n:7d} {t:9.3f} {1e6 * t / n:8.1f} {t / n / (t_fmpy / n_fmpy):6.2f}")
    print(f"   per-step ratio master / fmpy: {t_grid / res_grid.steps / (t_fmpy / n_fmpy):.2f} (fixed grid), "
          f"{t_loc / res_loc.steps / (t_fmpy / n_fmpy):.2f} (events located: {res_loc.rollbacks} rollbacks; "
          f"target <= 1.5)")
    h_fmpy = res_fmpy["h"][-1]
    print(f"   same end state: |h_master - h_fmpy| = {abs(res_grid['ball.h'][-1] - h_fmpy):.1e} (fixed grid)")
    fmpy_slave.freeInstance()
    comp.close()

    print("\n2. scenarios/billiard_pentagon.toml (menini-tornambe Fig. 2), event location on and off")
    print(f"   {'step':>6s} {'location':>9s} {'steps':>7s} {'rollbacks':>9s} {'wall [s]':>9s} {'max error t>=6':>15s}")
    for h in (1e-3, 1e-2):
        for locate in (True, False):
            sc = Scenario(ROOT / "scenarios" / "billiard_pentagon.toml", locate_events=locate)
            sc.step = h
            pool = {}
            sc.run(pool)                                   # warm-up: extraction and instantiation
            t, r = best(lambda: sc.run(pool), args.repeat)
            after = (r.time >= 6.0) & (r.side != -1)
            err = np.max(r["controller.error"][after])
            print(f"   {h:6g} {'on' if locate else 'off':>9s} {r.steps:7d} {r.rollbacks:9d} {t:9.3f} {err:15.2e}")
            for f in pool.values():
                f.close()


if __name__ == "__main__":
    main()
