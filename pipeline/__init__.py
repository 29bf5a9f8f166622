"""Acceleration capability of an object carried by cooperating planar arms through frictional
point contacts, under joint torque limits (the method of docs/method.md).

Notebook use::

    import numpy as np, pipeline
    case = pipeline.case_from_dict(system_dict)      # one system in the YAML shape
    r = case.radius(np.array([[1.0, 0.0, 0.0]]))     # radial function, (N, 3) -> (N,)
    # a spatial system (space: spatial, URDF arms): radius takes (N, 6) directions
    case.pieces(), case.area(), case.volume(), case.alpha_max, case.boundary(dirs)
    case.plot(kind="planar")                          # or ax_alpha, ay_alpha, scene; -> Axes
    ds = pipeline.load("data/paper")                  # ds.cases, ds.regions, ds.boundary, ds.provenance
    case = pipeline.case_from_dataset(ds, ds.cases["case_id"][0])   # a stored case, rebuilt
"""
from __future__ import annotations

try:
    from importlib.metadata import version as _version
    __version__ = _version("pipeline")
except Exception:  # pragma: no cover - running from a source tree without install
    __version__ = "0.1.0"

from pipeline.errors import (  # noqa: E402
    ConfigError,
    DatasetError,
    InputError,
    PipelineError,
    SingularArmError,
)


def case_from_dict(d: dict, *, source: str | None = None, base_dir=None, urdfs=None):
    """Build a :class:`pipeline.mechanics.case.Case` from one system dict, or a
    :class:`pipeline.mechanics.spatial.case.SpatialCase` for ``space: spatial``.

    ``d`` has the YAML input shape (robots, object with its optional velocity, gravity,
    policy, torque_norm, class_b_pusher, class_b_squeeze; spatial systems: see the README);
    missing options take their defaults. Relative URDF paths are relative to ``base_dir``
    (default: the working directory). ``urdfs`` (sha256 -> URDF text, a dataset's
    ``urdfs``) gives the text of each spatial robot whose ``urdf_sha256`` it holds, instead
    of its file (:func:`case_from_dataset` passes it). Raises ConfigError for bad input
    (naming the key) and SingularArmError for a singular arm posture.
    """
    from pipeline.config.system import resolve_case
    from pipeline.mechanics.spatial.case import build_case

    return build_case(resolve_case(d, source=source, base_dir=base_dir, urdfs=urdfs))


def case_from_dataset(ds, case_id: str):
    """Rebuild the case ``case_id`` of a dataset ``ds`` (:func:`load`'s result) from its
    stored JSON (the cases table's ``case`` column), with :func:`case_from_dict`.

    A spatial robot's URDF is the text the dataset holds for its ``urdf_sha256``
    (``ds.urdfs``: every URDF given by a path, schema 4), so the dataset may have moved and
    the config's folder is not needed; a named example-robot-data robot is read from the
    installed package, and a different file there (another package version) is refused,
    saying so. Raises InputError if ``ds`` has no case ``case_id``; ConfigError if a URDF
    cannot be found, its sha256 is not the recorded one, or a stored text's sha256 is not
    its key (a damaged dataset) (a dataset of schema < 4 holds no URDF texts: rebuild its
    path-URDF cases with ``case_from_dict(json.loads(row.case), base_dir=...)``);
    DatasetError if the stored texts are not a JSON object of strings; SingularArmError as
    :func:`case_from_dict`.
    """
    import json

    from pipeline.storage.schema import CASE_JSON

    rows = ds.cases[ds.cases["case_id"] == case_id]
    if not len(rows):
        raise InputError(f"{ds.path}: no case {case_id!r} (the cases table's case_id)")
    return case_from_dict(json.loads(rows[CASE_JSON].iloc[0]), urdfs=ds.urdfs,
                          source=f"{ds.path}: case {case_id}")


def load(data_dir):
    """The dataset in ``data_dir`` (the output directory of ``pipeline sweep``), read with
    :func:`pipeline.storage.read_dataset`: a :class:`pipeline.storage.StoredDataset` with the
    tables ``cases``, ``regions`` and ``boundary`` as pandas DataFrames (each equal to
    ``pandas.read_parquet`` of its directory), the ``manifest`` dict and the ``provenance``
    dict (schema and package version, git commit, config text and hash, library versions:
    the ``pipeline.*`` metadata of the parts, values as stored).

    Raises DatasetError if the directory is missing, foreign or damaged.
    """
    from pipeline.storage import read_dataset

    return read_dataset(data_dir)


__all__ = ["case_from_dataset", "case_from_dict", "load", "ConfigError", "DatasetError",
           "InputError", "PipelineError", "SingularArmError", "__version__"]
