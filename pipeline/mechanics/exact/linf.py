"""Exact sets under the ``linf`` norm: the dual vertices of the per-direction LP (docs/method.md 3, 5).

Notation as in common.py (F = F0 u + N lam, A = T + S F0, G = S N, C = K N). The problem
at a direction u is the LP

    t*(u) = min t  s.t.  -t <= A u + G lam + H z <= t,  C lam >= -K F0 u

in x = (lam, z, t), written R x <= Cu u. Its dual, max -(Cu u)^T y s.t. R^T y = -e_t, y >= 0,
has a feasible set that does not depend on u, so t*(u) = max_k h_k . u over the dual
vertices (basic feasible y_B = R_B^{-T} (-e_t) >= 0, h_B = -Cu_B^T y_B), wherever the
primal is feasible (common.py). The vertices are found once per case: by enumerating every
basis when there are few candidates (:func:`_enumerate_dual_bases`), else by cutting planes
on the unit ball {u : t*(u) <= 1}, a polytope (:func:`_dual_bases_by_cuts`). The radius is
r = 1 / t*, piecewise linear in 1 / r with the vertex k as the piece; the primal point
(forces, torques) at u comes from the basis of the maximising dual vertex, x = R_B^{-1} Cu_B u.
The volume is that of the polytope {u : feas u >= 0, max_k h_k . u <= 1}.

Bias terms (common.py): the right-hand side is affine, R x <= Cu u + c0 with
c0 = (-a0, a0, K f0), and the dual objective gains -c0^T y: t*(u) = max_k (h_k . u + g_k),
g_k = -c0_B^T y_B, over the same vertices, so hold_torque = t*(0) = max_k g_k. The set
{u : feas u + feas0 >= 0, h_k . u + g_k <= 1} is still a polytope, convex, and contains 0
when hold_torque <= 1; its first exit along d is then in closed form,

    r(d) = min( min_{k : h_k . d > 0} (1 - g_k) / (h_k . d),
                min_{j : feas_j . d < 0} feas0_j / (-feas_j . d) ),

(0 through a homogeneous feasibility row, feas0_j = 0), with the facet attaining it as the
piece; r kinks across the planes c_k a_j - c_j a_k = 0 between two facets a . u <= c. The
cutting planes work on the same polytope (cuts h . u <= 1 - g), and its volume is that of
the star-shaped set of the first exit, since it is convex and contains 0. A spatial system
(6-D u) keeps the LP with pyramid cones (rows of K); circular cones make it a second-order
cone program (per_robot_conic.py's path).
"""
from __future__ import annotations

from functools import cached_property
from itertools import combinations
from math import comb

import numpy as np

from pipeline.errors import SolverError, UnboundedError
from pipeline.mechanics.directions import spatial
from pipeline.mechanics.exact.common import ExactSolver, torque_scale
from pipeline.mechanics.selection import Selection
from pipeline.mechanics.system import System


def _basis_duals(R: np.ndarray, bases: np.ndarray) -> np.ndarray:
    """Dual multipliers y_B = R_B^{-T} (-e_t) (nb, dim) of the linf LP for bases (nb, dim)
    of invertible row sets; y_B >= 0 is dual feasibility, and h = -Cu_B^T y_B the vertex.

    Where some R_B is singular in floating point (columns of very different scales, e.g.
    torque limits 1e-12: LU finds an exact zero pivot), the whole batch is solved with the
    columns of R scaled to unit norm, R = Rs D: y_B = Rs_B^{-T} (-e_t / D_t), the same
    multipliers; a basis singular even so gets NaN (not dual feasible)."""
    RB = R[bases]
    e_t = np.zeros(R.shape[1])
    e_t[-1] = 1.0
    rhs = -np.broadcast_to(e_t, RB.shape[:2])[..., None]
    try:
        return np.linalg.solve(np.transpose(RB, (0, 2, 1)), rhs)[..., 0]
    except np.linalg.LinAlgError:
        pass
    nrm = np.maximum(np.linalg.norm(R, axis=0), 1e-300)
    RsT = np.transpose((R / nrm)[bases], (0, 2, 1))
    out = np.full(RB.shape[:2], np.nan)
    sign, _ = np.linalg.slogdet(RsT)
    ok = sign != 0
    out[ok] = np.linalg.solve(RsT[ok], rhs[ok] / nrm[-1])[..., 0]
    return out


