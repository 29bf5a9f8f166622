"""Compiled (numba) kernel of the l2_per_robot active-set path: the solve of one active set
per direction and its primal-dual certificate, one direction at a time in a compiled loop.

The mathematics is that of per_robot_active.py (:meth:`ActiveSetPath._newton`), in the
notation of per_robot_conic.py: at a direction u (data a = A u (nw,), c_u (r,)) and for an
active set (T tight robots, A active cone rows) the unknowns z = (lam (p), t, k (m), mu (r))
solve the KKT equations

    2 sum_i k_i G_i^T w_i - C^T mu = 0,   1 - 2 t sum_i k_i = 0,
    t^2 - ||w_i||^2 = 0 (i in T),  k_i = 0 (i not in T),
    c_j + C_j lam = 0 (j in A),    mu_j = 0 (j not in A),       w = a + G lam,

by, per set kind: one tight robot, the closed form lam = Lam u + V V^T lam_0 (an
equality-constrained least-squares problem, linear in u: its least-norm solution, plus the
start lam_0's component along the free directions V of a set whose optimum is not unique,
which no equation of the set sees), t = ||w_i||, k_i = 1 / (2 t), mu = -Nu u / t, and its
certificate from the set's affine form in (u, V^T lam_0) (:func:`_single_verdict`: one
matrix-vector product gives lam, every robot's torques, the cone rows and t times the
stationarity, the entries the full residual computes as sums over lam); two tight
robots, the root theta* of the concave dual's derivative g'(theta) = ||w_i||^2 - ||w_j||^2
(Newton inside a bisection bracket, after both robots' Hessians were diagonalised at once;
lam's component along V is the start's, as for one robot);
a vertex (|T| >= 3, |T| + |A| = p + 1), Newton's method on its primal equations and one
linear solve of J^T y = e_t for the multipliers: where C_A has full row rank and the optimum
is unique (kind VERTEX) in the null space of the cone rows, lam = L u + Z eta, on the |T|
equations t^2 = ||w_i||^2 in (eta, t) (mu_A then from the stationarity, by pinv(C_A^T)),
else on all p + 1 equations in (lam, t); then, for every kind but the first,
Newton's method on the KKT equations above (the set's V V^T added to the lam block where
its optimum is not unique; in the set's own unknowns, the multipliers off the set set to
0; where C_A has full row rank, in the null space of the cone rows, lam = L u + Z eta, in
(eta, t, k_T) with mu_A from the stationarity afterwards: kinds VERTEX and NULL), a row
stopping once its residual is below NEWTON_RTOL of the certificate's tolerance, not finite,
or not halving from the third step on (after a converged vertex solve, and after the
null-space Newton, the residual is evaluated from that solve's own torques,
:func:`_null_residual`: every entry as :func:`_residual` has it, without a second
w = a + G lam). A result is
certified where |residual| <= tol (1 + max|c_u| + t^2), t > 0, k, mu >= -tol,
t^2 - ||w_i||^2 >= -tol t^2 and c_u + C lam >= -tol (1 + max|c_u|).

The driver, :func:`attempt_rounds`, runs every attempt of a chunk of directions in one
call: a direction tries its sources (anchors) in order until one is certified, with the
face recentring (:func:`_recentre`) inside; the helpers it calls per attempt and per
Newton step (the set solvers included) are inlined into it (a call between compiled
functions cost more than the work of a residual), and it works on borrowed arrays
(conic_kernels.borrowed: meminfo null, so that numba counts no references inside the loop: an
inlined helper counted each array it was given, two atomic operations each, 15-20 % of
the whole radius call on random-4) and makes no views of them (row copies and row
indices instead). Functions are compiled on first use and cached on disk (numba
``cache=True``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from pipeline.mechanics.conic_kernels import borrowed, lu_factor_block, lu_solve_block

_JIT = dict(cache=True, error_model="numpy", nogil=True)
#: the small helpers called per attempt or per Newton step: inlined where they are called
#: (a call between compiled functions cost more than the work of _residual, 2.6 x)
_INLINE = dict(_JIT, inline="always")

#: set kinds of the table (per_robot_active.ActiveSetPath._table)
GENERAL, SINGLE, PAIR, VERTEX, NULL = 0, 1, 2, 3, 4


@njit(**_INLINE)
def _affine_lam(M, X, sid, u, y, p, q, out):
    """out[:p] = M[sid] u + X[sid, :p, :q] y[:q]: a set's lam, linear in the direction u
    (M (S, >= p, 3)) plus its part along the set's own coordinates y (X (S, >= p, >= q))."""
    for c in range(p):
        acc = 0.0
        for c2 in range(3):
            acc += M[sid, c, c2] * u[c2]
        for j in range(q):
            acc += X[sid, c, j] * y[j]
        out[c] = acc


@njit(**_INLINE)
def _closed_lam(M, sid, u, free, z, out):
    """out[:p] = M[sid] u + free[sid] z[:p]: a closed form's lam, linear in u (M (S, p, 3)),
    with the start z's component along the set's free directions (free = V V^T)."""
    p = free.shape[1]
    _affine_lam(M, free, sid, u, z, p, p, out)


@njit(**_INLINE)
def _torques(a, G, lam, W):
    """w = a + G lam (the weighted torques of every robot) into W (nw,); lam (>= p,), its
    first p entries used."""
    nw, p = G.shape
    for k in range(nw):
        acc = a[k]
        for c in range(p):
            acc += G[k, c] * lam[c]
        W[k] = acc


@njit(**_INLINE)
def _robot_sq(W, starts, i):
    """||w_i||^2: the squares of robot i's rows starts[i]:starts[i + 1] of W, summed in order."""
    nn = 0.0
    for k in range(starts[i], starts[i + 1]):
        nn += W[k] * W[k]
    return nn


@njit(**_INLINE)
def _robot_norm(W, G, starts, i, g, gr):
    """||w_i||^2 of robot i's rows starts[i]:starts[i + 1] of W, and G_i^T w_i into row gr
    of g (., >= p) (no view of it: a view costs a reference count)."""
    p = G.shape[1]
    nn = 0.0
    for c in range(p):
        g[gr, c] = 0.0
    for k in range(starts[i], starts[i + 1]):
        nn += W[k] * W[k]
        for c in range(p):
            g[gr, c] += W[k] * G[k, c]
    return nn


@njit(**_INLINE)
def _max_abs(res):
    """max |res_k| of a residual (inf if any entry is not finite)."""
    big = 0.0
    for k in range(res.size):
        v = abs(res[k])
        if not (v <= big):
            if not np.isfinite(v):
                return np.inf
            big = v
    return big


