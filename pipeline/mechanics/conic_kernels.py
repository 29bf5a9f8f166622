"""Compiled (numba) kernels of the cone-program solvers: one small dense program at a time,
in a compiled loop over the programs of a batch.

Every kernel works on one program's vectors: a cone vector y (d,) of K = R_+^l x Q^q1 x ...
is addressed through ``l`` and ``heads`` (the index of each second-order cone's first row)
and ``qs`` (its size). The mathematics is that of conic.py's module docstring (CVXOPT's
``coneqp`` with Nesterov-Todd scaling and Mehrotra's predictor-corrector); this module only
makes it fast where the programs are tiny (a few variables, a few dozen rows), so that the
cost of a program is its arithmetic, not the interpreter's.

It also holds :func:`borrowed`, with which the compiled loops of the exact solvers
(exact/per_robot_kernels.py, exact/per_robot_pair_kernels.py) drop the reference counting
of the arrays they hand to their inlined helpers.

Functions are compiled on first use and cached on disk (numba ``cache=True``); floating
point follows IEEE (``error_model="numpy"``: x / 0 is inf or nan, never an exception).
"""
from __future__ import annotations

import numpy as np
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

_JIT = dict(cache=True, error_model="numpy", nogil=True)
#: small helpers inlined where they are called
_INLINE = dict(_JIT, inline="always")


@intrinsic
def borrowed(typingctx, x):
    """x (an array, or a tuple of arrays and tuples of them) with every array's meminfo
    null: a borrowed reference, which numba's reference counting skips (an inlined helper
    counts each array it is given, two atomic operations, more than the work of a residual
    at these sizes). Only for arrays some caller holds for as long as the result is used
    (the arguments of a compiled function)."""
    def fix(context, builder, ty, val):
        if isinstance(ty, types.Array):
            ary = context.make_array(ty)(context, builder, value=val)
            ary.meminfo = cgutils.get_null_value(ary.meminfo.type)
            return ary._getvalue()
        if isinstance(ty, types.BaseTuple):
            return context.make_tuple(builder, ty, [fix(context, builder, t,
                                                        builder.extract_value(val, i))
                                                    for i, t in enumerate(ty)])
        return val

    def codegen(context, builder, sig, args):
        return fix(context, builder, sig.args[0], args[0])
    return x(x), codegen


@njit(**_JIT)
def jordan(l, heads, qs, u, v, out):
    """out = u o v: u_j v_j on R_+; (u^T v, u0 v1 + v0 u1) on each Q."""
    for j in range(l):
        out[j] = u[j] * v[j]
    for c in range(heads.size):
        h, q = heads[c], qs[c]
        acc = 0.0
        for i in range(q):
            acc += u[h + i] * v[h + i]
        for i in range(1, q):
            out[h + i] = u[h] * v[h + i] + v[h] * u[h + i]
        out[h] = acc


@njit(**_JIT)
def jordan_solve(l, heads, qs, lam, r, out):
    """out = x with lam o x = r (lam interior): r_j / lam_j on R_+; on each Q
    x0 = (lam0 r0 - lam1.r1) / (lam0^2 - ||lam1||^2), x1 = (r1 - x0 lam1) / lam0."""
    for j in range(l):
        out[j] = r[j] / lam[j]
    for c in range(heads.size):
        h, q = heads[c], qs[c]
        lr, ll = 0.0, 0.0
        for i in range(1, q):
            lr += lam[h + i] * r[h + i]
            ll += lam[h + i] * lam[h + i]
        x0 = (lam[h] * r[h] - lr) / (lam[h] * lam[h] - ll)
        for i in range(1, q):
            out[h + i] = (r[h + i] - x0 * lam[h + i]) / lam[h]
        out[h] = x0


@njit(**_JIT)
def max_step(l, heads, qs, x, dx):
    """Largest a with x + a dx in K, for x interior (inf if the whole ray is): the ratio
    test on R_+ and Q^1; on Q the least positive root of (x0 + a dx0)^2 - ||x1 + a dx1||^2,
    a quadratic A a^2 + B a + C with C > 0 (roots qq / A and C / qq, qq = -(B + sign(B)
    sqrt(B^2 - 4 A C)) / 2, the stable pair)."""
    out = np.inf
    for j in range(l):
        if dx[j] < 0:
            out = min(out, -x[j] / dx[j])
    for c in range(heads.size):
        h, q = heads[c], qs[c]
        if q == 1:
            if dx[h] < 0:
                out = min(out, -x[h] / dx[h])
            continue
        A = dx[h] * dx[h]
        B = x[h] * dx[h]
        C = x[h] * x[h]
        for i in range(1, q):
            A -= dx[h + i] * dx[h + i]
            B -= x[h + i] * dx[h + i]
            C -= x[h + i] * x[h + i]
        B *= 2.0
        disc = B * B - 4.0 * A * C
        if disc >= 0:
            sq = np.sqrt(disc)
            qq = -0.5 * (B + (sq if B >= 0 else -sq))
            r1, r2 = qq / A, C / qq
            if r1 > 0:
                out = min(out, r1)
            if r2 > 0:
                out = min(out, r2)
    return out


@njit(**_JIT)
def interior_shift(l, heads, qs, x):
    """x + (1 + t) e in place where t = max(-min_j x_j, ||x1|| - x0 per Q) >= -1e-8 max(1,
    max |x|) (x not interior); else x unchanged."""
    t = -np.inf
    big = 1.0
    for j in range(x.size):
        big = max(big, abs(x[j]))
    for j in range(l):
        t = max(t, -x[j])
    for c in range(heads.size):
        h, q = heads[c], qs[c]
        n1 = 0.0
        for i in range(1, q):
            n1 += x[h + i] * x[h + i]
        t = max(t, np.sqrt(n1) - x[h])
    if t >= -1e-8 * big:
        for j in range(l):
            x[j] += 1.0 + t
        for c in range(heads.size):
            x[heads[c]] += 1.0 + t


@njit(**_JIT)
def nt_scaling(l, heads, qs, s, z, d, beta, v):
    """Nesterov-Todd scaling of interior (s, z): W = diag(d) on R_+ (d = sqrt(s / z)); on
    each Q, W = beta (2 v v^T - J) with beta = (|s|_J / |z|_J)^(1/2), v = (w + e) /
    sqrt(2 (w0 + 1)), w = (s / |s|_J + J z / |z|_J) / (2 gamma), gamma^2 = (1 + s^T z /
    (|s|_J |z|_J)) / 2 (v is stored in the cone's rows of ``v``). Returns False where a
    J-norm is not positive."""
    for j in range(l):
        d[j] = np.sqrt(s[j] / z[j])
    for c in range(heads.size):
        h, q = heads[c], qs[c]
        ss, zz = s[h] * s[h], z[h] * z[h]
        for i in range(1, q):
            ss -= s[h + i] * s[h + i]
            zz -= z[h + i] * z[h + i]
        if not (ss > 0 and zz > 0):
            return False
        sj, zj = np.sqrt(ss), np.sqrt(zz)
        dot = 0.0
        for i in range(q):
            dot += s[h + i] * z[h + i]
        gamma = np.sqrt(0.5 * (1.0 + dot / (sj * zj)))
        v[h] = (s[h] / sj + z[h] / zj) / (2.0 * gamma) + 1.0
        for i in range(1, q):
            v[h + i] = (s[h + i] / sj - z[h + i] / zj) / (2.0 * gamma)
        nv = 1.0 / np.sqrt(2.0 * v[h])
        for i in range(q):
            v[h + i] *= nv
        beta[c] = np.sqrt(sj / zj)
    return True


