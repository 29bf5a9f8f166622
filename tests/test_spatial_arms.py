"""Spatial arms from URDF: the chain reader, the dynamics against Pinocchio's forward dynamics
with the contact force applied (aba with fext), and the tip point's velocity and acceleration
against the object's point kinematics by finite differences of the forward kinematics."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import spatial_systems as ss

from pipeline.errors import InputError, UnknownFrameError, UrdfError
from pipeline.mechanics.spatial.arms import check_inertials, read_chain, rpy_matrix, spatial_arm
from pipeline.mechanics.spatial.system import SpatialSystem


def test_read_chain_of_a_written_urdf():
    c = read_chain(ss.ARM4, tip="tool")
    assert c.joints == ("j1", "j2", "j3", "j4")
    assert c.continuous == (False, True, False, False)
    assert c.effort == (40.0, 30.0, 40.0, 40.0)
    assert "link3" in c.frames and "tool" in c.frames
    # a frame in the middle of the chain carries only the joints before it
    assert read_chain(ss.ARM4, tip="link2").joints == ("j1", "j2")


def test_read_chain_of_the_panda():
    c = read_chain(ss.panda_urdf(), tip="panda_link8")
    assert c.joints == tuple(f"panda_joint{k}" for k in range(1, 8))
    assert c.effort == (87.0,) * 4 + (12.0,) * 3


def test_inertials_that_are_not_a_body_are_refused():
    """urdfdom reads a mass that is not a number as a link without inertia (a warning on
    stderr only) and takes negative masses and inertias: each is a UrdfError naming the
    link; the written arms and the named robots' URDFs pass."""
    import re

    first = re.search(r'<mass value="([^"]+)"/>', ss.ARM3)
    assert first is not None
    at = lambda text: ss.ARM3[:first.start()] + text + ss.ARM3[first.end():]
    link = re.findall(r'<link name="([^"]+)">', ss.ARM3[:first.start()])[-1]
    for mass, problem in (('"abc"', "expected a finite number"), ('"nan"', "finite number"),
                          ('"-1"', "expected a mass >= 0")):
        with pytest.raises(UrdfError, match=rf"link '{link}': inertial mass.*{problem}"):
            read_chain(at(f"<mass value={mass}/>"), tip="tool")
    inertia = re.search(r"<inertia [^>]*/>", ss.ARM3[first.end():])
    assert inertia is not None
    i0, i1 = first.end() + inertia.start(), first.end() + inertia.end()
    bad = '<inertia ixx="1" ixy="2" ixz="0" iyy="1" iyz="0" izz="1"/>'   # eigenvalue -1
    with pytest.raises(UrdfError, match=rf"link '{link}': inertia .* not positive "
                                        r"semidefinite \(least eigenvalue -1"):
        read_chain(ss.ARM3[:i0] + bad + ss.ARM3[i1:], tip="tool")
    from pipeline.config.urdf import ROBOT_NAMES, resolve_urdf

    for xml in [ss.ARM3, ss.ARM4] + [resolve_urdf(name).xml for name in ROBOT_NAMES]:
        check_inertials(xml)


def test_read_chain_errors():
    with pytest.raises(UnknownFrameError) as e:
        read_chain(ss.ARM3, tip="tol")
    assert e.value.tip == "tol" and "tool" in e.value.frames
    assert "did you mean 'tool'" in str(e.value)
    assert isinstance(e.value, UrdfError) and isinstance(e.value, InputError)
    with pytest.raises(UrdfError, match="does not parse"):
        read_chain("<robot name='x'><link", tip="tool")


