"""Python blocks: controllers written in Python that the master runs beside FMUs.

A block declares its ports and parameters as class attributes and implements ``output``::

    class Gain(Block):
        inputs = {"y": 0.0}            # name -> value used when the input is not connected
        outputs = ("u",)
        parameters = {"k": 1.0}
        feedthrough = True             # outputs depend directly on the inputs at the same time
                                       # (or a tuple of the inputs they do; the others are sampled)

        def output(self, t, u):
            return {"u": -self.k * u["y"]}

Optional methods: ``start(t)`` (after the parameters are set), ``advance(t, h, u)`` (internal
state over a communication step), ``next_event(t)`` (the next time event after t; of t and the
block's state: a block without ``advance`` is asked again only once that time is reached or after
an event point),
``event(t, events, u)`` (called at every event point with the events there, a list of
:class:`cosim.contract.Event` ``(t, component, kind, contact)`` to compare with
:class:`cosim.contract.EventKind`, and the inputs after them, i.e. the plant's post-event state;
at the start time with ``EventKind.START`` from the component "master", once the other
components' initial outputs are known),
``output_derivative(t, u)`` (d/dt of the outputs over the coming step, for consumers that accept
input derivatives).

A block's state changes in ``advance`` and ``event`` only; ``output`` computes, it does not
change anything, and the master calls it once per communication point: an input that is not in
``feedthrough`` (a sampled one) set at a point acts on the outputs from the next point on. What
a block raises, and a NaN it returns into a connection, stops the run with a
:class:`cosim.errors.SimulationError` naming the block, the time and the connection. State for rollback is a deep copy of the instance's attributes (taken only if
the block has an ``advance``) unless ``get_state``/``set_state`` are overridden.
"""
from __future__ import annotations

import copy
import math


class Block:
    inputs: dict[str, float | None] = {}
    outputs: tuple[str, ...] = ()
    parameters: dict[str, float] = {}
    units: dict[str, str] = {}
    feedthrough: bool | tuple[str, ...] = True

    def __init__(self, **params):
        for name, default in self.parameters.items():
            setattr(self, name, default)
        self.set_parameters(params)

    def set_parameters(self, params: dict) -> None:
        for name, value in params.items():
            if name not in self.parameters:
                raise KeyError(f"{type(self).__name__} has no parameter '{name}' "
                               f"(parameters: {', '.join(self.parameters) or 'none'})")
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f"{type(self).__name__}.{name} = {value}: it must be a finite number")
            setattr(self, name, value)

    def start(self, t: float) -> None:
        pass

    def output(self, t: float, u: dict[str, float]) -> dict[str, float]:
        raise NotImplementedError

    def output_derivative(self, t: float, u: dict[str, float]) -> dict[str, float] | None:
        return None

    def advance(self, t: float, h: float, u: dict[str, float]) -> None:
        pass

    def next_event(self, t: float) -> float:
        return math.inf

    def event(self, t: float, events: list[tuple[str, str]], u: dict[str, float]) -> None:
        pass

    def get_state(self):
        return copy.deepcopy(self.__dict__)

    def set_state(self, state) -> None:
        self.__dict__.update(copy.deepcopy(state))
