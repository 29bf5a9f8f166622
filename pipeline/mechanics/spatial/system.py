"""The assembled spatial system: URDF arms, point contacts with 3-D friction cones, the object.

Robot i (n_i chain joints) sticks to the object's point r_i; u = (a, alpha) (6,) at the mass
centre, world axes. With B_i = [I_3, -[r_i]x] (3 x 6), [r]x the cross-product matrix
(alpha x r = -[r]x alpha), and the bias terms of spatial/arms.py,

    qdd_i = J_i^+ (B_i u + c_i - Jdot_i qd_i) + N_i z_i,   c_i = omega x (omega x r_i),
    tau_i = M_i qdd_i + h_i + J_i^T f_i,                   w_i = D_i tau_i, D_i = diag(1/taumax_i),

so w = T u + w0 + S F + H z exactly as the planar system (mechanics/system.py) with
T_i = D M J^+ B (n_i x 6), S_i = D J^T (n_i x 3), H_i = D M N_i,
w0_i = D (M J^+ (c_i - Jdot_i qd_i) + h_i). Balance E F = b u + b0:

    force:  sum_i f_i = m0 (a - g)                               E (3, 3m), b (3, 6)
    wrench: also sum_i r_i x f_i = I0 alpha + omega x I0 omega    E (6, 3m), b (6, 6)

Cones (world axes; n_i inward unit normal; t1 the unit projection of world z on the tangent
plane, of world x when |n . z| > 1 - 1e-6; t2 = n x t1):
- circular: (mu n.f, t1.f, t2.f) in the second-order cone Q^3 (:attr:`SpatialSystem.soc_rows`);
- pyramid K: the inscribed pyramid with edges n + mu (cos(2 pi j/K) t1 + sin(2 pi j/K) t2);
  its facet rows k_j f >= 0, k_j = e_j x e_{j+1} / |.| (:attr:`cone_rows`, linear);
- mu = 0 (either cone): f = c n, c >= 0: rows n, +-t1, +-t2 (the opposite pairs become
  equalities of the parametrisation, mechanics/system.py::parametrise).
Units: u in (m/s^2, rad/s^2), f in N, w dimensionless.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from pipeline.mechanics.spatial.arms import SpatialArmState, spatial_arm, spatial_arm_bias
from pipeline.mechanics.spatial.spec import SpatialCaseSpec
from pipeline.mechanics.system import System

#: |n . z| above this: t1 is built from world x instead of world z
POLE_TOL = 1e-6


def cross_matrix(r) -> np.ndarray:
    """[r]x (3, 3) with [r]x f = r x f."""
    x, y, z = np.asarray(r, float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@dataclass(frozen=True)
class SpatialContact:
    """One frictional point contact in 3-D.

    Attributes:
        point: r_i (3,), m.  normal: n_i (3,), unit, inward.  mu: >= 0.
        cone: "circular" or "pyramid".  k: number of pyramid edges (0 for circular).
    """

    point: np.ndarray
    normal: np.ndarray
    mu: float
    cone: str
    k: int = 0

    @cached_property
    def tangents(self) -> tuple[np.ndarray, np.ndarray]:
        """(t1, t2): t1 the unit projection of world z (world x near the poles) on the
        tangent plane, t2 = n x t1."""
        n = self.normal
        axis = np.array([1.0, 0.0, 0.0]) if abs(n[2]) > 1.0 - POLE_TOL else np.array([0.0, 0.0, 1.0])
        t1 = axis - (axis @ n) * n
        t1 /= np.linalg.norm(t1)
        return t1, np.cross(n, t1)

    def edges(self, k: int | None = None) -> np.ndarray:
        """Edge rays (K, 3), unit: the pyramid's, or K samples of the circular cone's."""
        k = self.k if k is None else k
        t1, t2 = self.tangents
        a = 2.0 * np.pi * np.arange(k) / k
        e = self.normal + self.mu * (np.cos(a)[:, None] * t1 + np.sin(a)[:, None] * t2)
        return e / np.linalg.norm(e, axis=1)[:, None]

    @property
    def linear(self) -> bool:
        """Whether the cone is written as linear rows (a pyramid, or mu = 0)."""
        return self.cone == "pyramid" or self.mu == 0.0

    @cached_property
    def rows(self) -> np.ndarray:
        """Linear rows (r, 3) with f admissible iff rows f >= 0 (for :attr:`linear` cones)."""
        t1, t2 = self.tangents
        if self.mu == 0.0:
            return np.array([self.normal, t1, -t1, t2, -t2])
        e = self.edges()
        k = np.cross(e, np.roll(e, -1, axis=0))
        k *= np.sign(k @ self.normal)[:, None]
        return k / np.linalg.norm(k, axis=1)[:, None]

    @property
    def soc(self) -> np.ndarray:
        """(3, 3) rows (mu n, t1, t2): f admissible iff rows f in Q^3 (circular, mu > 0)."""
        t1, t2 = self.tangents
        return np.array([self.mu * self.normal, t1, t2])


class SpatialSystem(System):
    """A spatial case's mechanics; the attributes of :class:`mechanics.system.System` with
    the spatial shapes: T (nw, 6), S (nw, 3m), H, P, w0; contacts are SpatialContact;
    arms SpatialArmState; I0 (3, 3); contact_velocity, contact_bias (m, 3). The torque
    evaluation and norms (``torques``, ``norm``, ``internal``) are the planar system's."""

    def __init__(self, spec: SpatialCaseSpec):
        self.spec = spec
        self.m = spec.m
        self.contacts = []
        for r in spec.robots:
            n = np.asarray(r.normal, float)
            self.contacts.append(SpatialContact(np.asarray(r.point, float), n / np.linalg.norm(n),
                                                float(r.mu), r.cone, int(r.pyramid_k)))
        self.arms: list[SpatialArmState] = [spatial_arm(r, index=i) for i, r in enumerate(spec.robots)]
        self.m0 = float(spec.object_mass)
        self.I0 = np.asarray(spec.object_inertia, float)
        self._assemble(3, [np.hstack([np.eye(3), -cross_matrix(c.point)]) for c in self.contacts],
                       bias_of=lambda i, arm, v: spatial_arm_bias(arm, tip_velocity=v,
                                                                  gravity=self.gravity))

    # ----- balance ---------------------------------------------------------------------
    def balance_matrix(self, balance: str) -> tuple[np.ndarray, np.ndarray]:
        """(E, b) of E F = b u for stacked forces F (3m,): force rows [I_3 ... I_3] with
        b = [m0 I_3, 0]; wrench adds the moment rows [[r_1]x ... [r_m]x] with b = diag(m0 I_3, I0)."""
        E = np.hstack([np.eye(3)] * self.m)
        b = np.hstack([self.m0 * np.eye(3), np.zeros((3, 3))])
        if balance == "wrench":
            E = np.vstack([E, np.hstack([cross_matrix(c.point) for c in self.contacts])])
            b = np.vstack([b, np.hstack([np.zeros((3, 3)), self.I0])])
        return E, b

    def balance_offset(self, balance: str) -> np.ndarray:
        """b0 of E F = b u + b0: -m0 g (force rows), then omega x I0 omega (wrench)."""
        b0 = -self.m0 * self.gravity
        if balance == "wrench":
            w = self.object_velocity[3:]
            b0 = np.concatenate([b0, np.cross(w, self.I0 @ w)])
        return b0

    @cached_property
    def cone_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """(K, owner): the linear cone rows K F >= 0 (pyramids, mu = 0 contacts), K (r, 3m)."""
        rows, owner = [np.zeros((0, 3 * self.m))], []
        for i, c in enumerate(self.contacts):
            if c.linear:
                full = np.zeros((len(c.rows), 3 * self.m))
                full[:, 3 * i:3 * i + 3] = c.rows
                rows.append(full)
                owner += [i] * len(c.rows)
        return np.vstack(rows), np.array(owner, int)

    @cached_property
    def soc_rows(self) -> list[np.ndarray]:
        """The circular cones (mu > 0): per such contact (3, 3m) rows C with C F in Q^3."""
        out = []
        for i, c in enumerate(self.contacts):
            if not c.linear:
                full = np.zeros((3, 3 * self.m))
                full[:, 3 * i:3 * i + 3] = c.soc
                out.append(full)
        return out

    @cached_property
    def normal_rows(self) -> np.ndarray:
        """(3m,) stacked normals: n . F = sum_i n_i . f_i, the total normal force."""
        return np.concatenate([c.normal for c in self.contacts])

    def object_force(self, U: np.ndarray) -> np.ndarray:
        """m0 a (N, 3), N."""
        return self.m0 * np.asarray(U)[:, :3]
