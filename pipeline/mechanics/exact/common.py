"""What the exact solvers share: the parametrised balance, its feasibility cone, a base class.

Notation (docs/method.md 3, 5). The forces satisfying the balance E F = b u are
F = F0 u + N lam (:func:`pipeline.mechanics.system.parametrise`; lam (p,) the internal
forces); the weighted torques of robot i are

    w_i = A_i u + G_i lam + H_i z_i,   A = T + S F0,  G = S N   (unprojected),

and the cones K F >= 0 read C lam >= -K F0 u with C = K N. Every exact solver minimises a
norm of w over (lam, z) subject to the cones, per direction u.

Feasibility (an admissible lam exists at u) does not depend on the norm. By Farkas' lemma
it holds iff y^T K F0 u >= 0 for every extreme ray y of {y >= 0 : C^T y = 0}
(:func:`feasibility_rays`, enumerated once per case), and R u = 0 (the balance's range
condition). So the feasible directions are a polyhedral cone {u : feas u >= 0}, whose facets
are known planes where r jumps to 0 (Case uses them as quadrature breaks).

Bias terms (gravity, motion; docs/method.md): E F = b u + b0 and w = T u + w0 + S F + H z
make F = F0 u + f0 + N lam and every solver's data affine in u, (A u + a0, K F0 u + K f0),
a0 = w0 + S f0; feasibility becomes feas u + feas0 >= 0 (feas0 = y^T K f0 per ray), a
polyhedron that need not contain 0. The set is then read by its first exit along each ray
(:meth:`ExactSolver.first_exit`): 0 where the policy cannot hold the object
(``hold_torque`` = t*(0) > 1), else, the optimal sets being convex and containing 0, the
largest s with t*(s d) <= 1, which each solver answers from its own program. Rows with
feas0 = 0 stay cones through the origin across which r jumps (:meth:`ExactSolver.jump_planes`).
Without bias f0 = 0, a0 = 0, feas0 = 0, hold_torque = 0, and every solver takes the
homogeneous path: r = 1 / t*(d).
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

from pipeline.errors import SolverError
from pipeline.mechanics.policies import ForceMap
from pipeline.mechanics.selection import Selection
from pipeline.mechanics.system import System, null_basis, parametrise


def feasibility_rays(KN: np.ndarray) -> np.ndarray:
    """Extreme rays y (rows, unit) of {y >= 0 : KN^T y = 0}, KN of shape (r, p): every
    minimal row set S whose columns KN_S^T have a one-dimensional null space spanned by a
    positive vector (enumerated, so for the small r of a few contacts). Shape (k, r)."""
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


#: cube_order: cubes per axis of the grid over [-1, 1]^3 (q^3 <= 65536: uint16 keys); the
#: fewest directions a solver's direction_order reorders
ORDER_CUBES = 16
ORDER_MIN = 512


#: the torque rows of an exact solver's program keep weight 1 while their largest entry is
#: within 2^+-this of 1 (:func:`torque_scale`)
TORQUE_FREE_BITS = 6


def torque_scale(rows: np.ndarray) -> float:
    """The weight ts = 2^-e (a power of 2: the scaling is exact) that brings the largest
    |entry| of the torque rows ``rows`` (torques per unit internal force, over the torque
    limits) within a factor 2 of 1, e = round(log2 max |rows|); 1 where |e| <= TORQUE_FREE_BITS
    (so that ordinary systems are computed bit for bit as before) or the rows are 0. The
    programs' t is then ts t*. Their tolerances are partly absolute (HiGHS, qhull, the
    determinant and certificate tests): torque limits 1e4 or 1e-4 times those of a random
    system moved radii by up to 0.9 before."""
    big = float(np.abs(rows).max(initial=0.0))
    e = int(np.round(np.log2(big))) if big > 0 else 0
    return 2.0 ** -e if abs(e) > TORQUE_FREE_BITS else 1.0


def row_norms(U: np.ndarray) -> np.ndarray:
    """|u| of each row of U (N, k): np.linalg.norm(U, axis=1), the same sum in the same
    order (bit for bit), one column at a time instead of numpy's reduction along the short
    axis (which costs more than the products)."""
    sq = U[:, 0] * U[:, 0]
    for c in range(1, U.shape[1]):
        sq = sq + U[:, c] * U[:, c]
    return np.sqrt(sq)


def cube_order(U: np.ndarray, q: int = ORDER_CUBES) -> np.ndarray:
    """A permutation (N,) of the directions U (N, 3) (nonzero, finite) that groups them by
    the cube of a q x q x q grid over [-1, 1]^3 that u / |u| falls in, cube (i, j, k) =
    floor((u / |u| + 1) q / 2) clipped to [0, q - 1], cubes in lexicographic order, the given
    order inside a cube (a stable radix sort of uint16 keys): neighbouring directions end up
    next to each other."""
    scale = (0.5 * q) / row_norms(U)
    key = np.zeros(U.shape[0], np.uint16)
    for c in range(3):      # u_c (q / 2) / |u| + q / 2 >= 0 up to rounding: truncation floors
        v = (U[:, c] * scale + 0.5 * q).astype(np.uint16)
        np.minimum(v, q - 1, out=v)
        key *= q
        key += v
    return np.argsort(key, kind="stable")


class ExactSolver:
    """Base of the exact solvers: the parametrisation and the feasibility polyhedron.

    A solver is called as ``solver(U (N, 3), details=...)`` at accelerations U and returns
    a :class:`~pipeline.mechanics.selection.Selection` of the optimum there (norm t*(u),
    forces and torques at u), whose maps are the one label map ``opt`` (index 0 where
    feasible) and whose piece keys are the solver's own, each a pure function of u. The
    first exit along directions is :meth:`first_exit`, the norm at u = 0 ``hold_torque``.

    Attributes:
        system: the System.  F0 (2m, 3), f0 (2m,), N (2m, p), K (r, 2m): the
            parametrisation F = F0 u + f0 + N lam.
        p: dim lam.  feas (k, 3), feas0 (k,): u is feasible iff feas @ u + feas0 >= 0
            (module doc; feas0 = 0 without bias).
        has_bias: whether the system has bias terms (else every offset is 0).
        hold_torque: t*(0), the least torque norm that holds the object (inf where no
            distribution does; 0 without bias).
        map: the label map of every feasible direction.
    """

    hold_torque: float = 0.0

    def __init__(self, system: System, balance: str, *, equalities: bool = False):
        self.system = system
        self.has_bias = system.has_bias
        par = parametrise(system, balance, equalities=equalities)
        self.F0, self.N, self.K, self.p = par.F0, par.N, par.K, par.p
        self.f0 = par.f0
        rays = feasibility_rays(self.K @ self.N)
        feas = rays @ self.K @ self.F0                   # feasible iff feas @ u + feas0 >= 0
        feas0 = rays @ self.K @ self.f0
        # a ray can give an identically zero row (a frictionless contact's opposite cone rows
        # +-t cancel): only rounding is left of it, and its sign is noise
        size = np.linalg.norm(feas, axis=1)
        keep = size > 1e-12 * max(1.0, float(np.abs(self.K @ self.F0).max(initial=0.0)))
        if self.has_bias:        # a row with feas = 0 but feas0 != 0 still decides holding
            keep |= np.abs(feas0) > 1e-12 * max(1.0, float(np.abs(self.K @ self.f0).max(initial=0.0)))
        self.feas = np.vstack([feas[keep], par.R, -par.R])     # R u + r0 = 0: two inequalities
        self.feas0 = np.concatenate([feas0[keep], par.r0, -par.r0])
        # the offsets' own size: a feas0 below 1e-10 of it is rounding
        self._offset_scale = float(np.abs(np.concatenate([self.K @ self.f0, par.r0])).max(initial=0.0))
        self.map = ForceMap("opt", "opt", "", np.zeros((2 * system.m, 3)))

    def feasible(self, U: np.ndarray) -> np.ndarray:
        """Whether an admissible force distribution exists at each acceleration (N,)."""
        if self.feas.size == 0:
            return np.ones(U.shape[0], bool)
        # every row k: feas_k . u (+ feas0_k) >= -1e-10 (|u| |feas_k| (+ offset scale)), one
        # row at a time (a reduction along the short axis costs more than the products)
        ulen = row_norms(U)
        fn = np.linalg.norm(self.feas, axis=1)
        prod = U @ self.feas.T
        ok = np.ones(U.shape[0], bool)
        for k in range(self.feas.shape[0]):
            if not self.has_bias:
                ok &= prod[:, k] >= -1e-10 * (ulen * fn[k])
            else:
                ok &= prod[:, k] + self.feas0[k] >= -1e-10 * (ulen * fn[k] + self._offset_scale)
        return ok

    def _homogeneous_rows(self) -> np.ndarray:
        """Mask (k,) of the feasibility rows with feas0 = 0 (relative 1e-12): cones through
        the origin (every row without bias)."""
        size = np.linalg.norm(self.feas, axis=1)
        return np.abs(self.feas0) <= 1e-12 * np.maximum(size, 1.0)

    def _cone_blocked(self, U: np.ndarray) -> np.ndarray:
        """Directions (N,) that leave the feasible set at once through a homogeneous row
        (feas0 = 0, feas . d < 0): their first exit is 0."""
        f = self.feas[self._homogeneous_rows()]
        if not len(f):
            return np.zeros(U.shape[0], bool)
        scale = np.linalg.norm(U, axis=1)[:, None] * np.linalg.norm(f, axis=1)[None, :]
        return np.any(U @ f.T < -1e-10 * scale, axis=1)

    def jump_planes(self) -> np.ndarray:
        """Planes through the origin (rows (k, 3)) across which the first exit jumps: the
        homogeneous feasibility rows (all of feas without bias); empty where the object
        cannot be held (r = 0 everywhere)."""
        if self.hold_torque > 1.0:
            return np.zeros((0, 3))
        return self.feas[self._homogeneous_rows()]

    def first_exit(self, U: np.ndarray, *, details: bool = False) -> tuple[np.ndarray, Selection]:
        """First exit r(d) = sup{s >= 0 : s' d in A for all s' in [0, s]} along the rows of
        U (N, 3) (any length), and the Selection at the boundary points r d: piece keys,
        and with ``details`` the forces (N, 2m) and torques (N, nw) there. Without bias
        r = 1 / t*(d) and the point is the scaled optimum at d; with bias each solver's
        :meth:`_first_exit_biased`. r is 0 everywhere when hold_torque > 1, inf along a
        direction that needs no torque."""
        if self.has_bias:
            return self._first_exit_biased(U, details=details)
        sel = self(U, details=details)
        with np.errstate(divide="ignore"):
            r = 1.0 / sel.norm
        if not details:
            return r, sel
        scale = np.where(np.isfinite(r), r, 0.0)[:, None]
        norm = np.where(np.isfinite(sel.norm), sel.norm * scale[:, 0], np.inf)
        return r, Selection(index=sel.index, piece=sel.piece, forces=sel.forces * scale,
                            torques=sel.torques * scale, norm=norm, maps=sel.maps)

    def _first_exit_biased(self, U: np.ndarray, *, details: bool) -> tuple[np.ndarray, Selection]:
        raise SolverError(f"{type(self).__name__} does not take bias terms")

    def direction_order(self, U: np.ndarray) -> np.ndarray | None:
        """A permutation (N,) of the directions U (N, 3) in which this solver evaluates them
        faster (Case evaluates U[order] and returns the results in U's order), or None: the
        given order. A solver's result at a direction must not depend on this order beyond
        its certificate's tolerance."""
        return None

    def exact_volume(self) -> float | None:
        """The set's volume in closed form where the solver knows it, else None (Case then
        integrates r^3 / 3 over the sphere)."""
        return None

    def ellipsoid_pieces(self):
        """(quad (K, 6), choice(U, piece) -> index (N,)) where the solver knows pieces on
        which r is part of an ellipsoid u^T Q_k u = 1 (quad: sets.ellipsoid_volume_by_meridians'
        coefficients; index k, -1 where r = 0, -2 elsewhere), for the volume; None by
        default."""
        return None

    def kink_planes(self) -> np.ndarray:
        """Planes through the origin (rows (k, 3)) across which r kinks, where the solver
        knows them in closed form (quadrature breaks); none by default."""
        return np.zeros((0, 3))

    def kink_quadrics(self) -> np.ndarray:
        """Quadric cones d^T D d = 0 (symmetric D, (k, 3, 3)) across which r kinks, where
        the solver knows them in closed form (quadrature breaks); none by default."""
        return np.zeros((0, 3, 3))

    def _selection(self, *, ok: np.ndarray, piece: np.ndarray, forces, torques,
                   norm: np.ndarray) -> Selection:
        """The Selection with the label map ``opt`` where ``ok`` (N,) (an admissible
        distribution was found) and piece keys (N,), -1 elsewhere."""
        return Selection(index=np.where(ok, 0, -1), piece=np.where(ok, piece, -1),
                         forces=forces, torques=torques, norm=norm, maps=[self.map])
