"""Exact sets under the ``l2_per_robot`` norm for m >= 3 robots: a batched cone program (docs/method.md 3, 5).

Notation as in common.py, with a_i = P_i A_i u and G_i := P_i G_i (the l2-optimal null-space
motion folded in), c_u = K F0 u. A frictionless contact's opposite cone rows are taken as an
equality of the parametrisation, so that the admissible set has an interior wherever it is
not empty. The problem at u is the second-order cone program

    t*(u) = min t  s.t.  ||a_i + G_i lam|| <= t (i = 1..m),  C lam + c_u >= 0,

in x = (lam, t), solved for all directions at once in three exact steps:
(1) phase I, the LP max sig s.t. C_j lam + c_j >= sig ||C_j||, sig <= 1, by enumerating its
vertices (a strictly admissible start; sig* = 0 means the admissible set has no interior);
(2) the batched primal-dual interior-point method of conic.py (Nesterov-Todd scaling,
Mehrotra predictor-corrector) on the cone program, to a duality gap of 1e-10 and residuals
of 1e-9; strict complementarity at its point (slack below multiplier) gives the tight robots
and active cone rows; (3) Newton's method on the KKT equations of that active set, to a
residual of 1e-11, accepted only if the multipliers are >= 0 and every constraint holds
(else the set is corrected one constraint at a time); where it is not accepted the interior
point is the solution. Without bias the first set's Newton runs in the compiled kernel of the
active-set path (ActiveSetPath.polish, the same certificate), the numpy polish only where
that set is not certified. The few directions without an interior, or where the interior-point
method does not converge, are solved one by one with Clarabel (tolerances 1e-10) and
polished the same way.

Without bias terms (and p > 0) most directions never reach these steps: the active-set
path of per_robot_active.py predicts each direction's active set and solution from anchors
solved by them, solves the set's KKT equations (closed form for one tight robot, else
batched Newton) and keeps the result only where the same primal-dual certificate as the
polish's holds (:meth:`ConicPerRobotSolver._certify`); the rest take the three steps.
Where a set's optimum is not unique (lam free along V = null(C_A) and null(G_i), i in T),
Newton keeps lam's V component (:meth:`ConicPerRobotSolver._free_proj`) and, where that
point violates another constraint, lam is moved on the face of optima
(:meth:`ConicPerRobotSolver._recentre`).

Piece keys: the active set as a bit code, bit i for robot i tight (i < m), bit m + j for
cone row j active; -2 where only the fallback's own solution is known (no active set). The
code is a pure function of the direction: the same direction has the same key whatever else
was evaluated.

Bias terms (common.py): a_i = A_i u + a0_i (a0_i = P_i (w0 + S f0)_i) and
c_u = K F0 u + K f0; the three steps above take them as data, at points u, and
hold_torque = t*(0) is one such program. The first exit along d is the largest s with
||A_i d s + a0_i + G_i lam|| <= 1, C lam + K F0 d s + K f0 >= 0 (the set is convex and holds
0 when hold_torque <= 1). Divided by s, with sig = 1 / s and lam' = lam / s, it is

    min sig  s.t.  ||A_i d + G_i lam' + a0_i sig|| <= sig,  C lam' + K F0 d + K f0 sig >= 0,

the unbiased program with h(d) unchanged and the offsets as a constant column of sig in G,
so the same batched interior-point method solves every direction at once and r = 1 / sig*
(:meth:`ConicPerRobotSolver._first_exit_biased`); its piece key is the interior point's
active set. Where it stalls short of its tolerance (a degenerate optimum: gap ~1e-9, on up
to 40 % of the directions of random four-robot systems), the exit is the root of
t*(s d) = 1 by the secant method from its last point, t* the polished program at the
point s d (:meth:`ConicPerRobotSolver._refine_exits`); the directions left go to Clarabel
(the program in (s, lam)), whose answers were up to 1.2e-7 off. Directions through a
homogeneous feasibility row (feas0 = 0) have r = 0 at once. The other biased radii are the
interior point's (duality gap 1e-10): the KKT polish is not applied to them (1e-9 of the
reference on random four- and six-robot systems). A spatial system with circular
friction cones adds one second-order cone per contact to the same program (conic.Cones
already mixes R_+ rows and SOC blocks); its rows here are the pyramid case.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from pipeline.errors import SolverError
from pipeline.mechanics import conic
from pipeline.mechanics.exact import per_robot_kernels as pk
from pipeline.mechanics.exact.common import ORDER_MIN, ExactSolver, cube_order, torque_scale
from pipeline.mechanics.exact.per_robot_active import ActiveSetPath, lp_bases, lp_vertex_max
from pipeline.mechanics.selection import Selection
from pipeline.mechanics.system import System

#: the piece key of a direction solved by the fallback alone (its active set is not known)
UNKNOWN_SET = -2
#: constraints an int64 bit code of an active set can hold
MAX_CODE_BITS = 62


class ConicPerRobotSolver(ExactSolver):
    """Exact l2_per_robot optimal sets for any number of robots, batched over directions
    (see module doc): an exact phase-I LP (is there an interior?), a batched primal-dual
    interior-point method (conic.py), and Newton's method on the KKT equations of the
    active set it identifies."""

    #: the interior-point method's stopping tolerances and block size (directions per call)
    IPM_GAP_RTOL, IPM_FEAS_TOL, IPM_BLOCK = 1e-10, 1e-9, 2048
    #: Newton steps of the polish, and its acceptance tolerance (relative KKT residual)
    POLISH_STEPS, POLISH_TOL, POLISH_ROUNDS = 8, 1e-11, 9
    #: rounds that restart from a first active set with the threshold scaled by this
    RESTARTS = {3: 1e-2, 6: 1e-4}
    #: a phase-I margin below this (relative) means no interior: Clarabel solves that direction
    INTERIOR_RTOL = 1e-9

    def __init__(self, system: System, balance: str):
        super().__init__(system, balance, equalities=True)
        s = system
        m, p = s.m, self.p
        self.A = np.vstack([s.P[i] @ (s.T + s.S @ self.F0)[sl] for i, sl in enumerate(s.slices)])
        self.G = np.vstack([s.P[i] @ (s.S @ self.N)[sl] for i, sl in enumerate(s.slices)])
        # without bias, the torque rows times ts (common.torque_scale): the program's t is
        # then ts t* (divided by ts in __call__), its lam the same. The certificate's
        # tolerances tol (1 + max|c_u| + t^2) hold t^2 against 1: torque limits 1e4 times
        # those of a random system (t* ~ 1e-4) certified radii 4e-5 off. (With bias the
        # first exit's level 1 would move with ts.)
        self.torque_scale = 1.0 if s.has_bias else torque_scale(self.G)
        self.A, self.G = self.torque_scale * self.A, self.torque_scale * self.G
        self.slices = s.slices
        self._free_sets: dict = {}       # _free per active set
        self._face_sets: dict = {}       # _face_qp per active set
        self.GtG = np.array([self.G[sl].T @ self.G[sl] for sl in s.slices])   # (m, p, p)
        self.C, self.KF0 = self.K @ self.N, self.K @ self.F0
        r = self.C.shape[0]
        self.nu = 2 * m + r       # 2 per squared cone constraint, 1 per row (Clarabel's polish)
        d = p + 1
        # robot sums as matrix products: ||w_i||^2 = (W * W) @ ind
        self.ind = np.zeros((s.nw, m))
        for i, sl in enumerate(s.slices):
            self.ind[sl, i] = 1.0
        # the robots' torque slices offs[i]:offs[i + 1] (per_robot_kernels.robot_norms)
        self._offs = np.array([0] + [sl.stop for sl in s.slices], dtype=np.int64)
        # the cone program in x = (lam, t): min t s.t. C lam + c_u >= 0 (rows s_l = C lam
        # + c_u) and (t, a_i + G_i lam) in Q per robot, i.e. G_c x + s = h(u)
        blocks = [np.hstack([-self.C, np.zeros((r, 1))])]
        for sl in s.slices:
            blk = np.zeros((1 + sl.stop - sl.start, d))
            blk[0, p] = -1.0
            blk[1:, :p] = -self.G[sl]
            blocks.append(blk)
        self.conic_G = np.vstack(blocks)
        self.cones = conic.Cones(r, tuple(1 + sl.stop - sl.start for sl in s.slices))
        self.conic_c = np.zeros(d)
        self.conic_c[p] = 1.0
        # h(u) = (c_u, (0, a_1), (0, a_2), ...): a_i goes to the rows after each cone's first
        self.soc_heads = self.cones.heads()
        self.h_rows = np.setdiff1d(np.arange(r, self.cones.dim), self.soc_heads)
        # phase I: max sig s.t. C_j lam - sig |C_j| >= -c_j, sig <= 1, in v = (lam, sig);
        # every candidate vertex is v = Minv_B beta_B(u) for a basis B of p + 1 rows
        self.M = np.vstack([np.hstack([self.C, -np.linalg.norm(self.C, axis=1)[:, None]]),
                            np.append(np.zeros(p), -1.0)])
        self.phase1_bases, self.phase1_inv = lp_bases(self.M)
        if m + r > MAX_CODE_BITS:
            raise SolverError(f"l2_per_robot: {m} robots and {r} cone rows are more than the "
                              f"{MAX_CODE_BITS} constraints an active-set code holds")
        self._conic = None               # Clarabel, imported on the first fallback
        # without bias: most directions by the active-set path from anchors (per_robot_active)
        # (p = 0: no internal force, nothing to choose)
        self.active_path = None if s.has_bias or p == 0 else ActiveSetPath(self)
        # the offsets (module doc): zeros without bias
        self.a0 = np.zeros(s.nw)
        self.Kf0 = np.zeros(r)
        if self.has_bias:
            raw0 = s.w0 + s.S @ self.f0
            self.a0 = np.concatenate([s.P[i] @ raw0[sl] for i, sl in enumerate(s.slices)])
            self.Kf0 = self.K @ self.f0
            # the first-exit program in (lam', sig): the offsets are sig's column of G
            self.exit_G = self.conic_G.copy()
            self.exit_G[:r, p] = -self.Kf0
            self.exit_G[self.h_rows, p] = -self.a0
            hold = self(np.zeros((1, 3)), details=True)      # t*(0): one program
            self.hold_torque = float(hold.norm[0])
            self.hold_forces = hold.forces[0]

    # ----- phase I ---------------------------------------------------------------------
    def _interior_point(self, cu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Phase-I LP solved by enumerating its vertices: (lam (N, p), sig (N,)), the point
        of the admissible polyhedron {lam : C lam + c_u >= 0} deepest inside it (slack
        sig |C_j| in every row, sig <= 1); sig = -inf where it is empty."""
        n, p = cu.shape[0], self.p
        beta = np.hstack([-cu, -np.ones((n, 1))])                       # (N, r + 1)
        tol = 1e-12 * (1.0 + np.abs(cu).max(axis=1))
        v, best = lp_vertex_max(self.M, self.phase1_bases, self.phase1_inv, beta, tol)
        return v[:, :p], best

    # ----- phase II --------------------------------------------------------------------
    def _residuals(self, a: np.ndarray, cu: np.ndarray, x: np.ndarray):
        """Torques W = a + lam G^T (N, nw), cone slacks s_i = t^2 - ||w_i||^2 (N, m) and
        row slacks l = c_u + lam C^T (N, r) at x = (lam, t)."""
        lam, t = x[:, :-1], x[:, -1]
        W = a + lam @ self.G.T
        s = (t * t)[:, None] - (W * W) @ self.ind
        return W, s, cu + lam @ self.C.T

    def _ipm(self, a: np.ndarray, cu: np.ndarray, *, G: np.ndarray | None = None):
        """The cone program at directions with a_i = A_i u (N, nw) and c_u (N, r), by the
        batched interior-point method in blocks: (x = (lam, t) (N, p + 1), first multipliers
        (N, m + r) for the polish, its first active-set threshold (N,), converged (N,)).
        ``G``: the program's constraint matrix (default conic_G; exit_G for the first exit)."""
        G = self.conic_G if G is None else G
        n, r, m = a.shape[0], cu.shape[1], self.system.m
        h = np.zeros((n, self.cones.dim))
        h[:, :r] = cu
        h[:, self.h_rows] = a
        x = np.empty((n, self.p + 1))
        k0 = np.empty((n, m + r))
        gap = np.empty(n)
        conv = np.empty(n, bool)
        for b in range(0, n, self.IPM_BLOCK):
            sl = slice(b, b + self.IPM_BLOCK)
            res = conic.solve_conic(self.conic_c, G, h[sl], self.cones,
                                    gap_rtol=self.IPM_GAP_RTOL, feas_tol=self.IPM_FEAS_TOL)
            x[sl], conv[sl] = res.x, res.converged
            t = np.maximum(res.x[:, -1:], 1e-300)
            # multipliers of the polish's constraints t^2 - ||w_i||^2 >= 0 and l_j >= 0:
            # kappa_i = z_i0 / (2 t) (the SOC dual's first entry), mu_j = z_j
            k0[sl] = np.hstack([res.z[:, self.soc_heads] / (2.0 * t), res.z[:, :r]])
            gap[sl] = np.einsum("nk,nk->n", res.s, res.z)
        thr = np.sqrt(np.maximum(gap, 1e-300) / np.maximum(x[:, -1], 1e-300))
        return x, k0, thr, conv

    def _complementary_set(self, a: np.ndarray, cu: np.ndarray, x: np.ndarray,
                           k0: np.ndarray) -> np.ndarray:
        """The active set (N, m + r) bool that an interior point x with multipliers k0 shows
        by strict complementarity: a constraint is active where its relative slack is below
        its relative multiplier, s_i / t^2 < k_i t (robots) and l_j / c < mu_j c / t (rows,
        c = 1 + max |c_u|), both products being about gap / nu at the point."""
        _, s, l = self._residuals(a, cu, x)
        t = x[:, -1:]
        c = 1.0 + np.abs(cu).max(axis=1, keepdims=True)
        m = self.system.m
        return np.hstack([s / (t * t) < k0[:, :m] * t, l / c < k0[:, m:] * (c / t)])

    def _polish(self, a: np.ndarray, cu: np.ndarray, x: np.ndarray, k0: np.ndarray,
                thr: np.ndarray, first: np.ndarray | None = None, *, rounds: int | None = None,
                restarts: dict | None = None):
        """Newton's method on the KKT equations of an active set: tight robots T
        (s_i = t^2 - ||w_i||^2 = 0) and active cone rows A (l_j = 0),

            2 sum_T k_i G_i^T w_i - C_A^T mu = 0,   2 t sum_T k_i = 1,   s_T = 0,   l_A = 0,

        started from a point x = (lam, t) (N, p + 1) near the optimum and multipliers
        k0 = (k, mu) (N, m + r). The first active set is ``first`` (N, m + r), else the
        constraints whose relative slack is below ``thr`` (N,) (about sqrt(gap / t) for an
        interior point at duality gap ``gap``). A direction is accepted when the residual is <= POLISH_TOL,
        k, mu >= 0 and every constraint holds; otherwise its set is corrected by one
        constraint (drop the most negative multiplier, else add the most violated constraint,
        else drop the loosest one at the starting point) and Newton runs again, up to
        ``rounds`` sets (default POLISH_ROUNDS); ``restarts`` (default RESTARTS) start again
        from a smaller threshold (thin admissible sets near the edge of feasibility, where
        every slack is small). The acceptance test is :meth:`_certify`. Returns (lam (N, p),
        accepted (N,), the accepted active set as a bit code (N,), -1 where not accepted,
        its multipliers (k, mu) (N, m + r), 0 off the set and where not accepted).
        Directions are grouped by active set: the Python loop runs over the distinct sets,
        not the directions."""
        n, d = x.shape
        p, m = d - 1, self.system.m
        _, s, l = self._residuals(a, cu, x)
        t = x[:, -1]
        lscale = 1.0 + np.abs(cu).max(axis=1)
        below = lambda rows, f: np.hstack([s[rows] < (f * thr * t * t)[rows, None],
                                           l[rows] < (f * thr * lscale)[rows, None]])
        active = below(slice(None), 1.0) if first is None else first.copy()
        rel_slack = np.hstack([s / (t * t)[:, None], l / lscale[:, None]])
        bits = 1 << np.arange(active.shape[1], dtype=np.int64)
        lam_out = x[:, :p].copy()
        accepted = np.zeros(n, bool)
        code_out = np.full(n, -1, dtype=np.int64)
        mult_out = np.zeros(active.shape)
        pending = np.arange(n)
        tol = self.POLISH_TOL
        restarts = self.RESTARTS if restarts is None else restarts
        for rnd in range(self.POLISH_ROUNDS if rounds is None else rounds):
            if rnd in restarts:          # thin admissible sets: a tighter first guess
                fresh = np.flatnonzero(~accepted)
                active[fresh] = below(fresh, restarts[rnd])
                pending = fresh
            code = active[pending].astype(np.int64) @ bits
            retry = []
            for c in np.unique(code):
                sel = pending[code == c]
                T, A = np.flatnonzero(active[sel[0], :m]), np.flatnonzero(active[sel[0], m:])
                if T.size == 0:
                    continue
                z = np.hstack([x[sel], k0[sel][:, T], k0[sel][:, m + A]])
                ai, ci = a[sel], cu[sel]
                with np.errstate(all="ignore"):
                    rscale = 1e-3 * tol * (lscale[sel] + z[:, p] ** 2)
                    act = np.arange(sel.size)      # rows still iterating
                    for _ in range(self.POLISH_STEPS):
                        res, J = self._kkt(ai[act], ci[act], z[act], T, A)
                        # converged (quadratically) or not finite: stop that row
                        go = (np.abs(res).max(axis=1) > rscale[act]) & np.isfinite(res).all(axis=1)
                        act, J, res = act[go], J[go], res[go]
                        if not act.size:
                            break
                        z[act] -= conic.solve_batched(J, res, least_squares=True)
                    ok, sz, lz = self._certify(ai, ci, z, T, A, lscale[sel])
                    redo = np.flatnonzero(~ok)
                    if redo.size:                  # a face of optima: its deepest point
                        z2 = z[redo].copy()
                        z2[:, :p], moved = self._recentre(T, A, z2[:, :p], ai[redo], ci[redo])
                        ok2, sz2, lz2 = self._certify(ai[redo], ci[redo], z2, T, A,
                                                      lscale[sel][redo])
                        ok2 &= moved
                        fix = redo[ok2]
                        z[fix], ok[fix], sz[fix], lz[fix] = z2[ok2], True, sz2[ok2], lz2[ok2]
                tt, kap, mu = z[:, p], z[:, d:d + T.size], z[:, d + T.size:]
                lam_out[sel[ok]] = z[ok, :p]
                accepted[sel[ok]] = True
                code_out[sel[ok]] = c
                mult_out[np.ix_(sel[ok], T)] = kap[ok]
                mult_out[np.ix_(sel[ok], m + A)] = mu[ok]
                # correct the set of the rest, one constraint at a time: drop the most
                # negative multiplier; else add the most violated constraint; else (Newton
                # did not converge: too many constraints) drop the loosest at the start
                bad = np.flatnonzero(~ok)
                if bad.size:
                    rows = sel[bad]
                    q = active.shape[1]
                    mult = np.full((bad.size, q), np.inf)
                    mult[:, T], mult[:, m + A] = kap[bad], mu[bad]
                    mult = np.where(np.isfinite(mult), mult, np.inf)
                    with np.errstate(all="ignore"):
                        viol = np.hstack([sz[bad] / (tt[bad] ** 2)[:, None],
                                          lz[bad] / lscale[rows, None]])
                    viol = np.where(active[rows] | ~np.isfinite(viol), np.inf, viol)
                    loose = np.where(active[rows], rel_slack[rows], -np.inf)
                    neg = mult.min(axis=1) < -tol
                    add = ~neg & (viol.min(axis=1) < -tol)
                    drop = ~neg & ~add
                    r = np.arange(bad.size)
                    new = active[rows].copy()
                    new[r[neg], np.argmin(mult, axis=1)[neg]] = False
                    new[r[add], np.argmin(viol, axis=1)[add]] = True
                    new[r[drop], np.argmax(loose, axis=1)[drop]] = False
                    changed = np.any(new != active[rows], axis=1)
                    active[rows[changed]] = new[changed]
                    retry.append(rows[changed])
            pending = np.concatenate(retry) if retry else np.zeros(0, int)
            if not pending.size and not any(r > rnd for r in restarts):
                break
        return lam_out, accepted, code_out, mult_out

    def _certify(self, a: np.ndarray, cu: np.ndarray, z: np.ndarray, T: np.ndarray,
                 A: np.ndarray, lscale: np.ndarray):
        """Whether z = (lam, t, k_T, mu_A) (N, q) is the optimum at data a (N, nw), c_u (N, r)
        to POLISH_TOL: the KKT residual of the set (T, A) (:meth:`_kkt`) <= POLISH_TOL
        (lscale + t^2) (lscale = 1 + max |c_u| (N,)), t > 0, k, mu >= -POLISH_TOL, and every
        constraint holds (s_i >= -POLISH_TOL t^2, l_j >= -POLISH_TOL lscale). These are the
        KKT conditions of the cone program with the dual z_i = 2 k_i (t, -w_i) in Q (the
        gap sum 2 k_i s_i + mu . l_A is 0 on the set): primal and dual feasible with zero gap,
        so t is t*(u) to that tolerance. Returns (ok (N,), s (N, m), l (N, r))."""
        tol, p = self.POLISH_TOL, self.p
        d = p + 1
        with np.errstate(all="ignore"):
            res, _ = self._kkt(a, cu, z, T, A, jacobian=False)
            tt, kap, mu = z[:, p], z[:, d:d + T.size], z[:, d + T.size:]
            _, sz, lz = self._residuals(a, cu, z[:, :d])
            ok = ((np.max(np.abs(res), axis=1) <= tol * (lscale + tt * tt)) & (tt > 0)
                  & np.all(kap >= -tol, axis=1) & np.all(mu >= -tol, axis=1)
                  & np.all(sz >= -tol * (tt * tt)[:, None], axis=1)
                  & np.all(lz >= -tol * lscale[:, None], axis=1))
        return ok, sz, lz

    def _free(self, T: np.ndarray, A: np.ndarray):
        """The lam that change none of the equations of the set (T, A): an orthonormal basis
        V (p, f) of null(C_A) and null(G_i) (i in T) (f = 0: the set's optimum is unique)
        and V V^T (p, p). Cached per set."""
        key = (tuple(int(i) for i in T), tuple(int(j) for j in A))
        out = self._free_sets.get(key)
        if out is None:
            M = np.vstack([self.C[A]] + [self.G[self.slices[i]] for i in T])
            _, sv, vt = np.linalg.svd(M)
            rank = int(np.sum(sv > 1e-10 * max(float(sv.max(initial=0.0)), 1e-300)))
            V = vt[rank:].T
            out = self._free_sets[key] = (V, V @ V.T)
        return out

    def _face_qp(self, T: np.ndarray, A: np.ndarray):
        """The data of :meth:`_recentre` for a set with f = dim V > 0 (:meth:`_free`): the
        other robots' rows (a mask (nw,) bool), the cone rows j not in A that V moves (k,)
        and C_j V there, and per objective ||r + H v||^2 (H = G_o V, the other robots'
        torque; H = I, the distance to the current v) H and, per subset S of at most f of
        the rows (with C_S V of full row rank), the inverse of the KKT matrix
        [[H^T H + eps I, (C_S V)^T], [C_S V, 0]] (its first f rows give v, the others the
        multipliers of S's rows), stacked per size of S. Cached per set (built on the first
        use)."""
        key = (tuple(int(i) for i in T), tuple(int(j) for j in A))
        out = self._face_sets.get(key)
        if out is None:
            V = self._free(T, A)[0]
            f = V.shape[1]
            other = np.ones(self.G.shape[0], bool)
            for i in T:
                other[self.slices[i]] = False
            CV = self.C @ V
            size = np.linalg.norm(CV, axis=1)
            rows = np.flatnonzero(~np.isin(np.arange(self.C.shape[0]), A)
                                  & (size > 1e-10 * max(1.0, float(size.max()))))
            objectives = {}
            for name, H in (("torque", self.G[other] @ V), ("closest", np.eye(f))):
                HH = H.T @ H
                HH = HH + 1e-12 * max(1.0, float(np.trace(HH))) * np.eye(f)
                subsets = []             # per size k: (S (n_k, k), first f rows of K^-1)
                for k in range(min(f, rows.size) + 1):
                    idx, rows_f = [], []
                    for S in combinations(range(rows.size), k):
                        CS = CV[rows[list(S)]]
                        K = np.block([[HH, CS.T], [CS, np.zeros((k, k))]])
                        if np.linalg.matrix_rank(K) == f + k:
                            idx.append(S)
                            rows_f.append(np.linalg.inv(K))
                    if idx:
                        subsets.append((np.array(idx, dtype=int).reshape(len(idx), k),
                                        np.array(rows_f)))
                objectives[name] = (H, subsets)
            out = self._face_sets[key] = (other, rows, CV[rows], objectives)
        return out

    def _free_proj(self, T: np.ndarray, A: np.ndarray) -> np.ndarray:
        """V V^T (p, p) of :meth:`_free`: added to the KKT Jacobian's lam block (the
        residual of the stationarity rows and every other lam column are orthogonal to V,
        along which the set's optimum is not unique and its Jacobian singular), it keeps
        lam's component in V at its start: Newton's step is the one that does not move
        along V."""
        return self._free(T, A)[1]

    def _recentre(self, T: np.ndarray, A: np.ndarray, lam: np.ndarray, a: np.ndarray,
                  cu: np.ndarray, *, objective: str = "torque"):
        """Where the set's optimum is not unique (:meth:`_free`), lam (N, p) moved along V:
        lam = lam_0 + V v with lam_0 = lam - V V^T lam (the set's equations do not see v),
        v the solution of a small QP on the face of the cone rows,

            min ||r + H v||^2  s.t.  C_j (lam_0 + V v) + c_j >= 0  (j moved by V),

        with ``objective`` "torque": the other robots' squared torque (r = w_o = a_o +
        G_o lam_0, H = G_o V), or "closest": the distance to lam's own v (r = -V^T lam,
        H = I). Solved exactly: its optimum solves the equality QP of one subset S of its
        rows (a closed form by the subset's KKT inverse); of the subsets' solutions that
        hold every row, the least objective. Returns (lam (N, p), moved (N,)); unmoved rows
        (no such face, no candidate) keep their lam."""
        V, VVt = self._free(T, A)
        moved = np.zeros(lam.shape[0], bool)
        if not V.shape[1]:
            return lam, moved
        other, rows, CVr, objectives = self._face_qp(T, A)
        H, subsets = objectives[objective]
        lam0 = lam - lam @ VVt
        r0 = (a[:, other] + lam0 @ self.G[other].T if objective == "torque" else -lam @ V)
        b = cu[:, rows] + lam0 @ self.C[rows].T                         # (N, k)
        g = -r0 @ H                                                     # -H^T r (N, f)
        f = V.shape[1]
        n = lam.shape[0]
        best = np.full(n, np.inf)
        vbest = np.zeros((n, f))
        tol = 1e-12 * (1.0 + np.abs(b).max(axis=1))
        rows_n = np.arange(n)
        for S, Kf in subsets:          # all subsets of one size at once: v (n_k, N, f)
            rhs = np.concatenate([np.broadcast_to(g, (S.shape[0],) + g.shape),
                                  -b[:, S].transpose(1, 0, 2)], axis=2)
            v = np.einsum("snj,sfj->snf", rhs, Kf[:, :f])
            ok = np.all(b[None] + v @ CVr.T >= -tol[None, :, None], axis=2)
            r = r0[None] + v @ H.T
            val = np.where(ok, np.einsum("snk,snk->sn", r, r), np.inf)
            j = np.argmin(val, axis=0)
            vj = val[j, rows_n]
            better = vj < best
            best = np.where(better, vj, best)
            vbest[better] = v[j[better], rows_n[better]]
        moved = np.isfinite(best)
        return np.where(moved[:, None], lam0 + vbest @ V.T, lam), moved

    def _kkt(self, a, cu, z, T, A, *, jacobian: bool = True):
        """Residual (N, q) and Jacobian (N, q, q) of the polish's KKT equations in
        z = (lam, t, k_T, mu_A), q = p + 1 + |T| + |A| (Jacobian None unless ``jacobian``;
        its lam block has :meth:`_free_proj` added)."""
        n, q = z.shape
        p = self.p
        d = p + 1
        nt = T.size
        lam, t = z[:, :p], z[:, p]
        kap, mu = z[:, d:d + nt], z[:, d + nt:]
        CA = self.C[A]
        W = a + lam @ self.G.T
        res = np.empty((n, q))
        # G_i^T w_i of the tight robots (N, |T|, p)
        gw = np.stack([W[:, self.slices[i]] @ self.G[self.slices[i]] for i in T], axis=1)
        res[:, :p] = 2.0 * np.einsum("nk,nkp->np", kap, gw) - mu @ CA
        res[:, p] = 1.0 - 2.0 * t * kap.sum(axis=1)
        res[:, d:d + nt] = (t * t)[:, None] - (W * W) @ self.ind[:, T]
        res[:, d + nt:] = cu[:, A] + lam @ CA.T
        if not jacobian:
            return res, None
        J = np.zeros((n, q, q))
        J[:, :p, :p] = 2.0 * np.einsum("nk,kpq->npq", kap, self.GtG[T]) + self._free_proj(T, A)
        J[:, :p, d:d + nt] = 2.0 * gw.transpose(0, 2, 1)
        J[:, :p, d + nt:] = -CA.T[None]
        J[:, p, p] = -2.0 * kap.sum(axis=1)
        J[:, p, d:d + nt] = -2.0 * t[:, None]
        J[:, d:d + nt, :p] = -2.0 * gw
        J[:, d:d + nt, p] = 2.0 * t[:, None]
        J[:, d + nt:, :p] = CA[None]
        return res, J

    # ----- fallback and entry point ----------------------------------------------------
    def _clarabel(self):
        """Clarabel (module, scipy.sparse, settings), for the directions whose admissible
        set has no interior or whose polish was not accepted."""
        if self._conic is None:
            import clarabel
            from scipy import sparse
            st = clarabel.DefaultSettings()
            st.verbose = False
            st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-10
            st.max_iter = 200
            self._conic = (clarabel, sparse, st)
        return self._conic

    def _min_norm_one(self, a: np.ndarray, cu: np.ndarray) -> tuple[float, np.ndarray] | None:
        """(t*, lam*) of the cone program min t s.t. C lam + c_u >= 0, ||a_i + G_i lam|| <= t
        at one point's data a (nw,), c_u (r,) (conic_G with h = (c_u, (0, a_i))), by
        Clarabel; None where it is infeasible."""
        cl, sp, settings = self._clarabel()
        h = np.zeros(self.cones.dim)
        h[:cu.size] = cu
        h[self.h_rows] = a
        cones = [cl.NonnegativeConeT(self.cones.l)] + [cl.SecondOrderConeT(q) for q in self.cones.q]
        nx = self.p + 1
        sol = cl.DefaultSolver(sp.csc_matrix((nx, nx)), self.conic_c, sp.csc_matrix(self.conic_G),
                               h, cones, settings).solve()
        if "Solved" not in str(sol.status):
            return None
        x = np.asarray(sol.x)
        return float(x[-1]), x[:-1]

    def _solve_one(self, d: np.ndarray) -> tuple[float, np.ndarray]:
        """(s*, lam*) of max s s.t. C lam + K F0 d s + K f0 >= 0,
        ||A_i d s + a0_i + G_i lam|| <= 1, for one direction d (3,) (offsets 0 without bias)."""
        cl, sp, settings = self._clarabel()
        nx = 1 + self.p
        rows = [np.hstack([-(self.KF0 @ d)[:, None], -self.C])]
        b = [self.Kf0]
        cones = [cl.NonnegativeConeT(self.C.shape[0])]
        for sl in self.slices:
            blk = np.hstack([(self.A[sl] @ d)[:, None], self.G[sl]])
            rows.append(np.vstack([np.zeros((1, nx)), -blk]))
            b.append(np.concatenate([[1.0], self.a0[sl]]))
            cones.append(cl.SecondOrderConeT(blk.shape[0] + 1))
        q = np.zeros(nx)
        q[0] = -1.0
        sol = cl.DefaultSolver(sp.csc_matrix((nx, nx)), q, sp.csc_matrix(np.vstack(rows)),
                               np.concatenate(b), cones, settings).solve()
        x = np.asarray(sol.x)
        return max(float(x[0]), 0.0), x[1:]

    def _first_exit_biased(self, U: np.ndarray, *, details: bool) -> tuple[np.ndarray, Selection]:
        """The first exit along the rows of U (N, 3) by the homogenised program (module
        doc), all directions at once: r (N,) and the Selection at the points r d (forces and
        torques with ``details``); piece keys the interior point's active set (UNKNOWN_SET
        where Clarabel solved the direction), -1 where r = 0."""
        s = self.system
        n = U.shape[0]
        r = np.zeros(n)
        piece = np.full(n, -1, dtype=np.int64)
        lam = np.zeros((n, self.p))
        idx = (np.flatnonzero(~self._cone_blocked(U)) if self.hold_torque <= 1.0
               else np.zeros(0, int))
        if idx.size and self.p == 1:             # one internal force: bisection on s, exact
            r[idx], lam[idx, 0], piece[idx] = self._first_exit_interval(U[idx])
            piece[idx] = np.where(r[idx] > 0, piece[idx], -1)
        elif idx.size:
            D = U[idx]
            a, cu = D @ self.A.T, D @ self.KF0.T
            x, k0, _, conv = self._ipm(a, cu, G=self.exit_G)
            sig = x[:, -1]
            good = conv & (sig > 0)
            first = self._complementary_set(a + sig[:, None] * self.a0, cu + sig[:, None] * self.Kf0,
                                            x, k0)
            bits = 1 << np.arange(first.shape[1], dtype=np.int64)
            with np.errstate(divide="ignore", invalid="ignore"):
                r[idx] = np.where(good, 1.0 / sig, 0.0)
                lam[idx] = np.where(good[:, None], x[:, :self.p] / sig[:, None], 0.0)
            piece[idx] = np.where(good, first.astype(np.int64) @ bits, UNKNOWN_SET)
            # the interior point stopped short (it stalls on degenerate optima, gap ~1e-9):
            # from its last point, the root of t*(s d) = 1 (:meth:`_refine_exits`), else
            # Clarabel
            stalled = np.flatnonzero(~good & np.isfinite(sig) & (sig > 0))
            if stalled.size:
                rs, ls, cs, fixed = self._refine_exits(D[stalled], 1.0 / sig[stalled])
                k = idx[stalled[fixed]]
                r[k], lam[k], piece[k] = rs[fixed], ls[fixed], cs[fixed]
                good[stalled[fixed]] = True
            for k in np.flatnonzero(~good):      # the interior point did not converge: Clarabel
                r[idx[k]], lam[idx[k]] = self._solve_one(D[k])
            piece[idx] = np.where(r[idx] > 0, piece[idx], -1)
        if not details:
            return r, self._selection(ok=r > 0, piece=piece, forces=None, torques=None,
                                      norm=np.where(r > 0, 1.0, np.inf))
        P = U * np.where(np.isfinite(r), r, 0.0)[:, None]
        F = P @ self.F0.T + self.f0 + lam @ self.N.T
        F[r == 0] = self.hold_forces                  # the boundary point is the origin
        W = s.torques(P, F, offset=True)
        return r, self._selection(ok=r > 0, piece=piece, forces=F, torques=W, norm=s.norm(W))

    #: doublings of the bracket before a ray counts as unbounded; root-finding steps at most
    EXIT_DOUBLINGS, EXIT_STEPS = 64, 100
    #: :meth:`_refine_exits`: the secant's first step (relative), steps at most, and the
    #: accepted |t* - 1| at the root
    REFINE_H, REFINE_STEPS, REFINE_TOL = 1e-6, 3, 1e-12

    def _norm_at(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The least torque norm t*(u) (N,) at points P (N, 3), gravity and motion included,
        by the exact steps of :meth:`_solve_full` (inf where no distribution exists), with
        lam (N, p) and the piece code (N,) there."""
        a, cu = P @ self.A.T + self.a0, P @ self.KF0.T + self.Kf0
        lam, code, ok, _, _ = self._solve_full(P, a, cu)
        t = np.empty(P.shape[0])
        pk.robot_norms(np.ascontiguousarray(a), np.ascontiguousarray(lam @ self.G.T), self._offs,
                       t)
        return np.where(ok, t, np.inf), lam, code

    def _refine_exits(self, D: np.ndarray, s0: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """First exits along directions D (N, 3) from estimates s0 (N,) (the interior point's
        1 / sig where it stalled): the root of t*(s d) = 1, t* the least torque norm at the
        point s d (:meth:`_norm_at`, polished: exact), by the secant method from s0 (1 -
        REFINE_H) and s0 (t* is convex in s and 1 at the exit, which the estimates are within
        ~1e-8 of, so a step or two). Returns (r, lam, piece code, accepted) (N,), accepted
        where |t* - 1| <= REFINE_TOL within REFINE_STEPS steps, the secant's slope positive."""
        n = D.shape[0]
        s_prev, s = s0 * (1.0 - self.REFINE_H), s0.copy()
        t_prev = self._norm_at(D * s_prev[:, None])[0]
        t, lam, code = self._norm_at(D * s[:, None])
        live = np.arange(n)
        done = np.zeros(n, bool)
        for _ in range(self.REFINE_STEPS):
            with np.errstate(divide="ignore", invalid="ignore"):
                slope = (t[live] - t_prev[live]) / (s[live] - s_prev[live])
                step = (1.0 - t[live]) / slope
            go = np.isfinite(step) & (slope > 0) & np.isfinite(t[live])
            live = live[go]
            if not live.size:
                break
            s_prev[live], t_prev[live] = s[live], t[live]
            s[live] = s[live] + step[go]
            t[live], lam[live], code[live] = self._norm_at(D[live] * s[live, None])
            ok = np.abs(t[live] - 1.0) <= self.REFINE_TOL
            done[live[ok]] = True
            live = live[~ok]
        return s, lam, code, done & (s > 0)

    def _first_exit_interval(self, D: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """First exit along directions D (N, 3) for one internal-force parameter (p = 1): the
        largest root of an exact, continuous feasibility margin of s. At a scale s every
        constraint is an interval of lam: robot i, ||v_i + g_i lam|| <= 1 with
        v_i = A_i d s + a0_i, is gg lam^2 + 2 b lam + cc <= 1 (gg = |g_i|^2, b = g_i . v_i,
        cc = |v_i|^2), the roots' interval (-b -+ sqrt(disc)) / gg, disc = b^2 - gg (cc - 1),
        continued past disc = 0 by sqrt(disc) -> -sqrt(-disc) (an interval of negative
        length); cone row j, c_j lam + k_j s + e_j >= 0 (k = K F0 d, e = K f0), a half-line.
        The margin L(s) = min hi - max lo (and the slacks 1 - cc, k_j s + e_j of the
        constraints free of lam) is >= 0 exactly where s is feasible; the feasible s are
        [0, r] (a convex set holding 0). The bracket is doubled from 1 / max_i |A_i d| until
        L < 0, then r found by the Illinois variant of regula falsi, to a bracket of 1e-13
        relative (the feasible end is kept). Returns r (N,) (inf past EXIT_DOUBLINGS), lam at
        r (N,), and the piece key lo * q + hi, the constraints whose interval ends meet at r
        (robots 0..m-1, rows m + j, q = m + r)."""
        n, m = D.shape[0], self.system.m
        g = self.G[:, 0]
        a = D @ self.A.T                                   # (N, nw)
        ind = self.ind
        gg = (g * g) @ ind                                 # (m,)
        ga, ga0 = (a * g) @ ind, (self.a0 * g) @ ind       # (N, m), (m,)
        aa, aa0, a0a0 = (a * a) @ ind, (a * self.a0) @ ind, (self.a0 * self.a0) @ ind
        c = self.C[:, 0]
        k, e = D @ self.KF0.T, self.Kf0                     # (N, r), (r,)
        flat_g = gg <= 1e-14 * max(1.0, float(gg.max(initial=0.0)))
        flat_c = c == 0
        ggs, cs = np.where(flat_g, 1.0, gg), np.where(flat_c, 1.0, c)
        rows = np.arange(n)

        def ends(sv):
            """(lo, hi, lo index, hi index) of the intersected intervals at scales sv (N,)."""
            s2 = sv[:, None]
            b = s2 * ga + ga0
            cc = s2 * s2 * aa + 2.0 * s2 * aa0 + a0a0
            disc = b * b - gg * (cc - 1.0)
            root = np.sign(disc) * np.sqrt(np.abs(disc))
            rlo = np.where(flat_g, -np.inf, (-b - root) / ggs)
            rhi = np.where(flat_g, np.inf, (-b + root) / ggs)
            bound = -(s2 * k + e) / cs
            los = np.hstack([rlo, np.where(c > 0, bound, -np.inf)])
            his = np.hstack([rhi, np.where(c < 0, bound, np.inf)])
            jl, jh = np.argmax(los, axis=1), np.argmin(his, axis=1)
            return los[rows, jl], his[rows, jh], jl, jh

        # the margin's data per kind of constraint (robots with and without lam, cone rows
        # bounding lam from below and above, cone rows without lam)
        nf, pos, neg = ~flat_g, c > 0, c < 0
        rob = (ga[:, nf], ga0[nf], aa[:, nf], aa0[:, nf], a0a0[nf], gg[nf])
        free_rob = (aa[:, flat_g], aa0[:, flat_g], a0a0[flat_g]) if flat_g.any() else None
        lo_rows = (-k[:, pos] / c[pos], -e[pos] / c[pos]) if pos.any() else None
        hi_rows = (-k[:, neg] / c[neg], -e[neg] / c[neg]) if neg.any() else None
        free_rows = (k[:, flat_c], e[flat_c]) if flat_c.any() else None

        def margin(sv, sel=slice(None)):
            """L(s) (module doc of this method) at scales sv of the directions ``sel``."""
            s2 = sv[:, None]
            g1, g0, q2, q1, q0, gn = rob
            b = s2 * g1[sel] + g0
            disc = b * b - gn * ((s2 * q2[sel] + 2.0 * q1[sel]) * s2 + q0 - 1.0)
            root = np.copysign(np.sqrt(np.abs(disc)), disc)
            lo = ((-b - root) / gn).max(axis=1, initial=-np.inf)
            hi = ((-b + root) / gn).min(axis=1, initial=np.inf)
            if lo_rows is not None:
                lo = np.maximum(lo, (s2 * lo_rows[0][sel] + lo_rows[1]).max(axis=1))
            if hi_rows is not None:
                hi = np.minimum(hi, (s2 * hi_rows[0][sel] + hi_rows[1]).min(axis=1))
            L = hi - lo
            if free_rob is not None:
                q2f, q1f, q0f = free_rob
                L = np.minimum(L, (1.0 - (s2 * q2f[sel] + 2.0 * q1f[sel]) * s2 - q0f).min(axis=1))
            if free_rows is not None:
                L = np.minimum(L, (s2 * free_rows[0][sel] + free_rows[1]).min(axis=1))
            return L

        s_lo = np.zeros(n)
        s_hi = 1.0 / np.maximum(np.sqrt(aa.max(axis=1)), 1e-300)
        L_lo = margin(s_lo)
        feasible = L_lo >= 0
        L_hi = np.full(n, -1.0)
        grow = feasible.copy()
        for _ in range(self.EXIT_DOUBLINGS):
            j = np.flatnonzero(grow)
            if not j.size:
                break
            L = margin(s_hi[j], j)
            up = L >= 0
            s_lo[j[up]], L_lo[j[up]] = s_hi[j[up]], L[up]
            L_hi[j[~up]] = L[~up]
            s_hi[j[up]] *= 2.0
            grow[j[~up]] = False
        unbounded = grow
        live = feasible & ~unbounded
        side = np.zeros(n, int)
        for _ in range(self.EXIT_STEPS):
            live &= s_hi - s_lo > 1e-13 * s_hi
            j = np.flatnonzero(live)
            if not j.size:
                break
            fl, fh = L_lo[j], L_hi[j]
            with np.errstate(all="ignore"):
                x = (s_lo[j] * fh - s_hi[j] * fl) / (fh - fl)
            x = np.where((x > s_lo[j]) & (x < s_hi[j]), x, 0.5 * (s_lo[j] + s_hi[j]))
            L = margin(x, j)
            ok = L >= 0
            # Illinois: halve the value kept at an end that stays twice in a row
            L_hi[j] = np.where(ok, np.where(side[j] == 1, 0.5 * fh, fh), L)
            L_lo[j] = np.where(ok, L, np.where(side[j] == -1, 0.5 * fl, fl))
            s_lo[j], s_hi[j] = np.where(ok, x, s_lo[j]), np.where(ok, s_hi[j], x)
            side[j] = np.where(ok, 1, -1)
            live[j[L == 0]] = False
        lo, hi, jl, jh = ends(s_lo)
        r = np.where(feasible, np.where(unbounded, np.inf, s_lo), 0.0)
        fin_lo, fin_hi = np.isfinite(lo), np.isfinite(hi)
        with np.errstate(invalid="ignore"):
            lam = np.where(fin_lo & fin_hi, 0.5 * (lo + hi), np.where(fin_lo, lo, np.where(fin_hi, hi, 0.0)))
        lam = np.where(feasible, lam, 0.0)
        q = m + c.size
        return r, lam, np.where(feasible, jl * q + jh, -1)

    def _solve_full(self, Uf: np.ndarray, a: np.ndarray, cu: np.ndarray):
        """The three exact steps of the module doc at feasible accelerations Uf (N, 3) with
        data a (N, nw), c_u (N, r): phase I, the interior point and its polish, and Clarabel
        (then the polish) for the rest. Returns lam (N, p), the piece code (N,) (-1: no
        solution found, UNKNOWN_SET: Clarabel's own), ok (N,) (False where Clarabel found
        none), and the polish's accepted active set as a bit code (N,) (-1 where not
        polished) with its multipliers (k, mu) (N, m + r) (0 off the set)."""
        n = Uf.shape[0]
        ok = np.ones(n, bool)
        lam, sig = self._interior_point(cu)
        inner = np.flatnonzero(sig > self.INTERIOR_RTOL * (1.0 + np.abs(cu).max(axis=1)))
        code = np.full(n, -1, dtype=np.int64)
        pset = np.full(n, -1, dtype=np.int64)
        mult = np.zeros((n, self.system.m + self.C.shape[0]))
        if inner.size:
            x, k0, thr, conv = self._ipm(a[inner], cu[inner])
            first = self._complementary_set(a[inner], cu[inner], x, k0)
            bits = 1 << np.arange(first.shape[1], dtype=np.int64)
            lam_p, polished = x[:, :self.p].copy(), np.zeros(inner.size, bool)
            code_p = np.full(inner.size, -1, dtype=np.int64)
            mult_p = np.zeros((inner.size, mult.shape[1]))
            if self.active_path is not None:     # the first set's Newton, compiled
                polished, z = self.active_path.polish(Uf[inner], a[inner], cu[inner], x, k0,
                                                      first)
                lam_p[polished], mult_p[polished] = z[polished, :self.p], z[polished, self.p + 1:]
                code_p[polished] = first[polished].astype(np.int64) @ bits
            rest = np.flatnonzero(~polished)     # the polish, from the same start
            if rest.size:
                lam_p[rest], polished[rest], code_p[rest], mult_p[rest] = self._polish(
                    a[inner[rest]], cu[inner[rest]], x[rest], k0[rest], thr[rest], first[rest])
            mult[inner] = mult_p
            # the piece code: the interior point's active set (one rule for every
            # converged direction, polished or not: a code that changed with the polish's
            # corrections next to a kink would make switches that are not there), else
            # the polish's; neither (rounding, a thin admissible set): Clarabel below
            lam[inner] = lam_p                   # x's lam where not polished
            code[inner] = np.where(conv, first.astype(np.int64) @ bits,
                                   np.where(polished, code_p, -1))
            pset[inner] = code_p
        # the rest (no interior, or the interior-point method did not converge):
        # Clarabel, then the same polish from its solution, whose slacks separate
        # the active set clearly (threshold 1e-5)
        rest = np.flatnonzero(code == -1)
        xs = np.zeros((rest.size, self.p + 1))
        for j, k in enumerate(rest):
            if self.has_bias:                   # at the point: min t directly
                sol = self._min_norm_one(a[k], cu[k])
                xs[j] = np.nan if sol is None else np.append(sol[1], sol[0])
                if sol is None:
                    ok[k] = False
                else:
                    lam[k] = sol[1]
                continue
            sk, lk = self._solve_one(Uf[k])
            xs[j] = np.append(lk / sk, 1.0 / sk) if sk > 0 else np.nan
            if sk > 0:
                lam[k] = lk / sk
            else:
                ok[k] = False
        good = np.all(np.isfinite(xs), axis=1)
        if good.any():
            r = rest[good]
            _, sr, lr = self._residuals(a[r], cu[r], xs[good])
            with np.errstate(all="ignore"):     # central-path multipliers at gap 1e-10 t
                tau = self.nu / (xs[good, -1] * 1e-10)
                k0 = np.hstack([1.0 / (tau[:, None] * sr), 1.0 / (tau[:, None] * lr)])
                lam_p, polished, code_p, mult[r] = self._polish(a[r], cu[r], xs[good], k0,
                                                                np.full(r.size, 1e-5))
            lam[r[polished]] = lam_p[polished]
            code[r] = np.where(polished, code_p, UNKNOWN_SET)  # the solver's own solution
            pset[r] = code_p
        return lam, code, ok, pset, mult

    def direction_order(self, U: np.ndarray) -> np.ndarray | None:
        """The directions U (N, 3) grouped by cube (common.cube_order), so that neighbouring
        directions, which start from the same anchors and learned anchors of the active-set
        path, are solved one after another and find those anchors' data in cache (1.00-1.20x
        on 2e4 random directions of three and four robots, bench/HISTORY.md); None without
        the active-set path or for fewer than ORDER_MIN directions. A direction's result
        depends on the order only through the learned anchors it starts from: the same to
        the certificate's tolerance."""
        if self.active_path is None or U.shape[0] < ORDER_MIN:
            return None
        return cube_order(U)

    def __call__(self, U: np.ndarray, *, details: bool = True) -> Selection:
        """t*(u) at accelerations U (N, 3), the forces and torques there with ``details``,
        and the active-set codes as piece keys (module doc). Without bias the active-set
        path (per_robot_active.py) solves most directions; the rest take
        :meth:`_solve_full`. The norm is max_i ||a_i + G_i lam|| at the solution's lam
        (:meth:`_residuals`' torques, whatever ``details``: radius and boundary agree to
        the last bit)."""
        s = self.system
        n = U.shape[0]
        piece = np.full(n, -1, dtype=np.int64)
        norm = np.full(n, np.inf)
        ok = self.feasible(U)
        idx = np.flatnonzero(ok)
        if idx.size:
            Uf = U if idx.size == n else U[idx]
            cu, a = Uf @ self.KF0.T, Uf @ self.A.T
            if self.has_bias:
                cu, a = cu + self.Kf0, a + self.a0
            if self.active_path is not None:     # lam 0 and code -1 where not done
                done, lam, code = self.active_path.solve(Uf, a, cu)
                todo = np.flatnonzero(~done)
            else:
                lam = np.zeros((idx.size, self.p))
                code = np.full(idx.size, -1, dtype=np.int64)
                todo = np.arange(idx.size)
            if todo.size:
                lam[todo], code[todo], ok_t, pset, mult = self._solve_full(Uf[todo], a[todo],
                                                                           cu[todo])
                ok[idx[todo[~ok_t]]] = False
                if self.active_path is not None:     # later directions near these start there
                    self.active_path.learn(Uf[todo], a[todo], cu[todo], lam[todo], pset, mult,
                                           ok_t)
            # max_i ||a_i + G_i lam|| in one compiled pass (the operations of
            # sqrt(max_i ((W * W) @ ind)_i), W = a + lam G^T, without their temporaries)
            out = norm if idx.size == n else np.empty(idx.size)
            pk.robot_norms(np.ascontiguousarray(a), np.ascontiguousarray(lam @ self.G.T),
                           self._offs, out)
            if self.torque_scale != 1.0:
                out /= self.torque_scale
            if idx.size != n:
                norm[idx] = out
            # the rest of the fallback's directions (no finite solution) are either
            # infeasible (ok False, key -1 below) or keep the fallback's own point
            piece[idx] = np.where(code == -1, UNKNOWN_SET, code)
        norm[~ok] = np.inf
        if not details:          # one smooth piece per active set; the label map is "opt"
            return self._selection(ok=ok, piece=piece, forces=None, torques=None, norm=norm)
        F = np.zeros((n, 2 * s.m))
        if idx.size:
            F[idx] = Uf @ self.F0.T + lam @ self.N.T
            if self.has_bias:
                F[idx] += self.f0
        F[~ok] = 0.0
        return self._selection(ok=ok, piece=piece, forces=F, torques=s.torques(U, F, offset=True),
                               norm=norm)