@njit(**_JIT)
def apply_w(l, heads, qs, d, beta, v, y, out, inverse):
    """out = W y, or W^{-1} y with ``inverse``: on Q, W y = beta (2 (v.y) v - J y) and
    W^{-1} y = (2 ((J v).y) J v - J y) / beta; on R_+ d y resp. y / d."""
    for j in range(l):
        out[j] = y[j] / d[j] if inverse else y[j] * d[j]
    for c in range(heads.size):
        h, q = heads[c], qs[c]
        sg = -1.0 if inverse else 1.0
        dot = v[h] * y[h]
        for i in range(1, q):
            dot += sg * v[h + i] * y[h + i]
        sc = 1.0 / beta[c] if inverse else beta[c]
        out[h] = sc * (2.0 * dot * v[h] - y[h])
        for i in range(1, q):
            out[h + i] = sc * (2.0 * dot * sg * v[h + i] + y[h + i])


@njit(**_INLINE)
def lu_factor_block(A, n, piv):
    """LU with partial pivoting of the leading n x n block of A in place, without a view of
    it (inlined where called: a compiled caller that counts no references keeps counting
    none); False if a pivot is 0 or not finite."""
    for k in range(n):
        p, best = k, abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > best:
                p, best = i, abs(A[i, k])
        if not (best > 0) or not np.isfinite(best):
            return False
        piv[k] = p
        if p != k:
            for j in range(n):
                A[k, j], A[p, j] = A[p, j], A[k, j]
        inv = 1.0 / A[k, k]
        for i in range(k + 1, n):
            f = A[i, k] * inv
            A[i, k] = f
            if f != 0.0:
                for j in range(k + 1, n):
                    A[i, j] -= f * A[k, j]
    return True


@njit(**_INLINE)
def lu_solve_block(A, n, piv, b):
    """b[:n] = A^{-1} b[:n] in place from :func:`lu_factor_block`'s factors of A's leading
    n x n block, without views (inlined where called)."""
    for k in range(n):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(n):
        acc = b[i]
        for j in range(i):
            acc -= A[i, j] * b[j]
        b[i] = acc
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= A[i, j] * b[j]
        b[i] = acc / A[i, i]


@njit(**_JIT)
def lu_factor(A, piv):
    """LU with partial pivoting of the square A in place; False if a pivot is 0 or not finite."""
    return lu_factor_block(A, A.shape[0], piv)


@njit(**_JIT)
def lu_solve(A, piv, b):
    """b = A^{-1} b in place from :func:`lu_factor`'s factors."""
    lu_solve_block(A, A.shape[0], piv, b)


