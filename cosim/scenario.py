"""Scenario files (TOML): components, connections, times, event policy, records, plots, checks.

A scenario reproduces one system of a paper and says which (``[scenario]`` paper, equations,
figure). Layout::

    [scenario]      title, paper, equations, figure, description
    [time]          start, stop, step                       (seconds)
    [events]        locate (true, false, or the components whose events are located),
                    time_events, coincidence (an event this close to a time event is the same
                    event point), min_interval (events of a component closer than this to its
                    previous located one are stepped over: an accumulation of impacts is then
                    located at its first impact and where the contact closes, not at each),
                    indicators ({component = {output = direction}} for foreign FMUs),
                    forward_derivatives
    [components.NAME]   fmu = "ModelName" | block = "path/file.py:Class", parameters = {...},
                        fmi = 3 (an FMU's FMI 3.0 build, with early return and event mode; default 2)
    connections = ["plant.x -> controller.x", ...]
    [record]        signals = ["component.variable", ...]
    [[plots]]       file, title, x ("time" or a signal), y = [signals], styles, labels, logy
    [[checks]]      name, kind (one of cosim.checks.CHECK_SCHEMA), and that kind's keys
    [variants.NAME] tables that replace or extend the above: `cosim run --variant NAME`
    base = "other.toml"   (first line) this file's tables replace or extend those of other.toml
                    (a path relative to this file; its variants are not inherited; files the
                    tables name, such as a reference's, are found next to this file)

Every error names the file, the key and what would be valid. The tables' keys and types and
their validators are in :mod:`cosim.scenario_schema`, the [[checks]] kinds in :mod:`cosim.checks`.
"""
from __future__ import annotations

import copy
import importlib.util
import math
import sys
from pathlib import Path

from .block import Block
from .build import FMI_VERSIONS, ROOT, find_fmu
from .checks import CheckResult, check_signals, evaluate_check, validate_check
from .components import BlockComponent, FMUComponent
from .fmu import FMU
from .errors import read_toml
from .master import Connection, ConfigError, Master, Result
from .scenario_schema import (BOOL, EVENT_KEYS, INT, LIST_STR, NUM, PLOT_SCHEMA, SCENARIO_KEYS, STR, TIME_KEYS,
                              TOP_KEYS, ScenarioError, check_keys, of_type, typed_value, valid_fmi_values,
                              validate_table)


def load_module(path: Path):
    """A Python file (a block's) as a module; the file may import its siblings."""
    spec = importlib.util.spec_from_file_location(f"cosim_block_{path.stem}", path)
    module = importlib.util.module_from_spec(spec)
    sys.path.insert(0, str(path.parent))
    try:
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(path.parent))
    return module


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if k == "components":
            out.setdefault("components", {}).update(copy.deepcopy(v))   # a component is replaced whole
        elif isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


def _read_with_base(path: Path, chain: tuple) -> dict:
    """The file's tables, merged over those of its `base` file (recursively)."""
    data = read_toml(path, ScenarioError, "scenario file")
    check_keys(data, TOP_KEYS, "", path)
    base = data.pop("base", None)
    if base is None:
        return data
    if not isinstance(base, str):
        raise ScenarioError(f"{path}: 'base' = {base!r} must be the file name of another scenario")
    target = (path.parent / base).resolve()
    if not target.is_file():
        raise ScenarioError(f"{path}: base = '{base}': no such scenario file ({target})")
    if target in chain or target == path.resolve():
        raise ScenarioError(f"{path}: base = '{base}' makes a cycle ({' -> '.join(str(c) for c in chain + (path,))})")
    inherited = _read_with_base(target, chain + (path.resolve(),))
    inherited.pop("variants", None)
    return _merge(inherited, data)


