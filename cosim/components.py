"""Components behind one interface for the master: an FMU (:class:`FMUComponent`) or a Python
block (:class:`BlockComponent`).

Each component has named inputs and outputs, steps from t to t + h with its inputs held (or
extrapolated by their derivatives), saves and restores its state for rollback, announces its next
time event, and says whether an event happened inside its last step and when:

- our plant FMUs export it (``step_events``, ``t_step_event``, ``event_kind``);
- for a foreign FMU the scenario declares indicator outputs; a sign change over a step is
  bracketed by bisection with rollback to the declared tolerance (such an FMU shows only its
  communication points: a sign change that reverts within one step is not seen);
- a block has no state events of its own; its time events come from ``next_event``.
"""
from __future__ import annotations

import math
from ctypes import byref
from dataclasses import dataclass

from fmpy.fmi2 import fmi2Boolean, fmi2FMUstate, fmi2Integer, fmi2Real, fmi2ValueReference

from .block import Block
from .errors import ConfigError
from .fmu import FMU, FMUError

EVENT_KINDS = {1: "impact", 2: "contact closed", 3: "detachment"}
NATIVE_EVENT_OUTPUTS = ("step_events", "t_step_event", "event_kind", "t_event")


@dataclass
class Port:
    name: str
    unit: str | None = None
    start: float | None = None      # value used when an input is not connected
    type: str = "Real"


