"""The active-set path of the ``l2_per_robot`` cone program (m >= 3, no bias terms).

Notation of per_robot_conic.py: at an acceleration u the program is

    t*(u) = min t  s.t.  ||a_i + G_i lam|| <= t (i = 1..m),  C lam + c_u >= 0,

with a = A u and c_u = K F0 u linear in u, so t*(s u) = s t*(u) and lam*(s u) = s lam*(u)
for s > 0: only the direction u / |u| matters. Its optimum is a smooth function of u on each
region where one active set (T, A) is optimal (T the tight robots, A the active cone rows),
and there it solves the KKT equations of :meth:`ConicPerRobotSolver._kkt` in
z = (lam, t, k_T, mu_A). The regions are few (tens) and large, so instead of an interior
point per direction:

- anchors: the sphere of directions is cut into NZ x NPHI cells of equal area (z = u_3 / |u|
  in NZ equal bands, the azimuth atan2(u_2, u_1) in NPHI equal sectors); the centre of each
  cell is solved once per case by the exact path (ConicPerRobotSolver._solve_full: phase I,
  interior point, polish), giving its certified active set, its primal-dual solution z_a
  and, by the implicit function theorem on the KKT equations, dz/du there;
- learned anchors: every direction the exact path solves later, and every direction the
  rounds below certify only after its own cell's anchor failed (or by the nearest learned
  anchors or the corrections; its anchor set the constraints of nonzero multiplier, the set
  solved, and its slope 0: the slope's linear solves cost more than the attempts they
  saved), is kept as the anchor of its cell in each of two finer grids (LEARN_GRIDS:
  256 x 512 and 64 x 128 cells, the last one per cell), so that the volume's quadrature,
  which visits ordered and clustered directions, later chunks and later calls at nearby
  directions meet them again (a direction that needed several attempts once needs one
  there);
- rounds: a direction tries its learned anchors (the finer grid's first, if any), then its
  cell's anchor, then those of the neighbouring cells with other active sets (CANDIDATES
  in all), then the NEAREST_LEARNED nearest anchors the exact path left (a k-d tree), then up to
  CORRECTIONS corrections of its own anchor's set (drop the most negative multiplier, else
  add the most violated constraint). Each try takes the anchor's active set and its
  solution to first order, z_a + dz/du (u / |u| - u_a), scaled by |u| (lam and t by |u|,
  k by 1 / |u|, mu unchanged), and solves the set's equations in the compiled kernel of
  per_robot_kernels.py (attempt_rounds: one direction at a time, each trying its sources in
  the order above until one is certified, the learned grids' and the cells' anchors of a
  whole chunk in one call, the nearest learned anchors in a second; the sources themselves
  by direction_slots): a set with one tight robot in closed form
  (an equality-constrained least-squares problem, linear in u: :meth:`ActiveSetPath._single`),
  one with two by the root of a scalar rational function (the derivative of the concave
  dual in the weight theta between them, after diagonalising both robots' Hessians at
  once: :meth:`ActiveSetPath._pair`), a vertex (|T| >= 3, |T| + |A| = p + 1) by Newton's
  method on its primal equations (in the null space of its cone rows, |T| unknowns:
  :meth:`ActiveSetPath._vertex`) and one linear solve for the multipliers, any
  other by Newton's method on its KKT equations in the set's own unknowns (the
  constraints off the set held at zero multipliers; in the null space of its cone rows
  where they have full rank, :meth:`ActiveSetPath._null`, mu from the stationarity).
  Where a set's optimum is not unique (a face of optimal lam), lam keeps the start's
  component along the face; where that breaks another constraint it is moved on the face
  to the nearest point that keeps the cone rows, else to the least torque of the other
  robots
  (ConicPerRobotSolver._recentre, compiled as per_robot_kernels._recentre, inside the same
  call: a face's data are built on its first use, and the directions that needed it run
  again, with the same attempts). A result
  counts only where the primal-dual certificate holds (ConicPerRobotSolver._certify:
  primal and dual feasible, stationary, zero gap, to POLISH_TOL = 1e-11 relative);
- what is not certified goes to the exact path (and is learned); there, the first active
  set of the polish (the interior point's complementary set) is solved by the same kernel
  from the interior point (:meth:`ActiveSetPath.polish`), the numpy polish corrects the
  rest.

The piece key of a certified direction is the bit code (bit i robot i, bit m + j row j) of
the constraints whose multiplier exceeds POSITIVE (the strictly active set; the interior
point's complementary set wherever complementarity is strict), a function of the optimum
alone: which anchor started the direction does not change it (nor t, to the certificate's
tolerance), so radii and keys do not depend on what was evaluated before.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np
from scipy.spatial import cKDTree

from pipeline.mechanics import conic
from pipeline.mechanics.exact import per_robot_kernels as pk
from pipeline.mechanics.exact.common import row_norms

#: anchor cells: bands of equal area in u_3 / |u| and sectors in azimuth
NZ, NPHI = 16, 32
#: the grids of learned anchors (solutions of the exact path, the last one per cell),
#: finest first, and the pool size beyond which anchors no cell holds are dropped
LEARN_GRIDS = ((256, 512), (64, 128))
LEARN_POOL = 1 << 16
#: certified directions (their own cell's anchor failed) are learned once this many wait
LEARN_BATCH = 32
#: anchors (with distinct active sets) tried per direction: its cell's, then neighbours'
CANDIDATES = 4
#: learned anchors (nearest first) tried where the grids' and the cells' anchors fail
NEAREST_LEARNED = 3
#: corrections of the own anchor's set (one constraint dropped or added) per direction
CORRECTIONS = 2
#: a multiplier above this is strictly active (piece key)
POSITIVE = 1e-9
#: steps of the two-robot closed form's root in theta (Newton's check on the full KKT follows)
PAIR_STEPS = 10
#: Newton stops a row once its KKT residual is below this fraction of the certificate's
#: tolerance (the certificate decides; 1e-2 took a step more on many rows: 15 % more time)
NEWTON_RTOL = 0.25
#: one-robot sets certified from their affine form (per_robot_kernels._single_verdict)
#: instead of the full KKT residual (set per table row when the row is built)
FAST_SINGLE = True


def lp_bases(M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The bases of the LP max y_last s.t. M y >= beta (M (k, e)): every set of e rows with
    |det M_B| > 1e-12, as indices (B, e) and the inverses M_B^{-1} (B, e, e)."""
    k, e = M.shape
    bases = [list(B) for B in combinations(range(k), e) if abs(np.linalg.det(M[list(B)])) > 1e-12]
    idx = np.array(bases, dtype=int).reshape(-1, e)
    return idx, (np.linalg.inv(M[idx]) if bases else np.zeros((0, e, e)))


