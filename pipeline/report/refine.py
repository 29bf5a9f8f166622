"""Adaptive refinement of a closed star-shaped curve given by its radial function.

The curve is p(t) = r(t) (cos t, sin t), t in [0, 2 pi) (rad), in a plane whose two
coordinates are shown on axes of possibly different scales. :func:`refine_curve` starts
from given angles (a sweep's stored sample directions, which are all kept) and bisects an
angular interval [a, b] while

- its midpoint p((a + b) / 2) lies farther than ``tol / 2`` from the chord p(a) p(b), the
  distance measured in display units ``(x / sx, y / sy)`` (the factor 1/2 leaves room for
  the arc's largest deviation, which on a smooth arc lies near but not exactly at the
  midpoint), or
- the piece key differs at its two ends (the curve switches piece inside) and the chord is
  longer than ``tol``, so every switch is located to ``tol`` in display units,

until no interval needs splitting, an interval is narrower than ``min_step`` rad (a jump of
r), or the curve has ``max_points`` points (the intervals with the largest error are split
first). On a smooth convex arc the drawn polyline is then within ``tol`` of the curve.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

TWO_PI = 2.0 * np.pi


def _xy(t: np.ndarray, r: np.ndarray, scale: tuple[float, float]) -> np.ndarray:
    """Display coordinates (M, 2) of the curve points at angles t with radii r."""
    return np.column_stack([r * np.cos(t) / scale[0], r * np.sin(t) / scale[1]])


def segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points p from the segments a b, all of shape (M, 2): |p - (a + s (b - a))|
    with s = clip((p - a) . (b - a) / |b - a|^2, 0, 1)."""
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    with np.errstate(invalid="ignore", divide="ignore"):
        s = np.where(den > 0, np.einsum("ij,ij->i", p - a, ab) / den, 0.0)
    s = np.clip(s, 0.0, 1.0)
    return np.linalg.norm(p - (a + s[:, None] * ab), axis=1)


def refine_curve(radius_fn: Callable[[np.ndarray], np.ndarray], theta0, *, tol: float,
                 max_points: int, scale: tuple[float, float] = (1.0, 1.0),
                 key_fn: Callable[[np.ndarray], np.ndarray] | None = None,
                 min_step: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Refine the closed curve r(t) (cos t, sin t) from the angles ``theta0`` (see the module
    docstring).

    Args:
        radius_fn: angles (M,) rad -> radii (M,) (same length unit as ``scale``).
        theta0: starting angles (N,), rad, any order, taken mod 2 pi; all are kept.
        tol: largest deviation of the polyline from the curve, display units.
        max_points: cap on the number of returned points (never fewer than the distinct
            starting angles).
        scale: (sx, sy), data units per display unit along each plane axis.
        key_fn: angles (M,) -> integer piece keys (M,), or None.
        min_step: intervals narrower than this (rad) are never split.

    Returns:
        theta (K,) sorted in [0, 2 pi) and r (K,) = radius_fn(theta); theta0 is a subset.
    """
    if not (tol > 0 and np.isfinite(tol)):
        raise ValueError(f"tol must be a positive number, got {tol!r}")
    if scale[0] <= 0 or scale[1] <= 0:
        raise ValueError(f"scale must be positive, got {scale!r}")
    t = np.unique(np.mod(np.asarray(theta0, float).ravel(), TWO_PI))
    if t.size < 2:
        raise ValueError("theta0 needs at least two distinct angles")
    r = np.asarray(radius_fn(t), float)
    k = np.asarray(key_fn(t)) if key_fn is not None else np.zeros(t.size, int)
    pts_t, pts_r = [t], [r]
    # active intervals [a, b] with their end radii and keys (the last one wraps past 2 pi)
    a, b = t, np.append(t[1:], t[0] + TWO_PI)
    ra, rb = r, np.append(r[1:], r[0])
    ka, kb = k, np.append(k[1:], k[0])
    n = t.size
    while a.size and n < max_points:
        m = 0.5 * (a + b)
        rm = np.asarray(radius_fn(np.mod(m, TWO_PI)), float)
        km = np.asarray(key_fn(np.mod(m, TWO_PI))) if key_fn is not None else np.zeros(m.size, int)
        pa, pb, pm = _xy(a, ra, scale), _xy(b, rb, scale), _xy(m, rm, scale)
        dev = segment_distance(pm, pa, pb)
        chord = np.linalg.norm(pb - pa, axis=1)
        err = np.maximum(np.nan_to_num(dev / (0.5 * tol)),
                         np.where(ka != kb, np.nan_to_num(chord / tol), 0.0))
        split = np.flatnonzero((err > 1.0) & (b - a > min_step))
        if split.size > max_points - n:                 # the cap: worst intervals first
            split = split[np.argsort(-err[split], kind="stable")[:max_points - n]]
        if not split.size:
            break
        pts_t.append(np.mod(m[split], TWO_PI))
        pts_r.append(rm[split])
        n += split.size
        a, b = np.concatenate([a[split], m[split]]), np.concatenate([m[split], b[split]])
        ra, rb = np.concatenate([ra[split], rm[split]]), np.concatenate([rm[split], rb[split]])
        ka, kb = np.concatenate([ka[split], km[split]]), np.concatenate([km[split], kb[split]])
    theta, radius = np.concatenate(pts_t), np.concatenate(pts_r)
    order = np.argsort(theta, kind="stable")
    return theta[order], radius[order]
