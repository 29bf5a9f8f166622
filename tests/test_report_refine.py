"""The report's adaptive curve refinement (pipeline.report.refine) against closed forms: an
ellipse (the polyline's largest deviation from the true curve, measured by dense sampling
of the closed form, is below tol), a square (kinks at the corners: the added points go there,
and the corners are reached to tol), the piece keys and the cap."""
from __future__ import annotations

import numpy as np
import pytest

from pipeline.report.refine import refine_curve, segment_distance

TWO_PI = 2 * np.pi


def ellipse_r(a: float, b: float, tilt: float):
    """Radial function of the ellipse with semi-axes a, b rotated by tilt (rad) about its
    centre, the origin: 1/r^2 = cos^2(t - tilt) / a^2 + sin^2(t - tilt) / b^2."""
    return lambda t: 1.0 / np.sqrt(np.cos(t - tilt) ** 2 / a ** 2 + np.sin(t - tilt) ** 2 / b ** 2)


def square_r(t):
    """Radial function of the square max(|x|, |y|) = 1 (corners at 45 + 90 k deg)."""
    return 1.0 / np.maximum(np.abs(np.cos(t)), np.abs(np.sin(t)))


def max_deviation(theta, r, radius_fn, scale):
    """Largest distance (display units) of the true curve from the closed polyline: the
    curve is sampled densely inside each segment's angular span and each sample's distance
    to that segment is taken."""
    t1 = np.append(theta[1:], theta[0] + TWO_PI)
    r1 = np.append(r[1:], r[0])
    s = np.linspace(0, 1, 41)
    worst = 0.0
    for a, b, ra, rb in zip(theta, t1, r, r1):
        ts = a + s * (b - a)
        rs = radius_fn(ts)
        p = np.column_stack([rs * np.cos(ts) / scale[0], rs * np.sin(ts) / scale[1]])
        pa = np.tile([ra * np.cos(a) / scale[0], ra * np.sin(a) / scale[1]], (len(s), 1))
        pb = np.tile([rb * np.cos(b) / scale[0], rb * np.sin(b) / scale[1]], (len(s), 1))
        worst = max(worst, float(segment_distance(p, pa, pb).max()))
    return worst


@pytest.mark.parametrize("tol", [1e-2, 1e-3, 1e-4])
@pytest.mark.parametrize("scale", [(1.0, 1.0), (3.0, 0.5)])
def test_ellipse_within_tol(tol, scale):
    fn = ellipse_r(2.0, 0.4, 0.3)
    theta0 = np.linspace(0, TWO_PI, 12, endpoint=False) + 0.05
    theta, r = refine_curve(fn, theta0, tol=tol, max_points=100_000, scale=scale)
    np.testing.assert_allclose(r, fn(theta), rtol=1e-14)          # points are on the curve
    assert np.all(np.diff(theta) > 0) and 0 <= theta[0] and theta[-1] < TWO_PI
    assert np.isin(np.mod(theta0, TWO_PI), theta).all()             # the start is kept
    assert max_deviation(theta, r, fn, scale) < tol
    # not wastefully dense: a circle of radius R needs pi / acos(1 - tol / R) points at
    # least; the ellipse in display units is within that of its largest semi-axis R
    R = max(2.0 / min(scale), 1.0)
    assert len(theta) < 12 + 8 * np.pi / np.arccos(1 - tol / R)


def test_circle_point_count_follows_the_sagitta():
    # a circle of radius 1: segment of angle h deviates 1 - cos(h / 2) from its chord; the
    # midpoint test at tol / 2 gives segments of at most 2 acos(1 - tol / 2) * 2
    tol = 1e-4
    theta, r = refine_curve(lambda t: np.ones_like(t), [0.0, np.pi], tol=tol, max_points=10**6)
    h = np.diff(np.append(theta, theta[0] + TWO_PI))
    assert np.all(1 - np.cos(h / 2) <= tol / 2)
    assert np.all(1 - np.cos(h) > tol / 2)      # each half of the parent was needed


def test_square_points_go_to_the_corners():
    tol = 1e-4
    theta0 = np.linspace(0, TWO_PI, 16, endpoint=False) + 0.1      # no corner among them
    theta, r = refine_curve(square_r, theta0, tol=tol, max_points=100_000)
    assert max_deviation(theta, r, square_r, (1.0, 1.0)) < tol
    x, y = r * np.cos(theta), r * np.sin(theta)
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float)
    d = np.linalg.norm(np.column_stack([x, y])[:, None, :] - corners[None], axis=2)
    assert np.all(d.min(axis=0) < tol)                    # every corner reached
    added = ~np.isin(theta, np.mod(theta0, TWO_PI))
    # along the straight edges the chord is the curve: every added point is near a corner
    assert added.sum() > 0 and np.all(d[added].min(axis=1) < 0.2)
    assert added.sum() < 4 * 40


def test_key_changes_are_located_to_tol():
    # a circle whose piece key changes at 1 rad and 4 rad: no curvature to see there, only
    # the key; the switch is bracketed by a chord shorter than tol
    tol = 1e-5
    key = lambda t: ((t > 1.0) & (t < 4.0)).astype(int)
    theta, r = refine_curve(lambda t: np.ones_like(t), np.linspace(0, TWO_PI, 8, endpoint=False),
                            tol=1.0, max_points=10_000, key_fn=key)
    theta_fine, _ = refine_curve(lambda t: np.ones_like(t),
                                 np.linspace(0, TWO_PI, 8, endpoint=False),
                                 tol=tol, max_points=10_000, key_fn=key)
    for s in (1.0, 4.0):
        gap = np.min(np.abs(theta_fine - s))
        assert gap < tol                                  # chord of a unit circle ~ angle
    assert len(theta) >= 8


def test_cap_is_respected():
    fn = ellipse_r(1.0, 0.05, 0.0)                        # sharp tips at 0 and pi
    theta0 = np.linspace(0, TWO_PI, 10, endpoint=False) + 0.01
    full, _ = refine_curve(fn, theta0, tol=1e-4, max_points=10**6)
    capped, _ = refine_curve(fn, theta0, tol=1e-4, max_points=len(full) - 7)
    assert len(capped) == len(full) - 7 and np.isin(np.mod(theta0, TWO_PI), capped).all()
    # a cap below the start keeps the start
    assert len(refine_curve(fn, theta0, tol=1e-4, max_points=3)[0]) == 10


def test_bad_arguments():
    with pytest.raises(ValueError, match="tol"):
        refine_curve(np.ones_like, [0.0, 1.0], tol=0.0, max_points=10)
    with pytest.raises(ValueError, match="two distinct"):
        refine_curve(np.ones_like, [0.0, TWO_PI], tol=0.1, max_points=10)
    with pytest.raises(ValueError, match="scale"):
        refine_curve(np.ones_like, [0.0, 1.0], tol=0.1, max_points=10, scale=(0.0, 1.0))
