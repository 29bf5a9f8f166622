"""Arms (docs/method.md section 2-3): Pinocchio's M(q), J(q) and base placement against textbook
closed forms, finite differences of an independent forward kinematics, the kinetic energy,
and the classic dynamic manipulability ellipsoid (pycapacity)."""
from __future__ import annotations

import numpy as np
import pytest
import systems as S
from hypothesis import given, settings

from pipeline.errors import SingularArmError
from pipeline.mechanics.arms import arm_state
from pipeline.mechanics.case import Case
from pipeline.mechanics.system import System

HSET = settings(max_examples=40, deadline=None)


def test_two_link_closed_form_non_default_com_inertia():
    l1, l2, m1, m2, c1, c2, I1, I2 = 0.8, 0.6, 1.7, 0.9, 0.25, 0.45, 0.07, 0.031
    for q1, q2 in [(30.0, 50.0), (-120.0, 95.0), (10.0, -160.0)]:
        r = S.robot((q1, q2), (0.3, -0.2), 0.0, 0.5, length=(l1, l2), mass=(m1, m2), com=(c1, c2),
                    inertia=(I1, I2), torque_limit=(2.0, 0.5))
        st_ = arm_state(r)
        a1, a2 = np.deg2rad(q1), np.deg2rad(q2)
        np.testing.assert_allclose(st_.mass_matrix, S.mass_matrix_2link(l1, m1, m2, c1, c2, I1, I2, a2),
                                   rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(st_.jacobian, S.jacobian_2link(l1, l2, a1, a2), rtol=1e-12, atol=1e-13)
        np.testing.assert_allclose(st_.torque_limit, [2.0, 0.5])


@HSET
@given(S.arm_specs())
def test_jacobian_is_central_difference_of_forward_kinematics(r):
    q = np.deg2rad(r.q_deg)
    h = 1e-6
    fd = np.column_stack([(S.tip_position(r.length, q + h * e) - S.tip_position(r.length, q - h * e)) / (2 * h)
                          for e in np.eye(len(q))])
    np.testing.assert_allclose(arm_state(r).jacobian, fd, atol=1e-8)


@HSET
@given(S.arm_specs())
def test_mass_matrix_is_hessian_of_kinetic_energy(r):
    q = np.deg2rad(r.q_deg)
    M = arm_state(r).mass_matrix
    M_ref = S.mass_matrix_energy(r.length, r.mass, r.com, r.inertia, q)
    np.testing.assert_allclose(M, M_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(M, M.T, atol=0)
    assert np.all(np.linalg.eigvalsh(M) > -1e-12)
    # kinetic energy of a random velocity: 1/2 qdot^T M qdot
    qd = np.linspace(-1, 1.3, len(q))
    assert 0.5 * qd @ M @ qd == pytest.approx(S.kinetic_energy(r.length, r.mass, r.com, r.inertia, q, qd),
                                              rel=1e-10, abs=1e-12)


@HSET
@given(S.arm_specs())
def test_base_placed_so_tip_lies_on_contact_point(r):
    st_ = arm_state(r)
    q = np.deg2rad(r.q_deg)
    ref = S.joint_positions(r.length, q, base=np.asarray(r.point) - S.tip_position(r.length, q))
    np.testing.assert_allclose(st_.base, ref[0], atol=1e-12)
    np.testing.assert_allclose(st_.joints, ref, atol=1e-12)
    np.testing.assert_allclose(st_.joints[-1], r.point, atol=1e-12)
    # link lengths are preserved along the chain
    np.testing.assert_allclose(np.linalg.norm(np.diff(st_.joints, axis=0), axis=1), r.length, rtol=1e-12)


@pytest.mark.parametrize("q", [(90.0, 0.0), (0.0, 0.0), (-37.0, 0.0), (10.0, 0.0, 0.0), (45.0, 0.0, 0.0, 0.0),
                               (90.0, 180.0)])
def test_singular_posture_raises(q):
    # q2 = 0 (fully stretched) or folded back with equal lengths: rank J = 1
    r = S.robot(q, (0.0, 0.0), 0.0, 0.5)
    with pytest.raises(SingularArmError):
        arm_state(r)
    other = S.robot((90.0, 90.0), (0.5, 0.0), 180.0, 0.5)
    with pytest.raises(SingularArmError):
        Case(S.case_spec([S.robot(q, (-0.5, 0.0), 0.0, 0.5), other]))


def test_redundant_arm_with_one_straight_joint_is_not_singular():
    # 3 links, q2 = 0 but q3 != 0: rank 2 (the textbook singularity needs all of q2..qn aligned)
    st_ = arm_state(S.robot((30.0, 0.0, 40.0), (0.0, 0.0), 0.0, 0.5))
    assert np.linalg.matrix_rank(st_.jacobian) == 2


@HSET
@given(S.arm_specs())
def test_inertia_part_is_dynamic_manipulability_ellipsoid(r):
    """With no contact force the weighted torque of the least-torque motion of tip
    acceleration a is ||P_i T_i (a, 0)||; the set {a: that <= 1} is the classic dynamic
    manipulability ellipsoid {J M^-1 tau : ||diag(taumax)^-1 tau|| <= 1} (pycapacity)."""
    import pycapacity.robot as pr
    M, J, _, _ = S.robot_dynamics(r)
    ell = pr.acceleration_ellipsoid(J, M, np.asarray(r.torque_limit))
    # robot at the origin so that B = [I | 0]: u = (a, alpha) gives tip acceleration a
    spec = S.case_spec([S.robot(r.q_deg, (0.0, 0.0), 0.0, 0.5, length=r.length, mass=r.mass, com=r.com,
                                inertia=r.inertia, torque_limit=r.torque_limit),
                        S.robot((90.0, 90.0), (0.5, 0.0), 180.0, 0.5)])
    sysm = System(spec)
    sl = sysm.slices[0]
    A = sysm.P[0] @ sysm.T[sl]                     # least-norm weighted torque per unit u
    t = np.linspace(0, 2 * np.pi, 17)
    a = np.column_stack([np.cos(t), np.sin(t)])
    r_code = 1.0 / np.linalg.norm(np.column_stack([a, np.zeros(len(t))]) @ A.T, axis=1)
    r_ell = 1.0 / np.linalg.norm((a @ ell.rotation) / ell.radii, axis=1)
    np.testing.assert_allclose(r_code, r_ell, rtol=1e-8)
    # the free tip force moves along J M^-1 J^T: applying f changes tau by J^T f only
    np.testing.assert_allclose(sysm.S[sl, :2], np.diag(1 / np.asarray(r.torque_limit)) @ J.T, atol=1e-12)


def test_two_link_T_is_D_M_Jinv_B_case_I():
    """T_i = D M J^-1 B for the square (2-link) arms of case I, from the textbook M and J."""
    spec = S.case_I_spec()
    sysm = System(spec)
    for i, r in enumerate(spec.robots):
        q1, q2 = np.deg2rad(r.q_deg)
        M = S.mass_matrix_2link(1, 1, 1, 0.5, 0.5, 1 / 12, 1 / 12, q2)
        J = S.jacobian_2link(1, 1, q1, q2)
        B = np.array([[1, 0, -r.point[1]], [0, 1, r.point[0]]])
        np.testing.assert_allclose(sysm.T[sysm.slices[i]], M @ np.linalg.solve(J, B), atol=1e-12)
        assert sysm.H[i].shape == (2, 0)
        # and the pure-alpha direction of the whole system, against pycapacity per arm
    import pycapacity.robot as pr
    s2 = 0.0
    for r in spec.robots:
        M, J, _, _ = S.robot_dynamics(r)
        ell = pr.acceleration_ellipsoid(J, M, np.asarray(r.torque_limit))
        a = np.array([-r.point[1], r.point[0]])           # tip acceleration for alpha = 1
        s2 += np.sum(((a @ ell.rotation) / ell.radii) ** 2)
    assert Case(spec).alpha_max == pytest.approx(1 / np.sqrt(s2), rel=1e-10)
    per = S.with_options(spec, torque_norm="l2_per_robot")
    vals = []
    for r in spec.robots:
        M, J, _, _ = S.robot_dynamics(r)
        ell = pr.acceleration_ellipsoid(J, M, np.asarray(r.torque_limit))
        a = np.array([-r.point[1], r.point[0]])
        vals.append(np.sum(((a @ ell.rotation) / ell.radii) ** 2))
    assert Case(per).alpha_min == pytest.approx(1 / np.sqrt(max(vals)), rel=1e-10)
