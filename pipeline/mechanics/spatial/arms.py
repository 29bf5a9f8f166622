"""Spatial serial arms from URDF text (docs/method.md, spatial systems).

:func:`read_chain` reads which joints carry a tip frame (for the config layer's checks and
defaults). The arm of a spatial robot is that chain; every other joint is locked at 0.
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pipeline.errors import InputError, SingularArmError, UnknownFrameError, UrdfError
from pipeline.mechanics.arms import SINGULAR_RCOND, ArmBias
from pipeline.mechanics.spatial.spec import SpatialRobotSpec


@dataclass(frozen=True)
class Chain:
    """The joints that move a tip frame.

    Attributes:
        joints: names of the joints carrying the tip frame, base to tip (movable only).
        effort: the URDF effort limit of each (N m); nan where the URDF gives none (or inf).
        continuous: whether each is a continuous (unbounded revolute) joint, whose
            configuration is (cos q, sin q).
        frames: every frame name of the model.
    """

    joints: tuple[str, ...]
    effort: tuple[float, ...]
    continuous: tuple[bool, ...]
    frames: tuple[str, ...]


def build_model(urdf_xml: str) -> pin.Model:
    """Pinocchio model of a URDF text (fixed base; meshes are not read).

    Raises:
        UrdfError: if the text is not a URDF Pinocchio can read.
    """
    check_inertials(urdf_xml)      # first: urdfdom prints its own warnings on stderr
    try:
        return pin.buildModelFromXML(urdf_xml)
    except (ValueError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UrdfError(f"the URDF does not parse: {first}") from None


#: a link's 3 x 3 inertia is positive semidefinite when its least eigenvalue is >= -this
#: times its largest |entry| (URDFs round their moments)
INERTIA_PSD_TOL = 1e-9
INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")


def check_inertials(urdf_xml: str) -> None:
    """UrdfError naming the link unless every link's ``<inertial>`` has a finite mass >= 0
    and a finite, positive semidefinite inertia (urdfdom reads an entry that is not a number
    as a link without inertia and only prints a warning; it takes negative masses)."""
    try:
        root = ET.fromstring(urdf_xml)
    except ET.ParseError:
        return                                  # Pinocchio read it: leave it to Pinocchio
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        name = link.get("name", "?")
        mass, inertia = inertial.find("mass"), inertial.find("inertia")
        given = {"mass": None if mass is None else mass.get("value", "0")}
        given.update({k: inertia.get(k, "0") for k in INERTIA_KEYS} if inertia is not None
                     else {})
        values = {}
        for k, text in given.items():
            try:
                values[k] = float(text) if text is not None else 0.0
            except ValueError:
                values[k] = math.nan
            if not math.isfinite(values[k]):
                raise UrdfError(f"link {name!r}: inertial {k} = {text!r}; expected a finite "
                                f"number")
        if values["mass"] < 0:
            raise UrdfError(f"link {name!r}: inertial mass {values['mass']:g}; expected a "
                            f"mass >= 0 (kg)")
        if inertia is not None:
            xx, xy, xz, yy, yz, zz = (values[k] for k in INERTIA_KEYS)
            m = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
            scale = float(np.max(np.abs(m)))
            low = float(np.linalg.eigvalsh(m / scale)[0]) if scale > 0 else 0.0
            if low < -INERTIA_PSD_TOL:
                raise UrdfError(f"link {name!r}: inertia {m.tolist()} is not positive "
                                f"semidefinite (least eigenvalue {low * scale:.6g}); expected "
                                f"the 3 x 3 inertia of a body (kg m^2)")


def frame_id(model: pin.Model, name: str) -> int:
    """The id of the frame called ``name``. A URDF may give a link and a joint one name (a
    fixed joint named after its child link, as in example-robot-data's z1, or a revolute one,
    as in its so100); Pinocchio then holds several frames of that name, and this takes the
    link's (the BODY frame: a tip names a link), else the first.

    Raises:
        UnknownFrameError: if no frame is called ``name``.
    """
    ids = [i for i, f in enumerate(model.frames) if f.name == name]
    if not ids:
        raise UnknownFrameError(name, dict.fromkeys(f.name for f in model.frames))
    body = [i for i in ids if model.frames[i].type == pin.FrameType.BODY]
    return (body or ids)[0]


def chain_joint_ids(model: pin.Model, tip: str) -> tuple[int, list[int]]:
    """(tip frame id (:func:`frame_id`), ids of the joints carrying it, base to tip,
    universe excluded).

    Raises:
        UnknownFrameError: if ``tip`` is not a frame of the model.
        UrdfError: if a chain joint is not revolute or continuous (prismatic, floating,
            planar or spherical joints are not arm joints here).
    """
    fid = frame_id(model, tip)
    ids = [j for j in model.supports[model.frames[fid].parentJoint] if j != 0]
    for j in ids:
        kind = model.joints[j].shortname()
        if model.joints[j].nv != 1 or not kind.startswith("JointModelR"):
            raise UrdfError(f"joint '{model.names[j]}' on the chain to '{tip}' is a {kind} "
                            f"joint; expected revolute or continuous joints")
    return fid, ids


def read_chain(urdf_xml: str, *, tip: str) -> Chain:
    """The chain of joints carrying frame ``tip`` in a URDF text.

    Raises:
        UrdfError: if the XML does not parse (or a chain joint is not revolute/continuous).
        UnknownFrameError: if ``tip`` is not a frame (attributes ``tip``, ``frames``).
    """
    model = build_model(urdf_xml)
    _, ids = chain_joint_ids(model, tip)
    effort = []
    for j in ids:
        e = float(model.effortLimit[model.joints[j].idx_v])
        effort.append(e if np.isfinite(e) else float("nan"))
    return Chain(joints=tuple(model.names[j] for j in ids), effort=tuple(effort),
                 continuous=tuple(model.joints[j].nq == 2 for j in ids),
                 frames=tuple(dict.fromkeys(f.name for f in model.frames)))


def rpy_matrix(rpy_deg) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll) (3, 3) for (roll, pitch, yaw) in degrees."""
    r, p, y = np.deg2rad(np.asarray(rpy_deg, float))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return Rz @ Ry @ Rx


