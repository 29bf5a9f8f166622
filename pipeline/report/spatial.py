"""The report's blocks for a spatial case (docs/method.md section 11): its (ax, ay) section,
its linear and angular sets in 3-D, and the scene.

- The (ax, ay) section: the ``planar`` boundary rows (directions on the circle at az = 0,
  alpha = 0), refined between them like a planar case's when the case is rebuilt
  (:class:`pipeline.report.curves.Curves`).
- The linear set {a : (a, 0) in A} and the angular set {alpha : (0, alpha) in A}: the
  ``linear`` / ``angular`` rows (Fibonacci-sphere directions), drawn as the closed surface
  through the points r_k d_k (:func:`pipeline.report.geometry3d.radial_surface`: the convex
  hull of the unit directions, each vertex moved out to its radius), in a static figure (one
  scale on the three axes, which share a unit) and as the interactive view
  (:mod:`pipeline.report.view3d`) with one scale for all three axes.
- The scene (:mod:`pipeline.report.scene3d`), from the case rebuilt from its stored JSON and
  the URDF texts the dataset holds (:meth:`~pipeline.mechanics.spatial.case.SpatialCase.scene`);
  when the case cannot be rebuilt (a named robot's file differs in the installed
  example-robot-data, or a dataset of schema < 4 whose URDF file is not found) the report
  says so instead.
Everything else is read from the dataset.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.colors import to_rgb
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from pipeline.report import figures as F
from pipeline.report.curves import Curves
from pipeline.report.document import Block, Figure, Paragraph, View3D
from pipeline.report.geometry3d import radial_surface
from pipeline.report.load import LoadedDataset
from pipeline.report.scene3d import scene3d_figure, set_equal_3d
from pipeline.report.view3d import surface_mesh

#: the boundary columns of each sphere section: directions, points, axis names and unit
SPHERE_SECTIONS = {
    "linear": (("dx", "dy", "dz"), ("ax", "ay", "az"),
               (("a_x", "m/s^2"), ("a_y", "m/s^2"), ("a_z", "m/s^2"))),
    "angular": (("dalpha_x", "dalpha_y", "dalpha"), ("alpha_x", "alpha_y", "alpha"),
                (("alpha_x", "rad/s^2"), ("alpha_y", "rad/s^2"), ("alpha_z", "rad/s^2"))),
}
#: axis labels of the static figure's panels (matplotlib mathtext)
_TEX = {"linear": ("$a_x$", "$a_y$", "$a_z$", F.UNIT_A),
        "angular": (r"$\alpha_x$", r"$\alpha_y$", r"$\alpha_z$", F.UNIT_ALPHA)}
SET_COLOUR = "#6b9bd1"
FIGSIZE_SPATIAL = (10.2, 3.7)
#: light direction of the static surfaces' flat shading
LIGHT = np.array([0.4, -0.5, 0.77])


def sphere_samples(b: pd.DataFrame, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions (N, 3) and radii (N,) of the boundary rows ``b`` of sphere section
    ``kind`` (``linear``: (dx, dy, dz); ``angular``: (dalpha_x, dalpha_y, dalpha))."""
    cols = SPHERE_SECTIONS[kind][0]
    return b[list(cols)].to_numpy(float), b["radius"].to_numpy(float)


def section_mesh(b: pd.DataFrame, kind: str) -> dict | None:
    """The interactive view's mesh of the stored sphere rows ``b`` (None with fewer than 4):
    vertices r_k d_k scaled by one common scale (the largest |coordinate|, so that the view
    keeps the set's shape; the three axes share a unit), one colour."""
    if len(b) < 4:
        return None
    d, r = sphere_samples(b, kind)
    pts = r[:, None] * d
    s = float(np.max(np.abs(pts))) or 1.0
    return surface_mesh(d, pts, [kind] * len(d), colour_of=lambda _: SET_COLOUR,
                        scale=np.full(3, s), axes=SPHERE_SECTIONS[kind][2])


