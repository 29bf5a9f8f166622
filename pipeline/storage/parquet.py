"""The dataset on disk: three Parquet tables, each a directory of part files.

Layout of a dataset directory ``DIR``::

    DIR/manifest.json                     # format, schema version, config hash (foreign check)
    DIR/cases.parquet/part-00000.parquet  # one part per batch and table
    DIR/regions.parquet/part-00000.parquet
    DIR/boundary.parquet/part-00000.parquet
    DIR/.tmp/                             # parts being written (never inside a table dir)

A part is written to ``DIR/.tmp`` and moved into its table directory with ``os.replace``
(atomic), so a reader never sees a truncated file. Within a batch the boundary and regions
parts are moved first and the cases part last: a batch is done exactly when its cases part
exists. On resume, orphan parts (no cases part) and ``.tmp`` are deleted.

Every part file carries the provenance key-value metadata of :func:`provenance`.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass, field
from importlib import metadata as importlib_metadata
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.errors import DatasetError

SCHEMA_VERSION = "1"
FORMAT = "pipeline-dataset"
TABLES = ("cases", "regions", "boundary")
#: write order within a batch: cases last marks the batch done
WRITE_ORDER = ("boundary", "regions", "cases")
MANIFEST = "manifest.json"
TMP_DIR = ".tmp"
LIBRARIES = ("numpy", "pandas", "pyarrow", "joblib", "pin", "scipy", "pyyaml", "dask")

_F64 = pa.float64()
_STR = pa.string()
_LIST = pa.list_(pa.float64())
AXIS_TYPES = {"double": _F64, "list": _LIST, "string": _STR}

#: columns of ``cases`` before the sweep-axis columns
CASE_FIELDS = [
    ("case_id", _STR), ("case_index", pa.int64()), ("batch", pa.int32()), ("system", _STR),
    ("policy", _STR), ("balance", _STR), ("torque_norm", _STR), ("class_b_pusher", _STR),
    ("class_b_squeeze", _STR), ("mu", _LIST), ("n_robots", pa.int32()), ("status", _STR),
    ("message", _STR), ("area", _F64), ("area_error", _F64), ("volume", _F64),
    ("volume_error", _F64), ("alpha_max", _F64), ("alpha_min", _F64), ("r_min", _F64),
    ("r_max", _F64),
]
SUMMARY_KEYS = ("area", "area_error", "volume", "volume_error", "alpha_max", "alpha_min",
                "r_min", "r_max")
REGIONS_SCHEMA = pa.schema([
    ("case_id", _STR), ("piece", pa.int32()), ("region", _STR), ("theta_start_deg", _F64),
    ("theta_end_deg", _F64), ("klass", _STR), ("pusher", _STR), ("area", _F64),
    ("ellipse_area", _F64), ("ellipsoid_volume", _F64),
])
BOUNDARY_SCHEMA = pa.schema([
    ("case_id", _STR), ("kind", _STR), ("k", pa.int32()), ("dx", _F64), ("dy", _F64),
    ("dalpha", _F64), ("radius", _F64), ("ax", _F64), ("ay", _F64), ("alpha", _F64),
    ("region", _STR), ("klass", _STR), ("pusher", _STR), ("forces", _LIST), ("torques", _LIST),
    ("internal", _F64),
])


# ---------------------------------------------------------------------------------- schemas

def cases_schema(axis_kinds: dict[str, str]) -> pa.Schema:
    """The cases schema: fixed columns, one column per sweep axis (named by its key; axes
    that are fixed columns, e.g. ``policy`` or ``mu``, are not repeated), then ``case``."""
    fixed = {name for name, _ in CASE_FIELDS}
    axes = [(k, AXIS_TYPES[kind]) for k, kind in axis_kinds.items() if k not in fixed]
    return pa.schema(CASE_FIELDS + axes + [("case", _STR)])


def _list_array(values: np.ndarray) -> pa.Array:
    """``(N, w)`` floats -> a list<double> array of N rows of w values."""
    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    width = values.shape[1] if values.ndim == 2 else 0
    offsets = pa.array(np.arange(n + 1, dtype=np.int32) * width)
    return pa.ListArray.from_arrays(offsets, pa.array(values.reshape(-1), type=_F64))


def _strings(values) -> pa.Array:
    return pa.array([str(v) for v in np.asarray(values).reshape(-1)], type=_STR)


def boundary_table(*, case_id: str, kind: str, boundary) -> pa.Table:
    """Rows of one sampled boundary (a ``Case.boundary`` result) for one kind of sampling."""
    d = np.asarray(boundary.directions, dtype=float).reshape(-1, 3)
    p = np.asarray(boundary.point, dtype=float).reshape(-1, 3)
    n = d.shape[0]
    cols = {
        "case_id": pa.array([case_id] * n, type=_STR),
        "kind": pa.array([kind] * n, type=_STR),
        "k": pa.array(np.arange(n, dtype=np.int32)),
        "dx": d[:, 0], "dy": d[:, 1], "dalpha": d[:, 2],
        "radius": np.asarray(boundary.radius, dtype=float),
        "ax": p[:, 0], "ay": p[:, 1], "alpha": p[:, 2],
        "region": _strings(boundary.region), "klass": _strings(boundary.klass),
        "pusher": _strings(boundary.pusher),
        "forces": _list_array(boundary.forces), "torques": _list_array(boundary.torques),
        "internal": np.asarray(boundary.internal, dtype=float),
    }
    return pa.Table.from_pydict(cols, schema=BOUNDARY_SCHEMA)


def _optional(x) -> float | None:
    return None if x is None else float(x)


def regions_table(*, case_id: str, pieces) -> pa.Table:
    """Rows of one case's pieces (``Case.pieces()``)."""
    rows = [{"case_id": case_id, "piece": int(p.piece), "region": str(p.region),
             "theta_start_deg": float(p.theta_start_deg), "theta_end_deg": float(p.theta_end_deg),
             "klass": str(p.klass), "pusher": str(p.pusher), "area": float(p.area),
             "ellipse_area": _optional(p.ellipse_area),
             "ellipsoid_volume": _optional(p.ellipsoid_volume)} for p in pieces]
    return pa.Table.from_pylist(rows, schema=REGIONS_SCHEMA)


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


