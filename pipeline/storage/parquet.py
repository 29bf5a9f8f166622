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

Every part file carries the provenance key-value metadata of :func:`provenance`. The tables'
columns and types, and the metadata keys, are defined in :mod:`pipeline.storage.schema`;
:class:`DatasetWriter` writes a dataset, :func:`read_dataset` reads one.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass, field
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
    FORMAT,
    MANIFEST,
    META_CONFIG_HASH,
    META_CONFIG_RESOLVED,
    META_CONFIG_YAML,
    META_GIT_COMMIT,
    META_GIT_DIRTY,
    META_LIBRARY_VERSIONS,
    META_PREFIX,
    META_SCHEMA_VERSION,
    META_VERSION,
    REGIONS_SCHEMA,
    SCHEMA_VERSION,
    TABLES,
    TMP_DIR,
    WRITE_ORDER,
)

if TYPE_CHECKING:
    import pandas as pd

LIBRARIES = ("numpy", "pandas", "pyarrow", "joblib", "pin", "scipy", "pyyaml", "dask")


# ---------------------------------------------------------------------------------- tables

def _list_array(values: np.ndarray) -> pa.Array:
    """``(N, w)`` floats -> a list<double> array of N rows of w values."""
    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    width = values.shape[1] if values.ndim == 2 else 0
    offsets = pa.array(np.arange(n + 1, dtype=np.int32) * width)
    return pa.ListArray.from_arrays(offsets, pa.array(values.reshape(-1), type=pa.float64()))


def _strings(values) -> pa.Array:
    return pa.array([str(v) for v in np.asarray(values).reshape(-1)], type=pa.string())


def boundary_table(*, case_id: str, kind: str, boundary) -> pa.Table:
    """Rows of one sampled boundary (a ``Case.boundary`` result) for one kind of sampling."""
    d = np.asarray(boundary.directions, dtype=float).reshape(-1, 3)
    p = np.asarray(boundary.point, dtype=float).reshape(-1, 3)
    n = d.shape[0]
    cols = {
        "case_id": pa.array([case_id] * n, type=pa.string()),
        "kind": pa.array([kind] * n, type=pa.string()),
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
        META_SCHEMA_VERSION: SCHEMA_VERSION,
        META_VERSION: code["version"],
        META_GIT_COMMIT: code["git_commit"],
        META_GIT_DIRTY: code["git_dirty"],
        META_CONFIG_HASH: config_hash,
        META_CONFIG_YAML: config_text,
        META_CONFIG_RESOLVED: json.dumps(resolved, sort_keys=True, default=str),
        META_LIBRARY_VERSIONS: json.dumps({lib: _version(lib) for lib in LIBRARIES}),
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


class DatasetWriter:
    """A dataset directory being written (see the module docstring for the layout; the
    reader is :func:`read_dataset`)."""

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
        return read_manifest(self.root)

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

def read_manifest(root: str | Path) -> dict | None:
    """The manifest of the dataset in ``root``, None if there is none; DatasetError if it is
    not JSON."""
    path = Path(root) / MANIFEST
    if not path.exists():
        return None
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{path}: damaged manifest ({exc}); rerun with --fresh") from None


def read_table(root: str | Path, table: str) -> pd.DataFrame:
    """One table of a dataset as a pandas DataFrame (rows in batch order)."""
    import pandas as pd

    if table not in TABLES:
        raise ValueError(f"unknown table {table!r}; expected one of {TABLES}")
    path = Path(root) / f"{table}.parquet"
    if not path.is_dir():
        raise DatasetError(f"{path}: no such table directory")
    return pd.read_parquet(path)


def read_provenance(root: str | Path) -> dict[str, str]:
    """The provenance metadata of a dataset's first cases part (the ``META_*`` keys of
    :mod:`pipeline.storage.schema` that it has)."""
    parts = sorted((Path(root) / "cases.parquet").glob("part-*.parquet"))
    if not parts:
        raise DatasetError(f"{root}: no cases parts")
    meta = pq.read_schema(parts[0]).metadata or {}
    prefix = META_PREFIX.encode()
    return {k.decode(): v.decode() for k, v in meta.items() if k.startswith(prefix)}


@dataclass(frozen=True)
class StoredDataset:
    """A dataset as read from disk: its manifest, its tables and the provenance metadata
    of its first cases part (see :func:`read_provenance`)."""

    path: Path
    manifest: dict
    cases: pd.DataFrame
    regions: pd.DataFrame
    boundary: pd.DataFrame
    provenance: dict[str, str]

    def __repr__(self) -> str:
        rows = ", ".join(f"{t}: {len(getattr(self, t))} rows" for t in TABLES)
        return f"StoredDataset({str(self.path)!r}, name={self.manifest.get('name')!r}, {rows})"


def read_dataset(root: str | Path) -> StoredDataset:
    """Read the dataset in ``root``; DatasetError if it is missing, foreign or damaged (no
    manifest, a manifest without ``name``, a missing table, or a table that lacks a column
    of :data:`pipeline.storage.schema.COLUMNS`)."""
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
    if not isinstance(manifest, dict) or "name" not in manifest:
        raise DatasetError(f"{path / MANIFEST}: foreign manifest (no 'name' key); expected a "
                           f"manifest written by 'pipeline sweep'")
    missing = [t for t in TABLES if not (path / f"{t}.parquet").exists()]
    if missing:
        raise DatasetError(f"{path}: dataset is missing "
                           + ", ".join(f"{t}.parquet" for t in missing))
    frames = {}
    for table in TABLES:
        where = path / f"{table}.parquet"
        try:
            frames[table] = read_table(path, table)
        except (OSError, ValueError, pa.ArrowException) as exc:
            raise DatasetError(f"{where}: cannot read ({exc})") from None
        lacking = [c for c in COLUMNS[table] if c not in frames[table].columns]
        if lacking:
            raise DatasetError(f"{where}: foreign table, missing columns " + ", ".join(lacking))
    return StoredDataset(path=path, manifest=manifest, provenance=read_provenance(path),
                         **frames)
