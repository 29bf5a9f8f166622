"""A validated sweep and its cases: :class:`SweepConfig`, the expansion of its axes into
cases (lazily, :class:`PlannedCases`), case ids and the config hash.

Expansion order is deterministic: systems in file order, then the cartesian product of the
axes in order (the last axis varies fastest).
"""
from __future__ import annotations

import bisect
import hashlib
import itertools
import json
import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.config.axes import Axis, apply_axis
from pipeline.config.system import resolve_case
from pipeline.config.urdf import is_robot_name
from pipeline.config.values import plain_copy
from pipeline.errors import ConfigError
from pipeline.mechanics.spatial.spec import SpatialCaseSpec
from pipeline.mechanics.spec import CaseSpec
from pipeline.storage.schema import SCHEMA_VERSION

#: joblib backends a sweep can run on (``parallel.backend``, ``--backend``)
BACKENDS = ("loky", "threading", "dask")


@dataclass(frozen=True)
class Samples:
    """Boundary sample counts (see :mod:`pipeline.mechanics.directions`)."""

    planar: int = 720
    spatial: int = 0
    sections: int = 0

    def to_dict(self) -> dict:
        return {"planar": self.planar, "spatial": self.spatial, "sections": self.sections}


#: most worker processes of a sweep (``parallel.workers``, ``--workers``): joblib refuses
#: more than 1e6, and each is a process (or a dask worker slot) of its own
MAX_WORKERS = 1024


@dataclass(frozen=True)
class ParallelConfig:
    """How to run: ``workers`` processes on ``backend``; ``batch_size`` cases per part file;
    ``case_timeout_s``: each case's time budget in seconds (over it: an ``error`` row)."""

    workers: int = 2
    backend: str = "loky"
    address: str | None = None
    batch_size: int = 25
    case_timeout_s: float = 600.0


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
    spec: CaseSpec | SpatialCaseSpec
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
    base_dir: Path | None = None    # the folder relative URDF paths are relative to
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


#: version of the definition of a case id, hashed into every id. It changes only when what a
#: case is changes (what ``CaseSpec.to_dict`` or the samples mean), never with the dataset's
#: layout (``SCHEMA_VERSION``): the same case keeps its id across schema versions. (It was
#: once the schema version "1", hence the key name ``schema_version`` in the hashed JSON.)
CASE_ID_VERSION = "1"


def case_id(spec: CaseSpec | SpatialCaseSpec, samples: Samples) -> str:
    """Stable id of a case: sha256 of the canonical JSON of the resolved case, the sample
    counts and :data:`CASE_ID_VERSION` (first 16 hex digits)."""
    text = canonical_json({"case": spec.to_dict(), "samples": samples.to_dict(),
                           "schema_version": CASE_ID_VERSION})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _describe_axes(axis_values: Mapping) -> str:
    return ", ".join(f"{k}={json.dumps(v)}" for k, v in axis_values.items()) or "no sweep axes"


def _plan_one(cfg: SweepConfig, index: int, case: dict, axis_values: dict) -> PlannedCase:
    """Resolve one expanded case (ConfigError names the case's axis values)."""
    name = case["name"]
    try:
        spec = resolve_case(case, source=cfg.source, key=f"systems.{name}",
                            base_dir=cfg.base_dir)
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
        #: (header, digest) of :func:`config_hash`, computed by :func:`plan_cases` while it
        #: checks the cases (so the hash needs no second pass over them)
        self.hashed: tuple[str, str] | None = None
        #: :func:`path_urdfs` of the cases, collected by :func:`plan_cases` as it checks them
        self.urdfs: dict[str, str] | None = None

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


#: from this many cases on, validating them shows a progress bar on stderr
PROGRESS_FROM = 20_000


def plan_cases(cfg: SweepConfig) -> PlannedCases:
    """Resolve every expanded case once (streaming); raise ConfigError for a bad one or for
    duplicates. Returns the lazy sequence of planned cases. A long sweep (PROGRESS_FROM
    cases or more) shows its count and progress on stderr while it is checked."""
    seen: dict[str, str] = {}
    urdfs: dict[str, str] = {}
    planned = PlannedCases(cfg)
    header = _hash_header(cfg)
    h = hashlib.sha256(header.encode())
    cases = iter(planned)
    if len(planned) >= PROGRESS_FROM:
        import sys

        from tqdm import tqdm

        cases = tqdm(cases, total=len(planned), unit="case", file=sys.stderr,
                     desc=f"{cfg.source}: checking {len(planned):,} cases", leave=False)
    for pc in cases:
        if pc.case_id in seen:
            raise ConfigError("sweep", f"the cases '{pc.system}' {_describe_axes(pc.axis_values)} "
                              f"and {seen[pc.case_id]} are identical", expected="sweep axes that "
                              "do not override each other", source=cfg.source)
        seen[pc.case_id] = f"'{pc.system}' {_describe_axes(pc.axis_values)}"
        _hash_case(h, pc)
        _add_urdfs(urdfs, pc)
    planned.hashed = (header, h.hexdigest())
    planned.urdfs = urdfs
    return planned


def _add_urdfs(out: dict[str, str], c: PlannedCase) -> None:
    if isinstance(c.spec, SpatialCaseSpec):
        for r in c.spec.robots:
            if not is_robot_name(r.urdf):
                out.setdefault(r.urdf_sha256, r.urdf_xml)


def path_urdfs(cfg: SweepConfig) -> dict[str, str]:
    """sha256 -> text of every URDF file the cases give by path (named example-robot-data
    robots are not included): what a dataset stores so that its cases rebuild without the
    config's folder (:data:`pipeline.storage.schema.META_URDFS`). Cases checked by
    :func:`plan_cases` give what it collected then; other case lists are read once."""
    if isinstance(cfg.cases, PlannedCases) and cfg.cases.urdfs is not None:
        return cfg.cases.urdfs
    out: dict[str, str] = {}
    for c in cfg.cases:                                   # streamed: one case at a time
        _add_urdfs(out, c)
    return out


def _hash_header(cfg: SweepConfig) -> str:
    return canonical_json({"schema_version": SCHEMA_VERSION, "samples": cfg.samples.to_dict(),
                           "batch_size": cfg.parallel.batch_size, "axes": cfg.axis_kinds})


def _hash_case(h, c: PlannedCase) -> None:
    h.update(canonical_json([c.case_id, c.system, c.axis_values]).encode())


def config_hash(cfg: SweepConfig) -> str:
    """Hash of everything that defines the dataset's content and layout: the planned cases
    (ids, systems, axis values, in order), the samples and the batch size. Worker counts,
    backends and the report section do not change it. Cases checked by :func:`plan_cases`
    under the same samples, batch size and axes give the digest it computed then."""
    header = _hash_header(cfg)
    if isinstance(cfg.cases, PlannedCases) and cfg.cases.hashed is not None \
            and cfg.cases.hashed[0] == header:
        return cfg.cases.hashed[1]
    h = hashlib.sha256(header.encode())
    for c in cfg.cases:                                   # streamed: one case at a time
        _hash_case(h, c)
    return h.hexdigest()
