"""Plain, validated descriptions of one case: the input type of the mechanics core.

The config layer (:mod:`pipeline.config`) turns a YAML/dict system into a :class:`CaseSpec`;
the mechanics core never reads files. All angles here are in degrees, lengths in m, masses in
kg, inertias in kg m^2, torques in N m, exactly as the user wrote them.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

POLICIES = ("class_B", "class_C", "optimal_force", "optimal_wrench", "min_squeeze")
PAPER_POLICIES = ("class_B", "class_C")
TORQUE_NORMS = ("l2", "l2_per_robot", "linf")
CLASS_B_PUSHERS = ("best", "1", "2")
CLASS_B_SQUEEZES = ("contact_line", "normal")
BALANCES = ("force", "wrench")

#: balance model implied by each policy (docs/method.md sections 4-5)
POLICY_BALANCE = {
    "class_B": "force",
    "class_C": "force",
    "optimal_force": "force",
    "optimal_wrench": "wrench",
    "min_squeeze": "wrench",
}


@dataclass(frozen=True)
class RobotSpec:
    """One planar serial arm and its contact.

    Attributes (all tuples have one entry per link, n >= 2):
        length: link lengths l_k (m).
        mass: link masses m_k (kg).
        com: distance c_k of link k's mass centre from its joint (m).
        inertia: inertia I_k about the link's mass centre (kg m^2).
        torque_limit: taumax_k (N m), > 0.
        q_deg: relative joint angles (deg).
        point: contact point p_i in the object frame (m).
        normal_deg: angle of the inward contact normal n_i (deg).
        mu: friction coefficient mu_i >= 0.
    """

    length: tuple[float, ...]
    mass: tuple[float, ...]
    com: tuple[float, ...]
    inertia: tuple[float, ...]
    torque_limit: tuple[float, ...]
    q_deg: tuple[float, ...]
    point: tuple[float, float]
    normal_deg: float
    mu: float

    @property
    def n_links(self) -> int:
        return len(self.length)


class SpecProperties:
    """What a case spec (planar :class:`CaseSpec` or spatial ``SpatialCaseSpec``) derives
    from its fields ``robots``, ``policy``, ``gravity`` and ``object_velocity``."""

    @property
    def has_bias(self) -> bool:
        """Whether gravity or the object's velocity is non-zero (docs/method.md
        section 10): the torques are then affine, not linear, in u."""
        return any(self.gravity) or any(self.object_velocity)

    @property
    def balance(self) -> str:
        """The balance model of the policy (:data:`POLICY_BALANCE`)."""
        return POLICY_BALANCE[self.policy]

    @property
    def m(self) -> int:
        """The number of robots."""
        return len(self.robots)


@dataclass(frozen=True)
class CaseSpec(SpecProperties):
    """One fully resolved case: system, policy and options.

    Attributes:
        robots: the m >= 2 robots.
        object_mass: m0 (kg) > 0.
        object_inertia: J0 about the mass centre (kg m^2) > 0.
        policy: one of :data:`POLICIES`.
        torque_norm: one of :data:`TORQUE_NORMS`.
        class_b_pusher: one of :data:`CLASS_B_PUSHERS` (class_B only).
        class_b_squeeze: one of :data:`CLASS_B_SQUEEZES` (class_B only).
        name: the system's name (for messages and tables).
        gravity: g acting on the object and on every link, world axes (m/s^2); planar
            (gx, gy). Default 0.
        object_velocity: the object's twist at its mass centre, linear then angular
            (m/s, rad/s); planar (vx, vy, omega). Default 0.
    """

    robots: tuple[RobotSpec, ...]
    object_mass: float
    object_inertia: float
    policy: str = "class_B"
    torque_norm: str = "l2"
    class_b_pusher: str = "best"
    class_b_squeeze: str = "contact_line"
    name: str = "system"
    gravity: tuple[float, ...] = (0.0, 0.0)
    object_velocity: tuple[float, ...] = (0.0, 0.0, 0.0)
    space: ClassVar[str] = "planar"

    def to_dict(self) -> dict:
        """The case in the YAML input shape (every default written out, except that
        ``gravity`` and ``object.velocity`` appear only when non-zero, so that a case
        without bias terms keeps the dict, and so the case id, it had before they
        existed); round-trips through :func:`pipeline.case_from_dict`."""
        obj: dict = {"mass": self.object_mass, "inertia": self.object_inertia}
        if any(self.object_velocity):
            obj["velocity"] = list(self.object_velocity)
        out = {
            "name": self.name,
            "object": obj,
            "policy": self.policy,
            "torque_norm": self.torque_norm,
            "class_b_pusher": self.class_b_pusher,
            "class_b_squeeze": self.class_b_squeeze,
            "robots": [
                {
                    "links": {
                        "length": list(r.length), "mass": list(r.mass), "com": list(r.com),
                        "inertia": list(r.inertia), "torque_limit": list(r.torque_limit),
                    },
                    "q_deg": list(r.q_deg),
                    "contact": {"point": list(r.point), "normal_deg": r.normal_deg, "mu": r.mu},
                }
                for r in self.robots
            ],
        }
        if any(self.gravity):
            out["gravity"] = list(self.gravity)
        return out
