"""The scene of a spatial case (docs/method.md section 11) in 3-D: the arms, the object, the
contact points, their inward normals and friction cones.

:func:`draw_scene3d` draws on a matplotlib 3-D Axes, in world axes with the object's mass centre
at the origin (m): each arm as the polyline through the world positions of its joints, base
to tip point, from Pinocchio's forward kinematics (the case's
:meth:`~pipeline.mechanics.spatial.case.SpatialCase.scene`; here given as arrays), the object
as the uniform box of its mass and inertia (:func:`pipeline.report.geometry3d.equivalent_box`),
each contact point, its inward normal as an arrow and its friction cone as a wireframe
(:func:`pipeline.report.geometry3d.cone_wire`: circular, or the pyramid's edges), opening
from the contact point along the normal. Equal scale on the three axes.

Drawn artists carry gids: ``arm-<i>``, ``contact-<i>``, ``normal-<i>``, ``cone-<i>``,
``object`` (i = 1..m).
"""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from pipeline.mechanics.spatial.spec import SpatialCaseSpec
from pipeline.report.figures import RC, ROBOT_COLOURS
from pipeline.report.geometry3d import box_edges, cone_wire, equivalent_box

#: the cones' slant length and the normals' length as fractions of the scene's size
CONE_LENGTH = 0.12
NORMAL_LENGTH = 0.16
FIGSIZE_SCENE3D = (4.6, 4.2)


def set_equal_3d(ax, points: np.ndarray, *, pad: float = 0.05) -> None:
    """Limits of the 3-D ``ax`` to the cube around ``points`` (K, 3), one scale on every axis
    (equal aspect), with ``pad`` of the cube's side as margin."""
    p = np.asarray(points, float).reshape(-1, 3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    c, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-9) * (1 + pad)
    ax.set_xlim(c[0] - half, c[0] + half)
    ax.set_ylim(c[1] - half, c[1] + half)
    ax.set_zlim(c[2] - half, c[2] + half)
    ax.set_box_aspect((1, 1, 1))


def draw_scene3d(ax, spec: SpatialCaseSpec, joints: list[np.ndarray], *,
                 title: str | None = None):
    """Draw the case on the 3-D ``ax`` (see the module docstring); ``joints[i]`` (k_i, 3): the
    world positions of robot i's base, joints and tip point, base first (m). Return ``ax``.

    Raises:
        InputError: the object's inertia is not that of a body (no equivalent box).
        ValueError: ``joints`` has not one array per robot.
    """
    if len(joints) != spec.m:
        raise ValueError(f"{len(joints)} joint polylines for {spec.m} robots")
    R, half = equivalent_box(spec.object_mass, spec.object_inertia)
    pts = [np.asarray(j, float).reshape(-1, 3) for j in joints]
    pts += [np.asarray([r.point for r in spec.robots], float)]
    size = float(np.ptp(np.vstack(pts + [np.zeros((1, 3))]), axis=0).max()) or 1.0
    edges = box_edges(R, half)
    ax.add_collection3d(Line3DCollection(edges, colors="#555555", linewidths=0.9,
                                         gid="object"))
    ax.scatter([0], [0], [0], marker="+", color="#333333", s=30)
    for i, (robot, q) in enumerate(zip(spec.robots, pts)):
        col = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        ax.plot(q[:, 0], q[:, 1], q[:, 2], color=col, lw=2.2, gid=f"arm-{i + 1}",
                label=f"robot {i + 1} ({robot.urdf})")
        ax.scatter(q[1:-1, 0], q[1:-1, 1], q[1:-1, 2], s=9, facecolor="white", edgecolor=col,
                   linewidths=0.8, depthshade=False)
        ax.scatter(q[:1, 0], q[:1, 1], q[:1, 2], s=30, marker="s", color=col,
                   edgecolor="black", linewidths=0.5, depthshade=False)
        p, n = np.asarray(robot.point, float), np.asarray(robot.normal, float)
        n = n / np.linalg.norm(n)
        ax.scatter(*p, s=16, color=col, edgecolor="black", linewidths=0.5, depthshade=False,
                   gid=f"contact-{i + 1}")
        tip = p + NORMAL_LENGTH * size * n
        ax.plot(*np.vstack([p, tip]).T, color="black", lw=0.9, gid=f"normal-{i + 1}")
        ax.scatter(*tip, s=10, marker="^", color="black", depthshade=False)
        wire = cone_wire(p, n, mu=robot.mu, length=CONE_LENGTH * size, cone=robot.cone,
                         pyramid_k=robot.pyramid_k)
        ax.add_collection3d(Line3DCollection(
            [seg for line in wire for seg in zip(line[:-1], line[1:])], colors=col,
            linewidths=0.6, alpha=0.9, gid=f"cone-{i + 1}"))
        pts.append(np.vstack(wire + [tip[None]]))
    pts.append(edges.reshape(-1, 3))
    set_equal_3d(ax, np.vstack(pts))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title if title is not None else f"{spec.name}: arms, object, friction cones",
                 fontsize=8.5)
    return ax


def scene3d_figure(spec: SpatialCaseSpec, joints: list[np.ndarray], title: str) -> plt.Figure:
    """The report's figure of :func:`draw_scene3d` with a legend of the robots (the caller
    saves and closes it)."""
    with plt.rc_context(RC):
        fig = plt.figure(figsize=FIGSIZE_SCENE3D, layout="constrained")
        ax = fig.add_subplot(projection="3d")
        draw_scene3d(ax, spec, joints, title=title)
        ax.view_init(elev=22, azim=-60)
        fig.legend(loc="outside lower center", ncol=min(spec.m, 3), frameon=False)
    return fig
