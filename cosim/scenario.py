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
    [components.NAME]   fmu = "ModelName" | block = "path/file.py:Class", parameters = {...}
    connections = ["plant.x -> controller.x", ...]
    [record]        signals = ["component.variable", ...]
    [[plots]]       file, title, x ("time" or a signal), y = [signals], styles, labels, logy
    [[checks]]      name, kind (bound | impact_times | at_impacts | events | conservation | reference), ...
    [variants.NAME] tables that replace or extend the above: `cosim run --variant NAME`
    base = "other.toml"   (first line) this file's tables replace or extend those of other.toml
                    (a path relative to this file; its variants are not inherited; files the
                    tables name, such as a reference's, are found next to this file)

Every error names the file, the key and what would be valid.
"""
from __future__ import annotations

import copy
import importlib.util
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .block import Block
from .build import ROOT, find_fmu
from .components import BlockComponent, FMUComponent
from .contract import EventKind
from .fmu import FMU
from .errors import read_toml
from .master import Connection, ConfigError, Master, Result


TOP_KEYS = {"base", "scenario", "time", "events", "components", "connections", "record", "plots", "checks", "variants"}
SCENARIO_KEYS = {"title", "paper", "equations", "figure", "description"}
TIME_KEYS = {"start", "stop", "step"}
EVENT_KEYS = {"locate", "time_events", "coincidence", "min_interval", "indicators", "forward_derivatives"}
STR, NUM, INT, BOOL = (str,), (int, float), (int,), (bool,)
LIST_STR, LIST_NUM = "list of strings", "list of numbers"
PLOT_SCHEMA = {"file": STR, "title": STR, "x": (str, list), "y": LIST_STR, "styles": LIST_STR, "labels": LIST_STR,
               "xlabel": STR, "ylabel": STR, "equal": BOOL, "logy": BOOL, "circle": NUM, "impact_map": STR}
WINDOW = {"after": NUM, "before": NUM}
CHECK_SCHEMA = {   # kind -> (keys and types, required keys, at least one of)
    "bound": ({"signal": STR, "min": NUM, "max": NUM, "abs": BOOL, "between_events": BOOL, **WINDOW},
              {"signal"}, {"min", "max"}),
    "impact_times": ({"component": STR, "from_impact": INT, "rule": STR, "tol": NUM, "count": INT, "min_count": INT,
                      "times": LIST_NUM, "interval": NUM}, {"component"}, {"rule", "count", "min_count", "times", "interval"}),
    "at_impacts": ({"signal": STR, "component": STR, "from_impact": INT, "value": NUM, "values": LIST_NUM, "tol": NUM},
                   {"signal"}, {"value", "values"}),
    "events": ({"component": STR, "event": STR, "contact": STR, "min": INT, "max": INT, **WINDOW}, set(),
               {"min", "max"}),
    "conservation": ({"signal": STR, "rtol": NUM, **WINDOW}, {"signal", "rtol"}, set()),
    "reference": ({"file": STR, "signals": LIST_STR, "tol": NUM, "time_tol": NUM, **WINDOW}, {"file", "signals", "tol"},
                  set()),
}


def _of_type(value, types) -> bool:
    if types == LIST_STR:
        return isinstance(value, list) and all(isinstance(v, str) for v in value)
    if types == LIST_NUM:
        return isinstance(value, list) and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    if isinstance(value, bool) and bool not in types:
        return False
    return isinstance(value, types)


def _valid_values(v, value) -> str | None:
    """None if `value` fits the FMI type of the FMU variable `v`, else what would. Integers may come
    as integral floats and Booleans as 0 or 1, since `--set` passes every value as a float."""
    if v.type == "Boolean" and not (isinstance(value, bool) or value in (0, 1)):
        return "true or false"
    if v.type == "Integer" and (isinstance(value, bool) or not (isinstance(value, int) or float(value).is_integer())):
        bounds = ", ".join(f"{k} {b}" for k, b in (("min", v.min), ("max", v.max)) if b is not None)
        return f"an integer{f' ({bounds})' if bounds else ''}"
    return None


def _type_name(types) -> str:
    return types if isinstance(types, str) else " or ".join(t.__name__ for t in types)


def _validate(table, schema: dict, required: set, one_of: set, where: str, path) -> dict:
    """A table's keys and value types against its schema; the error names the key and the fix."""
    if not isinstance(table, dict):
        raise ScenarioError(f"{path}: {where} must be a table")
    _keys(table, set(schema) | {"name", "kind"} if "kind" in table else set(schema), where, path)
    for key, value in table.items():
        if key in schema and not _of_type(value, schema[key]):
            raise ScenarioError(f"{path}: '{where}.{key}' = {value!r} must be of type {_type_name(schema[key])}")
    for key in sorted(required):
        if key not in table:
            raise ScenarioError(f"{path}: '{where}.{key}' is required")
    if one_of and not one_of & set(table):
        raise ScenarioError(f"{path}: {where} says nothing to check: give one of {', '.join(sorted(one_of))}")
    return table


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


class ScenarioError(ValueError):
    """A scenario that cannot run; the message names the file, the key and the fix."""


def _keys(table, allowed, where, path):
    if not isinstance(table, dict):
        raise ScenarioError(f"{path}: [{where}] must be a table")
    for k in table:
        if k not in allowed:
            name = f"{where}.{k}" if where else k
            raise ScenarioError(f"{path}: unknown key '{name}' (valid keys: {', '.join(sorted(allowed))})")


def _typed(table, key, types, where, path, default=None, required=False):
    if key not in table:
        if required:
            raise ScenarioError(f"{path}: '{where}.{key}' is required")
        return default
    value = table[key]
    if isinstance(value, bool) and bool not in types or not isinstance(value, types):
        names = " or ".join(t.__name__ for t in types)
        raise ScenarioError(f"{path}: '{where}.{key}' = {value!r} must be of type {names}")
    return value


NUMBER = (int, float)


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
    _keys(data, TOP_KEYS, "", path)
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


@dataclass
class CheckResult:
    name: str
    passed: bool
    detail: str

    def __str__(self):
        return f"{'PASS' if self.passed else 'FAIL'}  {self.name}: {self.detail}"


class Scenario:
    def __init__(self, path: str | Path, variant: str | None = None, overrides: dict | None = None,
                 locate_events: bool | None = None):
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
            _keys(data, TOP_KEYS - {"variants", "base"}, "", self.path)
        self.variants = list(variants)
        self.variant = variant
        self.data = data
        p = self.path
        self.info = data.get("scenario", {})
        _keys(self.info, SCENARIO_KEYS, "scenario", p)
        for key in ("title", "paper"):
            _typed(self.info, key, (str,), "scenario", p, required=True)
        t = data.get("time", {})
        _keys(t, TIME_KEYS, "time", p)
        self.start = float(_typed(t, "start", NUMBER, "time", p, 0.0))
        self.stop = float(_typed(t, "stop", NUMBER, "time", p, required=True))
        self.step = float(_typed(t, "step", NUMBER, "time", p, required=True))
        if not (math.isfinite(self.start) and math.isfinite(self.stop)):
            raise ScenarioError(f"{p}: time.start and time.stop must be finite numbers of seconds")
        if not self.stop > self.start:
            raise ScenarioError(f"{p}: time.stop = {self.stop} must be after time.start = {self.start}")
        if not self.step > 0:
            raise ScenarioError(f"{p}: time.step = {self.step} must be > 0")
        ev = data.get("events", {})
        _keys(ev, EVENT_KEYS, "events", p)
        locate = _typed(ev, "locate", (bool, list), "events", p, True)
        self.locate_events = bool(locate)
        self.locate_components = set(locate) if isinstance(locate, list) else None
        if locate_events is not None:
            self.locate_events = locate_events
        self.time_events = bool(_typed(ev, "time_events", (bool,), "events", p, True))
        if locate_events is False:
            self.time_events = False   # a fixed grid: no event of any kind is a communication point
        self.coincidence = float(_typed(ev, "coincidence", NUMBER, "events", p, 1e-9))
        self.min_interval = float(_typed(ev, "min_interval", NUMBER, "events", p, 0.0))
        self.forward_derivatives = bool(_typed(ev, "forward_derivatives", (bool,), "events", p, True))
        self.indicators = _typed(ev, "indicators", (dict,), "events", p, {})
        comps = data.get("components")
        for name, table in self.indicators.items():
            if not isinstance(table, dict) or not all(_of_type(d, NUM) and d in (-1, 0, 1) for d in table.values()):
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
            _validate(spec, {"fmu": STR, "block": STR, "parameters": (dict,)}, set(), set(), where, p)
            if ("fmu" in spec) == ("block" in spec):
                raise ScenarioError(f"{p}: '{where}' needs exactly one of 'fmu' (a model name in fmus/ or a path) "
                                    f"or 'block' ('path/file.py:Class')")
            params = dict(_typed(spec, "parameters", (dict,), where, p, {}))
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
            key = f"connections[{i}]"
            if not isinstance(c, str) or "->" not in c:
                raise ScenarioError(f"{p}: {key} = {c!r} must look like \"plant.x -> controller.x\"")
            src, dst = (s.strip() for s in c.split("->", 1))
            self.connections.append(Connection(src, dst, key))
        rec = data.get("record", {})
        _keys(rec, {"signals"}, "record", p)
        self.signals = _typed(rec, "signals", (list,), "record", p, None)
        if self.signals is not None and not _of_type(self.signals, LIST_STR):
            raise ScenarioError(f"{p}: record.signals must be a list of \"component.variable\" strings")
        self.plots = data.get("plots", [])
        if not isinstance(self.plots, list):
            raise ScenarioError(f"{p}: 'plots' must be a list of [[plots]] tables")
        for i, pl in enumerate(self.plots):
            _validate(pl, PLOT_SCHEMA, {"file", "y"}, set(), f"plots[{i}]", p)
            for key in ("styles", "labels") + (("x",) if isinstance(pl.get("x"), list) else ()):
                if key in pl and len(pl[key]) != len(pl["y"]):
                    raise ScenarioError(f"{p}: plots[{i}].{key} has {len(pl[key])} entries, y has {len(pl['y'])}")
        self.checks = data.get("checks", [])
        if not isinstance(self.checks, list):
            raise ScenarioError(f"{p}: 'checks' must be a list of [[checks]] tables")
        for i, ch in enumerate(self.checks):
            where = f"checks[{i}]"
            if not isinstance(ch, dict):
                raise ScenarioError(f"{p}: {where} must be a table")
            kind = _typed(ch, "kind", (str,), where, p, required=True)
            if kind not in CHECK_SCHEMA:
                raise ScenarioError(f"{p}: {where}.kind = {kind!r} (valid: {', '.join(CHECK_SCHEMA)})")
            schema, required, one_of = CHECK_SCHEMA[kind]
            _validate(ch, schema, required, one_of, where, p)
            if "rule" in ch and ch["rule"] != "integers":
                raise ScenarioError(f"{p}: {where}.rule = {ch['rule']!r} (valid: 'integers')")
            if "component" in ch and ch["component"] not in comps:
                raise ScenarioError(f"{p}: {where}.component = {ch['component']!r}: no such component "
                                    f"(components: {', '.join(comps)})")
            ev_kind = ch.get("event")
            if ev_kind is not None and ev_kind not in set(EventKind):
                raise ScenarioError(f"{p}: {where}.event = {ev_kind!r} (valid: {', '.join(map(repr, EventKind))}; "
                                    f"'contact' names the contact, or the indicator of a crossing)")

    # ------------------------------------------------------------ building and running
    def _fmu_path(self, name: str, where: str) -> Path:
        path, known = find_fmu(name, self.path.parent)
        if path is not None:
            return path
        raise ScenarioError(f"{self.path}: {where}.fmu = {name!r}: no such FMU (known: {known})")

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
                path = self._fmu_path(spec["fmu"], where)
                key = (str(path.resolve()), name)
                fmu = pool.get(key) if pool is not None else None
                if fmu is None:
                    fmu = FMU(path, instance_name=name)
                    if pool is not None:
                        pool[key] = fmu
                for pname, value in params.items():
                    if not _of_type(value, NUM + BOOL):
                        raise ScenarioError(f"{self.path}: {where}.parameters.{pname} = {value!r} must be a number")
                    v = fmu.variables.get(pname)
                    if v is None or v.causality not in ("parameter", "input"):
                        valid = ", ".join(n for n, x in fmu.variables.items() if x.causality in ("parameter", "input"))
                        raise ScenarioError(f"{self.path}: {where}.parameters.{pname}: {fmu.md.modelName} has no "
                                            f"parameter or input '{pname}' (valid: {valid})")
                    valid = _valid_values(v, value)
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
                    for sig in [ch["signal"]] if "signal" in ch else ch.get("signals", []):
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
        checks = [_check(self.path, i, ch, result) for i, ch in enumerate(self.checks)]
        if result.connections:
            bad = result.connection_mismatch()
            detail = (f"all {len(result.connections)} connections match at {len(result.time)} samples" if bad is None
                      else f"{bad[1]} differs by {bad[2]:.3e} at t = {bad[0]:.12g} s")
            checks.append(CheckResult("record: every input is the output that fed it", bad is None, detail))
        return checks


def _window(ch, result: Result, keep=None):
    t = result.time
    mask = np.ones_like(t, dtype=bool) if keep is None else keep.copy()
    if "after" in ch:
        mask &= t >= ch["after"]
    if "before" in ch:
        mask &= t <= ch["before"]
    return mask


def _signal(path, where, result, name):
    try:
        return result[name]
    except KeyError:
        raise ScenarioError(f"{path}: {where}: signal '{name}' is not recorded (recorded: {', '.join(result.names)})") from None


def _check(path, i, ch, result: Result) -> CheckResult:
    for sig in [ch["signal"]] if "signal" in ch else ch.get("signals", []):
        y = _signal(path, f"checks[{i}]", result, sig)
        if not np.all(np.isfinite(y[_window(ch, result)])):
            return CheckResult(ch.get("name", ch["kind"]), False, f"{sig} is not finite in the window")
    return _evaluate(path, i, ch, result)


def _evaluate(path, i, ch, result: Result) -> CheckResult:
    where = f"checks[{i}]"
    kind = ch["kind"]
    name = ch.get("name", f"{kind} #{i}")
    post = result.side != -1 if result.side is not None else None
    if kind == "bound":
        y = _signal(path, where, result, ch["signal"])
        m = _window(ch, result, result.side == 0 if ch.get("between_events") else post)
        if not m.any():
            return CheckResult(name, False, "no sample in the window")
        y = np.abs(y[m]) if ch.get("abs", False) else y[m]
        ok, parts = True, []
        if "max" in ch:
            ok &= bool(y.max() <= ch["max"])
            parts.append(f"max {y.max():.3e} (bound {ch['max']:g})")
        if "min" in ch:
            ok &= bool(y.min() >= ch["min"])
            parts.append(f"min {y.min():.3e} (bound {ch['min']:g})")
        return CheckResult(name, ok, ", ".join(parts) + f" over {m.sum()} samples")
    if kind == "impact_times":
        comp = ch["component"]
        times = np.array(result.event_times(comp, EventKind.IMPACT))   # one per instant
        k0 = int(ch.get("from_impact", 1)) - 1
        sel = times[k0:]
        ok, parts = True, [f"{len(times)} impacts"]
        if "count" in ch:
            ok &= len(times) == ch["count"]
            parts.append(f"expected {ch['count']}")
        if "min_count" in ch:
            ok &= len(times) >= ch["min_count"]
            parts.append(f"at least {ch['min_count']}")
        tol = float(ch.get("tol", 1e-9))
        if ch.get("rule") == "integers":
            dev = np.abs(sel - np.round(sel)).max() if len(sel) else math.inf
            ok &= bool(dev <= tol)
            parts.append(f"max distance to an integer from impact {k0 + 1} on: {dev:.3e} (tol {tol:g})")
        elif "times" in ch:
            exp = np.asarray(ch["times"], dtype=float)
            n = min(len(exp), len(sel))
            dev = np.abs(sel[:n] - exp[:n]).max() if n else math.inf
            ok &= n == len(exp) and bool(dev <= tol)
            parts.append(f"max deviation {dev:.3e} from {len(exp)} given times (tol {tol:g})")
        if "interval" in ch:
            gaps = np.diff(sel)
            dev = np.abs(gaps - ch["interval"]).max() if len(gaps) else math.inf
            ok &= bool(dev <= tol)
            parts.append(f"max deviation of the intervals from impact {k0 + 1} on from {ch['interval']:g}: {dev:.3e} (tol {tol:g})")
        return CheckResult(name, bool(ok), ", ".join(parts))
    if kind == "at_impacts":
        comp = ch.get("component", ch["signal"].split(".")[0])
        y = _signal(path, where, result, ch["signal"])
        vals = [y[row] for _, row in result.at_events(comp, EventKind.IMPACT)[int(ch.get("from_impact", 1)) - 1:]]
        if not vals:
            return CheckResult(name, False, "no located impact")
        tol = float(ch.get("tol", 1e-9))
        if "values" in ch:       # one expected value per impact, and at least as many impacts
            expected = np.asarray(ch["values"], dtype=float)
            n = min(len(expected), len(vals))
            dev = float(np.max(np.abs(np.array(vals[:n]) - expected[:n])))
            return CheckResult(name, n == len(expected) and dev <= tol,
                               f"{n} of {len(expected)} impacts, max deviation {dev:.3e} (tol {tol:g})")
        dev = float(np.max(np.abs(np.array(vals) - ch["value"])))
        return CheckResult(name, dev <= tol, f"{len(vals)} impacts, max |{ch['signal']} - {ch['value']:g}| = {dev:.3e} "
                                            f"(tol {tol:g})")
    if kind == "events":
        sel = [e for e in result.events if ch.get("component", e.component) == e.component
               and ch.get("event", e.kind) == e.kind and ch.get("contact", e.contact) == e.contact
               and ch.get("after", -math.inf) <= e.t <= ch.get("before", math.inf)]
        ok = len(sel) >= ch.get("min", 0) and len(sel) <= ch.get("max", math.inf)
        return CheckResult(name, ok, f"{len(sel)} events (min {ch.get('min', 0)}, max {ch.get('max', 'none')})")
    if kind == "conservation":
        y = _signal(path, where, result, ch["signal"])[_window(ch, result, post)]
        if len(y) < 2:
            return CheckResult(name, False, "fewer than two samples in the window")
        ref = max(abs(y[0]), 1e-300)
        drift = np.ptp(y) / ref
        return CheckResult(name, bool(drift <= ch["rtol"]), f"relative variation {drift:.3e} (rtol {ch['rtol']:g})")
    if kind == "reference":
        return _tube(path, where, name, ch, result)
    raise ScenarioError(f"{path}: {where}.kind = {kind!r}")


def _tube(path, where, name, ch, result: Result) -> CheckResult:
    """Each recorded value must lie within `tol` of the reference's range over [t - time_tol,
    t + time_tol]: event times may jitter, so a pointwise comparison would be wrong."""
    file = Path(path).parent / ch["file"]
    if not file.exists():
        raise ScenarioError(f"{path}: {where}.file = {ch['file']!r}: no such file next to the scenario")
    ref = np.genfromtxt(file, delimiter=",", names=True, deletechars="")
    tr = ref["time"]
    dt, tol = float(ch.get("time_tol", 1e-6)), float(ch["tol"])
    mask = _window(ch, result, result.side != -1 if result.side is not None else None)
    if not mask.any():
        return CheckResult(name, False, "no sample in the window")
    t = result.time[mask]
    lo_i, hi_i = np.searchsorted(tr, t - dt), np.searchsorted(tr, t + dt, side="right")
    worst, where_worst = 0.0, None
    for sig in ch["signals"]:
        if sig not in ref.dtype.names:
            raise ScenarioError(f"{path}: {where}.signals: '{sig}' is not a column of {file.name}")
        v, yr = _signal(path, where, result, sig)[mask], ref[sig]
        # the reference's range over [t - dt, t + dt]: its samples inside and its values at the ends
        lo = np.minimum(np.interp(t - dt, tr, yr), np.interp(t + dt, tr, yr))
        hi = np.maximum(np.interp(t - dt, tr, yr), np.interp(t + dt, tr, yr))
        for k in np.flatnonzero(hi_i > lo_i):
            seg = yr[lo_i[k]:hi_i[k]]
            lo[k], hi[k] = min(lo[k], seg.min()), max(hi[k], seg.max())
        excess = np.maximum(np.maximum(lo - v, v - hi), 0.0)
        k = int(np.argmax(excess))
        if not excess[k] <= worst:
            worst, where_worst = float(excess[k]), (sig, t[k])
    ok = worst <= tol
    detail = f"largest excursion outside the tube {worst:.3e} (tol {tol:g}, time tolerance {dt:g} s)"
    if where_worst:
        detail += f" at {where_worst[0]}, t = {where_worst[1]:.6g}"
    return CheckResult(name, bool(ok), detail)