class FMUComponent:
    def __init__(self, name: str, fmu: FMU, parameters: dict | None = None, indicators: dict | None = None,
                 indicator_tol: float = 1e-10):
        self.name, self.fmu = name, fmu
        self.parameters = dict(parameters or {})
        md = fmu.md
        self.inputs = {v.name: Port(v.name, getattr(v, "unit", None), _float(v.start), v.type)
                       for v in md.modelVariables if v.causality == "input"}
        self.outputs = {v.name: Port(v.name, getattr(v, "unit", None), None, v.type)
                        for v in md.modelVariables if v.causality == "output"}
        self.native_events = all(n in self.outputs for n in NATIVE_EVENT_OUTPUTS)
        self.has_time_events = "next_event_time" in self.outputs
        self.can_interpolate_inputs = bool(md.coSimulation.canInterpolateInputs)
        self.provides_derivatives = (md.coSimulation.maxOutputDerivativeOrder or 0) >= 1
        self.indicators = dict(indicators or {})      # output name -> direction (-1, +1, 0)
        for name_ in self.indicators:
            fmu.variable(name_)
        self.indicator_tol = indicator_tol
        self._feedthrough = _fmu_feedthrough(md)
        self._vr = {v.name: v.valueReference for v in md.modelVariables}
        self._types = {v.name: v.type for v in md.modelVariables}
        self._readers: dict[tuple, object] = {}
        self.bracket_steps = 0
        self._rollback = fmi2FMUstate()   # one state buffer, overwritten at every step (FMI 2.0 2.1.8)
        self._events = None
        self._crossing = None
        if self.native_events:
            self._read_events = self.reader(["step_events", "t_step_event", "event_kind", "t_event", "impacts"])
        self._impacts_seen = 0

    # -- set-up and values
    def initialize(self, start_time: float, stop_time: float | None = None) -> None:
        self.fmu.initialize(parameters=self.parameters, start_time=start_time, stop_time=stop_time)
        self.resume()

    def resume(self) -> None:
        """Takes the FMU as it is now (after initialize, or as a caller left it)."""
        self._events = None
        self._impacts_seen = self._event_outputs()[4] if self.native_events else 0

    def feedthrough(self, output: str) -> set[str]:
        return self._feedthrough.get(output, set(self.inputs))

    def set_inputs(self, names: list[str], values: list[float], derivatives: list | None = None) -> None:
        """Values (and first derivatives, for an FMU that interpolates its inputs) at this point."""
        vrs = [self._vr[n] for n in names]
        self.fmu._call(self.fmu.slave.setReal, vrs, [float(v) for v in values])
        if derivatives is not None and self.can_interpolate_inputs:
            pairs = [(vr, d) for vr, d in zip(vrs, derivatives) if d is not None]
            if pairs:
                self.fmu._call(self.fmu.slave.setRealInputDerivatives, [p[0] for p in pairs], [1] * len(pairs),
                               [p[1] for p in pairs])

    def inputs_value(self, name: str) -> float:
        return self.get(name)

    def reader(self, names: list[str]):
        """A function returning the values of `names`: one FMI call per variable type, into
        buffers allocated once (this is the master's hot path)."""
        key = tuple(names)
        if key not in self._readers:
            slave = self.fmu.slave
            calls = []
            for type_, ctype in (("Real", fmi2Real), ("Integer", fmi2Integer), ("Boolean", fmi2Boolean)):
                pos = [i for i, n in enumerate(names) if self._types[n] == type_]
                if pos:
                    vrs = (fmi2ValueReference * len(pos))(*[self._vr[names[i]] for i in pos])
                    calls.append((getattr(slave.dll, f"fmi2Get{type_}"), vrs, len(pos), (ctype * len(pos))(), pos))
            fmu, out = self.fmu, [0.0] * len(names)

            def read():
                for fn, vrs, n, buf, pos in calls:
                    if fn(slave.component, vrs, n, buf) > 1:
                        raise FMUError(f"{fmu.name}: {fn.__name__} failed: {'; '.join(fmu.messages[-3:])}")
                    for p, v in zip(pos, buf):
                        out[p] = v
                return list(out)
            self._readers[key] = read
        return self._readers[key]

    def get(self, name: str) -> float:
        return self.reader([name])()[0]

    def output_derivative(self, name: str) -> float | None:
        if not self.provides_derivatives or self._types[name] != "Real":
            return None
        return self.fmu.slave.getRealOutputDerivatives([self._vr[name]], [1])[0]

    # -- stepping
    def step(self, t: float, h: float) -> None:
        self.fmu.step(t, h)
        self._events = None

    def _event_outputs(self):
        if self._events is None:
            self._events = self._read_events()
        return self._events

    def get_state(self):
        slave = self.fmu.slave
        self.fmu._call(slave.fmi2GetFMUstate, slave.component, byref(self._rollback))
        return self._rollback, self.fmu.time

    def set_state(self, state) -> None:
        slave = self.fmu.slave
        self.fmu._call(slave.fmi2SetFMUstate, slave.component, state[0])
        self.fmu.time = state[1]
        self._events = None

    def next_time_event(self, t: float) -> float:
        """The next time event after t (or at t itself, before the first step)."""
        if not self.has_time_events:
            return math.inf
        te = self.get("next_event_time")
        return te if te > t else math.inf

    def indicator_values(self) -> list[float]:
        return self.reader(list(self.indicators))() if self.indicators else []

    def event_inside(self, t: float, h: float, saved, before: list[float]) -> float | None:
        """Time of the first event strictly inside (t, t + h) of the step just taken, or None."""
        if self.native_events:
            n, t_first = self._event_outputs()[:2]
            return t_first if n > 0 and t_first < t + h else None
        if not self.indicators:
            return None
        after = self.indicator_values()
        crossed = [i for i, d in enumerate(self.indicators.values()) if _crosses(before[i], after[i], d)]
        if not crossed:
            return None
        # bisection on the sign change, with the inputs held as they were over the step
        lo, hi = t, t + h
        directions = list(self.indicators.values())
        while hi - lo > self.indicator_tol:
            mid = 0.5 * (lo + hi)
            self.set_state(saved)
            self.step(t, mid - t)
            self.bracket_steps += 1
            now = self.indicator_values()
            if any(_crosses(before[i], now[i], directions[i]) for i in crossed):
                hi = mid
            else:
                lo = mid
        # back to the end of the whole step: the master decides whether to roll back to hi
        self.set_state(saved)
        self.step(t, h)
        self._crossing = (hi, [list(self.indicators)[i] for i in crossed])
        return hi if hi < t + h else None

    def last_event(self) -> tuple[str, float] | None:
        """Kind and time of the last event inside the last step of a native FMU."""
        if not self.native_events:
            return None
        n, _, kind, t_event, _ = self._event_outputs()
        return (EVENT_KINDS.get(int(kind), "event"), t_event) if n > 0 else None

    def step_events(self, tol: float) -> list[tuple[str, float, bool]]:
        """(kind, time, at the end) of the last event our plant FMU processed in the last step.
        At the end means within `tol` of it: after a rollback to the event, or when the event
        coincides with a time event there; otherwise it happened earlier in the step (at its
        start after an input change, or an event the policy does not locate)."""
        if not self.native_events:
            # a foreign FMU: the crossing bracketed in the step that ended here, if any
            found, self._crossing = self._crossing, None
            if found is None:
                return []
            t_cross, names = found
            at_end = abs(self.fmu.time - t_cross) <= tol + 1e-12 * max(1.0, abs(t_cross))
            return [(f"crossing of {n}", t_cross, at_end) for n in names]
        n, _, kind, t_event, impacts = self._event_outputs()
        new_impacts, self._impacts_seen = impacts - self._impacts_seen, impacts
        if n == 0:
            return []
        at_end = self.fmu.time - t_event <= tol + 1e-12 * max(1.0, abs(t_event))
        kind = EVENT_KINDS.get(int(kind), "event")
        # an impact that closes the contact at once (e = 0) ends as "contact closed": both are said
        found = [("impact", t_event, at_end)] if new_impacts > 0 and kind != "impact" else []
        return found + [(kind, t_event, at_end)]

    def release(self) -> None:
        """Frees the rollback buffer; the FMU stays open (for reuse from a pool)."""
        if self._rollback and self.fmu.slave is not None:
            self.fmu.slave.fmi2FreeFMUstate(self.fmu.slave.component, byref(self._rollback))
        self._rollback = fmi2FMUstate()

    def close(self) -> None:
        self.release()
        self.fmu.close()


