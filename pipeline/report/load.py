"""Read a sweep dataset (cases / regions / boundary Parquet directories + manifest) and its
provenance, for the report. Reads only; never recomputes mechanics.

A dataset directory ``DATA_DIR`` holds ``manifest.json`` and the Parquet directories
``cases.parquet``, ``regions.parquet`` and ``boundary.parquet`` (each a directory of part files).
Every part file carries key-value metadata (``config``, ``resolved_config``, ``package_version``,
``git_commit``, ``library_versions``, ``schema_version``); missing keys are tolerated.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from pipeline.errors import DatasetError

TABLES = ("cases", "regions", "boundary")
#: the cases table's fixed columns; any other column is a sweep axis
FIXED_CASE_COLUMNS = (
    "case_id", "system", "policy", "balance", "torque_norm", "mu", "status", "message",
    "area", "area_error", "volume", "volume_error", "alpha_max", "alpha_min", "r_min", "r_max",
    "case", "index", "elapsed_s", "seconds", "runtime_s", "worker", "case_index", "batch",
    "class_b_pusher", "class_b_squeeze", "n_robots",
)
#: axes that get their own treatment (friction pairs, policies) rather than sweep line plots
SPECIAL_AXES = ("mu", "policy")
#: option axes: variants of a policy (shown side by side, never averaged or masked away)
OPTION_AXES = ("class_b_pusher", "class_b_squeeze", "torque_norm")
OPTION_DEFAULTS = {"class_b_pusher": "best", "class_b_squeeze": "contact_line", "torque_norm": "l2"}
REQUIRED = {
    "cases": ("case_id", "system", "policy", "status"),
    "regions": ("case_id", "region", "theta_start_deg", "theta_end_deg"),
    "boundary": ("case_id", "kind", "ax", "ay"),
}


@dataclass
class Dataset:
    """A loaded dataset. ``cases`` has extra derived columns: ``mu_pair`` (tuple of floats),
    ``friction`` (label like ``(0.5, 0.5)``) and ``spec`` (the resolved case dict or {})."""

    path: Path
    manifest: dict
    cases: pd.DataFrame
    regions: pd.DataFrame
    boundary: pd.DataFrame
    metadata: dict = field(default_factory=dict)  # str -> str, from the first part file
    config: dict | None = None  # raw YAML config, parsed
    resolved_config: dict | None = None
    sweep_axes: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        return str(self.manifest.get("name") or self.path.name)

    @property
    def ok_cases(self) -> pd.DataFrame:
        return self.cases[self.cases["status"] == "ok"]

    @property
    def failed_cases(self) -> pd.DataFrame:
        return self.cases[self.cases["status"] != "ok"]

    def report_section(self) -> dict:
        """The config's ``report:`` section (raw YAML first, then the resolved config)."""
        for cfg in (self.config, self.resolved_config):
            if isinstance(cfg, dict) and isinstance(cfg.get("report"), dict):
                return cfg["report"]
        return {}

    def numeric_axes(self) -> list[str]:
        """Sweep axes (besides mu and policy) whose values are numbers and that vary."""
        out = []
        for ax in self.sweep_axes:
            if ax in SPECIAL_AXES or ax not in self.cases.columns:
                continue
            col = pd.to_numeric(self.cases[ax], errors="coerce")
            if col.notna().all() and col.nunique() > 1:
                out.append(ax)
        return out

    def other_axes(self) -> list[str]:
        """Sweep axes besides mu, policy and the policy options that are present as columns."""
        return [a for a in self.sweep_axes
                if a not in SPECIAL_AXES + OPTION_AXES and a in self.cases.columns]

    def base_value(self, system: str, axis: str):
        """The system's unswept value of ``axis`` (from the resolved config), or None."""
        rc = self.resolved_config if isinstance(self.resolved_config, dict) else {}
        sysd = ((rc.get("systems") or {}).get(system) or {})
        node = sysd.get("system", sysd) if isinstance(sysd, dict) else None
        for part in axis.split("."):
            if isinstance(node, dict) and part in node:
                node = node[part]
            elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
                node = node[int(part)]
            else:
                node = None
                break
        if node is None or isinstance(node, dict):
            return OPTION_DEFAULTS.get(axis)
        return node

    def base_mask(self) -> pd.Series:
        """True for the cases whose other sweep axes (besides mu and policy) are at their
        system's base value -- the representative case of each system, friction and policy.
        Without a base value the most common value of the system's cases is used."""
        mask = pd.Series(True, index=self.cases.index)
        for ax in self.other_axes():
            col = self.cases[ax].map(_hashable)
            for system, idx in self.cases.groupby("system").groups.items():
                vals = col.loc[idx]
                if vals.astype(str).nunique() <= 1:
                    continue
                base = _hashable(self.base_value(str(system), ax))
                hit = vals.map(lambda v: _same(v, base)) if base is not None else None
                if hit is None or not hit.any():
                    mode = vals.astype(str).value_counts().index[0]
                    hit = vals.astype(str) == mode
                mask.loc[idx] &= hit.to_numpy()
        return mask

    def boundary_of(self, case_id: str, kind: str) -> pd.DataFrame:
        b = self._boundary_groups().get((case_id, kind))
        if b is None:
            return self.boundary.iloc[0:0]
        return b

    def regions_of(self, case_id: str) -> pd.DataFrame:
        r = self._region_groups().get(case_id)
        if r is None:
            return self.regions.iloc[0:0]
        return r

    # cached group-bys (the boundary table is the big one)
    def _boundary_groups(self) -> dict:
        if not hasattr(self, "_bg"):
            b = self.boundary
            sort = [c for c in ("k",) if c in b.columns]
            self._bg = {key: (g.sort_values(sort) if sort else g)
                        for key, g in b.groupby(["case_id", "kind"], sort=False)}
        return self._bg

    def _region_groups(self) -> dict:
        if not hasattr(self, "_rg"):
            r = self.regions
            sort = "piece" if "piece" in r.columns else "theta_start_deg"
            self._rg = {key: g.sort_values(sort) for key, g in r.groupby("case_id", sort=False)}
        return self._rg