def provenance(*, config_text: str, resolved: dict, config_hash: str,
               code: dict[str, str] | None = None) -> dict[str, str]:
    """Key-value metadata written into every part file (all values are strings)."""
    code = code or code_version()
    return {
        "pipeline.schema_version": SCHEMA_VERSION,
        "pipeline.version": code["version"],
        "pipeline.git_commit": code["git_commit"],
        "pipeline.git_dirty": code["git_dirty"],
        "pipeline.config_hash": config_hash,
        "pipeline.config_yaml": config_text,
        "pipeline.config_resolved": json.dumps(resolved, sort_keys=True, default=str),
        "pipeline.library_versions": json.dumps({lib: _version(lib) for lib in LIBRARIES}),
    }


# ---------------------------------------------------------------------------------- dataset

@dataclass(frozen=True)
class Manifest:
    """What identifies a dataset: written to ``DIR/manifest.json`` before any part."""

    name: str
    config_hash: str
    n_cases: int
    n_batches: int
    batch_size: int
    code: dict = field(default_factory=dict)  # see code_version(); informative only

    def to_dict(self, *, complete: bool = False) -> dict:
        return {"format": FORMAT, "schema_version": SCHEMA_VERSION, "name": self.name,
                "config_hash": self.config_hash, "n_cases": self.n_cases,
                "n_batches": self.n_batches, "batch_size": self.batch_size,
                "tables": list(TABLES), "code": self.code, "complete": complete}


def _write_atomic(path: Path, write, *, tmp_dir: Path) -> None:
    """Write a file through ``write(tmp_path)`` in ``tmp_dir``, fsync it, then rename it."""
    tmp_dir.mkdir(parents=True, exist_ok=True)
    tmp = tmp_dir / f"{path.parent.name}.{path.name}.{os.getpid()}.tmp"
    write(tmp)
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, path)


