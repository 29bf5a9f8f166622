"""Exact sets under the ``l2_per_robot`` norm for two robots: the minimax by faces, in closed form (docs/method.md 3, 5).

Notation as in common.py, with the l2-optimal null-space motion folded in: a_i = P_i A_i u,
G_i := P_i G_i. The problem at u is

    min_lam h(lam) = max(f_1, f_2),  f_i = ||a_i + G_i lam||^2,  s.t.  C lam + K F0 u >= 0,

with lam of dimension p = 2 (force balance) or p = 1 (wrench balance). h is convex, so its
minimum over the admissible polyhedron is the minimum of h on the polyhedron's interior
when the unconstrained minimiser is admissible, else on its boundary; on every face it
is the unconstrained minimiser of h on the face's affine hull, clipped for an edge to the
edge's segment (h restricted to a line is a convex function of one variable). So the
candidates are, batched over directions, all in closed form but one scalar root:

- a line lam = l0 + s v (an edge, p = 2; or the whole lam axis, p = 1): f_i(s) =
  alpha_i s^2 + 2 beta_i s + gamma_i, whose max is least at the minimiser s_i of one f_i
  (where it is the larger) or at a root of f_1 = f_2 (a quadratic); the least h among
  these, clipped to the segment [lo, hi] the other rows leave (:func:`line_minimax`);
- the plane (p = 2): with lam = T y and T^T H_1 T = diag(mu), T^T H_2 T = I - diag(mu)
  (H_i = G_i^T G_i, simultaneous diagonalisation, once per case), the minimiser of
  theta f_1 + (1 - theta) f_2 is y_k(theta) = -(theta b1_k + (1 - theta) b2_k) /
  (theta mu_k + (1 - theta)(1 - mu_k)) (b_i = T^T G_i^T a_i), and the minimax is at
  theta = 1 (robot 1 alone tight), theta = 0 (robot 2), or at the root of the
  non-increasing

      d(theta) = f_1 - f_2 = sum_k (2 mu_k - 1) y_k^2 + 2 (b1_k - b2_k) y_k + c_1 - c_2,
      d'(theta) = -2 sum_k ((2 mu_k - 1) y_k + b1_k - b2_k)^2 / (theta mu_k + (1 - theta)(1 - mu_k)),

  found by Newton's method safeguarded by bisection to the resolution of theta (a convex-
  concave minimax: g(theta) = min_lam theta f_1 + (1 - theta) f_2 is concave, g' = d).

Every datum of these candidates is linear (b, beta, the segment ends) or quadratic (c,
gamma) in u, so they are precomputed per case as small matrices and the directions cost
a few products each; no loop runs over directions. The answer is the admissible candidate
of least h, its forces and torques computed from lam; the piece key is the candidate's
face and, inside a face, which robots are tight (0: robot 1, 1: robot 2, 2: both):
key = tight on the plane (p = 2) or the lam axis (p = 1), 3 + 3 k + tight inside edge k,
3 + 3 r + (j r + k) (j < k) at the vertex of rows j and k (p = 2), or 3 + j at row j's end
of the lam axis (p = 1).

Shortcut (strictly convex h, force balance): the vertex that was optimal at the previous
direction is tried first; where every row holds there, one robot's f_i is the larger (by a
relative 1e-9) and its gradient 2 (H_i lam + b_i) = a C_j + b C_k with a, b > 0 (relative
1e-9), the KKT conditions hold, so it is the unique optimum and the plane and the edges
are not computed (per_robot_pair_kernels._vertex_certified; same radii and keys as the
scan).

With bias terms (gravity, motion) the first exit is not 1 / t* and exact.make_solver takes
per_robot_conic.py's path for every m; this solver refuses a biased system. A spatial
system has p > 2 and circular cones: per_robot_conic.py's path, not this one.
"""
from __future__ import annotations

from functools import cached_property

import numpy as np

from pipeline.errors import SolverError
from pipeline.mechanics.deadline import check_deadline
from pipeline.mechanics.directions import spatial
from pipeline.mechanics.exact.common import ORDER_MIN, ExactSolver, cube_order
from pipeline.mechanics.exact.per_robot_pair_kernels import (
    FLAT,
    axis_minimax,
    line_batch,
    pair_minimax,
)
from pipeline.mechanics.selection import Selection, monomials, quad_coeffs
from pipeline.mechanics.system import System


