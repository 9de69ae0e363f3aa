"""Study files: parsing, validation and expansion into cases with stable ids.

A study file (TOML) lists blocks of cases, each a cross product of vehicles × cycles × targets ×
methods × starts (× seeds for the methods that draw random numbers), the settings of each method,
and named baselines: which case is the reference of which. See docs/studies.md for the format.
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser, packaged
    import tomli as tomllib

FORMAT = "hevcpp-study"
FORMAT_VERSION = 1

METHODS = ("rule", "bo", "dp", "tlm-tot", "tlm-rec", "tlst", "ecms", "aecms")
STRATEGY_METHODS = ("tlm-tot", "tlm-rec", "tlst", "ecms", "aecms")
TARGETS = ("fuel", "nox")
STARTS = ("cold", "hot")
MODELS = ("full", "quasi-static")


class _Field:
    """One setting: its type, default and the rule a value must meet (a readable error)."""

    def __init__(self, kind, default, check=None, rule=""):
        self.kind, self.default, self.check, self.rule = kind, default, check, rule

    def validate(self, where: str, value):
        if self.kind is float and isinstance(value, int) and not isinstance(value, bool):
            value = float(value)
        if not isinstance(value, self.kind) or (self.kind is int and isinstance(value, bool)):
            raise _error(where, f"must be {_kind_name(self.kind)} (got {value!r})")
        if self.check is not None and not self.check(value):
            raise _error(where, f"{self.rule} (got {value!r})")
        return value


def _kind_name(kind) -> str:
    names = {int: "an integer", float: "a number", bool: "true or false", str: "a string"}
    if isinstance(kind, tuple):
        return " or ".join(names[k] for k in kind)
    return names[kind]


_SEARCH = {
    "population": _Field(int, 40, lambda v: v >= 2, "must be >= 2"),
    "generations": _Field(int, 60, lambda v: v >= 0, "must be >= 0"),
    "max_seconds": _Field(float, None, lambda v: v > 0, "must be > 0"),
}
# The settings of each method: every key a case may carry, with its default (None: unset).
METHOD_SETTINGS: dict[str, dict[str, _Field]] = {
    "rule": {},
    "bo": {
        "population": _Field(int, 200, lambda v: v >= 2, "must be >= 2"),
        "generations": _Field(int, 500, lambda v: v >= 0, "must be >= 0"),
        "max_seconds": _SEARCH["max_seconds"],
        "seed_with_rule": _Field(bool, True),
        # DP's paths as first individuals and the balanced coordinate search before and after the
        # GA (hevcpp.benchmark_optimize's defaults, as hevsim optimize bo)
        "seed_with_dp": _Field(bool, True),
        "refine": _Field(bool, True),
    },
    "dp": {
        # the quasi-static model's grid (SOC × controls)
        "soc_points": _Field(int, 201, lambda v: v >= 3, "must be >= 3"),
        "control_points": _Field(int, 41, lambda v: v >= 3, "must be >= 3"),
        # the full model's (cold DP: SOC × engine temperature × controls; the series car weighs
        # control_points² transitions per node, hence the coarser grid)
        "cold_soc_points": _Field(int, 61, lambda v: v >= 3, "must be >= 3"),
        "cold_temperature_points": _Field(int, 16, lambda v: v >= 2, "must be >= 2"),
        "cold_control_points": _Field(int, 11, lambda v: v >= 3, "must be >= 3"),
    },
}
for _name in STRATEGY_METHODS:
    METHOD_SETTINGS[_name] = {
        "calibration": _Field(str, "none" if _name == "aecms" else "ga", lambda v: v in ("ga", "nlopt", "none"),
                              "must be 'ga', 'nlopt' or 'none'"),
        **_SEARCH,
        "max_evaluations": _Field(int, 600, lambda v: v >= 1, "must be >= 1"),
        "soc_window": _Field(float, 0.005, lambda v: 0 < v < 1, "must be in (0, 1)"),
    }


def _draws_random_numbers(method: str, settings: dict) -> bool:
    """Whether the method's result depends on a seed (then seeds multiply the cases)."""
    return method == "bo" or (method in STRATEGY_METHODS and settings.get("calibration") == "ga")


def _error(where: str, rule: str):
    from .. import _core

    return _core.InputError(f"{where}: {rule}")


# ---------------------------------------------------------------------------------------------- cases


