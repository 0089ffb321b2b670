"""An FMU as a component: fmpy's low-level ``FMU2Slave`` or ``FMU3Slave`` addressed by variable names.

The FMU is extracted once and can be re-initialized any number of times (``fmi2Reset``,
``fmi3Reset``), which is what sweeps and the regression suite do. Every FMI error raises
:class:`FMUError` carrying the messages the FMU logged, so that the user reads the FMU's own
sentence (which variable, which range) rather than a bare status code.

FMI 3.0 names its types by their size: a variable's :attr:`FMU.types` entry is the FMI 2.0 name of
its type ("Real" for Float64, "Integer" for Int32, "Boolean"), so that what reads and connects
variables speaks one language for both versions.
"""
from __future__ import annotations

import shutil
import tempfile
from pathlib import Path
from typing import NamedTuple

import fmpy
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy.fmi3 import FMU3Slave
from fmpy.fmi1 import calloc, free
from .spec import FMI3_TYPES


class FMUError(RuntimeError):
    """An FMI call failed; the message holds what the FMU logged."""


# the FMI 3.0 types cosim reads and sets, by the FMI 2.0 name they go by
FMI3_TYPE_NAMES = {fmi3: ours for ours, fmi3 in FMI3_TYPES.items()}
# fmi3UpdateDiscreteStates calls at one event instant before an FMU is taken to iterate forever
MAX_EVENT_ITERATIONS = 100


def event_iteration_diverges(name: str, t: float) -> str:
    """The sentence of an event iteration that does not converge (FMU here, FMI3Component in the loop)."""
    return (f"{name}: fmi3UpdateDiscreteStates at t = {t!r} s still needs another update after "
            f"{MAX_EVENT_ITERATIONS} calls (an event iteration that does not converge)")


class StepResult(NamedTuple):
    """What fmi3DoStep said."""
    event_handling_needed: bool
    terminate_simulation: bool
    early_return: bool
    last_successful_time: float


