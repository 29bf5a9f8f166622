"""What the exact solvers share: the parametrised balance, its feasibility cone, a base class.

Notation (method.md 3, 5). The forces satisfying the balance E F = b u are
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

Where a new term goes: a bias (gravity, motion: E F = b u + b0, w = T u + w0 + S F + H z)
makes F = F0 u + f0 + N lam and every solver's data affine in u, (A u + a0, K F0 u + K f0);
this cone stops being a cone, so :meth:`ExactSolver.feasible` and the radius become a first
exit along the ray (method-bias-spatial.md 1), which each solver answers from its own
program (the largest feasible scale s of s u).
"""
from __future__ import annotations

from itertools import combinations

import numpy as np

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


class ExactSolver:
    """Base of the exact solvers: the parametrisation and the feasibility cone.

    A solver is called as ``solver(U (N, 3), details=...)`` and returns a
    :class:`~pipeline.mechanics.selection.Selection` whose maps are the one label map
    ``opt`` (index 0 where feasible) and whose piece keys are the solver's own, each a pure
    function of the direction.

    Attributes:
        system: the System.  F0 (2m, 3), N (2m, p), K (r, 2m): the parametrisation.
        p: dim lam.  feas (k, 3): u is feasible iff feas @ u >= 0 (module doc).
        map: the label map of every feasible direction.
    """

    def __init__(self, system: System, balance: str, *, equalities: bool = False):
        self.system = system
        par = parametrise(system, balance, equalities=equalities)
        self.F0, self.N, self.K, self.p = par.F0, par.N, par.K, par.p
        rays = feasibility_rays(self.K @ self.N)
        feas = rays @ self.K @ self.F0                   # feasible iff feas @ u >= 0
        # a ray can give an identically zero row (a frictionless contact's opposite cone rows
        # +-t cancel): only rounding is left of it, and its sign is noise
        size = np.linalg.norm(feas, axis=1)
        feas = feas[size > 1e-12 * max(1.0, float(np.abs(self.K @ self.F0).max(initial=0.0)))]
        self.feas = np.vstack([feas, par.R, -par.R])     # R u = 0 as two inequalities
        self.map = ForceMap("opt", "opt", "", np.zeros((2 * system.m, 3)))

    def feasible(self, U: np.ndarray) -> np.ndarray:
        """Whether an admissible force distribution exists at each direction (N,)."""
        if self.feas.size == 0:
            return np.ones(U.shape[0], bool)
        scale = np.linalg.norm(U, axis=1)[:, None] * np.linalg.norm(self.feas, axis=1)[None, :]
        return np.all(U @ self.feas.T >= -1e-10 * scale, axis=1)

    def exact_volume(self) -> float | None:
        """The set's volume in closed form where the solver knows it, else None (Case then
        integrates r^3 / 3 over the sphere)."""
        return None

    def kink_planes(self) -> np.ndarray:
        """Planes through the origin (rows (k, 3)) across which r kinks, where the solver
        knows them in closed form (quadrature breaks); none by default."""
        return np.zeros((0, 3))

    def _selection(self, *, ok: np.ndarray, piece: np.ndarray, forces, torques,
                   norm: np.ndarray) -> Selection:
        """The Selection with the label map ``opt`` where ``ok`` (N,) (an admissible
        distribution was found) and piece keys (N,), -1 elsewhere."""
        return Selection(index=np.where(ok, 0, -1), piece=np.where(ok, piece, -1),
                         forces=forces, torques=torques, norm=norm, maps=[self.map])
