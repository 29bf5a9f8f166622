"""Sweep files: load, validate and expand into cases.

A sweep file (see the README for the full reference)::

    name: paper                    # [A-Za-z0-9_-]+ ; the dataset goes to data/<name>/
    samples: {planar: 720, spatial: 642, sections: 360}
    parallel: {workers: 2, backend: loky, address: null, batch_size: 25}
    sweep:                         # cartesian product, applied to every system
      mu: [[0.5, 0.5], [0.3, 0.7]]
      policy: [class_B, class_C]
      robots.0.q_deg.1: {linspace: [-150, -30, 13]}
    defaults: {...}                # merged under every system
    systems:
      case-I: {..., sweep: {mu: [[0.5, 0.5]]}}   # per-system override of global axes
    report: {figures: [...]}       # kept raw, validated lightly

:func:`load_sweep` validates the whole file, including every expanded case (so that
``validate`` catches a bad combination); only mechanical failures (a singular arm) are left to
the run. Expansion order is deterministic: systems in file order, then the cartesian product
of the axes in order (the last axis varies fastest).
"""
from __future__ import annotations

import bisect
import hashlib
import itertools
import math
import json
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from pipeline.config.system import (
    OPTION_KEYS,
    SYSTEM_KEYS,
    check_choice,
    check_mapping,
    check_number,
    describe,
    merge_defaults,
    plain_copy,
    BUILTIN_DEFAULTS,
    resolve_case,
)
from pipeline.errors import ConfigError, InputError
from pipeline.mechanics.spec import CaseSpec, POLICIES

SCHEMA_VERSION = "1"
TOP_KEYS = ("name", "samples", "parallel", "sweep", "defaults", "systems", "report")
SAMPLE_KEYS = ("planar", "spatial", "sections")
PARALLEL_KEYS = ("workers", "backend", "address", "batch_size")
BACKENDS = ("loky", "threading", "dask")
NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")
#: axis value kinds, each one column type in the cases table
AXIS_KINDS = ("double", "list", "string")


@dataclass(frozen=True)
class Samples:
    """Boundary sample counts (see :mod:`pipeline.mechanics.directions`)."""

    planar: int = 720
    spatial: int = 0
    sections: int = 0

    def to_dict(self) -> dict:
        return {"planar": self.planar, "spatial": self.spatial, "sections": self.sections}


@dataclass(frozen=True)
class ParallelConfig:
    """How to run: ``workers`` processes on ``backend``; ``batch_size`` cases per part file."""

    workers: int = 2
    backend: str = "loky"
    address: str | None = None
    batch_size: int = 25


@dataclass(frozen=True)
class Axis:
    """One sweep axis: a key (option name or dotted path) and its values."""

    key: str
    values: tuple
    kind: str  # one of AXIS_KINDS


@dataclass(frozen=True)
class SystemEntry:
    """One system: its merged dict (defaults applied, ``sweep`` removed) and its axes."""

    name: str
    system: dict
    axes: tuple[Axis, ...]


@dataclass(frozen=True)
class PlannedCase:
    """One expanded, resolved case in sweep order."""

    index: int
    system: str
    axis_values: dict
    spec: CaseSpec
    case_id: str


@dataclass
class SweepConfig:
    """A validated sweep file."""

    name: str
    samples: Samples
    parallel: ParallelConfig
    sweep: dict[str, Axis]
    systems: dict[str, SystemEntry]
    report: dict
    source: str = "<config>"
    text: str = ""
    cases: Sequence[PlannedCase] = field(default=(), repr=False)   # PlannedCases once planned

    @property
    def axis_kinds(self) -> dict[str, str]:
        """Every axis key used by any system (global first, in order) -> its kind."""
        kinds: dict[str, str] = {}
        for axis in itertools.chain(self.sweep.values(),
                                    *(s.axes for s in self.systems.values())):
            kinds.setdefault(axis.key, axis.kind)
        return kinds

    def resolved(self) -> dict:
        """The config after defaults and axis expansion, as JSON-able data (for provenance)."""
        return {
            "name": self.name, "schema_version": SCHEMA_VERSION,
            "samples": self.samples.to_dict(),
            "parallel": {"batch_size": self.parallel.batch_size},
            "sweep": {k: list(a.values) for k, a in self.sweep.items()},
            "systems": {n: {"system": s.system, "sweep": {a.key: list(a.values) for a in s.axes}}
                        for n, s in self.systems.items()},
            "report": self.report,
        }


