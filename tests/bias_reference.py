"""Independent reference for the bias terms (gravity, object velocity) of planar systems.

Nothing here calls the project's mechanics: the arm quantities are hand-written closed forms
(on top of the textbook kinematics of ``tests/systems.py``) and the sets are conic programs
(cvxpy + Clarabel) written from first principles (docs/method.md section 10).

Planar arm, absolute angles th_k = q_1 + ... + q_k, link rates w_k = qd_1 + ... + qd_k,
e(th) = (cos th, sin th), e'(th) = (-sin th, cos th):

- mass centre of link k: p_k = sum_{i<k} l_i e(th_i) + c_k e(th_k); its Jacobian column j
  (j <= k) is sum_{j<=i<k} l_i e'(th_i) + c_k e'(th_k), 0 for j > k;
- its acceleration at qdd = 0: Jdot_k qd = -sum_{i<k} l_i w_i^2 e(th_i) - c_k w_k^2 e(th_k);
  the tip's: Jdot qd = -sum_i l_i w_i^2 e(th_i);
- gravity torque G(q) = -sum_k m_k J_k^T g; Coriolis and centrifugal torque
  C(q, qd) qd = sum_k m_k J_k^T (Jdot_k qd) (virtual work; the links' angular Jacobians are
  constant rows of ones, and omega x I omega = 0 in the plane);
- contact kinematics: v_tip = v + omega (-p_y, p_x), c = -omega^2 p;
- qd = J^+ v_tip, qdd = J^+ (B u + c - Jdot qd) + N z, tau = M qdd + C qd + G + J^T f.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np
import scipy.linalg
import scipy.optimize
import systems as S

from pipeline.mechanics.spec import CaseSpec, RobotSpec


def _e(th):
    return np.array([np.cos(th), np.sin(th)])


def _ep(th):
    return np.array([-np.sin(th), np.cos(th)])


def com_jacobians(length, com, q_rad) -> np.ndarray:
    """Mass-centre Jacobians of every link, (n, 2, n): [k] is link k's."""
    th = S.abs_angles(q_rad)
    n = len(length)
    out = np.zeros((n, 2, n))
    for k in range(n):
        for j in range(k + 1):
            col = com[k] * _ep(th[k])
            for i in range(j, k):
                col = col + length[i] * _ep(th[i])
            out[k, :, j] = col
    return out


def com_bias_accelerations(length, com, q_rad, qd) -> np.ndarray:
    """Jdot_k qd of every link's mass centre at qdd = 0, (n, 2), m/s^2."""
    th = S.abs_angles(q_rad)
    w = np.cumsum(np.asarray(qd, float))
    out = np.zeros((len(length), 2))
    for k in range(len(length)):
        a = -com[k] * w[k] ** 2 * _e(th[k])
        for i in range(k):
            a = a - length[i] * w[i] ** 2 * _e(th[i])
        out[k] = a
    return out


def tip_bias_acceleration(length, q_rad, qd) -> np.ndarray:
    """Jdot qd of the tip at qdd = 0, (2,), m/s^2."""
    th = S.abs_angles(q_rad)
    w = np.cumsum(np.asarray(qd, float))
    return -sum(length[i] * w[i] ** 2 * _e(th[i]) for i in range(len(length)))


def gravity_torque(r: RobotSpec, gravity) -> np.ndarray:
    """G(q) = -sum_k m_k J_k^T g, (n,), N m."""
    Jc = com_jacobians(r.length, r.com, np.deg2rad(r.q_deg))
    return -sum(m * Jk.T @ np.asarray(gravity, float) for m, Jk in zip(r.mass, Jc))


def coriolis_torque(r: RobotSpec, qd) -> np.ndarray:
    """C(q, qd) qd = sum_k m_k J_k^T (Jdot_k qd), (n,), N m."""
    q = np.deg2rad(r.q_deg)
    Jc = com_jacobians(r.length, r.com, q)
    acc = com_bias_accelerations(r.length, r.com, q, qd)
    return sum(m * Jk.T @ a for m, Jk, a in zip(r.mass, Jc, acc))


def contact_velocity(point, velocity) -> np.ndarray:
    """v + omega x p = (vx - omega p_y, vy + omega p_x)."""
    vx, vy, om = velocity
    return np.array([vx - om * point[1], vy + om * point[0]])


def contact_bias(point, velocity) -> np.ndarray:
    """omega x (omega x p) = -omega^2 p."""
    return -velocity[2] ** 2 * np.asarray(point, float)


