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
    report: {figures: [...]}       # kept raw, checked by report_figures.check_report

:func:`load_sweep` validates the whole file, including every expanded case (so that
``validate`` catches a bad combination); only mechanical failures (a singular arm) are left to
the run. The pieces: :mod:`.yaml_io` (text -> mapping), :mod:`.axes` (sweep axes),
:mod:`.plan` (the validated config and its cases), :mod:`.report_figures` (the report section).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

from pipeline.config.axes import Axis, check_path, parse_axes, system_axes
from pipeline.config.plan import (
    BACKENDS,
    MAX_WORKERS,
    ParallelConfig,
    Samples,
    SweepConfig,
    SystemEntry,
    plan_cases,
)
from pipeline.config.report_figures import check_report
from pipeline.config.system import SPACES, builtin_defaults, system_keys, system_space
from pipeline.config.values import (
    check_choice,
    check_int,
    check_mapping,
    check_number,
    describe,
    merge_defaults,
)
from pipeline.config.yaml_io import parse_yaml
from pipeline.errors import ConfigError, InputError
from pipeline.storage.schema import DATASET_NAME_RE

TOP_KEYS = ("name", "samples", "parallel", "sweep", "defaults", "systems", "report")
SAMPLE_KEYS = ("planar", "spatial", "sections")
PARALLEL_KEYS = ("workers", "backend", "address", "batch_size", "case_timeout_s")
#: most cases a sweep may expand to (checked from the axis lengths, before expanding)
MAX_CASES = 10_000_000
#: most directions of one sample kind per case (a case's boundary rows, held in memory
#: while its batch is computed)
MAX_SAMPLES = 100_000


# ---------------------------------------------------------------------------------- sections

def _name(value: object, source: str) -> str:
    if not isinstance(value, str) or not DATASET_NAME_RE.match(value):
        raise ConfigError("name", f"unsafe or empty dataset name {describe(value)}",
                          expected="letters, digits, '-' and '_' only (it names data/<name>/)",
                          source=source, got=value)
    return value


def _samples(value: object, source: str) -> Samples:
    d = check_mapping({} if value is None else value, "samples", source=source,
                      allowed=SAMPLE_KEYS)
    ints = {k: check_int(v, f"samples.{k}", source=source, lower=0, upper=MAX_SAMPLES)
            for k, v in d.items()}
    return Samples(**ints)


def _parallel(value: object, source: str) -> ParallelConfig:
    d = check_mapping({} if value is None else value, "parallel", source=source,
                      allowed=PARALLEL_KEYS)
    out = ParallelConfig()
    workers = check_int(d.get("workers", out.workers), "parallel.workers", source=source,
                        lower=1, upper=MAX_WORKERS)
    batch = check_int(d.get("batch_size", out.batch_size), "parallel.batch_size",
                      source=source, lower=1)
    backend = check_choice(d.get("backend", out.backend), "parallel.backend", BACKENDS,
                           source=source)
    address = d.get("address")
    if address is not None and not isinstance(address, str):
        raise ConfigError("parallel.address", f"got {describe(address)}",
                          expected="null or a dask scheduler address like tcp://host:8786",
                          source=source, got=address)
    timeout = check_number(d.get("case_timeout_s", out.case_timeout_s),
                           "parallel.case_timeout_s", source=source, lower=0.0, strict=True)
    return ParallelConfig(workers=workers, backend=backend, address=address, batch_size=batch,
                          case_timeout_s=timeout)


# ---------------------------------------------------------------------------------- systems

def _systems(data: Mapping, global_axes: Mapping[str, Axis], source: str
             ) -> dict[str, SystemEntry]:
    every_key = tuple(dict.fromkeys(k for space in SPACES for k in system_keys(space)))
    defaults = check_mapping({} if data.get("defaults") is None else data["defaults"],
                             "defaults", source=source,
                             allowed=tuple(k for k in every_key if k != "name"))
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
        raw = check_mapping(raw, key, source=source, allowed=every_key + ("sweep",))
        if "name" in raw and raw["name"] != name:
            raise ConfigError(f"{key}.name", f"got {describe(raw['name'])}; a system is named "
                              f"by its key under systems", expected=f"'{name}' or no 'name' "
                              f"key", source=source, got=raw["name"])
        local = parse_axes(raw.get("sweep"), prefix=f"{key}.sweep", source=source)
        merged = merge_defaults(defaults, {k: v for k, v in raw.items() if k != "sweep"})
        merged["name"] = name
        space = system_space(merged, key=key, source=source)
        merged = merge_defaults(builtin_defaults(space), merged)
        axes = system_axes(global_axes, local)
        for axis in axes:
            akey = f"{key}.sweep.{axis.key}" if axis.key in local else f"sweep.{axis.key}"
            check_path(merged, axis, key=akey, system_name=name, source=source)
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


def _check_case_count(systems: Mapping[str, SystemEntry], source: str) -> None:
    """At most MAX_CASES cases: the product of each system's axis lengths, summed."""
    sizes = {name: math.prod(len(a.values) for a in s.axes) for name, s in systems.items()}
    total = sum(sizes.values())
    if total > MAX_CASES:
        per = ", ".join(f"{k}: {v:,}" for k, v in sizes.items())
        raise ConfigError("sweep", f"the sweep expands to {total:,} cases ({per})",
                          expected=f"at most {MAX_CASES:,} cases: shorter or fewer axes, or "
                                   "several sweep files", source=source)


# ---------------------------------------------------------------------------------- entry

def _is_extension(key: object) -> bool:
    """Top-level ``x-...`` keys are ignored: a place for YAML anchors (``&two_links``)."""
    return isinstance(key, str) and key.startswith("x-")


def parse_sweep(data: Mapping, *, source: str = "<config>", text: str = "",
                base_dir: Path | None = None) -> SweepConfig:
    """Validate a parsed sweep mapping (see the module docstring) and plan every case;
    relative URDF paths of spatial systems are relative to ``base_dir`` (default: the
    working directory)."""
    check_mapping(data, "", source=source)
    data = {k: v for k, v in data.items() if not _is_extension(k)}
    check_mapping(data, "", source=source, allowed=TOP_KEYS, required=("name", "systems"))
    global_axes = parse_axes(data.get("sweep"), prefix="sweep", source=source)
    systems = _systems(data, global_axes, source)
    _check_axis_kinds(systems, source)
    _check_case_count(systems, source)
    report = check_mapping({} if data.get("report") is None else data["report"], "report",
                           source=source)
    cfg = SweepConfig(name=_name(data["name"], source), samples=_samples(data.get("samples"),
                      source), parallel=_parallel(data.get("parallel"), source),
                      sweep=global_axes, systems=systems,  # type: ignore[arg-type]
                      report=dict(report), source=source, text=text, base_dir=base_dir)
    cfg.cases = plan_cases(cfg)
    check_report(report, cfg)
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
    return parse_sweep(parse_yaml(text, source=source), source=source, text=text,
                       base_dir=Path(path).resolve().parent)
