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
4. FMI 3 early return: scenarios/billiard_pentagon.toml, scenarios/juggler1d_deadbeat.toml and
   scenarios/arm_cyclic_pdplus.toml, each as it is (FMI 2.0: roll back to the event, step to it)
   and as its ``fmi3`` variant (FMI 3.0: the plant returns early at its events, handled in event
   mode). Per run: the plant's located events, the master's rollbacks, the plant's doStep calls
   (its component's step counted) and those retaken per located event (from before the furthest
   point it had reached: a rollback's re-step), and from counter builds of the plants
   (cosim.build.COUNTER_FLAGS, in build/bench_master/counters) the integrator trial steps computed
   and replayed per located event; then the wall time FMI 3 / FMI 2 (median of interleaved runs,
   the FMUs instantiated once in a pool) beside max |t3 - t2| over the plant's event times, and
   the scenario's checks passed.
   Target: no re-integration in the FMI 3 path (no rollback, no replayed trial); doSteps retaken
   all the same are said.

    .venv/bin/python benchmarks/bench_master.py             # builds the FMUs first if needed
    .venv/bin/python benchmarks/bench_master.py --repeat 9
    .venv/bin/python benchmarks/bench_master.py --quick     # a smoke test: 20 s of ball, one run each
"""
from __future__ import annotations

import argparse
import copy
import math
import os
import statistics
import subprocess
import sys
import tempfile
from ctypes import c_longlong, c_void_p
from pathlib import Path

import fmpy
import numpy as np

from cosim.build import COUNTER_FLAGS, build_all, build_model, fmu_path, model_dirs
from cosim.components import FMUComponent
from cosim.contract import KERNEL_COUNTERS, EventKind
from cosim.fmu import FMU
from cosim.master import Master
from cosim.scenario import Scenario
from cosim.spec import load_spec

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


# ---------------------------------------------------------------- 4. FMI 3 early return

FMI3_SCENARIOS = ("billiard_pentagon", "juggler1d_deadbeat", "arm_cyclic_pdplus")
KERNEL_EVENTS = (EventKind.IMPACT, EventKind.CLOSED, EventKind.DETACHED)
COUNTER_DIR = ROOT / "build" / "bench_master" / "counters"
COUNTER_NAMES = [name for name, _ in KERNEL_COUNTERS]


def plant_folders() -> dict[str, Path]:
    """Model name -> folder of every plant of plant_src/."""
    specs = {d: load_spec(d / "model.toml") for d in model_dirs(ROOT / "plant_src")}
    return {spec.model_name: d for d, spec in specs.items() if spec.kind == "plant"}


def with_fmus(sc: Scenario, paths: dict[str, Path]) -> Scenario:
    """A copy of the scenario whose components `paths` names (component -> .fmu) use those FMUs."""
    out = copy.copy(sc)
    out.component_specs = {name: ({**spec, "fmu": str(paths[name])} if name in paths else spec, params)
                           for name, (spec, params) in sc.component_specs.items()}
    return out


def kernel_event_times(r, plants: list[str]) -> list[float]:
    """The instants of the plants' impacts, closings and detachments in the result's event log."""
    return sorted({e.t for e in r.events if e.component in plants and e.kind in KERNEL_EVENTS})


def counted_run(sc: Scenario, plants: list[str]):
    """One run with the plants' doStep calls counted (their components' step wrapped) and, where the
    plants' FMUs are counter builds, their kernel counters after it (None where cosim_counters is
    not exported): (result, (doStep calls, those that start before the furthest point the plant had
    reached), counters by name or None)."""
    master = sc.master()
    calls, retaken = [0], [0]
    for name in plants:
        comp = master.components[name]
        furthest = [-math.inf]      # the furthest the plant has been: a step from before it integrates again

        def step(t, h, _step=comp.step, _comp=comp, _furthest=furthest):
            calls[0] += 1
            retaken[0] += t < _furthest[0]
            report = _step(t, h)
            _furthest[0] = max(_furthest[0], _comp.reached)
            return report
        comp.step = step
    try:
        r = master.run(sc.start, sc.stop)
        counters = {}
        for name in plants:      # fresh instances: the counters count since instantiation
            slave = master.components[name].fmu.slave
            fn = getattr(slave.dll, "cosim_counters", None)
            if fn is None:
                counters = None
                break
            buf = (c_longlong * len(COUNTER_NAMES))()
            if fn(c_void_p(slave.component), buf, len(COUNTER_NAMES)) != len(COUNTER_NAMES):
                raise RuntimeError(f"{name}: cosim_counters does not give the {len(COUNTER_NAMES)} counters of "
                                   f"cosim.contract.KERNEL_COUNTERS")
            for k, x in zip(COUNTER_NAMES, buf):
                counters[k] = counters.get(k, 0) + x
        return r, (calls[0], retaken[0]), counters
    finally:
        for c in master.components.values():
            c.close()


def counter_build(sc: Scenario, plants: list[str], folders: dict[str, Path]) -> dict[str, Path]:
    """Component -> counter build of its plant (both FMI versions built, in COUNTER_DIR), the FMI
    version the scenario asks."""
    paths = {}
    for name in plants:
        spec = sc.component_specs[name][0]
        build_model(folders[spec["fmu"]], COUNTER_DIR, build_root=COUNTER_DIR / "stage", extra_flags=COUNTER_FLAGS)
        paths[name] = fmu_path(COUNTER_DIR, spec["fmu"], spec.get("fmi", 2))
    return paths


def fmi3_section(repeat: int) -> None:
    """Each scenario in FMI 2.0 (rollback to the event) and as its fmi3 variant (early return)."""
    folders = plant_folders()
    print(f"\n4. FMI 3 early return against FMI 2 rollback: Scenario(path) and Scenario(path, \"fmi3\"); wall "
          f"time median of {repeat} interleaved runs (FMUs instantiated once); per located event of the plant: "
          f"its doStep calls, and the kernel's trial steps computed and replayed (counter builds)")
    print(f"   {'scenario':20s} {'FMI':>3s} {'events':>6s} {'steps':>6s} {'rollbacks':>9s} {'doSteps':>7s} "
          f"{'retaken/ev':>10s} {'trials/ev':>9s} {'replayed/ev':>11s} {'median [s]':>10s} {'checks':>6s}")
    print("   (doSteps: the plant's; retaken: those from before the furthest point it had reached, a rollback's re-step)")
    missed, unmeasured, notes = [], [], []
    for stem in FMI3_SCENARIOS:
        path = ROOT / "scenarios" / f"{stem}.toml"
        variants, plants, counted, pools, failed = {}, {}, {}, {}, {}
        for v, variant in ((2, None), (3, "fmi3")):
            try:
                sc = Scenario(path, variant)
                plants[v] = [n for n, (spec, _) in sc.component_specs.items() if spec.get("fmu") in folders]
                counted[v] = counted_run(with_fmus(sc, counter_build(sc, plants[v], folders)), plants[v])
                pools[v] = {}
                sc.run(pools[v])               # fills the pool: the timed runs reuse its FMUs
                variants[v] = sc
            except Exception as err:           # the variant not runnable (yet): say why, go on
                failed[v] = f"{type(err).__name__}: {err}"
        times = interleaved({v: (lambda sc=sc, v=v: sc.run(pools[v])) for v, sc in variants.items()}, repeat)
        for pool in pools.values():
            for fmu in pool.values():
                fmu.close()
        event_times = {}
        for v in (2, 3):
            if v in failed:
                print(f"   {stem:20s} {v:3d} not run: {failed[v]}")
                unmeasured.append(f"{stem}, FMI {v}")
                continue
            r, (do_steps, retaken), counters = counted[v]
            t_med, [*_, last] = times[v]
            ev = event_times[v] = kernel_event_times(last, plants[v])
            n = max(len(ev), 1)
            if counters is None:
                trials = replayed = "n/a"
                unmeasured.append(f"{stem}, FMI {v}: the counter build exports no cosim_counters")
            else:
                trials, replayed = f"{counters['trials'] / n:.1f}", f"{counters['replayed'] / n:.2f}"
            same = ev == kernel_event_times(r, plants[v])
            checks = variants[v].evaluate(last)
            print(f"   {stem:20s} {v:3d} {len(ev):6d} {last.steps:6d} {last.rollbacks:9d} {do_steps:7d} "
                  f"{retaken / n:10.2f} {trials:>9s} {replayed:>11s} {t_med:10.3f} "
                  f"{sum(c.passed for c in checks):>3d}/{len(checks)}"
                  + ("" if same else "  (the counter build's event times differ!)"))
            if v == 3 and (last.rollbacks or (counters is not None and counters["replayed"])):
                missed.append(f"{stem}: {last.rollbacks} rollbacks, "
                              f"{counters['replayed'] if counters else '?'} replayed trial steps")
            if v == 3 and retaken:
                notes.append(f"{stem} {retaken}")
        if len(event_times) < 2:
            continue
        e2, e3 = event_times[2], event_times[3]
        agreement = (f"max |t3 - t2| = {max((abs(a - b) for a, b in zip(e2, e3)), default=0.0):.1e} s over "
                     f"{len(e2)} events" if len(e2) == len(e3) else
                     f"the event counts differ: {len(e2)} (FMI 2) and {len(e3)} (FMI 3)")
        print(f"   {stem:20s} FMI 3 / FMI 2 wall time {times[3][0] / times[2][0]:.2f}; {agreement}")
    verdict = "missed: " + "; ".join(missed) if missed else "met" if not unmeasured else "not measured everywhere"
    print(f"   target: no re-integration in the FMI 3 path (0 rollbacks, 0 replayed trial steps): {verdict}"
          + (f" (not measured: {'; '.join(unmeasured)})" if unmeasured else ""))
    if notes:
        print(f"   FMI 3 doSteps retaken all the same (the plant's state set back without a rollback counted): "
              f"{', '.join(notes)}")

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
    fmi3_section(repeat)


if __name__ == "__main__":
    main()
