"""Event-located stepping of a plant FMU.

Our plant FMUs report, after every ``doStep``, how many events happened inside it
(``step_events``) and when the first one was (``t_step_event``). Event location then costs one
rollback: save the FMU state, step, and if an event lies strictly inside the step, restore the
state and step again exactly to it. The FMU processes an event that falls on the end of a step
within that step, so the sample recorded there is the post-event state (the pre-impact
velocities are the ``*_pre`` outputs) and every impact becomes a communication point.

This is the single-plant loop; coupling with controllers builds on it (issue: the master).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .fmu import FMU

EVENT_KINDS = {1: "impact", 2: "contact closed", 3: "detachment"}


@dataclass
class Result:
    """Samples at every communication point, including every event point."""
    names: list[str]
    time: np.ndarray
    values: np.ndarray                    # (samples, len(names))
    events: list[tuple[float, str]] = field(default_factory=list)
    steps: int = 0
    rollbacks: int = 0

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.values[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"'{name}' was not recorded (recorded: {', '.join(self.names)})") from None

    def impact_times(self) -> np.ndarray:
        """Times at which the impact counter increased (one per located impact)."""
        n = self["impacts"]
        return self.time[1:][np.diff(n) > 0]


def simulate_plant(fmu: FMU, stop: float, step: float, outputs: list[str] | None = None,
                   locate_events: bool = True, max_steps: int = 10_000_000) -> Result:
    """Steps an initialized plant FMU from its current time to ``stop`` with communication step
    ``step``; with ``locate_events`` every event inside a step becomes a communication point."""
    if not step > 0:
        raise ValueError(f"step = {step} must be > 0")
    names = list(outputs or [n for n in fmu.names("output")])
    for extra in ("impacts", "step_events", "t_step_event", "t_event", "event_kind"):
        if extra not in names:
            names.append(extra)
    vars_ = [fmu.variable(n) for n in names]
    i_events, i_first = names.index("step_events"), names.index("t_step_event")
    i_tevent, i_kind = names.index("t_event"), names.index("event_kind")

    def sample():
        return [fmu.get(v.name) for v in vars_]

    t0 = fmu.time
    times, rows = [t0], [sample()]
    result = Result(names=names, time=np.empty(0), values=np.empty((0, len(names))))
    n_grid = 1
    t = t0
    while t < stop - 1e-13 * max(1.0, abs(stop)) and result.steps < max_steps:
        t_next = min(t0 + n_grid * step, stop)
        if t_next - t <= 1e-13 * max(1.0, abs(t)):
            n_grid += 1
            continue
        saved = fmu.get_state() if locate_events else None
        fmu.step(t, t_next - t)
        result.steps += 1
        row = sample()
        if locate_events and row[i_events] > 0 and row[i_first] < t_next:
            fmu.set_state(saved)
            fmu.step(t, row[i_first] - t)
            result.steps += 1
            result.rollbacks += 1
            row = sample()
            t_next = fmu.time
        if saved is not None:
            fmu.free_state(saved)
        if row[i_events] > 0:
            result.events.append((row[i_tevent], EVENT_KINDS.get(int(row[i_kind]), "?")))
        t = t_next
        if t >= t0 + n_grid * step - 1e-13 * max(1.0, abs(t)):
            n_grid += 1
        times.append(t)
        rows.append(row)
    result.time = np.array(times)
    result.values = np.array(rows, dtype=float)
    return result