def test_a_tip_named_like_its_joint_is_the_link():
    """A URDF may name a joint like its child link (example-robot-data's z1: a fixed joint
    ``gripperStator``; its so100: a revolute ``gripper``): Pinocchio then holds two frames
    of that name, and the tip is the link's. Checked against the same arm with distinct
    names: the same chain and the same tip position at a posture."""
    named = ss.ARM3.replace('joint name="tool_joint"', 'joint name="tool"').replace(
        'joint name="j3"', 'joint name="link3"')
    assert named != ss.ARM3
    assert read_chain(named, tip="tool").joints == ("j1", "j2", "link3")
    assert read_chain(named, tip="link3").joints == ("j1", "j2", "link3")
    a = ss.arm3((0.1, 0.0, 0.0), (1.0, 0.0, 0.0), q_deg=(20.0, 30.0, 60.0))
    kw = dict(q_deg=a.q_deg, torque_limit=a.torque_limit, point=a.point, normal=a.normal)
    got = spatial_arm(ss.robot(named, tip="tool", **kw))
    want = spatial_arm(ss.robot(ss.ARM3, tip="tool", **kw))
    assert np.allclose(got.joints, want.joints, atol=1e-12)
    assert np.allclose(got.jacobian, want.jacobian, atol=1e-12)
    # the example-robot-data z1 ships such a tip
    chain = read_chain(ss.robot_urdf("z1_description/urdf/z1.urdf"), tip="gripperStator")
    assert len(chain.joints) == 6 and chain.frames.count("gripperStator") == 1


def test_rpy_matrix_is_z_y_x():
    R = rpy_matrix((90.0, 0.0, 0.0))           # roll: y -> z
    assert np.allclose(R @ [0, 1, 0], [0, 0, 1])
    R = rpy_matrix((0.0, 0.0, 90.0))           # yaw: x -> y
    assert np.allclose(R @ [1, 0, 0], [0, 1, 0])
    R = rpy_matrix((30.0, 20.0, 10.0))
    c = lambda a: np.cos(np.deg2rad(a))
    s = lambda a: np.sin(np.deg2rad(a))
    Rz = np.array([[c(10), -s(10), 0], [s(10), c(10), 0], [0, 0, 1]])
    Ry = np.array([[c(20), 0, s(20)], [0, 1, 0], [-s(20), 0, c(20)]])
    Rx = np.array([[1, 0, 0], [0, c(30), -s(30)], [0, s(30), c(30)]])
    assert np.allclose(R, Rz @ Ry @ Rx)


def _independent_model(r):
    """The arm built here: the URDF with the non-chain joints locked at 0, the tip point's
    world placement from the base rotation, the q vector from degrees."""
    full = pin.buildModelFromXML(r.urdf_xml)
    fid = full.getFrameId(r.tip)
    chain = [j for j in full.supports[full.frames[fid].parentJoint] if j]
    lock = [j for j in range(1, full.njoints) if j not in chain]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    q = []
    for k in range(1, model.njoints):
        a = np.deg2rad(r.q_deg[k - 1])
        q += [np.cos(a), np.sin(a)] if model.joints[k].nq == 2 else [a]
    return model, np.array(q), model.getFrameId(r.tip)


SPECS = {"three": ss.three_arms_box(gravity=(0.3, -1.0, -9.81), velocity=(0.1, -0.2, 0.05, 0.4, -0.3, 0.6)),
         "pandas": ss.panda_pair(gravity=(0.0, 0.0, -9.81), velocity=(0.0, 0.1, 0.0, 0.2, 0.0, -0.5)),
         "kinova-ur5": ss.case([ss.kinova((0.0, 0.15, 0.02), (0.0, -1.0, 0.0), base_rpy_deg=(5.0, -10.0, -90.0),
                                          tip_offset=(0.0, 0.02, 0.05)),
                                ss.ur5((0.15, 0.03, 0.0), (-1.0, 0.0, 0.0), base_rpy_deg=(0.0, 0.0, 180.0))],
                               gravity=(0.0, 1.0, -9.81), velocity=(0.1, 0.0, -0.1, 0.0, 0.3, 0.2))}


