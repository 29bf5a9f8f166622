"""The cone programs of a spatial case, batched over directions (docs/method.md, spatial systems).

Notation of spatial/system.py. The balance is parametrised once (mechanics/system.py::
parametrise, frictionless contacts' opposite rows as equalities): F = Fd u + Ft + N lam with
Fd = E^+ b (3m, 6), Ft = E^+ b0, N = null(E) (3m, p), and R u + r0 = 0 the condition for a
distribution to exist. Then the weighted torques are w = A u + a0 + G lam + Hb z with
A = T + S Fd, a0 = w0 + S Ft, G = S N, Hb = blockdiag(H_i).

Every constraint of every program is one stacked affine expression in the cone
K = R_+^l x Q^q1 x ...,

    e = hd * head + Pd u + P1 * one + Py y  in K,        y = (lam, z),

with the rows, linear first:
- each linear cone row k of F (pyramids, mu = 0):  k (Fd u + Ft one + N lam);
- linf: head -+ w_j (2 nw rows; z is a variable only under linf);
- each circular cone: (mu n.f_i, t1.f_i, t2.f_i) in Q^3, f_i = rows of (Fd u + Ft one + N lam);
- l2: (head, Q^T P w) in Q^(1+rank) where P = blockdiag(P_i) removes the best null-space
  motion (z eliminated) and Q (nw, rank) is an orthonormal basis of range(P [A | a0 | G]),
  so ||Q^T P w|| = ||P w||; l2_per_robot: one such cone per robot with its own P_i, Q_i.

Three programs are built from it, all min c^T x s.t. G x + s = h, s in K (conic.solve_conic):
- the first exit along d (homogenised: t = 1/s, x = (t, y / s); head = one = t):
  min t s.t. (hd + P1) t + Py y' + Pd d in K   ->  G = -[hd + P1 | Py], h = Pd d,
  r(d) = 1 / t* (t* = 0: unbounded; infeasible: r = 0). Only d changes from one direction
  to the next, and only in h: the programs of all directions share c, G and K.
- the torque norm at a point u (head = t, one = 1): min t s.t. hd t + Py y + (Pd u + P1) in K,
  G = -[hd | Py], h = Pd u + P1 (hold_torque is u = 0; min_squeeze's second stage).
- min_squeeze's first stage at u: min n.F s.t. the cone rows of F only, over lam.
The programs are jointly homogeneous in (d, x), so each direction is scaled to make t*
about 1 (by the norm of its torque rows at lam = 0; a second solve where t* came out below
1e-2): the interior point's gap tolerance is then relative.
The first exit has an active-set path (SpatialPrograms._active_set, compiled in
conic_kernels.continuation; any cones: circular and pyramid, l2, l2_per_robot, linf): the
directions of a call are taken one after the other in Prim's order on their k-NN graph
(in the torque rows' metric, :func:`source_metric`; next the direction nearest to one solved before; sources of earlier calls of the same
programs count as solved: the volume's nested levels and the section's refinements start
from the levels before); each takes the cone states (interior / boundary / apex; a linear
row's active or not) and the solution of that nearest solved direction (times h.h_p /
h_p.h_p: conic_kernels._start_scale), then of its
nearest solved neighbours in turn, Newton's method on that pattern's optimality
equations, then a few active-set repairs read off a failed result, and a result counts
only where a primal-dual certificate holds (s in K, z in K, G^T z + c = 0, gap c^T x +
h^T z ~ 0, all to CERT_TOL); the others, and directions with no solved neighbour, take
a crossover (a few interior-point steps, Newton on the cone states read off that point,
the same certificate) and the interior point on from there where it fails. A
direction's radius is the optimum to CERT_TOL whatever its start, so its digits beyond
about the ninth may differ with the history (up to 4e-9 relative measured on a pyramid
cone under linf). The Newton step is damped so that no boundary cone's s0
turns negative (a step through a cone's apex diverged for ~20 % of the directions whose
nearest solved direction had a near-apex friction cone). Within a Newton run the pattern
may change (at most APEX_SWITCHES times, conic_kernels.pattern_newton_one): a boundary cone
whose damped steps stall at its apex becomes apex (where the active equations stay at most
the unknowns), and a converged point that contradicts its pattern changes the cone it
points to (an apex cone whose z left the cone becomes boundary, with the direction of z1,
so that a friction force turning through zero passes boundary, apex, boundary; a boundary
cone with a negative multiplier becomes interior, an interior cone left by s boundary):
on the bench's 4000 random 6-D directions the interior points went from 393 to 152
(optimal_force) and from 376 to 303 (optimal_wrench). Prim's order in place of a
breadth-first one (with the direction that took it tried first) brought the
optimal_wrench's to 237 (optimal_force 149), and the crossover (CROSS_ITER) certifies
nearly all of them: 9 (wrench) and 19 (force) interior points left with 4 candidates.
The interior point (conic.solve_conic, compiled: one program after the other) takes every
program of :func:`solve_programs`; those it does not solve go to Clarabel one by one
(the first exit as max s s.t. hd + P1 + s Pd d + Py y in K, s >= 0, which holds s = 0
whenever the object can be held, so only a true infeasibility is reported as such).
min_squeeze's first exit with bias (spatial/case.py) solves its two programs at points that
move along each ray only: :meth:`SpatialPrograms.squeeze_norm` with ``warm`` starts each
from the same ray's last solution (:meth:`SpatialPrograms._warm_solve`: the active-set
kernel with the ray's own solution as the one candidate, and a polish, Newton on the cone
states of the interior point's last point where it stops short: the second stage's optimum
is degenerate and the interior point stops there with a cone's s or z rounded onto the
boundary, ~1e-8 short of its tolerances), Clarabel only after that.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from pipeline.mechanics import conic
from pipeline.mechanics import conic_kernels as kern
from pipeline.mechanics.deadline import check_deadline
from pipeline.mechanics.spatial.system import SpatialSystem
from pipeline.mechanics.system import parametrise

#: interior-point tolerances (gap relative to max(1, t*), residuals) and block size
GAP_RTOL, FEAS_TOL, BLOCK, MAX_ITER = 1e-10, 1e-9, 2000, 80
#: t* at or below this (after scaling to t* ~ 1 is impossible): the ray is unbounded
UNBOUNDED_T = 1e-9
#: relative size of R u + r0 that counts as a violated range condition
RANGE_TOL = 1e-9
#: Clarabel tolerances of the fallback, tried in turn until one reports Solved
CLARABEL_TOLS = (1e-10, 1e-8)


@dataclass(frozen=True)
class Rows:
    """The stacked constraint expression e = hd head + Pd u + P1 one + Py y in cones."""

    hd: np.ndarray       # (d,)
    Pd: np.ndarray       # (d, 6)
    P1: np.ndarray       # (d,)
    Py: np.ndarray       # (d, ny)
    cones: conic.Cones
    force_rows: np.ndarray   # bool (d,): the rows of the F cones (min_squeeze stage 1)


class SpatialPrograms:
    """The cone programs of one spatial system under one balance and torque norm."""

    def __init__(self, system: SpatialSystem, balance: str):
        self.system = system
        norm = system.spec.torque_norm
        par = parametrise(system, balance, equalities=True)
        self.par = par
        self.Fd, self.Ft, self.N = par.F0, par.f0, par.N
        self.p = par.N.shape[1]
        S = system.S
        self.A = system.T + S @ self.Fd
        self.a0 = system.w0 + S @ self.Ft
        self.G = S @ self.N
        Hb = np.zeros((system.nw, sum(H.shape[1] for H in system.H)))
        col = 0
        for H, sl in zip(system.H, system.slices):
            Hb[sl, col:col + H.shape[1]] = H
            col += H.shape[1]
        self.nz = Hb.shape[1] if norm == "linf" else 0
        ny = self.p + self.nz
        blocks_l, blocks_q, q = [], [], []

        def block(hd, Pd, P1, Py, force):
            return (np.asarray(hd, float), Pd, P1, Py, np.full(len(hd), force))

        def fblock(K):     # rows K of F
            Py = np.zeros((K.shape[0], ny))
            Py[:, :self.p] = K @ self.N
            return block(np.zeros(K.shape[0]), K @ self.Fd, K @ self.Ft, Py, True)

        if par.K.shape[0]:
            blocks_l.append(fblock(par.K))
        if norm == "linf":
            Pyw = np.hstack([self.G, Hb])
            for sg in (-1.0, 1.0):
                blocks_l.append(block(np.ones(system.nw), sg * self.A, sg * self.a0, sg * Pyw, False))
        for C in system.soc_rows:
            blocks_q.append(fblock(C))
            q.append(3)
        if norm in ("l2", "l2_per_robot"):
            groups = [slice(0, system.nw)] if norm == "l2" else system.slices
            Pfull = np.zeros((system.nw, system.nw))
            for P, sl in zip(system.P, system.slices):
                Pfull[sl, sl] = P
            for sl in groups:
                M = Pfull[sl] @ np.hstack([self.A, self.a0[:, None], self.G])
                Qb = _range_basis(M)
                body = Qb.T @ M
                k = body.shape[0]
                hd = np.zeros(k + 1)
                hd[0] = 1.0
                Py = np.zeros((k + 1, ny))
                Py[1:, :self.p] = body[:, 7:]
                blocks_q.append(block(hd, np.vstack([np.zeros(6), body[:, :6]]),
                                      np.concatenate([[0.0], body[:, 6]]), Py, False))
                q.append(k + 1)
        blocks = blocks_l + blocks_q
        cat = lambda i: np.concatenate([b[i] for b in blocks])
        vcat = lambda i: np.vstack([b[i] for b in blocks])
        self.rows = Rows(hd=cat(0), Pd=vcat(1), P1=cat(2), Py=vcat(3),
                         cones=conic.Cones(l=sum(len(b[0]) for b in blocks_l), q=tuple(q)),
                         force_rows=cat(4).astype(bool))
        rw = self.rows
        self.exit_G = -np.hstack([(rw.hd + rw.P1)[:, None], rw.Py])
        self.at_G = -np.hstack([rw.hd[:, None], rw.Py])
        self.c = np.zeros(1 + ny)
        self.c[0] = 1.0
        E, b = system.balance_matrix(balance)
        self.stats: dict = {}      # counts of the last exit_t (see _active_set)
        self.warm: SourcePool | None = None   # the first exit's sources (_active_set)
        self._cones: tuple | None = None          # (G, _cone_data(G)) of the last _active_set
        self._tied: tuple | None = None     # (g, G) of min_squeeze's second stage
        self._least: tuple | None = None    # (G, cones) of min_squeeze's first stage
        self._warm_data: dict = {}          # _cone_data of the programs of _warm_solve
        self.stats_warm: dict = {}          # counts of _warm_solve, per program
        self.range_scale = max(1.0, float(np.abs(b).max()), float(np.abs(system.balance_offset(balance)).max()))
        #: the metric of the sources' neighbour search (_active_set): ||W d|| ~ ||T_w d||
        self.metric = source_metric(rw.Pd[~rw.force_rows])

    # ----- range condition ----------------------------------------------------------------
    def range_ok(self, U: np.ndarray, *, offset: float) -> np.ndarray:
        """(N,) whether R u + offset r0 = 0 (a distribution can balance u at all)."""
        R, r0 = self.par.R, self.par.r0
        if R.shape[0] == 0:
            return np.ones(U.shape[0], bool)
        res = U @ R.T + offset * r0
        return np.linalg.norm(res, axis=1) <= RANGE_TOL * self.range_scale * np.maximum(
            1.0, np.linalg.norm(U, axis=1))

    # ----- solvers --------------------------------------------------------------------------
    def _ipm(self, c, G, h) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:func:`solve_programs` in the cone of the rows."""
        return solve_programs(c, G, h, self.rows.cones)

    def _active_set(self, c, G, h, D, unit) -> tuple[np.ndarray, np.ndarray]:
        """(x (N, n), solved (N,)) of the N programs min c^T x s.t. G x + s = h_k, s in K
        (l linear rows, then second-order cones) for directions D (N, 6); ``unit`` (N,): the
        factor of each
        program's scaling (h_k = Pd D_k unit_k / |D_k|), by which the programs are
        homogeneous (x of the program of a unit direction is x_k / unit_k).

        Sources are solved directions with their cone states and primal-dual solutions:
        those of this program's earlier calls (``self.warm``, a :class:`SourcePool`; the
        volume's nested levels and the section's refinements are such calls) and the
        directions of this call solved before. Each direction's candidates are its
        NEIGHBOURS nearest sources and directions (:meth:`SourcePool.candidates`: chord
        length of W d / ||W d||, W = ``self.metric``, :func:`source_metric`); the directions are taken in an order in which each has a neighbour
        solved before it, each where it is nearest to one (conic_kernels.nearest_order:
        Prim's order on that graph, both ways). A direction tries the patterns of up to
        ATTEMPTS of the direction that took it and its solved candidates (nearest first,
        each pattern once): Newton's method on that pattern's optimality
        equations from the candidate's solution scaled by h_k.h_p / h_p.h_p (h_p its h per
        unit direction; conic_kernels._start_scale)
        (conic_kernels.pattern_newton_one, which may switch up to APEX_SWITCHES cones'
        states within the run), then up to REPAIRS active-set changes of the
        last run's pattern read off the failed result (a boundary cone with a
        negative multiplier leaves, a violated interior cone enters: conic_kernels.
        repair_pattern), each accepted where the primal-dual certificate
        holds (:func:`certify`, CERT_TOL) and t >= 1e-2 (else the rescaled solve of exit_t
        follows); otherwise, and where no candidate is solved yet, the crossover
        (CROSS_ITER interior-point steps, Newton on the cone states there) and the interior
        point on where it fails (conic_kernels.continuation, compiled, one direction after
        the other). ``self.stats``: n, seeds (directions that started a tree: no solved
        candidate), certified (by Newton), ipm_rest (solved by the interior point
        otherwise), crossover (certified by the crossover's Newton), patterns (distinct
        cone-state patterns among the certified), warm (earlier sources available), newton_runs."""
        n = h.shape[0]
        cones = self.rows.cones
        nq = cones.l + len(cones.q)            # states: each linear row's, each cone's
        Dn = D @ self.metric.T
        Dn /= np.linalg.norm(Dn, axis=1, keepdims=True)
        if self.warm is None:
            self.warm = SourcePool(G.shape[1], G.shape[0], nq)
        pool = self.warm
        n_warm = pool.append(Dn)
        dist, nb = pool.candidates(n_warm, NEIGHBOURS)
        nb = np.where((nb >= 0) & (nb < n_warm) & ~pool.solved[np.maximum(nb, 0)], -1, nb)
        order, roots, parent = kern.nearest_order(nb, np.ascontiguousarray(dist), n_warm)
        if self._cones is None or self._cones[0] is not G:
            self._cones = (G, _cone_data(G, cones))
        cd = self._cones[1]
        check_deadline()
        x, _, how, runs = kern.continuation(
            c, G, cd["GG"], cd["Gp"], -(cd["Gp"].T @ c), np.ascontiguousarray(h),
            np.ascontiguousarray(unit, dtype=float), order, nb, parent, pool.X, pool.Z, pool.S,
            pool.H, pool.solved, n_warm,
            cones.l, cd["heads"], cd["qs"], GAP_RTOL, FEAS_TOL, MAX_ITER, NEWTON_STEPS,
            NEWTON_ATOL, NEWTON_STEP_RTOL, NEWTON_STALL, CERT_TOL, STATE_RATIO, 1e-2, ATTEMPTS,
            REPAIRS, APEX_SWITCHES, CROSS_ITER, CROSS_RATIO, CROSS_STEPS, False)
        ok = how > 0
        mine = pool.S[n_warm:n_warm + n][how == 1]
        self.stats = dict(n=n, seeds=int(roots), certified=int((how == 1).sum()),
                          ipm_rest=int((how == 2).sum()) - int(roots),
                          crossover=int((how == 4).sum()),
                          patterns=_distinct_rows(mine),
                          warm=n_warm, newton_runs=int(runs.sum()))
        return x, ok

    def exit_t(self, D: np.ndarray, *, fast: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """(t* (N,), x* (N, 1 + ny)) of the homogenised first-exit program for directions
        D (N, 6): r = 1 / t*. t* = inf where no distribution exists along the ray (r = 0),
        0 where the ray is unbounded. Assumes the object can be held (hold_torque <= 1).
        ``fast``: the active-set path (:meth:`_active_set`), else the interior point for
        every direction."""
        n = D.shape[0]
        t = np.full(n, np.inf)
        x = np.zeros((n, self.exit_G.shape[1]))
        idx = np.flatnonzero(self.range_ok(D, offset=0.0) & np.any(D != 0, axis=1))
        if not idx.size:
            return t, x
        Dk = D[idx]
        # homogeneous in (d, x): scale d so that t* is about 1 (the gap tolerance is then
        # relative), by the torque rows at lam = 0 (an estimate within a modest factor)
        est = np.linalg.norm(Dk @ self.rows.Pd[~self.rows.force_rows].T, axis=1)
        scale = 1.0 / np.where(est > 0, est, 1.0)
        hk = (Dk * scale[:, None]) @ self.rows.Pd.T
        if fast:
            xk, okk = self._active_set(self.c, self.exit_G, hk, Dk,
                                       scale * np.linalg.norm(Dk, axis=1))
        else:
            xk, _, okk = self._ipm(self.c, self.exit_G, hk)
            self.stats = dict(n=Dk.shape[0], seeds=0, certified=0, ipm_rest=Dk.shape[0],
                              patterns=0)
        small = np.flatnonzero(okk & (xk[:, 0] < 1e-2) & (xk[:, 0] > UNBOUNDED_T))
        if small.size:             # far from t* = 1: once more, scaled by that t*
            scale[small] /= xk[small, 0]
            xk[small], _, okk[small] = self._ipm(self.c, self.exit_G,
                                                 (Dk[small] * scale[small, None]) @ self.rows.Pd.T)
        xk = xk / scale[:, None]
        for j in np.flatnonzero(~okk):
            check_deadline()
            xk[j] = self._clarabel_exit(Dk[j])
        tk = xk[:, 0]
        tk = np.where(tk <= UNBOUNDED_T * np.linalg.norm(Dk, axis=1), 0.0, tk)
        t[idx], x[idx] = tk, xk
        return t, x

    def norm_at(self, U: np.ndarray, *, extra: tuple[np.ndarray, np.ndarray] | None = None,
                warm: tuple[WarmStarts, np.ndarray] | None = None
                ) -> tuple[np.ndarray, np.ndarray]:
        """(norm* (N,), x* (N, 1 + ny)) of min torque norm over distributions at points U
        (N, 6); inf where none exists. ``extra`` = (row (1 + ny,) g, bounds (N,)) adds the
        constraint g . x <= bound (min_squeeze's normal-force bound; the row g is the same
        for every call). ``warm`` = (store, rows): the programs are min_squeeze's second
        stage, solved from the store's solutions of rows ``rows`` (:meth:`_warm_solve`)."""
        n = U.shape[0]
        out = np.full(n, np.inf)
        x = np.zeros((n, self.at_G.shape[1]))
        idx = np.flatnonzero(self.range_ok(U, offset=1.0))
        if not idx.size:
            return out, x
        rw = self.rows
        h = U[idx] @ rw.Pd.T + rw.P1
        G, cones = self.at_G, rw.cones
        if extra is not None:
            g, bound = extra
            # the bound row is linear: put it first
            if self._tied is None or not np.array_equal(self._tied[0], g):
                self._tied = (g.copy(), np.vstack([g[None], G]))
            G = self._tied[1]
            h = np.hstack([bound[idx, None], h])
            cones = conic.Cones(l=cones.l + 1, q=cones.q)
        if warm is None:
            xs, _, ok = solve_programs(self.c, G, h, cones)
        else:
            xs, ok = self._warm_solve("tied", self.c, G, cones, h, warm[0].tied, warm[1][idx])
        val = xs[:, 0].copy()
        for j in np.flatnonzero(~ok):
            check_deadline()
            sol = clarabel_solve(self.c, G, h[j], cones)
            val[j], xs[j] = (np.inf, 0.0) if sol is None else (sol[0], sol)
        out[idx], x[idx] = val, xs
        return out, x

    def least_normal(self, U: np.ndarray, *, warm: tuple[WarmStarts, np.ndarray] | None = None
                     ) -> np.ndarray:
        """(N,) the least total normal force sum_i n_i . f_i (N) over the distributions that
        balance the points U (N, 6) (inf where none exists): min n.(Fd u + Ft + N lam) over
        lam with the F cone rows. ``warm`` = (store, rows): from the store's solutions of
        rows ``rows`` (:meth:`_warm_solve`)."""
        n = U.shape[0]
        out = np.full(n, np.inf)
        idx = np.flatnonzero(self.range_ok(U, offset=1.0))
        if not idx.size:
            return out
        rw = self.rows
        fr = rw.force_rows
        nrm = self.system.normal_rows
        c = self.N.T @ nrm
        if self._least is None:
            self._least = (-rw.Py[fr][:, :self.p],
                           conic.Cones(l=int(fr[:rw.cones.l].sum()), q=(3,) * len(self.system.soc_rows)))
        G, cones = self._least
        h = U[idx] @ rw.Pd[fr].T + rw.P1[fr]
        lam = np.zeros((idx.size, self.p))
        if not self.p:      # a unique distribution: is it in the cones?
            ok = _in_cones(h, cones)
        elif warm is None:
            lam, _, ok = solve_programs(c, G, h, cones)
        else:
            lam, ok = self._warm_solve("least", c, G, cones, h, warm[0].least, warm[1][idx])
        val = (U[idx] @ self.Fd.T + self.Ft) @ nrm + lam @ c
        for j in np.flatnonzero(~ok):
            check_deadline()
            sol = clarabel_solve(c, G, h[j], cones) if self.p else None
            val[j] = np.inf if sol is None else (U[idx[j]] @ self.Fd.T + self.Ft) @ nrm + sol @ c
        out[idx] = val
        return out

    def squeeze_norm(self, U: np.ndarray, *, tie_rtol: float = 1e-9,
                     warm: tuple[WarmStarts, np.ndarray] | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
        """min_squeeze at points U (N, 6): the torque norm (N,) of the distribution with the
        least total normal force (ties: the least torque norm among those within
        tie_rtol of the least normal force), and its x (N, 1 + ny); inf: no distribution.
        ``warm`` = (store, rows (N,)): both programs of point k start from the store's
        solutions of row rows[k] (the last point of the same ray, min_squeeze's first
        exit), which this call replaces by its own (:meth:`_warm_solve`)."""
        sig = self.least_normal(U, warm=warm)
        fin = np.isfinite(sig)
        bound = np.where(fin, sig + tie_rtol * np.maximum(np.abs(sig), 1e-3), 0.0)
        nrm = self.system.normal_rows
        g = np.zeros(self.at_G.shape[1])
        g[1:1 + self.p] = self.N.T @ nrm
        # n.F = n.(Fd u + Ft) + (N^T n).lam <= bound  ->  g.x + s = bound - n.(Fd u + Ft)
        rhs = bound - (U @ self.Fd.T + self.Ft) @ nrm
        val = np.full(U.shape[0], np.inf)
        x = np.zeros((U.shape[0], self.at_G.shape[1]))
        if fin.any():
            v, xx = self.norm_at(U[fin], extra=(g, rhs[fin]),
                                 warm=None if warm is None else (warm[0], warm[1][fin]))
            val[fin], x[fin] = v, xx
        return val, x

    def _warm_solve(self, key: str, c: np.ndarray, G: np.ndarray, cones: conic.Cones,
                    h: np.ndarray, pool: WarmPool, rows: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """(x (N, n), solved (N,)) of the N programs min c^T x s.t. G x + s = h_k, s in K
        (G and K the same on every call with this ``key``), program k from the solution of
        row rows[k] of ``pool`` (x, z and cone states of the last program solved for that
        row: the same program at a nearby h), which it then replaces. Where that row holds a
        solution: Newton's method on its cone-state pattern from it, at most ATTEMPTS tries
        and REPAIRS repairs as in :meth:`_active_set` (here one candidate: the row's own
        solution), accepted where the primal-dual certificate holds (CERT_TOL); otherwise,
        and for rows without a solution, the crossover and the interior point from there
        (warm from the row's solution where there is one), and where that stops short,
        Newton on the cone states of its last point (the polish): conic_kernels.continuation
        with each program its own parent. Those it leaves go to Clarabel one by one
        (:func:`clarabel_solve`: what :func:`solve_programs` and the callers' own Clarabel
        retry accept, without solving a program twice at the same tolerance); the rest
        come back solved False. ``self.stats_warm[key]``
        counts n, newton (certified by Newton), crossover, ipm, clarabel, unsolved."""
        n = h.shape[0]
        if key not in self._warm_data:
            self._warm_data[key] = _cone_data(G, cones)
        cd = self._warm_data[key]
        nx = G.shape[1]
        old = pool.solved[rows]
        PX = np.vstack([pool.X[rows], np.zeros((n, nx))])
        PZ = np.vstack([pool.Z[rows], np.zeros(h.shape)])
        PS = np.vstack([pool.S[rows], np.zeros((n, pool.S.shape[1]), np.int64)])
        psolved = np.concatenate([old, np.zeros(n, bool)])
        parent = np.where(old, np.arange(n), -1).astype(np.int64)
        cand = np.full((n, 1), -1, np.int64)
        check_deadline()
        x, z, how, _ = kern.continuation(
            c, G, cd["GG"], cd["Gp"], -(cd["Gp"].T @ c), np.ascontiguousarray(h),
            np.ones(n), np.arange(n, dtype=np.int64), cand, parent, PX, PZ, PS,
            np.zeros((0, h.shape[1])), psolved, n,
            cones.l, cd["heads"], cd["qs"], GAP_RTOL, FEAS_TOL, MAX_ITER, NEWTON_STEPS,
            NEWTON_ATOL, NEWTON_STEP_RTOL, NEWTON_STALL, CERT_TOL, STATE_RATIO, -np.inf,
            ATTEMPTS, REPAIRS, APEX_SWITCHES, CROSS_ITER, CROSS_RATIO, CROSS_STEPS, True)
        ok = how > 0
        S = PS[n:]
        st = self.stats_warm.setdefault(key, dict(n=0, newton=0, crossover=0, ipm=0,
                                                  polish=0, clarabel=0, unsolved=0))
        st["n"] += n
        st["newton"] += int((how == 1).sum())
        st["crossover"] += int((how == 4).sum())
        st["ipm"] += int((how == 2).sum())
        st["polish"] += int((how == 5).sum())
        for k in np.flatnonzero(~ok):
            check_deadline()
            sol = clarabel_solve(c, G, h[k], cones, dual=True)
            if sol is not None:
                x[k], z[k] = sol
                ok[k] = True
                st["clarabel"] += 1
                kern.cone_states_one(cones.l, cd["heads"], h[k] - G @ x[k], z[k],
                                     STATE_RATIO, S[k])   # its cone states, for the next start
        st["unsolved"] += int((~ok).sum())
        pool.X[rows], pool.Z[rows], pool.S[rows], pool.solved[rows] = x, z, S, ok
        return x, ok

    def forces(self, U: np.ndarray, x: np.ndarray, *, homogenised: bool) -> np.ndarray:
        """The distributions F (N, 3m) of solutions x at points U (homogenised: x of the
        first exit along U, F = F' / t, at the point U / t)."""
        lam = x[:, 1:1 + self.p]
        if homogenised:
            with np.errstate(divide="ignore", invalid="ignore"):
                t = x[:, :1]
                return np.where(t > 0, (U @ self.Fd.T + self.Ft * t + lam @ self.N.T) / t, 0.0)
        return U @ self.Fd.T + self.Ft + lam @ self.N.T

    def warm_starts(self, rows: int) -> WarmStarts:
        """Empty :class:`WarmStarts` for ``rows`` rays (squeeze_norm's ``warm``)."""
        rw = self.rows
        fr = rw.force_rows
        ql = int(fr[:rw.cones.l].sum())
        nsoc = len(self.system.soc_rows)
        return WarmStarts(
            least=WarmPool.empty(rows, self.p, int(fr.sum()), ql + nsoc),
            tied=WarmPool.empty(rows, self.at_G.shape[1], self.at_G.shape[0] + 1,
                                rw.cones.l + 1 + len(rw.cones.q)))

    # ----- one direction at a time (fallback) ------------------------------------------------
    def _clarabel_exit(self, d: np.ndarray) -> np.ndarray:
        """x = (t, y') of the first exit along d by Clarabel on max s s.t.
        hd + P1 + s Pd d + Py y in K, s >= 0 (t = 1/s; t = inf when s* = 0 or infeasible)."""
        rw = self.rows
        ny = rw.Py.shape[1]
        G = -np.hstack([(rw.Pd @ d)[:, None], rw.Py])
        G = np.vstack([np.r_[-1.0, np.zeros(ny)][None], G])
        h = np.concatenate([[0.0], rw.hd + rw.P1])
        cones = conic.Cones(l=rw.cones.l + 1, q=rw.cones.q)
        c = np.zeros(1 + ny)
        c[0] = -1.0
        sol = clarabel_solve(c, G, h, cones, unbounded_ok=True)
        out = np.zeros(1 + ny)
        if sol is None:
            out[0] = np.inf
        elif not np.isfinite(sol[0]):
            out[0] = 0.0
        elif sol[0] <= 0:
            out[0] = np.inf
        else:
            out[0] = 1.0 / sol[0]
            out[1:] = sol[1:] / sol[0]
        return out


@dataclass
class WarmPool:
    """The last solution of one program per row (a ray of min_squeeze's first exit): x
    (N, n), z (N, d), cone states S (N, l + len(q)), solved (N,)."""

    X: np.ndarray
    Z: np.ndarray
    S: np.ndarray
    solved: np.ndarray

    @classmethod
    def empty(cls, rows: int, n: int, d: int, nq: int) -> WarmPool:
        return cls(np.zeros((rows, n)), np.zeros((rows, d)), np.zeros((rows, nq), np.int64),
                   np.zeros(rows, bool))


@dataclass
class WarmStarts:
    """min_squeeze's warm starts (SpatialPrograms.squeeze_norm): the pools of its first
    stage (least normal force) and second (least norm within the tie)."""

    least: WarmPool
    tied: WarmPool


def _range_basis(M: np.ndarray, *, rtol: float = 1e-12) -> np.ndarray:
    """Orthonormal basis (columns) of range(M) by an SVD (rank-revealing QR)."""
    U, s, _ = np.linalg.svd(M, full_matrices=False)
    rank = int(np.sum(s > rtol * max(s.max(initial=0.0), 1e-300)))
    return U[:, :rank]


def _in_cones(h: np.ndarray, cones: conic.Cones, *, tol: float = 1e-10) -> np.ndarray:
    """(N,) whether each row of h (N, d) lies in the cone (up to tol relative)."""
    scale = tol * np.maximum(1.0, np.abs(h).max(axis=1))
    ok = np.all(h[:, :cones.l] >= -scale[:, None], axis=1)
    off = cones.l
    for q in cones.q:
        blk = h[:, off:off + q]
        ok &= np.linalg.norm(blk[:, 1:], axis=1) <= blk[:, 0] + scale
        off += q
    return ok


class SourcePool:
    """The solved directions a program's first exits start from (:meth:`SpatialPrograms.
    _active_set`): an append-only log of every direction of its calls, at most WARM_MAX
    of the most recent kept, as rows of arrays with spare capacity: D (the directions in the
    search's metric, W d / ||W d|| (N, 6)), X (x per unit direction, (N, n)), Z (N, d), S
    (cone states, (N, nq)), H (h per unit direction, (N, d)), solved (N,), and a
    k-d tree of its first ``indexed`` rows. A call's candidates (:meth:`candidates`) come
    from that tree and from the rows after it; where those are few (their count times the
    call's at most DIRECT_MAX, and at most a quarter of the tree's) they are compared
    directly (compiled: conic_kernels.knn_merge_tail merges them with the tree's), else one
    tree over every row is built (and kept for the calls after; each row's own entry dropped
    by conic_kernels.knn_drop_own)."""

    def __init__(self, n: int, d: int, nq: int):
        self.size, self.indexed, self.tree = 0, 0, None
        self.D, self.X, self.Z = np.zeros((0, 6)), np.zeros((0, n)), np.zeros((0, d))
        self.H = np.zeros((0, d))
        self.S, self.solved = np.zeros((0, nq), np.int64), np.zeros(0, bool)

    def append(self, Dn: np.ndarray) -> int:
        """Rows for the unit directions Dn (N, 6) of a call (unsolved); returns the index of
        the first. Where the rows would pass WARM_MAX, the oldest are dropped (and the tree
        with them) down to 3/4 of it (so that a run of small calls rebuilds rarely)."""
        n = Dn.shape[0]
        if self.size + n > WARM_MAX and self.size:
            drop = min(self.size, self.size + n - 3 * WARM_MAX // 4)
            for name in ("D", "X", "Z", "S", "H", "solved"):
                a = getattr(self, name)
                a[:self.size - drop] = a[drop:self.size]
            self.size -= drop
            self.indexed, self.tree = 0, None
        if self.size + n > len(self.D):
            cap = max(2 * len(self.D), self.size + n)
            for name in ("D", "X", "Z", "S", "H", "solved"):
                a = getattr(self, name)
                b = np.zeros((cap,) + a.shape[1:], a.dtype)
                b[:self.size] = a[:self.size]
                setattr(self, name, b)
        first = self.size
        self.D[first:first + n] = Dn
        self.solved[first:first + n] = False
        self.size += n
        return first

    def candidates(self, first: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(dist (N, k), rows (N, k)): for each of the rows first.. of the last call (N of
        them), its k nearest other rows (chord length of the unit directions; nearest
        first; -1 and inf where there are fewer), approximate to NEIGHBOUR_EPS through the
        tree, exact among the rows after it."""
        Q = self.D[first:self.size]
        n, tail = Q.shape[0], self.size - self.indexed
        if self.tree is None or n * tail > DIRECT_MAX or 4 * tail > self.indexed:
            self.tree, self.indexed = cKDTree(self.D[:self.size]), self.size
            dist, rows = self._query(Q, k + 1)
            # drop each row's own entry (else, where the search missed it, the farthest)
            dist, rows = kern.knn_drop_own(dist, rows.astype(np.int64), first)
        else:
            dA, rA = self._query(Q, k)
            own = first - self.indexed + np.arange(n)            # a row is not its own candidate
            dist, rows = kern.knn_merge_tail(Q, self.D[self.indexed:self.size], own, k,
                                             dA, rA.astype(np.int64), self.indexed)
        rows = np.where(np.isfinite(dist), rows, -1)
        if rows.shape[1] < k:
            pad = k - rows.shape[1]
            dist = np.hstack([dist, np.full((n, pad), np.inf)])
            rows = np.hstack([rows, np.full((n, pad), -1)])
        return dist, rows

    def _query(self, Q: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The tree's k nearest rows of each of Q, nearest first (inf where fewer)."""
        k = min(k, self.indexed)
        dist, rows = self.tree.query(Q, k=k, eps=NEIGHBOUR_EPS)
        dist, rows = dist.reshape(len(Q), k), rows.reshape(len(Q), k)
        return np.where(rows < self.indexed, dist, np.inf), rows


def source_metric(T: np.ndarray) -> np.ndarray:
    """W (6, 6), upper triangular, with ||W d||^2 = ||T d||^2 + (METRIC_FLOOR ||T||_2)^2
    ||d||^2: the metric in which the first exit's sources are searched (T: the torque rows
    of Pd, those of the torque-norm cones; :meth:`SpatialPrograms._active_set` takes the
    candidates nearest in the chord length of W d / ||W d||). The programs are homogeneous,
    so a solution per unit direction depends on d only through h / ||h||, and its torque
    rows T d (the norm that reaches 1 at the exit) vary with d far more in some directions
    than in others (on the bench system their singular values span 0.0018-0.050): nearest in
    that metric is a nearer start. The floor keeps W regular where T is rank-deficient."""
    big = float(np.linalg.norm(T, 2)) if T.size else 0.0
    if not big > 0:
        return np.eye(6)
    return np.linalg.qr(np.vstack([T, METRIC_FLOOR * big * np.eye(6)]), mode="r")


def _distinct_rows(S: np.ndarray) -> int:
    """How many distinct rows the (N, m) int array of cone states (values 0, 1, 2) has: as
    base-3 numbers where they fit in int64 (m <= 39; np.unique over rows is ~100x slower)."""
    if S.shape[1] <= 39:
        return int(np.unique(S @ 3 ** np.arange(S.shape[1], dtype=np.int64)).size)
    return int(np.unique(S, axis=0).shape[0])


def _cone_data(G: np.ndarray, cones: conic.Cones) -> dict:
    """What the compiled kernels need of G and K: Gp = G^+ (n, d), GG (len(q), n, n) the
    Gram matrices G1_j^T G1_j of each second-order cone's rows but its first, heads and
    sizes of the cones (int64)."""
    heads = cones.heads().astype(np.int64)
    qs = np.asarray(cones.q, np.int64)
    GG = np.stack([G[h0 + 1:h0 + q].T @ G[h0 + 1:h0 + q] for h0, q in zip(heads, qs)]) \
        if qs.size else np.zeros((0, G.shape[1], G.shape[1]))
    return dict(Gp=np.linalg.pinv(G), GG=GG, heads=heads, qs=qs)


def solve_programs(c: np.ndarray, G: np.ndarray, h: np.ndarray, cones: conic.Cones
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x (N, n), z (N, d), solved (N,)) of the N programs min c^T x s.t. G x + s = h_k,
    s in K: the interior point of conic.py (compiled, one program after the other) in
    blocks of BLOCK programs (gap GAP_RTOL, residuals FEAS_TOL); where it stops short, its
    last point polished (:func:`polish`), else as it is, where that passes the primal-dual
    certificate (:func:`certify`; it was 2e-10 from the optimum where Clarabel's answer was
    1.8e-8: random_system(default_rng(1578)), m = 4, linf); the rest one by one by Clarabel
    (:func:`clarabel_batch`). Programs none of these solves come back with solved False."""
    n = h.shape[0]
    x = np.zeros((n, G.shape[1]))
    z = np.zeros_like(h)
    ok = np.zeros(n, bool)
    for k in range(0, n, BLOCK):
        check_deadline()
        res = conic.solve_conic(c, G, h[k:k + BLOCK], cones, gap_rtol=GAP_RTOL,
                                feas_tol=FEAS_TOL, max_iter=MAX_ITER)
        x[k:k + BLOCK], z[k:k + BLOCK], ok[k:k + BLOCK] = res.x, res.z, res.converged
    rest = np.flatnonzero(~ok & np.all(np.isfinite(x), axis=1) & np.all(np.isfinite(z), axis=1))
    if rest.size:
        cd = _cone_data(G, cones)
        for k in rest:
            better = polish(c, G, h[k], x[k], z[k], cones, cd)
            if better is not None:
                (x[k], z[k]), ok[k] = better, True
        rest = rest[~ok[rest]]
        ok[rest] = certify(c, G, h[rest], x[rest], z[rest], cones)
    rest = np.flatnonzero(~ok)
    if rest.size:
        x[rest], z[rest], ok[rest] = clarabel_batch(c, G, h[rest], cones)
    return x, z, ok


def _clarabel_data(G: np.ndarray, cones: conic.Cones):
    """(P, A, cones) of Clarabel's form of min c^T x s.t. G x + s = h, s in K: the zero
    quadratic term, G as sparse matrices, and K as Clarabel's cone list."""
    import clarabel
    from scipy import sparse
    n = G.shape[1]
    cl = ([clarabel.NonnegativeConeT(cones.l)] if cones.l else []) + [
        clarabel.SecondOrderConeT(q) for q in cones.q]
    return sparse.csc_matrix((n, n)), sparse.csc_matrix(G), cl


def _clarabel_settings(tol: float):
    """Clarabel's settings: quiet, gap and feasibility tolerances tol, 200 iterations."""
    import clarabel
    st = clarabel.DefaultSettings()
    st.verbose = False
    st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = tol
    st.max_iter = 200
    return st


def polish(c: np.ndarray, G: np.ndarray, h: np.ndarray, x: np.ndarray, z: np.ndarray,
           cones: conic.Cones, cd: dict | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """(x, z) of the program min c^T x s.t. G x + s = h, s in K polished from a near
    solution (x (n,), z (d,)): Newton's method on the cone-state pattern read off it
    (conic_kernels.cone_states_one at each ratio of POLISH_RATIOS in turn, then
    pattern_newton_one: NEWTON_STEPS steps, APEX_SWITCHES switches), the first result
    where the primal-dual certificate holds to CERT_TOL (:func:`certify`), else None.
    ``cd``: :func:`_cone_data` of (G, cones) where the caller has it.

    Clarabel's answers at its looser tolerance (or AlmostSolved) can be 1e-7 off the optimum
    where the dual is large against the gap tolerance (h ~ 15, t* ~ 0.7: random_system(
    default_rng(4)), m = 4, optimal_force, l2_per_robot, pyramids, bias, where an active
    row stood at s = 2.9e-7, z = 1.4e-3: read as active at the ratio 1e-3 only); Newton
    from there meets the optimum to rounding."""
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(z))):
        return None
    cd = _cone_data(G, cones) if cd is None else cd
    l, heads, qs = cones.l, cd["heads"], cd["qs"]
    G, h = np.ascontiguousarray(G, dtype=float), np.ascontiguousarray(h, dtype=float)
    c, x, z = (np.ascontiguousarray(a, dtype=float) for a in (c, x, z))
    fwork, piv = kern.newton_work(G, l, qs)
    s = h - G @ x
    tried = []
    for ratio in POLISH_RATIOS:
        st = np.empty(l + qs.size, np.int64)
        kern.cone_states_one(l, heads, s, z, ratio, st)
        if any(np.array_equal(st, t) for t in tried):
            continue
        tried.append(st.copy())
        xo, zo, so = np.zeros_like(x), np.zeros_like(z), np.empty_like(st)
        if kern.pattern_newton_one(c, G, cd["GG"], h, x.copy(), z.copy(), l, heads, qs, st,
                                   NEWTON_STEPS, NEWTON_ATOL, NEWTON_STEP_RTOL, NEWTON_STALL,
                                   APEX_SWITCHES, xo, zo, so, fwork, piv) and \
                kern.certify_one(c, G, h, xo, zo, l, heads, qs, CERT_TOL):
            return xo, zo
    return None


def clarabel_batch(c: np.ndarray, G: np.ndarray, h: np.ndarray, cones: conic.Cones
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x (N, n), z (N, d), solved (N,)) of the N programs min c^T x s.t. G x + s = h_k,
    s in K, one Clarabel solve each at the tolerance CLARABEL_TOLS[0] (the matrices built
    once). A row counts as solved where Clarabel reports Solved, or AlmostSolved (it often
    stalls just short of 1e-10) with a primal-dual certificate to CERT_TOL
    (:func:`certify`); a row whose answer fails the certificate (Solved ones too: 1e-8 to
    1.2e-7 off the optimum at degenerate linf vertices of random systems) is replaced by
    its :func:`polish` where that certifies. The others come back False."""
    import clarabel
    n, d = G.shape[1], G.shape[0]
    P, A, cl = _clarabel_data(G, cones)
    cc, st = np.asarray(c, float), _clarabel_settings(CLARABEL_TOLS[0])
    x, z = np.zeros((h.shape[0], n)), np.zeros((h.shape[0], d))
    ok = np.zeros(h.shape[0], bool)
    almost = np.zeros(h.shape[0], bool)
    for k in range(h.shape[0]):
        check_deadline()
        sol = clarabel.DefaultSolver(P, cc, A, np.asarray(h[k], float), cl, st).solve()
        status = str(sol.status)
        if status.endswith("Solved"):
            x[k], z[k] = sol.x, sol.z
            ok[k], almost[k] = status == "Solved", status == "AlmostSolved"
    found = ok | almost
    if found.any():
        idx = np.flatnonzero(found)
        cert = certify(cc, G, h[idx], x[idx], z[idx], cones)
        ok[idx[cert]] = True
        cd = _cone_data(G, cones) if not cert.all() else None
        for k in idx[~cert]:
            better = polish(cc, G, h[k], x[k], z[k], cones, cd)
            if better is not None:
                (x[k], z[k]), ok[k] = better, True
    return x, z, ok


def clarabel_solve(c: np.ndarray, G: np.ndarray, h: np.ndarray, cones: conic.Cones, *,
                   unbounded_ok: bool = False, dual: bool = False):
    """x of one program min c^T x s.t. G x + s = h, s in K by Clarabel (tolerances
    CLARABEL_TOLS in turn); None when it is infeasible (or not solved at any of them), x
    with x[0] = inf when it is unbounded and ``unbounded_ok``. With ``dual``: (x, z). An
    answer that fails the primal-dual certificate (:func:`certify`, CERT_TOL) is replaced
    by its :func:`polish` where that certifies."""
    import clarabel
    n = G.shape[1]
    P, A, cl = _clarabel_data(G, cones)
    for tol in CLARABEL_TOLS:     # a loose retry where the tight tolerance stalls
        sol = clarabel.DefaultSolver(P, np.asarray(c, float), A, np.asarray(h, float), cl,
                                     _clarabel_settings(tol)).solve()
        status = str(sol.status)
        if "DualInfeasible" in status and unbounded_ok:
            x = np.zeros(n)
            x[0] = np.inf
            return x
        if "Infeasible" in status:
            return None
        if "Solved" in status:
            x, z = np.asarray(sol.x, float), np.asarray(sol.z, float)
            if not certify(c, G, h[None], x[None], z[None], cones)[0]:
                x, z = polish(c, G, h, x, z, cones) or (x, z)
            return (x, z) if dual else x
    return None


# ----- the active-set path of the first exit ----------------------------------------------
#: states of a second-order cone at an optimum: interior (z = 0), boundary (s and z on the
#: boundary, s0 = ||s1||, z = mu (1, -s1 / ||s1||)), apex (s = 0)
INTERIOR, BOUNDARY, APEX = kern.INTERIOR, kern.BOUNDARY, kern.APEX
#: Newton steps per pattern; certificate tolerance (relative); a solved state's threshold
#: z0 / s0 (conic_kernels.cone_states_one)
NEWTON_STEPS, CERT_TOL, STATE_RATIO = 10, 1e-9, 1e-5
#: Newton stops early once every residual is below NEWTON_ATOL (the programs are scaled to
#: t* ~ 1), or after a full step no larger than NEWTON_STEP_RTOL max(1, |unknowns|_inf) (the
#: error left is then of the order of its square; the certificate decides either way)
NEWTON_ATOL, NEWTON_STEP_RTOL = 1e-14, 1e-6
#: (Tried and dropped: chord steps, a step's factorisation reused for the next with only
#: the residual new, after every full step or once a full step was below 1e-1 / 1e-2 /
#: 1e-3 of the unknowns: on the bench's 4000 random 6-D directions (optimal_force) the
#: Newton runs from the parents took as long or longer, and up to 166 fewer certified.)
#: Newton gives up on a pattern after two steps in a row that reduced the residual's
#: largest entry by less than this factor (conic_kernels.pattern_newton_one's ``stall``): on
#: random 6-D directions ~45 % of the failing runs stalled for their last 5-8 steps, while
#: 0.5 % of the runs certified later had such two steps
NEWTON_STALL = 0.95
#: candidates per direction (nearest sources and directions); patterns tried per direction;
#: sources kept from earlier calls. 4 against 8 candidates (Prim's order, crossover):
#: the bench's 4000 random 6-D directions' Newton and interior-point steps within 1 %,
#: the k-d tree's query (k 5 instead of 9) ~1 us/direction less
NEIGHBOURS, ATTEMPTS, WARM_MAX = 4, 3, 20000
#: the candidates are approximate nearest neighbours: the k-th is within a factor
#: 1 + NEIGHBOUR_EPS of the true k-th distance (cKDTree.query's eps; a near candidate is
#: all a start needs, and in 6-D the exact search costs twice as much). 2 against 1: the
#: query of the bench's 4000 random 6-D directions (k 9) 6.6 -> 5.0 us/direction CPU, the
#: continuation's counts barely change (optimal_wrench 366 -> 376 interior points of 4000);
#: 4 against 2 (in source_metric's metric, k 5): that query 9.1 -> 7.3 ms, Newton runs
#: 4236 -> 4240 (optimal_force) and 4265 -> 4268 (optimal_wrench), crossovers 72 -> 77
#: and 89 -> 92; the sphere nodes' 8265 -> 8248 and 8235 -> 8206 runs
NEIGHBOUR_EPS = 4.0
#: the floor of :func:`source_metric` (relative to the torque rows' largest singular value)
METRIC_FLOOR = 1e-3
#: SourcePool.candidates compares a call's directions with the rows after its tree directly
#: while (call's count) x (rows after the tree) is at most this
DIRECT_MAX = 1 << 18
#: active-set repairs (conic_kernels.repair_pattern) after the attempts fail
REPAIRS = 2
#: the cone-state ratios :func:`polish` reads a near solution's pattern at, in turn
POLISH_RATIOS = (STATE_RATIO, 1e-3, 1e-2, 1e-1)
#: cone-state switches per Newton run (conic_kernels.pattern_newton_one's ``switches``):
#: 1 or 3 instead of 2 (with 6 steps after a switch) gave the same interior-point counts
#: within 20 and times within the
#: noise on the bench's random 6-D directions
APEX_SWITCHES = 2
#: crossover: where no candidate's pattern certifies, CROSS_ITER interior-point steps, then
#: Newton (at most CROSS_STEPS steps) on the pattern read off that point (cone states at
#: the ratio CROSS_RATIO), then the interior point on where that fails (0: off). On the
#: bench's 4000 random 6-D directions (warm interior point: ~10-12 steps to converge),
#: optimal_wrench / optimal_force: (6, 1e-4, 4) certified 248 of 257 / 166 of 185 that
#: way (interior-point steps of the call, the crossover's included, 3330 -> 1602 / 1881 ->
#: 1266 against no crossover and the breadth-first order); with the ratio 1e-3 (6 steps
#: after) 188 of 236 (wrench), 1e-2 90, 1e-1 21; 8 steps before it saved fewer steps
CROSS_ITER, CROSS_RATIO, CROSS_STEPS = 6, 1e-4, 4


def certify(c: np.ndarray, G: np.ndarray, h: np.ndarray, x: np.ndarray, z: np.ndarray,
            cones: conic.Cones, *, tol: float = CERT_TOL) -> np.ndarray:
    """(N,) whether (x, z) is a primal-dual solution of min c^T x s.t. G x + s = h, s in K
    to the relative tolerance tol: s = h - G x in K and z in K up to tol max(1, ||h||) resp.
    tol max(1, ||z||) per cone and per nonnegative row, ||G^T z + c|| <= tol max(1, ||z||)
    and a duality gap |c^T x + h^T z| <= tol max(1, |c^T x|). Then c^T x is the optimum to
    that accuracy (weak duality: c^T x >= opt >= -h^T z for exactly feasible points).
    (conic_kernels.certify_one per program.)"""
    f = lambda a: np.ascontiguousarray(a, dtype=float)
    return kern.certify_batch(f(c), f(G), f(h), f(x), f(z), cones.l,
                              cones.heads().astype(np.int64), np.asarray(cones.q, np.int64), tol)