# ---------------------------------------------------------------------------------- YAML

class _UniqueKeyLoader(yaml.SafeLoader):
    """A safe loader that refuses duplicate mapping keys (PyYAML silently keeps the last)."""


def _construct_mapping(loader: yaml.SafeLoader, node: yaml.MappingNode, deep: bool = False):
    loader.flatten_mapping(node)
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=True)
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark)
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _construct_mapping)


def parse_yaml(text: str, *, source: str) -> dict:
    """Parse ``text`` into a mapping, or raise ConfigError for syntax errors / empty files."""
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise ConfigError("", f"YAML syntax error{where}: {problem}",
                          expected="a valid YAML mapping", source=source) from None
    if data is None:
        raise ConfigError("", "the file is empty", expected="a mapping with at least "
                          "'name' and 'systems'", source=source)
    return check_mapping(data, "", source=source)


# ---------------------------------------------------------------------------------- sections

def _int(value: object, key: str, *, source: str, lower: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lower:
        raise ConfigError(key, f"got {describe(value)}", expected=f"an integer >= {lower}",
                          source=source, got=value)
    return int(value)


def _name(value: object, source: str) -> str:
    if not isinstance(value, str) or not NAME_RE.match(value):
        raise ConfigError("name", f"unsafe or empty dataset name {describe(value)}",
                          expected="letters, digits, '-' and '_' only (it names data/<name>/)",
                          source=source, got=value)
    return value


def _samples(value: object, source: str) -> Samples:
    d = check_mapping({} if value is None else value, "samples", source=source,
                      allowed=SAMPLE_KEYS)
    ints = {k: _int(v, f"samples.{k}", source=source, lower=0) for k, v in d.items()}
    return Samples(**ints)


def _parallel(value: object, source: str) -> ParallelConfig:
    d = check_mapping({} if value is None else value, "parallel", source=source,
                      allowed=PARALLEL_KEYS)
    out = ParallelConfig()
    workers = _int(d.get("workers", out.workers), "parallel.workers", source=source, lower=1)
    batch = _int(d.get("batch_size", out.batch_size), "parallel.batch_size", source=source,
                 lower=1)
    backend = check_choice(d.get("backend", out.backend), "parallel.backend", BACKENDS,
                           source=source)
    address = d.get("address")
    if address is not None and not isinstance(address, str):
        raise ConfigError("parallel.address", f"got {describe(address)}",
                          expected="null or a dask scheduler address like tcp://host:8786",
                          source=source, got=address)
    return ParallelConfig(workers=workers, backend=backend, address=address, batch_size=batch)


# ---------------------------------------------------------------------------------- axes

def _axis_values(value: object, key: str, source: str) -> list:
    """An axis: a non-empty list of distinct values, or ``{linspace: [start, stop, num]}``."""
    if isinstance(value, Mapping):
        check_mapping(value, key, source=source, allowed=("linspace",), required=("linspace",))
        spec = value["linspace"]
        lkey = f"{key}.linspace"
        if not isinstance(spec, list) or len(spec) != 3:
            raise ConfigError(lkey, f"got {describe(spec)}", expected="[start, stop, num]",
                              source=source, got=spec)
        start = check_number(spec[0], f"{lkey}.0", source=source)
        stop = check_number(spec[1], f"{lkey}.1", source=source)
        num = _int(spec[2], f"{lkey}.2", source=source, lower=1)
        import numpy as np  # here: keeps `validate` and error paths fast to start

        return [float(x) for x in np.linspace(start, stop, num)]
    if not isinstance(value, list) or not value:
        raise ConfigError(key, f"got {describe(value)}",
                          expected="a non-empty list of values or {linspace: [start, stop, num]}",
                          source=source, got=value)
    return list(value)


def _check_distinct(values: Sequence, key: str, source: str) -> None:
    seen: dict[str, int] = {}
    for i, v in enumerate(values):
        text = json.dumps(v, sort_keys=True, default=str)
        if text in seen:
            raise ConfigError(f"{key}.{i}", f"duplicate of entry {seen[text]} ({text})",
                              expected="distinct axis values", source=source, got=v)
        seen[text] = i


def _value_kind(v: object) -> str | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return "double"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                   for x in v):
        return "list"
    return None


