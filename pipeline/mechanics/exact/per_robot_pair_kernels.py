"""Compiled (numba) kernels of the two-robot l2_per_robot solver (per_robot_pair.py), one
direction at a time in a compiled loop: the plane's minimax root (:func:`_theta`), the
one-variable minimax on a segment (:func:`_line`, :func:`_segment`), and with them the lam
axis of wrench balance (:func:`axis_minimax`) and the plane with the admissible polygon's
edges of force balance (:func:`pair_minimax`, :func:`_edges`).

The plane.

In the simultaneously diagonalised coordinates y of lam (T^T H_1 T = diag(mu),
T^T H_2 T = I - diag(mu)), with b_i = T^T G_i^T a_i and e = b_1 - b_2 at a direction u, the
minimiser of theta f_1 + (1 - theta) f_2 is

    y_k(theta) = -(b2_k + theta e_k) / a_k(theta),  a_k(theta) = theta mu_k + (1 - theta)(1 - mu_k),

and the minimax over the plane is at theta = 1 where d(1) >= 0 (robot 1 alone tight), at
theta = 0 where d(0) <= 0 (robot 2), else at the root in (0, 1) of the non-increasing

    d(theta) = f_1 - f_2 = sum_k (2 mu_k - 1) y_k^2 + 2 e_k y_k + (c_1 - c_2),
    d'(theta) = -2 sum_k ((2 mu_k - 1) y_k + e_k)^2 / a_k(theta),

found by Newton's method kept inside a bisection bracket [lo, hi] (a step leaving the
bracket is replaced by its midpoint), started at the root of the previous direction that
had one (the solver orders neighbouring directions next to each other) or at the secant
d(0) / (d(0) - d(1)), clipped to [1e-6, 1 - 1e-6], and stopped once |d| is below the
rounding of its own terms (1e-15 times the sum of their magnitudes), the step is below 1e-15 theta, the bracket is below 1e-15,
or after ``steps`` steps.

A line lam = l0 + s v: f_i(s) = alpha_i s^2 + 2 beta_i s + gamma_i, the minimax of the two
convex quadratics at a robot's own minimiser or a root of f_1 = f_2, clipped to the
segment the cone rows leave (:func:`_line`); beta is linear and gamma quadratic in u, so
each direction costs a few products per edge.

Functions are compiled on first use and cached on disk (numba ``cache=True``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from pipeline.mechanics.conic_kernels import borrowed

_JIT = dict(cache=True, error_model="numpy", nogil=True)
#: the helpers called per direction: inlined where they are called (numba's inliner, so
#: that no array argument is reference-counted per call)
_INLINE = dict(_JIT, inline="always")

#: a cone row or a segment direction below this (relative) counts as zero
FLAT = 1e-14


@njit(**_INLINE)
def _y(th, mu, b2, e):
    """(y_0, y_1, a_0, a_1) at theta for one direction (module doc)."""
    a0 = th * mu[0] + (1 - th) * (1 - mu[0])
    a1 = th * mu[1] + (1 - th) * (1 - mu[1])
    return -(b2[0] + th * e[0]) / a0, -(b2[1] + th * e[1]) / a1, a0, a1


@njit(**_INLINE)
def _d(y0, y1, w, e, dc):
    """d = f_1 - f_2 at y for one direction (module doc)."""
    return (w[0] * y0 + 2.0 * e[0]) * y0 + (w[1] * y1 + 2.0 * e[1]) * y1 + dc


@njit(**_INLINE)
def _theta(mu, w, b2, e, dc, steps, start):
    """The plane's minimax weight at one direction (module doc): mu (2,) in [0, 1], w = 2 mu
    - 1, b2 and e = b1 - b2 (2,) in y, dc = c_1 - c_2, steps the Newton steps at most;
    Newton starts at ``start`` (clipped to [1e-6, 1 - 1e-6]) where it is in (0, 1) (the
    previous direction's root: neighbouring directions have nearby roots), else at the
    secant. Returns (theta in [0, 1], tight: 0 robot 1 alone tight (theta = 1), 1 robot 2
    (theta = 0), 2 both (the root of d))."""
    if min(mu[0], mu[1]) > 0:
        y0, y1, _, _ = _y(1.0, mu, b2, e)
        d1 = _d(y0, y1, w, e, dc)
    else:
        d1 = -np.inf
    if max(mu[0], mu[1]) < 1:
        y0, y1, _, _ = _y(0.0, mu, b2, e)
        d0 = _d(y0, y1, w, e, dc)
    else:
        d0 = np.inf
    if d1 >= 0:
        return 1.0, 0
    if not (d1 < 0 and d0 > 0):                     # no root in (0, 1): robot 2 alone
        return 0.0, 1
    if start > 0 and start < 1:
        th = min(max(start, 1e-6), 1 - 1e-6)
    elif np.isfinite(d0) and np.isfinite(d1):
        th = min(max(d0 / (d0 - d1), 1e-6), 1 - 1e-6)
    else:
        th = 0.5
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        y0, y1, a0, a1 = _y(th, mu, b2, e)
        d = _d(y0, y1, w, e, dc)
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
                         + abs(2 * e[1] * y1) + abs(dc))
        if abs(d) <= noise or abs(nxt - th) <= 1e-15 * th or hi - lo <= 1e-15:
            break
        th = nxt
    return th, 2


@njit(**_INLINE)
def _nanmax(x, y):
    """max(x, y), nan if either is nan (numpy's maximum)."""
    if x != x or y != y:
        return np.nan
    return x if x >= y else y


@njit(**_INLINE)
def _quad(a, b, g, s):
    """f(s) = a s^2 + 2 b s + g."""
    return (a * s + 2 * b) * s + g


@njit(**_INLINE)
def _line(a0, a1, b0, b1, g0, g1, lo, hi):
    """min over s in [lo, hi] of h(s) = max(f_1(s), f_2(s)), f_i = a_i s^2 + 2 b_i s + g_i
    (two convex quadratics, a_i >= 0), for one direction: (s*, h(s*), tight: 0 robot 1's f
    alone is the larger, 1 robot 2's, 2 both).

    The unconstrained minimiser of the convex h is one of: the minimiser -b_i / a_i of an
    f_i that is the larger there, or a root of (a_1 - a_2) s^2 + 2 (b_1 - b_2) s + g_1 - g_2
    = 0 (the stable pair q / da, dc / q; -dc / (2 db) where the quadratic is linear to
    FLAT); h is evaluated at each and the least kept (the first of equals), then clipped to
    [lo, hi] (h convex in one variable). Without any finite candidate (both f linear and
    equal slopes) s = 0 is clipped."""
    c0 = -b0 / a0 if a0 > 0 else np.nan
    c1 = -b1 / a1 if a1 > 0 else np.nan
    da, db, dc = a0 - a1, b0 - b1, g0 - g1
    disc = db * db - da * dc
    sq = np.sqrt(disc) if disc >= 0 else np.nan
    q = -(db + np.copysign(sq, db))
    if abs(da) <= FLAT * (abs(a0) + abs(a1)):
        c2 = -dc / (2 * db)
        c3 = np.nan
    else:
        c2 = q / da
        c3 = dc / q
    # the candidates in order, scalars (no array per call): the least h, the first of equals
    best, j, sbest = np.inf, 0, 0.0
    for c in range(4):
        x = c0 if c == 0 else (c1 if c == 1 else (c2 if c == 2 else c3))
        f1 = _quad(a0, b0, g0, x)
        f2 = _quad(a1, b1, g1, x)
        val = _nanmax(f1, f2)
        if (c == 0 and not f1 >= f2) or (c == 1 and not f2 >= f1) or not np.isfinite(val):
            val = np.inf
        if val < best:
            best, j, sbest = val, c, x
    s = sbest if np.isfinite(best) else 0.0
    s = min(max(s, lo), hi)
    return s, _nanmax(_quad(a0, b0, g0, s), _quad(a1, b1, g1, s)), min(j, 2)


@njit(**_JIT)
def line_batch(alpha, beta, gamma, lo, hi, s, h, tight):
    """:func:`_line` per column: alpha, beta, gamma (2, N), lo, hi (N,) -> s, h, tight (N,)."""
    for i in range(beta.shape[1]):
        s[i], h[i], tight[i] = _line(alpha[0, i], alpha[1, i], beta[0, i], beta[1, i],
                                     gamma[0, i], gamma[1, i], lo[i], hi[i])


@njit(**_INLINE)
def _segment(cv, rhs, use, flat, tol):
    """The segment of s with cv_j s >= rhs_j for the rows j in ``use`` (one direction;
    cv, rhs (r,)), and the rows in ``flat`` (cv_j = 0) holding, rhs_j <= tol: (lo, hi, lo's
    row, hi's row (the first of equal bounds; 0 where unbounded), ok: the flat rows hold
    and lo <= hi + tol)."""
    lo, hi, jl, jh, ok = -np.inf, np.inf, 0, 0, True
    for j in range(cv.shape[0]):
        if use[j]:
            b = rhs[j] / cv[j]
            if cv[j] > 0:
                if b > lo:
                    lo, jl = b, j
            elif b < hi:
                hi, jh = b, j
        elif flat[j] and not rhs[j] <= tol:
            ok = False
    return lo, hi, jl, jh, ok and lo <= hi + tol


@njit(**_INLINE)
def _norm(U, i, lam, A, G, offs):
    """max_k ||A_k u + G_k lam|| over the robots' torque slices offs[k]:offs[k + 1] of A
    (nw, 3), G (nw, p) at u = U[i] (each robot's squares summed in row order; NaN
    propagates): the solver's torque norm at its lam (p,), non-finite entries of lam taken
    as 0."""
    p = G.shape[1]
    for c in range(p):
        if not np.isfinite(lam[c]):
            lam[c] = 0.0
    big = 0.0
    for k in range(offs.size - 1):
        acc = 0.0
        for j in range(offs[k], offs[k + 1]):
            w = A[j, 0] * U[i, 0] + A[j, 1] * U[i, 1] + A[j, 2] * U[i, 2]
            for c in range(p):
                w += G[j, c] * lam[c]
            acc += w * w
        if k == 0 or acc > big or acc != acc:
            big = acc
    return np.sqrt(big)


@njit(**_JIT)
def axis_minimax(U, mono, cu, alpha, Bm, cq, C, KF0, use, flat, A, G, offs, lam, piece, norm):
    """The lam axis (p = 1) per direction u (U (N, 3), mono (6, N) its monomials, cu (N, r)
    = (K F0 u)): the segment C lam + KF0 u >= 0 (C (r,), use/flat (r,) the rows that bound
    it / that must hold, to tol = 1e-10 (1 + max |c_u|)), then :func:`_line` with
    a_i = alpha_i, b_i = Bm_i . u (Bm (2, 3)), g_i = cq_i . mono (cq (2, 6)). Writes lam (N,) and piece (N,): 3 + j at row j's end, else the
    tight robots, -1 where the segment is empty; norm (N,) the torque norm there
    (:func:`_norm`, A (nw, 3), G (nw, 1), offs the robots' slices; inf where the piece is
    -1)."""
    r = C.shape[0]
    scr_own = (np.empty(r), np.empty(1))
    U, mono, cu, Bm, cq, C, KF0, use, flat, A, G, offs, lam, piece, norm, scr = borrowed(
        (U, mono, cu, Bm, cq, C, KF0, use, flat, A, G, offs, lam, piece, norm, scr_own))
    rhs, x1 = scr
    for i in range(U.shape[0]):
        big = 0.0
        for j in range(r):
            big = max(big, abs(cu[i, j]))
        tol = 1e-10 * (1.0 + big)
        for j in range(r):
            rhs[j] = -(KF0[j, 0] * U[i, 0] + KF0[j, 1] * U[i, 1] + KF0[j, 2] * U[i, 2])
        lo, hi, jl, jh, ok = _segment(C, rhs, use, flat, tol)
        b0 = Bm[0, 0] * U[i, 0] + Bm[0, 1] * U[i, 1] + Bm[0, 2] * U[i, 2]
        b1 = Bm[1, 0] * U[i, 0] + Bm[1, 1] * U[i, 1] + Bm[1, 2] * U[i, 2]
        g0, g1 = 0.0, 0.0
        for c in range(6):
            g0 += cq[0, c] * mono[c, i]
            g1 += cq[1, c] * mono[c, i]
        x, _, tt = _line(alpha[0], alpha[1], b0, b1, g0, g1, lo, hi)
        lam[i] = x
        if not ok:
            piece[i] = -1
        elif x == lo:
            piece[i] = 3 + jl
        elif x == hi:
            piece[i] = 3 + jh
        else:
            piece[i] = tt
        x1[0] = x
        norm[i] = _norm(U, i, x1, A, G, offs) if ok else np.inf
    # the work arrays' owners live to here (their borrowed copies count no references)
    scr_own[0][0] = 0.0


@njit(**_INLINE)
def _edges(u, mono, slack, tol, strict, rowk, V, L0, AL, BE, GA, CV, RHS, USE, FLATM, r, rhs,
           lam):
    """The optimum on the admissible polygon's edges (p = 2) at one direction u (3,) whose
    plane minimiser is not admissible (mono (6,) u's monomials, slack (r,) the plane
    minimiser's, tol the rows' tolerance; rhs (r,) work space). Edge e lies on row
    k = rowk[e]: lam = L0_e u + s V_e, f_i(s) = AL_ei s^2 + 2 (BE_ei . u) s + GA_ei . mono,
    the other rows bound s (CV_e s >= RHS_e u, USE/FLATM the rows that bound it / that must
    hold). With ``strict`` (h strictly convex) an edge serves only where the plane
    minimiser violates its row. The least h of the admissible edges' minimax wins (the
    first of equals); writes lam (2,) (0 where no edge is admissible) and returns the
    piece: 3 + 3 r + a r + b at the vertex of rows a < b, 3 + 3 k + tight inside edge k,
    -1 where no edge is admissible."""
    best = np.inf
    lam[0] = 0.0
    lam[1] = 0.0
    piece = -1
    for e in range(rowk.shape[0]):
        k = rowk[e]
        if strict and not slack[k] < -tol:
            continue
        for j in range(CV.shape[1]):
            rhs[j] = RHS[e, j, 0] * u[0] + RHS[e, j, 1] * u[1] + RHS[e, j, 2] * u[2]
        lo, hi, jl, jh, ok = _segment(CV[e], rhs, USE[e], FLATM[e], tol)
        b0 = BE[e, 0, 0] * u[0] + BE[e, 0, 1] * u[1] + BE[e, 0, 2] * u[2]
        b1 = BE[e, 1, 0] * u[0] + BE[e, 1, 1] * u[1] + BE[e, 1, 2] * u[2]
        g0, g1 = 0.0, 0.0
        for c in range(6):
            g0 += GA[e, 0, c] * mono[c]
            g1 += GA[e, 1, c] * mono[c]
        x, val, tt = _line(AL[e, 0], AL[e, 1], b0, b1, g0, g1, lo, hi)
        if not (ok and val < best):
            continue
        best = val
        vj = jl if x == lo else (jh if x == hi else -1)
        if vj >= 0:
            a, b = min(vj, k), max(vj, k)
            piece = 3 + 3 * r + a * r + b
        else:
            piece = 3 + 3 * k + tt
        for c in range(2):
            lam[c] = (L0[e, c, 0] * u[0] + L0[e, c, 1] * u[1] + L0[e, c, 2] * u[2]) + x * V[e, c]
    return piece


@njit(**_INLINE)
def _vertex_certified(U, i, cu, vx, Lv, Mv, C, A, G, offs, tol, lam):
    """Whether vertex vx of the admissible polygon (rows j < k: lam_v = Lv[vx] u) is the
    optimum at direction u = U[i] (cu (N, r) = K F0 u), a sufficient condition: every row
    holds there (C lam_v + c_u >= -tol), one robot's ||w_i||^2 exceeds the other's by a
    relative 1e-9 (so h is differentiable there, gradient g = 2 (H_i lam_v + b_i)), and
    g = a C_j + b C_k with a, b > 1e-9 (|a| + |b|) ((a, b) = Mv[vx, i] u): the KKT conditions
    of the convex program min h over the polygon, strictly. Writes lam_v into lam (2,);
    returns (certified, the torque norm sqrt(max_i ||w_i||^2) there, as :func:`_norm`)."""
    u0, u1, u2 = U[i, 0], U[i, 1], U[i, 2]
    for c in range(2):
        lam[c] = Lv[vx, c, 0] * u0 + Lv[vx, c, 1] * u1 + Lv[vx, c, 2] * u2
    for j in range(C.shape[0]):
        if not (C[j, 0] * lam[0] + C[j, 1] * lam[1] + cu[i, j] >= -tol):
            return False, 0.0
    f0, f1 = 0.0, 0.0
    for q in range(offs[0], offs[2]):
        w = A[q, 0] * u0 + A[q, 1] * u1 + A[q, 2] * u2 + G[q, 0] * lam[0] + G[q, 1] * lam[1]
        if q < offs[1]:
            f0 += w * w
        else:
            f1 += w * w
    if f0 > f1 * (1.0 + 1e-9):
        t, big = 0, f0
    elif f1 > f0 * (1.0 + 1e-9):
        t, big = 1, f1
    else:
        return False, 0.0
    a = Mv[vx, t, 0, 0] * u0 + Mv[vx, t, 0, 1] * u1 + Mv[vx, t, 0, 2] * u2
    b = Mv[vx, t, 1, 0] * u0 + Mv[vx, t, 1, 1] * u1 + Mv[vx, t, 1, 2] * u2
    eps = 1e-9 * (abs(a) + abs(b))
    return a > eps and b > eps, np.sqrt(big)


@njit(**_JIT)
def pair_minimax(U, mono, cu, yB, dcq, mu, T, C, steps, carry, strict, rowk, V, L0, AL, BE, GA,
                 CV, RHS, USE, FLATM, Lv, Mv, vkey, vfirst, A, G, offs, lam, piece, norm):
    """The two-robot minimax under force balance (p = 2) per direction u (U (N, 3), mono
    (6, N) its monomials, cu (N, r) = (K F0 u) the cone rows' offsets): the plane's
    minimiser lam = T y(theta*) (b_i = yB_i u, c_1 - c_2 = dcq . mono; :func:`_theta`, from
    the last root found at an earlier direction where ``carry``, else from the secant),
    kept where every row holds, C lam + c_u >= -tol (tol = 1e-10 (1 + max |c_u|)), with
    the tight robots as its piece; else the edges' optimum (:func:`_edges`, the edge data
    as there). Writes lam (N, 2) (0 where nothing is admissible), piece (N,) and norm (N,),
    the torque norm at lam (:func:`_norm`, A (nw, 3), G (nw, 2), offs the robots' slices;
    inf where the piece is -1). With ``vfirst`` the last optimal vertex is tried first
    (:func:`_vertex_certified`, the vertices' Lv (V, 2, 3), Mv (V, 2, 2, 3) and piece keys
    vkey (V,)) and kept where certified."""
    r = C.shape[0]
    scr_own = (np.empty(2), np.empty(2), np.empty(2), np.empty(r), np.empty(max(r, 1)),
               np.empty(2), np.empty(6))
    (U, mono, cu, yB, dcq, mu, T, C, rowk, V, L0, AL, BE, GA, CV, RHS, USE, FLATM, Lv, Mv, vkey,
     A, G, offs, lam, piece, norm, scr) = borrowed((U, mono, cu, yB, dcq, mu, T, C, rowk, V, L0,
                                                     AL, BE, GA, CV, RHS, USE, FLATM, Lv, Mv,
                                                     vkey, A, G, offs, lam, piece, norm,
                                                     scr_own))
    w, b2, e, slack, rhs, out, mo = scr
    w[0] = 2.0 * mu[0] - 1.0
    w[1] = 2.0 * mu[1] - 1.0
    prev = -1.0
    pv = -1                         # the last optimal vertex (index into Lv), -1: none
    for i in range(U.shape[0]):
        u = U[i]
        big = 0.0
        for j in range(r):
            big = max(big, abs(cu[i, j]))
        tol = 1e-10 * (1.0 + big)
        if vfirst and pv >= 0:
            ok, nv = _vertex_certified(U, i, cu, pv, Lv, Mv, C, A, G, offs, tol, out)
            if ok:
                lam[i, 0], lam[i, 1] = out[0], out[1]
                piece[i], norm[i] = vkey[pv], nv
                continue
        for c in range(2):
            b1c = yB[0, c, 0] * u[0] + yB[0, c, 1] * u[1] + yB[0, c, 2] * u[2]
            b2[c] = yB[1, c, 0] * u[0] + yB[1, c, 1] * u[1] + yB[1, c, 2] * u[2]
            e[c] = b1c - b2[c]
        dc = 0.0
        for c in range(6):
            mo[c] = mono[c, i]
            dc += dcq[c] * mo[c]
        th, tight = _theta(mu, w, b2, e, dc, steps, prev if carry else -1.0)
        if tight == 2:
            prev = th
        y0, y1, _, _ = _y(th, mu, b2, e)
        l0 = T[0, 0] * y0 + T[0, 1] * y1
        l1 = T[1, 0] * y0 + T[1, 1] * y1
        ok = np.isfinite(l0) and np.isfinite(l1)
        for j in range(r):
            slack[j] = C[j, 0] * l0 + C[j, 1] * l1 + cu[i, j]
            if not slack[j] >= -tol:
                ok = False
        if ok:
            out[0], out[1] = l0, l1
            piece[i] = tight
        elif rowk.shape[0] == 0:
            out[0], out[1] = 0.0, 0.0
            piece[i] = -1
        else:
            piece[i] = _edges(u, mo, slack, tol, strict, rowk, V, L0, AL, BE, GA, CV, RHS, USE,
                              FLATM, r, rhs, out)
        lam[i, 0], lam[i, 1] = out[0], out[1]
        norm[i] = _norm(U, i, out, A, G, offs) if piece[i] >= 0 else np.inf
        if vfirst and piece[i] >= 3 + 3 * r:             # a vertex: tried first next time
            for v in range(vkey.size):
                if vkey[v] == piece[i]:
                    pv = v
    # the work arrays' owners live to here (their borrowed copies count no references)
    scr_own[0][0] = 0.0
