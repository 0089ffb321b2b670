"""The master: event-located co-simulation of FMUs and Python blocks.

One loop for every run. At each communication point t the master sets every component's inputs
from the outputs they are connected to, in the order of the feedthrough graph (a component whose
outputs depend directly on an input is evaluated after the producer of that input), forwarding
output derivatives to consumers that interpolate their inputs. Then it steps every component to
the next point: the next grid point, or the earliest time event a component announces.

Event location: the master saves every component's state before the step. After it, each
component says whether an event happened strictly inside the step and when (our plant FMUs
export it; a foreign FMU's declared indicator outputs are bracketed by bisection with rollback).
If one did, the master restores every component and steps all of them exactly to the earliest
event. Our plant FMUs process an event that falls on the end of a step within that step, so at
the event point the plant is in its post-event state; the master records a sample before the
blocks react (with the pre-impact velocities ``*_pre`` in place of the velocities) and one after,
then lets the blocks see the event. An event within ``coincidence_tol`` of the end of the step (a
time event, say) is the same event point: the controller sees both at once. An event at the very
start of a step (new inputs that pull a closed contact open it at once) is an event point at that
communication point: the blocks react there, seeing the plant as it is at t (the contact about to
open), and the step is taken again with their reaction.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field

import numpy as np

from .components import BlockComponent
from .errors import ConfigError


@dataclass
class Connection:
    source: str            # "component.output"
    target: str            # "component.input"
    key: str = "connection"


@dataclass
class Result:
    """Samples at every communication point and on both sides of every event point."""
    names: list[str]
    time: np.ndarray
    values: np.ndarray                    # (samples, len(names))
    events: list[tuple] = field(default_factory=list)
    side: np.ndarray | None = None        # per sample: 0 grid/point, -1 before an event, +1 after
    steps: int = 0
    rollbacks: int = 0
    bracket_steps: int = 0
    wall_time: float = 0.0

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"'{name}' was not recorded (recorded: {', '.join(self.names)})") from None

    def impact_times(self, prefix: str = "") -> np.ndarray:
        """Times at which the impact counter ``<prefix>impacts`` increased."""
        n = self[f"{prefix}impacts"]
        return self.time[1:][np.diff(n) > 0]

    def at_events(self, component: str, kind: str = "impact") -> list[tuple[float, int]]:
        """(time, row of the post-event sample) of each logged event of that kind and component."""
        out = []
        for t, c, k in self.events:
            if c == component and k == kind:
                rows = np.flatnonzero(np.abs(self.time - t) <= 1e-9 * max(1.0, abs(t)))
                if len(rows):
                    out.append((t, int(rows[-1])))
        return out


def _split(ref: str, key: str) -> tuple[str, str]:
    comp, dot, var = ref.partition(".")
    if not dot or not comp or not var:
        raise ConfigError(f"{key}: '{ref}' must be 'component.variable'")
    return comp, var


class Master:
    def __init__(self, components: dict, connections: list[Connection], step: float, record: list[str] | None = None,
                 locate_events: bool = True, locate: set[str] | None = None, time_events: bool = True,
                 min_event_interval: float = 0.0, coincidence_tol: float = 1e-9, forward_derivatives: bool = True,
                 record_pre_events: bool = True):
        if not (isinstance(step, (int, float)) and step > 0 and math.isfinite(step)):
            raise ConfigError(f"step = {step!r}: the communication step must be a positive number of seconds")
        self.components = components
        self.step_size = float(step)
        self.locate_events = locate_events
        self.locate = set(components) if locate is None else set(locate)
        self.time_events = time_events
        self.min_event_interval = min_event_interval
        self.coincidence_tol = coincidence_tol
        self.forward_derivatives = forward_derivatives
        self.record_pre_events = record_pre_events
        self.incoming = {name: [] for name in components}
        self._check(connections)
        # per component, the inputs some output depends on at the same instant; the others are sampled
        self.direct = {n: set().union(*(c.feedthrough(o) for o in c.outputs)) for n, c in components.items()}
        self.order = self._evaluation_order(connections)
        self.record = record or [f"{c}.{o}" for c, comp in components.items() for o in comp.outputs]
        self._recorders = self._make_recorders(self.record)
        self._feeds = self._make_feeds()

    # ------------------------------------------------------------ checks
    def _component(self, name: str, key: str):
        if name not in self.components:
            raise ConfigError(f"{key}: no component '{name}' (components: {', '.join(self.components)})")
        return self.components[name]

    def _check(self, connections: list[Connection]) -> None:
        seen = {}
        for c in connections:
            sc, sv = _split(c.source, c.key)
            tc, tv = _split(c.target, c.key)
            src, dst = self._component(sc, c.key), self._component(tc, c.key)
            if sv not in src.outputs:
                what = "an input" if sv in src.inputs else "no output"
                raise ConfigError(f"{c.key}: '{c.source}' is {what} of '{sc}' (outputs: {', '.join(src.outputs)})")
            if tv not in dst.inputs:
                what = "an output" if tv in dst.outputs else "no input"
                raise ConfigError(f"{c.key}: '{c.target}' is {what} of '{tc}' (inputs: {', '.join(dst.inputs)})")
            if c.target in seen:
                raise ConfigError(f"{c.key}: input '{c.target}' is already connected by {seen[c.target]}")
            if src.outputs[sv].type != "Real" or dst.inputs[tv].type != "Real":
                raise ConfigError(f"{c.key}: '{c.source}' ({src.outputs[sv].type}) -> '{c.target}' "
                                  f"({dst.inputs[tv].type}): only Real variables can be connected")
            su, tu = src.outputs[sv].unit, dst.inputs[tv].unit
            if su and tu and su != tu:
                raise ConfigError(f"{c.key}: '{c.source}' is in {su} but '{c.target}' is in {tu}")
            seen[c.target] = c.key
            self.incoming[tc].append((sc, sv, tv))
        for name, comp in self.components.items():
            for port in comp.inputs.values():
                if f"{name}.{port.name}" not in seen and port.start is None:
                    raise ConfigError(f"input '{name}.{port.name}' is not connected and has no start value: "
                                      f"connect it in [[connections]] or give it a value")

    def _evaluation_order(self, connections: list[Connection]) -> list[str]:
        """Topological order of the feedthrough graph: A before B if an output of A reaches an input
        of B on which an output of B that feeds another component depends directly. A cycle is an
        algebraic loop."""
        after = {n: set() for n in self.components}
        through = {}
        used = {}      # component -> its outputs that feed another component
        for c in connections:
            sc, sv = _split(c.source, c.key)
            tc, tv = _split(c.target, c.key)
            if tv in self.direct[tc]:          # an output read only by sampled inputs orders nothing
                used.setdefault(sc, set()).add(sv)
        for c in connections:
            sc, _ = _split(c.source, c.key)
            tc, tv = _split(c.target, c.key)
            dst = self.components[tc]
            if any(tv in dst.feedthrough(o) for o in used.get(tc, ())):
                after[tc].add(sc)
                through.setdefault((sc, tc), []).append(c.key)
        order, state = [], {}

        def visit(n, path):
            if state.get(n) == 1:
                loop = path[path.index(n):] + [n]
                keys = [k for a, b in zip(loop, loop[1:]) for k in through.get((b, a), [])]
                raise ConfigError(f"algebraic loop through {' -> '.join(reversed(loop))} "
                                  f"({', '.join(keys)}): break it with a component without direct feedthrough")
            if state.get(n) == 2:
                return
            state[n] = 1
            for m in sorted(after[n]):
                visit(m, path + [n])
            state[n] = 2
            order.append(n)

        for n in self.components:
            visit(n, [])
        return order

    def _make_recorders(self, refs: list[str]):
        groups = {}
        for i, ref in enumerate(refs):
            comp, var = _split(ref, "record")
            c = self._component(comp, "record")
            if var not in c.outputs and var not in c.inputs:
                raise ConfigError(f"record: '{ref}' is not a variable of '{comp}' "
                                  f"(outputs: {', '.join(c.outputs)}; inputs: {', '.join(c.inputs)})")
            groups.setdefault(comp, ([], []))
            groups[comp][0].append(var)
            groups[comp][1].append(i)
        recorders = []
        for comp, (vars_, pos) in groups.items():
            c = self.components[comp]
            outs = [(v, p) for v, p in zip(vars_, pos) if v in c.outputs]
            ins = [(p, v) for v, p in zip(vars_, pos) if v not in c.outputs]
            names = [v for v, _ in outs]
            pre = [(v + "_pre") if (v + "_pre") in c.outputs else v for v in names]
            recorders.append((c, names, [p for _, p in outs], c.reader(names) if names else None,
                              c.reader(pre) if names else None, ins))
        return recorders

    def _make_feeds(self):
        """Per component, the inputs it takes from each producer. A producer evaluated earlier in
        the order feeds it at once; one evaluated later (always into an input without direct
        feedthrough) feeds it in a second pass, once every output at this point is final."""
        rank = {name: i for i, name in enumerate(self.order)}
        early, late = [], []
        for name in self.order:
            comp = self.components[name]
            by_source = {}
            for sc, sv, tv in self.incoming[name]:
                by_source.setdefault(sc, ([], []))
                by_source[sc][0].append(sv)
                by_source[sc][1].append(tv)
            for sc, (sv, tv) in by_source.items():
                src = self.components[sc]
                with_derivs = self.forward_derivatives and comp.can_interpolate_inputs and src.provides_derivatives
                groups = {True: ([], []), False: ([], [])}
                for a, b in zip(sv, tv):
                    groups[b in self.direct[name]][0].append(a)
                    groups[b in self.direct[name]][1].append(b)
                for direct, (svs, tvs) in groups.items():
                    if svs:
                        feed = (comp, src, svs, tvs, src.reader(svs), with_derivs)
                        (early if direct and rank[sc] < rank[name] else late).append(feed)
        return early + late

    # ------------------------------------------------------------ the loop
    def exchange(self) -> None:
        """Inputs of every component from the outputs at the current point."""
        for comp, src, svars, tvars, read, with_derivs in self._feeds:
            derivs = [src.output_derivative(v) for v in svars] if with_derivs else None
            comp.set_inputs(tvars, read(), derivs)

    def _row(self, struck: set[str] | None = None, previous: list[float] | None = None) -> list[float]:
        """The recorded signals now. For the sample before an event (`previous` given): a plant
        struck at this point shows its pre-impact velocities (its *_pre outputs), and a block the
        outputs it held since the previous sample, which are what acted up to the event."""
        row = [0.0] * len(self.record)
        for c, outs, pos, read, read_pre, ins in self._recorders:
            if previous is not None and isinstance(c, BlockComponent):
                for p in pos:
                    row[p] = previous[p]
            elif read:
                for p, v in zip(pos, (read_pre if struck and c.name in struck else read)()):
                    row[p] = v
            for p, v in ins:
                row[p] = c.inputs_value(v)
        return row

    def _time_event(self, comps, t: float, t_grid: float, eps: float) -> tuple[float, list[str]]:
        """The next communication point after t: the grid point, or a time event before it (or on
        it, within eps: then the event's own time), with the components that announced it."""
        if not self.time_events:
            return t_grid, []
        found = [(c.next_time_event(t), c.name) for c in comps]
        t_min = min((te for te, _ in found), default=math.inf)
        if t_min > t_grid + eps:
            return t_grid, []
        return t_min, [name for te, name in found if te - t_min <= eps]

    def _step_all(self, comps, t: float, t_end: float) -> None:
        for c in comps:
            c.step(t, t_end - t)

    def _earliest_event(self, t, t_end, saved, before, last_located) -> float:
        """The earliest event strictly inside (t, t_end) that the policy locates, or +inf."""
        t_ev = math.inf
        for name in self.locate:
            c = self.components[name]
            te = c.event_inside(t, t_end - t, saved[name], before.get(name, []))
            if te is None:
                continue
            if te - last_located[name] >= self.min_event_interval:
                t_ev = min(t_ev, te)
            else:
                # an accumulation stepped over: its end (contact closed) or a detachment still counts
                last = c.last_event()
                if last and last[0] in ("contact closed", "detachment") and last[1] < t_end - self.coincidence_tol:
                    t_ev = min(t_ev, last[1])
        return t_ev

    def _react(self, comps, t: float, events: list[tuple[str, str]]) -> None:
        """The blocks see the events at t, and their reaction reaches the others."""
        for c in comps:
            if hasattr(c, "on_event"):
                c.on_event(t, events)
        self.exchange()

    def _start_events(self, t: float, delivered: set) -> list[tuple[str, str]]:
        """Events our plant FMUs processed at the very start of the step just taken (at t), when
        it is the step's last event (an event inside the step as well is located first)."""
        found = []
        for name in self.locate:
            c = self.components[name]
            last = c.last_event()
            if last and last[1] == t and (name, last[0], t) not in delivered:
                found.append((name, last[0]))
        return found

    def run(self, start: float, stop: float, progress=None, initialize: bool = True) -> Result:
        """Runs from start to stop; with initialize=False the components go on from the state they
        are in (set up by the caller)."""
        if not (math.isfinite(start) and math.isfinite(stop) and stop > start):
            raise ConfigError(f"time: start = {start}, stop = {stop}: stop must be after start")
        wall0 = _time.perf_counter()
        comps = list(self.components.values())
        eps = 1e-12 * max(1.0, abs(start), abs(stop))
        for c in comps:
            c.initialize(start, stop) if initialize else c.resume()
        self.exchange()
        # the start is an event point for the blocks: they plan from the state the others start in
        events = [(start, name, "time") for name in self._time_event(comps, start - 2 * eps, start, eps)[1]]
        self._react(comps, start, [("master", "start")] + [(name, kind) for _, name, kind in events])
        times, rows, sides = [start], [self._row()], [0]
        steps, rollbacks = 0, 0
        last_located = {name: -math.inf for name in self.components}
        delivered = set()      # (component, kind, t) of events at a step's start, already seen
        t, n, h = start, 1, self.step_size
        locating = self.locate_events and bool(self.locate)
        while t < stop - eps:
            t_grid = min(start + n * h, stop)
            if t_grid - t <= eps:
                n += 1
                continue
            t_next, timed = self._time_event(comps, t, t_grid, eps)
            saved = {c.name: c.get_state() for c in comps} if locating else None
            before = {c.name: c.indicator_values() for c in comps if c.indicators} if locating else {}
            self._step_all(comps, t, t_next)
            steps += 1
            if locating:
                at_start = self._start_events(t, delivered)
                if at_start:
                    # the inputs set at t changed the plant at once (a contact they pull opens): the
                    # event is at the communication point t itself, so the blocks react there and
                    # the step is taken again with their reaction
                    for c in comps:
                        c.set_state(saved[c.name])
                    rollbacks += 1
                    delivered |= {(name, kind, t) for name, kind in at_start}
                    events += [(t, name, kind) for name, kind in at_start]
                    for name, _ in at_start:
                        last_located[name] = t
                    self.exchange()
                    self._react(comps, t, at_start)
                    if self.record_pre_events and sides[-1] == 0:
                        sides[-1] = -1          # the sample at t, before the blocks reacted
                        times.append(t)
                        rows.append(self._row())
                        sides.append(1)
                    else:
                        rows[-1], sides[-1] = self._row(), 1
                    continue
                t_ev = self._earliest_event(t, t_next, saved, before, last_located)
                if t_ev < t_next - self.coincidence_tol:
                    for c in comps:
                        c.set_state(saved[c.name])
                    self._step_all(comps, t, t_ev)
                    steps += 1
                    rollbacks += 1
                    t_next, timed = t_ev, []
                if timed and t_next + self.coincidence_tol < stop:
                    # an event just after a time event, within the coincidence, is that event point
                    probe = {c.name: c.get_state() for c in comps}
                    self._step_all(comps, t_next, t_next + self.coincidence_tol)
                    t_after = self._earliest_event(t_next, t_next + 2 * self.coincidence_tol, probe, {}, last_located)
                    for c in comps:
                        c.set_state(probe[c.name])
                    if t_after < math.inf:
                        self._step_all(comps, t_next, t_after)
                        steps += 1
                        t_next = t_after
            t = t_next
            stepped = [(c.name, kind, te, end) for c in comps for kind, te, end in c.step_events(self.coincidence_tol)
                       if (c.name, kind, te) not in delivered]
            for name, _, _, end in stepped:
                if end:
                    last_located[name] = t
            # events inside the step that were not located (policy, or location off) reach the
            # blocks here, late: a fixed-grid run behaves as a sampled controller would
            found = [(name, kind, te) for name, kind, te, _ in stepped] + [(name, "time", t) for name in timed]
            here = [(name, kind) for name, kind, _ in found]
            if here:
                # logged at their own time: an impact coinciding with a time event may precede it a little
                events += [(te, name, kind) for name, kind, te in found]
                if self.record_pre_events:
                    struck = {name for name, kind, _, end in stepped if end and kind == "impact"}
                    times.append(t)
                    rows.append(self._row(struck, rows[-1]))
                    sides.append(-1)
                # the blocks react to the post-event outputs, and their reaction reaches the others
                self.exchange()
                self._react(comps, t, here)
            else:
                self.exchange()
            times.append(t)
            rows.append(self._row())
            sides.append(1 if here else 0)
            if t >= t_grid - eps:
                n += 1
            if progress is not None:
                progress(t, start, stop)
        return Result(list(self.record), np.array(times), np.array(rows, dtype=float), events, np.array(sides),
                      steps, rollbacks, sum(c.bracket_steps for c in comps), _time.perf_counter() - wall0)


def simulate_plant(fmu, stop: float, step: float, outputs: list[str] | None = None,
                   locate_events: bool = True) -> Result:
    """One initialized plant FMU from its current time to ``stop``, inputs as they are set.

    The plant alone through the master loop: names in the result are the plant's own, events are
    (time, kind) pairs, and there is one sample per time point (the post-event one)."""
    from .components import FMUComponent

    comp = FMUComponent("plant", fmu)
    names = list(outputs or comp.outputs)
    for extra in ("impacts", "t_event"):
        if extra not in names:
            names.append(extra)
    master = Master({"plant": comp}, [], step, record=[f"plant.{n}" for n in names],
                    locate_events=locate_events, record_pre_events=False)
    result = master.run(fmu.time, stop, initialize=False)
    result.names = names
    result.events = [(t, kind) for t, _, kind in result.events]
    return result