class Scenario:
    def __init__(self, path: str | Path, variant: str | None = None, overrides: dict | None = None,
                 locate_events: bool | None = None, time: dict | None = None):
        self.path = Path(path)
        data = _read_with_base(self.path, ())
        variants = data.pop("variants", {})
        if not isinstance(variants, dict) or not all(isinstance(v, dict) for v in variants.values()):
            raise ScenarioError(f"{self.path}: [variants.NAME] must be tables of the scenario's own tables")
        if variant is not None:
            if variant not in variants:
                raise ScenarioError(f"{self.path}: no variant '{variant}' (variants: {', '.join(variants) or 'none'})")
            if not isinstance(variants[variant].get("components", {}), dict):
                raise ScenarioError(f"{self.path}: variants.{variant}.components must be a table of components")
            data = _merge(data, variants[variant])
            check_keys(data, TOP_KEYS - {"variants", "base"}, "", self.path)
        self.variants = list(variants)
        self.variant = variant
        self.data = data
        p = self.path
        self.info = data.get("scenario", {})
        check_keys(self.info, SCENARIO_KEYS, "scenario", p)
        for key in ("title", "paper"):
            typed_value(self.info, key, (str,), "scenario", p, required=True)
        t = {**data.get("time", {}), **{k: v for k, v in (time or {}).items() if v is not None}}   # --stop, --step
        check_keys(t, TIME_KEYS, "time", p)
        self.start = float(typed_value(t, "start", NUM, "time", p, 0.0))
        self.stop = float(typed_value(t, "stop", NUM, "time", p, required=True))
        self.step = float(typed_value(t, "step", NUM, "time", p, required=True))
        if not (math.isfinite(self.start) and math.isfinite(self.stop)):
            raise ScenarioError(f"{p}: time.start and time.stop must be finite numbers of seconds")
        if not self.stop > self.start:
            raise ScenarioError(f"{p}: time.stop = {self.stop} must be after time.start = {self.start}")
        if not (math.isfinite(self.step) and self.step > 0):
            raise ScenarioError(f"{p}: time.step = {self.step} must be a finite number of seconds > 0")
        ev = data.get("events", {})
        check_keys(ev, EVENT_KEYS, "events", p)
        locate = typed_value(ev, "locate", (bool, list), "events", p, True)
        self.locate_events = bool(locate)
        self.locate_components = set(locate) if isinstance(locate, list) else None
        if locate_events is not None:
            self.locate_events = locate_events
        self.time_events = bool(typed_value(ev, "time_events", (bool,), "events", p, True))
        if locate_events is False:
            self.time_events = False   # a fixed grid: no event of any kind is a communication point
        self.coincidence = float(typed_value(ev, "coincidence", NUM, "events", p, 1e-9))
        self.min_interval = float(typed_value(ev, "min_interval", NUM, "events", p, 0.0))
        if not (math.isfinite(self.coincidence) and self.coincidence > 0):
            raise ScenarioError(f"{p}: events.coincidence = {self.coincidence} must be a finite number of seconds > 0")
        if not (math.isfinite(self.min_interval) and self.min_interval >= 0):
            raise ScenarioError(f"{p}: events.min_interval = {self.min_interval} must be a finite number of "
                                f"seconds >= 0 (0 locates every event)")
        self.forward_derivatives = bool(typed_value(ev, "forward_derivatives", (bool,), "events", p, True))
        self.indicators = typed_value(ev, "indicators", (dict,), "events", p, {})
        comps = data.get("components")
        for name, table in self.indicators.items():
            if not isinstance(table, dict) or not all(of_type(d, NUM) and d in (-1, 0, 1) for d in table.values()):
                raise ScenarioError(f"{p}: events.indicators.{name} must be a table output = direction "
                                    f"(-1 downward, 1 upward, 0 either), e.g. {{ h = -1 }}")
            if isinstance(comps, dict) and name not in comps:
                raise ScenarioError(f"{p}: events.indicators.{name}: no component '{name}' "
                                    f"(components: {', '.join(comps)})")
        if not isinstance(comps, dict) or not comps:
            raise ScenarioError(f"{p}: [components.NAME] tables are required (e.g. [components.plant] fmu = \"BouncingBall\")")
        self.component_specs = {}
        for name, spec in comps.items():
            where = f"components.{name}"
            validate_table(spec, {"fmu": STR, "block": STR, "parameters": (dict,), "fmi": INT}, set(), set(), where, p)
            if ("fmu" in spec) == ("block" in spec):
                raise ScenarioError(f"{p}: '{where}' needs exactly one of 'fmu' (a model name in fmus/ or a path) "
                                    f"or 'block' ('path/file.py:Class')")
            if "fmi" in spec and ("fmu" not in spec or spec["fmi"] not in FMI_VERSIONS):
                raise ScenarioError(f"{p}: {where}.fmi = {spec['fmi']!r}: the FMI version of an FMU component, "
                                    f"{' or '.join(map(str, FMI_VERSIONS))}" + ("" if "fmu" in spec else " (a block has none)"))
            params = dict(typed_value(spec, "parameters", (dict,), where, p, {}))
            for key, value in (overrides or {}).get(name, {}).items():
                params[key] = value
            self.component_specs[name] = (spec, params)
        for name in (overrides or {}):
            if name not in comps:
                raise ScenarioError(f"{p}: --set {name}.…: no component '{name}' (components: {', '.join(comps)})")
        conns = data.get("connections", [])
        if not isinstance(conns, list):
            raise ScenarioError(f"{p}: 'connections' must be a list of \"a.out -> b.in\" strings")
        self.connections = []
        for i, c in enumerate(conns):
            try:
                self.connections.append(Connection.parse(c, f"connections[{i}]"))
            except ConfigError as err:
                raise ScenarioError(f"{p}: {err}") from None
        rec = data.get("record", {})
        check_keys(rec, {"signals"}, "record", p)
        self.signals = typed_value(rec, "signals", (list,), "record", p, None)
        if self.signals is not None and not of_type(self.signals, LIST_STR):
            raise ScenarioError(f"{p}: record.signals must be a list of \"component.variable\" strings")
        self.plots = data.get("plots", [])
        if not isinstance(self.plots, list):
            raise ScenarioError(f"{p}: 'plots' must be a list of [[plots]] tables")
        for i, pl in enumerate(self.plots):
            validate_table(pl, PLOT_SCHEMA, {"file", "y"}, set(), f"plots[{i}]", p)
            for key in ("styles", "labels") + (("x",) if isinstance(pl.get("x"), list) else ()):
                if key in pl and len(pl[key]) != len(pl["y"]):
                    raise ScenarioError(f"{p}: plots[{i}].{key} has {len(pl[key])} entries, y has {len(pl['y'])}")
        self.checks = data.get("checks", [])
        if not isinstance(self.checks, list):
            raise ScenarioError(f"{p}: 'checks' must be a list of [[checks]] tables")
        for i, ch in enumerate(self.checks):
            validate_check(ch, f"checks[{i}]", comps, p)

    # ------------------------------------------------------------ building and running
    def _fmu_path(self, name: str, where: str, fmi: int) -> Path:
        path, known = find_fmu(name, self.path.parent, fmi_version=fmi)
        if path is not None:
            return path
        raise ScenarioError(f"{self.path}: {where}.fmu = {name!r}: no such FMU{'' if fmi == 2 else ' in FMI 3'} (known: {known})")

    def _block(self, ref: str, where: str, params: dict) -> Block:
        file, colon, cls = ref.partition(":")
        path = (ROOT / file) if not Path(file).is_absolute() else Path(file)
        if not (path.exists() and colon and cls):
            raise ScenarioError(f"{self.path}: {where}.block = {ref!r} must be 'path/file.py:Class' with the path "
                                f"relative to the project root ({ROOT})")
        module = load_module(path)
        if not hasattr(module, cls) or not issubclass(getattr(module, cls), Block):
            raise ScenarioError(f"{self.path}: {where}.block: {path.name} has no Block subclass '{cls}'")
        try:
            return getattr(module, cls)(**params)
        except (KeyError, ValueError) as err:
            raise ScenarioError(f"{self.path}: {where}.parameters: {err.args[0]}") from None

    def components(self, pool: dict | None = None) -> dict:
        """The scenario's components, FMUs taken from `pool` (path -> FMU) when given."""
        out = {}
        for name, (spec, params) in self.component_specs.items():
            where = f"components.{name}"
            if "fmu" in spec:
                path = self._fmu_path(spec["fmu"], where, spec.get("fmi", 2))
                key = (str(path.resolve()), name)
                fmu = pool.get(key) if pool is not None else None
                if fmu is None:
                    fmu = FMU(path, instance_name=name)
                    if pool is not None:
                        pool[key] = fmu
                if "fmi" in spec and int(fmu.fmi_version[0]) != spec["fmi"]:
                    raise ScenarioError(f"{self.path}: {where}.fmi = {spec['fmi']}, but {path} is an FMI {fmu.fmi_version} "
                                        f"FMU: give its FMI {spec['fmi']}.0 build, or drop 'fmi'")
                for pname, value in params.items():
                    if not of_type(value, NUM + BOOL):
                        raise ScenarioError(f"{self.path}: {where}.parameters.{pname} = {value!r} must be a number")
                    v = fmu.variables.get(pname)
                    if v is None or v.causality not in ("parameter", "input"):
                        valid = ", ".join(n for n, x in fmu.variables.items() if x.causality in ("parameter", "input"))
                        raise ScenarioError(f"{self.path}: {where}.parameters.{pname}: {fmu.md.modelName} has no "
                                            f"parameter or input '{pname}' (valid: {valid})")
                    valid = valid_fmi_values(v, value)
                    if valid:
                        raise ScenarioError(f"{self.path}: {where}.parameters.{pname} = {value!r}: {fmu.md.modelName}'s "
                                            f"'{pname}' is {'an' if v.type == 'Integer' else 'a'} {v.type} {v.causality}: give {valid}")
                indicators = self.indicators.get(name, {})
                out[name] = FMUComponent(name, fmu, params, indicators={k: int(d) for k, d in indicators.items()})
            else:
                out[name] = BlockComponent(name, self._block(spec["block"], where, params))
        return out

    def master(self, pool: dict | None = None) -> Master:
        comps = self.components(pool)
        try:
            if self.signals is not None:
                for i, ch in enumerate(self.checks):
                    for sig in check_signals(ch):
                        if sig not in self.signals:
                            raise ConfigError(f"checks[{i}] uses '{sig}', which record.signals does not record")
            if self.locate_components is not None:
                unknown = self.locate_components - set(comps)
                if unknown:
                    raise ConfigError(f"events.locate names no component {', '.join(sorted(unknown))} "
                                      f"(components: {', '.join(comps)})")
            return Master(comps, self.connections, self.step, record=self.signals, locate_events=self.locate_events,
                          locate=self.locate_components,
                          time_events=self.time_events, min_event_interval=self.min_interval,
                          coincidence_tol=self.coincidence, forward_derivatives=self.forward_derivatives)
        except ConfigError as err:
            raise ScenarioError(f"{self.path}: {err}") from None

    def run(self, pool: dict | None = None, progress=None) -> Result:
        master = self.master(pool)
        try:
            return master.run(self.start, self.stop, progress=progress)
        except ConfigError as err:
            raise ScenarioError(f"{self.path}: {err}") from None
        finally:
            for c in master.components.values():
                c.release() if pool is not None else c.close()

    # ------------------------------------------------------------ checks
    def evaluate(self, result: Result) -> list[CheckResult]:
        """The scenario's checks, and the record's own: every recorded input is the output that
        fed it (held since the previous sample on the sample before an event)."""
        checks = [evaluate_check(self.path, i, ch, result) for i, ch in enumerate(self.checks)]
        if result.connections:
            bad = result.connection_mismatch()
            detail = (f"all {len(result.connections)} connections match at {len(result.time)} samples" if bad is None
                      else f"{bad[1]} differs by {bad[2]:.3e} at t = {bad[0]:.12g} s")
            checks.append(CheckResult("record: every input is the output that fed it", bad is None, detail))
        return checks
