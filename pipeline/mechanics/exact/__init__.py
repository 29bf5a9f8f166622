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

from pipeline.mechanics.spec import CaseSpec

if TYPE_CHECKING:
    from pipeline.mechanics.exact.common import ExactSolver
    from pipeline.mechanics.system import System


def uses_linear_maps(spec: CaseSpec) -> bool:
    """Whether the case's policy is a finite choice of linear force maps (policies.py)."""
    return spec.policy in ("class_B", "class_C", "min_squeeze") or spec.torque_norm == "l2"


def make_solver(system: System) -> ExactSolver:
    """The exact solver of the case's policy and norm (module doc); call it on U (N, 3).
    The solvers are imported here, when a case needs one: a sweep of linear-map policies
    only never imports them (nor numba, which the cone program's kernels compile with)."""
    from pipeline.mechanics.exact.linf import LinfSolver
    from pipeline.mechanics.exact.per_robot_conic import ConicPerRobotSolver
    from pipeline.mechanics.exact.per_robot_pair import PerRobotSolver

    balance = system.spec.balance
    if system.spec.torque_norm == "linf":
        return LinfSolver(system, balance)
    if system.m != 2 or system.has_bias:        # bias: the first-exit cone program
        return ConicPerRobotSolver(system, balance)
    return PerRobotSolver(system, balance)