@njit(**_INLINE)
def _residual(a, cu, z, tight, act, G, C, starts, W, gw, s, lrow, res):
    """The KKT residual res (q,) at z, with w = a + G lam in W (nw,), G_i^T w_i in gw (m, p)
    (not for a robot off the set with k_i = 0, which the residual and the set's Jacobian do
    not read), s_i = t^2 - ||w_i||^2 in s (m,), c_u + C lam in lrow (r,). Returns max |res|
    (inf if any entry is not finite)."""
    nw, p = G.shape
    m, r = starts.size - 1, C.shape[0]
    d = p + 1
    t = z[p]
    _torques(a, G, z, W)
    for c in range(p):
        res[c] = 0.0
    ksum = 0.0
    for i in range(m):
        ki = z[d + i]
        ksum += ki
        if ki != 0.0 or tight[i]:
            s[i] = t * t - _robot_norm(W, G, starts, i, gw, i)
            for c in range(p):
                res[c] += 2.0 * ki * gw[i, c]
        else:               # a robot off the set at k_i = 0: its slack only (gw[i] unused)
            s[i] = t * t - _robot_sq(W, starts, i)
        res[d + i] = s[i] if tight[i] else ki
    for j in range(r):
        acc = cu[j]
        mu = z[d + m + j]
        if mu != 0.0:
            for c in range(p):
                acc += C[j, c] * z[c]
                res[c] -= mu * C[j, c]
        else:               # a row off the set (mu_j = 0): no stationarity term
            for c in range(p):
                acc += C[j, c] * z[c]
        lrow[j] = acc
        res[d + m + j] = acc if act[j] else mu
    res[p] = 1.0 - 2.0 * t * ksum
    return _max_abs(res)


@njit(**_INLINE)
def _jacobian(z, tight, act, C, GtG, free, st, gw, J):
    """The KKT Jacobian J (q, q) at z (after :func:`_residual`, whose gw it reads), the
    set's V V^T free[st] added to the lam block."""
    p = C.shape[1]
    m, r = gw.shape[0], C.shape[0]
    d = p + 1
    t = z[p]
    for k in range(J.shape[0]):
        for k2 in range(J.shape[1]):
            J[k, k2] = 0.0
    ksum = 0.0
    for i in range(m):
        ksum += z[d + i]
    for c in range(p):
        for e in range(p):
            acc = free[st, c, e]
            for i in range(m):
                acc += 2.0 * z[d + i] * GtG[i, c, e]
            J[c, e] = acc
        for i in range(m):
            J[c, d + i] = 2.0 * gw[i, c]
        for j in range(r):
            J[c, d + m + j] = -C[j, c]
    J[p, p] = -2.0 * ksum
    for i in range(m):
        J[p, d + i] = -2.0 * t
        if tight[i]:
            for c in range(p):
                J[d + i, c] = -2.0 * gw[i, c]
            J[d + i, p] = 2.0 * t
        else:
            J[d + i, d + i] = 1.0
    for j in range(r):
        if act[j]:
            for c in range(p):
                J[d + m + j, c] = C[j, c]
        else:
            J[d + m + j, d + m + j] = 1.0


@njit(**_INLINE)
def _pair_g(th, alpha, sid, work, dbb, e):
    """(g'(theta), g''(theta)) of the two-robot dual (alpha[sid] its alpha, y_j and dy in
    rows 1, 2 of work), xi (e,) its minimiser into row 3 of work, dxi / dtheta into row 4
    (module doc of per_robot_active, ActiveSetPath._pair)."""
    val, der = dbb, 0.0
    for k in range(e):
        al = alpha[sid, k]
        dy = work[2, k]
        c2 = 2.0 * al - 1.0
        dk = th * al + (1.0 - th) * (1.0 - al)
        xi = -(work[1, k] + th * dy) / dk
        dxi = -(dy + c2 * xi) / dk
        work[3, k], work[4, k] = xi, dxi
        val += 2.0 * dy * xi + c2 * xi * xi
        der += 2.0 * dy * dxi + 2.0 * c2 * xi * dxi
    return val, der


@njit(**_INLINE)
def _pair(u, a, z, sid, G, starts, free, pi, pj, pe, alpha, Yi, Yj, BBi, BBj, Lp, ZX, nA, Aidx,
          Pmu, pair_steps, W, zp, work):
    """The two-robot closed form into z where it is finite (True), else z is kept (False);
    lam's component along the set's free directions V (V V^T = free[sid]) is z's."""
    nw, p = G.shape
    m = starts.size - 1
    i, j, e = pi[sid], pj[sid], pe[sid]
    d = p + 1
    # rows of work: 0 y_i, 1 y_j, 2 dy = y_i - y_j, 3 xi, 4 dxi (no views: a view costs
    # a reference count)
    for k in range(e):
        ai = 0.0
        aj = 0.0
        for c in range(3):
            ai += Yi[sid, k, c] * u[c]
            aj += Yj[sid, k, c] * u[c]
        work[0, k], work[1, k] = ai, aj
        work[2, k] = ai - aj
    dbb = 0.0
    for c in range(3):
        for c2 in range(3):
            dbb += u[c] * (BBi[sid, c, c2] - BBj[sid, c, c2]) * u[c2]
    k0i, k0j = z[d + i], z[d + j]
    th = k0i / (k0i + k0j)
    if not np.isfinite(th):
        th = 0.5
    th = min(max(th, 1e-6), 1.0 - 1e-6)
    g0, _ = _pair_g(1e-12, alpha, sid, work, dbb, e)
    g1, _ = _pair_g(1.0 - 1e-12, alpha, sid, work, dbb, e)
    if not (g0 > 0.0 and g1 < 0.0):
        return False
    lo, hi = 0.0, 1.0
    for _step in range(pair_steps):
        val, der = _pair_g(th, alpha, sid, work, dbb, e)
        if val > 0:
            lo = th
        if val < 0:
            hi = th
        step = val / der
        if val == 0 or abs(step) <= 1e-12:
            # converged: the root is within the step of th, an end of the bracket now;
            # the safeguard below would take th - step, equal to that end in floating
            # point, for a step outside the bracket and bisect away from the root
            if th - step >= lo and th - step <= hi:
                th -= step
            break
        new = th - step
        if not (new > lo and new < hi):
            new = 0.5 * (lo + hi)
        th = new
    _pair_g(th, alpha, sid, work, dbb, e)
    for k in range(zp.size):
        zp[k] = 0.0
    _closed_lam(Lp, sid, u, free, z, zp)
    for c in range(p):
        for k in range(e):
            zp[c] += ZX[sid, c, k] * work[3, k]
    _torques(a, G, zp, W)
    # G_i^T w_i, G_j^T w_j into rows 3, 4 of work (xi, dxi no longer needed)
    ni = _robot_norm(W, G, starts, i, work, 3)
    nj = _robot_norm(W, G, starts, j, work, 4)
    t = np.sqrt(max(ni, nj))
    ki, kj = th / (2.0 * t), (1.0 - th) / (2.0 * t)
    zp[p] = t
    zp[d + i] = ki
    zp[d + j] = kj
    for c in range(p):
        work[5, c] = 2.0 * (ki * work[3, c] + kj * work[4, c])
    for jj in range(nA[sid]):
        acc = 0.0
        for c in range(p):
            acc += Pmu[sid, jj, c] * work[5, c]
        zp[d + m + Aidx[sid, jj]] = acc
    for k in range(zp.size):
        if not np.isfinite(zp[k]):
            return False
    for k in range(zp.size):
        z[k] = zp[k]
    return True


@njit(**_INLINE)
def _vertex_verdict(finite, size, tol, step, prev):
    """A vertex Newton's step verdict from its residual's largest entry ``size``: 1
    converged (size <= tol), -1 failed (not finite, or from the third step on not halving
    the previous size ``prev``), 0 go on."""
    if not finite:
        return -1
    if size <= tol:
        return 1
    if step >= 2 and not (size < 0.5 * prev):
        return -1
    return 0