def _axis_kind(values: Sequence, key: str, source: str) -> str:
    """The one column type of an axis; ``class_b_pusher`` values are always strings."""
    if key.split(".")[-1] == "class_b_pusher":
        return "string"
    kinds = {_value_kind(v) for v in values}
    if len(kinds) != 1 or None in kinds:
        raise ConfigError(key, f"values {describe(list(values))} mix types",
                          expected="all numbers, all lists of numbers, or all strings",
                          source=source, got=list(values))
    return kinds.pop()


def _check_mu_axis(values: Sequence, key: str, source: str) -> None:
    for i, v in enumerate(values):
        if not isinstance(v, list):
            raise ConfigError(f"{key}.{i}", f"got {describe(v)}",
                              expected="a list with one friction coefficient per robot, "
                                       "e.g. mu: [[0.5, 0.5], [0.3, 0.7]]",
                              source=source, got=v)


def _axis(key: object, value: object, *, prefix: str, source: str) -> Axis:
    akey = f"{prefix}.{key}"
    if not isinstance(key, str) or not key:
        raise ConfigError(akey, "axis key must be a non-empty string", source=source)
    if "." not in key and key not in OPTION_KEYS:
        raise ConfigError(akey, "unknown sweep axis", choices=OPTION_KEYS,
                          expected="an option key or a dotted path such as robots.0.q_deg.1",
                          source=source, got=key)
    values = _axis_values(value, akey, source)
    if key == "mu":
        _check_mu_axis(values, akey, source)
    _check_distinct(values, akey, source)
    if key.split(".")[-1] == "class_b_pusher":
        values = [str(v) if isinstance(v, int) and not isinstance(v, bool) else v
                  for v in values]
    return Axis(key=key, values=tuple(values), kind=_axis_kind(values, akey, source))


def _axes(value: object, *, prefix: str, source: str) -> dict[str, Axis | None]:
    """Parse a ``sweep`` mapping; a ``null`` axis (per-system only) removes a global axis."""
    d = check_mapping({} if value is None else value, prefix, source=source)
    out: dict[str, Axis | None] = {}
    for k, v in d.items():
        if v is None and prefix != "sweep":
            out[k] = None
        else:
            out[k] = _axis(k, v, prefix=prefix, source=source)
    return out


# ---------------------------------------------------------------------------------- paths

def _walk(system: Mapping, path: str) -> tuple[object, object]:
    """Return ``(container, last_segment)`` for a dotted path, or raise LookupError(message,
    choices) describing where the path leaves the system."""
    parts = path.split(".")
    node: object = system
    for depth, seg in enumerate(parts):
        where = ".".join(parts[:depth]) or "<system>"
        if isinstance(node, Mapping):
            if seg not in node:
                raise LookupError(f"'{seg}' is not a key of {where}", [str(k) for k in node],
                                  seg)
            key: object = seg
        elif isinstance(node, list):
            if not seg.isdigit() or int(seg) >= len(node):
                raise LookupError(f"'{seg}' is not an index of {where} "
                                  f"(a list of {len(node)})", [str(i) for i in range(len(node))],
                                  seg)
            key = int(seg)
        else:
            raise LookupError(f"{where} is {describe(node)}, not a mapping or list", None, seg)
        if depth == len(parts) - 1:
            return node, key
        node = node[key]  # type: ignore[index]
    raise AssertionError("unreachable")


