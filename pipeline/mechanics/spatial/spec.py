"""Plain descriptions of one spatial case (docs/method.md, spatial systems).

The config layer resolves every robot's URDF (an example-robot-data name or a path) to its
text and checks every value; the mechanics core builds its Pinocchio models from the text
(``urdf_xml``) and never reads files. Angles in degrees, lengths in m, masses in kg,
inertias in kg m^2 (world axes), torques in N m. u = (ax, ay, az, alpha_x, alpha_y,
alpha_z) is the object's acceleration at its mass centre, the world origin.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

from pipeline.mechanics.spec import SpecProperties

CONES = ("circular", "pyramid")
SPATIAL_POLICIES = ("optimal_force", "optimal_wrench", "min_squeeze")


@dataclass(frozen=True)
class SpatialRobotSpec:
    """One URDF arm and its point contact.

    Attributes:
        urdf: the robot as the user wrote it (an example-robot-data name or a path).
        urdf_sha256: sha256 hex digest of ``urdf_xml`` (part of the case id).
        urdf_xml: the URDF text the model is built from.
        tip: the tip frame's name; the tip point is its origin plus ``tip_offset``.
        q_deg: one angle per joint of the chain to the tip, base to tip (deg; continuous
            joints too); every other joint is locked at 0.
        torque_limit: taumax of each chain joint (N m), > 0.
        point: contact point r_i from the object's mass centre, world axes (m).
        normal: inward unit contact normal n_i (world axes).
        mu: friction coefficient mu_i >= 0.
        cone: one of :data:`CONES`.
        pyramid_k: number of pyramid edges K >= 3 when ``cone == "pyramid"``, else 0.
        tip_offset: the tip point in the tip frame (m).
        base_rpy_deg: base orientation (roll, pitch, yaw) in deg, R = Rz(yaw) Ry(pitch)
            Rx(roll); the base position is the one that puts the tip point on ``point``.
    """

    urdf: str
    urdf_sha256: str
    urdf_xml: str = field(repr=False)
    tip: str
    q_deg: tuple[float, ...]
    torque_limit: tuple[float, ...]
    point: tuple[float, float, float]
    normal: tuple[float, float, float]
    mu: float
    cone: str = "circular"
    pyramid_k: int = 0
    tip_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    base_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def n_joints(self) -> int:
        return len(self.q_deg)

    def to_dict(self) -> dict:
        """The robot in the YAML input shape (``urdf`` as written, never the text)."""
        cone: object = self.cone if self.cone == "circular" else {"pyramid": self.pyramid_k}
        return {
            "urdf": self.urdf,
            "urdf_sha256": self.urdf_sha256,
            "tip": self.tip,
            "tip_offset": list(self.tip_offset),
            "base_rpy_deg": list(self.base_rpy_deg),
            "q_deg": list(self.q_deg),
            "torque_limit": list(self.torque_limit),
            "contact": {"point": list(self.point), "normal": list(self.normal),
                        "mu": self.mu, "cone": cone},
        }


@dataclass(frozen=True)
class SpatialCaseSpec(SpecProperties):
    """One fully resolved spatial case.

    Attributes:
        robots: the m >= 2 robots.
        object_mass: m0 (kg) > 0.
        object_inertia: I0 (3 x 3, rows) about the mass centre, world axes (kg m^2),
            symmetric positive definite.
        policy: one of :data:`SPATIAL_POLICIES`.
        torque_norm: one of :data:`pipeline.mechanics.spec.TORQUE_NORMS`.
        name: the system's name.
        gravity: g (3,) on the object and every link, world axes (m/s^2).
        object_velocity: the object's twist (vx, vy, vz, wx, wy, wz) at its mass centre
            (m/s, rad/s).
    """

    robots: tuple[SpatialRobotSpec, ...]
    object_mass: float
    object_inertia: tuple[tuple[float, float, float], ...]
    policy: str = "optimal_wrench"
    torque_norm: str = "l2"
    name: str = "system"
    gravity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    object_velocity: tuple[float, ...] = (0.0,) * 6
    space: ClassVar[str] = "spatial"

    def to_dict(self) -> dict:
        """The case in the YAML input shape with ``space: spatial`` (every default written
        out); robots carry ``urdf`` as written and ``urdf_sha256``, never the URDF text.
        Round-trips through :func:`pipeline.case_from_dict` given the same files."""
        return {
            "space": self.space,
            "name": self.name,
            "object": {"mass": self.object_mass,
                       "inertia": [list(row) for row in self.object_inertia],
                       "velocity": list(self.object_velocity)},
            "gravity": list(self.gravity),
            "policy": self.policy,
            "torque_norm": self.torque_norm,
            "robots": [r.to_dict() for r in self.robots],
        }