@njit(**_INLINE)
def _vertex(a, cu, z, tight, act, G, C, starts, steps, ftol, W, x, F, Jv, JT, piv, idx, y):
    """A vertex set's primal Newton and multipliers into z (True where it converged and the
    multipliers are finite; z kept otherwise)."""
    nw, p = G.shape
    m, r = starts.size - 1, C.shape[0]
    d = p + 1
    nidx = 0
    for i in range(m):
        if tight[i]:
            idx[nidx] = i
            nidx += 1
    for j in range(r):
        if act[j]:
            idx[nidx] = m + j
            nidx += 1
    for c in range(d):
        x[c] = z[c]
    amax = 0.0
    for j in range(r):
        amax = max(amax, abs(cu[j]))
    scale = 1.0 + amax + x[p] * x[p]
    prev = np.inf
    ok = False
    for step in range(steps):
        # F (the set's p + 1 primal equations) and its Jacobian Jv at x
        t = x[p]
        _torques(a, G, x, W)
        size = 0.0
        finite = True
        for row in range(d):
            cn = idx[row]
            if cn < m:
                F[row] = t * t - _robot_norm(W, G, starts, cn, Jv, row)
                for c in range(p):
                    Jv[row, c] *= -2.0
                Jv[row, p] = 2.0 * t
            else:
                jr = cn - m
                acc = cu[jr]
                for c in range(p):
                    acc += C[jr, c] * x[c]
                    Jv[row, c] = C[jr, c]
                F[row] = acc
                Jv[row, p] = 0.0
            v = abs(F[row])
            finite = finite and np.isfinite(v)
            size = max(size, v)
        verdict = _vertex_verdict(finite, size, ftol * scale, step, prev)
        if verdict != 0:
            ok = verdict > 0
            break
        prev = size
        if not lu_factor_block(Jv, d, piv):
            break
        lu_solve_block(Jv, d, piv, F)
        for c in range(d):
            x[c] -= F[c]
    if not ok:
        return False
    # the multipliers: J^T y = e_t with J at x (Jv, not factorised: the loop stopped first)
    for row in range(d):
        for c in range(d):
            JT[c, row] = Jv[row, c]
        y[row] = 0.0
    y[p] = 1.0
    if not lu_factor_block(JT, d, piv):
        return False
    lu_solve_block(JT, d, piv, y)
    for c in range(d):
        if not np.isfinite(y[c]):
            return False
    for c in range(d):
        z[c] = x[c]
    for k in range(d, z.size):
        z[k] = 0.0
    for row in range(d):
        z[d + idx[row]] = y[row]
    return True


@njit(**_INLINE)
def _null_start(u, a, z, sid, tight, Lp, ZX, GL, nw, p, m, e, tidx, w0, scratch, x):
    """The start of a set solved in the null space of its cone rows (lam = L u + Z eta):
    the tight robots' indices (of m) into tidx, w0 = a + G L u (nw,), x[:e] = eta =
    Z^T (lam - L u) from z's lam (p,) (scratch (p,) holds lam - L u) and x[e] = z's t.
    Returns |T|."""
    nt = 0
    for i in range(m):
        if tight[i]:
            tidx[nt] = i
            nt += 1
    for kk in range(nw):                       # w0 = a + G L u
        acc = a[kk]
        for c in range(3):
            acc += GL[sid, kk, c] * u[c]
        w0[kk] = acc
    for c in range(p):                         # lam - L u
        acc = z[c]
        for c2 in range(3):
            acc -= Lp[sid, c, c2] * u[c2]
        scratch[c] = acc
    for j in range(e):                         # eta = Z^T (lam - L u)
        acc = 0.0
        for c in range(p):
            acc += ZX[sid, c, j] * scratch[c]
        x[j] = acc
    x[e] = z[p]
    return nt


@njit(**_INLINE)
def _null_torques(w0, GZ, sid, x, e, nw, W):
    """W = w0 + G Z eta (the torques at lam = L u + Z eta, eta = x[:e]) into W[:nw]."""
    for kk in range(nw):
        acc = w0[kk]
        for j in range(e):
            acc += GZ[sid, kk, j] * x[j]
        W[kk] = acc


@njit(**_INLINE)
def _null_lam_g(u, x, k, k0, sid, G, starts, Lp, ZX, tidx, nt, e, p, W, g, lam):
    """At a null-space set's solution: g = 2 sum_T k_i G_i^T w_i (p,) (k[k0:k0 + |T|] the
    tight robots' multipliers in tidx order, W the torques) and lam = L u + Z eta (eta =
    x[:e]) into lam[:p]."""
    for c in range(p):                         # g = 2 sum k_i G_i^T w_i, in a scalar
        acc = 0.0                              # (the same terms in the same order)
        for r in range(nt):
            i = tidx[r]
            for kk in range(starts[i], starts[i + 1]):
                acc += 2.0 * k[k0 + r] * W[kk] * G[kk, c]
        g[c] = acc
    _affine_lam(Lp, ZX, sid, u, x, p, e, lam)  # lam = L u + Z eta


@njit(**_INLINE)
def _vertex_null(u, a, cu, z, sid, tight, G, starts, Lp, ZX, pe, GZ, GL, nA, Aidx, Pmu, steps,
                 ftol, W, w0, x, F, Jv, JT, piv, tidx, y, g):
    """A vertex set's Newton in the null space of its cone rows (ActiveSetPath._vertex:
    lam = L u + Z eta, unknowns x = (eta, t), the |T| equations t^2 - ||w_i||^2 = 0) from
    z's lam and t, then its multipliers k_T (J^T k = e_t with J the reduced Jacobian) and
    mu_A = pinv(C_A^T) 2 sum k_i G_i^T w_i, into z (True where it converged and every
    entry is finite; z kept otherwise)."""
    nw, p = G.shape
    m = starts.size - 1
    d = p + 1
    e = pe[sid]
    nt = e + 1
    _null_start(u, a, z, sid, tight, Lp, ZX, GL, nw, p, m, e, tidx, w0, y, x)
    amax = 0.0
    for j in range(cu.size):
        amax = max(amax, abs(cu[j]))
    scale = 1.0 + amax + x[e] * x[e]
    prev = np.inf
    ok = False
    for step in range(steps):
        t = x[e]
        _null_torques(w0, GZ, sid, x, e, nw, W)
        size = 0.0
        finite = True
        for row in range(nt):
            i = tidx[row]
            nn = _robot_sq(W, starts, i)
            # -2 w_i^T G_i Z a column at a time in a scalar (not in place in Jv: a store and
            # a load per term); the same sums (times 2 is exact)
            for j in range(e):
                acc = 0.0
                for kk in range(starts[i], starts[i + 1]):
                    acc -= 2.0 * W[kk] * GZ[sid, kk, j]
                Jv[row, j] = acc
            Jv[row, e] = 2.0 * t
            F[row] = t * t - nn
            v = abs(F[row])
            finite = finite and np.isfinite(v)
            size = max(size, v)
        verdict = _vertex_verdict(finite, size, ftol * scale, step, prev)
        if verdict != 0:
            ok = verdict > 0
            break
        prev = size
        if not lu_factor_block(Jv, nt, piv):
            break
        lu_solve_block(Jv, nt, piv, F)
        for j in range(nt):
            x[j] -= F[j]
    if not ok:
        return False
    for row in range(nt):                      # the multipliers: J^T k = e_t
        for c in range(nt):
            JT[c, row] = Jv[row, c]
        y[row] = 0.0
    y[e] = 1.0
    if not lu_factor_block(JT, nt, piv):
        return False
    lu_solve_block(JT, nt, piv, y)
    t = x[e]
    _null_lam_g(u, x, y, 0, sid, G, starts, Lp, ZX, tidx, nt, e, p, W, g, F)
    for c in range(p):                         # lam (F[p] is not written here)
        if not np.isfinite(F[c]):
            return False
    for row in range(nt):
        if not np.isfinite(y[row]):
            return False
    for c in range(p):
        z[c] = F[c]
    z[p] = t
    for kk in range(d, z.size):
        z[kk] = 0.0
    for row in range(nt):
        z[d + tidx[row]] = y[row]
    for jj in range(nA[sid]):
        acc = 0.0
        for c in range(p):
            acc += Pmu[sid, jj, c] * g[c]
        if not np.isfinite(acc):
            return False
        z[d + m + Aidx[sid, jj]] = acc
    return True


