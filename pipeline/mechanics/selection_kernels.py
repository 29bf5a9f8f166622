"""Compiled (numba) kernel of the selection of a policy's force map (selection.py): one
map at a time, each over a block of directions in a compiled loop.

A policy's stages are packed into flat arrays (:class:`selection.PackedPolicy`): map c's
admissibility rows rows[row_start[c]:row_start[c + 1]] (unit rows, the identically zero
ones dropped: they always hold), its torque-norm data and its squeeze row; stage s holds
the maps stage_lo[s]:stage_hi[s], its rule and its scope. At a direction u (|u| = the
Euclidean norm of (ax, ay, alpha)) the kernel computes, exactly as docs/method.md 5 says:

- admissibility of map c: a . u + tol >= 0 for every row a (tol = ADMISSIBLE_TOL |u|);
- the squared torque norm of an admissible map: u^T Q_c u (``l2``, Q_c as the coefficients
  of selection.monomials), max_i u^T Q_ci u over the robots (``l2_per_robot``), or
  max_v (L_cv . u)^2 (``linf``);
- rule ``best``: the admissible map of least norm (the first of equals); rule
  ``least_squeeze``: among the admissible maps whose squeeze n . (phi u) is within
  SQUEEZE_RTOL (|least| + m0 |u|) of the least, the one of least norm (the first of
  equals);
- a stage decides the directions in its scope (``all``, or the direction's own scope: 0
  ``zero``, 1 ``in_cone``, 2 ``outside``), a later stage over an earlier one, a stage
  without maps never; without an admissible map the index is -1 and the norm inf.

Functions are compiled on first use and cached on disk (numba ``cache=True``).
"""
from __future__ import annotations

import numpy as np
from numba import njit

_JIT = dict(cache=True, error_model="numpy", nogil=True)

#: torque-norm kinds of the packed policy
L2, L2_PER_ROBOT, LINF = 0, 1, 2
#: stage rules
BEST, LEAST_SQUEEZE = 0, 1
#: stage scopes (the last one: every direction)
ZERO, IN_CONE, OUTSIDE, ALL = 0, 1, 2, 3


@njit(**_JIT)
def _norms(kind, Q, L, c, x, y, a, mono, out):
    """The squared torque norm of map c at the directions (x, y, a) (n,) each (mono (6, n)
    their monomials) into out (n,) (module doc)."""
    n = x.shape[0]
    if kind == LINF:
        out[:] = 0.0
        for v in range(L.shape[1]):
            l0, l1, l2 = L[c, v, 0], L[c, v, 1], L[c, v, 2]
            for i in range(n):
                t = abs(l0 * x[i] + l1 * y[i] + l2 * a[i])
                if t > out[i]:
                    out[i] = t
        for i in range(n):
            out[i] = out[i] * out[i]
        return
    out[:] = -np.inf
    for r in range(Q.shape[1]):
        q0, q1, q2, q3, q4, q5 = Q[c, r, 0], Q[c, r, 1], Q[c, r, 2], Q[c, r, 3], Q[c, r, 4], Q[c, r, 5]
        for i in range(n):
            t = (q0 * mono[0, i] + q1 * mono[1, i] + q2 * mono[2, i] + q3 * mono[3, i]
                 + q4 * mono[4, i] + q5 * mono[5, i])
            if t > out[i]:
                out[i] = t


@njit(**_JIT)
def _least_rows(rows, row_start, c, x, y, a, low):
    """low (n,) = min over map c's admissibility rows of a . u (inf without rows)."""
    low[:] = np.inf
    for j in range(row_start[c], row_start[c + 1]):
        r0, r1, r2 = rows[j, 0], rows[j, 1], rows[j, 2]
        for i in range(x.shape[0]):
            v = r0 * x[i] + r1 * y[i] + r2 * a[i]
            if v < low[i]:
                low[i] = v


@njit(**_JIT)
def select_maps(UT, scope, stage_lo, stage_hi, stage_rule, stage_scope, rows, row_start, kind, Q,
                L, SQ, m0, adm_tol, squeeze_rtol, index, norm2):
    """The policy's map per direction (module doc): UT (3, N) the directions, scope (N,)
    each direction's own scope code; writes index (N,) (-1: none admissible) and norm2
    (N,) (inf: none). Loops run over the directions innermost (one map's rows at a time),
    a stage over the directions in its scope only."""
    N = UT.shape[1]
    index[:] = -1
    norm2[:] = np.inf
    for s in range(stage_lo.shape[0]):
        lo, hi = stage_lo[s], stage_hi[s]
        if hi <= lo:
            continue
        whole = stage_scope[s] == ALL
        cols = np.flatnonzero(scope == stage_scope[s]) if not whole else np.empty(0, np.int64)
        n = N if whole else cols.shape[0]
        if n == 0:
            continue
        if whole:
            x, y, a = UT[0], UT[1], UT[2]
        else:
            x, y, a = UT[0][cols], UT[1][cols], UT[2][cols]
        mono = np.empty((6, n))
        tol = np.empty(n)
        unorm = np.empty(n)
        for i in range(n):
            mono[0, i] = x[i] * x[i]
            mono[1, i] = y[i] * y[i]
            mono[2, i] = a[i] * a[i]
            mono[3, i] = 2.0 * (x[i] * y[i])
            mono[4, i] = 2.0 * (x[i] * a[i])
            mono[5, i] = 2.0 * (y[i] * a[i])
            unorm[i] = np.sqrt(mono[0, i] + mono[1, i] + mono[2, i])
            tol[i] = adm_tol * unorm[i]
        best = np.full(n, np.inf)
        k = np.full(n, -1, dtype=np.int64)
        low = np.empty(n)
        nm = np.empty(n)
        if stage_rule[s] == BEST:
            for c in range(lo, hi):
                _least_rows(rows, row_start, c, x, y, a, low)
                _norms(kind, Q, L, c, x, y, a, mono, nm)
                for i in range(n):
                    if low[i] + tol[i] >= 0.0 and nm[i] < best[i]:
                        best[i] = nm[i]
                        k[i] = c
        else:
            ok = np.empty((hi - lo, n), dtype=np.bool_)
            sq = np.empty((hi - lo, n))
            smin = np.full(n, np.inf)
            for c in range(lo, hi):
                _least_rows(rows, row_start, c, x, y, a, low)
                s0, s1, s2 = SQ[c, 0], SQ[c, 1], SQ[c, 2]
                for i in range(n):
                    ok[c - lo, i] = low[i] + tol[i] >= 0.0
                    sq[c - lo, i] = s0 * x[i] + s1 * y[i] + s2 * a[i]
                    if ok[c - lo, i] and sq[c - lo, i] < smin[i]:
                        smin[i] = sq[c - lo, i]
            bound = smin + squeeze_rtol * (np.abs(smin) + m0 * unorm)
            for c in range(lo, hi):
                _norms(kind, Q, L, c, x, y, a, mono, nm)
                for i in range(n):
                    if ok[c - lo, i] and sq[c - lo, i] <= bound[i] and nm[i] < best[i]:
                        best[i] = nm[i]
                        k[i] = c
        if whole:
            index[:] = k
            norm2[:] = best
        else:
            for i in range(n):
                index[cols[i]] = k[i]
                norm2[cols[i]] = best[i]
