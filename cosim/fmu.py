"""An FMU as a component: fmpy's low-level ``FMU2Slave`` addressed by variable names.

The FMU is extracted once and can be re-initialized any number of times (``fmi2Reset``), which is
what sweeps and the regression suite do. Every FMI error raises :class:`FMUError` carrying the
messages the FMU logged, so that the user reads the FMU's own sentence (which variable, which
range) rather than a bare status code.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import fmpy
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi1 import calloc, free


class FMUError(RuntimeError):
    """An FMI call failed; the message holds what the FMU logged."""


class FMU:
    """One instance of a Co-Simulation FMU.

    >>> ball = FMU("fmus/BouncingBall.fmu")
    >>> ball.initialize(parameters={"e": 0.5})
    >>> ball.step(0.0, 0.5); ball.get("h")
    """

    def __init__(self, path: str | Path, instance_name: str | None = None, unzipdir: str | Path | None = None):
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such FMU (build it with `cosim build`)")
        self.md = fmpy.read_model_description(str(self.path))
        if self.md.coSimulation is None:
            raise FMUError(f"{self.path}: not a Co-Simulation FMU")
        self.name = instance_name or self.md.modelName
        self._own_dir = unzipdir is None
        self.unzipdir = Path(unzipdir) if unzipdir else Path(tempfile.mkdtemp(prefix=f"cosim-{self.md.modelName}-"))
        fmpy.extract(str(self.path), str(self.unzipdir))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[str] = []
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=str(self.unzipdir),
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name)
        self._call(self.slave.instantiate, callbacks=self._callbacks)
        self.time = 0.0
        self.initialized = False
        self._fresh = True   # instantiated and never touched: no reset needed

    # ------------------------------------------------------------ plumbing

    def _log(self, env, instance, status, category, message):
        self.messages.append(message.decode("utf-8", "replace") if message else "")

    def _call(self, fn, *args, **kwargs):
        n = len(self.messages)
        try:
            return fn(*args, **kwargs)
        except FMICallException as err:
            said = "; ".join(self.messages[n:]) or "(the FMU logged nothing)"
            raise FMUError(f"{self.name}: {err.function} failed: {said}") from None

    def variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise KeyError(f"{self.md.modelName} has no variable '{name}' "
                           f"(variables: {', '.join(self.variables)})") from None

    def names(self, causality: str) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == causality]

    # ------------------------------------------------------------ values

    def get(self, name: str):
        v = self.variable(name)
        getter = {"Real": self.slave.getReal, "Integer": self.slave.getInteger, "Boolean": self.slave.getBoolean}[v.type]
        value = self._call(getter, [v.valueReference])[0]
        return bool(value) if v.type == "Boolean" else value

    def get_many(self, names: list[str]) -> list:
        return [self.get(n) for n in names]

    def get_reals(self, vrs: list[int]) -> list[float]:
        return self._call(self.slave.getReal, vrs)

    def set(self, name: str, value) -> None:
        v = self.variable(name)
        if v.type == "Real":
            self._call(self.slave.setReal, [v.valueReference], [float(value)])
        elif v.type == "Integer":
            self._call(self.slave.setInteger, [v.valueReference], [int(value)])
        elif v.type == "Boolean":
            self._call(self.slave.setBoolean, [v.valueReference], [bool(value)])
        else:
            raise TypeError(f"{self.name}.{name}: {v.type} variables are not supported")

    def set_input_derivative(self, name: str, order: int, value: float) -> None:
        """d^order u / dt^order at the current communication point (fmi2SetRealInputDerivatives)."""
        self._call(self.slave.setRealInputDerivatives, [self.variable(name).valueReference], [order], [float(value)])

    def output_derivative(self, name: str, order: int = 1) -> float:
        return self._call(self.slave.getRealOutputDerivatives, [self.variable(name).valueReference], [order])[0]

    # ------------------------------------------------------------ life cycle

    def initialize(self, parameters: dict | None = None, start_time: float = 0.0, stop_time: float | None = None,
                   tolerance: float | None = None) -> None:
        """setupExperiment, start values, initialization mode; leaves the FMU at ``start_time``."""
        if not self._fresh:
            self._call(self.slave.reset)
        self._fresh = False
        self.initialized = False
        self._call(self.slave.setupExperiment, tolerance=tolerance, startTime=start_time, stopTime=stop_time)
        for name, value in (parameters or {}).items():
            self.set(name, value)
        self._call(self.slave.enterInitializationMode)
        self._call(self.slave.exitInitializationMode)
        self.time = start_time
        self.initialized = True

    def step(self, t: float, h: float) -> None:
        self._fresh = False
        self._call(self.slave.doStep, currentCommunicationPoint=t, communicationStepSize=h)
        self.time = t + h

    def get_state(self):
        return self._call(self.slave.getFMUstate), self.time

    def set_state(self, state) -> None:
        self._call(self.slave.setFMUstate, state[0])
        self.time = state[1]

    def free_state(self, state) -> None:
        self._call(self.slave.freeFMUstate, state[0])

    def serialize(self, state) -> bytes:
        return bytes(self._call(self.slave.serializeFMUstate, state[0]))

    def deserialize(self, data: bytes, time: float):
        return self._call(self.slave.deSerializeFMUstate, data), time

    def close(self) -> None:
        if self.slave is not None:
            try:
                self.slave.terminate()
            except Exception:
                pass
            self.slave.freeInstance()
            self.slave = None
        if self._own_dir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