@dataclass(frozen=True)
class Case:
    """One simulation or optimization of a study: ``definition`` is everything that decides its
    result (plain JSON data, the package version and the vehicle and cycle files' digests
    included); ``id`` is a hash of it. ``vehicle_file``/``cycle_file`` are where this machine
    finds the inputs; ``baselines`` maps each declared baseline's name to the id of its case."""

    id: str
    definition: dict
    vehicle_file: str
    cycle_file: str
    block: str
    baselines: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        d = self.definition
        parts = [d["vehicle"], d["cycle"], d["method"], d["start"]]
        if d.get("target"):
            parts.insert(2, d["target"])
        if "seed" in d:
            parts.append(f"seed {d['seed']}")
        return " / ".join(parts)

    def task(self, history: bool = True) -> dict:
        """What a worker needs to run the case: picklable plain data (``history``: return the
        time history too)."""
        return {"id": self.id, "definition": self.definition, "vehicle_file": self.vehicle_file,
                "cycle_file": self.cycle_file, "history": history}


def case_id(definition: dict) -> str:
    """A stable id: the SHA-256 of the definition's canonical JSON (sorted keys), 16 hex digits."""
    text = json.dumps(definition, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Study:
    """A parsed study file: its name, its source text (kept in the store), its cases in order,
    and whether the store keeps each case's time history (``[study] histories``, default true:
    ~170 kB a NEDC case; not part of a case's id)."""

    name: str
    description: str
    source: str
    path: str
    cases: tuple[Case, ...]
    histories: bool = True

    def __len__(self) -> int:
        return len(self.cases)

    def by_id(self) -> dict[str, Case]:
        return {c.id: c for c in self.cases}


# ---------------------------------------------------------------------------------------------- parsing

_TOP_KEYS = {"study", "settings", "cases", "baselines"}
_STUDY_KEYS = {"name", "description", "format", "format_version", "histories"}
_BLOCK_KEYS = {"name", "vehicles", "cycles", "methods", "targets", "starts", "seeds", "model", "hold_steps",
               "settings", "baselines"}
_BASELINE_KEYS = {"label", "vehicles", "method", "target", "model"}


def _check_keys(where: str, table: dict, allowed: set[str]) -> None:
    for key in table:
        if key not in allowed:
            raise _error(f"{where}.{key}" if where else key,
                         f"unknown key (allowed: {', '.join(sorted(allowed))})")


def _table(where: str, value) -> dict:
    if not isinstance(value, dict):
        raise _error(where, f"must be a table (got {value!r})")
    return value


def _string_list(where: str, value, allowed=None, required=True) -> list[str]:
    if isinstance(value, str):
        value = [value]
    if not isinstance(value, list) or (required and not value):
        raise _error(where, "must be a non-empty list of strings")
    for i, item in enumerate(value):
        if not isinstance(item, str) or not item:
            raise _error(f"{where}[{i}]", f"must be a non-empty string (got {item!r})")
        if allowed is not None and item not in allowed:
            raise _error(f"{where}[{i}]", f"must be one of {', '.join(allowed)} (got {item!r})")
    return value


def _settings(where: str, table, base: dict[str, dict]) -> dict[str, dict]:
    """Per-method settings over ``base``: {method: {key: value}}, every key checked."""
    out = {m: dict(s) for m, s in base.items()}
    for method, values in _table(where, table).items():
        if method not in METHOD_SETTINGS:
            raise _error(f"{where}.{method}", f"unknown method (allowed: {', '.join(METHODS)})")
        fields = METHOD_SETTINGS[method]
        for key, value in _table(f"{where}.{method}", values).items():
            if key not in fields:
                allowed = ", ".join(sorted(fields)) or "none"
                raise _error(f"{where}.{method}.{key}", f"unknown setting (allowed: {allowed})")
            out[method][key] = fields[key].validate(f"{where}.{method}.{key}", value)
    return out


def _default_settings() -> dict[str, dict]:
    return {m: {k: f.default for k, f in fields.items()} for m, fields in METHOD_SETTINGS.items()}


class _Inputs:
    """Resolves vehicle and cycle names (presets, or paths relative to the study file) once."""

    def __init__(self, base: Path, source: str):
        from .. import _core

        self._core, self.base, self.source = _core, base, source
        self._files: dict[tuple[str, str], tuple[str, str]] = {}
        self._architectures: dict[str, str] = {}

    def _resolve(self, kind: str, name: str, where: str) -> tuple[str, str]:
        key = (kind, name)
        if key not in self._files:
            looks_like_path = "/" in name or name.endswith((".json", ".csv"))
            candidate = self.base / name if looks_like_path and not Path(name).is_absolute() else Path(name)
            try:
                lookup = self._core.vehicle_path if kind == "vehicle" else self._core.cycle_path
                path = Path(lookup(str(candidate) if looks_like_path else name))
                digest = hashlib.sha256(path.read_bytes()).hexdigest()
            except (ValueError, OSError) as e:
                raise _error(where, f"{name!r}: no such {kind} preset or file ({e})") from None
            self._files[key] = (str(path), digest)
        return self._files[key]

    def vehicle(self, name: str, where: str) -> tuple[str, str, str]:
        path, digest = self._resolve("vehicle", name, where)
        if path not in self._architectures:
            self._architectures[path] = self._core.architecture_of(path).name
        return path, digest, self._architectures[path]

    def cycle(self, name: str, where: str) -> tuple[str, str]:
        return self._resolve("cycle", name, where)


def _block_cases(where: str, block: dict, settings: dict, inputs: _Inputs, version: str) -> list[tuple]:
    """The (definition, vehicle file, cycle file) of every case of one [[cases]] block."""
    vehicles = _string_list(f"{where}.vehicles", block.get("vehicles"))
    cycles = _string_list(f"{where}.cycles", block.get("cycles"))
    methods = _string_list(f"{where}.methods", block.get("methods"), METHODS)
    targets = _string_list(f"{where}.targets", block.get("targets", ["fuel"]), TARGETS)
    starts = _string_list(f"{where}.starts", block.get("starts", ["cold"]), STARTS)
    seeds = block.get("seeds", [0])
    if not isinstance(seeds, list) or not seeds or not all(isinstance(s, int) and not isinstance(s, bool)
                                                           and 0 <= s < 2**63 for s in seeds):
        raise _error(f"{where}.seeds", f"must be a non-empty list of integers >= 0 (got {seeds!r})")
    model = _Field(str, "full", lambda v: v in MODELS, "must be 'full' or 'quasi-static'").validate(
        f"{where}.model", block.get("model", "full"))
    hold = _Field(int, 1, lambda v: 1 <= v <= 3600, "must be in [1, 3600]").validate(
        f"{where}.hold_steps", block.get("hold_steps", 1))
    settings = _settings(f"{where}.settings", block.get("settings", {}), settings)
    out = []
    for vi, vehicle in enumerate(vehicles):
        vehicle_file, vehicle_digest, architecture = inputs.vehicle(vehicle, f"{where}.vehicles[{vi}]")
        for mi, method in enumerate(methods):
            if architecture == "conventional" and method != "rule":
                raise _error(f"{where}.methods[{mi}]",
                             f"{method}: {vehicle} is a conventional car: it has no controls (only 'rule')")
        for ci, cycle in enumerate(cycles):
            cycle_file, cycle_digest = inputs.cycle(cycle, f"{where}.cycles[{ci}]")
            for method in methods:
                s = {k: v for k, v in settings[method].items() if v is not None}
                random = _draws_random_numbers(method, s)
                for target in targets:
                    for start in starts:
                        for seed in (seeds if random else [None]):
                            d = {"format": "hevcpp-study-case", "version": version, "vehicle": vehicle,
                                 "vehicle_sha256": vehicle_digest, "architecture": architecture, "cycle": cycle,
                                 "cycle_sha256": cycle_digest, "method": method, "start": start,
                                 "target": None if method == "rule" else target,
                                 "model": model, "hold_steps": hold, "settings": s}
                            if architecture == "conventional":
                                # A conventional car runs its driving rules: no model or genome choice.
                                d["model"], d["hold_steps"] = "full", 1
                            if seed is not None:
                                d["seed"] = seed
                            out.append((d, vehicle_file, cycle_file))
    return out


def _baselines(path: str, data: dict, inputs: _Inputs) -> dict[str, dict]:
    out = {}
    for name, b in _table("baselines", data.get("baselines", {})).items():
        where = f"baselines.{name}"
        b = _table(where, b)
        _check_keys(where, b, _BASELINE_KEYS)
        vehicles = _table(f"{where}.vehicles", b.get("vehicles", {}))
        if not vehicles:
            raise _error(f"{where}.vehicles", "must map each case's vehicle to its baseline's vehicle")
        for v, ref in vehicles.items():
            if not isinstance(ref, str):
                raise _error(f"{where}.vehicles.{v}", f"must be a vehicle name (got {ref!r})")
        method = b.get("method", "rule")
        if method not in METHODS:
            raise _error(f"{where}.method", f"must be one of {', '.join(METHODS)} (got {method!r})")
        target = b.get("target", "fuel")
        if target not in TARGETS:
            raise _error(f"{where}.target", f"must be one of {', '.join(TARGETS)} (got {target!r})")
        model = b.get("model", "full")
        if model not in MODELS:
            raise _error(f"{where}.model", f"must be 'full' or 'quasi-static' (got {model!r})")
        label = b.get("label", name)
        if not isinstance(label, str):
            raise _error(f"{where}.label", f"must be a string (got {label!r})")
        out[name] = {"label": label, "vehicles": vehicles, "method": method,
                     "target": None if method == "rule" else target, "model": model}
    return out


def _link_baselines(path: str, blocks: list, baselines: dict, cases: list[tuple]) -> list[Case]:
    """Each case's baselines: the case of the mapped vehicle with the same cycle and start."""
    index: dict[tuple, str] = {}
    for d, *_ in cases:
        key = (d["vehicle"], d["cycle"], d["start"], d["method"], d["target"], d["model"])
        index.setdefault(key, case_id(d))
    out, seen = [], set()
    for (d, vehicle_file, cycle_file), (where, names) in zip(cases, blocks):
        cid = case_id(d)
        if cid in seen:  # the same computation listed twice: one case
            continue
        seen.add(cid)
        links = {}
        for name in names:
            b = baselines[name]
            ref_vehicle = b["vehicles"].get(d["vehicle"])
            if ref_vehicle is None:
                raise _error(f"{where}.baselines", f"{name}: names no baseline vehicle for {d['vehicle']!r} "
                                                   f"(add it to baselines.{name}.vehicles)")
            key = (ref_vehicle, d["cycle"], d["start"], b["method"], b["target"], b["model"])
            ref = index.get(key)
            if ref is None:
                raise _error(f"{where}.baselines", f"{name}: the study has no case {ref_vehicle} / {d['cycle']} / "
                                                   f"{b['method']} / {d['start']} to be the baseline of "
                                                   f"{d['vehicle']} (add it to a [[cases]] block)")
            if ref != cid:
                links[name] = ref
        out.append(Case(cid, d, vehicle_file, cycle_file, where, links))
    return out


def parse(text: str, path: str = "<study>", *, base: Path | None = None) -> Study:
    """A study from TOML text; ``path`` names it in errors, ``base`` resolves relative file names."""
    from .. import _core

    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise _core.InputError(f"{path}: TOML: {e}") from None
    try:
        return _parse(data, text, path, base or Path(path).parent)
    except _core.InputError as e:
        raise _core.InputError(f"{path}: {e}") from None


def _parse(data: dict, text: str, path: str, base: Path) -> Study:
    from .. import _core

    _check_keys("", data, _TOP_KEYS)
    head = _table("study", data.get("study", {}))
    _check_keys("study", head, _STUDY_KEYS)
    name = head.get("name", Path(path).stem)
    description = head.get("description", "")
    if not isinstance(name, str) or not name:
        raise _error("study.name", f"must be a non-empty string (got {name!r})")
    if not isinstance(description, str):
        raise _error("study.description", f"must be a string (got {description!r})")
    histories = head.get("histories", True)
    if not isinstance(histories, bool):
        raise _error("study.histories", f"must be true or false (got {histories!r})")
    if head.get("format", FORMAT) != FORMAT:
        raise _error("study.format", f"must be {FORMAT!r} (got {head['format']!r})")
    if head.get("format_version", FORMAT_VERSION) != FORMAT_VERSION:
        raise _error("study.format_version", f"must be {FORMAT_VERSION} (got {head['format_version']!r})")
    settings = _settings("settings", data.get("settings", {}), _default_settings())
    inputs = _Inputs(base, path)
    baselines = _baselines(path, data, inputs)
    blocks = data.get("cases")
    if not isinstance(blocks, list) or not blocks:
        raise _error("cases", "the study needs at least one [[cases]] block")
    cases, owners = [], []
    for i, block in enumerate(blocks):
        where = f"cases[{i}]"
        block = _table(where, block)
        _check_keys(where, block, _BLOCK_KEYS)
        names = _string_list(f"{where}.baselines", block.get("baselines", []), required=False)
        for j, n in enumerate(names):
            if n not in baselines:
                known = ", ".join(sorted(baselines)) or "none declared"
                raise _error(f"{where}.baselines[{j}]", f"{n!r}: no such [baselines.{n}] (known: {known})")
        expanded = _block_cases(where, block, settings, inputs, _core.__version__)
        cases += expanded
        owners += [(where, names)] * len(expanded)
    return Study(name, description, text, path, tuple(_link_baselines(path, owners, baselines, cases)), histories)


def load(path: str | PathLike) -> Study:
    """Reads a study file (TOML)."""
    from .. import _core

    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise _core.InputError(f"{p}: cannot read the study file ({e})") from None
    return parse(text, str(p), base=p.parent)