@njit(**_JIT)
def ldl_factor(A, rtol):
    """A = L D L^T of the symmetric A (its lower triangle) in place, without pivoting: L
    unit lower triangular below the diagonal, D on it; the strict upper triangle is
    overwritten (scratch: column j above the diagonal holds L_jk d_k while row j is
    factored). False where a pivot d_j is not finite or |d_j| <= rtol max_i |A_ji| (the
    matrix then needs pivoting: use :func:`lu_factor` on a copy). Cost n^3 / 6, against
    n^3 / 3 and a pivot search for LU.

        d_j = A_jj - sum_k<j L_jk (L_jk d_k),   L_ij = (A_ij - sum_k<j L_ik (L_jk d_k)) / d_j

    (the products L_jk d_k of row j formed once: one multiplication per term fewer than
    L_ik L_jk d_k; the factors agree with that form to rounding)."""
    n = A.shape[0]
    for j in range(n):
        big = 0.0
        for i in range(j, n):
            big = max(big, abs(A[i, j]))
        d = A[j, j]
        for k in range(j):
            a = A[j, k]
            big = max(big, abs(a))
            t = a * A[k, k]
            A[k, j] = t
            d -= a * t
        if not np.isfinite(d) or not (abs(d) > rtol * big):
            return False
        A[j, j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            acc = A[i, j]
            for k in range(j):
                acc -= A[i, k] * A[k, j]
            A[i, j] = acc * inv
    return True


@njit(**_JIT)
def ldl_solve(A, b):
    """b = A^{-1} b in place from :func:`ldl_factor`'s factors."""
    n = A.shape[0]
    for i in range(n):
        acc = b[i]
        for k in range(i):
            acc -= A[i, k] * b[k]
        b[i] = acc
    for i in range(n):
        b[i] /= A[i, i]
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for k in range(i + 1, n):
            acc -= A[k, i] * b[k]
        b[i] = acc


@njit(**_JIT)
def ipm_batch(c, G, Gp, z0, H, l, heads, qs, gap_rtol, feas_tol, max_iter):
    """conic.solve_conic for the N programs min c^T x s.t. G x + s = H[k], s in K, one
    after the other (:func:`ipm_from`, from the start below): x (N, n), s (N, d), z (N, d),
    converged (N,), the most iterations."""
    return ipm_from(c, G, Gp, z0, H, l, heads, qs, gap_rtol, feas_tol, max_iter,
                    np.zeros((0, G.shape[1])), np.zeros((0, H.shape[1])))


@njit(**_JIT)
def ipm_from(c, G, Gp, z0, H, l, heads, qs, gap_rtol, feas_tol, max_iter, X0, Z0):
    """conic.solve_conic for the N programs min c^T x s.t. G x + s = H[k], s in K, one
    after the other: x (N, n), s (N, d), z (N, d), converged (N,), the most iterations.

    Start: x = G^+ h (Gp = G^+), s = h - G x and z = z0 (= -G^+^T c) shifted into K; where
    X0, Z0 have N rows, x = X0[k], s = h - G x and z = Z0[k] shifted into K instead (a warm
    start from a nearby program's solution: 10-11 iterations instead of 14-15 for the first
    exits of nearest random 6-D directions of the bench's spatial system). Each
    step: residuals r_x = G^T z + c, r_z = s + G x - h, gap s^T z; stop when ||r_z|| <=
    feas_tol max(1, ||h||), ||r_x|| <= feas_tol, gap <= gap_rtol max(1, |c^T x|). Else the
    scaling W, lam = W z, the normal matrix G^T W^{-2} G (LU), the predictor (r_c = -lam o
    lam), sigma = (1 - a)^3, the corrector (r_c = -lam o lam - (W^{-1} ds_a) o (W dz_a) +
    sigma mu e), a step 0.99 of the way to the boundary (at most 1). A singular system or
    a non-finite step ends that program unconverged."""
    N, d = H.shape
    n = G.shape[1]
    nu = l + heads.size
    X = np.zeros((N, n))
    S = np.zeros((N, d))
    Z = np.zeros((N, d))
    conv = np.zeros(N, np.bool_)
    e = np.zeros(d)
    e[:l] = 1.0
    for c_ in range(heads.size):
        e[heads[c_]] = 1.0
    dd, beta, v = np.empty(d), np.empty(heads.size), np.empty(d)
    rx, rz, lam, wirz, y, t1, t2 = (np.empty(n), np.empty(d), np.empty(d), np.empty(d),
                                    np.empty(d), np.empty(d), np.empty(d))
    WiG = np.empty((d, n))
    M = np.empty((n, n))
    piv = np.empty(n, np.int64)
    dx, ds, dz, dss, dzs, ll, rc, col = (np.empty(n), np.empty(d), np.empty(d), np.empty(d),
                                         np.empty(d), np.empty(d), np.empty(d), np.empty(d))
    rhs = np.empty(n)
    most = 0
    for k in range(N):
        h = H[k]
        x, s, z = X[k], S[k], Z[k]
        warm = X0.shape[0] == N
        for i in range(n):
            acc = 0.0
            if warm:
                acc = X0[k, i]
            else:
                for j in range(d):
                    acc += Gp[i, j] * h[j]
            x[i] = acc
        for j in range(d):
            acc = h[j]
            for i in range(n):
                acc -= G[j, i] * x[i]
            s[j] = acc
            z[j] = Z0[k, j] if warm else z0[j]
        interior_shift(l, heads, qs, s)
        interior_shift(l, heads, qs, z)
        hn = 0.0
        for j in range(d):
            hn += h[j] * h[j]
        hn = max(1.0, np.sqrt(hn))
        for it in range(max_iter + 1):
            most = max(most, it)
            nrx, nrz, gap, cx = 0.0, 0.0, 0.0, 0.0
            for i in range(n):
                acc = c[i]
                for j in range(d):
                    acc += G[j, i] * z[j]
                rx[i] = acc
                nrx += acc * acc
                cx += c[i] * x[i]
            for j in range(d):
                acc = s[j] - h[j]
                for i in range(n):
                    acc += G[j, i] * x[i]
                rz[j] = acc
                nrz += acc * acc
                gap += s[j] * z[j]
            if (np.sqrt(nrz) <= feas_tol * hn and np.sqrt(nrx) <= feas_tol
                    and gap <= gap_rtol * max(1.0, abs(cx))):
                conv[k] = True
                break
            if it == max_iter:
                break
            if not nt_scaling(l, heads, qs, s, z, dd, beta, v):
                break
            apply_w(l, heads, qs, dd, beta, v, z, lam, False)
            for i in range(n):                          # W^{-1} G, column by column
                for j in range(d):
                    col[j] = G[j, i]
                apply_w(l, heads, qs, dd, beta, v, col, t1, True)
                for j in range(d):
                    WiG[j, i] = t1[j]
            for a_ in range(n):
                for b_ in range(a_, n):
                    acc = 0.0
                    for j in range(d):
                        acc += WiG[j, a_] * WiG[j, b_]
                    M[a_, b_] = acc
                    M[b_, a_] = acc
            if not lu_factor(M, piv):
                break
            apply_w(l, heads, qs, dd, beta, v, rz, wirz, True)
            jordan(l, heads, qs, lam, lam, ll)
            ok = True
            a = 0.0
            for corr in range(2):
                if corr == 0:                           # predictor: lam <> (-lam o lam) = -lam
                    for j in range(d):
                        t2[j] = -lam[j]
                else:
                    jordan(l, heads, qs, dss, dzs, t1)
                    sigma = (1.0 - a) ** 3
                    for j in range(d):
                        rc[j] = -ll[j] - t1[j] + e[j] * sigma * gap / nu
                    jordan_solve(l, heads, qs, lam, rc, t2)
                for j in range(d):                      # y = W^{-1} r_z + lam <> r_c
                    y[j] = wirz[j] + t2[j]
                apply_w(l, heads, qs, dd, beta, v, y, t1, True)
                for i in range(n):
                    acc = -rx[i]
                    for j in range(d):
                        acc -= G[j, i] * t1[j]
                    rhs[i] = acc
                lu_solve(M, piv, rhs)
                for i in range(n):
                    dx[i] = rhs[i]
                for j in range(d):                      # W^{-1} G dx = (W^{-1} G) dx
                    acc = y[j]
                    for i in range(n):
                        acc += WiG[j, i] * dx[i]
                    dzs[j] = acc
                    dss[j] = t2[j] - acc
                apply_w(l, heads, qs, dd, beta, v, dss, ds, False)
                apply_w(l, heads, qs, dd, beta, v, dzs, dz, True)
                a = min(max_step(l, heads, qs, s, ds), max_step(l, heads, qs, z, dz))
                a = min(1.0, a) if corr == 0 else min(1.0, 0.99 * a)
            if not np.isfinite(a):
                ok = False
            for i in range(n):
                if not np.isfinite(dx[i]):
                    ok = False
            for j in range(d):
                if not (np.isfinite(ds[j]) and np.isfinite(dz[j])):
                    ok = False
            if not ok:
                break
            for i in range(n):
                x[i] += a * dx[i]
            for j in range(d):
                s[j] += a * ds[j]
                z[j] += a * dz[j]
    return X, S, Z, conv, most


INTERIOR, BOUNDARY, APEX = 0, 1, 2
#: pattern_newton_one's steps after a cone switch, from the point reached (bench system,
#: 4000 random 6-D directions, interior points wrench / force: 4 -> 430 / 353, 6 -> 340 /
#: 179, 8 -> 309 / 160, 10 -> 303 / 152; the continuation's time fell with them)
SWITCH_STEPS = 10


@njit(**_JIT)
def cone_states_one(l, heads, s, z, ratio, out):
    """The cone-state pattern of a solved program: out[j] for linear row j < l APEX
    (active: s_j = 0) where s_j <= ratio z_j, else INTERIOR (a weakly active row, s_j and
    z_j both small, is left out: its multiplier is 0 and Newton's equations stay regular
    where the active rows are more than the unknowns); out[l + j] for second-order cone j
    INTERIOR where z0 <= ratio s0, APEX where s0 <= ratio z0, else BOUNDARY."""
    for j in range(l):
        out[j] = APEX if s[j] <= ratio * z[j] else INTERIOR
    for j in range(heads.size):
        s0, z0 = s[heads[j]], z[heads[j]]
        out[l + j] = INTERIOR if z0 <= ratio * s0 else (APEX if s0 <= ratio * z0 else BOUNDARY)


@njit(**_JIT)
def certify_one(c, G, h, x, z, l, heads, qs, tol):
    """Whether (x, z) solves min c^T x s.t. G x + s = h, s in K to the relative tolerance
    tol (programs.certify for one program)."""
    d, n = G.shape
    hn, zn = 0.0, 0.0
    for j in range(d):
        hn += h[j] * h[j]
        zn += z[j] * z[j]
    hs, zs = tol * max(1.0, np.sqrt(hn)), tol * max(1.0, np.sqrt(zn))
    for i in range(n):
        if not np.isfinite(x[i]):
            return False
    for j in range(d):
        if not np.isfinite(z[j]):
            return False
    hz = 0.0
    for j in range(d):
        hz += h[j] * z[j]
    for j in range(l):
        acc = h[j]
        for i in range(n):
            acc -= G[j, i] * x[i]
        if acc < -hs or z[j] < -zs:
            return False
    for c_ in range(heads.size):
        h0, q = heads[c_], qs[c_]
        ns, nz, s0 = 0.0, 0.0, 0.0
        for r in range(q):
            acc = h[h0 + r]
            for i in range(n):
                acc -= G[h0 + r, i] * x[i]
            if r == 0:
                s0 = acc
            else:
                ns += acc * acc
                nz += z[h0 + r] * z[h0 + r]
        if s0 - np.sqrt(ns) < -hs or z[h0] - np.sqrt(nz) < -zs:
            return False
    r2, obj = 0.0, 0.0
    for i in range(n):
        acc = c[i]
        for j in range(d):
            acc += G[j, i] * z[j]
        r2 += acc * acc
        obj += c[i] * x[i]
    if np.sqrt(r2) > zs:
        return False
    return abs(obj + hz) <= tol * max(1.0, abs(obj))


@njit(**_JIT)
def newton_work(G, l, qs):
    """Work arrays for :func:`pattern_newton_one` of programs with constraint matrix G, l
    linear rows and second-order cones of dimensions qs, any pattern: (floats, pivots)."""
    d, n = G.shape
    kmax = n + l + qs.size + int(qs.sum())
    return np.empty(2 * kmax * kmax + 2 * kmax + 2 * d + n), np.empty(kmax, np.int64)


@njit(**_JIT)
def _newton_pack(n, l, heads, qs, states, x, z, w):
    """:func:`pattern_newton_one`'s unknowns w of the pattern ``states`` (l + len(qs)) from
    (x, z): x, then the BOUNDARY cones' mu = z0, then the APEX cones' z, then the active
    rows' z (interior cones and inactive rows have none: their z is 0). Returns their count."""
    nq = heads.size
    for i in range(n):
        w[i] = x[i]
    r = n
    for j in range(nq):
        if states[l + j] == BOUNDARY:
            w[r] = z[heads[j]]
            r += 1
    for j in range(nq):
        if states[l + j] == APEX:
            for i in range(qs[j]):
                w[r] = z[heads[j] + i]
                r += 1
    for j in range(l):
        if states[j] == APEX:
            w[r] = z[j]
            r += 1
    return r


@njit(**_JIT)
def _newton_unpack(n, l, heads, qs, states, w, s, uh, tiny, xo, zo):
    """(xo, zo) from :func:`pattern_newton_one`'s unknowns w of the pattern ``states`` at
    the slack s = h - G x: z_j = mu_j (1, -u_j) on BOUNDARY cones (u_j = s_j1 / ||s_j1||, or
    the cone's direction in uh where ||s_j1|| <= tiny and uh has one), the unknowns' z on
    APEX cones and active rows, 0 elsewhere."""
    nq = heads.size
    for i in range(n):
        xo[i] = w[i]
    for j in range(zo.size):
        zo[j] = 0.0
    rb = n
    for j in range(nq):
        if states[l + j] == BOUNDARY:
            rb += 1
    r, rb = rb, n
    for j in range(nq):
        h0, q = heads[j], qs[j]
        if states[l + j] == BOUNDARY:
            nsq = 0.0
            for i in range(1, q):
                nsq += s[h0 + i] * s[h0 + i]
            ns = np.sqrt(nsq)
            mu = w[rb]
            rb += 1
            zo[h0] = mu
            hint = ns <= tiny and uh[h0] > 0
            for i in range(1, q):
                zo[h0 + i] = -mu * (uh[h0 + i] if hint else s[h0 + i] / ns)
        elif states[l + j] == APEX:
            for i in range(q):
                zo[h0 + i] = w[r + i]
            r += q
    for j in range(l):
        if states[j] == APEX:
            zo[j] = w[r]
            r += 1


@njit(**_JIT)
def _newton_leave(l, heads, qs, states, s, z, uh, tol):
    """At a converged point (s, z) of :func:`pattern_newton_one` (z as :func:`_newton_unpack`
    gives it), the first second-order cone whose state the point contradicts, changed in
    place: an APEX cone whose z left the cone (z0 < ||z1|| - tol max(1, |z|)) becomes
    BOUNDARY, its direction u = -z1 / ||z1|| kept in uh (s is at its apex, where s1 gives
    none) and mu = (z0 + ||z1||) / 2 in z0 (the nearest point of that ray), or INTERIOR where
    z0 <= -||z1||; a BOUNDARY cone with mu = z0 < -tol becomes INTERIOR; an INTERIOR cone
    whose s left the cone (s0 < ||s1|| - tol max(1, |s|)) becomes BOUNDARY. Returns the
    cone's index, -1 where none changed."""
    nq = heads.size
    for j in range(nq):
        h0, q = heads[j], qs[j]
        st = states[l + j]
        if st == APEX:
            n1, n0 = 0.0, z[h0] * z[h0]
            for i in range(1, q):
                n1 += z[h0 + i] * z[h0 + i]
            n1 = np.sqrt(n1)
            if z[h0] < n1 - tol * max(1.0, np.sqrt(n0 + n1 * n1)):
                if z[h0] <= -n1:
                    states[l + j] = INTERIOR
                else:
                    states[l + j] = BOUNDARY
                    uh[h0] = 1.0
                    for i in range(1, q):
                        uh[h0 + i] = -z[h0 + i] / n1
                    z[h0] = 0.5 * (z[h0] + n1)
                return j
        elif st == BOUNDARY:
            if z[h0] < -tol:
                states[l + j] = INTERIOR
                return j
        else:
            n1, n0 = 0.0, s[h0] * s[h0]
            for i in range(1, q):
                n1 += s[h0 + i] * s[h0 + i]
            n1 = np.sqrt(n1)
            if s[h0] < n1 - tol * max(1.0, np.sqrt(n0 + n1 * n1)):
                states[l + j] = BOUNDARY
                return j
    return -1


@njit(**_JIT)
def _newton_views(fwork, k, d, n):
    """The pattern Newton's work arrays in fwork for k unknowns (d slacks, n primal
    variables): (w (k,), J (k, k), res (k,), s (d,), gu (n,), Jf (k, k))."""
    a = k + k * k
    return (fwork[:k], fwork[k:a].reshape((k, k)), fwork[a:a + k], fwork[a + k:a + k + d],
            fwork[a + k + d:a + k + d + n],
            fwork[a + k + d + n:a + k + d + n + k * k].reshape((k, k)))


@njit(**_JIT)
def pattern_newton_one(c, G, GG, h, x, z, l, heads, qs, states, steps, atol, step_rtol, stall,
                       switches, xo, zo, so, fwork, piv):
    """Newton's method for one program min c^T x s.t. G x + s = h, s in K (l linear rows,
    then second-order cones) on the optimality equations of a cone-state pattern (l +
    len(qs): each linear row's, then each cone's), starting with ``states``, from (x, z):

        c + sum_boundary mu_j (G_j0 - G_j1^T u_j) + sum_apex G_j^T z_j = 0,
        s_j0 = ||s_j1|| (boundary, u_j = s_j1 / ||s_j1||),  s_j = 0 (apex, active rows),

    with z = 0 on interior cones and inactive rows, z_j = mu_j (1, -u_j) on boundary
    cones; unknowns x, mu, the apex cones' and active rows' z. At most
    ``steps`` steps; it stops early where the residual's largest entry is <= atol, or
    after a full step whose largest entry is <= step_rtol max(1, |w|_inf) (w the unknowns:
    Newton converges quadratically, so the error left is of the order of that step
    squared), or where it stalls: the residual's largest entry r_i >= stall r_(i-1) and
    r_(i-1) >= stall r_(i-2) (two steps in a row that gained less than a factor 1 /
    stall: the damping holds it at a boundary cone's apex, or the pattern's equations have
    no solution near; the result then almost never passes a certificate, and the caller
    decides by the certificate either way). The step is damped so that no boundary cone's
    s0 turns negative (0.9 of the way to its apex at most).

    Cone switches (at most ``switches`` per run, each followed by up to SWITCH_STEPS more
    steps from the point reached, on the equations of the changed pattern): where the run
    stalls or runs out of steps and its last step was damped at a boundary cone's apex, that
    cone becomes APEX (z_j = mu_j (1, -u_j) at the current point); where it converged (atol
    or the small step) to a point that contradicts its pattern, the cone that
    :func:`_newton_leave` finds changes (an apex cone whose z left the cone to boundary, with
    the direction of z1 for u while s_j is still at the apex; a boundary cone with mu < 0 to
    interior; an interior cone left by s to boundary). A friction force that turns through
    zero so passes boundary, apex, boundary; the pattern written to ``so`` is the last one.

    The equations' Jacobian is symmetric (the cone
    rows signed so; only its lower triangle is assembled, all the factorisation reads),
    solved by :func:`ldl_factor` where its pivots allow, else (pivoting
    needed, or singular) made quasi-definite by +-1e-10 max|J| on the diagonal. Writes the
    result to (xo, zo); False where a system is singular or not finite. fwork, piv:
    :func:`newton_work`'s arrays (reused between calls)."""
    d, n = G.shape
    nq = heads.size
    for j in range(l + nq):
        so[j] = states[j]
    lst = so[:l]
    states = so[l:]
    uh = fwork[fwork.size - d:]     # boundary cones' directions u at their apex (uh[h0] = 1: set)
    for j in range(nq):
        uh[heads[j]] = 0.0
    hn = 0.0
    for j in range(d):
        hn += h[j] * h[j]
    tiny = 1e-9 * max(1.0, np.sqrt(hn))
    k = _newton_pack(n, l, heads, qs, so, x, z, fwork)
    w, J, res, s, gu, Jf = _newton_views(fwork, k, d, n)
    nsw = 0
    jd = -1                         # the boundary cone that damped the last step, -1 none
    limit = steps
    small = False
    reg = False
    b1, b2 = np.inf, np.inf         # the residual's largest entry one and two steps before
    it = -1
    while it < limit:
        it += 1
        for j in range(d):
            acc = h[j]
            for i in range(n):
                acc -= G[j, i] * w[i]
            s[j] = acc
        big = 0.0
        if not small:               # (after a small full step: converged, no residual needed)
            for i in range(k):          # (the lower triangle: all the LDL^T reads)
                for j in range(i + 1):
                    J[i, j] = 0.0
            for i in range(n):
                res[i] = c[i]
            rb = n
            for j in range(nq):
                if states[j] == BOUNDARY:
                    rb += 1
            r, rb = rb, n               # the apex cones' z after the boundary cones' mu
            for j in range(nq):
                h0, q = heads[j], qs[j]
                st = states[j]
                if st == BOUNDARY:
                    nsq = 0.0
                    for i in range(1, q):
                        nsq += s[h0 + i] * s[h0 + i]
                    ns = np.sqrt(nsq)
                    mu = w[rb]
                    if ns <= tiny and uh[h0] > 0:
                        # at the apex with a direction from a switch: the supporting plane
                        # s0 = u.s1 (no curvature term) for this step
                        for a in range(n):
                            acc = 0.0
                            for i in range(1, q):
                                acc += G[h0 + i, a] * uh[h0 + i]
                            gu[a] = acc
                        f = 0.0
                    else:
                        # (one reciprocal; gu is finite where s is, and a non-finite s
                        # ends the run at the residual's check below)
                        inv = 1.0 / ns if ns > 0 else 0.0
                        for a in range(n):
                            acc = 0.0
                            for i in range(1, q):
                                acc += G[h0 + i, a] * s[h0 + i]
                            gu[a] = acc * inv
                        f = mu / ns
                    for a in range(n):
                        va = G[h0, a] - gu[a]
                        res[a] += mu * va
                        J[rb, a] = va
                        if f != 0.0:
                            ga = gu[a]
                            for b in range(a + 1):
                                J[a, b] += f * (GG[j, a, b] - ga * gu[b])
                    res[rb] = ns - s[h0]
                    rb += 1
                elif st == APEX:
                    for i in range(q):
                        zr = w[r + i]
                        for a in range(n):
                            res[a] += G[h0 + i, a] * zr
                            J[r + i, a] = G[h0 + i, a]
                        res[r + i] = -s[h0 + i]
                    r += q
            for j in range(l):
                if lst[j] == APEX:
                    zr = w[r]
                    for a in range(n):
                        res[a] += G[j, a] * zr
                        J[r, a] = G[j, a]
                    res[r] = -s[j]
                    r += 1
            for i in range(k):
                if not np.isfinite(res[i]):
                    return False
                big = max(big, abs(res[i]))
        conv = small or big <= atol
        stop = conv or it == limit or (big >= stall * b1 and b1 >= stall * b2)
        if stop and nsw < switches:
            jc = -1
            if conv:
                _newton_unpack(n, l, heads, qs, so, w, s, uh, tiny, xo, zo)
                jc = _newton_leave(l, heads, qs, so, s, zo, uh, 1e-7)
            elif jd >= 0 and k - n + qs[jd] - 1 <= n:
                # (the apex's q equations in place of the boundary's one: at most n active
                # equations, else the new pattern's point is degenerate and J singular)
                _newton_unpack(n, l, heads, qs, so, w, s, uh, tiny, xo, zo)
                states[jd] = APEX
                jc = jd
            if jc >= 0:             # the changed pattern's equations from this point
                nsw += 1
                k = _newton_pack(n, l, heads, qs, so, xo, zo, fwork)
                w, J, res, s, gu, Jf = _newton_views(fwork, k, d, n)
                b1, b2 = np.inf, np.inf
                reg, small, jd = False, False, -1
                limit = it + SWITCH_STEPS
                continue
        if stop:
            break
        b1, b2 = big, b1
        for i in range(k):
            res[i] = -res[i]
            for j in range(i + 1):
                Jf[i, j] = J[i, j]
        if not reg and ldl_factor(Jf, 1e-12):
            ldl_solve(Jf, res)
        else:
            # LDL^T needs pivoting (a zero diagonal: rows of a linear program) or J is
            # singular (an LP's optimal face that is not a vertex; a pyramid's facets,
            # dependent at its apex): the same equations with J made quasi-definite, +delta
            # on the x-block's diagonal and -delta on the constraint rows' (an inexact
            # Newton step; always factorisable without pivoting), for the rest of the run
            reg = True
            big = 1.0
            for i in range(k):
                for j in range(i + 1):
                    big = max(big, abs(J[i, j]))
            for i in range(n):
                J[i, i] += 1e-10 * big
            for i in range(n, k):
                if J[i, i] == 0.0:
                    J[i, i] = -1e-10 * big
            if not ldl_factor(J, 0.0):
                return False
            ldl_solve(J, res)
        alpha = 1.0                 # keep each boundary cone's s0 positive
        jd = -1
        for j in range(nq):
            if states[j] == BOUNDARY:
                ds0 = 0.0
                for i in range(n):
                    ds0 -= G[heads[j], i] * res[i]
                if ds0 < 0:
                    aj = -0.9 * s[heads[j]] / ds0
                    if aj < alpha:
                        jd, alpha = j, aj
        if not (np.isfinite(alpha) and alpha > 0):
            alpha, jd = 1.0, -1
        wmax, dmax = 1.0, 0.0
        for i in range(k):
            w[i] += alpha * res[i]
            wmax = max(wmax, abs(w[i]))
            dmax = max(dmax, abs(res[i]))
        small = alpha == 1.0 and dmax <= step_rtol * wmax
    _newton_unpack(n, l, heads, qs, so, w, s, uh, tiny, xo, zo)
    return True


@njit(**_JIT)
def ipm_into(c, G, Gp, z0, h, l, heads, qs, gap_rtol, feas_tol, max_iter, x, s, z, warm):
    """One program of :func:`ipm_batch`, solved into x, s, z; whether it converged. With
    ``warm``, from x and z as given (:func:`ipm_from`'s warm start)."""
    X0, Z0 = (x.reshape(1, x.size), z.reshape(1, z.size)) if warm else (
        np.zeros((0, x.size)), np.zeros((0, z.size)))
    X, S, Z, conv, _ = ipm_from(c, G, Gp, z0, h.reshape(1, h.size), l, heads, qs,
                                gap_rtol, feas_tol, max_iter, X0, Z0)
    x[:] = X[0]
    s[:] = S[0]
    z[:] = Z[0]
    return conv[0]


@njit(**_JIT)
def repair_pattern(G, h, x, z, l, heads, qs, st):
    """One active-set change of the pattern st from a Newton result (x, z) that failed its
    certificate, in place: a BOUNDARY cone whose multiplier mu = z0 < 0 becomes INTERIOR,
    an INTERIOR cone whose slack s = h - G x left it (s0 < ||s1||) becomes BOUNDARY, an
    APEX cone whose z left the cone becomes BOUNDARY; an active linear row (APEX) whose z_j
    < 0 becomes INTERIOR, an inactive one whose s_j < 0 APEX. ``st``: l + len(qs) states
    (the rows', then the cones'). Returns whether anything changed."""
    d, n = G.shape
    changed = False
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(z))):
        return False
    for j in range(l):
        if st[j] == APEX:
            if z[j] < 0:
                st[j] = INTERIOR
                changed = True
        else:
            acc = h[j]
            for a in range(n):
                acc -= G[j, a] * x[a]
            if acc < 0:
                st[j] = APEX
                changed = True
    for j in range(heads.size):
        h0, q = heads[j], qs[j]
        if st[l + j] == BOUNDARY:
            if z[h0] < 0:
                st[l + j] = INTERIOR
                changed = True
        elif st[l + j] == INTERIOR:
            s0, n1 = 0.0, 0.0
            for i in range(q):
                acc = h[h0 + i]
                for a in range(n):
                    acc -= G[h0 + i, a] * x[a]
                if i == 0:
                    s0 = acc
                else:
                    n1 += acc * acc
            if s0 < np.sqrt(n1):
                st[l + j] = BOUNDARY
                changed = True
        else:
            n1 = 0.0
            for i in range(1, q):
                n1 += z[h0 + i] * z[h0 + i]
            if z[h0] < np.sqrt(n1):
                st[l + j] = BOUNDARY
                changed = True
    return changed


