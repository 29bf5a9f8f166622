"""Exact sets that are not a finite choice of linear force maps: the ``optimal_force`` and
``optimal_wrench`` policies under the ``linf`` and ``l2_per_robot`` norms (method.md 3, 5).

Notation (see policies.py): forces satisfying the balance are F = F0 u + N lam; weighted
torques of robot i are w_i = A_i u + G_i lam + H_i z_i with A = T + S F0, G = S N (unprojected)
and cones K F >= 0, i.e. C lam >= -K F0 u with C = K N.

linf -- the per-direction problem is the LP
    t*(u) = min t  s.t.  -t <= A u + G lam + H z <= t,  C lam >= -K F0 u
in x = (lam, z, t), written R x <= Cu u. Its dual, max -(Cu u)^T y s.t. R^T y = -e_t, y >= 0,
has a feasible set that does not depend on u, so t*(u) = max_k h_k . u over the dual
vertices (basic feasible y), wherever the primal is feasible. The vertices are found once
per case: by enumerating every basis when there are few candidates, else by cutting planes
on the unit ball {u : t*(u) <= 1}, a polytope (:func:`_dual_bases_by_cuts`).
Primal feasibility (an admissible force distribution exists) is, by Farkas' lemma,
y^T K F0 u >= 0 for every extreme ray y of {y >= 0 : (K N)^T y = 0} (also enumerated once).
The radius is r = 1 / t*; the primal point (forces, torques) at u comes from the basis of
the maximising dual vertex.

l2_per_robot (m >= 3) -- with a frictionless contact's opposite cone rows taken as an
equality of the parametrisation (so that the admissible set has an interior wherever it is
not empty), the per-direction problem is the second-order cone program
    t*(u) = min t  s.t.  ||a_i + G_i lam|| <= t (i = 1..m),  C lam + c_u >= 0,
a_i = P_i A_i u, c_u = K F0 u, solved for all directions at once in three exact steps:
(1) phase I, the LP max sig s.t. C_j lam + c_j >= sig ||C_j||, sig <= 1, by enumerating its
vertices (a strictly admissible start; sig* = 0 means the admissible set has no interior);
(2) the batched primal-dual interior-point method of conic.py (Nesterov-Todd scaling,
Mehrotra predictor-corrector) on the cone program in x = (lam, t), to a duality gap of
1e-10 and residuals of 1e-9; strict complementarity at its point (slack below multiplier)
gives the tight robots and active cone rows, the direction's piece code; (3) Newton's
method on the KKT equations of that active set, to a residual of 1e-11, accepted only if
the multipliers are >= 0 and every constraint holds (else the set is corrected one
constraint at a time); where it is not accepted the interior point is the solution. The
few directions without an interior, or where the interior-point method does not converge,
are solved one by one with Clarabel (tolerances 1e-10) and polished the same way.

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

from pipeline.errors import MechanicsError
from pipeline.mechanics import conic
from pipeline.mechanics.directions import spatial
from pipeline.mechanics.policies import Selection, ForceMap
from pipeline.mechanics.spec import CaseSpec
from pipeline.mechanics.system import System, null_basis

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


def _parametrise(system: System, balance: str, *, equalities: bool = False):
    """(F0 (2m, 3), N (2m, p), K (r, 2m), R (e, 3)): the forces F = F0 u + N lam satisfy the
    balance E F = b u for every lam, K F >= 0 are the cone rows, and R u = 0 is needed for
    any such F to exist (e = 0 rows unless equalities are given). With ``equalities``, every
    pair of opposite cone rows (a frictionless contact's +-t: K_j F >= 0 and -K_j F >= 0) is
    an equality K_j F = 0 put into E and taken out of K, so that the admissible set of lam
    has an interior wherever it is not empty (what an interior-point method needs)."""
    E, b = system.balance_matrix(balance)
    K, _ = system.cone_rows
    if equalities and len(K):
        Kn = K / np.maximum(np.linalg.norm(K, axis=1), 1e-300)[:, None]
        j, k = np.triu_indices(len(K), 1)
        pair = np.abs(Kn[j] + Kn[k]).max(axis=1) <= 1e-12
        eq = np.unique(j[pair])
        drop = np.union1d(j[pair], k[pair])
        E = np.vstack([E, K[eq]])
        b = np.vstack([b, np.zeros((eq.size, b.shape[1]))])
        K = np.delete(K, drop, axis=0)
    Ep = np.linalg.pinv(E)
    F0 = Ep @ b
    N = null_basis(E)
    # b u must be in the range of E: (I - E E^+) b u = 0
    resid = b - E @ F0
    U_, sv, _ = np.linalg.svd(resid, full_matrices=False)
    keep = sv > 1e-12 * max(1.0, float(np.abs(b).max()))
    R = (U_[:, keep].T @ resid) if keep.any() else np.zeros((0, 3))
    return F0, N, K, R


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
    def __init__(self, system: System, balance: str, *, equalities: bool = False):
        self.system = system
        self.F0, self.N, self.K, R = _parametrise(system, balance, equalities=equalities)
        self.p = self.N.shape[1]
        rays = _feasibility_rays(self.K @ self.N)
        feas = rays @ self.K @ self.F0                   # feasible iff feas @ u >= 0
        # a ray can give an identically zero row (a frictionless contact's opposite cone rows
        # +-t cancel): only rounding is left of it, and its sign is noise
        size = np.linalg.norm(feas, axis=1)
        feas = feas[size > 1e-12 * max(1.0, float(np.abs(self.K @ self.F0).max(initial=0.0)))]
        self.feas = np.vstack([feas, R, -R])             # R u = 0 as two inequalities
        self.map = ForceMap("opt", "opt", "", np.zeros((2 * system.m, 3)))

    def feasible(self, U: np.ndarray) -> np.ndarray:
        """Whether an admissible force distribution exists at each direction (N,)."""
        if self.feas.size == 0:
            return np.ones(U.shape[0], bool)
        scale = np.linalg.norm(U, axis=1)[:, None] * np.linalg.norm(self.feas, axis=1)[None, :]
        return np.all(U @ self.feas.T >= -1e-10 * scale, axis=1)


def _basis_duals(R: np.ndarray, bases: np.ndarray) -> np.ndarray:
    """Dual multipliers y_B = R_B^{-T} (-e_t) (nb, dim) of the linf LP for bases (nb, dim)
    of invertible row sets; y_B >= 0 is dual feasibility, and h = -Cu_B^T y_B the vertex."""
    RB = R[bases]
    e_t = np.zeros(R.shape[1])
    e_t[-1] = 1.0
    return np.linalg.solve(np.transpose(RB, (0, 2, 1)),
                           -np.broadcast_to(e_t, RB.shape[:2])[..., None])[..., 0]


def _enumerate_dual_bases(R: np.ndarray, dim: int) -> np.ndarray:
    """Every dual-feasible basis of the linf LP (module doc): row sets B (dim,) with R_B
    invertible and y_B >= 0 (:func:`_basis_duals`). Shape (nb, dim)."""
    found = []
    combos = np.array(list(combinations(range(R.shape[0]), dim)))
    for chunk in np.array_split(combos, max(1, len(combos) // 20000)):
        ch = chunk[np.abs(np.linalg.det(R[chunk])) > 1e-10]
        if len(ch):
            found.append(ch[np.all(_basis_duals(R, ch) >= -1e-11, axis=1)])
    return np.vstack(found) if found else np.zeros((0, dim), int)


class _LinfLP:
    """The linf LP  min t s.t. R x <= Cu u  at one direction, by HiGHS (scipy linprog, dual
    simplex, so the solution is basic), and an optimal basis read off it."""

    def __init__(self, R: np.ndarray, Cu: np.ndarray):
        from scipy.optimize import linprog
        self.R, self.Cu, self._linprog = R, Cu, linprog
        self.dim = R.shape[1]
        self.c = np.zeros(self.dim)
        self.c[-1] = 1.0

    def solve(self, u: np.ndarray):
        """(t*, x*, y*) at u, or None where the LP is infeasible or fails."""
        res = self._linprog(self.c, A_ub=self.R, b_ub=self.Cu @ u, bounds=(None, None),
                            method="highs-ds")
        if res.status != 0:
            return None
        return float(res.fun), np.asarray(res.x), -np.asarray(res.ineqlin.marginals)

    def basis(self, u: np.ndarray):
        """(t*, B): the optimal value and a dual-feasible basis B (dim rows: those with
        positive multipliers first, then the tightest rows, as long as they stay independent),
        or (t*, None) when no such basis is found, or None where the LP is infeasible."""
        sol = self.solve(u)
        if sol is None:
            return None
        t, x, y = sol
        b = self.Cu @ u
        slack = b - self.R @ x
        tight = np.flatnonzero(slack <= 1e-9 * (1.0 + np.abs(b).max()))
        order = sorted(tight, key=lambda j: (not y[j] > 1e-12, slack[j]))
        B: list[int] = []
        for j in order:
            if np.linalg.matrix_rank(self.R[B + [j]], tol=1e-10) == len(B) + 1:
                B.append(j)
            if len(B) == self.dim:
                break
        if len(B) < self.dim:
            return t, None
        B = np.array(B)
        return t, (B if np.all(_basis_duals(self.R, B[None]) >= -1e-9) else None)


def _ball_vertices(h: np.ndarray, feas: np.ndarray, lim: float):
    """Vertices (V, 3) of the polytope {u : h_k . u <= 1, feas_j . u >= 0, |u_i| <= lim}
    (scipy HalfspaceIntersection, qhull, from its Chebyshev centre found by HiGHS), and that
    centre; None where the polytope has no interior."""
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection

    halfs = [np.c_[h, -np.ones(len(h))], np.c_[-feas, np.zeros(len(feas))],
             np.c_[np.vstack([np.eye(3), -np.eye(3)]), -lim * np.ones(6)]]
    Hs = np.vstack(halfs)
    norms = np.linalg.norm(Hs[:, :3], axis=1)
    cheb = linprog(np.r_[0, 0, 0, -1.0], A_ub=np.c_[Hs[:, :3], norms], b_ub=-Hs[:, 3],
                   bounds=[(None, None)] * 3 + [(0, None)], method="highs")
    if cheb.status != 0 or cheb.x[3] <= 1e-12 * lim:
        return None
    centre = cheb.x[:3]
    return HalfspaceIntersection(Hs, centre).intersections, centre


def _dual_bases_by_cuts(lp: _LinfLP, feas: np.ndarray, rtol: float = 1e-9,
                        max_rounds: int = 200) -> np.ndarray:
    """Dual-feasible bases of the linf LP found by cutting planes, for systems too large to
    enumerate. The unit ball  A = {u : feas u >= 0, t*(u) <= 1}  is a polytope (t* = max_k
    h_k . u over the dual vertices, module doc). Start from the cuts h . u <= 1 of LP bases at
    directions spread over the sphere, inside a box; compute the vertices of the current
    outer polytope (scipy HalfspaceIntersection, qhull); solve the LP at each vertex and add
    the cut of its basis where t* > 1 + rtol. When every vertex has t* <= 1 + rtol (and none
    lies on the box, which is then enlarged) the outer polytope is A: every dual vertex that
    is maximal for some admissible direction has been found. Shape (nb, dim)."""
    found: dict[tuple, np.ndarray] = {}
    cuts: list[np.ndarray] = []

    def add(u) -> float | None:
        out = lp.basis(u)
        if out is None:
            return None
        t, B = out
        if B is not None and tuple(B) not in found:
            found[tuple(B)] = B
            cuts.append(-(_basis_duals(lp.R, B[None])[0] @ lp.Cu[B]))
        return t

    for u in spatial(64):
        if np.all(feas @ u >= 0):
            add(u)
    if not cuts:
        return np.zeros((0, lp.dim), int)
    box = 10.0 / max(np.linalg.norm(c) for c in cuts)
    verified: set[tuple] = set()
    for _ in range(max_rounds):
        lim = box * 1e3
        ball = _ball_vertices(np.array(cuts), feas, lim)
        if ball is None:
            break                                 # the admissible cone has no interior
        verts, centre = ball
        new = on_box = 0
        for v in np.unique(np.round(verts, 12), axis=0):
            key = tuple(np.round(v, 10))
            if key in verified or np.linalg.norm(v) < 1e-12:
                continue
            t = add(v)
            if t is None:                          # on the feasibility edge: step inside
                t = add(v + 1e-9 * (centre - v))
            if t is not None and t <= 1.0 + rtol:
                verified.add(key)
                on_box += int(np.max(np.abs(v)) >= lim * (1 - 1e-9))
            else:
                new += 1
        if on_box:
            box *= 10.0
            continue
        if new == 0:
            break
    else:
        raise RuntimeError("linf cutting planes did not converge")
    return np.array(list(found.values()))


class LinfSolver(_ExactBase):
    """Exact linf optimal sets from the dual vertices of the LP (see module doc): every
    dual-feasible basis enumerated when there are at most ENUMERATE_MAX candidates, else
    the bases that cutting planes on the unit ball find (:func:`_dual_bases_by_cuts`)."""

    #: candidate row sets C(rows, dim) up to which the bases are enumerated
    ENUMERATE_MAX = 200_000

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
        self.R, self.Cu, self.dim, self.ks = R, Cu, dim, ks
        self.lp = _LinfLP(R, Cu)
        if comb(R.shape[0], dim) <= self.ENUMERATE_MAX:
            bases = _enumerate_dual_bases(R, dim)
        else:
            bases = _dual_bases_by_cuts(self.lp, self.feas)
        self.bases = bases
        self.h_all = -np.einsum("kd,kdj->kj", _basis_duals(R, bases), Cu[bases])  # per basis
        # t*(u) = max_k h_k . u over the distinct rows (degenerate bases repeat them)
        self.h, owner = np.unique(np.round(self.h_all, 12), axis=0, return_inverse=True)
        owner = owner.ravel()
        self.vertex_bases = [np.flatnonzero(owner == v) for v in range(len(self.h))]
        # primal point of each dual vertex's basis: x = X_k u
        self.X = np.linalg.solve(R[bases], Cu[bases])    # (nb, dim, 3)

    def volume(self) -> float:
        """Volume of the set {u : feas u >= 0, max_k h_k . u <= 1}, a polytope: the convex
        hull of its vertices (scipy ConvexHull, qhull); 0 where it has no interior."""
        from scipy.spatial import ConvexHull
        if len(self.h) == 0:
            return 0.0
        lim = 1e3 / np.max(np.linalg.norm(self.h, axis=1))
        for _ in range(6):                       # a box larger than the set, enlarged as needed
            ball = _ball_vertices(self.h, self.feas, lim)
            if ball is None:
                return 0.0
            verts = ball[0]
            if np.max(np.abs(verts)) < lim * (1 - 1e-9):
                break
            lim *= 1e3
        else:
            raise MechanicsError("the linf set is unbounded: some direction needs no torque")
        return float(ConvexHull(verts).volume)

    def __call__(self, U: np.ndarray, *, details: bool = True) -> Selection:
        s = self.system
        n = U.shape[0]
        feas = self.feasible(U)
        vals = U @ self.h.T                              # (N, nv)
        tmax = vals.max(axis=1)
        if not details:
            return Selection(np.where(feas, np.argmax(vals, axis=1), -1), None, None,
                             np.where(feas, tmax, np.inf), [self.map] * len(self.h))
        # primal point: among the bases of the maximising vertex, one whose x = X_k u is
        # admissible (least violation of R x <= Cu u); grouped by vertex, not by direction
        best = np.argmax(vals, axis=1)
        lam = np.zeros((n, self.p))
        viol = np.full(n, np.inf)
        b = U @ self.Cu.T                                # (N, rows)
        for v in np.unique(best[feas]):
            rows = np.flatnonzero(feas & (best == v))
            ks = self.vertex_bases[v]
            x = np.einsum("kdj,nj->nkd", self.X[ks], U[rows])           # (n_v, k_v, dim)
            vk = np.max(x @ self.R.T - b[rows, None, :], axis=2)
            j = np.argmin(vk, axis=1)
            lam[rows] = x[np.arange(rows.size), j, :self.p]
            viol[rows] = vk[np.arange(rows.size), j]
        # no known basis gives an admissible primal point (degenerate vertex): solve the LP
        scale = 1.0 + np.abs(b).max(axis=1)
        for j in np.flatnonzero(feas & ~(viol <= 1e-9 * scale)):
            sol = self.lp.solve(U[j])
            if sol is not None:
                lam[j] = sol[1][:self.p]
        F = U @ self.F0.T + lam @ self.N.T
        W = s.torques(U, F)
        norm = np.where(feas, s.norm(W), np.inf)
        index = np.where(feas, best, -1)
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
        self.slices = s.slices
        self.C, self.KF0 = self.K @ self.N, self.K @ self.F0
        r = self.C.shape[0]
        self.nu = 2 * m + r       # 2 per squared cone constraint, 1 per row (Clarabel's polish)
        d = p + 1
        # robot sums as matrix products: ||w_i||^2 = (W * W) @ ind
        self.ind = np.zeros((s.nw, m))
        for i, sl in enumerate(s.slices):
            self.ind[sl, i] = 1.0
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
        M = np.vstack([np.hstack([self.C, -np.linalg.norm(self.C, axis=1)[:, None]]),
                       np.append(np.zeros(p), -1.0)])
        bases = [list(B) for B in combinations(range(r + 1), d)
                 if abs(np.linalg.det(M[list(B)])) > 1e-12]
        self.M = M
        self.phase1_bases = np.array(bases, dtype=int).reshape(-1, d)
        self.phase1_inv = np.linalg.inv(M[self.phase1_bases]) if bases else np.zeros((0, d, d))
        self._conic = None
        self._code_ids: dict[int, int] = {}             # active-set code -> piece id

    # ----- phase I ---------------------------------------------------------------------
    def _interior_point(self, cu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Phase-I LP solved by enumerating its vertices: (lam (N, p), sig (N,)), the point
        of the admissible polyhedron {lam : C lam + c_u >= 0} deepest inside it (slack
        sig |C_j| in every row, sig <= 1); sig = -inf where it is empty."""
        n, p = cu.shape[0], self.p
        beta = np.hstack([-cu, -np.ones((n, 1))])                       # (N, r + 1)
        best = np.full(n, -np.inf)
        lam = np.zeros((n, p))
        tol = 1e-12 * (1.0 + np.abs(cu).max(axis=1))
        for B, Minv in zip(self.phase1_bases, self.phase1_inv):
            v = beta[:, B] @ Minv.T                                     # (N, p + 1)
            ok = np.all(v @ self.M.T >= beta - tol[:, None], axis=1)
            better = ok & (v[:, -1] > best)
            best = np.where(better, v[:, -1], best)
            lam[better] = v[better, :p]
        return lam, best

    # ----- phase II --------------------------------------------------------------------
    def _residuals(self, a: np.ndarray, cu: np.ndarray, x: np.ndarray):
        """Torques W = a + lam G^T (N, nw), cone slacks s_i = t^2 - ||w_i||^2 (N, m) and
        row slacks l = c_u + lam C^T (N, r) at x = (lam, t)."""
        lam, t = x[:, :-1], x[:, -1]
        W = a + lam @ self.G.T
        s = (t * t)[:, None] - (W * W) @ self.ind
        return W, s, cu + lam @ self.C.T

    def _ipm(self, a: np.ndarray, cu: np.ndarray):
        """The cone program at directions with a_i = A_i u (N, nw) and c_u (N, r), by the
        batched interior-point method in blocks: (x = (lam, t) (N, p + 1), first multipliers
        (N, m + r) for the polish, its first active-set threshold (N,), converged (N,))."""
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
            res = conic.solve_conic(self.conic_c, self.conic_G, h[sl], self.cones,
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
                thr: np.ndarray, first: np.ndarray | None = None):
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
        POLISH_ROUNDS sets; RESTARTS start again from a smaller threshold (thin admissible
        sets near the edge of feasibility, where every slack is small). Returns (lam (N, p),
        accepted (N,), the accepted active set as a bit code (N,), -1 where not accepted). Directions are grouped by
        active set: the Python loop runs over the distinct sets, not the directions."""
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
        pending = np.arange(n)
        tol = self.POLISH_TOL
        for rnd in range(self.POLISH_ROUNDS):
            if rnd in self.RESTARTS:     # thin admissible sets: a tighter first guess
                fresh = np.flatnonzero(~accepted)
                active[fresh] = below(fresh, self.RESTARTS[rnd])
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
                    rscale = tol * (lscale[sel] + z[:, p] ** 2)
                    for _ in range(self.POLISH_STEPS):
                        res, J = self._kkt(ai, ci, z, T, A)
                        if np.all(np.abs(res).max(axis=1) <= 1e-3 * rscale):
                            break                  # converged (quadratically) everywhere
                        z = z - conic.solve_batched(J, res, least_squares=True)
                    res, _ = self._kkt(ai, ci, z, T, A)
                    tt, kap, mu = z[:, p], z[:, d:d + T.size], z[:, d + T.size:]
                    _, sz, lz = self._residuals(ai, ci, z[:, :d])
                    ok = ((np.max(np.abs(res), axis=1) <= tol * (lscale[sel] + tt * tt)) & (tt > 0)
                          & np.all(kap >= -tol, axis=1) & np.all(mu >= -tol, axis=1)
                          & np.all(sz >= -tol * (tt * tt)[:, None], axis=1)
                          & np.all(lz >= -tol * lscale[sel, None], axis=1))
                lam_out[sel[ok]] = z[ok, :p]
                accepted[sel[ok]] = True
                code_out[sel[ok]] = c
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
            if not pending.size and not any(r > rnd for r in self.RESTARTS):
                break
        return lam_out, accepted, code_out

    def _kkt(self, a, cu, z, T, A):
        """Residual (N, q) and Jacobian (N, q, q) of the polish's KKT equations in
        z = (lam, t, k_T, mu_A), q = p + 1 + |T| + |A|."""
        n, q = z.shape
        p = self.p
        d = p + 1
        lam, t = z[:, :p], z[:, p]
        kap, mu = z[:, d:d + T.size], z[:, d + T.size:]
        res = np.zeros((n, q))
        J = np.zeros((n, q, q))
        CA = self.C[A]
        W = a + lam @ self.G.T
        res[:, :p] = -mu @ CA
        J[:, :p, d + T.size:] = -CA.T[None]
        for k, i in enumerate(T):
            sl = self.slices[i]
            w, Gi = W[:, sl], self.G[sl]
            gw = w @ Gi                                                   # (N, p) = G_i^T w_i
            res[:, :p] += 2.0 * kap[:, k:k + 1] * gw
            J[:, :p, :p] += 2.0 * kap[:, k, None, None] * (Gi.T @ Gi)[None]
            J[:, :p, d + k] = 2.0 * gw
            res[:, d + k] = t * t - np.einsum("nk,nk->n", w, w)
            J[:, d + k, :p] = -2.0 * gw
            J[:, d + k, p] = 2.0 * t
        res[:, p] = 1.0 - 2.0 * t * kap.sum(axis=1)
        J[:, p, p] = -2.0 * kap.sum(axis=1)
        J[:, p, d:d + T.size] = -2.0 * t[:, None]
        res[:, d + T.size:] = cu[:, A] + lam @ CA.T
        J[:, d + T.size:, :p] = CA[None]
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

    def _solve_one(self, d: np.ndarray) -> tuple[float, np.ndarray]:
        """(s*, lam*) of max s s.t. C lam + K F0 d s >= 0, ||A_i d s + G_i lam|| <= 1, for
        one direction d (3,)."""
        cl, sp, settings = self._clarabel()
        nx = 1 + self.p
        rows = [np.hstack([-(self.KF0 @ d)[:, None], -self.C])]
        b = [np.zeros(self.C.shape[0])]
        cones = [cl.NonnegativeConeT(self.C.shape[0])]
        for sl in self.slices:
            blk = np.hstack([(self.A[sl] @ d)[:, None], self.G[sl]])
            rows.append(np.vstack([np.zeros((1, nx)), -blk]))
            b.append(np.concatenate([[1.0], np.zeros(blk.shape[0])]))
            cones.append(cl.SecondOrderConeT(blk.shape[0] + 1))
        q = np.zeros(nx)
        q[0] = -1.0
        sol = cl.DefaultSolver(sp.csc_matrix((nx, nx)), q, sp.csc_matrix(np.vstack(rows)),
                               np.concatenate(b), cones, settings).solve()
        x = np.asarray(sol.x)
        return max(float(x[0]), 0.0), x[1:]

    def __call__(self, U: np.ndarray, *, details: bool = True) -> Selection:
        s = self.system
        n = U.shape[0]
        F = np.zeros((n, 2 * s.m))
        ok = self.feasible(U)
        idx = np.flatnonzero(ok)
        if idx.size:
            Uf = U[idx]
            cu, a = Uf @ self.KF0.T, Uf @ self.A.T
            lam, sig = self._interior_point(cu)
            inner = np.flatnonzero(sig > self.INTERIOR_RTOL * (1.0 + np.abs(cu).max(axis=1)))
            code = np.full(idx.size, -1, dtype=np.int64)
            if inner.size:
                x, k0, thr, conv = self._ipm(a[inner], cu[inner])
                first = self._complementary_set(a[inner], cu[inner], x, k0)
                lam_p, polished, code_p = self._polish(a[inner], cu[inner], x, k0, thr, first)
                # the piece code: the interior point's active set (one rule for every
                # converged direction, polished or not: a code that changed with the polish's
                # corrections next to a kink would make switches that are not there), else
                # the polish's; neither (rounding, a thin admissible set): Clarabel below
                bits = 1 << np.arange(first.shape[1], dtype=np.int64)
                lam[inner] = lam_p                   # x's lam where not polished
                code[inner] = np.where(conv, first.astype(np.int64) @ bits,
                                       np.where(polished, code_p, -1))
            # the rest (no interior, or the interior-point method did not converge):
            # Clarabel, then the same polish from its solution, whose slacks separate
            # the active set clearly (threshold 1e-5)
            rest = np.flatnonzero(code == -1)
            xs = np.zeros((rest.size, self.p + 1))
            for j, k in enumerate(rest):
                sk, lk = self._solve_one(Uf[k])
                xs[j] = np.append(lk / sk, 1.0 / sk) if sk > 0 else np.nan
                if sk > 0:
                    lam[k] = lk / sk
                else:
                    ok[idx[k]] = False
            good = np.all(np.isfinite(xs), axis=1)
            if good.any():
                r = rest[good]
                _, sr, lr = self._residuals(a[r], cu[r], xs[good])
                with np.errstate(all="ignore"):     # central-path multipliers at gap 1e-10 t
                    tau = self.nu / (xs[good, -1] * 1e-10)
                    k0 = np.hstack([1.0 / (tau[:, None] * sr), 1.0 / (tau[:, None] * lr)])
                    lam_p, polished, code_p = self._polish(a[r], cu[r], xs[good], k0,
                                                           np.full(r.size, 1e-5))
                lam[r[polished]] = lam_p[polished]
                code[r] = np.where(polished, code_p, -2)      # -2: the solver's own solution
            F[idx] = Uf @ self.F0.T + lam @ self.N.T
            index = np.full(n, -1)
            uniq, inv = np.unique(code, return_inverse=True)
            ids = np.array([self._code_ids.setdefault(int(c), len(self._code_ids)) for c in uniq])
            index[idx] = ids[inv.ravel()]
        else:
            index = np.full(n, -1)
        index[~ok] = -1
        F[~ok] = 0.0
        W = s.torques(U, F)
        norm = np.where(ok, s.norm(W), np.inf)
        # one smooth piece per active set (its code's stable id); the maps are all "opt"
        return Selection(index, F, W, norm, [self.map] * max(1, len(self._code_ids)))