class Dataset:
    """A dataset directory being written (see the module docstring for the layout)."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self.tmp = self.root / TMP_DIR

    # -- paths
    def table_dir(self, table: str) -> Path:
        return self.root / f"{table}.parquet"

    def part_path(self, table: str, batch: int) -> Path:
        return self.table_dir(table) / f"part-{batch:05d}.parquet"

    # -- manifest
    def read_manifest(self) -> dict | None:
        """The manifest, None if there is none; DatasetError if it is unreadable."""
        path = self.root / MANIFEST
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise DatasetError(f"{path}: damaged manifest ({exc}); rerun with --fresh") from None

    def check(self, manifest: Manifest, *, fresh: bool) -> None:
        """Refuse a directory that is not ours or holds another config's dataset.

        A directory without a manifest must be empty (or absent); it is never deleted, not
        even with ``fresh``. A manifest of another config is refused unless ``fresh``.
        """
        if not self.root.exists():
            return
        if not self.root.is_dir():
            raise DatasetError(f"{self.root}: exists and is not a directory")
        found = self.read_manifest()
        if found is None:
            if any(self.root.iterdir()):
                raise DatasetError(f"{self.root}: not empty and not a pipeline dataset (no "
                                   f"{MANIFEST}); refusing to write into it, even with --fresh")
            return
        same = (found.get("format") == FORMAT and found.get("schema_version") == SCHEMA_VERSION
                and found.get("config_hash") == manifest.config_hash)
        if not same and not fresh:
            raise DatasetError(f"{self.root}: holds the dataset of another config (name "
                               f"{found.get('name')!r}, config hash "
                               f"{str(found.get('config_hash'))[:12]}); use --fresh to replace "
                               f"it or --out to write elsewhere")

    def prepare(self, manifest: Manifest, *, fresh: bool) -> dict | None:
        """Check, optionally wipe (``fresh``), create the layout, clean up after a crash and
        write the manifest. Return the manifest found before (None if new or wiped)."""
        self.check(manifest, fresh=fresh)
        previous = self.read_manifest()
        if fresh and previous is not None:
            self.delete()
            previous = None
        self.root.mkdir(parents=True, exist_ok=True)
        shutil.rmtree(self.tmp, ignore_errors=True)
        for table in TABLES:
            self.table_dir(table).mkdir(exist_ok=True)
        self.write_manifest(manifest, complete=False)
        return previous

    def delete(self) -> None:
        """Remove what a dataset consists of (tables, manifest, .tmp), nothing else."""
        for table in TABLES:
            shutil.rmtree(self.table_dir(table), ignore_errors=True)
        shutil.rmtree(self.tmp, ignore_errors=True)
        (self.root / MANIFEST).unlink(missing_ok=True)

    def write_manifest(self, manifest: Manifest, *, complete: bool) -> None:
        text = json.dumps(manifest.to_dict(complete=complete), indent=2) + "\n"
        _write_atomic(self.root / MANIFEST, lambda p: p.write_text(text), tmp_dir=self.tmp)

    # -- batches
    def _cases_part_ok(self, batch: int, n_rows: int) -> bool:
        path = self.part_path("cases", batch)
        if not path.exists():
            return False
        try:
            return pq.read_metadata(path).num_rows == n_rows
        except (OSError, pa.ArrowException):
            return False

    def done_batches(self, sizes: list[int]) -> set[int]:
        """Indices of finished batches (``sizes[b]`` = cases in batch b). Parts of unfinished
        batches are deleted, so that they are rewritten whole."""
        done = set()
        for batch, n_rows in enumerate(sizes):
            if self._cases_part_ok(batch, n_rows) and all(
                    self.part_path(t, batch).exists() for t in TABLES):
                done.add(batch)
                continue
            for table in TABLES:
                self.part_path(table, batch).unlink(missing_ok=True)
        return done

    def write_batch(self, batch: int, tables: dict[str, pa.Table],
                    metadata: dict[str, str]) -> None:
        """Write one batch's parts atomically, the cases part last."""
        for name in WRITE_ORDER:
            table = tables[name].replace_schema_metadata(metadata)
            _write_atomic(self.part_path(name, batch),
                          lambda p, t=table: pq.write_table(t, p, compression="zstd"),
                          tmp_dir=self.tmp)

    def finish(self, manifest: Manifest) -> None:
        """Mark the dataset complete and remove ``.tmp``."""
        self.write_manifest(manifest, complete=True)
        shutil.rmtree(self.tmp, ignore_errors=True)


# ---------------------------------------------------------------------------------- reading

def read_table(root: str | Path, table: str):
    """One table of a dataset as a pandas DataFrame (rows in batch order)."""
    import pandas as pd

    if table not in TABLES:
        raise ValueError(f"unknown table {table!r}; expected one of {TABLES}")
    path = Path(root) / f"{table}.parquet"
    if not path.is_dir():
        raise DatasetError(f"{path}: no such table directory")
    return pd.read_parquet(path)


def read_provenance(root: str | Path) -> dict[str, str]:
    """The provenance metadata of a dataset's first cases part."""
    parts = sorted((Path(root) / "cases.parquet").glob("part-*.parquet"))
    if not parts:
        raise DatasetError(f"{root}: no cases parts")
    meta = pq.read_schema(parts[0]).metadata or {}
    return {k.decode(): v.decode() for k, v in meta.items() if k.startswith(b"pipeline.")}