def lp_vertex_max(M: np.ndarray, bases: np.ndarray, inv: np.ndarray, beta: np.ndarray,
                  tol: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """max y_last s.t. M y >= beta (a bounded LP in y (e,), M (k, e)) at N right-hand sides
    beta (N, k), by enumerating the vertices y = M_B^{-1} beta_B of the bases of
    :func:`lp_bases`: (y (N, e), value (N,)), value -inf where no vertex is feasible (M y >=
    beta - tol, tol (N,)), in the compiled kernel per_robot_kernels.lp_vertex_max."""
    n, e = beta.shape[0], M.shape[1]
    best = np.empty(n)
    y = np.empty((n, e))
    f = lambda x: np.ascontiguousarray(x, dtype=float)
    pk.lp_vertex_max(f(M), np.ascontiguousarray(bases, dtype=np.int64), f(inv).reshape(-1, e, e),
                     f(beta), f(tol), y, best)
    return y, best


def cell_of(U: np.ndarray, nz: int = NZ, nphi: int = NPHI) -> np.ndarray:
    """Cell index (N,) in [0, nz nphi) of directions U (N, 3) (any nonzero length): band
    floor((u_3 / |u| + 1) nz / 2), sector floor(atan2(u_2, u_1) nphi / (2 pi)) mod nphi,
    index band * nphi + sector."""
    return cells_of(U, ((nz, nphi),))[0]


def cells_of(U: np.ndarray, grids) -> list:
    """:func:`cell_of` of directions U (N, 3) in each grid (nz, nphi) of ``grids``, from one
    u_3 / |u| and one azimuth."""
    z = U[:, 2] / np.linalg.norm(U, axis=1)
    phi = np.arctan2(U[:, 1], U[:, 0])
    out = []
    for nz, nphi in grids:
        band = np.clip(np.floor((z + 1.0) * (0.5 * nz)).astype(np.int64), 0, nz - 1)
        sector = np.floor(phi * (nphi / (2.0 * np.pi))).astype(np.int64)
        out.append(band * nphi + np.mod(sector, nphi))
    return out


def cell_centres(nz: int = NZ, nphi: int = NPHI) -> np.ndarray:
    """Unit direction (nz nphi, 3) at the centre of each cell of :func:`cell_of` (mid band
    in u_3, mid sector in azimuth)."""
    band, sector = np.divmod(np.arange(nz * nphi), nphi)
    z = -1.0 + (band + 0.5) * (2.0 / nz)
    phi = (sector + 0.5) * (2.0 * np.pi / nphi)
    rho = np.sqrt(1.0 - z * z)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


class ActiveSetPath:
    """The anchors of one solver (computed on the first call) and the certified Newton
    solve of directions from them (module doc). ``stats``: counts of the last call (n,
    certified, rest)."""

    def __init__(self, solver):
        self.solver = solver
        self._anchors = None
        self._cand = None
        self._learned = None
        self._singles: dict = {}
        self._sets: dict = {}
        self._pairs: dict = {}
        self._nulls: dict = {}
        self._table = None               # the compiled kernel's set table (_table_rows)
        self._table_row: dict = {}       # set code -> its row there
        self._table_code: list = []      # and back
        self._anchor_rows = None         # the anchors' rows there
        self._pool_tree = None           # a k-d tree of the exact path's learned anchors
        self._tree_rows = np.zeros(0, np.int64)  # their rows of the pool
        self._hard: list = []            # certified directions still to learn (LEARN_BATCH)
        self._subsets = dict(n=0, k=np.zeros(0, np.int64), S=np.zeros((0, solver.p), np.int64),
                             K=np.zeros((0, solver.p + solver.C.shape[0],
                                         solver.p + solver.C.shape[0])))
        # the rows of robot i's torques in w: starts[i]:starts[i + 1]
        self._starts = np.array([sl.start for sl in solver.slices] + [solver.slices[-1].stop],
                                dtype=np.int64)
        self.stats: dict = {}

    def _anchor_data(self, D, a, cu, lam, pset, mult, ok, slopes: bool = True):
        """Anchors from exact solutions at unit directions D (N, 3) (data a, c_u; lam (N, p),
        the polished set's bit code pset (N,) (-1: none), its multipliers (N, m + r), ok
        (N,)): (usable (N,), active set (N, m + r) bool, z = (lam, t, k, mu) (N, q), dz/du
        (N, q, 3) by :meth:`_slope`, 0 without ``slopes``)."""
        sv = self.solver
        q = sv.system.m + sv.C.shape[0]
        _, s, _ = sv._residuals(a, cu, np.hstack([lam, np.zeros((lam.shape[0], 1))]))
        usable = ok & (pset >= 0)
        active = (pset[:, None] >> np.arange(q)) & 1 == 1
        t = np.sqrt(np.maximum(-s.min(axis=1, initial=0.0), 0.0))        # max_i ||w_i||
        z = np.hstack([lam, t[:, None], mult])
        slope = np.zeros(z.shape + (3,))
        u = np.flatnonzero(usable)
        if u.size and slopes:
            slope[u] = self._slope(D[u], z[u], active[u])
        return usable, active & usable[:, None], z, slope

    def anchors(self):
        """(usable (S,), active set (S, m + r) bool, directions (S, 3), z = (lam, t, k, mu)
        (S, q), dz/du (S, q, 3)) at the cell centres (computed on the first call); usable
        where the exact path certified an active set."""
        if self._anchors is None:
            sv = self.solver
            D = cell_centres()
            q = sv.system.m + sv.C.shape[0]
            usable = np.zeros(D.shape[0], bool)
            active = np.zeros((D.shape[0], q), bool)
            z = np.zeros((D.shape[0], sv.p + 1 + q))
            slope = np.zeros(z.shape + (3,))
            f = np.flatnonzero(sv.feasible(D))
            if f.size:
                Df = D[f]
                a, cu = Df @ sv.A.T, Df @ sv.KF0.T
                lf, _, okf, pset, mf = sv._solve_full(Df, a, cu)
                usable[f], active[f], z[f], slope[f] = self._anchor_data(Df, a, cu, lf, pset,
                                                                         mf, okf)
            self._anchors = (usable, active, D, z, slope)
            self._learned = dict(n=0, set=np.zeros((0, q), bool), u=np.zeros((0, 3)),
                                 row=np.zeros(0, np.int64), exact=np.zeros(0, bool),
                                 z=np.zeros((0,) + z.shape[1:]),
                                 slope=np.zeros((0,) + slope.shape[1:]),
                                 # int32: the finest grid's random look-ups (one per
                                 # direction) miss the cache less at half the size
                                 grids=[np.full(nz * nphi, -1, dtype=np.int32)
                                        for nz, nphi in LEARN_GRIDS])
        return self._anchors

    def learn(self, U, a, cu, lam, pset, mult, ok, exact: bool = True):
        """Keep exact solutions of the exact path (at directions U (N, 3), any length, with
        their data, lam (N, p), polished set codes pset (N,), multipliers (N, m + r), ok
        (N,)) as learned anchors: appended to a pool, and the anchor of their cell of each
        learning grid (LEARN_GRIDS, the last one per cell): later directions in those cells
        try them first. The pool keeps only the anchors some cell holds once it outgrows
        LEARN_POOL. Without ``exact`` (directions the active path certified: ActiveSetPath.
        solve) their slopes are 0 (a start from the scaled solution itself: its slope cost
        more than the attempts it saved) and the nearest-anchor round leaves them out."""
        self.anchors()
        sc = np.linalg.norm(U, axis=1)
        m = self.solver.system.m
        mult = mult.copy()
        mult[:, :m] *= sc[:, None]
        usable, active, z, slope = self._anchor_data(U / sc[:, None], a / sc[:, None],
                                                     cu / sc[:, None], lam / sc[:, None],
                                                     pset, mult, ok, slopes=exact)
        u = np.flatnonzero(usable)
        if not u.size:
            return
        L = self._learned
        n0 = L["n"]
        if n0 + u.size > LEARN_POOL:                    # keep what a cell still holds
            keep = np.unique(np.concatenate([g[g >= 0] for g in L["grids"]]))
            new_of = np.full(n0, -1, dtype=np.int64)
            new_of[keep] = np.arange(keep.size)
            for key in ("set", "u", "z", "slope", "row", "exact"):
                L[key][:keep.size] = L[key][keep]
            self._pool_tree = None                      # its indices are the old ones
            L["grids"] = [np.where(g >= 0, new_of[np.maximum(g, 0)], -1).astype(np.int32)
                          for g in L["grids"]]
            n0 = L["n"] = keep.size
        if n0 + u.size > L["u"].shape[0]:               # capacity
            cap = max(256, 2 * (n0 + u.size))
            for key in ("set", "u", "z", "slope", "row", "exact"):
                grown = np.zeros((cap,) + L[key].shape[1:], dtype=L[key].dtype)
                grown[:n0] = L[key][:n0]
                L[key] = grown
        rows = np.arange(n0, n0 + u.size)
        L["set"][rows], L["u"][rows] = active[u], U[u] / sc[u, None]
        L["z"][rows], L["slope"][rows] = z[u], slope[u]
        L["row"][rows] = self._table_rows(active[u].astype(np.int64)
                                          @ (1 << np.arange(active.shape[1], dtype=np.int64)))
        L["exact"][rows] = exact
        L["n"] = n0 + u.size
        for grid, cells in zip(L["grids"], cells_of(U[u], LEARN_GRIDS)):
            grid[cells] = rows

    def _slope(self, D: np.ndarray, z: np.ndarray, active: np.ndarray) -> np.ndarray:
        """dz/du (N, q, 3) of the solutions z (N, q) at directions D (N, 3) for their active
        sets ``active`` (N, m + r), by the implicit function theorem on :meth:`_kkt`:
        J dz = -dF/du du, with dF/du = (2 sum_T k_i G_i^T A_i, 0, -2 w_i^T A_i (i in T),
        K F0_j (j in A)) (0 on the rows off the set). Rows with a singular J get 0."""
        sv = self.solver
        p, m = sv.p, sv.system.m
        d = p + 1
        tight, act = active[:, :m], active[:, m:]
        codes = active.astype(np.int64) @ (1 << np.arange(active.shape[1], dtype=np.int64))
        rows = self._table_rows(codes)
        free = self._table["free"][rows] if codes.size else np.zeros((0, p, p))
        a, cu = D @ sv.A.T, D @ sv.KF0.T
        _, J, _, _ = self._kkt(a, cu, z, tight, act, free)
        W = a + z[:, :p] @ sv.G.T
        dF = np.zeros(z.shape + (3,))
        k = z[:, d:d + m]
        for i, sl in enumerate(sv.slices):
            GA = sv.G[sl].T @ sv.A[sl]                                  # (p, 3)
            dF[:, :p] += 2.0 * k[:, i, None, None] * GA[None]
            dF[:, d + i] = np.where(tight[:, i, None], -2.0 * W[:, sl] @ sv.A[sl], 0.0)
        dF[:, d + m:] = np.where(act[..., None], sv.KF0[None], 0.0)
        out = -conic.solve_batched(J, dF)               # the three columns of du at once
        return np.where(np.isfinite(out), out, 0.0)

    def candidates(self) -> np.ndarray:
        """(S, CANDIDATES) anchor indices to try per cell, -1 past the end: the cell's own
        anchor, then those of the 3 x 3 neighbouring cells (bands clipped, sectors wrapped)
        whose active set differs from every earlier one, nearest first (by the angle between
        the cell centres). Only usable anchors."""
        if self._cand is None:
            usable, active = self.anchors()[:2]
            q = active.shape[1]
            code = active.astype(np.int64) @ (1 << np.arange(q, dtype=np.int64))
            D = cell_centres()
            out = np.full((D.shape[0], CANDIDATES), -1, dtype=np.int64)
            for c in range(D.shape[0]):
                b, s = divmod(c, NPHI)
                nb = [bb * NPHI + (s + ds) % NPHI for bb in range(max(b - 1, 0), min(b + 2, NZ))
                      for ds in (-1, 0, 1)]
                nb = sorted(nb, key=lambda j: (j != c, -float(D[j] @ D[c])))
                seen, k = set(), 0
                for j in nb:
                    if usable[j] and code[j] not in seen and k < CANDIDATES:
                        out[c, k] = j
                        seen.add(code[j])
                        k += 1
            self._cand = out
        return self._cand

    def _kkt(self, a, cu, z, tight, act, free, *, jacobian: bool = True):
        """The KKT equations of ConicPerRobotSolver._kkt for a different active set per row,
        in the full unknowns z = (lam (p), t, k (m), mu (r)) (N, q), q = p + 1 + m + r, the
        constraints off the set held by k_i = 0 (robot i not in ``tight`` (N, m)) and
        mu_j = 0 (row j not in ``act`` (N, r)); ``free`` (N, p, p) the set's V V^T
        (ConicPerRobotSolver._free_proj) added to the lam block. Returns (residual (N, q),
        Jacobian (N, q, q) or None, the slacks s = t^2 - ||w_i||^2 (N, m), l = c_u + C lam
        (N, r))."""
        sv = self.solver
        p, m = sv.p, sv.system.m
        d = p + 1
        n, q = z.shape
        t, k, mu = z[:, p], z[:, d:d + m], z[:, d + m:]
        W, s, lrow = self._slacks(a, cu, z)
        gw = np.stack([W[:, sl] @ sv.G[sl] for sl in sv.slices], axis=1)   # (N, m, p)
        res = np.empty((n, q))
        res[:, :p] = 2.0 * np.einsum("nk,nkp->np", k, gw) - mu @ sv.C
        res[:, p] = 1.0 - 2.0 * t * k.sum(axis=1)
        res[:, d:d + m] = np.where(tight, s, k)
        res[:, d + m:] = np.where(act, lrow, mu)
        if not jacobian:
            return res, None, s, lrow
        J = np.zeros((n, q, q))
        J[:, :p, :p] = 2.0 * np.einsum("nk,kpq->npq", k, sv.GtG) + free
        J[:, :p, d:d + m] = 2.0 * gw.transpose(0, 2, 1)
        J[:, :p, d + m:] = -sv.C.T[None]
        J[:, p, p] = -2.0 * k.sum(axis=1)
        J[:, p, d:d + m] = -2.0 * t[:, None]
        J[:, d:d + m, :p] = np.where(tight[..., None], -2.0 * gw, 0.0)
        J[:, d:d + m, p] = np.where(tight, 2.0 * t[:, None], 0.0)
        rm = np.arange(d, d + m)
        J[:, rm, rm] = np.where(tight, 0.0, 1.0)
        J[:, d + m:, :p] = np.where(act[..., None], sv.C[None], 0.0)
        rr = np.arange(d + m, q)
        J[:, rr, rr] = np.where(act, 0.0, 1.0)
        return res, J, s, lrow

    def _slacks(self, a, cu, z):
        """W = a + lam G^T (N, nw) and :meth:`_kkt`'s slacks s = t^2 - ||w_i||^2 (N, m), l =
        c_u + C lam (N, r) at z = (lam, t, ...) (N, q): all the corrections use of it."""
        sv = self.solver
        lam, t = z[:, :sv.p], z[:, sv.p]
        W = a + lam @ sv.G.T
        return W, (t * t)[:, None] - (W * W) @ sv.ind, cu + lam @ sv.C.T

    def _set_info(self, code: int):
        """(T, A, V V^T (:meth:`ConicPerRobotSolver._free_proj`), :meth:`_single`,
        :meth:`_pair`) of the active set with bit code ``code``, cached per code."""
        out = self._sets.get(code)
        if out is None:
            m = self.solver.system.m
            q = m + self.solver.C.shape[0]
            on = np.flatnonzero((code >> np.arange(q)) & 1)
            T, A = on[on < m], on[on >= m] - m
            out = self._sets[code] = (T, A, self.solver._free_proj(T, A), self._single(T, A),
                                      self._pair(T, A))
        return out

    def _single(self, T: np.ndarray, A: np.ndarray):
        """For a set with one tight robot i (T = (i,)), the closed form of its optimum:
        lam and t minimise ||a_i + G_i lam|| s.t. C_A lam + c_A = 0, an equality-constrained
        least-squares problem whose KKT system

            [[G_i^T G_i, C_A^T], [C_A, 0]] (lam, nu) = (-G_i^T A_i u, -K F0_A u)

        is linear in u: (lam, nu) = (Lam u, Nu u) by its pseudo-inverse (the least-norm
        lam where the optimum is not unique). Then t = ||w_i||, k_i = 1 / (2 t) and
        mu_A = -nu / t (stationarity 2 k_i G_i^T w_i = C_A^T mu). Returns (Lam (p, 3), Nu
        (r, 3), 0 off A), or None where |T| != 1. Cached per set."""
        key = (tuple(int(i) for i in T), tuple(int(j) for j in A))
        if key not in self._singles:
            out = None
            if T.size == 1:
                sv = self.solver
                sl = sv.slices[int(T[0])]
                Gi, CA = sv.G[sl], sv.C[A]
                M = np.block([[Gi.T @ Gi, CA.T], [CA, np.zeros((A.size, A.size))]])
                rhs = np.vstack([-Gi.T @ sv.A[sl], -sv.KF0[A]])
                sol = np.linalg.pinv(M, rcond=1e-10) @ rhs
                Nu = np.zeros((sv.C.shape[0], 3))
                Nu[A] = sol[sv.p:]
                out = (sol[:sv.p], Nu)
            self._singles[key] = out
        return self._singles[key]

    def _single_form(self, T: np.ndarray, A: np.ndarray, Lam: np.ndarray, Nu: np.ndarray):
        """The certificate of a one-robot set (T = (i,), :meth:`_single`'s Lam, Nu) as an
        affine map of (u, v): at lam = Lam u + V v (V (p, f) the set's free directions,
        ConicPerRobotSolver._free; v = V^T lam_0 the start's coordinates along them), with
        k_i = 1 / (2 t), mu = -Nu u / t,

            lam               = Lam u + V v,
            w = a + G lam     = (A + G Lam) u + G V v,                      (every robot)
            c_u + C lam       = (K F0 + C Lam) u + C V v,                   (every row)
            t (2 k_i G_i^T w_i - C^T mu) = (G_i^T (A_i + G_i Lam) + C^T Nu) u + G_i^T G_i V v,

        (a = A u and c_u = K F0 u: the path runs without bias), so that the kernel's one
        matrix-vector product gives every quantity of the certificate
        (per_robot_kernels._single_verdict). Returns (Sform (2 p + nw + r, 3 + p): the rows
        lam, w, c_u + C lam, t * stationarity; the columns u, then v zero-padded to p;
        Sfree (p, p): V zero-padded)."""
        sv = self.solver
        p, nw, r = sv.p, sv.G.shape[0], sv.C.shape[0]
        sl = sv.slices[int(T[0])]
        V = sv._free(T, A)[0]
        f = V.shape[1]
        GV, Gi = sv.G @ V, sv.G[sl]
        B = sv.A + sv.G @ Lam
        form = np.zeros((2 * p + nw + r, 3 + p))
        blocks = ((Lam, V), (B, GV), (sv.KF0 + sv.C @ Lam, sv.C @ V),
                  (Gi.T @ B[sl] + sv.C.T @ Nu, Gi.T @ GV[sl]))
        k = 0
        for Mu, Mv in blocks:
            form[k:k + Mu.shape[0], :3] = Mu
            form[k:k + Mu.shape[0], 3:3 + f] = Mv
            k += Mu.shape[0]
        free = np.zeros((p, p))
        free[:, :f] = V
        return form, free

    def _pair(self, T: np.ndarray, A: np.ndarray):
        """For a set with two tight robots i, j (T = (i, j)), the data of the closed form
        of :meth:`_pair_solve`. With lam = L u + Z eta (C_A L = -K F0_A, Z an orthonormal
        basis of null(C_A) without the free directions V of ConicPerRobotSolver._free),
        w_r = B_r u + G_r Z eta (B_r = A_r + G_r L), the minimax is the dual
        max_theta g(theta), g = min_eta theta ||w_i||^2 + (1 - theta) ||w_j||^2, concave
        with g' = ||w_i||^2 - ||w_j||^2. H_r = Z^T G_r^T G_r Z are diagonalised together,
        X^T H_i X = diag(alpha), X^T H_j X = diag(1 - alpha) (Cholesky of H_i + H_j, then
        an eigendecomposition), so that with y_r = X^T Z^T G_r^T B_r u the minimiser is
        xi = X^-1 eta = -(theta y_i + (1 - theta) y_j) / (theta alpha + (1 - theta)(1 - alpha))
        and ||w_r||^2 = ||B_r u||^2 + 2 y_r . xi + xi . diag(alpha or 1 - alpha) xi, all
        in O(dim eta) per direction. Returns (i, j, alpha (e,), Y_i, Y_j (e, 3), the Gram
        matrices B_r^T B_r (3, 3), L (p, 3), Z X (p, e), pinv(C_A^T) (|A|, p)), or None
        where |T| != 2 or H_i + H_j is singular. Cached per set."""
        key = (tuple(int(i) for i in T), tuple(int(j) for j in A))
        if key not in self._pairs:
            out = None
            sv = self.solver
            if T.size == 2:
                i, j = int(T[0]), int(T[1])
                CA = sv.C[A]
                L = -np.linalg.pinv(CA, rcond=1e-10) @ sv.KF0[A] if A.size else np.zeros((sv.p, 3))
                V = sv._free(T, A)[0]
                M = np.vstack([CA, V.T])
                _, svals, vt = np.linalg.svd(M) if M.shape[0] else (None, np.zeros(0), np.eye(sv.p))
                rank = int(np.sum(svals > 1e-10 * max(float(svals.max(initial=0.0)), 1e-300)))
                Z = vt[rank:].T
                si, sj = sv.slices[i], sv.slices[j]
                GZi, GZj = sv.G[si] @ Z, sv.G[sj] @ Z
                Hi, Hj = GZi.T @ GZi, GZj.T @ GZj
                try:
                    R = np.linalg.cholesky(Hi + Hj).T                      # Hi + Hj = R^T R
                    Rinv = np.linalg.inv(R)
                    alpha, Q = np.linalg.eigh(Rinv.T @ Hi @ Rinv)
                    X = Rinv @ Q
                    Bi, Bj = sv.A[si] + sv.G[si] @ L, sv.A[sj] + sv.G[sj] @ L
                    out = (i, j, np.clip(alpha, 0.0, 1.0), X.T @ GZi.T @ Bi, X.T @ GZj.T @ Bj,
                           Bi.T @ Bi, Bj.T @ Bj, L, Z @ X,
                           np.linalg.pinv(CA.T, rcond=1e-10) if A.size else np.zeros((0, sv.p)))
                except np.linalg.LinAlgError:
                    out = None
            self._pairs[key] = out
        return self._pairs[key]

    def _null(self, T: np.ndarray, A: np.ndarray):
        """For a set with at least one tight robot whose cone rows C_A have full row rank,
        the data of Newton's method in the null space of C_A: lam = L u + Z eta (C_A L =
        -K F0_A, Z an orthonormal basis of null(C_A), dim eta = p - |A|), on which the cone
        rows hold exactly. Returns (L (p, 3), Z (p, e), G Z (nw, e), G L (nw, 3),
        pinv(C_A^T) (|A|, p), for mu from the stationarity, Z^T V V^T Z (e, e), the free
        directions of :meth:`ConicPerRobotSolver._free` in eta), or None (no tight robot,
        C_A rank-deficient). Cached per set."""
        key = (tuple(int(i) for i in T), tuple(int(j) for j in A))
        if key not in self._nulls:
            sv = self.solver
            p = sv.p
            out = None
            CA = sv.C[A]
            if A.size:
                _, svals, vt = np.linalg.svd(CA)
                full = svals.min() > 1e-10 * svals.max()
                Z, L = vt[A.size:].T, -np.linalg.pinv(CA) @ sv.KF0[A]
            else:
                full, Z, L = True, np.eye(p), np.zeros((p, 3))
            if T.size and full:
                out = (L, Z, sv.G @ Z, sv.G @ L,
                       np.linalg.pinv(CA.T) if A.size else np.zeros((0, p)),
                       Z.T @ sv._free_proj(T, A) @ Z)
            self._nulls[key] = out
        return self._nulls[key]

    def _vertex(self, T: np.ndarray, A: np.ndarray):
        """For a vertex set (|T| >= 3 tight robots, |T| + |A| = p + 1 equations in (lam, t))
        whose cone rows C_A have full row rank and whose optimum is unique, :meth:`_null`'s
        data: Newton's method on the |T| equations t^2 = ||w_i||^2 in (eta, t), dim eta =
        |T| - 1, w = (A + G L) u + G Z eta; None for any other set."""
        sv = self.solver
        if T.size < 3 or T.size + A.size != sv.p + 1 or sv._free(T, A)[0].shape[1]:
            return None
        return self._null(T, A)

    def _table_rows(self, code: np.ndarray) -> np.ndarray:
        """The rows (N,) of the compiled kernel's set table (:attr:`_table`) of the active
        sets with bit codes ``code`` (N,), adding the sets not in it yet: kind (SINGLE,
        PAIR: closed forms of :meth:`_single`, :meth:`_pair`; else GENERAL), V V^T, the
        single form's robot, Lam, Nu and the pair's data, zero-padded to p (dim eta) and r
        (|A|)."""
        sets, inv = np.unique(code, return_inverse=True)
        new = [int(c) for c in sets if int(c) not in self._table_row]
        if new:
            sv = self.solver
            p, r = sv.p, sv.C.shape[0]
            n0 = len(self._table_row)
            size = n0 + len(new)
            t = self._table
            if t is None or t["kind"].shape[0] < size:
                cap = max(64, 2 * size)
                nw = sv.G.shape[0]
                shapes = dict(kind=(), free=(p, p), robot=(), Lam=(p, 3), Nu=(r, 3), pi=(),
                              pj=(), pe=(), alpha=(p,), Yi=(p, 3), Yj=(p, 3), BBi=(3, 3),
                              BBj=(3, 3), Lp=(p, 3), ZX=(p, p), nA=(), Aidx=(r,), Pmu=(r, p),
                              fdim=(), face=(), Vp=(p, p), HG=(nw, p), other=(nw,), nrow=(),
                              rowidx=(r,), CVr=(r, p), sub_start=(2,), sub_count=(2,),
                              GZ=(nw, p), GL=(nw, 3), Fz=(p, p), Sform=(2 * p + nw + r, 3 + p),
                              Sfree=(p, p), sfast=())
                ints = {"Aidx", "rowidx", "sub_start", "sub_count"}
                grown = {k: np.zeros((cap,) + sh, dtype=bool if k in ("other", "sfast")
                                     else np.int64
                                     if sh == () or k in ints else float)
                         for k, sh in shapes.items()}
                if t is not None:
                    for k in grown:
                        grown[k][:n0] = t[k][:n0]
                t = self._table = grown
            for row, c in enumerate(new, start=n0):
                T, A, free, single, pair = self._set_info(c)
                t["free"][row] = free
                t["fdim"][row] = sv._free(T, A)[0].shape[1]
                if single is not None:
                    t["kind"][row] = pk.SINGLE
                    t["robot"][row] = T[0]
                    t["Lam"][row], t["Nu"][row] = single
                    t["Sform"][row], t["Sfree"][row] = self._single_form(T, A, *single)
                    t["sfast"][row] = FAST_SINGLE
                elif pair is not None:
                    i, j, al, Yi, Yj, BBi, BBj, L, ZX, Pmu = pair
                    e = al.size
                    t["kind"][row] = pk.PAIR
                    t["pi"][row], t["pj"][row], t["pe"][row] = i, j, e
                    t["alpha"][row, :e], t["Yi"][row, :e], t["Yj"][row, :e] = al, Yi, Yj
                    t["BBi"][row], t["BBj"][row], t["Lp"][row] = BBi, BBj, L
                    t["ZX"][row, :, :e] = ZX
                    t["nA"][row] = A.size
                    t["Aidx"][row, :A.size] = A
                    t["Pmu"][row, :A.size] = Pmu
                elif (null := self._null(T, A)) is not None:
                    L, Z, GZ, GL, Pmu, Fz = null
                    e = Z.shape[1]
                    t["kind"][row] = pk.VERTEX if self._vertex(T, A) is not None else pk.NULL
                    t["pe"][row] = e
                    t["Lp"][row], t["ZX"][row, :, :e] = L, Z
                    t["GZ"][row, :, :e], t["GL"][row] = GZ, GL
                    t["Fz"][row, :e, :e] = Fz
                    t["nA"][row] = A.size
                    t["Aidx"][row, :A.size] = A
                    t["Pmu"][row, :A.size] = Pmu
                else:
                    t["kind"][row] = pk.GENERAL
                self._table_row[c] = row
                self._table_code.append(c)
        rows = np.array([self._table_row[int(c)] for c in sets], dtype=np.int64)
        return rows[inv.reshape(-1)]

    def _face_data(self, row: int) -> None:
        """The data of ConicPerRobotSolver._face_qp (the face QP of a set whose optimum is
        not unique) in the kernel's table row ``row`` and the subset arrays
        (:attr:`_subsets`: per subset its size k, its rows S (positions among the set's
        moved rows) and its KKT inverse), built on the first use."""
        t = self._table
        if t["face"][row]:
            return
        sv = self.solver
        p, r = sv.p, sv.C.shape[0]
        T, A = self._set_info(self._table_code[row])[:2]
        V = sv._free(T, A)[0]
        f = V.shape[1]
        other, rws, CVr, objectives = sv._face_qp(T, A)
        t["Vp"][row, :, :f] = V
        t["HG"][row, :, :f] = np.where(other[:, None], sv.G @ V, 0.0)
        t["other"][row] = other
        t["nrow"][row] = rws.size
        t["rowidx"][row, :rws.size] = rws
        t["CVr"][row, :rws.size, :f] = CVr
        sub = self._subsets
        for o, name in enumerate(("closest", "torque")):
            groups = objectives[name][1]
            count = sum(S.shape[0] for S, _ in groups)
            n0 = sub["n"]
            if n0 + count > sub["k"].shape[0]:
                cap = max(256, 2 * (n0 + count))
                for key, shape in (("k", ()), ("S", (p,)), ("K", (p + r, p + r))):
                    grown = np.zeros((cap,) + shape, dtype=sub[key].dtype)
                    grown[:n0] = sub[key][:n0]
                    sub[key] = grown
            k0 = n0
            for S, Kf in groups:
                nk, k = S.shape
                sub["k"][k0:k0 + nk] = k
                sub["S"][k0:k0 + nk, :k] = S
                sub["K"][k0:k0 + nk, :f + k, :f + k] = Kf
                k0 += nk
            t["sub_start"][row, o], t["sub_count"][row, o] = n0, count
            sub["n"] = n0 + count
        t["face"][row] = True

    def _tab(self) -> tuple:
        """The set table's arrays in the order of per_robot_kernels._attempt's ``tab``."""
        t = self._table
        return tuple(t[k] for k in ("kind", "free", "robot", "Lam", "Nu", "pi", "pj", "pe",
                                    "alpha", "Yi", "Yj", "BBi", "BBj", "Lp", "ZX", "nA", "Aidx",
                                    "Pmu", "GZ", "GL", "Fz", "Sform", "Sfree", "sfast"))

    def _face(self) -> tuple:
        """The face data (table and subsets) in the order of per_robot_kernels._recentre's
        ``face``, then the table's built flags (per_robot_kernels.attempt_rounds)."""
        t, sub = self._table, self._subsets
        return (t["fdim"], t["Vp"], t["HG"], t["other"], t["nrow"], t["rowidx"], t["CVr"],
                t["sub_start"], t["sub_count"], sub["k"], sub["S"], sub["K"], t["face"])

    def _rounds(self, U, a, cu, rows, slots, npool, pool, anchors, z=None):
        """The compiled attempts (per_robot_kernels.attempt_rounds) at the directions rows
        (n,) of U (N, 3) with data a, c_u: row n tries the sources slots[n] (n, k) (-1: none)
        in order, the first npool of them from ``pool``, the rest from ``anchors`` (each =
        (directions (S, 3), z (S, q), dz/du (S, q, 3), active sets (S, m + r) bool, set-table
        rows (S,))), from each source's solution to first order in the direction, or from z
        (n, q) where given. The faces of optima that an attempt needs are built here
        (:meth:`_face_data`, once per set) and its row run again. Returns (z (n, q): the
        certified attempt's, else the last one's; certified (n,); the certified attempt's piece
        code (n,) (-1: none); zfirst (n, q), first (n,): the failed attempt of slot npool)."""
        sv = self.solver
        n = rows.size
        q = (z if z is not None else pool[1]).shape[1]
        predict = z is None
        if self._table is None:     # no active set known yet (no usable anchor, nothing
            # learned: every cell centre infeasible), so no source to try
            return (np.zeros((n, q)), np.zeros(n, bool), np.full(n, -1, np.int64),
                    np.zeros((n, q)), np.zeros(n, bool))
        z = np.empty((n, q)) if predict else np.array(z, dtype=float, order="C")
        done, first, code = np.empty(n, bool), np.empty(n, bool), np.empty(n, np.int64)
        zfirst, need = np.empty((n, q)), np.empty(n, np.int64)
        c = np.ascontiguousarray
        # one compiled signature: a read-only U (shared section nodes) is copied, not
        # compiled for a second time (minutes of a cold compile)
        U = c(U) if U.flags.writeable else np.array(U, order="C")
        rows, slots = c(rows, dtype=np.int64), c(slots, dtype=np.int64)
        pool, anchors = tuple(c(x) for x in pool), tuple(c(x) for x in anchors)
        todo = np.arange(n)
        while todo.size:            # again where a face's data had to be built first
            sub = (lambda x: x) if todo.size == n else (lambda x: c(x[todo]))
            zs, ds, cs, zf, fs, ns = (sub(z), sub(done), sub(code), sub(zfirst), sub(first),
                                      sub(need))
            pk.attempt_rounds(U, a, cu, sub(rows), sub(slots), npool, predict, pool, anchors,
                              self._tab(), self._face(), sv.G, sv.C, sv.GtG, self._starts,
                              sv.POLISH_TOL, sv.POLISH_STEPS, NEWTON_RTOL, PAIR_STEPS, POSITIVE,
                              zs, ds, cs, zf, fs, ns)
            if todo.size != n:
                z[todo], done[todo], code[todo] = zs, ds, cs
                zfirst[todo], first[todo], need[todo] = zf, fs, ns
            if ns.max(initial=-1) < 0:
                break
            for row in np.unique(ns[ns >= 0]):
                self._face_data(int(row))
            todo = todo[ns >= 0]
        return z, done, code, zfirst, first

    def _newton(self, U, a, cu, rows, src, source, z=None):
        """The optimum of the active sets of sources src (n,) at the directions rows (n,) of
        U (N, 3) with data a, c_u, by the compiled kernel (per_robot_kernels.attempt_rounds:
        the closed form of :meth:`_single` for one tight robot, the root of :meth:`_pair` for
        two, a vertex's primal Newton, else Newton's method on :meth:`_kkt`; then the
        certificate; where it fails on a set whose optimum is not unique but whose own KKT
        conditions hold, the face's point of ConicPerRobotSolver._recentre and the
        certificate again), from each source's solution to first order in the direction, or
        from z (n, q) where given. ``source`` = (directions (S, 3), z (S, q), dz/du (S, q, 3),
        active sets (S, m + r) bool, set-table rows (S,)). Returns (z (n, q), certified
        (n,))."""
        src = np.asarray(src, dtype=np.int64).reshape(-1, 1)
        z, ok, _, _, _ = self._rounds(U, a, cu, rows, src, 1, source, source, z)
        return z, ok

    def polish(self, U, a, cu, x, k0, first):
        """The first round of ConicPerRobotSolver._polish by the compiled kernel: at
        directions U (N, 3) with data a, c_u, the KKT equations of the active sets ``first``
        (N, m + r) bool solved from the interior point x = (lam, t) (N, p + 1) with
        multipliers k0 (N, m + r) (:meth:`_newton`, which also moves lam on a face of
        optima), kept where the certificate holds. Returns (certified (N,), z = (lam, t, k,
        mu) (N, q), 0 off the set). Sets without a tight robot are not tried."""
        sv = self.solver
        n, m = U.shape[0], sv.system.m
        nc = first.shape[1]
        ok = np.zeros(n, bool)
        z = np.zeros((n, sv.p + 1 + nc))
        use = np.flatnonzero(first[:, :m].any(axis=1))
        if use.size:
            f = lambda v: np.ascontiguousarray(v, dtype=float)
            sets = np.ascontiguousarray(first[use])
            bits = 1 << np.arange(nc, dtype=np.int64)
            own = (np.zeros((use.size, 3)), np.zeros((use.size, z.shape[1])),
                   np.zeros((use.size, z.shape[1], 3)), sets,
                   self._table_rows(sets.astype(np.int64) @ bits))
            zu, oku = self._newton(f(U), f(a), f(cu), use, np.arange(use.size), own,
                                   np.hstack([x[use], k0[use]]))
            ok[use], z[use] = oku, zu
        return ok, z

    def solve(self, U: np.ndarray, a: np.ndarray, cu: np.ndarray):
        """Directions U (N, 3) (feasible, nonzero) with data a = A u (N, nw), c_u (N, r):
        (done (N,), lam (N, p), piece code (N,); 0 and -1 where not done) where the
        certificate holds (module doc): the learned anchors of the direction's cells first,
        then its cell's candidate anchors (:meth:`candidates`), each with its active set and
        scaled solution, in one call of the compiled kernel over the chunk (:meth:`_rounds`);
        then the nearest learned anchors and the corrections of the own anchor's set, on
        what is left (:meth:`_newton`)."""
        sv = self.solver
        n, m, p = U.shape[0], sv.system.m, sv.p
        usable, active, D, z0, slope = self.anchors()
        mult0 = z0[:, p + 1:]
        L = self._learned
        bits = 1 << np.arange(mult0.shape[1], dtype=np.int64)
        f = lambda x: np.ascontiguousarray(x, dtype=float)
        U, a, cu = f(U), f(a), f(cu)
        nc = mult0.shape[1]                   # constraints: m robots, r cone rows

        def attempt(idx, src, source, z=None):
            """The sets of sources src at the directions idx; keep what is certified."""
            z, ok = self._newton(U, a, cu, idx, src, source, z)
            good, zg = idx[ok], z[ok]
            done[good] = True
            lam[good] = zg[:, :p]
            code[good] = (zg[:, p + 1:] > POSITIVE).astype(np.int64) @ bits
            zc[good] = zg
            return z, ok

        if self._anchor_rows is None:       # the anchors' rows of the set table
            self._anchor_rows = np.full(D.shape[0], -1, dtype=np.int64)
            self._anchor_rows[usable] = self._table_rows(active[usable].astype(np.int64) @ bits)
        anchors = (D, z0, slope, active, self._anchor_rows)
        pool = (L["u"], L["z"], L["slope"], L["set"], L["row"])
        # the sources of the rounds before the nearest learned anchors, per direction
        # (compiled: per_robot_kernels.direction_slots, from the cells of cell_of): the
        # learned anchor of its cell in each learning grid, finest first (where it is not
        # the one just tried), then its cell's candidates; one compiled call tries them in
        # order (per_robot_kernels.attempt_rounds), the corrections start from the attempt
        # of the first candidate (the own cell's anchor)
        nl = len(LEARN_GRIDS)
        slots = np.empty((n, nl + CANDIDATES), dtype=np.int64)
        ulen = row_norms(U)
        pk.direction_slots(U[:, 2] / ulen, np.arctan2(U[:, 1], U[:, 0]),
                           NZ, NPHI, self.candidates(), tuple(L["grids"]),
                           np.array(LEARN_GRIDS, dtype=np.int64), slots)
        zd, done, code, zfirst, has_first = self._rounds(U, a, cu, np.arange(n), slots, nl, pool,
                                                         anchors)
        lam = zd[:, :p].copy()                 # 0 where not certified (as before the rounds)
        lam[np.flatnonzero(~done)] = 0.0
        zc = zd                   # the certified solutions (rows where done)
        first_done = done.copy()  # certified by the grids' or the cells' anchors
        fi = np.flatnonzero(has_first)
        first = (fi, zfirst[fi], active[slots[fi, nl]])
        # then the nearest learned anchors of the exact path (a k-d tree over those of the
        # pool, rebuilt when they have grown by a quarter since the last build; the anchors
        # learned from certified directions are left out: near them the grids have them)
        rest = np.flatnonzero(~done)
        ex = np.flatnonzero(L["exact"][:L["n"]]) if rest.size else np.zeros(0, np.int64)
        if ex.size:
            tree = self._pool_tree
            if tree is None or ex.size > 1.25 * tree.n:
                tree = self._pool_tree = cKDTree(L["u"][ex])
                self._tree_rows = ex
            k = min(NEAREST_LEARNED, tree.n)
            _, near = tree.query(U[rest] / np.linalg.norm(U[rest], axis=1)[:, None], k=k)
            near = self._tree_rows[near.reshape(rest.size, k)]
            # the k nearest, nearest first, in one compiled call
            zn, ok, cn, _, _ = self._rounds(U, a, cu, rest, near, k, pool, pool)
            good = rest[ok]
            done[good], lam[good], code[good] = True, zn[ok, :p], cn[ok]
            zc[good] = zn[ok]
        certified = int(done.sum())
        # corrections of the first attempt, one constraint at a time (as the polish's):
        # drop the most negative multiplier, else add the most violated constraint
        idx, z, sets = first
        keep = ~done[idx]
        idx, z, sets = idx[keep], z[keep], sets[keep]
        tol = sv.POLISH_TOL
        for _ in range(CORRECTIONS):
            if not idx.size:
                break
            ai, ci = a[idx], cu[idx]
            lscale = 1.0 + np.abs(ci).max(axis=1)
            t = z[:, p]
            with np.errstate(all="ignore"):
                _, sl, ll = self._slacks(ai, ci, z)     # the slacks of _kkt's residual
                mult = np.where(sets, z[:, p + 1:], np.inf)
                viol = np.where(sets, np.inf, np.hstack([sl / (t * t)[:, None],
                                                         ll / lscale[:, None]]))
            mult = np.where(np.isfinite(mult), mult, np.inf)
            viol = np.where(np.isfinite(viol), viol, np.inf)
            neg = mult.min(axis=1) < -tol
            add = ~neg & (viol.min(axis=1) < -tol)
            r = np.arange(idx.size)
            sets = sets.copy()
            sets[r[neg], np.argmin(mult, axis=1)[neg]] = False
            sets[r[add], np.argmin(viol, axis=1)[add]] = True
            z[:, p + 1:] = np.where(sets, z[:, p + 1:], 0.0)
            live = (neg | add) & sets[:, :m].any(axis=1) & np.isfinite(z).all(axis=1)
            idx, z, sets = idx[live], z[live], sets[live]
            if not idx.size:
                break
            own_sets = (np.zeros((idx.size, 3)), np.zeros((idx.size, p + 1 + nc)),
                        np.zeros((idx.size, p + 1 + nc, 3)), np.ascontiguousarray(sets),
                        self._table_rows(sets.astype(np.int64) @ bits))
            z, ok = attempt(idx, np.arange(idx.size), own_sets, z)
            idx, z, sets = idx[~ok], z[~ok], sets[~ok]
        self.stats = dict(n=n, certified=certified, corrected=int(done.sum()) - certified,
                          rest=int(n - done.sum()))
        # learned anchors from the certified directions whose own cell's anchor failed
        # (has_first) or that had none of the rounds' sources certify (the nearest learned
        # anchors, the corrections): later directions near them start there. The set of an
        # anchor is the one solved: the constraints with a nonzero multiplier (every kernel
        # attempt holds the multipliers off its set at exactly 0), in batches of at least
        # LEARN_BATCH (a learning call costs about a millisecond whatever its size)
        hard = np.flatnonzero(done & (has_first | ~first_done))
        if hard.size:
            self._hard.append((U[hard], a[hard], cu[hard], zc[hard]))
            if sum(h[0].shape[0] for h in self._hard) >= LEARN_BATCH:
                Uh, ah, ch, zh = (np.concatenate(x) for x in zip(*self._hard))
                self._hard = []
                self.learn(Uh, ah, ch, zh[:, :p], (zh[:, p + 1:] != 0.0).astype(np.int64) @ bits,
                           zh[:, p + 1:], np.ones(Uh.shape[0], bool), exact=False)
        return done, lam, code
