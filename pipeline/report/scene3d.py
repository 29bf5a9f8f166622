"""The scene of a spatial case (docs/method.md section 11) in 3-D: the arms, the object, the
contact points, their inward normals and friction cones.

:func:`draw_scene3d` draws on a matplotlib 3-D Axes, in world axes with the object's mass centre
at the origin (m): each arm as the polyline from its base origin (a square) through the world
positions of its chain joints to its tip point, from Pinocchio's forward kinematics (the case's
:meth:`~pipeline.mechanics.spatial.case.SpatialCase.scene`; here given as arrays), the object
as a box with the axes and proportions of the uniform box of its mass and inertia, just large
enough to reach the farthest contact point (:func:`pipeline.report.geometry3d.object_box`),
each contact point, its inward normal as an arrow and its friction cone as a wireframe
(:func:`pipeline.report.geometry3d.cone_wire`: circular, or the pyramid's edges), opening
from the contact point along the normal. Equal scale on the three axes.

Drawn artists carry gids: ``arm-<i>``, ``contact-<i>``, ``normal-<i>``, ``cone-<i>``,
``object`` (i = 1..m).
"""
from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from pipeline.mechanics.spatial.spec import SpatialCaseSpec
from pipeline.report.figures import RC, ROBOT_COLOURS
from pipeline.report.geometry3d import box_edges, clip_polyline, cone_wire, object_box

#: the cones' slant length and the normals' length as fractions of the object's size (the
#: farthest contact point's distance from the mass centre; the box's largest half side if
#: every contact is at the mass centre)
CONE_LENGTH = 0.45
NORMAL_LENGTH = 0.55
FIGSIZE_SCENE3D = (8.0, 4.6)
#: margin of the close-up's cube, a fraction of its half side
CLOSE_UP_PAD = 0.1


def _cube(points: np.ndarray, *, pad: float) -> tuple[np.ndarray, np.ndarray]:
    """Corners (lo, hi) of the cube around ``points`` (K, 3), its half side enlarged by the
    fraction ``pad``."""
    p = np.asarray(points, float).reshape(-1, 3)
    lo, hi = p.min(axis=0), p.max(axis=0)
    c, half = (lo + hi) / 2, max(float(np.max(hi - lo)) / 2, 1e-9) * (1 + pad)
    return c - half, c + half


def set_equal_3d(ax, points: np.ndarray, *, pad: float = 0.05) -> None:
    """Limits of the 3-D ``ax`` to the cube around ``points`` (K, 3), one scale on every axis
    (equal aspect), with ``pad`` of the cube's side as margin."""
    lo, hi = _cube(points, pad=pad)
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_zlim(lo[2], hi[2])
    ax.set_box_aspect((1, 1, 1))


def draw_scene3d(ax, spec: SpatialCaseSpec, joints: list[np.ndarray], *,
                 close_up: bool = False, title: str | None = None):
    """Draw the case on the 3-D ``ax`` (see the module docstring); ``joints[i]`` (k_i, 3): the
    world positions of robot i's base origin, chain joints and tip point, in this order (m). The limits hold
    everything, or with ``close_up`` only the object, its contacts and cones (the arms are
    clipped there). Return ``ax``.

    Raises:
        InputError: the object's inertia is not that of a body (no equivalent box).
        ValueError: ``joints`` has not one array per robot.
    """
    if len(joints) != spec.m:
        raise ValueError(f"{len(joints)} joint polylines for {spec.m} robots")
    arms = [np.asarray(j, float).reshape(-1, 3) for j in joints]
    contacts = np.asarray([r.point for r in spec.robots], float)
    R, half = object_box(spec.object_mass, spec.object_inertia, contacts)
    size = float(np.linalg.norm(contacts, axis=1).max()) or float(half.max()) or 0.1
    edges = box_edges(R, half)
    ax.add_collection3d(Line3DCollection(edges, colors="#555555", linewidths=0.9,
                                         gid="object", axlim_clip=close_up))
    ax.scatter([0], [0], [0], marker="+", color="#333333", s=30)
    near = [edges.reshape(-1, 3), contacts]
    for robot in spec.robots:
        n = np.asarray(robot.normal, float) / np.linalg.norm(robot.normal)
        near.append(np.asarray(robot.point, float) + NORMAL_LENGTH * size * n)
    box = _cube(np.vstack(near), pad=CLOSE_UP_PAD)
    for i, (robot, q) in enumerate(zip(spec.robots, arms)):
        col = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        parts = clip_polyline(q, *box) if close_up else [q]
        for k, part in enumerate(parts):
            ax.plot(part[:, 0], part[:, 1], part[:, 2], color=col, lw=2.2,
                    gid=f"arm-{i + 1}", label=None if k else f"robot {i + 1} ({robot.urdf})")
        ax.scatter(q[1:-1, 0], q[1:-1, 1], q[1:-1, 2], s=9, facecolor="white", edgecolor=col,
                   linewidths=0.8, depthshade=False, axlim_clip=close_up)
        ax.scatter(q[:1, 0], q[:1, 1], q[:1, 2], s=30, marker="s", color=col,
                   edgecolor="black", linewidths=0.5, depthshade=False, axlim_clip=close_up)
        p, n = contacts[i], np.asarray(robot.normal, float)
        n = n / np.linalg.norm(n)
        ax.scatter(*p, s=16, color=col, edgecolor="black", linewidths=0.5, depthshade=False,
                   gid=f"contact-{i + 1}")
        tip = p + NORMAL_LENGTH * size * n
        ax.quiver(*p, *(tip - p), color="black", lw=0.9, arrow_length_ratio=0.2,
                  gid=f"normal-{i + 1}")
        wire = cone_wire(p, n, mu=robot.mu, length=CONE_LENGTH * size, cone=robot.cone,
                         pyramid_k=robot.pyramid_k)
        ax.add_collection3d(Line3DCollection(
            [seg for line in wire for seg in zip(line[:-1], line[1:])], colors=col,
            linewidths=0.7, gid=f"cone-{i + 1}"))
        near += wire + [tip[None]]
    set_equal_3d(ax, np.vstack(near + ([] if close_up else arms)),
                 pad=CLOSE_UP_PAD if close_up else 0.05)
    ax.set_xlabel("x (m)", labelpad=-4)
    ax.set_ylabel("y (m)", labelpad=-4)
    ax.set_zlabel("z (m)", labelpad=-4)
    ax.tick_params(labelsize=6, pad=-2)
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    ax.set_title(title if title is not None else f"{spec.name}: arms, object, friction cones",
                 fontsize=8.5)
    return ax


def scene3d_figure(spec: SpatialCaseSpec, joints: list[np.ndarray], title: str) -> plt.Figure:
    """The report's figure of :func:`draw_scene3d`: the whole scene (left) and a close-up of
    the object and its contacts (right), with a legend of the robots (the caller saves and
    closes it)."""
    with plt.rc_context(RC):
        fig = plt.figure(figsize=FIGSIZE_SCENE3D, layout="constrained")
        fig.suptitle(title)
        for k, close in enumerate((False, True)):
            ax = fig.add_subplot(1, 2, k + 1, projection="3d")
            draw_scene3d(ax, spec, joints, close_up=close,
                         title="the object, contacts and cones" if close else "arms and object")
            ax.view_init(elev=22, azim=-60)
        handles, labels = ax.get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncol=min(spec.m, 4),
                   frameon=False)
    return fig
