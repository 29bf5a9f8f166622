"""Frictional point contacts: friction cones and push half-planes (docs/method.md section 1).

Contact i has point p_i (m, object frame = world frame), inward unit normal
n_i = (cos a, sin a) with a = normal_deg, tangent t_i = R(+90 deg) n_i and friction
coefficient mu_i >= 0. The force f_i robot i applies to the object is admissible when it lies
in the friction cone

    C_i = { f : |t_i . f| <= mu_i (n_i . f) },

written here as the linear inequalities K_i f >= 0 with rows (mu n - t)/s, (mu n + t)/s,
s = sqrt(1 + mu^2) (plus the row n when mu = 0, where the cone is the ray along n).
Its edge rays are e_i+- = (n_i +- mu_i t_i)/sqrt(1 + mu_i^2). The push half-plane is
P_i = { f : n_i . f >= 0 }.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: relative tolerance for "inside a cone / half-plane" tests on unit-scaled forces
INSIDE_TOL = 1e-10


@dataclass(frozen=True)
class Contact:
    """One frictional point contact.

    Attributes:
        point: p_i (2,), m.
        normal: n_i (2,), unit.
        mu: friction coefficient (dimensionless) >= 0.
    """

    point: np.ndarray
    normal: np.ndarray
    mu: float

    @classmethod
    def from_angle(cls, *, point, normal_deg: float, mu: float) -> Contact:
        a = np.deg2rad(normal_deg)
        return cls(np.asarray(point, float), np.array([np.cos(a), np.sin(a)]), float(mu))

    @property
    def tangent(self) -> np.ndarray:
        """t_i = R(+90 deg) n_i."""
        return np.array([-self.normal[1], self.normal[0]])

    @property
    def normal_deg(self) -> float:
        return float(np.rad2deg(np.arctan2(self.normal[1], self.normal[0])))

    def edge(self, sign: int) -> np.ndarray:
        """Edge ray e_{+} (sign=+1) or e_{-} (sign=-1), unit, shape (2,)."""
        return (self.normal + sign * self.mu * self.tangent) / np.hypot(1.0, self.mu)

    @property
    def cone_rows(self) -> np.ndarray:
        """K_i, shape (r, 2): f in C_i iff K_i f >= 0 (r = 2, or 3 when mu = 0).

        Row 0 vanishes on edge e_+ (it bounds the + side), row 1 on edge e_-.
        """
        s = np.hypot(1.0, self.mu)
        rows = [(self.mu * self.normal - self.tangent) / s, (self.mu * self.normal + self.tangent) / s]
        if self.mu == 0.0:
            rows.append(self.normal)
        return np.array(rows)

    def half_angle_deg(self) -> float:
        """Cone half-angle atan(mu), deg."""
        return float(np.rad2deg(np.arctan(self.mu)))


def in_cone(contact: Contact, f: np.ndarray, *, tol: float = INSIDE_TOL) -> np.ndarray:
    """Whether forces f (..., 2) lie in the friction cone (with a relative tolerance).

    Returns a boolean array of shape f.shape[:-1].
    """
    scale = np.maximum(np.linalg.norm(f, axis=-1), 1e-300)
    return np.all(f @ contact.cone_rows.T >= -tol * scale[..., None], axis=-1)


def in_push(contact: Contact, f: np.ndarray, *, tol: float = INSIDE_TOL) -> np.ndarray:
    """Whether forces f (..., 2) lie in the push half-plane n . f >= 0 (relative tolerance)."""
    scale = np.maximum(np.linalg.norm(f, axis=-1), 1e-300)
    return f @ contact.normal >= -tol * scale


def boundary_angles_deg(contact: Contact) -> np.ndarray:
    """Force-direction angles (deg, in [0, 360)) where this contact's flags change:
    the two cone edges and the two push-half-plane boundaries n_i rotated by +-90 deg."""
    a = contact.normal_deg
    h = contact.half_angle_deg()
    return np.mod(np.array([a + h, a - h, a + 90.0, a - 90.0]), 360.0)
