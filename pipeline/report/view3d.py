"""The interactive 3-D view of a case's acceleration set in ``index.html``.

A view is a triangulated surface of boundary points sampled along unit vectors of a sphere:
the convex hull of the unit vectors is a triangulation of the sphere (every vector a hull
vertex; :func:`pipeline.report.geometry3d.sphere_faces`), and mapping each vertex radially onto the boundary keeps it a closed surface of
the star-shaped set (:func:`surface_mesh`). The points are either the stored ``spatial``
samples (Fibonacci-sphere directions in the raw coordinates, :func:`stored_mesh`) or, when
the report has rebuilt the case, :data:`VIEW3D_POINTS` directions uniform in the scaled
view (:func:`case_mesh`; a set that is long in alpha and thin in a_x gets its tips and
sides sampled alike). Each axis is scaled by the mesh's largest |coordinate| along it
(a_x, a_y in m/s^2 and alpha in rad/s^2 have different units), so the view shows the cube
[-1, 1]^3; the scales are in the mesh. (A spatial case's linear or angular set has three
axes of one unit and gets one common scale, :func:`pipeline.report.spatial.section_mesh`.) Faces are coloured by the region most of their
three vertices have.

The page embeds the mesh as JSON (``<script type="application/json">``) and the renderer
:data:`RENDERER_JS` (``view3d.js`` next to this module: a 2-D canvas, flat-shaded triangles
drawn back to front, drag to rotate, wheel to zoom), so it works offline. After each drawing
the renderer writes the number of drawn (non-background) pixels to the canvas's
``data-drawn-pixels`` attribute; script errors are written to the ``data-js-errors``
attribute of ``<html>``.
"""
from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.mechanics.directions import spatial
from pipeline.report.geometry3d import sphere_faces

#: the renderer (vanilla JavaScript, no dependencies), embedded once per page
RENDERER_JS = (Path(__file__).with_name("view3d.js")).read_text()
#: directions of a view recomputed from the rebuilt case
VIEW3D_POINTS = 2000
#: significant digits of the embedded coordinates
DIGITS = 5
AXES = (("a_x", "m/s^2"), ("a_y", "m/s^2"), ("alpha", "rad/s^2"))


def surface_mesh(sphere: np.ndarray, points: np.ndarray, regions, *, colour_of,
                 scale: np.ndarray | None = None, axes=AXES) -> dict:
    """The JSON-ready mesh of boundary ``points`` (N, 3) in (a_x, a_y, alpha), sampled along
    the unit vectors ``sphere`` (N, 3) (each point a positive multiple of its sphere vector,
    or of its image under a positive diagonal scaling), triangulated by
    :func:`sphere_faces` of ``sphere``. ``regions`` (N,): region labels; ``colour_of``:
    label -> CSS colour; ``scale`` (3,): the axis scales (default: the largest |coordinate|
    per axis). Keys: ``vertices`` (N, 3) = points / scale, ``faces`` (F, 3),
    ``face_colour`` (F,) indices into ``legend`` ([label, colour] pairs), ``scale`` and
    ``axes`` ([name, unit] pairs; default :data:`AXES`, a planar case's (a_x, a_y, alpha))."""
    p = np.asarray(points, float)
    faces = sphere_faces(sphere)
    if scale is None:
        scale = np.max(np.abs(p), axis=0)
    scale = np.where(np.asarray(scale) > 0, scale, 1.0)
    regions = [str(x) for x in regions]
    legend: list[str] = []
    face_colour = []
    for tri in faces:
        lab = Counter(regions[i] for i in tri).most_common(1)[0][0]
        if lab not in legend:
            legend.append(lab)
        face_colour.append(legend.index(lab))
    v = p / scale
    return {"vertices": [[float(f"{x:.{DIGITS}g}") for x in row] for row in v],
            "faces": faces.tolist(), "face_colour": face_colour,
            "legend": [[lab, colour_of(lab)] for lab in legend],
            "scale": [float(f"{s:.{DIGITS}g}") for s in scale],
            "axes": [list(a) for a in axes]}


def stored_mesh(b: pd.DataFrame, *, colour_of) -> dict | None:
    """:func:`surface_mesh` of stored spatial boundary rows ``b`` (columns dx, dy, dalpha,
    ax, ay, alpha, region), or None with fewer than 4 rows."""
    if len(b) < 4:
        return None
    return surface_mesh(b[["dx", "dy", "dalpha"]].to_numpy(float),
                        b[["ax", "ay", "alpha"]].to_numpy(float), b["region"].to_numpy(),
                        colour_of=colour_of)


def case_mesh(case, *, scale: np.ndarray, n: int, colour_of) -> dict:
    """:func:`surface_mesh` of a case's boundary along n directions that are uniform in the
    view scaled by ``scale`` (3,) (e.g. the stored samples' extents): u_k the Fibonacci
    sphere (:func:`pipeline.mechanics.directions.spatial`), d_k = S u_k / |S u_k| with
    S = diag(scale), points r(d_k) d_k (the set's boundary, star-shaped about the origin
    also in the scaled coordinates); the mesh's own scale is its points' extent."""
    u = spatial(n)
    d = u * np.asarray(scale, float)
    d /= np.linalg.norm(d, axis=1)[:, None]
    b = case.boundary(d)
    return surface_mesh(u, b.point, b.region, colour_of=colour_of)


def mesh_json(mesh: dict) -> str:
    """The mesh as JSON safe inside a ``<script>`` element (no ``</``)."""
    return json.dumps(mesh, separators=(",", ":")).replace("</", "<\\/")