#: values an option takes when the config does not set it (pipeline.config.system defaults)
OPTION_DEFAULTS = {"class_b_squeeze": "contact_line", "class_b_pusher": "best",
                   "torque_norm": "l2"}


#: metadata key spellings (after removing a ``pipeline.`` prefix) -> the names used here
METADATA_ALIASES = {"config_yaml": "config", "config_resolved": "resolved_config",
                    "version": "package_version"}


def _hashable(v):
    if isinstance(v, (list, tuple, np.ndarray)):
        return tuple(_hashable(x) for x in v)
    return v


def _same(a, b) -> bool:
    try:
        return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-9, atol=1e-12))
    except (TypeError, ValueError):
        return str(a) == str(b)


def _decode(v) -> str:
    return v.decode("utf-8", "replace") if isinstance(v, (bytes, bytearray)) else str(v)


def read_metadata(table_dir: Path) -> dict:
    """Key-value metadata of the first part file of a Parquet directory (str -> str)."""
    import pyarrow.parquet as pq

    files = sorted(table_dir.rglob("*.parquet")) if table_dir.is_dir() else [table_dir]
    for f in files:
        try:
            md = pq.read_schema(f).metadata or {}
        except Exception:  # noqa: BLE001 - a damaged part file is reported on read
            continue
        out = {}
        for k, v in md.items():
            k = _decode(k)
            if k in ("pandas", "ARROW:schema"):
                continue
            out[k] = _decode(v)
            short = k.removeprefix("pipeline.")
            out.setdefault(METADATA_ALIASES.get(short, short), out[k])
        return out
    return {}


def _json(text: str | None):
    if not text:
        return None
    try:
        return json.loads(text)
    except (ValueError, TypeError):
        return None


def _case_dict(v) -> dict:
    if isinstance(v, dict):
        return v
    if isinstance(v, (bytes, bytearray)):
        v = v.decode()
    if isinstance(v, str):
        d = _json(v)
        return d if isinstance(d, dict) else {}
    return {}


def _mu_tuple(v) -> tuple:
    if v is None:
        return ()
    if isinstance(v, float) and math.isnan(v):
        return ()
    try:
        return tuple(round(float(x), 6) for x in list(v))
    except TypeError:
        return (round(float(v), 6),)


def friction_label(mu: tuple) -> str:
    return "(" + ", ".join(f"{x:g}" for x in mu) + ")"


def _detect_axes(cases: pd.DataFrame, resolved: dict | None) -> list[str]:
    axes: list[str] = []
    if isinstance(resolved, dict):
        for k in (resolved.get("sweep") or {}):
            axes.append(str(k))
        for s in (resolved.get("systems") or {}).values():
            if isinstance(s, dict):
                for k in (s.get("sweep") or {}):
                    if str(k) not in axes:
                        axes.append(str(k))
    for c in cases.columns:
        if c not in FIXED_CASE_COLUMNS and c not in axes:
            axes.append(c)
    return axes