@njit(**_INLINE)
def _newton_null(u, a, z, sid, tight, G, starts, Lp, ZX, pe, GZ, GL, Fz, nA, Aidx, Pmu, steps,
                 rscale, W, w0, x, R, Jr, piv, tidx, gz, g):
    """Newton's method on a set's KKT equations in the null space of its cone rows
    (ActiveSetPath._null: lam = L u + Z eta), in x = (eta, t, k_T):

        2 sum_T k_i Z^T G_i^T w_i = 0,  1 - 2 t sum_T k_i = 0,  t^2 - ||w_i||^2 = 0 (i in T),

    (Z^T V V^T Z added to the eta block where the optimum is not unique), from z, the same
    stopping rule as the full Newton of :func:`attempt_rounds`; then mu_A = pinv(C_A^T) 2
    sum_T k_i G_i^T w_i (the stationarity's part in the range of C_A^T). The result goes to
    z (lam, t, k, mu; 0 off the set), NaN where a Jacobian was singular."""
    nw, p = G.shape
    m = starts.size - 1
    d = p + 1
    e = pe[sid]
    nt = _null_start(u, a, z, sid, tight, Lp, ZX, GL, nw, p, m, e, tidx, w0, g, x)
    n = e + 1 + nt
    for r in range(nt):
        x[e + 1 + r] = z[d + tidx[r]]
    J = Jr                          # its leading n x n block (no view: a reference count)
    prev = np.inf
    singular = False
    for step in range(steps):
        t = x[e]
        _null_torques(w0, GZ, sid, x, e, nw, W)
        for k in range(n):
            for k2 in range(n):
                J[k, k2] = 0.0
        ksum = 0.0
        for j in range(e):
            R[j] = 0.0
        for r in range(nt):
            i = tidx[r]
            kr = x[e + 1 + r]
            ksum += kr
            nn = 0.0
            for j in range(e):
                gz[r, j] = 0.0
            for kk in range(starts[i], starts[i + 1]):
                nn += W[kk] * W[kk]
                for j in range(e):
                    gz[r, j] += W[kk] * GZ[sid, kk, j]
            for j in range(e):
                R[j] += 2.0 * kr * gz[r, j]
                J[j, e + 1 + r] = 2.0 * gz[r, j]
                J[e + 1 + r, j] = -2.0 * gz[r, j]
                for j2 in range(e):
                    acc = 0.0
                    for kk in range(starts[i], starts[i + 1]):
                        acc += GZ[sid, kk, j] * GZ[sid, kk, j2]
                    J[j, j2] += 2.0 * kr * acc
            R[e + 1 + r] = t * t - nn
            J[e, e + 1 + r] = -2.0 * t
            J[e + 1 + r, e] = 2.0 * t
        R[e] = 1.0 - 2.0 * t * ksum
        J[e, e] = -2.0 * ksum
        for j in range(e):
            for j2 in range(e):
                J[j, j2] += Fz[sid, j, j2]
        size = 0.0
        for k in range(n):
            v = abs(R[k])
            if not (v <= size):
                size = v if np.isfinite(v) else np.inf
        if not (size > rscale) or not np.isfinite(size):
            break
        if step >= 2 and not (size < 0.5 * prev):
            break
        prev = size
        if not lu_factor_block(J, n, piv):
            singular = True
            break
        lu_solve_block(J, n, piv, R)
        for k in range(n):
            x[k] -= R[k]
    t = x[e]
    for kk in range(nw):                       # w at the final x
        acc = w0[kk]
        for j in range(e):
            acc += GZ[sid, kk, j] * x[j]
        W[kk] = acc
    _null_lam_g(u, x, x, e + 1, sid, G, starts, Lp, ZX, tidx, nt, e, p, W, g, z)
    z[p] = t
    for k in range(d, z.size):
        z[k] = 0.0
    for r in range(nt):
        z[d + tidx[r]] = x[e + 1 + r]
    for jj in range(nA[sid]):
        acc = 0.0
        for c in range(p):
            acc += Pmu[sid, jj, c] * g[c]
        z[d + m + Aidx[sid, jj]] = acc
    if singular:
        for k in range(z.size):
            z[k] = np.nan


@njit(**_INLINE)
def _null_residual(cu, z, tight, act, C, starts, W, g, s, lrow, res):
    """:func:`_residual` at z right after :func:`_vertex_null` (where it converged) or
    :func:`_newton_null`, from their torques W (nw,) at z's lam (w0 + G Z eta, lam = L u +
    Z eta) and g = 2 sum_T k_i G_i^T w_i (p,) from the same W, instead of a second
    w = a + G lam and G_i^T w_i: the same entries, each evaluated (the stationarity
    g - C^T mu, 1 - 2 t sum k, every robot's slack s_i = t^2 - ||w_i||^2, k_i off T, every
    row's c_u + C lam, mu_j off A), so the certificate checks what it checked; only w is
    rounded differently (G L u + G Z eta against G (L u + Z eta)). The range part of the
    stationarity is not zero by construction (mu_A = pinv(C_A^T) g solves it only where g
    is in the range of C_A^T, i.e. where Z^T g = 0, which J^T k = e_t gives to its solve's
    rounding, as the null space's KKT Newton does to its tolerance): it is evaluated like
    the rest. Returns max |res| (inf if any entry is not finite); s, lrow as
    :func:`_residual`'s, for :func:`_verdict`."""
    p = C.shape[1]
    m, r = starts.size - 1, C.shape[0]
    d = p + 1
    t = z[p]
    for c in range(p):
        res[c] = g[c]
    ksum = 0.0
    for i in range(m):
        ki = z[d + i]
        ksum += ki
        s[i] = t * t - _robot_sq(W, starts, i)
        res[d + i] = s[i] if tight[i] else ki
    for j in range(r):
        acc = cu[j]
        mu = z[d + m + j]
        for c in range(p):
            acc += C[j, c] * z[c]
        if mu != 0.0:
            for c in range(p):
                res[c] -= mu * C[j, c]
        lrow[j] = acc
        res[d + m + j] = acc if act[j] else mu
    res[p] = 1.0 - 2.0 * t * ksum
    return _max_abs(res)


