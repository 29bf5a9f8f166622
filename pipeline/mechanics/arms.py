"""Planar serial arms built as Pinocchio models (method.md section 2).

An arm with n >= 2 revolute joints about z moves in the (x, y) plane. Joint angles are
relative: link k's absolute angle is q_1 + ... + q_k. Link k has length l_k (m), mass m_k (kg),
mass centre at c_k (m) from its joint along the link, inertia I_k (kg m^2) about its mass
centre. The base is translated so that the tip of the last link lies on the contact point.

Pinocchio gives the joint-space mass matrix M(q) (CRBA) and the tip Jacobian J(q)
(LOCAL_WORLD_ALIGNED frame, rows x and y), so the same code can later load URDF arms.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pipeline.errors import SingularArmError
from pipeline.mechanics.spec import RobotSpec

#: an arm is singular when sigma_min(J) / sigma_max(J) falls below this
SINGULAR_RCOND = 1e-9


def planar_arm_model(*, length, mass, com, inertia) -> tuple[pin.Model, int]:
    """Pinocchio model of a planar n-link arm with its base at the origin.

    Joint k is a revolute-z joint placed at (l_{k-1}, 0, 0) in link k-1's frame; link k's
    inertia has mass m_k, lever (c_k, 0, 0) and rotational inertia I_k about z (the x and
    y moments, irrelevant in the plane, are set equal to I_k).

    Returns:
        (model, tip_frame_id): the frame sits at (l_n, 0, 0) on the last link.
    """
    length = np.asarray(length, float)
    model = pin.Model()
    parent = 0
    placement = pin.SE3.Identity()
    for k in range(len(length)):
        jid = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{k + 1}")
        rot_inertia = np.eye(3) * float(inertia[k])
        body = pin.Inertia(float(mass[k]), np.array([float(com[k]), 0.0, 0.0]), rot_inertia)
        model.appendBodyToJoint(jid, body, pin.SE3.Identity())
        parent = jid
        placement = pin.SE3(np.eye(3), np.array([length[k], 0.0, 0.0]))
    tip = model.addFrame(pin.Frame("tip", parent, 0, placement, pin.FrameType.OP_FRAME))
    return model, tip


@dataclass(frozen=True)
class ArmState:
    """An arm at the analysed instant (at rest).

    Attributes:
        mass_matrix: M(q), shape (n, n), kg m^2.
        jacobian: tip Jacobian J(q), shape (2, n), m/rad, world-aligned.
        base: base position (2,) in m, so that the tip lies on the contact point.
        joints: joint positions (n + 1, 2) in m: joint 1 (the base) first, the tip last.
        torque_limit: taumax (n,), N m.
    """

    mass_matrix: np.ndarray
    jacobian: np.ndarray
    base: np.ndarray
    joints: np.ndarray
    torque_limit: np.ndarray

    @property
    def n(self) -> int:
        return self.jacobian.shape[1]


def arm_state(robot: RobotSpec, *, index: int = 0) -> ArmState:
    """Build robot ``index``'s Pinocchio model and evaluate M, J and the base placement.

    Raises:
        SingularArmError: if rank J < 2 (sigma_min / sigma_max < SINGULAR_RCOND).
    """
    model, tip = planar_arm_model(length=robot.length, mass=robot.mass,
                                  com=robot.com, inertia=robot.inertia)
    data = model.createData()
    q = np.deg2rad(np.asarray(robot.q_deg, float))
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    pin.forwardKinematics(model, data, q)
    pin.updateFramePlacements(model, data)
    J = pin.computeFrameJacobian(model, data, q, tip, pin.LOCAL_WORLD_ALIGNED)[:2, :]
    tip_pos = data.oMf[tip].translation[:2].copy()
    base = np.asarray(robot.point, float) - tip_pos
    joints = np.vstack([data.oMi[j].translation[:2] for j in range(1, model.njoints)] + [tip_pos])
    joints = joints + base
    sv = np.linalg.svd(J, compute_uv=False)
    if sv[0] == 0 or sv[-1] / sv[0] < SINGULAR_RCOND:
        raise SingularArmError(
            f"robot {index + 1}: tip Jacobian has rank < 2 at q_deg={list(robot.q_deg)} "
            f"(singular values {sv.tolist()}); the arm cannot follow the object")
    return ArmState(mass_matrix=M, jacobian=J, base=base, joints=joints,
                    torque_limit=np.asarray(robot.torque_limit, float))