def load_dataset(data_dir) -> Dataset:
    """Read ``data_dir``; raise DatasetError if it is missing, foreign or damaged."""
    path = Path(data_dir)
    if not path.exists():
        raise DatasetError(f"{path}: no such dataset directory")
    if not path.is_dir():
        raise DatasetError(f"{path}: not a directory; expected a dataset directory written "
                           f"by 'pipeline sweep' (manifest.json + cases/regions/boundary.parquet)")
    mf = path / "manifest.json"
    if not mf.is_file():
        raise DatasetError(f"{path}: not a pipeline dataset (no manifest.json); expected the "
                           f"output directory of 'pipeline sweep'")
    try:
        manifest = json.loads(mf.read_text())
    except ValueError as exc:
        raise DatasetError(f"{mf}: damaged manifest ({exc})") from None
    if not isinstance(manifest, dict) or "name" not in manifest:
        raise DatasetError(f"{mf}: foreign manifest (no 'name' key); expected a manifest "
                           f"written by 'pipeline sweep'")
    missing = [t for t in TABLES if not (path / f"{t}.parquet").exists()]
    if missing:
        raise DatasetError(f"{path}: dataset is missing "
                           + ", ".join(f"{t}.parquet" for t in missing))
    frames = {}
    for t in TABLES:
        try:
            frames[t] = pd.read_parquet(path / f"{t}.parquet")
        except Exception as exc:  # noqa: BLE001
            raise DatasetError(f"{path / (t + '.parquet')}: cannot read ({exc})") from None
        lacking = [c for c in REQUIRED[t] if c not in frames[t].columns]
        if lacking:
            raise DatasetError(f"{path / (t + '.parquet')}: foreign table, missing columns "
                               + ", ".join(lacking))
    metadata = read_metadata(path / "cases.parquet")
    config = None
    if metadata.get("config"):
        try:
            config = yaml.safe_load(metadata["config"])
        except yaml.YAMLError:
            config = None
    resolved = _json(metadata.get("resolved_config"))
    cases = frames["cases"].copy()
    cases["case_id"] = cases["case_id"].astype(str)
    cases["spec"] = [_case_dict(v) for v in cases["case"]] if "case" in cases.columns \
        else [{} for _ in range(len(cases))]
    if "mu" in cases.columns:
        mus = [_mu_tuple(v) for v in cases["mu"]]
    else:
        mus = [()] * len(cases)
    # fall back to the contacts' mu in the case JSON
    mus = [m if m else tuple(round(float(r.get("contact", {}).get("mu", float("nan"))), 6)
                             for r in s.get("robots", []))
           for m, s in zip(mus, cases["spec"])]
    cases["mu_pair"] = mus
    cases["friction"] = [friction_label(m) for m in mus]
    for c in ("area", "volume", "alpha_max", "alpha_min", "r_min", "r_max", "area_error"):
        if c not in cases.columns:
            cases[c] = np.nan
        cases[c] = pd.to_numeric(cases[c], errors="coerce")
    if "message" not in cases.columns:
        cases["message"] = ""
    cases["message"] = cases["message"].fillna("").astype(str)
    regions = frames["regions"].copy()
    regions["case_id"] = regions["case_id"].astype(str)
    for c in ("klass", "pusher"):
        if c not in regions.columns:
            regions[c] = ""
        regions[c] = regions[c].fillna("").astype(str)
    for c in ("area", "ellipse_area", "ellipsoid_volume"):
        if c not in regions.columns:
            regions[c] = np.nan
        regions[c] = pd.to_numeric(regions[c], errors="coerce")
    if "piece" not in regions.columns:
        regions["piece"] = regions.groupby("case_id").cumcount()
    boundary = frames["boundary"]
    boundary["case_id"] = boundary["case_id"].astype(str)
    axes = _detect_axes(frames["cases"], resolved)
    return Dataset(path=path, manifest=manifest, cases=cases, regions=regions,
                   boundary=boundary, metadata=metadata, config=config,
                   resolved_config=resolved, sweep_axes=axes)


def provenance(ds: Dataset) -> dict:
    """Provenance facts for the report (missing ones are 'unknown')."""
    md = ds.metadata
    libs = _json(md.get("library_versions")) or {}
    return {
        "dataset": str(ds.path),
        "name": ds.name,
        "schema_version": md.get("schema_version") or str(ds.manifest.get("schema_version", "unknown")),
        "config_hash": str(ds.manifest.get("config_hash", "unknown")),
        "package_version": md.get("package_version", "unknown"),
        "git_commit": md.get("git_commit", "unknown"),
        "git_dirty": md.get("git_dirty", "unknown"),
        "complete": ds.manifest.get("complete", "unknown"),
        "library_versions": libs if isinstance(libs, dict) else {},
        "config": md.get("config", ""),
        "manifest": ds.manifest,
    }