def _check_path(system: Mapping, axis: Axis, *, key: str, system_name: str,
                source: str) -> None:
    """A dotted axis must point at an existing key / list index (option keys always do)."""
    if axis.key in OPTION_KEYS:
        return
    if axis.key.split(".")[0] == "name":
        raise ConfigError(key, "the system name cannot be swept", source=source)
    try:
        _walk(system, axis.key)
    except LookupError as exc:
        message, choices, segment = exc.args
        raise ConfigError(key, f"path into nothing in system '{system_name}': {message}",
                          expected="a path to a value written in the system or its defaults "
                                   "(write optional lists such as links.com out to sweep them)",
                          choices=choices, source=source, got=segment) from None


def apply_axis(case: dict, key: str, value: object) -> None:
    """Set ``key`` (an option key or a dotted path) of ``case`` to a copy of ``value``."""
    if key in OPTION_KEYS:
        case[key] = plain_copy(value)
        return
    container, last = _walk(case, key)
    container[last] = plain_copy(value)  # type: ignore[index]


# ---------------------------------------------------------------------------------- systems

def _system_axes(global_axes: Mapping[str, Axis], local: Mapping[str, Axis | None]
                 ) -> tuple[Axis, ...]:
    """Global axes in order (overridden or removed by the system's own), then new ones."""
    axes = [local[k] if k in local else a for k, a in global_axes.items()]
    axes += [a for k, a in local.items() if k not in global_axes]
    return tuple(a for a in axes if a is not None)


def _systems(data: Mapping, global_axes: Mapping[str, Axis], source: str
             ) -> dict[str, SystemEntry]:
    defaults = check_mapping({} if data.get("defaults") is None else data["defaults"],
                             "defaults", source=source, allowed=SYSTEM_KEYS)
    systems = check_mapping(data["systems"], "systems", source=source)
    if not systems:
        raise ConfigError("systems", "no systems", expected="at least one system",
                          source=source)
    out = {}
    for name, raw in systems.items():
        key = f"systems.{name}"
        if not isinstance(name, str) or not name or "." in name:
            raise ConfigError(key, f"bad system name {describe(name)}",
                              expected="a non-empty string without '.'", source=source,
                              got=name)
        raw = check_mapping(raw, key, source=source, allowed=SYSTEM_KEYS + ("sweep",))
        local = _axes(raw.get("sweep"), prefix=f"{key}.sweep", source=source)
        merged = merge_defaults(defaults, {k: v for k, v in raw.items() if k != "sweep"})
        merged["name"] = name
        merged = merge_defaults(BUILTIN_DEFAULTS, merged)
        axes = _system_axes(global_axes, local)
        for axis in axes:
            akey = f"{key}.sweep.{axis.key}" if axis.key in local else f"sweep.{axis.key}"
            _check_path(merged, axis, key=akey, system_name=name, source=source)
        out[name] = SystemEntry(name=name, system=merged, axes=axes)
    return out


def _check_axis_kinds(systems: Mapping[str, SystemEntry], source: str) -> None:
    """An axis used by several systems must keep one column type."""
    kinds: dict[str, tuple[str, str]] = {}
    for s in systems.values():
        for a in s.axes:
            first = kinds.setdefault(a.key, (a.kind, s.name))
            if first[0] != a.kind:
                raise ConfigError(f"systems.{s.name}.sweep.{a.key}",
                                  f"values are {a.kind} but system '{first[1]}' uses {first[0]}",
                                  expected="one value type per axis", source=source)


# ---------------------------------------------------------------------------------- cases

def expand_cases(cfg: SweepConfig) -> Iterator[tuple[dict, dict]]:
    """Yield ``(case_dict, axis_values)`` for every case, in sweep order: systems in file
    order, then the cartesian product of that system's axes (last axis fastest)."""
    for entry in cfg.systems.values():
        keys = [a.key for a in entry.axes]
        for combo in itertools.product(*(a.values for a in entry.axes)):
            case = plain_copy(entry.system)
            for key, value in zip(keys, combo):
                apply_axis(case, key, value)
            yield case, dict(zip(keys, combo))


