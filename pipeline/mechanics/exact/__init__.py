"""Exact sets that are not a finite choice of linear force maps (docs/method.md 3, 5): the
``optimal_force`` and ``optimal_wrench`` policies under the ``linf`` and ``l2_per_robot``
norms. (Under ``l2``, and for the paper policies and ``min_squeeze``, the optimum is one of
finitely many linear force maps: policies.py and selection.py.)

At every direction u the policy's torque norm is minimised over the admissible force
distributions F = F0 u + N lam (K F >= 0) and null-space motions z:

    t*(u) = min_{lam, z} ||A u + G lam + H z||  s.t.  C lam + K F0 u >= 0,

and the radius is r(u) = 1 / t*(u) (0 where no lam is admissible). One module per solver,
all built on common.py (parametrisation, feasibility cone, base class):

- linf.py: ``linf`` (any m), an LP whose dual vertices give t*(u) = max_k h_k . u;
- per_robot_pair.py: ``l2_per_robot``, m = 2, the convex minimax by faces of the admissible
  polygon, each in closed form (one scalar root on the plane);
- per_robot_conic.py: ``l2_per_robot``, m >= 3 (and every m with bias terms), a batched
  second-order cone program (interior point, KKT polish, Clarabel fallback), most
  directions by the active-set path of per_robot_active.py (certified KKT solutions from
  solved anchors).

Every solver maps accelerations U (N, 3) to a :class:`~pipeline.mechanics.selection.Selection`
of the optimum there, gives ``hold_torque`` (t*(0)) and the first exit along directions
(``first_exit``); with bias terms (gravity, motion) the programs take the affine terms as
data (common.py).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from pipeline.mechanics.exact.common import ExactSolver
    from pipeline.mechanics.system import System


#: the total normal force sum_i n_i . f_i counts as the same for every balancing
#: distribution where its gradient in the free coordinates, N^T n, is at most this
#: fraction of |n| (N orthonormal; exactly parallel normals leave rounding, ~1e-16)
SQUEEZE_CONSTANT_RTOL = 1e-12


def squeeze_is_constant(system: System) -> bool:
    """Whether every distribution that balances the object (wrench balance) has the same
    total normal force sum_i n_i . f_i: the stacked normals n lie in the row space of the
    balance matrix E (n = E^T y), as with parallel normals (n . F = n_1 . sum_i f_i, which
    the balance fixes), so that N^T n = 0 for the null-space basis N of E. Then
    ``min_squeeze``'s tie covers every admissible distribution and its tie-break, the
    least torque norm, is ``optimal_wrench``'s optimum."""
    from pipeline.mechanics.system import parametrise

    nu = np.concatenate([c.normal for c in system.contacts])
    N = parametrise(system, "wrench").N
    return bool(np.linalg.norm(N.T @ nu) <= SQUEEZE_CONSTANT_RTOL * np.linalg.norm(nu))


def uses_linear_maps(system: System) -> bool:
    """Whether the case's policy is a finite choice of linear force maps (policies.py).
    ``min_squeeze`` under ``l2_per_robot`` or ``linf`` is not where the total normal force
    is the same for every distribution (:func:`squeeze_is_constant`):
    its least torque norm over that whole tie is the exact solver's (the l2 program's
    candidate maps hold only some of the tie's distributions: 1.6 % (l2_per_robot) and
    8.7 % (linf) smaller radii with three parallel normals)."""
    spec = system.spec
    if spec.policy == "min_squeeze" and spec.torque_norm != "l2" and squeeze_is_constant(system):
        return False
    return spec.policy in ("class_B", "class_C", "min_squeeze") or spec.torque_norm == "l2"


def make_solver(system: System) -> ExactSolver:
    """The exact solver of the case's policy and norm (module doc); call it on U (N, 3).
    The solvers are imported here, when a case needs one: a sweep of linear-map policies
    only never imports them (nor numba, which the cone program's kernels compile with)."""
    from pipeline.mechanics.exact.linf import LinfSolver
    from pipeline.mechanics.exact.per_robot_conic import ConicPerRobotSolver
    from pipeline.mechanics.exact.per_robot_pair import PerRobotSolver
    from pipeline.mechanics.policies import ForceMap

    balance = system.spec.balance
    if system.spec.torque_norm == "linf":
        solver = LinfSolver(system, balance)
    elif system.m != 2 or system.has_bias:        # bias: the first-exit cone program
        solver = ConicPerRobotSolver(system, balance)
    else:
        solver = PerRobotSolver(system, balance)
    if system.spec.policy == "min_squeeze":       # (squeeze_is_constant): labelled as such
        solver.map = ForceMap(solver.map.key, "squeeze", "", solver.map.phi)
    return solver