def draw_sphere_set(ax, directions: np.ndarray, radius: np.ndarray, *, kind: str,
                    colour: str = SET_COLOUR):
    """Draw on the 3-D ``ax`` the closed surface through r_k d_k of a star-shaped set sampled
    along unit ``directions`` (N, 3), flat-shaded, with the origin marked and one scale on
    the three axes (they share a unit); labels with units by ``kind`` (linear or angular)."""
    v, f = radial_surface(directions, radius)
    tri = v[f]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    size = np.linalg.norm(nrm, axis=1)
    shade = np.where(size > 0, nrm @ (LIGHT / np.linalg.norm(LIGHT)) / np.where(size > 0, size, 1),
                     0.0)
    base = np.array(to_rgb(colour))
    rgb = np.clip(base[None] * (0.55 + 0.45 * shade[:, None]), 0, 1)
    ax.add_collection3d(Poly3DCollection(tri, facecolors=rgb, edgecolors=rgb * 0.85,
                                         linewidths=0.15, alpha=0.95, gid=f"set-{kind}"))
    ax.scatter([0], [0], [0], marker="+", color="black", s=25, depthshade=False)
    set_equal_3d(ax, np.vstack([v, np.zeros((1, 3))]), pad=0.08)
    x, y, z, unit = _TEX[kind]
    ax.set_xlabel(f"{x} ({unit})", labelpad=-2)
    ax.set_ylabel(f"{y} ({unit})", labelpad=-2)
    ax.set_zlabel(f"{z} ({unit})", labelpad=-2)
    ax.tick_params(labelsize=6, pad=0)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    return ax


def _has_interior(b: pd.DataFrame) -> bool:
    """Whether sphere rows ``b`` (at least 4) have some radius > 0 (else the sampled set is
    the origin alone: nothing to triangulate)."""
    return len(b) >= 4 and bool(np.any(b["radius"].to_numpy(float) > 0))


def spatial_case_figure(ds: LoadedDataset, case_id: str, title: str, *,
                        curves: Curves) -> plt.Figure:
    """Left: the (ax, ay) section (boundary through the stored ``planar`` samples, refined
    when the case is rebuilt); middle: the linear set; right: the angular set (3-D)."""
    planar = ds.boundary_of(case_id, "planar")
    with plt.rc_context(F.RC):
        fig = plt.figure(figsize=FIGSIZE_SPATIAL, layout="constrained")
        fig.suptitle(title)
        a2 = fig.add_subplot(1, 3, 1)
        if len(planar):
            r = planar["radius"].to_numpy(float)
            R = 1.2 * F._finite_max(r)
            x, y = curves.curve(case_id, "planar", span=(2 * R, 2 * R))
            a2.fill(x, y, color=SET_COLOUR, alpha=0.25, lw=0)
            a2.plot(x, y, color="#1f4e8c", lw=1.2, gid="section-planar")
            a2.plot(planar["ax"], planar["ay"], ls="none", marker=".", ms=2, color="#1f4e8c")
        a2.plot([0], [0], "k+", ms=6)
        a2.axhline(0, color="#999999", lw=0.4, zorder=0)
        a2.axvline(0, color="#999999", lw=0.4, zorder=0)
        a2.set_aspect("equal", adjustable="datalim")
        a2.set_xlabel(f"$a_x$ ({F.UNIT_A})")
        a2.set_ylabel(f"$a_y$ ({F.UNIT_A})")
        a2.set_title(r"section $a_z = 0$, $\alpha = 0$", fontsize=8.5)
        a2.grid(alpha=0.3, lw=0.4)
        for k, (kind, what) in enumerate((("linear", r"linear set ($\alpha = 0$)"),
                                          ("angular", "angular set ($a = 0$)"))):
            ax = fig.add_subplot(1, 3, k + 2, projection="3d")
            b = ds.boundary_of(case_id, kind)
            if _has_interior(b):
                draw_sphere_set(ax, *sphere_samples(b, kind), kind=kind)
                ax.view_init(elev=20, azim=-60)
            else:
                ax.set_axis_off()
                ax.text2D(0.5, 0.5, "radius 0 along every\nstored direction\n(no interior)"
                          if len(b) else "no samples", transform=ax.transAxes, ha="center",
                          va="center", fontsize=8.5, color="#555555", gid=f"empty-{kind}")
            ax.set_title(what, fontsize=8.5)
    return fig


def numbers_text(row) -> str:
    """The caption's numbers of a spatial case (with units)."""
    parts = []
    if pd.notna(row.get("area")):
        parts.append(f"area of the (a_x, a_y) section {row['area']:.4g} m^2/s^4")
    if pd.notna(row.get("volume_linear")):
        parts.append(f"volume of the linear set {row['volume_linear']:.4g} m^3/s^6")
    if pd.notna(row.get("volume_angular")):
        parts.append(f"of the angular set {row['volume_angular']:.4g} rad^3/s^6")
    if pd.notna(row.get("hold_torque")):
        parts.append(f"hold torque {row['hold_torque']:.3g}")
    if pd.notna(row.get("alpha_max")):
        parts.append(f"alpha_z in [-{row['alpha_min']:.4g}, {row['alpha_max']:.4g}] rad/s^2")
    if pd.notna(row.get("r_min")):
        parts.append(f"(a_x, a_y) radius {row['r_min']:.4g}-{row['r_max']:.4g} m/s^2")
    return "; ".join(parts)