def canonical_json(obj: object) -> str:
    """Deterministic JSON (sorted keys, no spaces, no NaN) for hashing."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False, default=str)


def case_id(spec: CaseSpec, samples: Samples) -> str:
    """Stable id of a case: sha256 of the canonical JSON of the resolved case and the sample
    counts (first 16 hex digits)."""
    text = canonical_json({"case": spec.to_dict(), "samples": samples.to_dict(),
                           "schema_version": SCHEMA_VERSION})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _describe_axes(axis_values: Mapping) -> str:
    return ", ".join(f"{k}={json.dumps(v)}" for k, v in axis_values.items()) or "no sweep axes"


def _plan_one(cfg: SweepConfig, index: int, case: dict, axis_values: dict) -> PlannedCase:
    """Resolve one expanded case (ConfigError names the case's axis values)."""
    name = case["name"]
    try:
        spec = resolve_case(case, source=cfg.source, key=f"systems.{name}")
    except ConfigError as exc:
        where = f" (in the case {_describe_axes(axis_values)})" if axis_values else ""
        raise ConfigError(exc.key, f"{exc.problem}{where}",
                          expected=exc.expected, choices=exc.choices, source=cfg.source,
                          got=exc.got) from None
    return PlannedCase(index=index, system=name, axis_values=axis_values, spec=spec,
                       case_id=case_id(spec, cfg.samples))


class PlannedCases(Sequence):
    """The sweep's cases in order, computed on demand (never all held in memory).

    Case ``i`` is found by mixed-radix indexing into its system's cartesian product of axes
    (last axis fastest), so a batch can be planned anywhere (in a worker, on resume) without
    expanding the cases before it.
    """

    def __init__(self, cfg: SweepConfig):
        self.cfg = cfg
        self.entries = list(cfg.systems.values())
        sizes = [math.prod(len(a.values) for a in e.axes) for e in self.entries]
        self.offsets = [0] + list(itertools.accumulate(sizes))

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def _one(self, i: int) -> PlannedCase:
        if not 0 <= i < len(self):
            raise IndexError(i)
        k = bisect.bisect_right(self.offsets, i) - 1
        entry, j = self.entries[k], i - int(self.offsets[k])
        combo = []
        for axis in reversed(entry.axes):
            j, d = divmod(j, len(axis.values))
            combo.append(axis.values[d])
        combo.reverse()
        case = plain_copy(entry.system)
        keys = [a.key for a in entry.axes]
        for key, value in zip(keys, combo):
            apply_axis(case, key, value)
        return _plan_one(self.cfg, i, case, dict(zip(keys, combo)))

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self._one(k) for k in range(*i.indices(len(self)))]
        return self._one(int(i) + len(self) if int(i) < 0 else int(i))

    def __iter__(self):
        for index, (case, axis_values) in enumerate(expand_cases(self.cfg)):
            yield _plan_one(self.cfg, index, case, axis_values)


def plan_cases(cfg: SweepConfig) -> PlannedCases:
    """Resolve every expanded case once (streaming); raise ConfigError for a bad one or for
    duplicates. Returns the lazy sequence of planned cases."""
    seen: dict[str, str] = {}
    planned = PlannedCases(cfg)
    for pc in planned:
        if pc.case_id in seen:
            raise ConfigError("sweep", f"the cases '{pc.system}' {_describe_axes(pc.axis_values)} "
                              f"and {seen[pc.case_id]} are identical", expected="sweep axes that "
                              "do not override each other", source=cfg.source)
        seen[pc.case_id] = f"'{pc.system}' {_describe_axes(pc.axis_values)}"
    return planned


# ---------------------------------------------------------------------------------- report

#: figure keys that select cases by resolved option (besides sweep-axis keys)
_SELECTOR_OPTIONS = ("policy", "torque_norm", "class_b_pusher", "class_b_squeeze", "mu")


def _case_option(spec: CaseSpec, key: str) -> object:
    if key == "mu":
        return [r.mu for r in spec.robots]
    return getattr(spec, key)


def _same_value(a: object, b: object) -> bool:
    """Equality of config values with ints and floats alike (``1 == 1.0``, ``[1] == [1.0]``)."""
    def norm(v: object) -> object:
        if isinstance(v, (list, tuple)):
            return [norm(x) for x in v]
        if isinstance(v, int) and not isinstance(v, bool):
            return float(v)
        return v

    return canonical_json(norm(a)) == canonical_json(norm(b))


