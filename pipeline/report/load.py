"""The dataset as the report sees it: :func:`pipeline.storage.read_dataset`'s tables,
manifest and provenance, with derived columns on top. Reads only; never recomputes mechanics.

The schema (tables, columns, metadata keys) is :mod:`pipeline.storage.schema`'s.
"""
from __future__ import annotations

import functools
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
import yaml

from pipeline.config import BUILTIN_DEFAULTS
from pipeline.storage import read_dataset, stored_urdfs
from pipeline.storage.schema import (
    CASE_FIXED_COLUMNS,
    CASE_JSON,
    EMPTY_STATUSES,
    META_CONFIG_RESOLVED,
    META_CONFIG_YAML,
    META_GIT_COMMIT,
    META_GIT_DIRTY,
    META_LIBRARY_VERSIONS,
    META_SCHEMA_VERSION,
    META_VERSION,
    RESULT_STATUSES,
    SUMMARY_KEYS,
)

#: axes that get their own treatment (friction pairs, policies) rather than sweep line plots
SPECIAL_AXES = ("mu", "policy")
#: option axes: variants of a policy (shown side by side, never averaged or masked away), in
#: the order a variant's label names them
OPTION_AXES = ("class_b_squeeze", "class_b_pusher", "torque_norm")
#: the value of each option axis when the config does not set it
OPTION_DEFAULTS = {k: BUILTIN_DEFAULTS[k] for k in OPTION_AXES}


@dataclass
class LoadedDataset:
    """A dataset loaded for the report. ``cases`` has extra derived columns: ``mu_pair``
    (tuple of floats), ``friction`` (label like ``(0.5, 0.5)``) and ``spec`` (the resolved
    case dict or {})."""

    path: Path
    manifest: dict
    cases: pd.DataFrame
    regions: pd.DataFrame
    boundary: pd.DataFrame
    metadata: dict = field(default_factory=dict)  # provenance: META_* key -> str
    config: dict | None = None  # raw YAML config, parsed
    resolved_config: dict | None = None
    sweep_axes: list[str] = field(default_factory=list)

    @functools.cached_property
    def urdfs(self) -> dict[str, str]:
        """sha256 -> text of the URDF files the dataset holds (provenance
        :data:`~pipeline.storage.schema.META_URDFS`, :func:`pipeline.storage.stored_urdfs`)."""
        return stored_urdfs(self.metadata)

    @property
    def name(self) -> str:
        return str(self.manifest.get("name") or self.path.name)

    @property
    def has_spatial(self) -> bool:
        """Whether any case is spatial (docs/method.md section 11)."""
        return bool((self.cases["space"] == "spatial").any())

    @property
    def ok_cases(self) -> pd.DataFrame:
        return self.cases[self.cases["status"] == "ok"]

    @property
    def empty_cases(self) -> pd.DataFrame:
        """Cases computed with an empty set (``cannot_hold``, ``infeasible``): results, 0."""
        return self.cases[self.cases["status"].isin(EMPTY_STATUSES)]

    @property
    def failed_cases(self) -> pd.DataFrame:
        """Cases that gave no result (``singular``, ``unbounded``, ``error``): null numbers."""
        return self.cases[~self.cases["status"].isin(RESULT_STATUSES)]

    def report_section(self) -> dict:
        """The config's ``report:`` section (raw YAML first, then the resolved config)."""
        for cfg in (self.config, self.resolved_config):
            if isinstance(cfg, dict) and isinstance(cfg.get("report"), dict):
                return cfg["report"]
        return {}

    def numeric_axes(self) -> list[str]:
        """Sweep axes (besides mu and policy) whose values are numbers and that vary (an axis
        of some systems only is empty in the other systems' cases)."""
        out = []
        for ax in self.sweep_axes:
            if ax in SPECIAL_AXES or ax not in self.cases.columns:
                continue
            given = self.cases[ax].dropna()
            col = pd.to_numeric(given, errors="coerce")
            if len(given) and col.notna().all() and col.nunique() > 1:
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
            elif isinstance(node, list) and part.isascii() and part.isdigit() and int(part) < len(node):
                node = node[int(part)]
            else:
                node = None
                break
        if node is None or isinstance(node, dict):
            return OPTION_DEFAULTS.get(axis)
        return node

    def base_mask(self, free=lambda axis: False) -> pd.Series:
        """True for the cases whose other sweep axes (besides mu and policy, and those for
        which ``free(axis)`` is true) are at their system's base value -- the representative
        case of each system, friction and policy. Without a base value the most common value
        of the system's cases is used."""
        mask = pd.Series(True, index=self.cases.index)
        for ax in self.other_axes():
            if free(ax):
                continue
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
            self._bg = {key: g.sort_values(["k"])
                        for key, g in self.boundary.groupby(["case_id", "kind"], sort=False)}
        return self._bg

    def _region_groups(self) -> dict:
        if not hasattr(self, "_rg"):
            self._rg = {key: g.sort_values("piece")
                        for key, g in self.regions.groupby("case_id", sort=False)}
        return self._rg


