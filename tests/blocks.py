"""Python blocks used by the master's tests."""
import math

from cosim.block import Block
from cosim.contract import EventKind


class Ramp(Block):
    """u(t) = a + b (t - t0): linear in time, with its derivative, so that a consumer that
    interpolates its inputs applies it exactly."""
    inputs = {}
    outputs = ("u",)
    parameters = {"a": 0.0, "b": 1.0, "t0": 0.0}
    units = {"u": "N"}
    feedthrough = False

    def output(self, t, u):
        return {"u": self.a + self.b * (t - self.t0)}

    def output_derivative(self, t, u):
        return {"u": self.b}


class Gain(Block):
    inputs = {"y": None}
    outputs = ("u",)
    parameters = {"k": 1.0}

    def output(self, t, u):
        return {"u": -self.k * u["y"]}


class Clock(Block):
    """Time events at the given instants; counts the time events it is called at."""
    inputs = {"y": 0.0}
    outputs = ("n",)
    parameters = {"times": (0.123, 0.456, 0.789)}
    feedthrough = False

    def start(self, t):
        self.n = 0
        self.seen = []

    def output(self, t, u):
        return {"n": float(self.n)}

    def next_event(self, t):
        later = [x for x in self.times if x > t]
        return min(later) if later else math.inf

    def event(self, t, events, u):
        if any(e.kind == EventKind.TIME for e in events):
            self.n += 1
            self.seen.append((t, tuple(events), u["y"]))


class Lifter(Block):
    """A force on a ball resting on the floor: 0, then F1 from t_lift (a time event), then F2 from
    the detachment it sees."""
    inputs = {}
    outputs = ("F",)
    parameters = {"t_lift": 0.5, "F1": 19.62, "F2": 29.43}

    def start(self, t):
        self.F, self.seen = 0.0, []

    def output(self, t, u):
        return {"F": self.F}

    def next_event(self, t):
        return self.t_lift if t < self.t_lift else math.inf

    def event(self, t, events, u):
        if t >= self.t_lift and self.F == 0.0:
            self.F = self.F1
        if any(e.kind == EventKind.DETACHED for e in events):
            self.F = self.F2
            self.seen.append(t)


class SampledGain(Block):
    """u = k y with y sampled (no direct feedthrough); counts its output() calls in `calls`."""
    inputs = {"y": 0.0}
    outputs = ("u",)
    parameters = {"k": 1.0}
    feedthrough = False

    def start(self, t):
        self.calls = 0

    def output(self, t, u):
        self.calls += 1
        return {"u": self.k * u["y"]}


class RaisesAfter(Block):
    """force = 0 until t_fail, then output() raises: a controller with a bug."""
    inputs = {}
    outputs = ("force",)
    parameters = {"t_fail": 0.5}
    feedthrough = False

    def output(self, t, u):
        if t > self.t_fail:
            raise ZeroDivisionError("float division by zero")
        return {"force": 0.0}


class NaNAfter(RaisesAfter):
    """force = 0 until t_fail, then NaN."""

    def output(self, t, u):
        return {"force": math.nan if t > self.t_fail else 0.0}


class TorqueLog(Block):
    """Constant joint torques for TwoLinkArm; keeps every event() call as (t, events) in `calls`."""
    inputs = {}
    outputs = ("tau1", "tau2")
    parameters = {"tau1": 0.0, "tau2": 0.0}
    units = {"tau1": "N.m", "tau2": "N.m"}
    feedthrough = False

    def start(self, t):
        self.calls = []

    def output(self, t, u):
        return {"tau1": self.tau1, "tau2": self.tau2}

    def event(self, t, events, u):
        self.calls.append((t, tuple(events)))


class SampledPush(Block):
    """A force on a ball from its sampled h and v: 0 before t_on, then k_t (t - t_on) - k_v v + k_h h.
    It depends on t, so what it held since the last sample differs from what it would say at a
    later instant with the same inputs."""
    inputs = {"h": 0.0, "v": 0.0}
    outputs = ("F",)
    parameters = {"t_on": 0.5, "k_t": 2.0, "k_v": 0.5, "k_h": 0.5}
    units = {"h": "m", "v": "m/s", "F": "N"}
    feedthrough = False

    def output(self, t, u):
        if t < self.t_on:
            return {"F": 0.0}
        return {"F": self.k_t * (t - self.t_on) - self.k_v * u["v"] + self.k_h * u["h"]}


class SwitchedPush(SampledPush):
    """SampledPush whose force steps up by c1 at its time event t_switch (by default inside the
    ball's first flight after its impact at 0.45 s, off a 0.05 s grid)."""
    parameters = {**SampledPush.parameters, "t_switch": 0.8123, "c1": 1.5}

    def start(self, t):
        self.c = 0.0

    def output(self, t, u):
        return {"F": super().output(t, u)["F"] + self.c}

    def next_event(self, t):
        return self.t_switch if t < self.t_switch else math.inf

    def event(self, t, events, u):
        if t >= self.t_switch:
            self.c = self.c1