@dataclass(frozen=True)
class SpatialArmModel:
    """A robot's arm model: the chain to the tip (other joints locked at 0), with a frame
    ``contact_tip`` at the tip point, and its configuration.

    Attributes:
        model: the reduced Pinocchio model (base axes). tip: id of the tip-point frame.
        q: configuration (nq,) (continuous joints as (cos, sin)).
        rotation: R (3, 3) base to world.  base: base position (3,) in world (m).
    """

    model: pin.Model
    tip: int
    q: np.ndarray
    rotation: np.ndarray
    base: np.ndarray


def arm_model(robot: SpatialRobotSpec, *, index: int = 0) -> SpatialArmModel:
    """Build robot ``index``'s reduced model and place its base (module doc)."""
    full = build_model(robot.urdf_xml)
    fid, ids = chain_joint_ids(full, robot.tip)
    if len(robot.q_deg) != len(ids):
        raise InputError(
            f"robot {index + 1}: q_deg has {len(robot.q_deg)} angles, the chain to "
            f"'{robot.tip}' has {len(ids)} joints ({', '.join(full.names[j] for j in ids)})")
    lock = [j for j in range(1, full.njoints) if j not in ids]
    frame = full.frames[fid]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    # the tip frame's placement in its (kept) parent joint is unchanged by the reduction
    parent = model.getJointId(full.names[frame.parentJoint]) if frame.parentJoint else 0
    ftip = frame_id(model, robot.tip)
    placement = model.frames[ftip].placement * pin.SE3(np.eye(3), np.asarray(robot.tip_offset, float))
    tip = model.addFrame(pin.Frame("contact_tip", parent, ftip, placement, pin.FrameType.OP_FRAME))
    q = np.zeros(model.nq)
    for k, j in enumerate(range(1, model.njoints)):
        a = np.deg2rad(float(robot.q_deg[k]))
        jm = model.joints[j]
        if jm.nq == 2:
            q[jm.idx_q:jm.idx_q + 2] = (np.cos(a), np.sin(a))
        else:
            q[jm.idx_q] = a
    R = rpy_matrix(robot.base_rpy_deg)
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    base = np.asarray(robot.point, float) - R @ data.oMf[tip].translation
    return SpatialArmModel(model=model, tip=tip, q=q, rotation=R, base=base)


