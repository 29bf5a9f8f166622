"""Plane geometry of the report, shared by the figures and the claims: arcs of direction,
the planar boundary samples, origin-centred ellipses, region arcs and friction-cone edges.
Angles in degrees, measured from +x counter-clockwise.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd


def in_arc(theta_deg, start: float, end: float) -> np.ndarray:
    """Whether angles theta (deg) lie in the arc [start, end) (end > start, may pass 360)."""
    width = end - start
    if width >= 360.0 - 1e-9:
        return np.ones(np.shape(theta_deg), bool)
    return np.mod(np.asarray(theta_deg, float) - start, 360.0) < width


def planar_samples(b: pd.DataFrame) -> dict:
    """Angle (deg, of the direction ``(dx, dy)``, in [0, 360)), radius, ax, ay of planar
    boundary rows (sorted by k), as arrays of shape ``(N,)``."""
    theta = np.degrees(np.arctan2(b["dy"].to_numpy(float), b["dx"].to_numpy(float)))
    ax, ay = b["ax"].to_numpy(float), b["ay"].to_numpy(float)
    return dict(theta=np.mod(theta, 360.0), r=b["radius"].to_numpy(float), ax=ax, ay=ay)


def fit_ellipse(theta_deg, r) -> tuple[float, float, float] | None:
    """Least-squares (a, b, c) of 1/r^2 = a cos^2 t + 2 b cos t sin t + c sin^2 t over samples
    (theta in deg); exact for samples of one origin-centred ellipse. None if fewer than three
    usable samples or the fit is not positive definite."""
    t = np.radians(np.asarray(theta_deg, float))
    r = np.asarray(r, float)
    ok = np.isfinite(r) & (r > 0)
    if ok.sum() < 3:
        return None
    t, r = t[ok], r[ok]
    A = np.column_stack([np.cos(t) ** 2, 2 * np.cos(t) * np.sin(t), np.sin(t) ** 2])
    sol, *_ = np.linalg.lstsq(A, 1.0 / r ** 2, rcond=None)
    a, b, c = map(float, sol)
    if not (a > 0 and c > 0 and a * c - b * b > 0):
        return None
    if np.linalg.cond(A) > 1e8:
        return None
    return a, b, c


def ellipse_xy(abc, n: int = 361) -> tuple[np.ndarray, np.ndarray]:
    """Points of the ellipse {u : a x^2 + 2 b x y + c y^2 = 1}."""
    a, b, c = abc
    t = np.linspace(0, 2 * np.pi, n)
    q = a * np.cos(t) ** 2 + 2 * b * np.cos(t) * np.sin(t) + c * np.sin(t) ** 2
    rr = 1.0 / np.sqrt(q)
    return rr * np.cos(t), rr * np.sin(t)


def ellipse_area(abc) -> float:
    """Area pi / sqrt(a c - b^2) of the ellipse {u : a x^2 + 2 b x y + c y^2 = 1}."""
    a, b, c = abc
    return float(np.pi / np.sqrt(a * c - b * b))


def region_arcs(regions: pd.DataFrame) -> list[tuple[str, float, float]]:
    """Merge consecutive pieces of one region into (label, start, end) arcs (deg)."""
    arcs: list[list] = []
    for _, p in regions.sort_values("theta_start_deg").iterrows():
        lab, s, e = str(p["region"]), float(p["theta_start_deg"]), float(p["theta_end_deg"])
        if arcs and arcs[-1][0] == lab and abs(arcs[-1][2] - s) < 1e-6:
            arcs[-1][2] = e
        else:
            arcs.append([lab, s, e])
    if len(arcs) > 1 and arcs[0][0] == arcs[-1][0] and abs(arcs[-1][2] - 360.0 - arcs[0][1]) < 1e-6:
        arcs[0][1] = arcs[-1][1] - 360.0
        arcs.pop()
    return [tuple(a) for a in arcs]


def cone_edges(spec: dict) -> list[tuple[int, float, float, float]]:
    """(robot index, normal_deg, edge angle -, edge angle +) per robot from the case JSON."""
    out = []
    for i, rob in enumerate(spec.get("robots", []) or []):
        c = rob.get("contact", {}) or {}
        if "normal_deg" not in c:
            continue
        n = float(c["normal_deg"])
        mu = float(c.get("mu", 0.0) or 0.0)
        h = math.degrees(math.atan(mu))
        out.append((i, n, n - h, n + h))
    return out