def line_minimax(alpha: np.ndarray, beta: np.ndarray, gamma: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """min over s in [lo, hi] of h(s) = max_i f_i(s), f_i = alpha_i s^2 + 2 beta_i s + gamma_i
    (two convex quadratics, alpha_i >= 0), batched: alpha (2,) or (2, N), beta and gamma
    (2, N), lo and hi (N,). Returns (s* (N,), h(s*) (N,), tight (N,): 0 robot 1's f alone
    is the larger, 1 robot 2's, 2 both (a root of f_1 = f_2)).

    The unconstrained minimiser of the convex h is one of: the minimiser -beta_i / alpha_i
    of an f_i that is the larger there, or a root of (alpha_1 - alpha_2) s^2 +
    2 (beta_1 - beta_2) s + gamma_1 - gamma_2 = 0; h is evaluated at each and the least
    kept, then clipped to [lo, hi] (h convex in one variable). alpha_1 + alpha_2 > 0 (the
    solver's lam directions all move some torque) gives h a minimiser; without one
    (both f linear) s = 0 is clipped. Per direction by per_robot_pair_kernels' compiled
    line minimax, the one the solver's edges and lam axis use."""
    beta = np.ascontiguousarray(beta, dtype=float)
    n = beta.shape[1]
    a = np.ascontiguousarray(np.broadcast_to(np.asarray(alpha, dtype=float).reshape(2, -1), (2, n)))
    s, h = np.empty(n), np.empty(n)
    tight = np.empty(n, dtype=np.int64)
    line_batch(a, beta, np.ascontiguousarray(gamma, dtype=float),
               np.ascontiguousarray(lo, dtype=float), np.ascontiguousarray(hi, dtype=float),
               s, h, tight)
    return s, h, tight


class PerRobotSolver(ExactSolver):
    """Exact l2_per_robot optimal sets for two robots (see module doc)."""

    #: Newton steps (with bisection safeguard) of the plane's theta root at most
    NEWTON_STEPS = 80
    #: Newton of the plane's root starts at the previous direction's root (in the order of
    #: :meth:`direction_order`), else at the secant of d(0), d(1)
    CARRY_ROOT = True
    #: where h is strictly convex, try the previous direction's optimal vertex first and keep
    #: it where its certificate holds (per_robot_pair_kernels._vertex_certified)
    VERTEX_FIRST = True

    def __init__(self, system: System, balance: str):
        super().__init__(system, balance)
        s = system
        if s.has_bias:
            raise SolverError("the two-robot l2_per_robot solver takes no bias terms: "
                              "use per_robot_conic.ConicPerRobotSolver (exact.make_solver)")
        if s.m != 2 or self.p not in (1, 2):
            raise SolverError(f"the two-robot l2_per_robot solver needs m = 2 robots and 1 or 2 "
                              f"internal-force parameters; got m = {s.m}, p = {self.p}")
        A = np.vstack([s.P[i] @ (s.T + s.S @ self.F0)[sl] for i, sl in enumerate(s.slices)])
        G = np.vstack([s.P[i] @ (s.S @ self.N)[sl] for i, sl in enumerate(s.slices)])
        self.A = [A[sl] for sl in s.slices]
        self.G = [G[sl] for sl in s.slices]
        # the torque norm's data for the kernels: w_i = A_i u + G_i lam, slices offs
        self._norm_arrays = (np.ascontiguousarray(A), np.ascontiguousarray(G),
                             np.array([0] + [sl.stop for sl in s.slices], dtype=np.int64))
        self.C, self.KF0 = self.K @ self.N, self.K @ self.F0
        H = [g.T @ g for g in self.G]                      # (p, p)
        Bm = [g.T @ a for g, a in zip(self.G, self.A)]     # b_i = Bm_i u (p, 3)
        cq = [quad_coeffs(a.T @ a) for a in self.A]         # c_i = cq_i . monomials(u)
        if np.linalg.eigvalsh(H[0] + H[1])[0] <= 1e-12 * max(1.0, np.trace(H[0] + H[1])):
            raise SolverError("the two-robot l2_per_robot solver needs the internal forces to "
                              "move some joint torque (G_1^T G_1 + G_2^T G_2 is singular)")
        self.H, self.Bm, self.cq = H, Bm, cq
        r = self.C.shape[0]
        self.r = r
        cn = np.linalg.norm(self.C, axis=1)
        self.flat_rows = cn <= FLAT * max(1.0, float(cn.max(initial=0.0)))
        if self.p == 1:
            # the lam axis: alpha_i = H_i, beta_i = Bm_i u, gamma_i = c_i; bounds from each row
            self.alpha = np.array([H[0][0, 0], H[1][0, 0]])
            self.axis_rows = self._rows(self.C[:, 0])
            return
        # the plane: simultaneous diagonalisation lam = T y
        L = np.linalg.cholesky(H[0] + H[1])
        Li = np.linalg.inv(L)
        mu, V = np.linalg.eigh(Li @ H[0] @ Li.T)
        self.T = Li.T @ V
        self.mu = np.clip(mu, 0.0, 1.0)
        # both H_i positive definite: h = max(f_1, f_2) is strictly convex (edge pruning)
        self.strict = bool(1e-9 < self.mu.min() and self.mu.max() < 1 - 1e-9)
        self.yB = [self.T.T @ b for b in Bm]               # b_i in y: (2, 3) per robot
        self.dc = cq[0] - cq[1]
        # edges: lam = l0_k + s v_k with l0_k = -c_k(u) C_k / |C_k|^2 (c_u = KF0 u)
        edges = []
        for k in range(r):
            if self.flat_rows[k]:
                continue
            ck = self.C[k]
            n2 = ck @ ck
            v = np.array([-ck[1], ck[0]]) / np.sqrt(n2)
            L0 = -np.outer(ck, self.KF0[k]) / n2            # l0 = L0 u (2, 3)
            alpha = np.array([v @ h @ v for h in H])
            beta = np.array([v @ (h @ L0 + b) for h, b in zip(H, Bm)])      # (2, 3)
            gamma = np.array([quad_coeffs(L0.T @ h @ L0 + L0.T @ b + b.T @ L0) + c
                              for h, b, c in zip(H, Bm, cq)])              # (2, 6)
            cv = self.C @ v                                  # (r,)
            rhs = -(self.C @ L0 + self.KF0)                  # (C l0 + c_u) = -rhs u: cv s >= rhs u
            edges.append((k, v, L0, alpha, beta, gamma, cv, rhs))
        self.edges = edges
        # the edges stacked for per_robot_pair_kernels.pair_minimax
        E = len(edges)
        stack = lambda j, shape: np.array([e[j] for e in edges]).reshape((E,) + shape)
        masks = [self._rows(e[6], skip=e[0]) for e in edges]
        self.edge_arrays = (np.array([e[0] for e in edges], dtype=np.int64), stack(1, (2,)),
                            stack(2, (2, 3)), stack(3, (2,)), stack(4, (2, 3)), stack(5, (2, 6)),
                            stack(6, (r,)), stack(7, (r, 3)),
                            np.array([m[0] for m in masks], dtype=bool).reshape(E, r),
                            np.array([m[1] for m in masks], dtype=bool).reshape(E, r))
        # the polygon's vertices for pair_minimax's shortcut: rows j < k (not flat, C_jk
        # invertible), lam_v = Lv u, the multipliers (of rows j, k) of robot i's gradient
        # 2 (H_i lam_v + Bm_i u) = C_jk^T (a, b): (a, b) = Mv[v, i] u, and the piece key
        rows = np.flatnonzero(~self.flat_rows)
        self.vertex_maps = {}                   # piece key -> Lv (2, 3)
        Mv = []
        for a_, j in enumerate(rows):
            for k in rows[a_ + 1:]:
                Cjk = self.C[[j, k]]
                if abs(np.linalg.det(Cjk)) <= 1e-12 * max(1.0, np.abs(Cjk).max()) ** 2:
                    continue
                L = -np.linalg.solve(Cjk, self.KF0[[j, k]])             # (2, 3)
                self.vertex_maps[3 + 3 * r + j * r + k] = L
                Mv.append([np.linalg.solve(Cjk.T, 2.0 * (h @ L + b)) for h, b in zip(H, Bm)])
        self.vertex_arrays = (np.array(list(self.vertex_maps.values()), dtype=float).reshape(-1, 2, 3),
                              np.array(Mv, dtype=float).reshape(-1, 2, 2, 3),
                              np.array(list(self.vertex_maps), dtype=np.int64))
        # the plane for per_robot_pair_kernels.pair_minimax: yB (2, 2, 3), dc (6,), mu, T, C
        self.pair_arrays = tuple(np.ascontiguousarray(x, dtype=float) for x in
                                 (np.array(self.yB), self.dc, self.mu, self.T, self.C))

    # ----- kinks --------------------------------------------------------------------------
    #: directions (Fibonacci sphere) at which the pieces that occur are looked up
    KINK_SAMPLE = 4000

    @cached_property
    def _linear_pieces(self) -> dict[int, np.ndarray]:
        """The candidates whose lam is linear in u, lam = L u (L (p, 3)), that are the
        optimum at some of KINK_SAMPLE directions, by piece key: one robot alone tight on
        the plane (-H_i^-1 Bm_i u, key i) or on edge k's line (l0 + s_i v, key 3 + 3 k + i),
        a vertex of the admissible polygon (p = 2); the lam axis' minimisers and ends
        (p = 1)."""
        maps = {}
        for i, (h, b) in enumerate(zip(self.H, self.Bm)):
            if np.linalg.eigvalsh(h)[0] > 1e-12 * max(1.0, np.trace(h)):
                maps[i] = -np.linalg.solve(h, b)
        if self.p == 1:
            c = self.C[:, 0]
            maps.update({3 + j: -self.KF0[j][None] / c[j] for j in np.flatnonzero(~self.flat_rows)})
        else:
            for k, v, L0, alpha, beta, _, _, _ in self.edges:
                maps.update({3 + 3 * k + i: L0 - np.outer(v, beta[i]) / alpha[i]
                             for i in range(2) if alpha[i] > 0})
            maps.update(self.vertex_maps)
        seen = set(np.unique(self(spatial(self.KINK_SAMPLE), details=False).piece).tolist())
        return {key: L for key, L in maps.items() if key in seen}

    def ellipsoid_pieces(self):
        """The pieces on which r is part of an ellipsoid, for the volume
        (sets.ellipsoid_volume_by_meridians): on a piece of :meth:`_linear_pieces`, lam = L u,
        and between the kink cones (:meth:`kink_quadrics`) one robot i is the larger, so
        r(u) = (u^T W_i^T W_i u)^(-1/2) with W_i = A_i + G_i L. Returns (quad (2 K, 6):
        rows 2 j + i the forms of piece j's robot i; choice(U (N, 3), piece (N,)) -> index
        (N,): 2 j + i on piece j with robot i the larger at U, -1 where r = 0 (piece -1),
        -2 on every other piece (both robots tight: lam not linear in u; or a linear
        piece the sample did not see, whose kinks are no breaks)). The pieces' boundaries
        are on the breaks Case gives the quadrature (feasibility facets, kink_planes,
        kink_quadrics), so the choice is constant between them."""
        keys = np.array(sorted(self._linear_pieces), dtype=np.int64)
        quad = []
        for key in keys:
            L = self._linear_pieces[int(key)]
            quad += [quad_coeffs(w.T @ w) for w in (a + g @ L for a, g in zip(self.A, self.G))]
        quad = np.array(quad).reshape(-1, 6)

        def choice(U: np.ndarray, piece: np.ndarray) -> np.ndarray:
            if not keys.size:
                return np.where(piece >= 0, -2, -1)
            pos = np.minimum(np.searchsorted(keys, piece), keys.size - 1)
            known = keys[pos] == piece
            mono = monomials(np.ascontiguousarray(U.T))             # (6, N)
            q1 = np.einsum("nk,kn->n", quad[2 * pos], mono)
            q2 = np.einsum("nk,kn->n", quad[2 * pos + 1], mono)
            k = 2 * pos + (q2 > q1)
            return np.where(piece < 0, -1, np.where(known, k, -2))

        return quad, choice

    def kink_quadrics(self) -> np.ndarray:
        """Where a candidate with lam = L u (:meth:`_linear_pieces`) switches its larger
        robot: ||W_1 u|| = ||W_2 u||, W_i = A_i + G_i L, the cone u^T (W_1^T W_1 -
        W_2^T W_2) u = 0 (k, 3, 3). (The kinks of the candidates with both robots tight
        are not quadrics: the quadrature refines across them.)"""
        out = []
        for L in self._linear_pieces.values():
            W = [a + g @ L for a, g in zip(self.A, self.G)]
            out.append(W[0].T @ W[0] - W[1].T @ W[1])
        return np.array(out).reshape(-1, 3, 3)

    def kink_planes(self) -> np.ndarray:
        """Where a candidate with lam = L u reaches a cone row: C_j L u + (K F0)_j u = 0
        (rows (k, 3)), the ends of its face."""
        return np.vstack([self.C @ L + self.KF0 for L in self._linear_pieces.values()]
                         or [np.zeros((0, 3))])

    # ----- candidates ---------------------------------------------------------------------
    @staticmethod
    def _rows(cv: np.ndarray, skip: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The rows that bound a segment cv_j s >= rhs_j (|cv_j| above FLAT of the largest;
        ``skip``: the edge's own row) and the flat rows that must hold on their own
        (rhs_j <= tol): two boolean (r,) masks."""
        scale = FLAT * max(1.0, float(np.abs(cv).max(initial=0.0)))
        use = np.abs(cv) > scale
        flat = ~use
        if skip is not None:
            use[skip] = flat[skip] = False
        return use, flat

    def direction_order(self, U: np.ndarray) -> np.ndarray | None:
        """Under force balance (p = 2) the directions U (N, 3) grouped by cube
        (common.cube_order), where the plane's Newton starts from the previous direction's
        root (CARRY_ROOT: 4.3 steps instead of 6.7 on case I; 1.15-1.22x on 2e4 random
        directions of the two-robot systems of bench/corners.py, bench/HISTORY.md, before
        VERTEX_FIRST, which it feeds too); None for p = 1 or fewer than
        ORDER_MIN directions. The root, and so r, is the same to its rounding (1e-14
        relative) from either start."""
        if self.p != 2 or U.shape[0] < ORDER_MIN:
            return None
        return cube_order(U)

    def __call__(self, U: np.ndarray, *, details: bool = True) -> Selection:
        s = self.system
        U = np.ascontiguousarray(U, dtype=float)
        if not U.flags.writeable:   # one compiled signature: a read-only U (shared section
            U = U.copy()            # nodes, a dataset's columns) is copied, not compiled twice
        feas = self.feasible(U)
        mono = monomials(np.ascontiguousarray(U.T))          # (6, N)
        cu = U @ self.KF0.T                                  # (N, r)
        check_deadline()
        n = U.shape[0]
        idx, nm = np.empty(n, dtype=np.int64), np.empty(n)
        if self.p == 1:
            x = np.empty(n)
            axis_minimax(U, mono, np.ascontiguousarray(cu), self.alpha,
                         np.vstack([self.Bm[0], self.Bm[1]]), np.vstack([self.cq[0], self.cq[1]]),
                         np.ascontiguousarray(self.C[:, 0]), self.KF0, *self.axis_rows,
                         *self._norm_arrays, x, idx, nm)
            lam = x[:, None]
        else:
            lam = np.empty((n, 2))
            pair_minimax(U, mono, np.ascontiguousarray(cu), self.pair_arrays[0], self.pair_arrays[1],
                         self.pair_arrays[2], self.pair_arrays[3], self.pair_arrays[4],
                         self.NEWTON_STEPS, self.CARRY_ROOT, self.strict, *self.edge_arrays,
                         *self.vertex_arrays, self.VERTEX_FIRST and self.strict,
                         *self._norm_arrays,
                         lam, idx, nm)
        # nm: max_i ||A_i u + G_i lam|| at the kernel's lam (non-finite entries as 0), the
        # torques of the forces below (w_i = P_i (T u + S F)_i), computed in one compiled
        # pass whatever ``details`` (radius and boundary agree to the last bit)
        ok = feas & (idx >= 0)
        nm = np.where(feas, nm, np.inf)
        if not details:
            return self._selection(ok=ok, piece=idx, forces=None, torques=None, norm=nm)
        lam = np.where(np.isfinite(lam), lam, 0.0)
        F = U @ self.F0.T + lam @ self.N.T
        W = s.torques(U, F)
        return self._selection(ok=ok, piece=idx, forces=F, torques=W, norm=nm)