@dataclass(frozen=True)
class SpatialArmState:
    """A spatial arm at the analysed instant.

    Attributes:
        arm: its :class:`SpatialArmModel`.
        mass_matrix: M(q) (n, n), kg m^2 (rad).
        jacobian: J (3, n) of the tip point, world axes, m/rad.
        joints: world positions (n + 1, 3) of the chain joints, base to tip, then the tip point.
        torque_limit: taumax (n,), N m.
    """

    arm: SpatialArmModel
    mass_matrix: np.ndarray
    jacobian: np.ndarray
    joints: np.ndarray
    torque_limit: np.ndarray

    @property
    def n(self) -> int:
        return self.jacobian.shape[1]


def spatial_arm(robot: SpatialRobotSpec, *, index: int = 0) -> SpatialArmState:
    """Robot ``index``'s M, J (world axes) and joint positions at its posture.

    Raises:
        SingularArmError: if rank J < 3 (sigma_min / sigma_max < SINGULAR_RCOND).
    """
    arm = arm_model(robot, index=index)
    model, data, q, R = arm.model, arm.model.createData(), arm.q, arm.rotation
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    pin.framesForwardKinematics(model, data, q)
    J = R @ pin.computeFrameJacobian(model, data, q, arm.tip, pin.LOCAL_WORLD_ALIGNED)[:3, :]
    joints = np.vstack([data.oMi[j].translation for j in range(1, model.njoints)]
                       + [data.oMf[arm.tip].translation]) @ R.T + arm.base
    sv = np.linalg.svd(J, compute_uv=False) if J.size else np.zeros(1)
    if J.shape[1] < 3 or sv[0] == 0 or sv[-1] / sv[0] < SINGULAR_RCOND:
        raise SingularArmError(
            f"robot {index + 1}: tip Jacobian has rank < 3 at q_deg={list(robot.q_deg)} "
            f"(singular values {sv.tolist()}); the arm cannot follow the object")
    return SpatialArmState(arm=arm, mass_matrix=M, jacobian=J, joints=joints,
                           torque_limit=np.asarray(robot.torque_limit, float))


def spatial_arm_bias(state: SpatialArmState, *, tip_velocity, gravity) -> ArmBias:
    """The arm's bias terms (world axes) when its tip point moves with ``tip_velocity``
    (3,) m/s under ``gravity`` (3,) m/s^2: qd = J^+ v_tip, h = rnea(q, qd, 0) with the
    model's gravity R^T g, Jdot qd = R a_cl with a_cl the tip point's classical
    acceleration at qdd = 0 (LOCAL_WORLD_ALIGNED, base axes)."""
    arm = state.arm
    model, data, R = arm.model.copy(), None, arm.rotation
    model.gravity = pin.Motion(R.T @ np.asarray(gravity, float), np.zeros(3))
    data = model.createData()
    qd = np.linalg.pinv(state.jacobian) @ np.asarray(tip_velocity, float)
    zero = np.zeros(model.nv)
    h = pin.rnea(model, data, arm.q, qd, zero).copy()
    pin.forwardKinematics(model, data, arm.q, qd, zero)
    acc = pin.getFrameClassicalAcceleration(model, data, arm.tip, pin.LOCAL_WORLD_ALIGNED).linear
    return ArmBias(joint_velocity=qd, bias_torque=h, tip_bias_acceleration=R @ acc)