@njit(**_INLINE)
def _start_scale(h, PH, p, unit):
    """The factor of source p's solution per unit direction as a start for the program of
    h (:func:`continuation`): the programs are homogeneous of degree 1 in h, so the source's
    solution scaled by a = h.h_p / h_p.h_p (h_p = PH[p], the source's h per unit direction)
    solves the program of a h_p, the multiple of h_p nearest h; ``unit`` (the old factor)
    where PH is empty or a <= 0."""
    if PH.shape[0] == 0:
        return unit
    num, den = 0.0, 0.0
    for j in range(h.size):
        num += h[j] * PH[p, j]
        den += PH[p, j] * PH[p, j]
    if den > 0 and num > 0:
        return num / den
    return unit


@njit(**_JIT)
def continuation(c, G, GG, Gp, z0, H, unit, order, cand, parent, PX, PZ, PS, PH, psolved, n_warm,
                 l, heads, qs, gap_rtol, feas_tol, max_iter, steps, atol, step_rtol, stall,
                 cert_tol, state_ratio, min_t, attempts, repairs, switches, cross_iter=0,
                 cross_ratio=1e-2, cross_steps=6, polish=False):
    """The first exits H (N, d) in the order ``order``. Direction k tries parent[k] (the
    pool index of the direction whose edge took it in :func:`nearest_order`: its nearest
    solved neighbour then; -1 none), then the candidates cand[k] (pool indices, nearest
    first: an earlier call's source below n_warm, else n_warm + a direction of this call,
    usable once solved earlier in the order): from each solved one whose cone-state pattern
    it has not tried yet (at most ``attempts``),
    Newton on that pattern from the candidate's solution (times :func:`_start_scale`),
    accepted where the certificate
    holds and x0 >= min_t (each run may switch up to ``switches`` cones' states:
    :func:`pattern_newton_one`); then up to ``repairs`` changes of the last run's final
    pattern read off its result (:func:`repair_pattern`), Newton from the same start each;
    else the interior point, from the first tried candidate's solution where there is one
    (:func:`ipm_from`'s warm start): with ``cross_iter`` > 0 a crossover first, that many
    interior-point steps, then Newton (at most ``cross_steps`` steps) on the cone states of
    the point reached (:func:`cone_states_one` at ``cross_ratio``), accepted on the same
    certificate, and where it is not, the interior point on from that point (at most
    max_iter steps in all). With ``polish``, where the interior point stops unconverged
    (mostly a cone's J-norm of s or z rounded to 0 near a degenerate optimum, the residuals
    ~1e-8 short of its tolerances), Newton (at most ``steps`` steps) on the cone states of
    its last point (:func:`cone_states_one` at ``state_ratio``), accepted on the same
    certificate. The pool PX (per unit direction:
    x / unit), PZ, PS (states), PH (h / unit; empty: the starts scaled by unit), psolved is
    filled in for this call's directions. Returns
    X (N, n), Z (N, d), how (N,): 0 unsolved, 1 Newton, 2 interior point, 4 crossover,
    5 polish, runs (N,): the Newton runs each direction took."""
    N, d = H.shape
    n = G.shape[1]
    nq = l + heads.size             # states per program: the linear rows', then the cones'
    X = np.zeros((N, n))
    Z = np.zeros((N, d))
    how = np.zeros(N, np.int64)
    runs = np.zeros(N, np.int64)
    xs, s, zs = np.empty(n), np.empty(d), np.empty(d)
    st = np.empty(nq, np.int64)
    tried = np.empty((attempts, nq), np.int64)
    fwork, piv = newton_work(G, l, qs)
    last, near = 0, 0
    n_runs, n_ok = 0, 0
    for kk in range(N):
        k = order[kk]
        h = H[k]
        done = False
        nt = 0
        # where Newton rarely succeeds (after 64 runs, under a quarter certified: many
        # distinct patterns), one try per direction before the interior point
        frugal = n_runs >= 64 and 4 * n_ok < n_runs
        n_att, n_rep = (1, 0) if frugal else (attempts, repairs)
        for ci in range(cand.shape[1] + 1):
            if nt >= n_att:
                break
            p = parent[k] if ci == 0 else cand[k, ci - 1]
            if p < 0 or not psolved[p]:
                continue
            seen = False
            for t in range(nt):
                same = True
                for j in range(nq):
                    if tried[t, j] != PS[p, j]:
                        same = False
                        break
                if same:
                    seen = True
                    break
            if seen:
                continue
            for j in range(nq):
                tried[nt, j] = PS[p, j]
            last = p
            if nt == 0:
                near = p
            nt += 1
            sc = _start_scale(h, PH, p, unit[k])
            for i in range(n):
                xs[i] = PX[p, i] * sc
            runs[k] += 1
            n_runs += 1
            if pattern_newton_one(c, G, GG, h, xs, PZ[p], l, heads, qs, PS[p], steps, atol,
                                  step_rtol, stall, switches, X[k], Z[k], st, fwork, piv):
                if X[k, 0] >= min_t and certify_one(c, G, h, X[k], Z[k], l, heads, qs,
                                                    cert_tol):
                    n_ok += 1
                    done = True
                    how[k] = 1
                    break
        if not done and nt > 0:        # active-set repairs from the last try's result
            p = last
            sc = _start_scale(h, PH, p, unit[k])
            for _rep in range(n_rep):
                if not repair_pattern(G, H[k], X[k], Z[k], l, heads, qs, st):
                    break
                for i in range(n):
                    xs[i] = PX[p, i] * sc
                runs[k] += 1
                n_runs += 1
                if pattern_newton_one(c, G, GG, h, xs, PZ[p], l, heads, qs, st, steps, atol,
                                      step_rtol, stall, switches, X[k], Z[k], st, fwork, piv):
                    if X[k, 0] >= min_t and certify_one(c, G, h, X[k], Z[k], l, heads, qs,
                                                        cert_tol):
                        n_ok += 1
                        done = True
                        how[k] = 3
                        break
        if not done:
            if nt > 0:             # warm start from the nearest solved candidate's solution
                sc = _start_scale(h, PH, near, unit[k])
                for i in range(n):
                    X[k, i] = PX[near, i] * sc
                for j in range(d):
                    Z[k, j] = PZ[near, j]
            warm = nt > 0
            rest = max_iter
            if cross_iter > 0:
                # a few interior-point steps, then Newton on the pattern read off them
                if ipm_into(c, G, Gp, z0, h, l, heads, qs, gap_rtol, feas_tol, cross_iter,
                            X[k], s, Z[k], warm):
                    done = True
                    how[k] = 2
                    cone_states_one(l, heads, s, Z[k], state_ratio, st)
                else:
                    warm = True
                    rest = max_iter - cross_iter
                    for i in range(n):
                        xs[i] = X[k, i]
                    for j in range(d):
                        zs[j] = Z[k, j]
                    cone_states_one(l, heads, s, zs, cross_ratio, st)
                    runs[k] += 1
                    if pattern_newton_one(c, G, GG, h, xs, zs, l, heads, qs, st, cross_steps,
                                          atol, step_rtol, stall, switches, X[k], Z[k], st,
                                          fwork, piv):
                        if X[k, 0] >= min_t and certify_one(c, G, h, X[k], Z[k], l, heads,
                                                            qs, cert_tol):
                            done = True
                            how[k] = 4
                    if not done:    # the interior point on from where it stopped
                        for i in range(n):
                            X[k, i] = xs[i]
                        for j in range(d):
                            Z[k, j] = zs[j]
            if not done and ipm_into(c, G, Gp, z0, h, l, heads, qs, gap_rtol, feas_tol, rest,
                                     X[k], s, Z[k], warm):
                done = True
                how[k] = 2
                cone_states_one(l, heads, s, Z[k], state_ratio, st)
            if not done and polish:
                # Newton on the cone states of the interior point's last point
                cone_states_one(l, heads, s, Z[k], state_ratio, st)
                for i in range(n):
                    xs[i] = X[k, i]
                for j in range(d):
                    zs[j] = Z[k, j]
                runs[k] += 1
                if pattern_newton_one(c, G, GG, h, xs, zs, l, heads, qs, st, steps, atol,
                                      step_rtol, stall, switches, X[k], Z[k], st, fwork, piv):
                    if X[k, 0] >= min_t and certify_one(c, G, h, X[k], Z[k], l, heads, qs,
                                                        cert_tol):
                        done = True
                        how[k] = 5
        q_ = n_warm + k
        psolved[q_] = done
        if PH.shape[0]:
            for j in range(d):
                PH[q_, j] = h[j] / unit[k]
        if done:
            if how[k] == 3:
                how[k] = 1
            for i in range(n):
                PX[q_, i] = X[k, i] / unit[k]
            for j in range(d):
                PZ[q_, j] = Z[k, j]
            for j in range(nq):
                PS[q_, j] = st[j]
    return X, Z, how, runs