class FMU:
    """One instance of a Co-Simulation FMU (FMI 2.0 or 3.0).

    An FMI 3.0 FMU is instantiated with event mode and early return where it declares them
    (``hasEventMode``, ``mightReturnEarlyFromDoStep``) and `event_mode`, `early_return` ask for
    them (:attr:`event_mode_used`, :attr:`early_return_allowed`); FMI 2.0 has neither.

    >>> ball = FMU("fmus/BouncingBall.fmu")
    >>> ball.initialize(parameters={"e": 0.5})
    >>> ball.step(0.0, 0.5); ball.get("h")
    """

    def __init__(self, path: str | Path, instance_name: str | None = None, unzipdir: str | Path | None = None,
                 event_mode: bool = True, early_return: bool = True):
        self.path = Path(path)
        if not self.path.exists():
            raise FileNotFoundError(f"{self.path}: no such FMU (build it with `cosim build`)")
        self.md = fmpy.read_model_description(str(self.path))
        if self.md.coSimulation is None:
            raise FMUError(f"{self.path}: not a Co-Simulation FMU")
        self.fmi_version = self.md.fmiVersion       # "2.0", "3.0"
        self.fmi3 = self.fmi_version.startswith("3")
        self.name = instance_name or self.md.modelName
        self._own_dir = unzipdir is None
        self.unzipdir = Path(unzipdir) if unzipdir else Path(tempfile.mkdtemp(prefix=f"cosim-{self.md.modelName}-"))
        fmpy.extract(str(self.path), str(self.unzipdir))
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.types = {v.name: FMI3_TYPE_NAMES.get(v.type, v.type) if self.fmi3 else v.type
                      for v in self.md.modelVariables}
        self.messages: list[str] = []
        cs = self.md.coSimulation
        if self.fmi3:
            self.event_mode_used = bool(event_mode and cs.hasEventMode)
            self.early_return_allowed = bool(early_return and cs.mightReturnEarlyFromDoStep)
            self.slave = FMU3Slave(guid=self.md.guid, unzipDirectory=str(self.unzipdir),
                                   modelIdentifier=cs.modelIdentifier, instanceName=self.name)
            try:
                self.slave.instantiate(eventModeUsed=self.event_mode_used, earlyReturnAllowed=self.early_return_allowed,
                                       logMessage=self._log3)
            except Exception:       # fmpy raises a bare Exception when fmi3InstantiateCoSimulation returns NULL
                raise FMUError(f"{self.name}: fmi3InstantiateCoSimulation failed: {self._said()}") from None
            s = self.slave
            self._getters = {"Real": s.getFloat64, "Integer": s.getInt32, "Boolean": s.getBoolean}
            self._setters = {"Real": s.setFloat64, "Integer": s.setInt32, "Boolean": s.setBoolean}
            self._states = (s.getFMUState, s.setFMUState, s.freeFMUState, s.serializeFMUState, s.deserializeFMUState)
            self._output_derivatives = s.getOutputDerivatives
        else:
            self.event_mode_used = self.early_return_allowed = False
            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
            self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=str(self.unzipdir),
                                   modelIdentifier=cs.modelIdentifier, instanceName=self.name)
            self._call(self.slave.instantiate, callbacks=self._callbacks)
            s = self.slave
            self._getters = {"Real": s.getReal, "Integer": s.getInteger, "Boolean": s.getBoolean}
            self._setters = {"Real": s.setReal, "Integer": s.setInteger, "Boolean": s.setBoolean}
            self._states = (s.getFMUstate, s.setFMUstate, s.freeFMUstate, s.serializeFMUstate, s.deSerializeFMUstate)
            self._output_derivatives = s.getRealOutputDerivatives
        self.time = 0.0
        self.initialized = False
        self._fresh = True   # instantiated and never touched: no reset needed

    # ------------------------------------------------------------ plumbing

    def _log(self, env, instance, status, category, message):
        self.messages.append(message.decode("utf-8", "replace") if message else "")

    def _log3(self, env, status, category, message):
        self._log(env, None, status, category, message)

    def _said(self, since: int = 0) -> str:
        """What the FMU logged since message `since`, for an error."""
        return "; ".join(self.messages[since:]) or "(the FMU logged nothing)"

    def _call(self, fn, *args, **kwargs):
        n = len(self.messages)
        try:
            return fn(*args, **kwargs)
        except FMICallException as err:
            raise FMUError(f"{self.name}: {err.function} failed: {self._said(n)}") from None

    def variable(self, name: str):
        try:
            return self.variables[name]
        except KeyError:
            raise KeyError(f"{self.md.modelName} has no variable '{name}' "
                           f"(variables: {', '.join(self.variables)})") from None

    def names(self, causality: str) -> list[str]:
        return [v.name for v in self.md.modelVariables if v.causality == causality]

    def _typed(self, name: str, table: dict):
        """The getter or setter of the variable's type, or TypeError naming the supported types."""
        v = self.variable(name)
        try:
            return v, table[self.types[name]]
        except KeyError:
            supported = ", ".join(FMI3_TYPE_NAMES if self.fmi3 else table)
            raise TypeError(f"{self.name}.{name}: {v.type} variables are not supported (only {supported})") from None

    # ------------------------------------------------------------ values

    def get(self, name: str):
        v, getter = self._typed(name, self._getters)
        value = self._call(getter, [v.valueReference])[0]
        return bool(value) if self.types[name] == "Boolean" else value

    def get_many(self, names: list[str]) -> list:
        return [self.get(n) for n in names]

    def get_reals(self, vrs: list[int]) -> list[float]:
        return self._call(self._getters["Real"], vrs)

    def set(self, name: str, value) -> None:
        v, setter = self._typed(name, self._setters)
        convert = {"Real": float, "Integer": int, "Boolean": bool}[self.types[name]]
        self._call(setter, [v.valueReference], [convert(value)])

    def set_input_derivative(self, name: str, order: int, value: float) -> None:
        """d^order u / dt^order at the current communication point (fmi2SetRealInputDerivatives)."""
        if self.fmi3:
            raise FMUError(f"{self.name}.{name}: FMI 3.0 has no input derivatives (an FMI 3.0 FMU holds its inputs "
                           f"over a step)")
        self._call(self.slave.setRealInputDerivatives, [self.variable(name).valueReference], [order], [float(value)])

    def output_derivative(self, name: str, order: int = 1) -> float:
        return self._call(self._output_derivatives, [self.variable(name).valueReference], [order])[0]

    # ------------------------------------------------------------ life cycle

    def initialize(self, parameters: dict | None = None, start_time: float = 0.0, stop_time: float | None = None,
                   tolerance: float | None = None) -> None:
        """Start values and initialization mode (FMI 2.0: after setupExperiment; FMI 3.0: whose
        entry takes the experiment, and in event mode the event iteration at the start, then step
        mode); leaves the FMU at ``start_time``."""
        if not self._fresh:
            self._call(self.slave.reset)
        self._fresh = False
        self.initialized = False
        if self.fmi3:
            for name, value in (parameters or {}).items():
                self.set(name, value)
            self._call(self.slave.enterInitializationMode, tolerance=tolerance, startTime=start_time, stopTime=stop_time)
            self._call(self.slave.exitInitializationMode)
            self.time = start_time
            if self.event_mode_used:      # in event mode at the start: its event iteration, then step mode
                n = len(self.messages)
                if self.update_discrete_states():
                    raise FMUError(f"{self.name}: fmi3UpdateDiscreteStates asked to terminate the simulation at its "
                                   f"start t = {start_time!r} s: {self._said(n)}")
                self.enter_step_mode()
        else:
            self._call(self.slave.setupExperiment, tolerance=tolerance, startTime=start_time, stopTime=stop_time)
            for name, value in (parameters or {}).items():
                self.set(name, value)
            self._call(self.slave.enterInitializationMode)
            self._call(self.slave.exitInitializationMode)
            self.time = start_time
        self.initialized = True

    def step(self, t: float, h: float) -> StepResult | None:
        """doStep from t over h. FMI 3.0 returns what fmi3DoStep said, and the FMU is then at its
        lastSuccessfulTime (where it returned early, else t + h); FMI 2.0 returns None."""
        self._fresh = False
        if not self.fmi3:
            self._call(self.slave.doStep, currentCommunicationPoint=t, communicationStepSize=h)
            self.time = t + h
            return None
        # a state before this point may be set again (rollback, bracketing)
        said = StepResult(*self._call(self.slave.doStep, currentCommunicationPoint=t, communicationStepSize=h,
                                      noSetFMUStatePriorToCurrentPoint=False))
        self.time = said.last_successful_time if said.early_return else t + h
        return said

    def enter_event_mode(self) -> None:
        """fmi3EnterEventMode (after a step that said eventHandlingNeeded)."""
        self._call(self.slave.enterEventMode)

    def update_discrete_states(self) -> bool:
        """fmi3UpdateDiscreteStates until the FMU needs no further update; returns whether it asked
        to terminate the simulation (it then stops there)."""
        for _ in range(MAX_EVENT_ITERATIONS):
            need_update, terminate, *_ = self._call(self.slave.updateDiscreteStates)
            if terminate:
                return True
            if not need_update:
                return False
        raise FMUError(event_iteration_diverges(self.name, self.time))

    def enter_step_mode(self) -> None:
        """fmi3EnterStepMode (from event mode)."""
        self._call(self.slave.enterStepMode)

    def get_state(self):
        return self._call(self._states[0]), self.time

    def set_state(self, state) -> None:
        self._call(self._states[1], state[0])
        self.time = state[1]

    def free_state(self, state) -> None:
        self._call(self._states[2], state[0])

    def serialize(self, state) -> bytes:
        return bytes(self._call(self._states[3], state[0]))

    def deserialize(self, data: bytes, time: float):
        return self._call(self._states[4], data), time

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
