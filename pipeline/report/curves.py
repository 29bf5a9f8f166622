"""Boundary curves of the report's figures: a case's stored samples, refined between them
by :func:`pipeline.report.refine.refine_curve` on the case's own radial function.

The case is rebuilt from the cases table's ``case`` JSON (:func:`pipeline.case_from_dict`,
with the URDF texts the dataset holds, as :func:`pipeline.case_from_dataset` does) and used
only if it reproduces every stored boundary radius of the case to
:data:`REPRODUCE_RTOL` of its space, so that a figure never mixes the dataset with a
different code version's numbers; otherwise the curve is the stored samples alone and
:meth:`Curves.note` says why.

Section planes: ``planar`` (ax, ay) with d = (cos t, sin t, 0), ``ax_alpha`` (ax, alpha) with
d = (cos t, 0, sin t), ``ay_alpha`` (ay, alpha) with d = (0, cos t, sin t); t in rad. A spatial
case (docs/method.md section 11) has 6-D directions (dx, dy, dz, dalpha_x, dalpha_y, dalpha);
its ``planar`` section is d = (cos t, sin t, 0, 0, 0, 0), and its stored ``linear`` and
``angular`` sphere samples take part in the reproduction check.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

import pipeline
from pipeline.report.load import LoadedDataset
from pipeline.report.refine import refine_curve
from pipeline.storage.schema import DIRECTION_COLUMNS as SPATIAL_DIRECTIONS

#: largest distance of a drawn boundary from the true curve, as a fraction of the panel's
#: axis span (at 200 dpi a 3.3 in panel is 660 px: 0.03 px)
REFINE_TOL = 5e-5
#: most points of one refined curve
REFINE_MAX_POINTS = 20_000
#: a rebuilt case must give the stored radii to this relative tolerance, by its space: a
#: spatial radius is a certified optimum to about 1e-9 whose last digits depend on the
#: directions solved before it (docs/method.md, section 11); the rebuild solves every stored
#: kind in one call where the sweep solved them kind by kind, and a case with pyramid cones
#: under linf (many of its directions left to the interior point) then differed by 4e-9
REPRODUCE_RTOL = {"planar": 1e-9, "spatial": 1e-7}
#: the same for a spatial min_squeeze case with gravity or motion, whose exit is determined to
#: about 1e-5 only (the tie-broken norm, docs/method.md section 11; a rebuilt three-arm case
#: differed from its sweep by up to 1.1e-5, and no such case was ever refined or got a scene
#: at 1e-7); 5e-5 of a radius is at most REFINE_TOL of its panel's span, so invisible
SQUEEZE_BIAS_RTOL = 5e-5
#: the direction components (dx, dy, dalpha) spanning each section plane
PLANE_AXES = {"planar": (0, 1), "ax_alpha": (0, 2), "ay_alpha": (1, 2)}
#: the boundary table's direction columns of a case, by its space
DIRECTION_COLUMNS = {"planar": ["dx", "dy", "dalpha"], "spatial": list(SPATIAL_DIRECTIONS)}
#: the stored kinds a rebuilt case must reproduce, by its space
STORED_KINDS = {"planar": ("planar", "spatial", "ax_alpha", "ay_alpha"),
                "spatial": ("planar", "linear", "angular")}


def reproduce_rtol(case) -> float:
    """The relative tolerance to which a rebuilt ``case`` must give its stored radii:
    :data:`REPRODUCE_RTOL` of its space, :data:`SQUEEZE_BIAS_RTOL` for a spatial min_squeeze
    case with gravity or motion."""
    spec = case.spec
    spatial = spec.space == "spatial"
    if spatial and spec.policy == "min_squeeze" and spec.has_bias:
        return SQUEEZE_BIAS_RTOL
    return REPRODUCE_RTOL["spatial" if spatial else "planar"]


def plane_directions(t: np.ndarray, *, kind: str, dim: int = 3) -> np.ndarray:
    """Unit directions (M, dim) at angles t (M,) rad in the section plane ``kind``
    (dim 3: planar cases' (ax, ay, alpha); dim 6: spatial cases' u, planar section only)."""
    if kind not in PLANE_AXES or (dim == 6 and kind != "planar") or dim not in (3, 6):
        raise ValueError(f"unknown section kind {kind!r} for dim {dim}; expected one of "
                         f"{sorted(PLANE_AXES) if dim == 3 else ['planar']}")
    i, j = PLANE_AXES[kind]
    d = np.zeros((len(t), dim))
    d[:, i], d[:, j] = np.cos(t), np.sin(t)
    return d


class Curves:
    """The boundary curves of the cases of one dataset; rebuilt cases are kept per instance
    (one per report)."""

    def __init__(self, ds: LoadedDataset):
        self.ds = ds
        self._cases: dict[str, object] = {}
        self._notes: dict[str, str] = {}

    def space(self, case_id: str) -> str:
        """The case's space, ``planar`` or ``spatial`` (the cases table's ``space``)."""
        return str(self.ds.cases.set_index("case_id").loc[case_id, "space"])

    def case(self, case_id: str):
        """The rebuilt :class:`pipeline.mechanics.case.Case` (or
        :class:`~pipeline.mechanics.spatial.case.SpatialCase`), or None (see :meth:`note`)."""
        if case_id not in self._cases:
            self._cases[case_id] = self._rebuild(case_id)
        return self._cases[case_id]

    def note(self, case_id: str) -> str:
        """Why the case's curves are the stored samples only ('' if they are refined)."""
        self.case(case_id)
        return self._notes.get(case_id, "")

    def _rebuild(self, case_id: str):
        row = self.ds.cases.set_index("case_id").loc[case_id]
        try:
            case = pipeline.case_from_dict(row["spec"], urdfs=self.ds.urdfs)
        except Exception as exc:  # noqa: BLE001 - any failure means: draw the samples
            self._notes[case_id] = f"the case could not be rebuilt ({type(exc).__name__}: {exc})"
            return None
        space = str(row["space"])
        stored = [self.ds.boundary_of(case_id, k) for k in STORED_KINDS[space]]
        b = pd.concat([s for s in stored if len(s)]) if any(len(s) for s in stored) else None
        if b is not None:
            r = case.radius(b[DIRECTION_COLUMNS[space]].to_numpy(float))
            ref = b["radius"].to_numpy(float)
            if not np.allclose(r, ref, rtol=reproduce_rtol(case), atol=1e-12 * max(ref.max(), 1.0)):
                self._notes[case_id] = ("the rebuilt case does not reproduce the stored radii "
                                        f"(largest difference {np.max(np.abs(r - ref)):.3g})")
                return None
        return case

    def curve(self, case_id: str, kind: str, *, span: tuple[float, float]
              ) -> tuple[np.ndarray, np.ndarray]:
        """The closed boundary (x, y) (each (K + 1,), first point repeated) of section
        ``kind`` in its plane's coordinates; ``span`` (data units) is the panel's axis span
        along x and y, to which :data:`REFINE_TOL` refers. Empty arrays without samples."""
        b = self.ds.boundary_of(case_id, kind)
        if not len(b):
            return np.zeros(0), np.zeros(0)
        i, j = PLANE_AXES[kind]
        space = self.space(case_id)
        d = b[DIRECTION_COLUMNS[space]].to_numpy(float)
        dim = d.shape[1]
        case = self.case(case_id)
        if case is None:
            r = b["radius"].to_numpy(float)
            x, y = r * d[:, i], r * d[:, j]
        else:
            t0 = np.arctan2(d[:, j], d[:, i])
            key_fn = None if space == "spatial" else (
                lambda t: case.piece_key(plane_directions(t, kind=kind)))
            t, r = refine_curve(lambda t: case.radius(plane_directions(t, kind=kind, dim=dim)),
                                t0, tol=REFINE_TOL, max_points=REFINE_MAX_POINTS, scale=span,
                                key_fn=key_fn)
            x, y = r * np.cos(t), r * np.sin(t)
        return np.append(x, x[0]), np.append(y, y[0])