@njit(**_JIT)
def _iheap_lower(heap, pos, key, size, v):
    """Insert v into the indexed binary min-heap heap[:size] (pos[v]: its place, -1 out;
    ordered by key[v]), or move it up after key[v] was lowered; the new size."""
    i = pos[v]
    if i < 0:
        i = size
        size += 1
    kv = key[v]
    while i > 0:
        up = (i - 1) // 2
        if key[heap[up]] <= kv:
            break
        heap[i] = heap[up]
        pos[heap[i]] = i
        i = up
    heap[i] = v
    pos[v] = i
    return size


@njit(**_JIT)
def _iheap_pop(heap, pos, key, size):
    """Remove the least key's entry heap[0] of the indexed min-heap heap[:size] (size > 0);
    the new size."""
    pos[heap[0]] = -1
    size -= 1
    if size == 0:
        return 0
    v = heap[size]
    kv = key[v]
    i = 0
    while True:
        ch = 2 * i + 1
        if ch >= size:
            break
        if ch + 1 < size and key[heap[ch + 1]] < key[heap[ch]]:
            ch += 1
        if key[heap[ch]] >= kv:
            break
        heap[i] = heap[ch]
        pos[heap[i]] = i
        i = ch
    heap[i] = v
    pos[v] = i
    return size