def _figure_matches(fig: Mapping, case: PlannedCase) -> bool:
    for k, v in fig.items():
        if k in _SELECTOR_OPTIONS:
            want = str(v) if k == "class_b_pusher" else v
            if not _same_value(_case_option(case.spec, k), want):
                return False
        elif k in case.axis_values and not _same_value(case.axis_values[k], v):
            return False
    return True


def _check_report(report: Mapping, cfg: SweepConfig) -> None:
    """Light checks: figures are mappings with a unique string ``id``; a figure naming a
    ``system`` must match at least one case of the sweep (by the options and axis keys it
    gives; other keys are left to the report)."""
    figures = report.get("figures")
    if figures is None:
        return
    if not isinstance(figures, list):
        raise ConfigError("report.figures", f"got {describe(figures)}",
                          expected="a list of figure mappings", source=cfg.source)
    ids = set()
    for i, fig in enumerate(figures):
        key = f"report.figures.{i}"
        check_mapping(fig, key, source=cfg.source, required=("id",))
        if not isinstance(fig["id"], str) or fig["id"] in ids:
            raise ConfigError(f"{key}.id", f"missing, non-string or duplicate id {fig['id']!r}",
                              expected="a unique string", source=cfg.source)
        ids.add(fig["id"])
        if "policy" in fig:
            check_choice(fig["policy"], f"{key}.policy", POLICIES, source=cfg.source)
        if "system" not in fig:
            continue
        check_choice(fig["system"], f"{key}.system", list(cfg.systems), source=cfg.source)
        cases = [c for c in cfg.cases if c.system == fig["system"]]
        if not any(_figure_matches(fig, c) for c in cases):
            raise ConfigError(key, f"figure {fig['id']!r} matches no case of system "
                              f"'{fig['system']}' in the sweep",
                              expected="policy/mu/axis values that the sweep contains",
                              source=cfg.source)


# ---------------------------------------------------------------------------------- entry

def _is_extension(key: object) -> bool:
    """Top-level ``x-...`` keys are ignored: a place for YAML anchors (``&two_links``)."""
    return isinstance(key, str) and key.startswith("x-")


def parse_sweep(data: Mapping, *, source: str = "<config>", text: str = "") -> SweepConfig:
    """Validate a parsed sweep mapping (see the module docstring) and plan every case."""
    check_mapping(data, "", source=source)
    data = {k: v for k, v in data.items() if not _is_extension(k)}
    check_mapping(data, "", source=source, allowed=TOP_KEYS, required=("name", "systems"))
    global_axes = _axes(data.get("sweep"), prefix="sweep", source=source)
    systems = _systems(data, global_axes, source)
    _check_axis_kinds(systems, source)
    report = check_mapping({} if data.get("report") is None else data["report"], "report",
                           source=source)
    cfg = SweepConfig(name=_name(data["name"], source), samples=_samples(data.get("samples"),
                      source), parallel=_parallel(data.get("parallel"), source),
                      sweep=global_axes, systems=systems,  # type: ignore[arg-type]
                      report=dict(report), source=source, text=text)
    cfg.cases = plan_cases(cfg)
    _check_report(report, cfg)
    return cfg


def load_sweep(path: str | Path) -> SweepConfig:
    """Read, validate and plan a sweep file; every problem is a ConfigError naming the file."""
    source = str(path)
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{source}: no such config file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{source}: cannot read config file: {exc}") from None
    return parse_sweep(parse_yaml(text, source=source), source=source, text=text)


def config_hash(cfg: SweepConfig) -> str:
    """Hash of everything that defines the dataset's content and layout: the planned cases
    (ids, systems, axis values, in order), the samples and the batch size. Worker counts,
    backends and the report section do not change it."""
    h = hashlib.sha256(canonical_json({
        "schema_version": SCHEMA_VERSION, "samples": cfg.samples.to_dict(),
        "batch_size": cfg.parallel.batch_size, "axes": cfg.axis_kinds}).encode())
    for c in cfg.cases:                                   # streamed: one case at a time
        h.update(canonical_json([c.case_id, c.system, c.axis_values]).encode())
    return h.hexdigest()