def _distinct_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of a (k, j), and the index of each row's distinct row (k,): rows
    are the same where they agree to 12 decimals relative to the array's largest entry
    (degenerate bases repeat a dual vertex up to rounding); each distinct row is the first
    of its rows, unrounded (rounding at an absolute 12 decimals made the vertices of tiny
    torque maps, small masses or large torque limits, 0)."""
    big = float(np.abs(a).max(initial=0.0))
    key = np.round(a / big, 12) if big > 0 else a
    _, first, owner = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return a[first], owner.ravel()


def _enumerate_dual_bases(R: np.ndarray, dim: int) -> np.ndarray:
    """Every dual-feasible basis of the linf LP (module doc): row sets B (dim,) with R_B
    invertible and y_B >= 0 (:func:`_basis_duals`). Shape (nb, dim).

    Invertible: |det R_B| > 1e-10, or the same of R with its columns scaled to unit norm
    (the variables lam, z, t have their own units: large torque limits shrink the lam and
    z columns, and with them every det, without making R_B any closer to singular)."""
    found = []
    combos = np.array(list(combinations(range(R.shape[0]), dim)))
    Rs = R / np.maximum(np.linalg.norm(R, axis=0), 1e-300)
    for chunk in np.array_split(combos, max(1, len(combos) // 20000)):
        ch = chunk[(np.abs(np.linalg.det(R[chunk])) > 1e-10) | (np.abs(np.linalg.det(Rs[chunk])) > 1e-10)]
        if len(ch):
            found.append(ch[np.all(_basis_duals(R, ch) >= -1e-11, axis=1)])
    return np.vstack(found) if found else np.zeros((0, dim), int)


#: HiGHS's primal and dual feasibility tolerances in the LP of :class:`_LinfLP`
FEAS_TOL = 1e-10


class _LinfLP:
    """The linf LP  min t s.t. R x <= Cu u + c0  at one acceleration (c0 None: no offset),
    by HiGHS (scipy linprog, dual simplex, so the solution is basic), and an optimal basis
    read off it."""

    def __init__(self, R: np.ndarray, Cu: np.ndarray, c0: np.ndarray | None = None):
        from scipy.optimize import linprog
        self.R, self.Cu, self.c0, self._linprog = R, Cu, c0, linprog
        self.dim = R.shape[1]
        self.c = np.zeros(self.dim)
        self.c[-1] = 1.0

    def solve(self, u: np.ndarray):
        """(t*, x*, y*) at u, or None where the LP is infeasible or fails. HiGHS's primal
        and dual feasibility tolerances are FEAS_TOL (its default, 1e-7, where that fails):
        at its default a vertex of the cutting planes could keep an LP value above
        1 + 1e-9 with a basis already cut, and the planes never closed
        (random_spec(default_rng(8749)), m = 3, optimal_force)."""
        b = self.rhs(u)
        res = self._linprog(self.c, A_ub=self.R, b_ub=b, bounds=(None, None), method="highs-ds",
                            options=dict(primal_feasibility_tolerance=FEAS_TOL,
                                         dual_feasibility_tolerance=FEAS_TOL))
        if res.status not in (0, 2):         # 2: infeasible, whatever the tolerance
            res = self._linprog(self.c, A_ub=self.R, b_ub=b, bounds=(None, None),
                                method="highs-ds")
        if res.status != 0:
            return None
        return float(res.fun), np.asarray(res.x), -np.asarray(res.ineqlin.marginals)

    def rhs(self, u: np.ndarray) -> np.ndarray:
        """The right-hand side Cu u + c0 (rows,)."""
        return self.Cu @ u if self.c0 is None else self.Cu @ u + self.c0

    def cut(self, B: np.ndarray) -> tuple[np.ndarray, float]:
        """(h, g) of the dual vertex of basis B: its bound t*(u) >= h . u + g."""
        y = _basis_duals(self.R, B[None])[0]
        return -(y @ self.Cu[B]), (0.0 if self.c0 is None else float(-(y @ self.c0[B])))

    def basis(self, u: np.ndarray):
        """(t*, B): the optimal value and a dual-feasible basis B (dim rows: those with
        positive multipliers first, then the tightest rows, as long as they stay independent),
        or (t*, None) when no such basis is found, or None where the LP is infeasible."""
        sol = self.solve(u)
        if sol is None:
            return None
        t, x, y = sol
        b = self.rhs(u)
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


def _ball_vertices(h: np.ndarray, feas: np.ndarray, lim: float, *, c: np.ndarray | None = None,
                   feas0: np.ndarray | None = None):
    """Vertices (V, 3) of the polytope {u : h_k . u <= c_k, feas_j . u + feas0_j >= 0,
    |u_i| <= lim} (c = 1, feas0 = 0 when None) (scipy HalfspaceIntersection, qhull, from its
    Chebyshev centre found by HiGHS), and that centre; None where it has no interior."""
    from scipy.optimize import linprog
    from scipy.spatial import HalfspaceIntersection

    c = -np.ones(len(h)) if c is None else -c
    f0 = np.zeros(len(feas)) if feas0 is None else -feas0
    halfs = [np.c_[h, c], np.c_[-feas, f0],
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
                        max_rounds: int = 200, *, feas0: np.ndarray | None = None,
                        level: float = 1.0) -> np.ndarray:
    """Dual-feasible bases of the linf LP found by cutting planes, for systems too large to
    enumerate. The unit ball  A = {u : feas u + feas0 >= 0, t*(u) <= 1}  is a polytope
    (t* = max_k h_k . u + g_k over the dual vertices, module doc; feas0 = 0, g = 0 without
    bias). Start from the cuts h . u <= 1 - g of LP bases at u = 0 (with bias) and at
    directions spread over the sphere, inside a box; compute the vertices of the current
    outer polytope (scipy HalfspaceIntersection, qhull); solve the LP at each vertex and add
    the cut of its basis where t* > 1 + rtol. When every vertex has t* <= 1 + rtol (and none
    lies on the box, which is then enlarged) the outer polytope is A: every dual vertex that
    is maximal for some admissible direction has been found. ``level``: the ball is
    {t* <= level} (the LP's t is ``level`` times t* where its torque rows are scaled,
    LinfSolver.torque_scale). Shape (nb, dim)."""
    found: dict[tuple, np.ndarray] = {}
    cuts: list[np.ndarray] = []
    rhs: list[float] = []

    def add(u) -> float | None:
        out = lp.basis(u)
        if out is None:
            return None
        t, B = out
        if B is not None and tuple(B) not in found:
            found[tuple(B)] = B
            h, g = lp.cut(B)
            cuts.append(h)
            rhs.append(level - g)
        return None if t is None else t / level

    seeds = spatial(64) if feas0 is None else np.vstack([np.zeros((1, 3)), spatial(64)])
    f0 = np.zeros(len(feas)) if feas0 is None else feas0
    for u in seeds:
        if np.all(feas @ u + f0 >= 0):
            add(u)
    if not cuts:
        # no seed admissible: a thin admissible cone (nearly frictionless contacts, e.g.
        # random_spec(default_rng(51)), m = 3, mu < 0.05, admits little more than pure
        # rotations): start from its Chebyshev centre in the unit box
        cone = _ball_vertices(np.zeros((0, 3)), feas, 1.0, feas0=feas0)
        if cone is not None:
            add(cone[1])
    if not cuts:
        return np.zeros((0, lp.dim), int)
    # the polytope is handled in x = u / scale, scale = level / max |h| (the ball's size): the
    # ball scales with the torque limits, and the vertices' rounding below and qhull's and
    # HiGHS's tolerances are absolute (limits 1e-3 of random_spec's made the vertices of a
    # ball of radius ~1e-2 violate their own cuts by more than rtol, every round)
    scale = level / max(np.linalg.norm(c) for c in cuts)
    box = 10.0
    if feas0 is not None:            # the biased ball reaches (1 - g) / |h| from the origin
        box *= max(1.0, max(rhs) / level)
    verified: set[tuple] = set()
    for _ in range(max_rounds):
        lim = box * 1e3
        # the cuts h . u <= level - g as (h scale / level) . x <= 1 - g / level
        ball = _ball_vertices(np.array(cuts) * (scale / level), feas, lim,
                              c=np.array(rhs) / level,
                              feas0=None if feas0 is None else feas0 / scale)
        if ball is None:
            break                                 # the admissible cone has no interior
        verts, centre = ball
        new = on_box = 0
        for v in np.unique(np.round(verts, 12), axis=0):
            key = tuple(np.round(v, 10))
            if key in verified or (feas0 is None and np.linalg.norm(v) < 1e-12):
                continue
            t = add(v * scale)
            if t is None:                          # on the feasibility edge: step inside
                t = add((v + 1e-9 * (centre - v)) * scale)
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
        raise SolverError(f"linf cutting planes did not converge in {max_rounds} rounds "
                          f"({len(found)} dual vertices found)")
    return np.array(list(found.values()))


#: with more distinct dual vertices than this, t* is evaluated over those on their convex hull
LIVE_MIN = 64


def _hull_vertices(P: np.ndarray) -> np.ndarray:
    """The indices (sorted) of the rows of P (k, 3), or of (h, g) rows (k, 4), that are
    vertices of their convex hull (scipy ConvexHull, qhull), and of every row within
    1e-9 max|P| of one (the same vertex from other bases, apart by rounding: qhull keeps
    one of them, the maximiser may be another, and its bases give the primal point):
    max_k P_k . (u[, 1]) is attained at one of them for every u, so t*(u) = max_k h_k . u
    (+ g_k) and its maximising vertex are those over every row (a row inside the hull, or
    inside a face, is never the only maximiser). All rows where there are at most LIVE_MIN
    or qhull fails (a flat set)."""
    from scipy.spatial import ConvexHull, QhullError

    if len(P) <= LIVE_MIN:
        return np.arange(len(P))
    try:
        V = ConvexHull(P).vertices
    except (QhullError, ValueError):
        return np.arange(len(P))
    near = np.linalg.norm(P[:, None, :] - P[V][None, :, :], axis=2).min(axis=1)
    return np.flatnonzero(near <= 1e-9 * max(1.0, float(np.abs(P).max())))


class LinfSolver(ExactSolver):
    """Exact linf optimal sets from the dual vertices of the LP (see module doc): every
    dual-feasible basis enumerated when there are at most ENUMERATE_MAX candidates, else
    the bases that cutting planes on the unit ball find (:func:`_dual_bases_by_cuts`)."""

    #: candidate row sets C(rows, dim) up to which the bases are enumerated
    ENUMERATE_MAX = 200_000
    #: the cone rows keep weight 1 while |G| / |C| is within 2^+-this (see __init__)
    KAPPA_FREE_BITS = 20

    def __init__(self, system: System, balance: str):
        super().__init__(system, balance)
        s = system
        ks = [h.shape[1] for h in s.H]
        dim = self.p + sum(ks) + 1
        Hz = np.zeros((s.nw, sum(ks)))
        off = 0
        for i, sl in enumerate(s.slices):
            Hz[sl, off:off + ks[i]] = s.H[i]
            off += ks[i]
        G = s.S @ self.N                                 # (nw, p)
        # the torque rows times ts (common.torque_scale; the cone rows and the t column are
        # of scale 1): the LP's t is then ts t*, its dual vertices ts h, ts g (divided by ts
        # below)
        ts = self.torque_scale = torque_scale(np.hstack([G, Hz]))
        A = ts * (s.T + s.S @ self.F0)                   # (nw, 3)
        G, Hz = ts * G, ts * Hz
        one = np.ones((s.nw, 1))
        # the cone rows weighted by kappa (a power of 2, exact): their multipliers are about
        # |G| / (kappa |C|) of the torque rows', and h, t* do not depend on kappa; so where
        # the torque weights are far from the cones' scale (torque limits of 1e12: |G| ~
        # 1e-12) kappa brings the multipliers to the scale of the dual-feasibility tests
        ratio = float(np.abs(G).max(initial=0.0)) / max(float(np.abs(self.K @ self.N).max(initial=0.0)), 1e-300)
        e = int(np.round(np.log2(ratio))) if ratio > 0 else 0
        kappa = 2.0 ** e if abs(e) > self.KAPPA_FREE_BITS else 1.0
        C = kappa * (self.K @ self.N)
        R = np.vstack([np.hstack([G, Hz, -one]), np.hstack([-G, -Hz, -one]),
                       np.hstack([-C, np.zeros((C.shape[0], sum(ks) + 1))])])
        Cu = np.vstack([-A, A, kappa * (self.K @ self.F0)])
        self.R, self.Cu, self.dim, self.ks = R, Cu, dim, ks
        # the offsets (module doc): a0 = w0 + S f0, c0 = (-a0, a0, K f0)
        self.c0 = None
        if self.has_bias:
            a0 = ts * (s.w0 + s.S @ self.f0)
            self.c0 = np.concatenate([-a0, a0, kappa * (self.K @ self.f0)])
        self.lp = _LinfLP(R, Cu, self.c0)
        enumerate_all = comb(R.shape[0], dim) <= self.ENUMERATE_MAX
        hold = None                  # t*(0) by one LP where the vertices are not all known
        if self.has_bias and not enumerate_all:
            sol = self.lp.solve(np.zeros(3)) if self.feasible(np.zeros((1, 3)))[0] else None
            hold = np.inf if sol is None else sol[0] / ts
        if enumerate_all:
            bases = _enumerate_dual_bases(R, dim)
        elif hold is None or hold <= 1.0:
            bases = _dual_bases_by_cuts(self.lp, self.feas, level=ts,
                                        feas0=self.feas0 if self.has_bias else None)
        else:                        # cannot hold: the first exit is 0, no set to describe
            bases = np.zeros((0, dim), int)
        self.bases = bases
        y = _basis_duals(R, bases)
        self.h_all = -np.einsum("kd,kdj->kj", y, Cu[bases]) / ts  # per basis
        if not self.has_bias:
            # t*(u) = max_k h_k . u over the distinct rows (degenerate bases repeat them)
            self.h, owner = _distinct_rows(self.h_all)
            self.g = np.zeros(len(self.h))
        else:
            # t*(u) = max_k h_k . u + g_k over the distinct (h, g)
            self.g_all = -np.einsum("kd,kd->k", y, self.c0[bases]) / ts
            hg, owner = _distinct_rows(np.c_[self.h_all, self.g_all])
            self.h, self.g = hg[:, :3], hg[:, 3]
        owner = owner.ravel()
        self.vertex_bases = [np.flatnonzero(owner == v) for v in range(len(self.h))]
        self.live = _hull_vertices(self.h if not self.has_bias else np.c_[self.h, self.g])
        # primal point of each dual vertex's basis: x = X_k u (+ x0_k with bias)
        self.X = np.linalg.solve(R[bases], Cu[bases])    # (nb, dim, 3)
        if self.has_bias:
            self.x0 = np.linalg.solve(R[bases], self.c0[bases][..., None])[..., 0]   # (nb, dim)
            # hold_torque = t*(0) = max_k g_k over every dual vertex, where 0 is feasible
            if hold is None:
                hold = (float(self.g_all.max()) if len(self.g) and self.feasible(np.zeros((1, 3)))[0]
                        else np.inf)
            self.hold_torque = float(hold)

    def exact_volume(self) -> float:
        """Volume of the set {u : feas u + feas0 >= 0, max_k h_k . u + g_k <= 1}, a
        polytope: the convex hull of its vertices (scipy ConvexHull, qhull); 0 where it has
        no interior or where the object cannot be held (hold_torque > 1: first exit 0)."""
        from scipy.spatial import ConvexHull, QhullError
        if len(self.h) == 0 or self.hold_torque > 1.0:
            return 0.0
        lim = 1e3 / np.max(np.linalg.norm(self.h, axis=1))
        if self.has_bias:
            lim *= max(1.0, float(np.max(1.0 - self.g)))
        bias = dict(c=1.0 - self.g, feas0=self.feas0) if self.has_bias else {}
        try:
            for _ in range(6):                   # a box larger than the set, enlarged as needed
                ball = _ball_vertices(self.h, self.feas, lim, **bias)
                if ball is None:
                    return 0.0
                verts = ball[0]
                if np.max(np.abs(verts)) < lim * (1 - 1e-9):
                    break
                lim *= 1e3
            else:
                raise UnboundedError("the linf set is unbounded: some direction needs no torque")
            return float(ConvexHull(verts).volume)
        except QhullError as exc:
            cause = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise SolverError(f"linf volume: qhull could not build the set's polytope "
                              f"(badly scaled or flat; {cause})") from None

    @cached_property
    def _exit_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The facets a . u <= c of :meth:`_facets` as (a / c for c > 0 (F, 3), a for c = 0
        (relative 1e-12) together with the homogeneous feasibility rows' -feas (G, 3))."""
        a, c = self._facets()
        zero = c <= 1e-12 * np.maximum(1.0, np.linalg.norm(a, axis=1))
        cones = -self.feas[self._homogeneous_rows()]
        return a[~zero] / c[~zero, None], np.vstack([a[zero], cones])

    def _facets(self) -> tuple[np.ndarray, np.ndarray]:
        """The set as {u : a_k . u <= c_k}: (a (F, 3), c (F,)), the dual vertices
        (a = h, c = 1 - g) then the feasibility rows with feas0 != 0 (a = -feas, c = feas0);
        the homogeneous rows are cones (:meth:`ExactSolver._cone_blocked`)."""
        inhom = ~self._homogeneous_rows()
        return (np.vstack([self.h, -self.feas[inhom]]),
                np.concatenate([1.0 - self.g, self.feas0[inhom]]))

    def kink_planes(self) -> np.ndarray:
        """Planes through the origin where r may kink: without bias (h_j - h_k) . u = 0
        between every two dual vertices, where t* may switch from one to the other (shape
        (nv (nv - 1) / 2, 3)); with bias (c_k a_j - c_j a_k) . u = 0 between every two
        facets a . u <= c (:meth:`_facets`), where the first exit switches facet."""
        if not self.has_bias:
            j, k = np.triu_indices(len(self.h), 1)
            return self.h[j] - self.h[k]
        if self.hold_torque > 1.0:
            return np.zeros((0, 3))
        a, c = self._facets()
        j, k = np.triu_indices(len(c), 1)
        return c[k, None] * a[j] - c[j, None] * a[k]

    def _first_exit_biased(self, U: np.ndarray, *, details: bool) -> tuple[np.ndarray, Selection]:
        """The first exit in closed form (module doc): r (N,) and the Selection at r d; the
        piece key is the facet attaining r (its row in :attr:`_exit_rows`; F for an unbounded
        ray), -1 where r = 0."""
        n = U.shape[0]
        if self.hold_torque > 1.0:
            r, piece = np.zeros(n), np.full(n, -1)
        else:
            # r = 1 / max_k (a_k / c_k) . d over the facets with c_k > 0 (one product, as
            # without bias); a facet through the origin (c_k = 0) blocks d where a_k . d > 0
            scaled, through = self._exit_rows
            q = U @ scaled.T                             # (N, F)
            piece = np.argmax(q, axis=1) if len(scaled) else np.zeros(n, int)
            qmax = q[np.arange(n), piece] if len(scaled) else np.zeros(n)
            with np.errstate(divide="ignore"):
                r = np.where(qmax > 0, 1.0 / qmax, np.inf)
            piece = np.where(qmax > 0, piece, len(scaled))
            if len(through):
                scale = np.linalg.norm(U, axis=1)[:, None] * np.linalg.norm(through, axis=1)[None, :]
                blocked = np.any(U @ through.T > 1e-10 * scale, axis=1)
                r, piece = np.where(blocked, 0.0, r), np.where(blocked, -1, piece)
        if not details:
            return r, self._selection(ok=r > 0, piece=piece, forces=None, torques=None,
                                      norm=np.where(r > 0, 1.0, np.inf))
        P = U * np.where(np.isfinite(r), r, 0.0)[:, None]
        sel = self(P, details=True)
        return r, Selection(index=np.where(r > 0, 0, -1), piece=piece, forces=sel.forces,
                            torques=sel.torques, norm=sel.norm, maps=sel.maps)

    def __call__(self, U: np.ndarray, *, details: bool = True) -> Selection:
        """t*(u) and (with ``details``) the primal point at accelerations U (N, 3); the
        piece key is the maximising dual vertex."""
        s = self.system
        n = U.shape[0]
        feas = self.feasible(U)
        if not len(self.h):                              # no vertex known: the object cannot be held
            feas = np.zeros(n, bool)
            zero = lambda k: np.zeros((n, k))
            return self._selection(ok=feas, piece=np.full(n, -1), forces=zero(2 * s.m) if details else None,
                                   torques=zero(s.nw) if details else None, norm=np.full(n, np.inf))
        vals = U @ self.h[self.live].T                   # (N, live vertices)
        if self.has_bias:
            vals += self.g[self.live]
        arg = np.argmax(vals, axis=1)
        tmax = np.take_along_axis(vals, arg[:, None], axis=1)[:, 0]     # = vals.max(axis=1)
        best = self.live[arg]
        if not details:
            return self._selection(ok=feas, piece=best, forces=None,
                                   torques=None, norm=np.where(feas, tmax, np.inf))
        # primal point: among the bases of the maximising vertex, one whose x = X_k u is
        # admissible (least violation of R x <= Cu u); grouped by vertex, not by direction
        lam = np.zeros((n, self.p))
        viol = np.full(n, np.inf)
        b = U @ self.Cu.T                                # (N, rows)
        if self.has_bias:
            b += self.c0
        for v in np.unique(best[feas]):
            rows = np.flatnonzero(feas & (best == v))
            ks = self.vertex_bases[v]
            x = np.einsum("kdj,nj->nkd", self.X[ks], U[rows])           # (n_v, k_v, dim)
            if self.has_bias:
                x += self.x0[ks][None]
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
        if self.has_bias:
            F += self.f0
        W = s.torques(U, F, offset=True)
        return self._selection(ok=feas, piece=best, forces=F, torques=W,
                               norm=np.where(feas, s.norm(W), np.inf))