@njit(**_JIT)
def nearest_order(cand, dist, n_warm):
    """An order of the N directions of a call in which each (but the first of each tree)
    has a neighbour solved before it, and is taken where it is nearest to one: Prim's
    order on the graph whose edges join each direction to its candidates cand (N, K)
    (pool indices, the n_warm earlier sources first; -1 none) at their distances dist
    (N, K), both ways. Next is always the direction of least distance to a direction
    taken before or to an earlier source (its key: the least distance of its edges to
    those); where none is left, the unvisited direction of least index starts a new tree.
    (Against a breadth-first order on the bench's 4000 random 6-D directions, K 8: the
    distance of each direction to its nearest solved neighbour 0.297 -> 0.279 on average,
    its 90th percentile 0.391 -> 0.343; the nearest possible, the nearest neighbour, 0.255.)
    Returns (order (N,), roots: how many directions started a tree, parent (N,): the pool
    index n_warm + v of the direction v whose edge took each, -1 for those taken at an
    earlier source and the trees' first; a parent comes before its direction in the order,
    and it need not be among that direction's candidates: a direction having it as one)."""
    N, K = cand.shape
    # reverse edges: for each direction u of this call, the directions having u as candidate
    cnt = np.zeros(N + 1, np.int64)
    for v in range(N):
        for j in range(K):
            u = cand[v, j] - n_warm
            if u >= 0:
                cnt[u + 1] += 1
    for u in range(N):
        cnt[u + 1] += cnt[u]
    rev = np.empty(cnt[N], np.int64)
    rdist = np.empty(cnt[N])
    fill = cnt[:N].copy()
    for v in range(N):
        for j in range(K):
            u = cand[v, j] - n_warm
            if u >= 0:
                rev[fill[u]] = v
                rdist[fill[u]] = dist[v, j]
                fill[u] += 1
    # Prim's order with an indexed heap (each direction in it at most once, its key
    # lowered where a shorter edge reaches it: at most N entries, against N + 2 N K pushes
    # of a heap that keeps the stale ones)
    key = np.full(N, np.inf)
    parent = np.full(N, -1, np.int64)
    heap = np.empty(N, np.int64)
    pos = np.full(N, -1, np.int64)
    size = 0
    for v in range(N):
        best = np.inf
        for j in range(K):
            if 0 <= cand[v, j] < n_warm and dist[v, j] < best:
                best = dist[v, j]
        if best < np.inf:
            key[v] = best
            size = _iheap_lower(heap, pos, key, size, v)
    seen = np.zeros(N, np.bool_)
    order = np.empty(N, np.int64)
    tail, roots, nxt = 0, 0, 0
    while tail < N:
        if size == 0:
            while seen[nxt]:
                nxt += 1
            key[nxt] = 0.0
            size = _iheap_lower(heap, pos, key, size, nxt)
            roots += 1
        v = heap[0]
        size = _iheap_pop(heap, pos, key, size)
        seen[v] = True
        order[tail] = v
        tail += 1
        for j in range(K + cnt[v + 1] - cnt[v]):
            if j < K:
                u, w = cand[v, j] - n_warm, dist[v, j]
            else:
                u, w = rev[cnt[v] + j - K], rdist[cnt[v] + j - K]
            if u >= 0 and not seen[u] and w < key[u]:
                key[u] = w
                parent[u] = n_warm + v
                size = _iheap_lower(heap, pos, key, size, u)
    return order, roots, parent


