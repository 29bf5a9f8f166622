"""The dataset on disk: three Parquet tables, each a directory of part files.

Layout of a dataset directory ``DIR``::

    DIR/manifest.json                     # identity (config hash) and the record of every part
    DIR/provenance.json                   # the config as written and resolved, and the
                                          # text of every URDF given by a path (once)
    DIR/cases.parquet/part-00000.parquet  # one part per batch and table
    DIR/regions.parquet/part-00000.parquet
    DIR/boundary.parquet/part-00000.parquet
    DIR/.tmp/                             # parts being written (never inside a table dir)
    DIR/.lock                             # the writer's lock (fcntl.flock); stays after a run

A part (zstd; dictionary encoding for its string columns only, :func:`dictionary_columns`)
is written to ``DIR/.tmp``, fsynced and moved into its table directory with
``os.replace`` (atomic), so a reader never sees a truncated file. Within a batch the boundary
and regions parts are moved first and the cases part last; then the manifest (rewritten
atomically) records the batch: rows, bytes and sha256 of each of its three parts. A batch is
done exactly when the manifest records it and its three files match the record. On resume every
recorded batch is verified (size and sha256 of each part); a batch that does not match
(truncated, overwritten or damaged parts) and parts that are not recorded are deleted and
computed again; ``.tmp`` is deleted. The manifest says ``complete`` only once every batch is
recorded and every table's parts read with the same schema.

One process writes a dataset at a time: :meth:`DatasetWriter.writing` holds an exclusive OS
lock (``fcntl.flock`` on ``DIR/.lock``) for the whole run and refuses a second writer, naming
the holder (pid, host, start time, written into the lock file).

Every part file carries the provenance key-value metadata of :func:`part_metadata` (code and
library versions, config hash); the config itself is kept once, in ``DIR/provenance.json``
(:func:`config_provenance`; written by every run into the directory: runs that resume one
dataset share its config hash, and the file holds the latest run's text). The tables' columns and types, and the metadata keys, are defined
in :mod:`pipeline.storage.schema`; :class:`DatasetWriter` writes a dataset, :func:`read_dataset`
reads one.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import functools
import hashlib
import json
import os
import re
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from importlib import metadata as importlib_metadata
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import DatasetError
from pipeline.storage.schema import (
    BOUNDARY_SCHEMA,
    COLUMNS,
    DIRECTION_COLUMNS,
    FORMAT,
    LOCK,
    MANIFEST,
    META_CONFIG_HASH,
    META_CONFIG_RESOLVED,
    META_CONFIG_YAML,
    META_GIT_COMMIT,
    META_GIT_DIRTY,
    META_LIBRARY_VERSIONS,
    META_PREFIX,
    META_SCHEMA_VERSION,
    META_URDFS,
    META_VERSION,
    PART_RECORD_KEYS,
    POINT_COLUMNS,
    PROVENANCE,
    REGIONS_SCHEMA,
    SCHEMA_VERSION,
    TABLES,
    TMP_DIR,
    WRITE_ORDER,
)

if TYPE_CHECKING:
    import pandas as pd

LIBRARIES = ("numpy", "pandas", "pyarrow", "joblib", "pin", "scipy", "pyyaml", "dask",
             "example-robot-data")
#: the name of a part file of batch ``b``: ``part-{b:05d}.parquet``
PART_NAME = re.compile(r"part-(\d{5,})\.parquet")
#: the manifest is rewritten after each batch, unless the time since its last rewrite is less
#: than this many times that rewrite's duration (a manifest of thousands of batches takes
#: ~0.1 s per write): then the batch's record waits for a later batch or the end of the run,
#: which bounds the cost to about 1/10 of the run. A batch whose record was lost to a kill
#: is computed again (its parts are not trusted without one).
MANIFEST_FLUSH_FACTOR = 10


# ---------------------------------------------------------------------------------- tables

def _list_array(blocks) -> pa.Array:
    """Float blocks ``(N_i, w_i)``, one after the other (or one ``(N, w)`` array) -> a
    list<double> array of sum N_i rows, row r of block i holding its w_i values (a block
    that is not 2-D gives N_i empty lists)."""
    blocks = [np.asarray(b, dtype=float) for b in
              ([blocks] if isinstance(blocks, np.ndarray) else blocks)]
    flat = [b.reshape(-1) if b.ndim == 2 else np.zeros(0) for b in blocks]
    starts = np.cumsum([0] + [f.size for f in flat])
    offsets = np.concatenate([np.arange(b.shape[0], dtype=np.int64)
                              * (b.shape[1] if b.ndim == 2 else 0) + s
                              for b, s in zip(blocks, starts)] + [starts[-1:]])
    return pa.ListArray.from_arrays(pa.array(offsets.astype(np.int32)),
                                    pa.array(np.concatenate(flat + [np.zeros(0)]),
                                             type=pa.float64()))


def _strings(values) -> pa.Array:
    """Labels (any shape) -> a string array of ``str(v)`` of each, in order; str values
    (the mechanics core's labels) go to Arrow without a Python loop."""
    flat = np.asarray(values).reshape(-1)
    if flat.dtype == object:
        try:
            out = pa.array(flat, type=pa.string(), from_pandas=False)
        except (pa.ArrowTypeError, pa.ArrowInvalid):
            out = None
        if out is not None and out.null_count == 0:        # None is "None", not a null
            return out
    return pa.array([str(v) for v in flat], type=pa.string())


def _six(values, n: int) -> np.ndarray:
    """``(n, 3)`` planar (ax, ay, alpha) or ``(n, 6)`` spatial (ax, ay, az, alpha_x,
    alpha_y, alpha_z) -> ``(n, 6)`` in the spatial order (a planar row's az, alpha_x and
    alpha_y are 0)."""
    values = np.asarray(values, dtype=float)
    if values.ndim != 2:
        values = values.reshape(n, -1) if n else np.zeros((0, 3))
    width = values.shape[1]
    if width == 6:
        return values
    if width != 3:
        raise ValueError(f"boundary directions and points must have 3 (planar) or 6 "
                         f"(spatial) components, got {width}")
    out = np.zeros((n, 6))
    out[:, [0, 1, 5]] = values
    return out


def boundary_table(*, case_id: str, kind, boundary) -> pa.Table:
    """Rows of one sampled boundary (a ``Case.boundary`` result): planar directions (N, 3)
    or spatial ones (N, 6), see :data:`~pipeline.storage.schema.DIRECTION_COLUMNS`.
    ``kind``: the kind of sampling of every row (str), or the kinds of consecutive runs of
    rows as ``(kind, n)`` pairs in row order (the n sum to the rows); ``k`` counts from 0 in
    each run."""
    return boundaries_table([boundary_columns(case_id=case_id, kind=kind, boundary=boundary)])


def boundary_columns(*, case_id: str, kind, boundary) -> dict:
    """The rows of :func:`boundary_table` as NumPy columns, checked (ValueError), not yet
    Arrow: a batch's cases are joined by :func:`boundaries_table` into one table."""
    n = len(np.asarray(boundary.radius).reshape(-1))
    runs = [(kind, n)] if isinstance(kind, str) else [(str(k), int(c)) for k, c in kind]
    if sum(c for _, c in runs) != n:
        raise ValueError(f"boundary_table: the kinds {runs} cover "
                         f"{sum(c for _, c in runs)} rows, the boundary has {n}")
    labels = lambda v: np.asarray(v).reshape(-1)
    return {"case_id": case_id, "n": n, "runs": runs,
            "directions": _six(boundary.directions, n), "point": _six(boundary.point, n),
            "radius": np.asarray(boundary.radius, dtype=float).reshape(-1),
            "region": labels(boundary.region), "klass": labels(boundary.klass),
            "pusher": labels(boundary.pusher),
            "forces": np.asarray(boundary.forces, dtype=float),
            "torques": np.asarray(boundary.torques, dtype=float),
            "internal": np.asarray(boundary.internal, dtype=float).reshape(-1)}


def boundaries_table(parts: list[dict]) -> pa.Table:
    """The boundary rows of ``parts`` (:func:`boundary_columns`), one after the other, as one
    table built column by column (the rows of their tables concatenated)."""
    cat = lambda key, empty: np.concatenate([c[key] for c in parts] or [empty])
    runs = [run for c in parts for run in c["runs"]]
    d, p = cat("directions", np.zeros((0, 6))), cat("point", np.zeros((0, 6)))
    cols = {
        "case_id": pa.array(np.repeat(np.array([c["case_id"] for c in parts], dtype=object),
                                      [c["n"] for c in parts]), type=pa.string()),
        "kind": pa.array(np.repeat(np.array([k for k, _ in runs], dtype=object),
                                   [n for _, n in runs]), type=pa.string()),
        "k": pa.array(np.concatenate([np.arange(n, dtype=np.int32) for _, n in runs]
                                     or [np.zeros(0, np.int32)])),
        "radius": cat("radius", np.zeros(0)),
        "region": _strings(cat("region", np.zeros(0, object))),
        "klass": _strings(cat("klass", np.zeros(0, object))),
        "pusher": _strings(cat("pusher", np.zeros(0, object))),
        "forces": _list_array([c["forces"] for c in parts]),
        "torques": _list_array([c["torques"] for c in parts]),
        "internal": cat("internal", np.zeros(0)),
    }
    cols.update({name: d[:, j] for j, name in enumerate(DIRECTION_COLUMNS)})
    cols.update({name: p[:, j] for j, name in enumerate(POINT_COLUMNS)})
    return pa.Table.from_pydict(cols, schema=BOUNDARY_SCHEMA)


def _optional(x) -> float | None:
    return None if x is None else float(x)


def regions_table(*, case_id: str, pieces) -> pa.Table:
    """Rows of one case's pieces (``Case.pieces()``)."""
    return pa.Table.from_pylist(region_rows(case_id=case_id, pieces=pieces),
                                schema=REGIONS_SCHEMA)


def region_rows(*, case_id: str, pieces) -> list[dict]:
    """The rows of :func:`regions_table` as dicts (a batch's cases make one table of them,
    ``pa.Table.from_pylist(rows, schema=REGIONS_SCHEMA)``)."""
    return [{"case_id": case_id, "piece": int(p.piece), "region": str(p.region),
             "theta_start_deg": float(p.theta_start_deg), "theta_end_deg": float(p.theta_end_deg),
             "klass": str(p.klass), "pusher": str(p.pusher), "area": float(p.area),
             "ellipse_area": _optional(p.ellipse_area),
             "ellipsoid_volume": _optional(p.ellipsoid_volume)} for p in pieces]


def dictionary_columns(schema: pa.Schema) -> list[str]:
    """The columns a part file dictionary-encodes: the string columns (ids and labels, a few
    distinct values each). Numbers are written plain: their values rarely repeat, and trying
    a dictionary first (pyarrow's default for every column) more than doubles the time a
    boundary part takes to write, for a larger file."""
    return [f.name for f in schema if pa.types.is_string(f.type)]


def concat(tables: list[pa.Table], schema: pa.Schema) -> pa.Table:
    """Concatenate ``tables`` (possibly none) into one table of ``schema``."""
    return pa.concat_tables(tables) if tables else schema.empty_table()


# ---------------------------------------------------------------------------------- provenance

def _version(dist: str) -> str:
    try:
        return importlib_metadata.version(dist)
    except importlib_metadata.PackageNotFoundError:
        return "not installed"


def package_version() -> str:
    """``pipeline.__version__``, else the installed distribution's version, else 'unknown'."""
    import pipeline

    version = getattr(pipeline, "__version__", None)
    if version:
        return str(version)
    v = _version("pipeline")
    return "unknown" if v == "not installed" else v


def _git(*args: str) -> subprocess.CompletedProcess | None:
    root = Path(__file__).resolve().parents[2]
    try:
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True,
                              timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None


def git_commit() -> tuple[str, str]:
    """``(commit, dirty)`` of the source tree: ``git rev-parse HEAD`` and whether tracked
    files differ from it ('true'/'false'); ``('unknown', 'unknown')`` without git."""
    head = _git("rev-parse", "HEAD")
    if head is None or head.returncode != 0 or not head.stdout.strip():
        return "unknown", "unknown"
    diff = _git("diff", "--quiet", "HEAD")
    dirty = "unknown" if diff is None or diff.returncode not in (0, 1) else \
        str(diff.returncode == 1).lower()
    return head.stdout.strip(), dirty


def code_version() -> dict[str, str]:
    """The code that computes: package version, git commit and whether the tree is dirty."""
    commit, dirty = git_commit()
    return {"version": package_version(), "git_commit": commit, "git_dirty": dirty}


def part_metadata(*, config_hash: str, code: dict[str, str] | None = None) -> dict[str, str]:
    """Key-value metadata written into every part file (all values are strings): schema,
    code and library versions and the config hash. The config itself is kept once per
    dataset (:func:`config_provenance`)."""
    code = code or code_version()
    return {
        META_SCHEMA_VERSION: SCHEMA_VERSION,
        META_VERSION: code["version"],
        META_GIT_COMMIT: code["git_commit"],
        META_GIT_DIRTY: code["git_dirty"],
        META_CONFIG_HASH: config_hash,
        META_LIBRARY_VERSIONS: json.dumps({lib: _version(lib) for lib in LIBRARIES}),
    }


def config_provenance(*, config_text: str, resolved: dict, config_hash: str,
                      urdfs: dict[str, str] | None = None) -> dict[str, str]:
    """The dataset-wide provenance (``DIR/provenance.json``, all values strings): the config
    hash, the sweep config as written (YAML text) and resolved (JSON), and ``urdfs``
    (sha256 -> text of every URDF the cases give by path, :data:`META_URDFS`)."""
    return {META_CONFIG_HASH: config_hash, META_CONFIG_YAML: config_text,
            META_CONFIG_RESOLVED: json.dumps(resolved, sort_keys=True, default=str),
            META_URDFS: json.dumps(dict(sorted((urdfs or {}).items())))}


def stored_urdfs(provenance: dict[str, str]) -> dict[str, str]:
    """The URDF texts a dataset holds (:data:`META_URDFS` of its provenance): sha256 ->
    text; empty for a dataset without them (schema < 4). The keys are checked against the
    texts where they are used (:func:`pipeline.config.urdf.stored_urdf`). DatasetError if the
    value is not a JSON object of strings."""
    raw = provenance.get(META_URDFS)
    if raw is None:
        return {}
    try:
        data = json.loads(raw)
    except ValueError as exc:
        raise DatasetError(f"{PROVENANCE}: damaged {META_URDFS} ({exc})") from None
    if not isinstance(data, dict) or not all(isinstance(k, str) and isinstance(v, str)
                                             for k, v in data.items()):
        raise DatasetError(f"{PROVENANCE}: damaged {META_URDFS} (expected a JSON object "
                           f"of sha256 -> URDF text)")
    return data


# ---------------------------------------------------------------------------------- dataset

@dataclass(frozen=True)
class Manifest:
    """What identifies a dataset: written to ``DIR/manifest.json`` before any part (with the
    record of the parts written so far, see :class:`DatasetWriter`)."""

    name: str
    config_hash: str
    n_cases: int
    n_batches: int
    batch_size: int
    code: dict = field(default_factory=dict)  # see code_version(); informative only

    def batch_sizes(self) -> list[int]:
        """The number of cases of each batch (consecutive batches of ``batch_size``)."""
        return [min(self.batch_size, self.n_cases - b * self.batch_size)
                for b in range(self.n_batches)]

    def to_dict(self, *, complete: bool = False, parts: dict | None = None) -> dict:
        """The manifest's JSON; ``parts``: batch -> table -> record (see
        :data:`~pipeline.storage.schema.PART_RECORD_KEYS`)."""
        return {"format": FORMAT, "schema_version": SCHEMA_VERSION, "name": self.name,
                "config_hash": self.config_hash, "n_cases": self.n_cases,
                "n_batches": self.n_batches, "batch_size": self.batch_size,
                "tables": list(TABLES), "code": self.code, "complete": complete,
                "parts": {str(b): rec for b, rec in sorted((parts or {}).items())}}


@dataclass(frozen=True)
class Prepared:
    """What :meth:`DatasetWriter.writing` found: the manifest of the dataset it resumes (None
    if new or wiped) and what ``--fresh`` removed (descriptions, empty if nothing)."""

    previous: dict | None
    removed: list[str]


@contextlib.contextmanager
def _os_errors(path: Path, doing: str, *, resume_hint: bool = False) -> Iterator[None]:
    """Turn an OSError (disk full, permission denied, not a directory, ...) into a
    DatasetError that names ``path`` and what was being done."""
    try:
        yield
    except OSError as exc:
        cause = exc.strerror or str(exc)
        hint = ""
        if resume_hint:
            space = exc.errno in (errno.ENOSPC, errno.EDQUOT, errno.EFBIG)
            hint = ("; free some space, then rerun the same command to resume (finished "
                    "batches are kept)" if space else
                    "; rerun the same command to resume (finished batches are kept)")
        raise DatasetError(f"{path}: cannot {doing}: {cause}{hint}") from None


def _write_atomic(path: Path, write, *, tmp_dir: Path) -> None:
    """Write a file through ``write(tmp_path)`` in ``tmp_dir``, fsync it, then rename it; on
    failure the temp file is removed."""
    tmp_dir.mkdir(parents=True, exist_ok=True)
    tmp = tmp_dir / f"{path.parent.name}.{path.name}.{os.getpid()}.tmp"
    try:
        write(tmp)
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _digest(path: Path) -> dict:
    """``{"bytes": size, "sha256": hex digest}`` of a file."""
    with open(path, "rb") as fh:
        sha = hashlib.file_digest(fh, "sha256").hexdigest()
    return {"bytes": path.stat().st_size, "sha256": sha}


def _count(value: object) -> bool:
    """A count of a record (rows, bytes): an int >= 0, not a bool."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _valid_record(rec: object) -> bool:
    """A batch record: table -> {rows, bytes (ints >= 0), sha256 (str)} for every table."""
    return isinstance(rec, dict) and all(
        isinstance(rec.get(t), dict) and set(PART_RECORD_KEYS) <= set(rec[t])
        and _count(rec[t]["rows"]) and _count(rec[t]["bytes"]) and isinstance(rec[t]["sha256"], str)
        for t in TABLES)


#: longest file or directory name (bytes) of the file systems datasets are written to
NAME_MAX = 255


def check_dir_name(path: Path) -> None:
    """DatasetError if a component of the directory ``path`` is longer than NAME_MAX bytes
    (checked before anything is created: ``mkdir(parents=True)`` would leave the parents
    it made before failing on that component)."""
    long = [part for part in path.parts if len(os.fsencode(part)) > NAME_MAX]
    if long:
        raise DatasetError(f"{path}: a directory name of {len(os.fsencode(long[0]))} bytes "
                           f"({long[0][:40]}...); expected names of at most {NAME_MAX} bytes")


def table_dir(root: str | Path, table: str) -> Path:
    """The directory of ``table``'s part files in the dataset ``root``."""
    return Path(root) / f"{table}.parquet"


def part_path(root: str | Path, table: str, batch: int) -> Path:
    """The part file of batch ``batch`` of ``table`` in the dataset ``root``."""
    return table_dir(root, table) / f"part-{batch:05d}.parquet"


def _part_problem(path: Path, rec: dict, *, digest: bool) -> str | None:
    """Why the part file ``path`` is not the one its record ``rec`` ({rows, bytes, sha256})
    describes, None if it is: present, the recorded size and footer row count and, with
    ``digest``, the recorded sha256."""
    table = path.parent.name.removesuffix(".parquet")
    if not path.is_file():
        return f"its {table} part is missing"
    size = path.stat().st_size
    if size != rec["bytes"]:
        return f"its {table} part has {size} bytes, {rec['bytes']} were written"
    if digest and _digest(path)["sha256"] != rec["sha256"]:
        return f"its {table} part differs from what was written (sha256)"
    try:
        n = pq.read_metadata(path).num_rows
    except (OSError, pa.ArrowException) as exc:
        return f"its {table} part cannot be read ({exc})"
    if n != rec["rows"]:
        return f"its {table} part has {n} rows, {rec['rows']} were written"
    return None


def _records(manifest: dict | None) -> dict[int, dict]:
    """The manifest's record of written batches (malformed entries are left out, so that
    their batches are computed again)."""
    parts = (manifest or {}).get("parts")
    if not isinstance(parts, dict):
        return {}
    return {int(b): rec for b, rec in parts.items()
            if isinstance(b, str) and b.isascii() and b.isdigit() and _valid_record(rec)}


def _describe_holder(fd: int) -> str:
    """The holder recorded in a lock file (pid, host, start time), or why it is unknown."""
    try:
        info = json.loads(os.pread(fd, 4096, 0).decode() or "null")
        return (f"pid {int(info['pid'])} on host {info['host']}, started "
                f"{info['started']}")
    except (OSError, ValueError, TypeError, KeyError):
        return "holder not recorded yet"


@dataclass(frozen=True)
class _Survey:
    """What a directory holds, by the dataset's names."""

    foreign: list[str]      # entries that are not part of a dataset
    parts: dict[str, int]   # table -> number of part files
    marks: list[str]        # entries only a dataset has (table dirs, provenance, lock)


def _survey(root: Path) -> _Survey:
    tables = {f"{t}.parquet": t for t in TABLES}
    foreign, marks, parts = [], [], {}
    for entry in sorted(root.iterdir()):
        name = entry.name
        if name in tables and entry.is_dir():
            files = [p.name for p in entry.iterdir()]
            foreign += [f"{name}/{f}" for f in files if not PART_NAME.fullmatch(f)]
            parts[tables[name]] = sum(bool(PART_NAME.fullmatch(f)) for f in files)
            marks.append(name)
        elif name in (PROVENANCE, LOCK) and entry.is_file():
            marks.append(name)
        elif not ((name == MANIFEST and entry.is_file()) or (name == TMP_DIR and entry.is_dir())):
            foreign.append(name)
    return _Survey(foreign=foreign, parts=parts, marks=marks)


class DatasetWriter:
    """A dataset directory being written (see the module docstring for the layout; the
    reader is :func:`read_dataset`).

    Use: ``with writer.writing(manifest, fresh=..., config_text=..., resolved=...) as
    prepared:`` then :meth:`verify`, :meth:`write_batch` for each missing batch, and
    :meth:`finish`.
    """

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.tmp = self.root / TMP_DIR
        self.manifest: Manifest | None = None     # set while writing
        self.records: dict[int, dict] = {}        # batch -> table -> record
        self._flushed = self._flush_cost = 0.0    # monotonic time and duration of the last
        self._unflushed = False                   # manifest write; records not in it yet

    # -- paths
    def table_dir(self, table: str) -> Path:
        return table_dir(self.root, table)

    def part_path(self, table: str, batch: int) -> Path:
        return part_path(self.root, table, batch)

    # -- checks (no writes)
    def read_manifest(self) -> dict | None:
        """The manifest, None if there is none; DatasetError if it is unreadable."""
        return read_manifest(self.root)

    def check(self, manifest: Manifest, *, fresh: bool) -> None:
        """Raise DatasetError unless ``manifest``'s dataset may be written into the directory
        (``fresh``: after deleting what is there). Writes nothing.

        - absent: its nearest existing parent must be a directory;
        - an entry that is not a dataset's (e.g. ``thesis.tex``): refused, even with
          ``fresh``; so is a foreign ``manifest.json`` with nothing else of a dataset;
        - a dataset of another config or schema version, a damaged or missing manifest
          beside part files: refused unless ``fresh``.
        """
        root = self.root
        check_dir_name(root)
        with _os_errors(root, "look up the directory"):
            exists = root.exists()
        if not exists:
            parent = next((p for p in root.absolute().parents if p.exists()), None)
            if parent is not None and not parent.is_dir():
                raise DatasetError(f"{root}: cannot create the dataset directory: {parent} "
                                   f"is a file, not a directory")
            return
        if not root.is_dir():
            raise DatasetError(f"{root}: exists and is not a directory")
        with _os_errors(root, "read the directory"):
            survey = _survey(root)
        if survey.foreign:
            shown = ", ".join(survey.foreign[:5]) + (", ..." if len(survey.foreign) > 5 else "")
            raise DatasetError(f"{root}: not empty and not a pipeline dataset (it holds "
                               f"{shown}); refusing to write into it or delete anything in "
                               f"it, even with --fresh")
        n_parts = sum(survey.parts.values())
        try:
            found = self.read_manifest()
        except DatasetError as exc:
            if not survey.marks:
                raise DatasetError(f"{exc}; nothing else of a pipeline dataset is there, so it "
                                   f"is not deleted, even with --fresh") from None
            if not fresh:
                raise DatasetError(f"{exc}; the directory holds a pipeline dataset "
                                   f"({n_parts} part files): use --fresh to delete it and start "
                                   f"over, or --out to write elsewhere") from None
            return
        if found is None:
            if n_parts and not fresh:
                raise DatasetError(f"{root}: a pipeline dataset without its {MANIFEST} "
                                   f"({n_parts} part files that cannot be verified): use --fresh "
                                   f"to delete it and start over, or --out to write elsewhere")
            return
        if found.get("format") != FORMAT:
            if not survey.marks:
                raise DatasetError(f"{root}: not a pipeline dataset ({MANIFEST} is not one: "
                                   f"format {found.get('format')!r}, expected {FORMAT!r}); "
                                   f"refusing to write into it or delete it, even with --fresh")
            if not fresh:
                raise DatasetError(f"{root / MANIFEST}: not a pipeline manifest (format "
                                   f"{found.get('format')!r}) beside a pipeline dataset: use "
                                   f"--fresh to delete it and start over")
            return
        if fresh:
            return
        if found.get("schema_version") != SCHEMA_VERSION:
            raise DatasetError(f"{root}: holds a dataset of schema version "
                               f"{found.get('schema_version')!r}; this version of pipeline "
                               f"writes schema {SCHEMA_VERSION!r} and cannot resume it: use "
                               f"--fresh to recompute it, or --out to write elsewhere")
        if found.get("config_hash") != manifest.config_hash:
            raise DatasetError(f"{root}: holds the dataset of another config (name "
                               f"{found.get('name')!r}, config hash "
                               f"{str(found.get('config_hash'))[:12]}); use --fresh to replace "
                               f"it or --out to write elsewhere")

    # -- writing
    @contextlib.contextmanager
    def writing(self, manifest: Manifest, *, fresh: bool, config_text: str,
                resolved: dict, urdfs: dict[str, str] | None = None) -> Iterator[Prepared]:
        """Check the directory (:meth:`check`), create it, hold its lock for the block, and
        prepare it: delete the old dataset if ``fresh``, create the layout, delete ``.tmp``,
        write ``provenance.json`` (with ``urdfs``, see :func:`config_provenance`) and the
        manifest (keeping the record of a resumed dataset's batches; :meth:`verify` checks
        them).

        Raises DatasetError if the directory may not be written, or another process holds
        its lock (the message names it)."""
        self.check(manifest, fresh=fresh)
        with self._lock():
            self.check(manifest, fresh=fresh)   # again, now that no one else writes
            removed = self.delete() if fresh else []
            previous = None if fresh else self.read_manifest()
            self.manifest, self.records = manifest, _records(previous)
            text = json.dumps(config_provenance(config_text=config_text, resolved=resolved,
                                                config_hash=manifest.config_hash,
                                                urdfs=urdfs)) + "\n"
            with _os_errors(self.root, "prepare the dataset directory", resume_hint=True):
                shutil.rmtree(self.tmp, ignore_errors=True)
                for table in TABLES:
                    self.table_dir(table).mkdir(exist_ok=True)
                _write_atomic(self.root / PROVENANCE, lambda p: p.write_text(text),
                              tmp_dir=self.tmp)
                self.write_manifest(complete=False)
            try:
                yield Prepared(previous=previous, removed=removed)
            finally:
                if self._unflushed:     # records of batches written since the last rewrite
                    with contextlib.suppress(OSError):
                        self.write_manifest(complete=False)
                self.manifest, self.records = None, {}

    @contextlib.contextmanager
    def _lock(self) -> Iterator[None]:
        """Create the directory and hold an exclusive ``fcntl.flock`` on ``DIR/.lock``; the
        holder (pid, host, start time) is written into it. The lock file is never deleted
        (a process waiting on a deleted lock file would lock a different file than the next
        one)."""
        with _os_errors(self.root, "create the dataset directory"):
            self.root.mkdir(parents=True, exist_ok=True)
            fd = os.open(self.root / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise DatasetError(f"{self.root}: another sweep is writing into this "
                                   f"directory ({_describe_holder(fd)}); wait for it to end, "
                                   f"or use --out to write elsewhere") from None
            except OSError as exc:
                raise DatasetError(f"{self.root / LOCK}: cannot lock: {exc.strerror}") from None
            holder = json.dumps({"pid": os.getpid(), "host": socket.gethostname(),
                                 "started": datetime.now(UTC).isoformat(
                                     timespec="seconds")})
            with _os_errors(self.root / LOCK, "write"):
                os.ftruncate(fd, 0)
                os.pwrite(fd, holder.encode() + b"\n", 0)
            yield
        finally:
            os.close(fd)    # releases the lock

    def delete(self) -> list[str]:
        """Remove what a dataset consists of (tables, manifest, provenance, .tmp; not the
        lock), nothing else; return a description of each thing removed."""
        removed = []
        manifest = self.root / MANIFEST
        if manifest.is_file():
            try:
                read_manifest(self.root)
                removed.append(MANIFEST)
            except DatasetError:
                removed.append(f"{MANIFEST} (damaged)")
        if (self.root / PROVENANCE).is_file():
            removed.append(PROVENANCE)
        for table in TABLES:
            if self.table_dir(table).is_dir():
                n = sum(1 for _ in self.table_dir(table).iterdir())
                removed.append(f"{table}.parquet ({n} part files)")
        if self.tmp.is_dir():
            removed.append(f"{TMP_DIR} (unfinished writes)")
        with _os_errors(self.root, "delete the old dataset"):
            for table in TABLES:
                shutil.rmtree(self.table_dir(table), ignore_errors=True)
            shutil.rmtree(self.tmp, ignore_errors=True)
            manifest.unlink(missing_ok=True)
            (self.root / PROVENANCE).unlink(missing_ok=True)
        return removed

    def write_manifest(self, *, complete: bool) -> None:
        """Write the manifest with the record of the batches written so far (atomically; one
        line per batch)."""
        start = time.monotonic()
        data = self._active().to_dict(complete=complete, parts=self.records)
        parts = ",\n".join(f"  {json.dumps(b)}: {json.dumps(r, separators=(',', ':'))}"
                           for b, r in data.pop("parts").items())
        text = json.dumps(data, indent=1)[:-2] + ',\n "parts": {\n' + parts + "\n }\n}\n"
        _write_atomic(self.root / MANIFEST, lambda p: p.write_text(text), tmp_dir=self.tmp)
        self._flushed = time.monotonic()
        self._flush_cost = self._flushed - start
        self._unflushed = False

    def _active(self) -> Manifest:
        if self.manifest is None:
            raise RuntimeError("DatasetWriter: not writing; use 'with writer.writing(...)'")
        return self.manifest

    # -- batches
    def _batch_problem(self, batch: int, rows: int, *, digest: bool) -> str | None:
        """Why batch ``batch`` (``rows`` cases) is not done, None if it is: recorded, its
        parts present with the recorded size and row count (footer), and, with ``digest``,
        the recorded sha256."""
        record = self.records.get(batch)
        if record is None:
            return "not recorded in the manifest"
        if record["cases"]["rows"] != rows:
            return f"the manifest records {record['cases']['rows']} cases, expected {rows}"
        for table in TABLES:
            problem = _part_problem(self.part_path(table, batch), record[table], digest=digest)
            if problem is not None:
                return problem
        return None

    def verify(self) -> tuple[set[int], list[str]]:
        """Check every recorded batch against its parts (size, sha256, footer row count):
        return the finished batches and a description of each damaged one. The parts of
        every other batch (damaged, or written but not recorded) and part files of no batch
        are deleted, so that they are computed again whole."""
        sizes = self._active().batch_sizes()
        done, damaged = set(), []
        with _os_errors(self.root, "verify the dataset", resume_hint=True):
            for batch, rows in enumerate(sizes):
                problem = self._batch_problem(batch, rows, digest=True)
                if problem is None:
                    done.add(batch)
                    continue
                if batch in self.records:
                    damaged.append(f"batch {batch}: {problem}")
                    del self.records[batch]
                for table in TABLES:
                    self.part_path(table, batch).unlink(missing_ok=True)
            for table in TABLES:
                for part in self.table_dir(table).glob("part-*.parquet"):
                    m = PART_NAME.fullmatch(part.name)
                    if m is None or int(m.group(1)) >= len(sizes):
                        part.unlink()
            self.records = {b: r for b, r in self.records.items() if b in done}
            self.write_manifest(complete=False)
        return done, damaged

    def write_batch(self, batch: int, tables: dict[str, pa.Table],
                    metadata: dict[str, str]) -> None:
        """Write one batch's parts atomically, the cases part last, then record them in the
        manifest (see :data:`MANIFEST_FLUSH_FACTOR`). On failure (e.g. disk full:
        DatasetError) the batch's parts are removed."""
        self._active()
        record = {}
        try:
            for name in WRITE_ORDER:
                table = tables[name].replace_schema_metadata(metadata)
                path = self.part_path(name, batch)
                with _os_errors(path, "write", resume_hint=True):
                    _write_atomic(path, lambda p, t=table: pq.write_table(
                        t, p, compression="zstd", use_dictionary=dictionary_columns(t.schema)),
                        tmp_dir=self.tmp)
                    record[name] = {"rows": table.num_rows, **_digest(path)}
            self.records[batch] = {t: record[t] for t in TABLES}
            self._unflushed = True
            if time.monotonic() - self._flushed >= MANIFEST_FLUSH_FACTOR * self._flush_cost:
                with _os_errors(self.root / MANIFEST, "write", resume_hint=True):
                    self.write_manifest(complete=False)
        except BaseException:
            self.records.pop(batch, None)
            for name in TABLES:
                self.part_path(name, batch).unlink(missing_ok=True)
            raise

    def finish(self) -> None:
        """Mark the dataset complete once every batch is recorded, its parts are in place as
        recorded and each table's parts read with one schema; remove ``.tmp``. DatasetError
        (and the dataset stays incomplete) otherwise."""
        sizes = self._active().batch_sizes()
        problems = [f"batch {b}: {p}" for b, rows in enumerate(sizes)
                    if (p := self._batch_problem(b, rows, digest=False)) is not None]
        for table in TABLES if not problems else ():
            schemas = [pq.read_schema(self.part_path(table, b)) for b in range(len(sizes))]
            if any(not s.equals(schemas[0], check_metadata=False) for s in schemas[1:]):
                problems.append(f"the parts of {table} have different schemas")
        if problems:
            raise DatasetError(f"{self.root}: not complete: " + "; ".join(problems[:5])
                               + "; rerun the same command to compute what is missing")
        with _os_errors(self.root / MANIFEST, "write", resume_hint=True):
            self.write_manifest(complete=True)
        shutil.rmtree(self.tmp, ignore_errors=True)


# ---------------------------------------------------------------------------------- reading

def read_manifest(root: str | Path) -> dict | None:
    """The manifest of the dataset in ``root``, None if there is none; DatasetError if it is
    not a JSON object."""
    path = Path(root) / MANIFEST
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path}: damaged manifest ({exc})") from None
    if not isinstance(data, dict):
        kind = {list: "array", str: "string", bool: "boolean", type(None): "null"}.get(
            type(data), "number")
        raise DatasetError(f"{path}: damaged or foreign manifest (a JSON {kind}, expected "
                           f"an object)")
    return data


def completeness_warning(manifest: dict, *, root: str | Path) -> str | None:
    """None if ``manifest`` says its dataset is complete, else what is missing and how to
    finish it (for the report's banner and the terminal)."""
    if manifest.get("complete") is True:
        return None
    n_cases, n_batches = manifest.get("n_cases", "?"), manifest.get("n_batches", "?")
    if isinstance(manifest.get("parts"), dict):
        records = _records(manifest)
        rows = sum(int(r["cases"]["rows"]) for r in records.values())
        written = f"{rows} of {n_cases} cases ({len(records)} of {n_batches} batches) written"
    else:   # schema 1: no record of the parts
        written = f"not every one of its {n_cases} cases written"
    return (f"incomplete dataset: {written}; the sweep was interrupted, failed or is still "
            f"running: rerun 'pipeline sweep' with its config and --out {root} to finish it")


def read_table(root: str | Path, table: str) -> pd.DataFrame:
    """One table of a dataset as a pandas DataFrame (rows in batch order)."""
    import pandas as pd

    if table not in TABLES:
        raise ValueError(f"unknown table {table!r}; expected one of {TABLES}")
    path = table_dir(root, table)
    if not path.is_dir():
        raise DatasetError(f"{path}: no such table directory")
    return pd.read_parquet(path)


def read_provenance(root: str | Path) -> dict[str, str]:
    """The provenance of a dataset, keys :mod:`pipeline.storage.schema`'s ``META_*``: the
    metadata of its first cases part (code and library versions, config hash), and the config
    as written and resolved from ``provenance.json`` (a schema-1 dataset has them in its
    parts). DatasetError if there is neither, or ``provenance.json`` is damaged."""
    root = Path(root)
    found: dict[str, str] = {}
    parts = sorted((root / "cases.parquet").glob("part-*.parquet"))
    if parts:
        meta = pq.read_schema(parts[0]).metadata or {}
        prefix = META_PREFIX.encode()
        found.update({k.decode(): v.decode() for k, v in meta.items() if k.startswith(prefix)})
    path = root / PROVENANCE
    if path.is_file():
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{path}: damaged provenance file ({exc})") from None
        if not isinstance(data, dict):
            raise DatasetError(f"{path}: damaged provenance file (expected a JSON object)")
        found.update({str(k): str(v) for k, v in data.items() if str(k).startswith(META_PREFIX)})
    if not found:
        raise DatasetError(f"{root}: no provenance (no {PROVENANCE} and no cases parts)")
    return found


@dataclass(frozen=True)
class StoredDataset:
    """A dataset as read from disk: its manifest, its tables and its provenance (see
    :func:`read_provenance`)."""

    path: Path
    manifest: dict
    cases: pd.DataFrame
    regions: pd.DataFrame
    boundary: pd.DataFrame
    provenance: dict[str, str]

    @functools.cached_property
    def urdfs(self) -> dict[str, str]:
        """sha256 -> text of the URDF files the dataset holds (:func:`stored_urdfs`)."""
        return stored_urdfs(self.provenance)

    def __repr__(self) -> str:
        rows = ", ".join(f"{t}: {len(getattr(self, t))} rows" for t in TABLES)
        return f"StoredDataset({str(self.path)!r}, name={self.manifest.get('name')!r}, {rows})"


def read_dataset(root: str | Path) -> StoredDataset:
    """Read the dataset in ``root``; DatasetError if it is missing, foreign or damaged (no
    manifest, a manifest without ``name``, a missing table, no batch written yet, or a table
    that cannot be read or lacks a column of :data:`pipeline.storage.schema.COLUMNS`)."""
    path = Path(root)
    if not path.exists():
        raise DatasetError(f"{path}: no such dataset directory")
    if not path.is_dir():
        raise DatasetError(f"{path}: not a directory; expected a dataset directory written "
                           f"by 'pipeline sweep' ({MANIFEST} + "
                           + "/".join(TABLES) + ".parquet)")
    manifest = read_manifest(path)
    if manifest is None:
        raise DatasetError(f"{path}: not a pipeline dataset (no {MANIFEST}); expected the "
                           f"output directory of 'pipeline sweep'")
    if "name" not in manifest:
        raise DatasetError(f"{path / MANIFEST}: foreign manifest (no 'name' key); expected a "
                           f"manifest written by 'pipeline sweep'")
    missing = [t for t in TABLES if not table_dir(path, t).exists()]
    if missing:
        raise DatasetError(f"{path}: dataset is missing "
                           + ", ".join(f"{t}.parquet" for t in missing))
    if not any((path / "cases.parquet").glob("part-*.parquet")):
        raise DatasetError(f"{path}: no batch written yet (0 of {manifest.get('n_cases', '?')} "
                           f"cases): the sweep was interrupted before its first batch, or is "
                           f"still running; rerun 'pipeline sweep' with its config and --out "
                           f"{path} to resume it")
    problems = _stored_part_problems(path, manifest)
    if problems:
        raise DatasetError(f"{path}: damaged dataset: " + "; ".join(problems[:5])
                           + ("; ..." if len(problems) > 5 else "")
                           + f"; rerun 'pipeline sweep' with its config and --out {path} to "
                           f"repair it")
    frames = {}
    for table in TABLES:
        where = table_dir(path, table)
        try:
            frames[table] = read_table(path, table)
        except (OSError, ValueError, pa.ArrowException) as exc:
            raise DatasetError(f"{where}: cannot read ({exc}); if the sweep was interrupted, "
                               f"rerun it to repair the dataset") from None
        lacking = [c for c in COLUMNS[table] if c not in frames[table].columns]
        if lacking:
            raise DatasetError(f"{where}: foreign table, missing columns " + ", ".join(lacking))
    ids = frames["cases"]["case_id"]
    if ids.duplicated().any():
        twice = sorted(set(ids[ids.duplicated()].astype(str)))
        raise DatasetError(f"{path / 'cases.parquet'}: damaged dataset: case_id "
                           + ", ".join(twice[:3]) + (" ..." if len(twice) > 3 else "")
                           + " stored more than once (a part copied or written twice); rerun "
                           f"'pipeline sweep' with --fresh and --out {path} to rebuild it")
    return StoredDataset(path=path, manifest=manifest, provenance=read_provenance(path),
                         **frames)


def _stored_part_problems(root: Path, manifest: dict) -> list[str]:
    """What does not match the manifest's record of the parts (schema 2 and later, whose
    manifest records them): every recorded part present with its recorded size, sha256 and
    footer row count (:func:`_part_problem`); a dataset marked complete also has every batch
    recorded and no other part file. A dataset still being written may hold a part whose
    record is not written yet (it is read)."""
    if not isinstance(manifest.get("parts"), dict):
        return []
    records = _records(manifest)
    problems = [f"batch {b}: {p}" for b, rec in sorted(records.items()) for t in TABLES
                if (p := _part_problem(part_path(root, t, b), rec[t], digest=True)) is not None]
    n_batches = manifest.get("n_batches")
    if manifest.get("complete") is True and isinstance(n_batches, int):
        problems += [f"batch {b}: not recorded in the manifest" for b in range(n_batches)
                     if b not in records]
        for t in TABLES:
            for part in sorted(table_dir(root, t).glob("part-*.parquet")):
                m = PART_NAME.fullmatch(part.name)
                if m is None or int(m.group(1)) not in records:
                    problems.append(f"{t}.parquet/{part.name}: a part the manifest does not "
                                    f"record")
    return problems