@njit(**_INLINE)
def _cell(zn, phi, nz, nphi):
    """per_robot_active.cell_of of one direction from its u_3 / |u| (zn) and azimuth (phi)."""
    band = min(max(int(np.floor((zn + 1.0) * (0.5 * nz))), 0), nz - 1)
    sector = int(np.floor(phi * (nphi / (2.0 * np.pi))))
    # sector mod nphi: an azimuth in [-pi, pi] is at most one turn off, so a shift does
    # it without the integer division (~15 ns, most of the function's time)
    if sector < 0:
        sector += nphi
    if sector < 0 or sector >= nphi:
        sector %= nphi
    return band * nphi + sector


@njit(**_JIT)
def direction_slots(zn, phi, nz, nphi, cand, grids, shapes, slots):
    """The sources of ActiveSetPath.solve's rounds per direction (u_3 / |u| zn (N,), azimuth
    phi (N,)): slots[n, g] the learned anchor of its cell in grid g (grids[g] (nz_g nphi_g,),
    shapes[g] = (nz_g, nphi_g)), -1 where none or the one of grid g - 1; then slots[n, G:]
    its anchor cell's candidates cand[cell] (the grid nz x nphi)."""
    zn, phi, cand, grids, shapes, slots = borrowed((zn, phi, cand, grids, shapes, slots))
    ng = len(grids)
    for n in range(zn.size):
        prev = -1
        for g in range(ng):
            v = grids[g][_cell(zn[n], phi[n], shapes[g, 0], shapes[g, 1])]
            slots[n, g] = v if v >= 0 and v != prev else -1
            prev = v
        own = _cell(zn[n], phi[n], nz, nphi)
        for k in range(cand.shape[1]):
            slots[n, ng + k] = cand[own, k]


@njit(**_JIT)
def _rounds_scratch(nw, p, m, r):
    """The work arrays of :func:`attempt_rounds` (one set of them per kernel call)."""
    d = p + 1
    q = d + m + r
    return (np.empty(nw), np.empty((m, p)), np.empty(m), np.empty(r), np.empty(q),
            np.empty((q, q)), np.empty(q, np.int64), np.empty(q), np.empty((6, max(p, 1))),
            np.empty(d), np.empty(d), np.empty((d, d)), np.empty((d, d)),
            np.empty(m + r, np.int64), np.empty(d), np.empty(3), np.empty(q, np.int64),
            np.empty((q, q)), np.empty(q), np.empty(nw), np.empty(p), np.empty((m, p)),
            np.empty(q), np.empty(3), np.empty(nw), np.empty(r), np.empty(m, np.bool_),
            np.empty(r, np.bool_))