def spatial_case_blocks(ds: LoadedDataset, row, fid: str, fig_dir: Path, *, curves: Curves,
                        notes: list[str], stem: str) -> list[Block]:
    """The blocks of one ok spatial case: the sets' figure, the two interactive views and the
    scene (or why it is not drawn). ``stem``: the figures' file-name stem; a failure of a
    figure is a note, never an error."""
    cid = row["case_id"]
    out: list[Block] = []
    try:
        fig = spatial_case_figure(ds, cid, f"{fid}: {row['system']}, {F.variant_label(row)}, "
                                  f"$\\mu$ = {row['friction']}", curves=curves)
        paths = F.save(fig, fig_dir, stem)
    except Exception as exc:  # noqa: BLE001 - a figure must never break the report
        notes.append(f"{fid}: figure failed ({type(exc).__name__}: {exc}).")
        return [Paragraph(f"**{fid}**: the figure could not be drawn ({exc}).")]
    note = curves.note(cid)
    how = (" The section's boundary is refined between the stored samples." if not note
           else f" Stored samples only ({note}).")
    out.append(Figure(paths["png"], (
        f"{fid}. {row['system']}, {F.variant_label(row)}, mu = {row['friction']} (case `{cid}`, "
        f"spatial): {numbers_text(row)}. Left: the (a_x, a_y) section at a_z = 0, alpha = 0. "
        "Middle and right: the linear set (alpha = 0) and the angular set (a = 0), the "
        "surfaces through the stored first-exit points on their Fibonacci-sphere directions "
        "(one scale on the three axes)." + how), {"pdf": paths["pdf"]}))
    flat = [k for k in ("linear", "angular")
            if len(ds.boundary_of(cid, k)) and not _has_interior(ds.boundary_of(cid, k))]
    if flat:
        out.append(Paragraph(
            f"**{fid}**: the {' and the '.join(flat)} set{'s have' if len(flat) > 1 else ' has'} "
            "radius 0 along every stored direction: no interior, so no surface to show (for "
            "example, two point contacts exert no moment about the line through them, and under "
            "wrench balance the set is then flat; docs/method.md section 11)."))
    for kind in ("linear", "angular"):
        b = ds.boundary_of(cid, kind)
        mesh = section_mesh(b, kind) if _has_interior(b) else None
        if mesh is None:
            continue
        s = mesh["scale"][0]
        unit = SPHERE_SECTIONS[kind][2][0][1]
        out.append(View3D(f"{stem}-{kind}", mesh, (
            f"{fid}, the {kind} set in 3-D: the surface through its "
            f"{len(mesh['vertices'])} stored samples; drag to rotate, scroll to zoom. "
            f"The three axes share one scale, {s:.4g} {unit}.")))
    out += _scene_blocks(row, fid, fig_dir, curves=curves, notes=notes, stem=f"{stem}-scene")
    return out


def _scene_blocks(row, fid: str, fig_dir: Path, *, curves: Curves, notes: list[str],
                  stem: str) -> list[Block]:
    cid = row["case_id"]
    case = curves.case(cid)
    if case is None:
        why = curves.note(cid)
        notes.append(f"{fid}: no scene ({why}).")
        return [Paragraph(f"**{fid}**, the scene: not drawn, since {why}.")]
    try:
        scene = case.scene()
        fig = scene3d_figure(case.spec, [robot.joints for robot in scene.robots],
                             f"{fid}: the scene, mu = {row['friction']}")
        paths = F.save(fig, fig_dir, stem)
    except Exception as exc:  # noqa: BLE001 - a figure must never break the report
        notes.append(f"{fid}: scene failed ({type(exc).__name__}: {exc}).")
        return [Paragraph(f"**{fid}**, the scene: could not be drawn ({exc}).")]
    return [Figure(paths["png"], (
        f"{fid}, the scene: the arms (links through the joint positions of Pinocchio's "
        "forward kinematics at the stored postures, from the base origin (square) through the "
        "chain joints to the tip point on the contact point), "
        "the object as a box with the axes and proportions of the uniform box of its mass and "
        "inertia, just reaching the farthest contact point, the contact points with their "
        "inward normals (black arrows) and friction cones (wireframes: circular, or the "
        "pyramid's edges; half-angle atan(mu)); lengths in m, one scale on every axis."),
        {"pdf": paths["pdf"]})]