def robot_affine(r: RobotSpec, *, gravity, velocity):
    """Weighted torques of one robot, affine in (u, f, z): w = T u + w0 + S f + H z.

    Returns (T (n, 3), w0 (n,), S (n, 2), H (n, n - 2)), all from the closed forms above."""
    M, J, _, D = S.robot_dynamics(r)
    q = np.deg2rad(r.q_deg)
    Jp = np.linalg.pinv(J)
    N = scipy.linalg.null_space(J)
    qd = Jp @ contact_velocity(r.point, velocity)
    h = coriolis_torque(r, qd) + gravity_torque(r, gravity)
    acc0 = contact_bias(r.point, velocity) - tip_bias_acceleration(r.length, q, qd)
    return D @ M @ Jp @ S.contact_B(r.point), D @ (M @ Jp @ acc0 + h), D @ J.T, D @ M @ N


class BiasReference:
    """Hold torque, least squeeze and first-exit radius of ``optimal_force``
    (balance ``force``) or ``optimal_wrench`` (``wrench``) with bias terms, for the torque
    norms l2, l2_per_robot, linf. Programs (u = s d, w_i as :func:`robot_affine`):

        hold:    min t  s.t.  balance at u = 0, K_i f_i >= 0, ||w(0, F, Z)|| <= t
        radius:  max s  s.t.  balance at u = s d, K_i f_i >= 0, ||w(s d, F, Z)|| <= 1
                 (0 when the hold torque exceeds 1; the set is convex and then contains
                 0, so its first exit along d is the largest feasible s)
        balance: sum_i f_i = m0 (a - g)  [+ sum_i p_i x f_i = J0 alpha  (wrench)]
    """

    SOLVER_OPTS: ClassVar[dict] = S.CLARABEL_OPTS
    S_MAX = 1e6

    def __init__(self, spec: CaseSpec, *, balance: str, norm: str):
        import cvxpy as cp
        self.cp, self.spec, self.balance, self.norm = cp, spec, balance, norm
        self.maps = [robot_affine(r, gravity=spec.gravity, velocity=spec.object_velocity)
                     for r in spec.robots]
        self.d = cp.Parameter(3)
        self.s = cp.Variable(nonneg=True)
        u = self.s * self.d
        F, W = self._distribution(u)
        cons = self._constraints(F, u) + self._norm_cons(W, 1.0) + [self.s <= self.S_MAX]
        self.prob = cp.Problem(cp.Maximize(self.s), cons)
        self.t = cp.Variable()
        zero = np.zeros(3)
        F0, W0 = self._distribution(zero)
        self.hold_forces = F0
        self.hold_prob = cp.Problem(cp.Minimize(self.t),
                                    self._constraints(F0, zero) + self._norm_cons(W0, self.t))

    def _distribution(self, u):
        cp = self.cp
        F, W = [], []
        for T, w0, S_, H in self.maps:
            f = cp.Variable(2)
            w = T @ u + w0 + S_ @ f
            if H.shape[1]:
                w = w + H @ cp.Variable(H.shape[1])
            F.append(f)
            W.append(w)
        return F, W

    def _constraints(self, F, u):
        spec = self.spec
        g = np.asarray(spec.gravity, float)
        cons = [sum(F) == spec.object_mass * (u[:2] - g)]
        if self.balance == "wrench":
            mom = sum(r.point[0] * f[1] - r.point[1] * f[0] for r, f in zip(spec.robots, F))
            cons.append(mom == spec.object_inertia * u[2])
        return cons + [S.cone_matrix(r) @ f >= 0 for r, f in zip(spec.robots, F)]

    def _norm_cons(self, W, bound):
        return S.norm_constraints(self.cp, self.norm, W, bound)

    def hold_torque(self) -> float:
        """The least torque norm at u = 0 (inf if no distribution balances the object)."""
        status = S.solve_clarabel(self.cp, self.hold_prob, self.SOLVER_OPTS)
        if status == "infeasible":
            return np.inf
        assert status in ("optimal", "optimal_inaccurate"), status
        return float(self.hold_prob.value)

    def radius(self, d) -> float:
        """First exit along d (any length: r(d) is the largest s with s d in the set)."""
        if self.hold_torque() > 1.0:
            return 0.0
        self.d.value = np.asarray(d, float)
        status = S.solve_clarabel(self.cp, self.prob, self.SOLVER_OPTS)
        assert status in ("optimal", "optimal_inaccurate"), status
        s = float(self.s.value)
        assert s < 0.5 * self.S_MAX, "unbounded along d"
        return s

    def least_squeeze(self, u) -> float | None:
        """Least total normal force sum_i n_i . f_i over the balancing cone forces at u, gravity
        included (:func:`systems.least_squeeze_lp`); None if no cone forces balance the object."""
        return S.least_squeeze_lp(self.spec, self.balance, u)
