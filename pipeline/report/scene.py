"""The scene of a case: the arms, the object, the contact points and the friction cones.

:func:`draw_scene` draws on any Axes, in the object frame (the object's mass centre at the
origin, lengths in m): each arm as the polyline of its joints from Pinocchio's forward
kinematics (:func:`pipeline.mechanics.arms.arm_state`: the base translated so that the tip lies
on the contact point, joint positions from ``oMi``), the object as a square (or circle) around
the mass centre just large enough to reach the farthest contact point, each contact point and
its friction cone {f : angle(f, n_i) <= atan(mu_i)} drawn from the contact point along the
inward normal n_i. :func:`scene_figure` is the report's small figure of it.

Drawn artists carry gids: ``arm-<i>`` (the joints, base first, tip last), ``contact-<i>``,
``cone-<i>`` (the polyline edge end, contact point, other edge end), ``object`` (i = 1..m).
"""
from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.patches import Circle, Polygon, Rectangle

from pipeline.errors import InputError
from pipeline.mechanics.arms import arm_state
from pipeline.mechanics.spec import CaseSpec
from pipeline.report.figures import RC, ROBOT_COLOURS

#: object outlines :func:`draw_scene` can draw
SHAPES = ("box", "circle")
#: the cones' length as a fraction of the object's half size
CONE_LENGTH = 0.7
FIGSIZE_SCENE = (3.4, 3.0)


def object_half_size(spec: CaseSpec, *, shape: str = "box") -> float:
    """Half size h (m) of the drawn object: the square [-h, h]^2 with h = max_i ||p_i||_inf
    (``box``) or the disc of radius h = max_i ||p_i||_2 (``circle``), so that every contact
    point p_i lies inside or on it; 0.5 if every contact point is at the mass centre."""
    if shape not in SHAPES:
        raise InputError(f"unknown object shape {shape!r}; valid shapes: {', '.join(SHAPES)}")
    p = np.array([r.point for r in spec.robots], float)
    h = float(np.max(np.abs(p)) if shape == "box" else np.max(np.linalg.norm(p, axis=1)))
    return h if h > 0 else 0.5


def cone_polyline(point, *, normal_deg: float, mu: float, length: float) -> np.ndarray:
    """The friction cone's two edges as the polyline (3, 2): p + L e(n - phi), p,
    p + L e(n + phi), with e(t) = (cos t, sin t), phi = atan(mu) (m; angles in deg)."""
    p = np.asarray(point, float)
    phi = math.degrees(math.atan(mu))
    e = lambda deg: np.array([math.cos(math.radians(deg)), math.sin(math.radians(deg))])
    return np.vstack([p + length * e(normal_deg - phi), p, p + length * e(normal_deg + phi)])


def draw_scene(ax: Axes, spec: CaseSpec, *, shape: str = "box", title: str | None = None) -> Axes:
    """Draw the case's arms, object, contact points and friction cones on ``ax`` (see the
    module docstring); return ``ax``.

    Raises:
        InputError: ``shape`` is not one of :data:`SHAPES`.
        SingularArmError: an arm's posture is singular (its model cannot be evaluated).
    """
    h = object_half_size(spec, shape=shape)
    if shape == "box":
        body = Rectangle((-h, -h), 2 * h, 2 * h, facecolor="#e8e8e8", edgecolor="#555555",
                         lw=1.0, zorder=1, gid="object")
    else:
        body = Circle((0, 0), h, facecolor="#e8e8e8", edgecolor="#555555", lw=1.0, zorder=1,
                      gid="object")
    ax.add_patch(body)
    ax.plot([0], [0], marker="+", color="#333333", ms=7, mew=1.0, zorder=2)
    pts = [np.array([[-h, -h], [h, h]])]
    for i, robot in enumerate(spec.robots):
        col = ROBOT_COLOURS[i % len(ROBOT_COLOURS)]
        joints = arm_state(robot, index=i).joints          # (n + 1, 2): base ... tip
        pts.append(joints)
        ax.plot(joints[:, 0], joints[:, 1], color=col, lw=2.4, solid_capstyle="round",
                zorder=3, gid=f"arm-{i + 1}")
        ax.plot(joints[1:-1, 0], joints[1:-1, 1], ls="none", marker="o", ms=4.5, mfc="white",
                mec=col, mew=1.2, zorder=4)
        ax.plot(joints[:1, 0], joints[:1, 1], ls="none", marker="s", ms=7, mfc=col,
                mec="black", mew=0.6, zorder=4)
        ax.annotate(f"robot {i + 1}", joints[0], xytext=(0, -11), textcoords="offset points",
                    ha="center", va="top", fontsize=7.5, color=col)
        cone = cone_polyline(robot.point, normal_deg=robot.normal_deg, mu=robot.mu,
                             length=CONE_LENGTH * h)
        ax.add_patch(Polygon(cone, closed=True, facecolor=col, edgecolor="none", alpha=0.22,
                             zorder=2))
        ax.plot(cone[:, 0], cone[:, 1], color=col, lw=0.9, zorder=2.5, gid=f"cone-{i + 1}")
        ax.plot([robot.point[0]], [robot.point[1]], ls="none", marker="o", ms=4.5, mfc=col,
                mec="black", mew=0.6, zorder=5, gid=f"contact-{i + 1}")
    pts = np.vstack(pts)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = 0.08 * float(np.max(hi - lo)) + 0.1 * h
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - 2.5 * pad, hi[1] + pad)                # room for the robot labels
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title if title is not None else f"{spec.name}: arms, object, friction cones",
                 fontsize=8.5)
    return ax


def scene_figure(spec: CaseSpec, title: str) -> plt.Figure:
    """The report's small figure of :func:`draw_scene` (the caller saves and closes it)."""
    with plt.rc_context(RC):
        fig, ax = plt.subplots(figsize=FIGSIZE_SCENE, layout="constrained")
        draw_scene(ax, spec, title=title)
    return fig