class BlockComponent:
    def __init__(self, name: str, block: Block):
        self.name, self.block = name, block
        units = getattr(block, "units", {})
        self.inputs = {n: Port(n, units.get(n), s) for n, s in block.inputs.items()}
        self.outputs = {n: Port(n, units.get(n)) for n in block.outputs}
        self.native_events = False
        self.indicators = {}
        self.can_interpolate_inputs = False
        self.provides_derivatives = type(block).output_derivative is not Block.output_derivative
        self._advances = type(block).advance is not Block.advance
        self.u = {n: (0.0 if s is None else s) for n, s in block.inputs.items()}
        self.t = 0.0
        self._out = None
        self.bracket_steps = 0
        self._through = self._direct_inputs(block)

    def _direct_inputs(self, block: Block) -> frozenset[str]:
        """The inputs every output depends on at the same instant (Block.feedthrough)."""
        through = block.feedthrough
        if isinstance(through, bool):
            return frozenset(self.inputs) if through else frozenset()
        unknown = [n for n in through if n not in self.inputs] if isinstance(through, (tuple, list)) else [through]
        if unknown:
            raise ConfigError(f"components.{self.name}: {type(block).__name__}.feedthrough = {through!r} must be True, "
                              f"False or a tuple of its inputs ({', '.join(self.inputs) or 'none'})")
        return frozenset(through)

    def resume(self) -> None:
        self._out = None

    def initialize(self, start_time: float, stop_time: float | None = None) -> None:
        self.t = start_time
        try:
            self.block.start(start_time)
        except (ValueError, TypeError) as err:
            raise ConfigError(f"components.{self.name}.parameters: {err}") from None
        self._out = None

    def feedthrough(self, output: str) -> frozenset[str]:
        return self._through

    def set_inputs(self, names: list[str], values: list[float], derivatives: list | None = None) -> None:
        for n, v in zip(names, values):
            self.u[n] = v
        self._out = None

    def inputs_value(self, name: str) -> float:
        return self.u[name]

    def _outputs(self) -> dict:
        if self._out is None:
            out = self.block.output(self.t, self.u)
            missing = [n for n in self.outputs if n not in out]
            if missing:
                raise KeyError(f"block '{self.name}' ({type(self.block).__name__}).output returned no {', '.join(missing)}")
            self._out = out
        return self._out

    def reader(self, names: list[str]):
        return lambda: [self._outputs()[n] for n in names]

    def get(self, name: str) -> float:
        return self._outputs()[name]

    def output_derivative(self, name: str) -> float | None:
        d = self.block.output_derivative(self.t, self.u)
        return None if d is None else d.get(name)

    def step(self, t: float, h: float) -> None:
        self.block.advance(t, h, self.u)
        self.t = t + h
        self._out = None

    def get_state(self):
        # a block changes its own state only in advance() and event(); event() runs after the
        # master's decision to roll back, so a block without advance() needs only (t, u)
        inner = self.block.get_state() if self._advances else None
        return inner, self.t, dict(self.u)

    def set_state(self, state) -> None:
        if self._advances:
            self.block.set_state(state[0])
        self.t, self.u = state[1], dict(state[2])
        self._out = None

    def next_time_event(self, t: float) -> float:
        te = self.block.next_event(t)
        return te if te > t else math.inf

    def indicator_values(self) -> list[float]:
        return []

    def event_inside(self, t, h, saved, before) -> float | None:
        return None

    def step_events(self, tol: float) -> list[tuple[str, float, bool]]:
        return []

    def last_event(self):
        return None

    def release(self) -> None:
        pass

    def on_event(self, t: float, events: list[tuple[str, str]]) -> None:
        self.block.event(t, events, self.u)
        self._out = None

    def close(self) -> None:
        pass


def _crosses(before: float, after: float, direction: int) -> bool:
    """A sign change of an indicator: direction -1 only downward, +1 only upward, 0 either way."""
    down = before > 0 >= after
    up = before < 0 <= after
    return down if direction < 0 else up if direction > 0 else down or up


def _float(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return None


def _fmu_feedthrough(md) -> dict[str, set[str]]:
    """Output -> inputs it depends on directly, from ModelStructure/Outputs (all if unspecified)."""
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    result = {}
    for unknown in md.outputs:
        deps = unknown.dependencies
        if deps is None:
            result[unknown.variable.name] = set(inputs)
        else:
            result[unknown.variable.name] = {d.name for d in deps if d.causality == "input"}
    return result
