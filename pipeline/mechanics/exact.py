"""Exact sets that are not a finite choice of linear force maps: the ``optimal_force`` and
``optimal_wrench`` policies under the ``linf`` and ``l2_per_robot`` norms (method.md 3, 5).

Notation (see policies.py): forces satisfying the balance are F = F0 u + N lam; weighted
torques of robot i are w_i = A_i u + G_i lam + H_i z_i with A = T + S F0, G = S N (unprojected)
and cones K F >= 0, i.e. C lam >= -K F0 u with C = K N.

linf -- the per-direction problem is the LP
    t*(u) = min t  s.t.  -t <= A u + G lam + H z <= t,  C lam >= -K F0 u
in x = (lam, z, t), written R x <= Cu u. Its dual, max -(Cu u)^T y s.t. R^T y = -e_t, y >= 0,
has a feasible set that does not depend on u, so t*(u) = max_k h_k . u over the dual
vertices (basic feasible y, enumerated once per case), wherever the primal is feasible.
Primal feasibility (an admissible force distribution exists) is, by Farkas' lemma,
y^T K F0 u >= 0 for every extreme ray y of {y >= 0 : (K N)^T y = 0} (also enumerated once).
The radius is r = 1 / t*; the primal point (forces, torques) at u comes from the basis of
the maximising dual vertex.

l2_per_robot (m >= 3) -- no closed form is used: each direction is one small second-order
cone program  max s  s.t.  C lam + K F0 d s >= 0,  ||P_i (A_i d s + G_i lam)|| <= 1,  solved with
Clarabel (tolerances 1e-10). This is the one slow path (about 0.1-0.2 ms a direction).

l2_per_robot (m = 2) -- min_lam max(||w_1||, ||w_2||) over the admissible lam equals
max over theta in [0, 1] of g(theta) = min_lam theta ||w_1||^2 + (1 - theta) ||w_2||^2 (a
convex-concave minimax), g is concave with g'(theta) = ||w_1||^2 - ||w_2||^2 at the inner
optimum (Danskin), so theta* is the root of g' (Illinois regula falsi in a bracket, to 1e-13); the inner QP
is solved in closed form (interior point, constraint lines, vertices), batched over directions.
"""
from __future__ import annotations

from itertools import combinations
from math import comb

import numpy as np

from pipeline.errors import ConfigError
from pipeline.mechanics.policies import Selection, ForceMap
from pipeline.mechanics.spec import CaseSpec
from pipeline.mechanics.system import System, null_basis

#: above this many candidate bases the linf enumeration is refused (clear error)
MAX_BASES = 3_000_000


def uses_linear_maps(spec: CaseSpec) -> bool:
    """Whether the case's policy is a finite choice of linear force maps (policies.py)."""
    return spec.policy in ("class_B", "class_C", "min_squeeze") or spec.torque_norm == "l2"


def make_solver(system: System):
    """Return a function U (N, 3) -> Selection for the case's exact policy."""
    balance = system.spec.balance
    if system.spec.torque_norm == "linf":
        return LinfSolver(system, balance)
    if system.m != 2:
        return ConicPerRobotSolver(system, balance)
    return PerRobotSolver(system, balance)


def _parametrise(system: System, balance: str):
    E, b = system.balance_matrix(balance)
    F0 = np.linalg.pinv(E) @ b
    N = null_basis(E)
    K, _ = system.cone_rows
    return F0, N, K


def _feasibility_rays(KN: np.ndarray) -> np.ndarray:
    """Extreme rays y of {y >= 0 : KN^T y = 0} (rows), KN of shape (r, p)."""
    r, p = KN.shape
    rays = []
    for size in range(1, min(r, p + 1) + 1):
        for S in combinations(range(r), size):
            A = KN[list(S)].T                       # (p, size)
            ns = null_basis(A, rcond=1e-10)
            if ns.shape[1] != 1:
                continue
            y = ns[:, 0]
            if np.all(y <= 1e-12):
                y = -y
            if np.all(y >= -1e-12) and np.all(np.abs(y) > 1e-12):
                full = np.zeros(r)
                full[list(S)] = y / np.linalg.norm(y)
                if not any(np.allclose(full, q, atol=1e-9) for q in rays):
                    rays.append(full)
    return np.array(rays).reshape(-1, r)