@njit(**_JIT)
def knn_drop_own(dist, rows, first):
    """The rows first + i (i < n) of a pool queried in a k-d tree of all its rows, dist and
    rows (n, m) nearest first: each without its own entry (first + i), or without its last
    where the search missed it; (dist, rows) (n, m - 1)."""
    n, m = rows.shape
    od = np.empty((n, m - 1))
    orow = np.empty((n, m - 1), np.int64)
    for i in range(n):
        drop = m - 1
        for j in range(m):
            if rows[i, j] == first + i:
                drop = j
                break
        c = 0
        for j in range(m):
            if j != drop:
                od[i, c] = dist[i, j]
                orow[i, c] = rows[i, j]
                c += 1
    return od, orow


@njit(**_JIT)
def knn_merge_tail(Q, T, own, k, dA, rA, base):
    """For each row q_i of Q (n, 6) (unit vectors): its k nearest, nearest first, among the
    k-d tree's candidates dA[i], rA[i] (nearest first; inf where none) and the rows T (t, 6)
    of the pool after the tree (pool rows base + j; T's row own[i] is q_i itself, skipped),
    those at the chord length sqrt(max(2 - 2 q_i.t_j, 0)); of equal distances the tree's
    and then the lower row come first. Returns (dist (n, k), rows (n, k)), inf and -1
    where there are fewer."""
    n, t, ka = Q.shape[0], T.shape[0], dA.shape[1]
    dim = Q.shape[1]
    dist = np.full((n, k), np.inf)
    rows = np.full((n, k), -1, np.int64)
    for i in range(n):
        di, ri = dist[i], rows[i]
        for j in range(ka + t):
            if j < ka:
                v, r = dA[i, j], rA[i, j]
            else:
                jt = j - ka
                if jt == own[i]:
                    continue
                dot = 0.0
                for a in range(dim):
                    dot += Q[i, a] * T[jt, a]
                v, r = np.sqrt(max(2.0 - 2.0 * dot, 0.0)), base + jt
            if not v < di[k - 1]:
                continue
            m = k - 1
            while m > 0 and di[m - 1] > v:
                di[m] = di[m - 1]
                ri[m] = ri[m - 1]
                m -= 1
            di[m] = v
            ri[m] = r
    return dist, rows


@njit(**_JIT)
def certify_batch(c, G, H, X, Z, l, heads, qs, tol):
    """:func:`certify_one` for the N programs of rows H, X, Z: (N,) bool."""
    out = np.zeros(H.shape[0], np.bool_)
    for k in range(H.shape[0]):
        out[k] = certify_one(c, G, H[k], X[k], Z[k], l, heads, qs, tol)
    return out
