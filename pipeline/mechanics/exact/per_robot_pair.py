"""Exact sets under the ``l2_per_robot`` norm for two robots: a minimax over one weight (docs/method.md 3, 5).

Notation as in common.py, with the l2-optimal null-space motion folded in: a_i = P_i A_i u,
G_i := P_i G_i. The problem at u is

    min_lam max(||a_1 + G_1 lam||, ||a_2 + G_2 lam||)  s.t.  C lam + K F0 u >= 0.

It equals max over theta in [0, 1] of
    g(theta) = min_lam theta ||w_1||^2 + (1 - theta) ||w_2||^2
(a convex-concave minimax); g is concave with g'(theta) = ||w_1||^2 - ||w_2||^2 at the inner
optimum (Danskin), so theta* is the root of g' (Illinois regula falsi in a bracket, to 1e-13),
or an end of [0, 1]. Two robots leave p = 2 internal-force parameters under force balance
and p = 1 under wrench balance, so the inner QP is solved in closed form, batched over
directions: the unconstrained minimiser, the minimiser on each constraint line and each
vertex of the admissible polygon (p = 2), or the clipped minimiser (p = 1); the least
objective among the admissible candidates. The piece key is the winning candidate (the
inner problem's active set).

With bias terms (gravity, motion) the first exit is not 1 / t* and exact.make_solver takes
per_robot_conic.py's path for every m; this solver refuses a biased system. A spatial
system has p > 2 and circular cones: per_robot_conic.py's path, not this one.
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from pipeline.errors import SolverError
from pipeline.mechanics.deadline import check_deadline
from pipeline.mechanics.exact.common import ExactSolver
from pipeline.mechanics.selection import Selection
from pipeline.mechanics.system import System


class PerRobotSolver(ExactSolver):
    """Exact l2_per_robot optimal sets for two robots (see module doc)."""

    ITERS = 60

    def __init__(self, system: System, balance: str):
        super().__init__(system, balance)
        s = system
        A = np.vstack([s.P[i] @ (s.T + s.S @ self.F0)[sl] for i, sl in enumerate(s.slices)])
        G = np.vstack([s.P[i] @ (s.S @ self.N)[sl] for i, sl in enumerate(s.slices)])
        self.A = [A[sl] for sl in s.slices]
        self.G = [G[sl] for sl in s.slices]
        C = self.K @ self.N
        self.C, self.KF0 = C, self.K @ self.F0
        if s.has_bias:
            raise SolverError("the two-robot l2_per_robot solver takes no bias terms: "
                              "use per_robot_conic.ConicPerRobotSolver (exact.make_solver)")
        if s.m != 2 or self.p not in (1, 2):
            raise SolverError(f"the two-robot l2_per_robot solver needs m = 2 robots and 1 or 2 "
                              f"internal-force parameters; got m = {s.m}, p = {self.p}")

    def _prepare(self, U: np.ndarray) -> dict:
        """Per-call data of the explicit inner solvers: b_i = G_i^T A_i u (N, p), the cone
        offsets c_u = K F0 u (N, r) and, for p = 2, every vertex of the admissible polygon."""
        pre = {"b": [U @ (self.G[i].T @ self.A[i]).T for i in range(2)],
               "H": [self.G[i].T @ self.G[i] for i in range(2)], "c_u": U @ self.KF0.T}
        if self.p == 2:
            pairs = [(k, l) for k, l in combinations(range(self.C.shape[0]), 2)
                     if abs(np.linalg.det(self.C[[k, l]])) > 1e-12]
            pre["pairs"] = pairs
            pre["vertex"] = [-(pre["c_u"][:, [k, l]] @ np.linalg.inv(self.C[[k, l]]).T)
                             for k, l in pairs]
        return pre

    def _inner_explicit(self, pre: dict, theta: np.ndarray):
        """min_lam theta||w1||^2 + (1-theta)||w2||^2 over admissible lam, for p = 1 or 2, in
        closed form: (lam (N, p), code (N,) of the active set, -1 if infeasible).

        Objective (up to a constant) phi = lam^T H lam + 2 b^T lam, H = theta H_1 + (1-theta) H_2.
        p = 1: the unconstrained minimiser clipped to the admissible interval.
        p = 2: the least phi over the feasible candidates: the unconstrained minimiser, the
        minimiser on each constraint line, each vertex (the active-set enumeration)."""
        t = theta[:, None]
        b = t * pre["b"][0] + (1 - t) * pre["b"][1]                    # (N, p)
        H1, H2 = pre["H"]
        C, cu = self.C, pre["c_u"]
        n = theta.size
        scale = 1e-10 * (1.0 + np.abs(cu).max(axis=1))
        if self.p == 1:
            h = theta * H1[0, 0] + (1 - theta) * H2[0, 0]
            c = C[:, 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                bound = -cu / np.where(c == 0, np.nan, c)               # (N, r)
            lo = np.max(np.where(c > 0, bound, -np.inf), axis=1, initial=-np.inf)
            hi = np.min(np.where(c < 0, bound, np.inf), axis=1, initial=np.inf)
            flat_ok = np.all(np.where(c == 0, cu >= -scale[:, None], True), axis=1)
            lam = np.clip(-b[:, 0] / h, lo, hi)
            code = np.where(lam == lo, 1, np.where(lam == hi, 2, 0))
            code = np.where(flat_ok & (lo <= hi + scale), code, -1)
            return lam[:, None], code
        h11 = theta * H1[0, 0] + (1 - theta) * H2[0, 0]
        h12 = theta * H1[0, 1] + (1 - theta) * H2[0, 1]
        h22 = theta * H1[1, 1] + (1 - theta) * H2[1, 1]
        Hl = lambda x, y: (h11 * x + h12 * y, h12 * x + h22 * y)
        cands = []
        det = h11 * h22 - h12 * h12
        cands.append((-(h22 * b[:, 0] - h12 * b[:, 1]) / det, -(-h12 * b[:, 0] + h11 * b[:, 1]) / det))
        for k in range(C.shape[0]):
            ck = C[k]
            nk = ck @ ck
            if nk < 1e-24:
                cands.append((np.full(n, np.nan), np.full(n, np.nan)))
                continue
            px, py = -cu[:, k] * ck[0] / nk, -cu[:, k] * ck[1] / nk
            vx, vy = -ck[1] / np.sqrt(nk), ck[0] / np.sqrt(nk)
            gx, gy = Hl(px, py)
            tt = -(vx * (gx + b[:, 0]) + vy * (gy + b[:, 1])) / (h11 * vx * vx + 2 * h12 * vx * vy + h22 * vy * vy)
            cands.append((px + tt * vx, py + tt * vy))
        for v in pre["vertex"]:
            cands.append((v[:, 0], v[:, 1]))
        best = np.full(n, np.inf)
        lam = np.zeros((n, 2))
        code = np.full(n, -1)
        for j, (x, y) in enumerate(cands):
            slack = np.outer(x, C[:, 0]) + np.outer(y, C[:, 1]) + cu
            ok = np.all(slack >= -scale[:, None], axis=1)
            hx, hy = Hl(x, y)
            phi = x * hx + y * hy + 2 * (b[:, 0] * x + b[:, 1] * y)
            better = ok & (phi < best)
            best = np.where(better, phi, best)
            lam[better, 0], lam[better, 1] = x[better], y[better]
            code = np.where(better, j, code)
        return lam, code

    def _slope(self, U: np.ndarray, pre: dict, theta: np.ndarray):
        """g'(theta) = ||w1||^2 - ||w2||^2 at the inner optimum (N,), and its scale
        ||w1||^2 + ||w2||^2."""
        lam, _ = self._inner_explicit(pre, theta)
        w1 = np.sum((U @ self.A[0].T + lam @ self.G[0].T) ** 2, axis=1)
        w2 = np.sum((U @ self.A[1].T + lam @ self.G[1].T) ** 2, axis=1)
        return w1 - w2, w1 + w2

    def _bisect(self, U: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
        """Bisect the brackets [lo, hi] (N,) of the root of the non-increasing g' at
        directions U (N, 3) down to width 1e-16 (54 halvings of a bracket of width 1: the
        resolution of theta, so max(||w1||, ||w2||) at the primal point meets g* to
        rounding however steep g' is). Returns (lo, hi)."""
        pre = self._prepare(U)
        for _ in range(54):
            check_deadline()
            mid = 0.5 * (lo + hi)
            pos = self._slope(U, pre, mid)[0] > 0
            lo, hi = np.where(pos, mid, lo), np.where(pos, hi, mid)
        return lo, hi

    def __call__(self, U: np.ndarray, *, details: bool = True) -> Selection:
        s = self.system
        n = U.shape[0]
        feas = self.feasible(U)
        pre = self._prepare(U)
        inner = lambda th: self._inner_explicit(pre, th)
        slope = lambda th: self._slope(U, pre, th)

        # g' is continuous and non-increasing: theta* = 0 if g'(0) <= 0, 1 if g'(1) >= 0,
        # else its root, found by the Illinois variant of regula falsi inside a bracket
        lo, hi = np.zeros(n), np.ones(n)
        f_lo, _ = slope(lo)
        f_hi, _ = slope(hi)
        at0, at1 = f_lo <= 0, (f_hi >= 0) & (f_lo > 0)
        lo[at1], hi[at0] = 1.0, 0.0
        side = np.zeros(n, int)
        x = 0.5 * (lo + hi)
        for _ in range(self.ITERS):
            with np.errstate(divide="ignore", invalid="ignore"):
                x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo)
            x = np.where((x > lo) & (x < hi), x, 0.5 * (lo + hi))
            fx, sc = slope(x)
            pos = fx > 0
            lo, f_lo_new = np.where(pos, x, lo), np.where(pos, fx, f_lo)
            hi, f_hi_new = np.where(pos, hi, x), np.where(pos, f_hi, fx)
            f_hi = np.where(pos & (side == 1), 0.5 * f_hi_new, f_hi_new)
            f_lo = np.where(~pos & (side == -1), 0.5 * f_lo_new, f_lo_new)
            side = np.where(pos, 1, -1)
            if np.all((hi - lo <= 1e-13) | (np.abs(fx) <= 1e-15 * sc)):
                break
        # regula falsi stalls where g' is nearly flat on one side of its root and steep on
        # the other (both robots pushing the same way: g' is a tiny constant on a vertex of
        # the admissible polygon, 1e5 times larger past it); finish those by bisection,
        # which halves the bracket every step
        slow = (hi - lo > 1e-13) & (np.abs(fx) > 1e-15 * sc)
        if slow.any():
            lo[slow], hi[slow] = self._bisect(U[slow], lo[slow], hi[slow])
            x[slow] = 0.5 * (lo[slow] + hi[slow])
        # keep the best primal point among the bracket ends and the last iterate
        cands = [inner(lo), inner(hi), inner(x)]
        best_norm = np.full(n, np.inf)
        F_best = np.zeros((n, 2 * s.m))
        W_best = np.zeros((n, s.nw))
        idx = np.full(n, -1)
        for lam, j in cands:
            F = U @ self.F0.T + lam @ self.N.T
            W = s.torques(U, F)
            nm = np.where(j >= 0, s.norm(W), np.inf)
            better = nm < best_norm
            best_norm = np.where(better, nm, best_norm)
            F_best[better], W_best[better] = F[better], W[better]
            idx = np.where(better, j, idx)
        ok = feas & (idx >= 0)
        return self._selection(ok=ok, piece=idx, forces=F_best, torques=W_best,
                               norm=np.where(feas, best_norm, np.inf))