@pytest.mark.parametrize("name", sorted(SPECS))
def test_dynamics_against_aba_with_the_contact_force(name):
    """qdd = M^-1 (tau - h - J^T f) (world axes, the system's M, h, J) equals Pinocchio's
    aba(q, qd, tau, fext) with the reaction -f applied at the tip point, gravity in base axes."""
    spec = SPECS[name]
    sysm = SpatialSystem(spec)
    rng = np.random.default_rng(3)
    for i, r in enumerate(spec.robots):
        arm, bias = sysm.arms[i], sysm.bias[i]
        model, q, fid = _independent_model(r)
        R = rpy_matrix(r.base_rpy_deg)
        model.gravity = pin.Motion(R.T @ np.asarray(spec.gravity), np.zeros(3))
        data = model.createData()
        tau = rng.normal(0, 5, model.nv)
        f = rng.normal(0, 10, 3)                                 # on the object, world axes
        pin.framesForwardKinematics(model, data, q)
        tip_pos = data.oMf[fid].act(np.asarray(r.tip_offset, float))   # base axes
        jid = model.frames[fid].parentJoint
        world_force = pin.Force(-R.T @ f, np.cross(tip_pos, -R.T @ f))  # about the base origin
        fext = [pin.Force.Zero() for _ in range(model.njoints)]
        fext[jid] = data.oMi[jid].actInv(world_force)
        qd = bias.joint_velocity
        qdd_aba = pin.aba(model, data, q, qd, tau, fext)
        J, M, h = arm.jacobian, arm.mass_matrix, bias.bias_torque
        qdd = np.linalg.solve(M, tau - h - J.T @ f)
        assert np.allclose(qdd, qdd_aba, rtol=1e-9, atol=1e-9), (i, qdd, qdd_aba)
        # and the tip point sits on the contact point with the base placement
        assert np.allclose(arm.joints[-1], r.point, atol=1e-12)


@pytest.mark.parametrize("name", sorted(SPECS))
def test_tip_kinematics_against_finite_differences(name):
    """Along the motion q(s) = q (+) (qd s + qdd s^2 / 2), qdd = J^+ (B u + c - Jdot qd), the tip
    point's world position has velocity v + omega x r and acceleration
    a + alpha x r + omega x (omega x r) (central differences of the forward kinematics)."""
    spec = SPECS[name]
    sysm = SpatialSystem(spec)
    v, om = np.asarray(spec.object_velocity[:3]), np.asarray(spec.object_velocity[3:])
    u = np.array([0.5, -1.0, 2.0, 3.0, -1.5, 0.7])
    for i, r in enumerate(spec.robots):
        arm, bias = sysm.arms[i], sysm.bias[i]
        model, q, fid = _independent_model(r)
        data = model.createData()
        R = rpy_matrix(r.base_rpy_deg)
        p = np.asarray(r.point, float)
        target_v = v + np.cross(om, p)
        target_a = u[:3] + np.cross(u[3:], p) + np.cross(om, np.cross(om, p))
        J = arm.jacobian
        qdd = np.linalg.pinv(J) @ (target_a - bias.tip_bias_acceleration)
        qd = bias.joint_velocity

        def tip(s):
            qs = pin.integrate(model, q, qd * s + 0.5 * qdd * s * s)
            pin.framesForwardKinematics(model, data, qs)
            return R @ data.oMf[fid].act(np.asarray(r.tip_offset, float))

        h = 1e-4
        vel = (tip(h) - tip(-h)) / (2 * h)
        acc = (tip(h) - 2 * tip(0.0) + tip(-h)) / h ** 2
        assert np.allclose(vel, target_v, atol=1e-7), (i, vel, target_v)
        assert np.allclose(acc, target_a, atol=2e-4 * max(1.0, np.abs(target_a).max())), (i, acc, target_a)


def test_singular_arm_is_reported():
    from pipeline.errors import SingularArmError
    two = ss.chain_urdf("arm2", [("revolute", "z", 0.3, 1.0), ("revolute", "y", 0.3, 1.0)])
    planar3 = ss.chain_urdf("planar3", [("revolute", "y", 0.3, 1.0), ("revolute", "y", 0.3, 1.0),
                                        ("revolute", "y", 0.3, 1.0)])
    spec = ss.case([ss.robot(two, tip="tool", q_deg=(10, 20), torque_limit=(5, 5),
                             point=(-0.1, 0, 0), normal=(1, 0, 0)),
                    ss.arm3((0.1, 0, 0), (-1, 0, 0))])
    with pytest.raises(SingularArmError, match="rank < 3"):      # two joints: rank 2
        SpatialSystem(spec)
    # three parallel axes move the tip in a plane only
    spec = ss.case([ss.robot(planar3, tip="tool", q_deg=(10, 20, 30), torque_limit=(5, 5, 5),
                             point=(-0.1, 0, 0), normal=(1, 0, 0)),
                    ss.arm3((0.1, 0, 0), (-1, 0, 0))])
    with pytest.raises(SingularArmError, match="rank < 3"):
        SpatialSystem(spec)
