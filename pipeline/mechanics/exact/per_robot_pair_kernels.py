"""Compiled (numba) kernel of the two-robot l2_per_robot solver: the plane's minimax root,
one direction at a time in a compiled loop (per_robot_pair.py, :meth:`PerRobotSolver._plane`).

In the simultaneously diagonalised coordinates y of lam (T^T H_1 T = diag(mu),
T^T H_2 T = I - diag(mu)), with b_i = T^T G_i^T a_i and e = b_1 - b_2 at a direction u, the
minimiser of theta f_1 + (1 - theta) f_2 is

    y_k(theta) = -(b2_k + theta e_k) / a_k(theta),  a_k(theta) = theta mu_k + (1 - theta)(1 - mu_k),

and the minimax over the plane is at theta = 1 where d(1) >= 0 (robot 1 alone tight), at
theta = 0 where d(0) <= 0 (robot 2), else at the root in (0, 1) of the non-increasing

    d(theta) = f_1 - f_2 = sum_k (2 mu_k - 1) y_k^2 + 2 e_k y_k + (c_1 - c_2),
    d'(theta) = -2 sum_k ((2 mu_k - 1) y_k + e_k)^2 / a_k(theta),

found by Newton's method kept inside a bisection bracket [lo, hi] (a step leaving the
bracket is replaced by its midpoint), started at the secant d(0) / (d(0) - d(1)) clipped to
[1e-6, 1 - 1e-6], and stopped once |d| is below the rounding of its own terms (1e-15 times
the sum of their magnitudes), the step is below 1e-15 theta, the bracket is below 1e-15,
or after ``steps`` steps. Each direction's iteration is the one the batched numpy version
ran for that row (the rows never interact), so the results are the same.

Functions are compiled on first use and cached on disk (numba ``cache=True``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

_JIT = dict(cache=True, error_model="numpy", nogil=True)


@njit(**_JIT)
def _y(th, mu, b2, e):
    """(y_0, y_1, a_0, a_1) at theta for one direction (module doc)."""
    a0 = th * mu[0] + (1 - th) * (1 - mu[0])
    a1 = th * mu[1] + (1 - th) * (1 - mu[1])
    return -(b2[0] + th * e[0]) / a0, -(b2[1] + th * e[1]) / a1, a0, a1


@njit(**_JIT)
def _d(y0, y1, w, e, dc):
    """d = f_1 - f_2 at y for one direction (module doc)."""
    return (w[0] * y0 + 2.0 * e[0]) * y0 + (w[1] * y1 + 2.0 * e[1]) * y1 + dc


@njit(**_JIT)
def plane_theta(B1, B2, dc, mu, steps, theta, tight):
    """The plane's minimax weight per direction: B1, B2 (N, 2) the b_i in y, dc (N,) the
    c_1 - c_2, mu (2,) in [0, 1], steps the Newton steps at most. Writes theta (N,) in
    [0, 1] and tight (N,): 0 robot 1 alone tight (theta = 1), 1 robot 2 (theta = 0), 2 both
    (the root of d)."""
    n = B1.shape[0]
    w = np.empty(2)
    w[0] = 2.0 * mu[0] - 1.0
    w[1] = 2.0 * mu[1] - 1.0
    b2 = np.empty(2)
    e = np.empty(2)
    has1 = min(mu[0], mu[1]) > 0
    has0 = max(mu[0], mu[1]) < 1
    for i in range(n):
        b2[0] = B2[i, 0]
        b2[1] = B2[i, 1]
        e[0] = B1[i, 0] - B2[i, 0]
        e[1] = B1[i, 1] - B2[i, 1]
        if has1:
            y0, y1, _, _ = _y(1.0, mu, b2, e)
            d1 = _d(y0, y1, w, e, dc[i])
        else:
            d1 = -np.inf
        if has0:
            y0, y1, _, _ = _y(0.0, mu, b2, e)
            d0 = _d(y0, y1, w, e, dc[i])
        else:
            d0 = np.inf
        if d1 >= 0:
            theta[i] = 1.0
            tight[i] = 0
            continue
        if not (d1 < 0 and d0 > 0):                 # no root in (0, 1): robot 2 alone
            theta[i] = 0.0
            tight[i] = 1
            continue
        if np.isfinite(d0) and np.isfinite(d1):
            th = min(max(d0 / (d0 - d1), 1e-6), 1 - 1e-6)
        else:
            th = 0.5
        lo, hi = 0.0, 1.0
        for _ in range(steps):
            y0, y1, a0, a1 = _y(th, mu, b2, e)
            d = _d(y0, y1, w, e, dc[i])
            g0 = w[0] * y0 + e[0]
            g1 = w[1] * y1 + e[1]
            dd = -2.0 * (g0 * g0 / a0 + g1 * g1 / a1)
            if d > 0:
                lo = th
            else:
                hi = th
            nxt = th - d / dd
            if not (nxt >= lo and nxt <= hi):
                nxt = 0.5 * (lo + hi)
            noise = 1e-15 * (abs(w[0] * y0 * y0) + abs(w[1] * y1 * y1) + abs(2 * e[0] * y0)
                             + abs(2 * e[1] * y1) + abs(dc[i]))
            if abs(d) <= noise or abs(nxt - th) <= 1e-15 * th or hi - lo <= 1e-15:
                break
            th = nxt
        theta[i] = th
        tight[i] = 2