@njit(**_JIT)
def attempt_rounds(U, a, cu, rows, slots, npool, predict, pool, anchors, tab, face, G, C, GtG,
                   starts, tol, steps, rtol, pair_steps, positive, z, done, code, zfirst, first,
                   need):
    """Attempts at the directions rows[n] (of U (N, 3), a (N, nw), c_u (N, r)), one row n
    at a time: row n tries the sources slots[n, k] (k = 0, 1, ..., -1: none) in order until
    one is certified, the first npool slots from ``pool``, the rest from ``anchors``, each
    source = (directions, z, dz/du, active sets (m + r,) bool (tight robots, then active
    rows), rows of the set table). The set table ``tab`` = (kind, V V^T free (S, p, p), the
    single closed form's robot, Lam (S, p, 3), Nu (S, r, 3), the pair's data pi, pj, pe,
    alpha, Yi, Yj, BBi, BBj, a VERTEX or NULL set's L, Z (in Lp, ZX, pe), nA, Aidx,
    pinv(C_A^T) (Pmu), G Z (GZ (S, nw, p)), G L (GL (S, nw, 3)), Z^T V V^T Z (Fz (S, p, p)),
    the single set's affine form and free directions (Sform, Sfree: :func:`_single_verdict`)
    and whether it is used (sfast, per_robot_active.FAST_SINGLE; else the closed form and
    the full certificate)).
    With ``predict`` an attempt starts from the source's solution s to first order in the
    unit direction, then scaled by |u|,

        z = src_z[s] + src_slope[s] (u / |u| - src_u[s]),  (lam, t) *= |u|,  k /= |u|,

    else from z[n] as given. The optimum of the set (module doc) and its certificate; where
    it is not certified on a set whose optimum is not unique but whose own KKT conditions
    hold (stationary, multipliers >= -tol, t > 0), :func:`_recentre` on its face (``face``
    as there, then the table's flags of built face data) and the certificate again. z[n]
    gets the certified attempt's z (done[n] True; code[n] the bit code of its multipliers
    above ``positive``, -1 where not done), else the last attempt's; zfirst[n] the
    attempt of slot npool where it fails (first[n] True; for the corrections of the own
    cell's anchor). Where a face is needed whose data are not built, the row stops with
    need[n] = its table row (else -1): the caller builds it and runs the row again (the
    same attempts, so the same result).

    Every array is borrowed (conic_kernels.borrowed: meminfo null, no reference counting in the
    loop); the work arrays (:func:`_rounds_scratch`, :func:`_recentre_scratch`) are held by
    ``scr_own`` and ``rscr_own``, which a store after the loop keeps alive to its end. (A
    compiled wrapper that allocated them and called this as a second compiled function was
    the old layout: numba links a callee's code into its caller and optimises it again, which
    cost 33-51 s more of the cold compile.)"""
    nw, p = G.shape
    m, r = starts.size - 1, C.shape[0]
    scr_own, rscr_own = _rounds_scratch(nw, p, m, r), _recentre_scratch(nw, p, m, r)
    scr, rscr = scr_own, rscr_own
    (U, a, cu, rows, slots, pool, anchors, tab, face, G, C, GtG, starts, z, done, code, zfirst,
     first, need, scr, rscr) = borrowed((U, a, cu, rows, slots, pool, anchors, tab, face, G, C,
                                          GtG, starts, z, done, code, zfirst, first, need, scr,
                                          rscr))
    (kind, free, robot, Lam, Nu, pi, pj, pe, alpha, Yi, Yj, BBi, BBj, Lp, ZX, nA, Aidx, Pmu,
     GZ, GL, Fz, Sform, Sfree, sfast) = tab
    fdim, built = face[0], face[12]
    fdata = face[:12]
    d = p + 1
    q = d + m + r
    (W, gw, s, lrow, res, J, piv, zp, work, x, F, Jv, JT, vidx, y, du, uidx, Jbuf, rr, w0, g,
     gzw, zr, u, ar, cur, tight, act) = scr
    pu, pz, pslope, pset, prow = pool
    au, az, aslope, aset, arow = anchors
    for n in range(slots.shape[0]):
        done[n], first[n], need[n], code[n] = False, False, -1, -1
        row = rows[n]
        for c in range(3):
            u[c] = U[row, c]
        for k in range(nw):
            ar[k] = a[row, k]
        for j in range(r):
            cur[j] = cu[row, j]
        for kslot in range(slots.shape[1]):
            so = slots[n, kslot]
            if so < 0:
                continue
            frompool = kslot < npool
            if not predict:
                for k in range(q):
                    zr[k] = z[n, k]
            for i in range(m):
                tight[i] = pset[so, i] if frompool else aset[so, i]
            for j in range(r):
                act[j] = pset[so, m + j] if frompool else aset[so, m + j]
            st = prow[so] if frompool else arow[so]
            kd = kind[st]
            fresh = False
            size = np.inf
            if predict:
                # a single robot's closed form reads the start's lam only along its free
                # directions (none: not at all)
                npred = q if kd != SINGLE else (p if fdim[st] > 0 else 0)
                sc = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
                if frompool:
                    for c2 in range(3):
                        du[c2] = u[c2] / sc - pu[so, c2]
                    for k in range(npred):
                        acc = pz[so, k]
                        for c2 in range(3):
                            acc += pslope[so, k, c2] * du[c2]
                        zr[k] = acc
                else:
                    for c2 in range(3):
                        du[c2] = u[c2] / sc - au[so, c2]
                    for k in range(npred):
                        acc = az[so, k]
                        for c2 in range(3):
                            acc += aslope[so, k, c2] * du[c2]
                        zr[k] = acc
                for k in range(min(d, npred)):
                    zr[k] *= sc
                for k in range(d, min(d + m, npred)):
                    zr[k] /= sc
            amax = 0.0
            for j in range(r):
                amax = max(amax, abs(cur[j]))
            lscale = 1.0 + amax
            sverd = False
            if kd == SINGLE and sfast[st]:
                own, ok = _single_verdict(u, zr, st, robot[st], fdim[st], act, Sform, Sfree, Nu,
                                          starts, tol, lscale, zp, W, lrow, res)
                sverd = True
            elif kd == SINGLE:
                i0 = robot[st]
                if fdim[st] > 0:
                    _closed_lam(Lam, st, u, free, zr, zp)
                    for c in range(p):
                        zr[c] = zp[c]
                else:               # lam = Lam u (no free directions)
                    for c in range(p):
                        zr[c] = Lam[st, c, 0] * u[0] + Lam[st, c, 1] * u[1] + Lam[st, c, 2] * u[2]
                nn = 0.0
                for k in range(starts[i0], starts[i0 + 1]):
                    acc = ar[k]
                    for c in range(p):
                        acc += G[k, c] * zr[c]
                    nn += acc * acc
                t = np.sqrt(nn)
                zr[p] = t
                for k in range(d, q):
                    zr[k] = 0.0
                zr[d + i0] = 0.5 / t
                for j in range(r):
                    acc = 0.0
                    for c2 in range(3):
                        acc += Nu[st, j, c2] * u[c2]
                    zr[d + m + j] = -acc / t
            else:
                vdone = False
                if kd == PAIR:
                    if _pair(u, ar, zr, st, G, starts, free, pi, pj, pe, alpha, Yi, Yj, BBi,
                             BBj, Lp, ZX, nA, Aidx, Pmu, pair_steps, W, zp, work):
                        # the KKT Newton's first residual, from the closed form's torques W
                        # and its g = 2 (k_i G_i^T w_i + k_j G_j^T w_j) (work's row 5): below
                        # its stopping size, no Newton step and no second residual
                        for c in range(p):
                            g[c] = work[5, c]
                        size = _null_residual(cur, zr, tight, act, C, starts, W, g, s, lrow,
                                              res)
                        fresh = True
                        vdone = size <= rtol * tol * (lscale + zr[p] * zr[p])
                nt, na = 0, 0
                for i in range(m):
                    nt += tight[i]
                for j in range(r):
                    na += act[j]
                if kd == VERTEX:
                    if _vertex_null(u, ar, cur, zr, st, tight, G, starts, Lp, ZX, pe, GZ, GL,
                                    nA, Aidx, Pmu, steps, rtol * tol, W, w0, x, F, Jv, JT, piv,
                                    vidx, y, g):
                        # the KKT Newton's first residual, from the vertex solve's torques:
                        # below its stopping size, no Newton step (as there) and no second
                        # residual for the certificate
                        size = _null_residual(cur, zr, tight, act, C, starts, W, g, s, lrow,
                                              res)
                        fresh = True
                        vdone = size <= rtol * tol * (lscale + zr[p] * zr[p])
                elif nt >= 3 and nt + na == d:
                    _vertex(ar, cur, zr, tight, act, G, C, starts, steps,
                            rtol * tol, W, x, F, Jv, JT, piv, vidx, y)
                if kd == NULL:
                    _newton_null(u, ar, zr, st, tight, G, starts, Lp, ZX, pe, GZ, GL, Fz, nA,
                                 Aidx, Pmu, steps, rtol * tol * (lscale + zr[p] * zr[p]), W, w0,
                                 rr, res, Jbuf, piv, vidx, gzw, g)
                    # the certificate's residual from the solve's own torques
                    size = _null_residual(cur, zr, tight, act, C, starts, W, g, s, lrow, res)
                    fresh = True
                elif not vdone:
                    # Newton on the set's own unknowns (lam, t, k_T, mu_A): the multipliers off
                    # the set are 0 (their equations k_i = 0, mu_j = 0 decouple)
                    nu = 0
                    for k in range(d):
                        uidx[nu] = k
                        nu += 1
                    for i in range(m):
                        if tight[i]:
                            uidx[nu] = d + i
                            nu += 1
                        else:
                            zr[d + i] = 0.0
                    for j in range(r):
                        if act[j]:
                            uidx[nu] = d + m + j
                            nu += 1
                        else:
                            zr[d + m + j] = 0.0
                    rscale = rtol * tol * (lscale + zr[p] * zr[p])
                    prev = np.inf
                    for step in range(steps):
                        size = _residual(ar, cur, zr, tight, act, G, C, starts, W,
                                         gw, s, lrow, res)
                        fresh = True
                        if not (size > rscale) or not np.isfinite(size):
                            break
                        if step >= 2 and not (size < 0.5 * prev):
                            break
                        fresh = False
                        prev = size
                        _jacobian(zr, tight, act, C, GtG, free, st, gw, J)
                        for i2 in range(nu):
                            rr[i2] = res[uidx[i2]]
                            for j2 in range(nu):
                                Jbuf[i2, j2] = J[uidx[i2], uidx[j2]]
                        if not lu_factor_block(Jbuf, nu, piv):
                            for k in range(q):
                                zr[k] = np.nan
                            break
                        lu_solve_block(Jbuf, nu, piv, rr)
                        for i2 in range(nu):
                            zr[uidx[i2]] -= rr[i2]
            if sverd:       # a one-robot set's, from its affine form
                pass
            elif fresh:     # the last residual (Newton's, _null_residual's) is zr's: the
                            # certificate's too
                own, ok = _verdict(size, zr, tol, lscale, s, lrow)
            else:
                own, ok = _certify(ar, cur, zr, tight, act, G, C, starts, tol, lscale, W, gw, s,
                                   lrow, res)
            if not ok and own and fdim[st] > 0:
                if not built[st]:
                    need[n] = st
                    break
                ok = _recentre(ar, cur, zr, tight, act, st, fdata, G, C, starts, tol, rscr)
            for k in range(q):
                z[n, k] = zr[k]
            if ok:
                done[n] = True
                cd = 0
                for k in range(m + r):
                    if zr[d + k] > positive:
                        cd |= 1 << k
                code[n] = cd
                break
            if kslot == npool:
                for k in range(q):
                    zfirst[n, k] = zr[k]
                first[n] = True
    # the work arrays' owners live to here (their borrowed copies count no references)
    scr_own[0][0] = 0.0
    rscr_own[0][0] = 0.0