def _hashable(v):
    if isinstance(v, (list, tuple, np.ndarray)):
        return tuple(_hashable(x) for x in v)
    return v


def _same(a, b) -> bool:
    try:
        return bool(np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=1e-9, atol=1e-12))
    except (TypeError, ValueError):
        return str(a) == str(b)


def _json(text: str | None):
    if not text:
        return None
    try:
        return json.loads(text)
    except (ValueError, TypeError):
        return None


def _case_dict(text: str) -> dict:
    """The ``case`` column's JSON as a dict ({} if it is not a JSON object)."""
    d = _json(text)
    return d if isinstance(d, dict) else {}


def _mu_tuple(mu) -> tuple:
    """The ``mu`` column's list as a tuple of floats rounded to 6 decimals."""
    return tuple(round(float(x), 6) for x in mu)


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
        if c not in CASE_FIXED_COLUMNS and c not in axes:
            axes.append(c)
    return axes


def load_dataset(data_dir) -> LoadedDataset:
    """Read ``data_dir`` (:func:`pipeline.storage.read_dataset`) and derive the report's
    columns; raise DatasetError if it is missing, foreign or damaged."""
    stored = read_dataset(data_dir)
    metadata = stored.provenance
    config = None
    if metadata.get(META_CONFIG_YAML):
        try:
            config = yaml.safe_load(metadata[META_CONFIG_YAML])
        except yaml.YAMLError:
            config = None
    resolved = _json(metadata.get(META_CONFIG_RESOLVED))
    cases = stored.cases.copy()
    cases["case_id"] = cases["case_id"].astype(str)
    cases["spec"] = [_case_dict(v) for v in cases[CASE_JSON]]
    mus = [_mu_tuple(v) for v in cases["mu"]]
    cases["mu_pair"] = mus
    cases["friction"] = [friction_label(m) for m in mus]
    for c in SUMMARY_KEYS:
        cases[c] = pd.to_numeric(cases[c], errors="coerce")
    cases["message"] = cases["message"].fillna("").astype(str)
    regions = stored.regions.copy()
    regions["case_id"] = regions["case_id"].astype(str)
    for c in ("klass", "pusher"):
        regions[c] = regions[c].fillna("").astype(str)
    for c in ("area", "ellipse_area", "ellipsoid_volume"):
        regions[c] = pd.to_numeric(regions[c], errors="coerce")
    boundary = stored.boundary
    boundary["case_id"] = boundary["case_id"].astype(str)
    axes = _detect_axes(stored.cases, resolved)
    return LoadedDataset(path=stored.path, manifest=stored.manifest, cases=cases,
                         regions=regions, boundary=boundary, metadata=metadata, config=config,
                         resolved_config=resolved, sweep_axes=axes)


def provenance(ds: LoadedDataset) -> dict:
    """Provenance facts for the report (missing ones are 'unknown')."""
    md = ds.metadata
    libs = _json(md.get(META_LIBRARY_VERSIONS)) or {}
    return {
        "dataset": str(ds.path),
        "name": ds.name,
        "schema_version": md.get(META_SCHEMA_VERSION)
        or str(ds.manifest.get("schema_version", "unknown")),
        "config_hash": str(ds.manifest.get("config_hash", "unknown")),
        "package_version": md.get(META_VERSION, "unknown"),
        "git_commit": md.get(META_GIT_COMMIT, "unknown"),
        "git_dirty": md.get(META_GIT_DIRTY, "unknown"),
        "complete": ds.manifest.get("complete", "unknown"),
        "library_versions": libs if isinstance(libs, dict) else {},
        "config": md.get(META_CONFIG_YAML, ""),
        "manifest": ds.manifest,
    }
