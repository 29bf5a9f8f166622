"""The assembled system: arms, contacts, object, and its linear torque maps (docs/method.md 1-3).

For robot i with n_i joints, at rest, with no slip at its contact:

    B_i = [ I_2 | (-p_iy, p_ix)^T ]                 (2 x 3)   tip acceleration = B_i u
    qdd_i = J_i^+ B_i u + N_i z_i                     N_i: orthonormal basis of null(J_i)
    tau_i = M_i qdd_i + J_i^T f_i,   w_i = D_i tau_i,  D_i = diag(1 / taumax_i)

so the weighted torques are affine in the null-space motion z_i:

    w_i = T_i u + S_i f_i + H_i z_i,  T_i = D M J^+ B, S_i = D J^T, H_i = D M N.

For the l2 norms the best z_i is an orthogonal projection, w_i = P_i (T_i u + S_i f_i) with
P_i = I - H_i H_i^+. For linf it is a Chebyshev (minimax) problem solved exactly by
:func:`chebyshev`. Units: u in (m/s^2, m/s^2, rad/s^2), f in N, w dimensionless.

The balance E F = b u + b0 (:meth:`System.balance_matrix`, :meth:`System.balance_offset`) is
solved once for all directions: F = F0 u + N lam (:func:`parametrise`), the form every policy
and exact solver starts from.

Bias terms (docs/method.md section 10): with gravity g and the object's twist
(v, omega), robot i's joints move with qd_i = J_i^+ (v + omega x p_i), its tip
acceleration is B_i u + c_i with c_i = omega x (omega x p_i) (planar -omega^2 p_i), and

    qdd_i = J_i^+ (B_i u + c_i - Jdot_i qd_i) + N_i z_i,   tau_i = M_i qdd_i + h_i + J_i^T f_i

so w_i = T_i u + w0_i + S_i f_i + H_i z_i with the offset
w0_i = D_i (M_i J_i^+ (c_i - Jdot_i qd_i) + h_i), h_i = C_i qd_i + G_i. The balance becomes
E F = b u + b0 with b0 = -m0 g in the force rows (and 0 in the planar moment row, since
omega x I0 omega = 0 in the plane). T, S, H, P do not change; without bias w0 = 0, b0 = 0.
The methods below (torque_map_l2, torques, balance_matrix) are the homogeneous parts;
the offsets are the data :attr:`System.w0` and :meth:`System.balance_offset`.
A spatial system changes the shapes only: u (6,), f_i (3,), B_i = [I_3, -[p_i]x], T (nw, 6),
S (nw, 3m).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from itertools import combinations, product

import numpy as np

from pipeline.mechanics.arms import (
    ArmBias,
    ArmState,
    arm_bias,
    point_bias_acceleration,
    point_velocity,
    shared_arm_state,
)
from pipeline.mechanics.contacts import Contact
from pipeline.mechanics.spec import CaseSpec


def null_basis(a: np.ndarray, *, rcond: float = 1e-12) -> np.ndarray:
    """Orthonormal basis (columns) of null(a), a of shape (r, n): returns (n, n - rank)."""
    _, s, vt = np.linalg.svd(a)
    rank = int(np.sum(s > rcond * max(s.max(initial=0.0), 1e-300)))
    return vt[rank:].T.copy()


@dataclass(frozen=True)
class Parametrisation:
    """The force distributions that satisfy a balance, F = F0 u + N lam (docs/method.md 5).

    Attributes:
        F0: (2m, 3) = E^+ b, the least-norm distribution per unit acceleration.
        N: (2m, p) orthonormal basis of null(E); lam (p,) are the internal forces.
        K: (r, 2m) cone rows K F >= 0 (without the rows made equalities, see
            :func:`parametrise`).
        R: (e, 3) rows of R u + r0 = 0, needed for b u + b0 to be in the range of E (e = 0
            unless the contacts make E rank-deficient).
        f0: (2m,) = E^+ b0, the least-norm distribution at u = 0 (zeros without bias).
        r0: (e,) offsets of the range condition (zeros without bias).
    """

    F0: np.ndarray
    N: np.ndarray
    K: np.ndarray
    R: np.ndarray
    f0: np.ndarray
    r0: np.ndarray

    @property
    def p(self) -> int:
        """Number of internal-force parameters, dim lam."""
        return self.N.shape[1]


def parametrise(system: System, balance: str, *, equalities: bool = False) -> Parametrisation:
    """Every F with E F = b u + b0 (``balance``: see :meth:`System.balance_matrix` and
    :meth:`System.balance_offset`) as F = F0 u + f0 + N lam, F0 = E^+ b, f0 = E^+ b0,
    N = null(E), with R u + r0 = 0 the condition for such F to exist: (R, r0) spans the rows
    of (I - E E^+) [b | b0] (of (I - E E^+) b, r0 = 0, without bias). With ``equalities``, every pair of opposite
    cone rows (a frictionless contact's +-t: K_j F >= 0 and -K_j F >= 0) is an equality
    K_j F = 0 put into E and taken out of K, so that the admissible set of lam has an
    interior wherever it is not empty (what an interior-point method needs)."""
    E, b = system.balance_matrix(balance)
    b0 = system.balance_offset(balance)
    K, _ = system.cone_rows
    if equalities and len(K):
        Kn = K / np.maximum(np.linalg.norm(K, axis=1), 1e-300)[:, None]
        j, k = np.triu_indices(len(K), 1)
        pair = np.abs(Kn[j] + Kn[k]).max(axis=1) <= 1e-12
        eq = np.unique(j[pair])
        drop = np.union1d(j[pair], k[pair])
        E = np.vstack([E, K[eq]])
        b = np.vstack([b, np.zeros((eq.size, b.shape[1]))])
        b0 = np.append(b0, np.zeros(eq.size))
        K = np.delete(K, drop, axis=0)
    Ep = np.linalg.pinv(E)
    F0, f0 = Ep @ b, Ep @ b0
    N = null_basis(E)
    # b u + b0 must be in the range of E: (I - E E^+) (b u + b0) = 0
    resid, big = b - E @ F0, float(np.abs(b).max())
    if system.has_bias:
        resid, big = np.c_[resid, b0 - E @ f0], max(big, float(np.abs(b0).max()))
    U_, sv, _ = np.linalg.svd(resid, full_matrices=False)
    keep = sv > 1e-12 * max(1.0, big)
    Rr = (U_[:, keep].T @ resid) if keep.any() else np.zeros((0, resid.shape[1]))
    nu = b.shape[1]
    R, r0 = (Rr[:, :nu], Rr[:, nu]) if system.has_bias else (Rr, np.zeros(Rr.shape[0]))
    return Parametrisation(F0, N, K, R, f0, r0)


class System:
    """A case's mechanics: per-robot torque maps and the balance equations.

    Attributes:
        spec: the CaseSpec.
        arms: ArmState per robot.  contacts: Contact per robot.
        m: number of robots.  nw: total number of joints.
        slices: slice of each robot's joints in the stacked torque vector.
        T (nw, 3), S (nw, 2m), H list of (n_i, k_i), P list of (n_i, n_i): see module doc.
        has_bias: whether gravity or the object's velocity is non-zero.
        gravity: g (2,), m/s^2.  object_velocity: (vx, vy, omega) (3,), m/s and rad/s.
        w0: weighted-torque offset (nw,) at u = 0, F = 0, z = 0 (zeros without bias).
        contact_velocity: v + omega x p_i per robot (m, 2), m/s.
        contact_bias: c_i = omega x (omega x p_i) per robot (m, 2), m/s^2.
        bias: ArmBias per robot (qd_i, h_i, Jdot_i qd_i); empty without bias.
    """

    def __init__(self, spec: CaseSpec):
        self.spec = spec
        self.m = spec.m
        self.contacts = [Contact.from_angle(point=r.point, normal_deg=r.normal_deg, mu=r.mu)
                         for r in spec.robots]
        self.arms: list[ArmState] = [shared_arm_state(r, index=i)
                                     for i, r in enumerate(spec.robots)]
        self.m0 = float(spec.object_mass)
        self.J0 = float(spec.object_inertia)
        self.I0 = np.diag([self.m0, self.m0, self.J0])
        self._assemble(2, [np.array([[1.0, 0.0, -c.point[1]], [0.0, 1.0, c.point[0]]])
                           for c in self.contacts],
                       bias_of=lambda i, arm, v: arm_bias(spec.robots[i], arm, tip_velocity=v,
                                                          gravity=self.gravity))

    def _assemble(self, k: int, B: list[np.ndarray], *, bias_of) -> None:
        """The torque maps from ``self.arms`` and the contacts' point maps B_i (k, udim)
        (k = 2 planar, 3 spatial): T (nw, udim), S (nw, k m), H, P, and with bias terms w0,
        contact_velocity, contact_bias (m, k) and bias (``bias_of(i, arm, tip_velocity)`` ->
        ArmBias), each robot i by

            T_i = D M J^+ B_i,  S_i = D J^T,  H_i = D M N (N a basis of null J),
            P_i = I - H_i H_i^+,  w0_i = D (M J^+ (c_i - Jdot_i qd_i) + h_i),

        D = diag(1 / taumax) (docs/method.md sections 3 and 10)."""
        sizes = [a.n for a in self.arms]
        self.nw = int(sum(sizes))
        offs = np.concatenate([[0], np.cumsum(sizes)])
        self.slices = [slice(int(offs[i]), int(offs[i + 1])) for i in range(self.m)]
        self.T = np.zeros((self.nw, B[0].shape[1]))
        self.S = np.zeros((self.nw, k * self.m))
        self.H: list[np.ndarray] = []
        self.P: list[np.ndarray] = []
        self.has_bias = self.spec.has_bias
        self.gravity = np.asarray(self.spec.gravity, float)
        self.object_velocity = np.asarray(self.spec.object_velocity, float)
        self.w0 = np.zeros(self.nw)
        self.contact_velocity = np.zeros((self.m, k))
        self.contact_bias = np.zeros((self.m, k))
        self.bias: list[ArmBias] = []
        for i, (arm, c) in enumerate(zip(self.arms, self.contacts)):
            D = np.diag(1.0 / arm.torque_limit)
            J, M = arm.jacobian, arm.mass_matrix
            N = null_basis(J)
            sl = self.slices[i]
            self.T[sl] = D @ M @ np.linalg.pinv(J) @ B[i]
            self.S[sl, k * i:k * i + k] = D @ J.T
            H = D @ M @ N
            self.H.append(H)
            self.P.append(np.eye(arm.n) - H @ np.linalg.pinv(H) if H.shape[1] else np.eye(arm.n))
            if self.has_bias:       # skipped without bias: no new operation on that path
                self.contact_velocity[i] = point_velocity(c.point, self.object_velocity)
                self.contact_bias[i] = point_bias_acceleration(c.point, self.object_velocity)
                bias = bias_of(i, arm, self.contact_velocity[i])
                self.bias.append(bias)
                self.w0[sl] = D @ (M @ (np.linalg.pinv(J) @ (
                    self.contact_bias[i] - bias.tip_bias_acceleration)) + bias.bias_torque)

    # ----- balance ---------------------------------------------------------------------
    def balance_matrix(self, balance: str) -> tuple[np.ndarray, np.ndarray]:
        """(E, b): the balance equations E F = b u for stacked forces F (2m,).

        force:  sum_i f_i = m0 (ax, ay)                          E (2, 2m), b (2, 3)
        wrench: also sum_i p_i x f_i = J0 alpha, p x f = p_x f_y - p_y f_x   E (3, 2m), b (3, 3)
        """
        E = np.hstack([np.eye(2)] * self.m)
        b = self.I0[:2]
        if balance == "wrench":
            mom = np.concatenate([[-c.point[1], c.point[0]] for c in self.contacts])
            E = np.vstack([E, mom])
            b = self.I0
        return E, b

    def balance_offset(self, balance: str) -> np.ndarray:
        """b0 of the balance E F = b u + b0 (rows as :meth:`balance_matrix`), N or N m.

        force:  sum_i f_i = m0 (a - g)        -> b0 = -m0 g                   (2,)
        wrench: also sum_i p_i x f_i = J0 alpha -> b0 = (-m0 g, 0)            (3,)
        (the planar moment row has no offset: omega x I0 omega = 0 in the plane).
        Zeros without gravity.
        """
        b0 = -self.m0 * self.gravity
        if balance == "wrench":
            b0 = np.append(b0, 0.0)
        return b0

    @cached_property
    def cone_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(K, owner): stacked cone inequalities K F >= 0 over all robots, K (r, 2m),
        and the robot index owning each row."""
        rows, owner = [], []
        for i, c in enumerate(self.contacts):
            for row in c.cone_rows:
                full = np.zeros(2 * self.m)
                full[2 * i:2 * i + 2] = row
                rows.append(full)
                owner.append(i)
        return np.array(rows), np.array(owner)

    @cached_property
    def force_cone_rows(self) -> tuple[np.ndarray, list[int]]:
        """(K2, counts): every contact's cone rows stacked, K2 (r, 2), applied to one 2-D
        force, and how many rows each contact has."""
        return (np.vstack([c.cone_rows for c in self.contacts]),
                [len(c.cone_rows) for c in self.contacts])

    def object_force(self, U: np.ndarray) -> np.ndarray:
        """Q_lin = m0 (ax, ay), shape (N, 2), N."""
        return self.m0 * np.asarray(U)[:, :2]

    # ----- torques ---------------------------------------------------------------------
    def torque_map_l2(self, phi: np.ndarray) -> np.ndarray:
        """Weighted-torque map W (nw, 3) of a linear force map F = phi u (phi: (2m, 3)),
        with the l2-optimal null-space motion: w = W u."""
        raw = self.T + self.S @ phi
        return np.vstack([self.P[i] @ raw[sl] for i, sl in enumerate(self.slices)])

    def torques(self, U: np.ndarray, F: np.ndarray, *, offset: bool = False) -> np.ndarray:
        """Weighted joint torques (N, nw) for directions U (N, 3) and forces F (N, 2m), with
        the null-space motion chosen to minimise the configured torque norm; with
        ``offset``, plus the bias offset w0 before that choice (the torques at the
        acceleration U itself: T u + w0 + S F + H z)."""
        raw = U @ self.T.T + F @ self.S.T
        if offset and self.has_bias:
            raw += self.w0
        out = np.empty_like(raw)
        linf = self.spec.torque_norm == "linf"
        for i, sl in enumerate(self.slices):
            if linf:
                out[:, sl] = chebyshev(raw[:, sl], self.H[i], maps=self._chebyshev_maps[i])[1]
            else:
                out[:, sl] = raw[:, sl] @ self.P[i].T
        return out

    @cached_property
    def _chebyshev_maps(self) -> list[np.ndarray]:
        """Every robot's candidate vertex maps of its linf null-space problem
        (:func:`chebyshev_maps`), built on the first linf torque evaluation and kept with the
        system (they depend on H_i only)."""
        return [chebyshev_maps(H) for H in self.H]

    @cached_property
    def linf_rows(self) -> np.ndarray:
        """Y (v, nw), block-diagonal over the robots: the linf norm of the weighted torques
        with the best null-space motions is max_v |Y_v . raw| for the torques raw (nw,)
        before that choice (T u + S F), robot by robot :func:`chebyshev_rows` of H_i
        (the identity for an arm without a null space)."""
        blocks = [chebyshev_rows(H) for H in self.H]
        Y = np.zeros((sum(len(b) for b in blocks), self.nw))
        row = 0
        for b, sl in zip(blocks, self.slices):
            Y[row:row + len(b), sl] = b
            row += len(b)
        return Y

    def norm(self, W: np.ndarray) -> np.ndarray:
        """Torque norm (N,) of weighted torques W (N, nw): ||w||_2 stacked (l2),
        max_i ||w_i||_2 (l2_per_robot), max_j |w_j| (linf)."""
        kind = self.spec.torque_norm
        if kind == "l2":
            return np.linalg.norm(W, axis=-1)
        if kind == "l2_per_robot":
            return np.max(np.stack([np.linalg.norm(W[..., sl], axis=-1) for sl in self.slices], -1), -1)
        return np.max(np.abs(W), axis=-1)

    def internal(self, F: np.ndarray, balance: str) -> np.ndarray:
        """Internal-force magnitude ||(I - W^+ W) F|| (N,) for forces F (N, 2m), N, with W
        the grasp matrix of the balance model (force: 2 x 2m, wrench: 3 x 2m)."""
        E, _ = self.balance_matrix(balance)
        proj = np.eye(E.shape[1]) - np.linalg.pinv(E) @ E
        return np.linalg.norm(F @ proj.T, axis=-1)


def chebyshev_maps(H: np.ndarray) -> np.ndarray:
    """Linear maps a -> z of every candidate vertex of min_z max_j |a_j + h_j . z|, H (n, k).

    A vertex has k+1 residuals of equal magnitude: a_R + H_R z = sigma t for a row set R
    (|R| = k + 1) and signs sigma (sigma_0 = +1). The systems are set up in H / max|H| (the
    vertices do not depend on the scale of z; weighted torques of light arms with large
    limits have |H| ~ 1e-4), a row set whose system has |det| < 1e-12 skipped as singular.
    Returns (ncand, k, n); (0, 0, n) for k = 0.
    """
    n, k = H.shape
    if k == 0:
        return np.zeros((0, 0, n))
    scale = float(np.abs(H).max()) or 1.0
    Hs = H / scale
    maps = []
    for rows in combinations(range(n), k + 1):
        for tail in product((1.0, -1.0), repeat=k):
            sigma = np.array((1.0,) + tail)
            A = np.hstack([Hs[list(rows)], -sigma[:, None]])
            if abs(np.linalg.det(A)) < 1e-12:
                continue
            sel = np.zeros((k + 1, n))
            sel[np.arange(k + 1), list(rows)] = 1.0
            maps.append((-np.linalg.solve(A, sel))[:k] / scale)
    return np.array(maps).reshape(len(maps), k, n)


def chebyshev_rows(H: np.ndarray) -> np.ndarray:
    """Rows Y (v, n) with  min_z max_j |a_j + (H z)_j| = max_v |Y_v . a|  for every a (n,),
    H (n, k) of full column rank; Y = I_n for k = 0.

    LP duality: min_z ||a + H z||_inf = max { y . a : ||y||_1 <= 1, H^T y = 0 }, and the
    dual's feasible set is a polytope symmetric under y -> -y, so the maximum is at one of
    its vertices. A vertex y has a support S with null(H_S^T) one-dimensional (|S| <= k + 1),
    and S extends to a row set R of k + 1 rows with rank H_R = k, whose null(H_R^T) is the
    line through y. So the rows y_R spanning null(H_R^T) (the last left singular vector of
    H_R, scaled to ||y_R||_1 = 1, zero outside R), one per (k+1)-subset R, contain every
    vertex up to sign; for a subset with rank H_R < k, y_R is still dual feasible (H^T y = 0)
    and so a valid lower bound, which keeps the maximum exact without a rank tolerance.
    Returns (C(n, k+1), n).
    """
    n, k = H.shape
    if k == 0:
        return np.eye(n)
    subsets = np.array(list(combinations(range(n), k + 1)))           # (v, k + 1)
    left = np.linalg.svd(H[subsets])[0][:, :, k]                       # (v, k + 1): _|_ H_R
    left /= np.abs(left).sum(axis=1, keepdims=True)
    Y = np.zeros((len(subsets), n))
    np.put_along_axis(Y, subsets, left, axis=1)
    return Y


def chebyshev(a: np.ndarray, H: np.ndarray, *, maps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact min over z of max_j |a_j + (H z)_j| for each row of a, vectorised.

    Args:
        a: (N, n) residual offsets.  H: (n, k) with full column rank (k may be 0).
        maps: :func:`chebyshev_maps` of H (the caller keeps them: they depend on H only).
    Returns:
        (value (N,), residual a + H z* (N, n)).
    The LP min t s.t. |a + H z| <= t has no lineality (H injective), so its optimum is a
    vertex: one of the candidates of :func:`chebyshev_maps`; all are evaluated and the best
    kept, so the answer is exact up to rounding.
    """
    if H.shape[1] == 0:
        return np.max(np.abs(a), axis=-1), a
    z = np.einsum("ckn,Nn->Nck", maps, a)                    # (N, c, k)
    res = a[:, None, :] + z @ H.T                            # (N, c, n)
    val = np.max(np.abs(res), axis=-1)
    best = np.argmin(val, axis=1)
    idx = np.arange(a.shape[0])
    return val[idx, best], res[idx, best]