@njit(**_INLINE)
def _single_verdict(u, z, st, i0, f, act, Sform, Sfree, Nu, starts, tol, lscale, v, W, lrow,
                    stat):
    """A one-robot set's closed form (T = (i0,), table row st, f free directions) and its
    certificate, as (own, certified) of :func:`_certify` at the same z (module doc), from
    the set's affine form (per_robot_active.ActiveSetPath._single_form, Sform[st] rows lam,
    w, c_u + C lam, t * stationarity; columns u, then v = V^T lam_0, V = Sfree[st, :, :f],
    lam_0 = z's lam, the start): z = (lam, t = ||w_i0||, k = e_i0 / (2 t), mu = -Nu u / t)
    with w (nw) into W, c_u + C lam (r) into lrow, t * stationarity (p) into stat, v (f)
    into v.

    The entries of the KKT residual (module doc) are then: stationarity
    stat / t; 1 - 2 t k_i0 and t^2 - ||w_i0||^2, zero to rounding by the choice of t and
    k_i0; k_i = 0 and mu_j = 0 off the set, zero by construction; c_j + C_j lam on the
    active rows A. The form only regroups the sums of the full residual (w = a + G lam at
    lam = Lam u + V v, a = A u, c_u = K F0 u), so stationarity and the rows of A are
    checked, not assumed: in exact arithmetic they vanish where the set's equality-
    constrained least-squares problem (ActiveSetPath._single) is consistent (then
    G_i^T G_i Lam + C_A^T Nu_A = -G_i^T A_i and C_A Lam = -K F0_A: both
    rows zero; G_i V and C_A V are zero to the rank cut of ConicPerRobotSolver._free),
    and not where C_A lam + c_A = 0 has no solution. Certified as :func:`_verdict`:
    max |residual| <= tol (lscale + t^2), t > 0, k_i0, mu_A >= -tol, every robot's
    t^2 - ||w_i||^2 >= -tol t^2 and every row's c_u + C lam >= -tol lscale."""
    p = Sfree.shape[1]
    nw, r = W.size, lrow.size
    m = starts.size - 1
    d = p + 1
    for e in range(f):                  # v = V^T lam_0
        acc = 0.0
        for c in range(p):
            acc += Sfree[st, c, e] * z[c]
        v[e] = acc
    u0, u1, u2 = u[0], u[1], u[2]
    for c in range(p):                  # lam
        acc = Sform[st, c, 0] * u0 + Sform[st, c, 1] * u1 + Sform[st, c, 2] * u2
        for e in range(f):
            acc += Sform[st, c, 3 + e] * v[e]
        z[c] = acc
    for k in range(nw):                 # w
        acc = Sform[st, p + k, 0] * u0 + Sform[st, p + k, 1] * u1 + Sform[st, p + k, 2] * u2
        for e in range(f):
            acc += Sform[st, p + k, 3 + e] * v[e]
        W[k] = acc
    o = p + nw
    for j in range(r):                  # c_u + C lam
        acc = Sform[st, o + j, 0] * u0 + Sform[st, o + j, 1] * u1 + Sform[st, o + j, 2] * u2
        for e in range(f):
            acc += Sform[st, o + j, 3 + e] * v[e]
        lrow[j] = acc
    o += r
    for c in range(p):                  # t * stationarity
        acc = Sform[st, o + c, 0] * u0 + Sform[st, o + c, 1] * u1 + Sform[st, o + c, 2] * u2
        for e in range(f):
            acc += Sform[st, o + c, 3 + e] * v[e]
        stat[c] = acc
    nn = _robot_sq(W, starts, i0)
    t = np.sqrt(nn)
    ki = 0.5 / t
    z[p] = t
    for k in range(d, z.size):
        z[k] = 0.0
    z[d + i0] = ki
    own = t > 0 and ki >= -tol
    for j in range(r):
        if act[j]:
            mu = -(Nu[st, j, 0] * u0 + Nu[st, j, 1] * u1 + Nu[st, j, 2] * u2) / t
            z[d + m + j] = mu
            if not (mu >= -tol):
                own = False
    # the residual's largest entry (NaN or inf: not certified)
    big = abs(t * t - nn)
    if not np.isfinite(big):
        big = np.inf
    v0 = abs(1.0 - 2.0 * t * ki)
    if not (v0 <= big):
        big = v0 if np.isfinite(v0) else np.inf
    for c in range(p):
        v0 = abs(stat[c] / t)
        if not (v0 <= big):
            big = v0 if np.isfinite(v0) else np.inf
    for j in range(r):
        if act[j]:
            v0 = abs(lrow[j])
            if not (v0 <= big):
                big = v0 if np.isfinite(v0) else np.inf
    if not (big <= tol * (lscale + t * t)):
        own = False
    good = own
    tt = tol * t * t
    for i in range(m):
        if i != i0:
            if not (t * t - _robot_sq(W, starts, i) >= -tt):
                good = False
    ltol = tol * lscale
    for j in range(r):
        if not (lrow[j] >= -ltol):
            good = False
    return own, good


@njit(**_INLINE)
def _certify(a, cu, z, tight, act, G, C, starts, tol, lscale, W, gw, s, lrow, res):
    """(own, certified) at z (module doc): own the set's own KKT conditions (stationary,
    multipliers >= -tol, t > 0), certified also every constraint off the set."""
    size = _residual(a, cu, z, tight, act, G, C, starts, W, gw, s, lrow, res)
    return _verdict(size, z, tol, lscale, s, lrow)


@njit(**_INLINE)
def _verdict(size, z, tol, lscale, s, lrow):
    """:func:`_certify`'s verdict from the residual's largest entry ``size`` and the slacks
    s (m,), lrow (r,) of :func:`_residual` at z."""
    p = z.size - s.size - lrow.size - 1
    t = z[p]
    own = size <= tol * (lscale + t * t) and t > 0
    for k in range(p + 1, z.size):
        if not (z[k] >= -tol):
            own = False
    good = own
    for i in range(s.size):
        if not (s[i] >= -tol * t * t):
            good = False
    for j in range(lrow.size):
        if not (lrow[j] >= -tol * lscale):
            good = False
    return own, good


@njit(**_JIT)
def _recentre_scratch(nw, p, m, r):
    """The work arrays of :func:`_recentre` (one set of them per kernel call)."""
    q = p + 1 + m + r
    return (np.empty(nw), np.empty((m, p)), np.empty(m), np.empty(r), np.empty(q),
            np.empty(q), np.empty(p), np.empty(max(nw, p)), np.empty(r), np.empty(p),
            np.empty(p + r), np.empty(p), np.empty(p))


