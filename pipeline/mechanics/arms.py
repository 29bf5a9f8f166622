"""Planar serial arms built as Pinocchio models (docs/method.md section 2).

An arm with n >= 2 revolute joints about z moves in the (x, y) plane. Joint angles are
relative: link k's absolute angle is q_1 + ... + q_k. Link k has length l_k (m), mass m_k (kg),
mass centre at c_k (m) from its joint along the link, inertia I_k (kg m^2) about its mass
centre. The base is translated so that the tip of the last link lies on the contact point.

Pinocchio gives the joint-space mass matrix M(q) (CRBA) and the tip Jacobian J(q)
(LOCAL_WORLD_ALIGNED frame, rows x and y), so the same code can later load URDF arms.

Bias terms (docs/method.md section 10), when the object moves or gravity acts:
:func:`point_velocity` and :func:`point_bias_acceleration` give the velocity and the
velocity-dependent acceleration of the object point a tip sticks to, :func:`arm_bias` the
arm's minimum-norm joint velocity qd, its bias torque h(q, qd) = C(q, qd) qd + G(q) and the
tip's bias acceleration Jdot qd. World axes: planar (x, y), spatial (x, y, z); the
base frame of every arm is aligned with the world (it is only translated).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
import pinocchio as pin

from pipeline.errors import MechanicsError, SingularArmError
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


@dataclass(frozen=True)
class ArmBias:
    """An arm's velocity-dependent and gravity terms at the analysed instant.

    Attributes (d = 2 planar, 3 spatial; n joints):
        joint_velocity: qd = J^+ v_tip (n,), rad/s: the minimum-norm joint velocity that
            moves the tip with the object (no null-space motion).
        bias_torque: h(q, qd) = C(q, qd) qd + G(q) (n,), N m: the joint torque at qdd = 0
            with no contact force, gravity included (Pinocchio's rnea(q, qd, 0)).
        tip_bias_acceleration: Jdot(q, qd) qd (d,), m/s^2: the tip's classical
            acceleration at qdd = 0, world axes.
    """

    joint_velocity: np.ndarray
    bias_torque: np.ndarray
    tip_bias_acceleration: np.ndarray


def _cross_planar(omega: float, r: np.ndarray) -> np.ndarray:
    """omega e_z x r for a planar r = (r_x, r_y): omega (-r_y, r_x)."""
    return omega * np.array([-r[1], r[0]])


def _split_twist(point: np.ndarray, twist: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(v, omega) of a twist, checked against the point's dimension: planar point (2,)
    with twist (3,) = (vx, vy, omega); spatial point (3,) with twist (6,) = (v, omega)."""
    d = point.shape[0]
    if (d, twist.shape[0]) not in ((2, 3), (3, 6)):
        raise MechanicsError(f"a point of shape {point.shape} and a twist of shape "
                             f"{twist.shape}; expected (2,) with (3,) (planar) or (3,) with "
                             f"(6,) (spatial)")
    return twist[:d], twist[d:]


def point_velocity(point, twist) -> np.ndarray:
    """Velocity v + omega x r of the body point r (m, from the mass centre), in m/s.

    Planar: point (2,), twist (vx, vy, omega) -> (2,), omega x r = omega (-r_y, r_x).
    Spatial: point (3,), twist (v (3,), omega (3,)) -> (3,).
    """
    point = np.asarray(point, float)
    v, omega = _split_twist(point, np.asarray(twist, float))
    if point.shape[0] == 2:
        return v + _cross_planar(omega[0], point)
    return v + np.cross(omega, point)


def point_bias_acceleration(point, twist) -> np.ndarray:
    """Velocity-dependent acceleration omega x (omega x r) of the body point r, m/s^2.

    The point's acceleration is a + alpha x r + omega x (omega x r); this is its last term
    (c_i of docs/method.md section 10). Planar: -omega^2 r, point (2,), twist (3,) -> (2,).
    Spatial: point (3,), twist (6,) -> (3,).
    """
    point = np.asarray(point, float)
    _, omega = _split_twist(point, np.asarray(twist, float))
    if point.shape[0] == 2:
        return -omega[0] ** 2 * point
    return np.cross(omega, np.cross(omega, point))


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


#: the RobotSpec fields that :func:`arm_state` does not read (the contact's normal and
#: friction): robots that differ only in these have equal arm states
ARM_FREE_FIELDS = ("normal_deg", "mu")
#: arm states kept by :func:`shared_arm_state` (per process)
SHARED_ARMS = 64


@lru_cache(maxsize=SHARED_ARMS)
def _arm_state_template(key: RobotSpec, index: int) -> ArmState:
    state = arm_state(key, index=index)
    for a in (state.mass_matrix, state.jacobian, state.base, state.joints, state.torque_limit):
        a.setflags(write=False)         # shared between systems: read only
    return state


def shared_arm_state(robot: RobotSpec, *, index: int = 0) -> ArmState:
    """``arm_state(robot, index=index)``, built once per robot without its
    :data:`ARM_FREE_FIELDS` (e.g. for the friction coefficients a sweep evaluates at one
    posture; the last :data:`SHARED_ARMS` are kept): the same object, its arrays read only.
    Raises what ``arm_state`` raises (nothing is kept then)."""
    return _arm_state_template(replace(robot, **dict.fromkeys(ARM_FREE_FIELDS, 0.0)), index)


def arm_bias(robot: RobotSpec, state: ArmState, *, tip_velocity, gravity) -> ArmBias:
    """Robot ``robot``'s bias terms when its tip moves with ``tip_velocity`` under ``gravity``.

    Args:
        robot: the arm (its posture q_deg).
        state: its :func:`arm_state` (the tip Jacobian J).
        tip_velocity: v_tip (2,), m/s, world axes: the contact point's velocity
            (:func:`point_velocity`).
        gravity: g (2,), m/s^2, world axes (= base axes): acts on every link.

    Returns:
        :class:`ArmBias` with qd = J^+ v_tip; h = rnea(q, qd, 0) with the model's gravity
        set to g, i.e. C(q, qd) qd + G(q) where G(q) = -sum_k m_k J_com,k^T g; and
        Jdot qd = the tip's classical acceleration at (q, qd, qdd = 0) in world axes (from
        Pinocchio's forwardKinematics(q, qd, 0) and getFrameClassicalAcceleration,
        LOCAL_WORLD_ALIGNED: the spatial acceleration would lack the omega x v term).
    """
    model, tip = planar_arm_model(length=robot.length, mass=robot.mass,
                                  com=robot.com, inertia=robot.inertia)
    data = model.createData()
    q = np.deg2rad(np.asarray(robot.q_deg, float))
    d = state.jacobian.shape[0]
    g = np.zeros(3)
    g[:d] = np.asarray(gravity, float)
    model.gravity = pin.Motion(g, np.zeros(3))
    qd = np.linalg.pinv(state.jacobian) @ np.asarray(tip_velocity, float)
    zero = np.zeros(model.nv)
    h = pin.rnea(model, data, q, qd, zero).copy()
    pin.forwardKinematics(model, data, q, qd, zero)
    jdot_qd = pin.getFrameClassicalAcceleration(model, data, tip,
                                                pin.LOCAL_WORLD_ALIGNED).linear[:d].copy()
    return ArmBias(joint_velocity=qd, bias_torque=h, tip_bias_acceleration=jdot_qd)