class _ExactBase:
    def __init__(self, system: System, balance: str):
        self.system = system
        self.F0, self.N, self.K = _parametrise(system, balance)
        self.p = self.N.shape[1]
        rays = _feasibility_rays(self.K @ self.N)
        self.feas = rays @ self.K @ self.F0              # feasible iff feas @ u >= 0
        self.map = ForceMap("opt", "opt", "", np.zeros((2 * system.m, 3)))

    def feasible(self, U: np.ndarray) -> np.ndarray:
        if self.feas.size == 0:
            return np.ones(U.shape[0], bool)
        scale = np.linalg.norm(U, axis=1)[:, None] * np.linalg.norm(self.feas, axis=1)[None, :]
        return np.all(U @ self.feas.T >= -1e-10 * scale, axis=1)


class LinfSolver(_ExactBase):
    """Exact linf optimal sets by dual-vertex enumeration (see module doc)."""

    def __init__(self, system: System, balance: str):
        super().__init__(system, balance)
        s = system
        ks = [h.shape[1] for h in s.H]
        dim = self.p + sum(ks) + 1
        A = s.T + s.S @ self.F0                          # (nw, 3)
        G = s.S @ self.N                                 # (nw, p)
        Hz = np.zeros((s.nw, sum(ks)))
        off = 0
        for i, sl in enumerate(s.slices):
            Hz[sl, off:off + ks[i]] = s.H[i]
            off += ks[i]
        one = np.ones((s.nw, 1))
        C = self.K @ self.N
        R = np.vstack([np.hstack([G, Hz, -one]), np.hstack([-G, -Hz, -one]),
                       np.hstack([-C, np.zeros((C.shape[0], sum(ks) + 1))])])
        Cu = np.vstack([-A, A, self.K @ self.F0])
        nb = comb(R.shape[0], dim)
        if nb > MAX_BASES:
            raise ConfigError("torque_norm", f"linf exact set needs {nb} candidate bases "
                              f"(> {MAX_BASES}); use fewer robots or links",
                              choices=["l2", "l2_per_robot"], got="linf")
        e_t = np.zeros(dim)
        e_t[-1] = 1.0
        h, bases = [], []
        combos = np.array(list(combinations(range(R.shape[0]), dim)))
        for chunk in np.array_split(combos, max(1, len(combos) // 20000)):
            RB = R[chunk]                                # (c, dim, dim)
            det = np.linalg.det(RB)
            good = np.abs(det) > 1e-10
            if not good.any():
                continue
            RB, ch = RB[good], chunk[good]
            y = np.linalg.solve(np.transpose(RB, (0, 2, 1)), -np.broadcast_to(e_t, (len(RB), dim))[..., None])[..., 0]
            ok = np.all(y >= -1e-11, axis=1)
            for yb, cb in zip(y[ok], ch[ok]):
                h.append(-(yb @ Cu[cb]))
                bases.append(cb)
        self.h_all = np.array(h)                         # one row per dual-feasible basis
        self.bases = np.array(bases)
        # t*(u) = max_k h_k . u over the distinct rows (degenerate bases repeat them)
        self.h = np.unique(np.round(self.h_all, 12), axis=0)
        self.R, self.Cu, self.dim, self.ks = R, Cu, dim, ks
        # primal point of each dual vertex's basis: x = X_k u
        self.X = np.linalg.solve(R[self.bases], Cu[self.bases])   # (nv, dim, 3)

    def __call__(self, U: np.ndarray, *, details: bool = True) -> Selection:
        s = self.system
        n = U.shape[0]
        feas = self.feasible(U)
        vals = U @ self.h.T                              # (N, nv)
        tmax = vals.max(axis=1)
        if not details:
            return Selection(np.where(feas, np.argmax(vals, axis=1), -1), None, None,
                             np.where(feas, tmax, np.inf), [self.map] * len(self.h))
        vals = U @ self.h_all.T                          # every basis, for its primal point
        # among (near-)maximising vertices, take one whose primal point is feasible
        tol = 1e-9 * np.maximum(np.abs(tmax), 1e-300)
        near = vals >= (tmax - tol)[:, None]
        x = np.einsum("kdj,Nj->Nkd", self.X, U)          # (N, nv, dim)
        viol = np.max(np.einsum("rd,Nkd->Nkr", self.R, x) - (U @ self.Cu.T)[:, None, :], axis=2)
        score = np.where(near, viol, np.inf)
        k = np.argmin(score, axis=1)
        xs = x[np.arange(n), k]
        lam = xs[:, :self.p]
        F = U @ self.F0.T + lam @ self.N.T
        W = s.torques(U, F)
        norm = np.where(feas, s.norm(W), np.inf)
        index = np.where(feas, np.argmax(U @ self.h.T, axis=1), -1)
        maps = [self.map] * len(self.h)
        return Selection(index, F, W, norm, maps)


class PerRobotSolver(_ExactBase):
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
        assert self.p in (1, 2), "two robots: 2 internal-force parameters (force), 1 (wrench)"
        # active-set codes of _inner_explicit: interior, each constraint line, each vertex
        r = C.shape[0]
        self.n_codes = 3 if self.p == 1 else 1 + r + r * (r - 1) // 2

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

    def __call__(self, U: np.ndarray, *, details: bool = True) -> Selection:
        s = self.system
        n = U.shape[0]
        feas = self.feasible(U)
        pre = self._prepare(U)
        inner = lambda th: self._inner_explicit(pre, th)

        def slope(th):
            """g'(theta) = ||w1||^2 - ||w2||^2 at the inner optimum, and its scale."""
            lam, _ = inner(th)
            w1 = np.sum((U @ self.A[0].T + lam @ self.G[0].T) ** 2, axis=1)
            w2 = np.sum((U @ self.A[1].T + lam @ self.G[1].T) ** 2, axis=1)
            return w1 - w2, w1 + w2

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
        best_norm = np.where(feas, best_norm, np.inf)
        idx = np.where(feas, idx, -1)
        return Selection(idx, F_best, W_best, best_norm,
                         [self.map] * self.n_codes)


class ConicPerRobotSolver(_ExactBase):
    """l2_per_robot optimal sets for any number of robots, one Clarabel SOCP per direction."""

    def __init__(self, system: System, balance: str):
        import clarabel
        from scipy import sparse

        super().__init__(system, balance)
        self._clarabel, self._sparse = clarabel, sparse
        s = system
        A = np.vstack([s.P[i] @ (s.T + s.S @ self.F0)[sl] for i, sl in enumerate(s.slices)])
        G = np.vstack([s.P[i] @ (s.S @ self.N)[sl] for i, sl in enumerate(s.slices)])
        self.A, self.G = A, G
        self.C, self.KF0 = self.K @ self.N, self.K @ self.F0
        st = clarabel.DefaultSettings()
        st.verbose = False
        st.tol_gap_abs = st.tol_gap_rel = st.tol_feas = 1e-10
        st.max_iter = 200
        self.settings = st

    def _solve_one(self, d: np.ndarray) -> tuple[float, np.ndarray]:
        """(s*, lam*) of max s for one direction d (3,)."""
        s, p = self.system, self.p
        sp, cl = self._sparse, self._clarabel
        nx = 1 + p
        rows = [np.hstack([-(self.KF0 @ d)[:, None], -self.C])]
        b = [np.zeros(self.C.shape[0])]
        cones = [cl.NonnegativeConeT(self.C.shape[0])]
        for sl in s.slices:
            blk = np.hstack([(self.A[sl] @ d)[:, None], self.G[sl]])
            rows.append(np.vstack([np.zeros((1, nx)), -blk]))
            b.append(np.concatenate([[1.0], np.zeros(blk.shape[0])]))
            cones.append(cl.SecondOrderConeT(blk.shape[0] + 1))
        Amat = sp.csc_matrix(np.vstack(rows))
        q = np.zeros(nx)
        q[0] = -1.0
        P = sp.csc_matrix((nx, nx))
        sol = cl.DefaultSolver(P, q, Amat, np.concatenate(b), cones, self.settings).solve()
        x = np.asarray(sol.x)
        return max(float(x[0]), 0.0), x[1:]

    def __call__(self, U: np.ndarray, *, details: bool = True) -> Selection:
        s = self.system
        n = U.shape[0]
        feas = self.feasible(U)
        F = np.zeros((n, 2 * s.m))
        scale = np.zeros(n)
        for k in np.flatnonzero(feas):
            sk, lam = self._solve_one(U[k])
            if sk > 0:
                scale[k] = sk
                F[k] = U[k] @ self.F0.T + lam @ self.N.T / sk
        ok = scale > 0
        W = s.torques(U, F)
        with np.errstate(divide="ignore"):
            norm = np.where(ok, 1.0 / np.where(ok, scale, 1.0), np.inf)
        return Selection(np.where(ok, 0, -1), F, W, norm, [self.map])