@njit(**_JIT)
def _recentre(ar, cur, zr, tight, act, st, face, G, C, starts, tol, rscr):
    """Where a set's optimum is not unique (f = fdim[st] > 0 free directions V = Vp[st,
    :, :f]) and z's lam (zr, at the data ar = a(u), cur = c_u; the set tight, act of table
    row st) violates a constraint off the set: lam moved on the face of optima,
    lam = lam_0 + V v with lam_0 = lam - V V^T lam and v the solution of the QP

        min ||r + H v||^2  s.t.  C_j (lam_0 + V v) + c_j >= 0  (the rows j V moves),

    for objective o = 0 ("closest": r = -V^T lam, H = I) then o = 1 ("torque": r = w_o =
    a_o + G_o lam_0 on the other robots' rows, H = G_o V = HG[st]): of the solutions
    v = K_S (-H^T r, -b_S) of the equality QPs of the row subsets S (sub_k, sub_S and the
    first f rows of their KKT inverses sub_K, sub_start[st, o] ... + sub_count[st, o]),
    the one of least objective that holds every row (to 1e-12 (1 + max|b|)), the scan
    stopping at the first (by size of S) whose multipliers are >= 0 too, the optimum of the
    strictly convex QP. ``face`` = (fdim, Vp, HG, other, nrow, rowidx, CVr, sub_start,
    sub_count, sub_k, sub_S, sub_K); ``rscr``: :func:`_recentre_scratch`. Returns True where
    the moved z is certified (it is then in zr; zr is kept otherwise); as
    ConicPerRobotSolver._recentre."""
    fdim, Vp, HG, other, nrow, rowidx, CVr, sub_start, sub_count, sub_k, sub_S, sub_K = face
    W, gw, s, lrow, res, z2, lam0, r0, b, g, rhs, v, vbest = rscr
    nw, p = G.shape
    r = C.shape[0]
    f, nr = fdim[st], nrow[st]
    amax = 0.0
    for j in range(r):
        amax = max(amax, abs(cur[j]))
    lscale = 1.0 + amax
    for o in range(2):
        # lam_0 = lam - V V^T lam
        for c in range(p):
            lam0[c] = zr[c]
        for e in range(f):
            dot = 0.0
            for c in range(p):
                dot += Vp[st, c, e] * zr[c]
            for c in range(p):
                lam0[c] -= dot * Vp[st, c, e]
        nres = f if o == 0 else nw
        if o == 0:
            for e in range(f):
                acc = 0.0
                for c in range(p):
                    acc -= Vp[st, c, e] * zr[c]
                r0[e] = acc
                g[e] = -acc
        else:
            for k in range(nw):
                acc = 0.0
                if other[st, k]:
                    acc = ar[k]
                    for c in range(p):
                        acc += G[k, c] * lam0[c]
                r0[k] = acc
            for e in range(f):
                acc = 0.0
                for k in range(nw):
                    acc += HG[st, k, e] * r0[k]
                g[e] = -acc
        bmax = 0.0
        for kk in range(nr):
            j = rowidx[st, kk]
            acc = cur[j]
            for c in range(p):
                acc += C[j, c] * lam0[c]
            b[kk] = acc
            bmax = max(bmax, abs(acc))
        btol = 1e-12 * (1.0 + bmax)
        best = np.inf
        for n in range(sub_start[st, o], sub_start[st, o] + sub_count[st, o]):
            k = sub_k[n]
            for e in range(f):
                rhs[e] = g[e]
            for kk in range(k):
                rhs[f + kk] = -b[sub_S[n, kk]]
            for e in range(f):
                acc = 0.0
                for c in range(f + k):
                    acc += sub_K[n, e, c] * rhs[c]
                v[e] = acc
            holds = True
            for kk in range(nr):
                acc = b[kk]
                for e in range(f):
                    acc += CVr[st, kk, e] * v[e]
                if not (acc >= -btol):
                    holds = False
                    break
            if not holds:
                continue
            # S's multipliers -nu (nu the rows f.. of the solution): all >= 0 means
            # v is the QP's optimum (a KKT point of a strictly convex QP)
            rmax = 0.0
            for c in range(f + k):
                rmax = max(rmax, abs(rhs[c]))
            kkt = True
            for kk in range(k):
                acc = 0.0
                for c in range(f + k):
                    acc += sub_K[n, f + kk, c] * rhs[c]
                if not (acc <= 1e-12 * (1.0 + rmax)):
                    kkt = False
                    break
            val = 0.0
            for k2 in range(nres):
                acc = r0[k2]
                if o == 0:
                    acc += v[k2]
                else:
                    for e in range(f):
                        acc += HG[st, k2, e] * v[e]
                val += acc * acc
            if val < best or kkt:
                best = val
                for e in range(f):
                    vbest[e] = v[e]
            if kkt:
                break
        if not np.isfinite(best):
            continue
        for k in range(z2.size):
            z2[k] = zr[k]
        for c in range(p):
            acc = lam0[c]
            for e in range(f):
                acc += Vp[st, c, e] * vbest[e]
            z2[c] = acc
        _, good = _certify(ar, cur, z2, tight, act, G, C, starts, tol, lscale, W,
                           gw, s, lrow, res)
        if good:
            for k in range(z2.size):
                zr[k] = z2[k]
            return True
    return False


@njit(**_JIT)
def lp_vertex_max(M, bases, inv, beta, tol, y, best):
    """max y_last s.t. M y >= beta - tol at each right-hand side beta[n] (per_robot_active.
    lp_vertex_max): the vertices v = M_B^{-1} beta_B of the bases B = bases[b] (inverses
    inv[b]), in order, the first of the largest feasible v_last kept in y[n], best[n]
    (-inf where none is feasible)."""
    n, k = beta.shape
    e = M.shape[1]
    v = np.empty(e)
    for i in range(n):
        best[i] = -np.inf
        for c in range(e):
            y[i, c] = 0.0
        for b in range(bases.shape[0]):
            for c in range(e):
                acc = 0.0
                for c2 in range(e):
                    acc += inv[b, c, c2] * beta[i, bases[b, c2]]
                v[c] = acc
            if not (v[e - 1] > best[i]):
                continue
            ok = True
            for j in range(k):
                acc = 0.0
                for c in range(e):
                    acc += M[j, c] * v[c]
                if not (acc >= beta[i, j] - tol[i]):
                    ok = False
                    break
            if ok:
                best[i] = v[e - 1]
                for c in range(e):
                    y[i, c] = v[c]


@njit(**_JIT)
def robot_norms(a, lg, offs, out):
    """out[n] = max_i ||a[n, s_i] + lg[n, s_i]|| over the robots' torque slices s_i =
    offs[i]:offs[i + 1] of a, lg (N, nw): ConicPerRobotSolver's norm, the same operations
    as sqrt of the column-wise np.maximum of ((a + lg) ** 2) @ ind (each robot's squares
    summed in column order; NaN propagates as np.maximum's)."""
    m = offs.size - 1
    for n in range(a.shape[0]):
        big = 0.0
        for i in range(m):
            acc = 0.0
            for k in range(offs[i], offs[i + 1]):
                w = a[n, k] + lg[n, k]
                acc += w * w
            if i == 0 or acc > big or acc != acc:
                big = acc
        out[n] = np.sqrt(big)
