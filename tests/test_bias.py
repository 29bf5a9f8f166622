"""Bias terms (gravity, object velocity), stage 1: the arm terms from Pinocchio against hand-written
closed forms and finite differences, the System offsets, the config keys, and the conic reference
of tests/bias_reference.py against Case (no bias) and the static two-contact hand case."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import bias_reference as R
import numpy as np
import pytest
import scipy.optimize
import systems as S
from hypothesis import assume, example, given, settings
from hypothesis import strategies as st

from pipeline import cli
from pipeline.config import case_id, parse_sweep, resolve_case
from pipeline.config.plan import Samples
from pipeline.errors import ConfigError
from pipeline.mechanics.arms import (
    arm_bias,
    arm_state,
    point_bias_acceleration,
    point_velocity,
)
from pipeline.mechanics.case import Case
from pipeline.mechanics.system import System

ROOT = Path(__file__).resolve().parents[1]
HSET = settings(max_examples=30, deadline=None)
G0 = 9.81


vec = lambda n, lim: st.lists(st.floats(-lim, lim, allow_nan=False), min_size=n, max_size=n)


def christoffel_torque(r, qd, h=1e-5) -> np.ndarray:
    """C(q, qd) qd = Mdot qd - 1/2 d/dq (qd^T M qd), by central differences of the
    kinetic-energy mass matrix (tests/systems.py): Mdot = sum_j dM/dq_j qd_j."""
    q = np.deg2rad(r.q_deg)
    Mq = lambda x: S.mass_matrix_energy(r.length, r.mass, r.com, r.inertia, x)
    dM = [(Mq(q + h * e) - Mq(q - h * e)) / (2 * h) for e in np.eye(len(q))]
    Mdot = sum(d * v for d, v in zip(dM, qd))
    return Mdot @ qd - 0.5 * np.array([qd @ d @ qd for d in dM])


# =========================================================================== arm terms

def test_gravity_torque_two_link_case_I_by_hand():
    """Case I robot 1 (q = 90, -90: link 1 up, link 2 along +x), unit rods, g = (0, -g0):
    link 2's mass centre moves with (-1, 1/2) q1dot + (0, 1/2) q2dot, link 1's horizontally,
    so G = g0 (1/2, 1/2); robot 2 (q = 90, 90: link 2 along -x) mirrors it."""
    spec = S.case_I_spec()
    g = (0.0, -G0)
    for r, want in zip(spec.robots, [(0.5 * G0, 0.5 * G0), (-0.5 * G0, -0.5 * G0)]):
        np.testing.assert_allclose(R.gravity_torque(r, g), want, atol=1e-12)
        b = arm_bias(r, arm_state(r), tip_velocity=np.zeros(2), gravity=g)
        np.testing.assert_allclose(b.bias_torque, want, atol=1e-12)
        np.testing.assert_array_equal(b.joint_velocity, 0.0)
        np.testing.assert_allclose(b.tip_bias_acceleration, 0.0, atol=1e-15)


@HSET
@given(S.arm_specs(2, 3, min_rcond=1e-2), vec(2, 12.0))
def test_gravity_torque_is_com_jacobian_transpose_of_g(r, g):
    """h(q, 0) = G(q) = -sum_k m_k J_com,k^T g (2- and 3-link arms), and the closed-form
    mass-centre Jacobians are central differences of the mass-centre positions."""
    b = arm_bias(r, arm_state(r), tip_velocity=np.zeros(2), gravity=g)
    np.testing.assert_allclose(b.bias_torque, R.gravity_torque(r, g), rtol=1e-10, atol=1e-10)
    # G is the gradient of the potential V = -sum m_k g . p_k
    q = np.deg2rad(r.q_deg)
    th = lambda x: S.abs_angles(x)

    def V(x):
        pos = S.joint_positions(r.length, x)[:-1]
        dirs = np.column_stack([np.cos(th(x)), np.sin(th(x))])
        com = pos + np.asarray(r.com)[:, None] * dirs
        return -sum(m * np.dot(g, p) for m, p in zip(r.mass, com))

    eps = 1e-6
    grad = np.array([(V(q + eps * e) - V(q - eps * e)) / (2 * eps) for e in np.eye(len(q))])
    np.testing.assert_allclose(b.bias_torque, grad, atol=1e-7 * (1 + np.abs(grad).max()))


@HSET
@given(S.arm_specs(min_rcond=1e-2), vec(2, 2.0))
def test_jdot_qd_is_derivative_of_jacobian_along_the_motion(r, v_tip):
    """Jdot qd = d/dt [J(q + t qd) qd] at t = 0 (central differences of the analytic
    Jacobian), and the closed form -sum_i l_i w_i^2 e(th_i)."""
    state = arm_state(r)
    b = arm_bias(r, state, tip_velocity=v_tip, gravity=(0.0, 0.0))
    qd = b.joint_velocity
    q = np.deg2rad(r.q_deg)
    speed = 1.0 + np.linalg.norm(qd)   # near-singular postures move fast: steps in time scale with it
    h = 1e-5 / speed
    fd = (S.jacobian(r.length, q + h * qd) @ qd - S.jacobian(r.length, q - h * qd) @ qd) / (2 * h)
    scale = 1 + np.abs(fd).max()
    np.testing.assert_allclose(b.tip_bias_acceleration, fd, atol=1e-7 * scale)
    np.testing.assert_allclose(b.tip_bias_acceleration, R.tip_bias_acceleration(r.length, q, qd),
                               rtol=1e-10, atol=1e-12 * scale)
    # the tip's second derivative along q(t) = q + t qd is Jdot qd (qdd = 0)
    p = lambda t: S.tip_position(r.length, q + t * qd)
    h2 = 1e-4 / speed
    np.testing.assert_allclose(b.tip_bias_acceleration, (p(h2) - 2 * p(0) + p(-h2)) / h2 ** 2,
                               atol=1e-5 * scale)


@HSET
@given(S.arm_specs(min_rcond=1e-2), vec(2, 2.0))
def test_coriolis_torque_is_christoffel_form_of_mass_matrix(r, v_tip):
    """h(q, qd) with g = 0 is C(q, qd) qd = Mdot qd - 1/2 d/dq (qd^T M qd), from finite
    differences of the kinetic-energy mass matrix; and the closed form sum_k m_k J_k^T Jdot_k qd."""
    b = arm_bias(r, arm_state(r), tip_velocity=v_tip, gravity=(0.0, 0.0))
    ref = christoffel_torque(r, b.joint_velocity)
    scale = 1 + np.abs(ref).max()
    np.testing.assert_allclose(b.bias_torque, ref, atol=1e-7 * scale)
    # the closed form sums terms of size ~|qd|^2 that cancel: rounding scales with them
    qd2 = 1 + float(b.joint_velocity @ b.joint_velocity)
    np.testing.assert_allclose(b.bias_torque, R.coriolis_torque(r, b.joint_velocity),
                               rtol=1e-10, atol=1e-12 * scale * qd2)


@HSET
@given(S.arm_specs(min_rcond=1e-2), vec(2, 2.0), vec(2, 12.0))
def test_joint_velocity_moves_the_tip_with_least_norm(r, v_tip, g):
    """J qd = v_tip (central differences of the tip position along q + t qd) and qd is the
    least-norm solution (orthogonal to null(J)); gravity does not change qd or Jdot qd."""
    state = arm_state(r)
    b = arm_bias(r, state, tip_velocity=v_tip, gravity=g)
    q = np.deg2rad(r.q_deg)
    h = 1e-6 / (1.0 + np.linalg.norm(b.joint_velocity))   # near-singular postures move fast
    fd = (S.tip_position(r.length, q + h * b.joint_velocity)
          - S.tip_position(r.length, q - h * b.joint_velocity)) / (2 * h)
    np.testing.assert_allclose(fd, v_tip, atol=1e-7)
    null = np.linalg.svd(S.jacobian(r.length, q))[2][2:]
    np.testing.assert_allclose(null @ b.joint_velocity, 0.0, atol=1e-10)
    b0 = arm_bias(r, state, tip_velocity=v_tip, gravity=(0.0, 0.0))
    np.testing.assert_allclose(b.tip_bias_acceleration, b0.tip_bias_acceleration, atol=1e-14)
    np.testing.assert_allclose(b.bias_torque - b0.bias_torque, R.gravity_torque(r, g),
                               rtol=1e-10, atol=1e-10)


@given(vec(2, 1.0), vec(3, 3.0))
def test_contact_point_kinematics_of_a_rigid_body(p, twist):
    """A body point p moving with the object: x(t) = v t + R(omega t) p (a = alpha = 0);
    x'(0) = v + omega x p and x''(0) = omega x (omega x p) = -omega^2 p (central differences)."""
    v, om = np.asarray(twist[:2]), twist[2]
    rot = lambda a: np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    x = lambda t: v * t + rot(om * t) @ np.asarray(p)
    h = 1e-4
    np.testing.assert_allclose(point_velocity(p, twist), (x(h) - x(-h)) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(point_bias_acceleration(p, twist),
                               (x(h) - 2 * x(0) + x(-h)) / h ** 2, atol=1e-5)
    # spatial shape: the planar twist embedded in 3-D gives the same answers
    p3, tw6 = np.append(p, 0.0), np.array([*v, 0.0, 0.0, 0.0, om])
    np.testing.assert_allclose(point_velocity(p3, tw6)[:2], point_velocity(p, twist), atol=1e-14)
    np.testing.assert_allclose(point_bias_acceleration(p3, tw6)[:2],
                               point_bias_acceleration(p, twist), atol=1e-14)


# =========================================================================== System

def biased(spec, gravity=(0.3, -G0), velocity=(0.2, -0.4, 0.7)):
    return replace(spec, gravity=tuple(gravity), object_velocity=tuple(velocity))


@pytest.mark.parametrize("make", [S.case_I_spec, S.case_II_spec, S.case_III_spec])
def test_zero_bias_system_is_unchanged_and_bias_only_adds_offsets(make):
    spec = make()
    plain, moving = System(spec), System(biased(spec))
    assert not plain.has_bias and moving.has_bias
    np.testing.assert_array_equal(plain.w0, 0.0)
    assert plain.bias == []
    for balance in ("force", "wrench"):
        np.testing.assert_array_equal(plain.balance_offset(balance), 0.0)
        E, b = plain.balance_matrix(balance)
        E2, b2 = moving.balance_matrix(balance)
        np.testing.assert_array_equal(E, E2)
        np.testing.assert_array_equal(b, b2)
    # the homogeneous parts are bit for bit those of the unbiased system
    np.testing.assert_array_equal(plain.T, moving.T)
    np.testing.assert_array_equal(plain.S, moving.S)
    for a, b in zip(plain.H + plain.P, moving.H + moving.P):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("make", [S.case_I_spec, S.case_II_spec, S.case_III_spec])
def test_torque_offset_and_balance_offset_against_closed_forms(make):
    """w0_i = D (M J^+ (c_i - Jdot qd) + h) and T, S, H from the hand-written closed forms;
    b0 = -m0 g (force rows), 0 (moment row)."""
    spec = biased(make())
    sysm = System(spec)
    for i, r in enumerate(spec.robots):
        T, w0, S_, H = R.robot_affine(r, gravity=spec.gravity, velocity=spec.object_velocity)
        sl = sysm.slices[i]
        np.testing.assert_allclose(sysm.w0[sl], w0, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(sysm.T[sl], T, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(sysm.S[sl, 2 * i:2 * i + 2], S_, rtol=1e-12, atol=1e-14)
        proj = lambda A: A @ np.linalg.pinv(A) if A.shape[1] else np.zeros((A.shape[0],) * 2)
        np.testing.assert_allclose(proj(sysm.H[i]), proj(H), atol=1e-10)   # same span
        np.testing.assert_allclose(sysm.contact_velocity[i],
                                   R.contact_velocity(r.point, spec.object_velocity), atol=1e-15)
        np.testing.assert_allclose(sysm.contact_bias[i],
                                   R.contact_bias(r.point, spec.object_velocity), atol=1e-15)
    g = np.asarray(spec.gravity)
    np.testing.assert_allclose(sysm.balance_offset("force"), -spec.object_mass * g, atol=0)
    np.testing.assert_allclose(sysm.balance_offset("wrench"), [*(-spec.object_mass * g), 0.0],
                               atol=0)


def test_affine_torques_are_the_inverse_dynamics_of_the_motion():
    """For random u, f, z: w = T u + w0 + S f + H z equals D (M qdd + h + J^T f) with
    qdd = J^+ (B u + c - Jdot qd) + N z from the closed forms, and that qdd moves the tip
    with the object point: J qdd + Jdot qd = a + alpha x p - omega^2 p."""
    rng = np.random.default_rng(7)
    spec = biased(S.case_II_spec())
    sysm = System(spec)
    vel = np.asarray(spec.object_velocity)
    for i, r in enumerate(spec.robots):
        M, J, _, D = S.robot_dynamics(r)
        q = np.deg2rad(r.q_deg)
        Jp = np.linalg.pinv(J)
        qd = Jp @ R.contact_velocity(r.point, vel)
        jdq = R.tip_bias_acceleration(r.length, q, qd)
        h = R.coriolis_torque(r, qd) + R.gravity_torque(r, spec.gravity)
        N = np.linalg.svd(J)[2][2:].T
        for _ in range(3):
            u, f, z = rng.normal(size=3), rng.normal(size=2), rng.normal(size=N.shape[1])
            tip_acc = u[:2] + u[2] * np.array([-r.point[1], r.point[0]]) - vel[2] ** 2 * np.asarray(r.point)
            zz = np.linalg.lstsq(sysm.H[i], D @ M @ N @ z, rcond=None)[0]   # the same motion in H's basis
            qdd = Jp @ (tip_acc - jdq) + N @ z
            np.testing.assert_allclose(J @ qdd + jdq, tip_acc, atol=1e-12)
            sl = sysm.slices[i]
            w = sysm.T[sl] @ u + sysm.w0[sl] + sysm.S[sl, 2 * i:2 * i + 2] @ f + sysm.H[i] @ zz
            np.testing.assert_allclose(w, D @ (M @ qdd + h + J.T @ f), rtol=1e-10, atol=1e-10)


# =========================================================================== config

def sys_dict(**extra) -> dict:
    rob = lambda x, n, q: {"links": {"length": [1, 1], "mass": [1, 1]}, "q_deg": q,
                           "contact": {"point": [x, 0.0], "normal_deg": n, "mu": 0.5}}
    return {"robots": [rob(-0.5, 0, [90, -90]), rob(0.5, 180, [90, 90])], **extra}


def test_config_reads_gravity_and_velocity_defaults_zero_and_round_trips():
    plain = resolve_case(sys_dict())
    assert plain.gravity == (0.0, 0.0) and plain.object_velocity == (0.0, 0.0, 0.0)
    assert not plain.has_bias
    assert "gravity" not in plain.to_dict() and "velocity" not in plain.to_dict()["object"]
    # zeros written out give the same case (and case id) as no keys
    zeros = resolve_case(sys_dict(gravity=[0, 0], object={"velocity": [0, 0, 0]}))
    assert zeros == plain and zeros.to_dict() == plain.to_dict()
    assert case_id(zeros, Samples()) == case_id(plain, Samples())
    spec = resolve_case(sys_dict(gravity=[0.5, -9.81], object={"mass": 2.0, "velocity": [0.1, 0, 1.5]}))
    assert spec.gravity == (0.5, -9.81) and spec.object_velocity == (0.1, 0.0, 1.5)
    assert spec.object_mass == 2.0 and spec.has_bias
    again = json.loads(json.dumps(spec.to_dict()))
    assert resolve_case(again) == spec
    assert resolve_case(again) == spec
    assert case_id(spec, Samples()) != case_id(plain, Samples())
    only_v = resolve_case(sys_dict(object={"velocity": [0, 0, -2.0]}))
    assert only_v.has_bias and resolve_case(only_v.to_dict()) == only_v


@pytest.mark.parametrize("extra, key, text", [
    ({"gravity": [0, -9.81, 0]}, "gravity", "a list of 2 numbers"),
    ({"gravity": -9.81}, "gravity", "a list of 2 numbers"),
    ({"gravity": "down"}, "gravity", "a list of 2 numbers"),
    ({"gravity": [0, "-9.81"]}, "gravity.1", "a finite number"),
    ({"gravity": [0, True]}, "gravity.1", "a finite number"),
    ({"gravity": [float("nan"), 0]}, "gravity.0", "not finite"),
    ({"object": {"velocity": [0, 0]}}, "object.velocity", "a list of 3 numbers"),
    ({"object": {"velocity": [0, 0, float("inf")]}}, "object.velocity.2", "not finite"),
    ({"object": {"velocity": [0, "fast", 0]}}, "object.velocity.1", "a finite number"),
    ({"object": {"velocity": [False, 0, 0]}}, "object.velocity.0", "a finite number"),
])
def test_bad_gravity_and_velocity_name_the_key(extra, key, text):
    with pytest.raises(ConfigError) as exc:
        resolve_case(sys_dict(**extra))
    assert exc.value.key == key
    assert text in str(exc.value)


@pytest.mark.parametrize("name, key", [("bad_gravity_length", "systems.s.gravity"),
                                       ("bad_velocity_nan", "systems.s.object.velocity.2"),
                                       ("bad_gravity_string", "systems.s.gravity.1")])
def test_validate_rejects_bad_bias_configs_with_exit_2(name, key, capsys):
    path = ROOT / "tests" / "bad_configs" / f"{name}.yaml"
    assert cli.main(["validate", str(path)]) == 2
    assert f" {key}: " in capsys.readouterr().err


def test_dotted_sweep_over_gravity_and_velocity_expands():
    doc = {"name": "t", "samples": {"planar": 8},
           "sweep": {"gravity.1": [0.0, -9.81, -1.62], "object.velocity.2": [0.0, 2.0]},
           "systems": {"s": sys_dict()}}
    cfg = parse_sweep(doc)
    got = [(c.spec.gravity, c.spec.object_velocity) for c in cfg.cases]
    assert got == [((0.0, g), (0.0, 0.0, w)) for g in (0.0, -9.81, -1.62) for w in (0.0, 2.0)]
    assert len({c.case_id for c in cfg.cases}) == 6
    # the all-zero case is the unbiased case of the same system
    plain = parse_sweep({**doc, "sweep": {}})
    assert cfg.cases[0].case_id == plain.cases[0].case_id
    # and under defaults:
    doc2 = {**doc, "defaults": {"gravity": [0.0, -9.81]}, "sweep": {"gravity.0": [0.0, 1.0]}}
    assert [c.spec.gravity for c in parse_sweep(doc2).cases] == [(0.0, -9.81), (1.0, -9.81)]


def test_gravity_swept_as_a_whole_vector():
    """``gravity`` as one axis of [gx, gy] vectors (written under defaults), a list column;
    a bad vector is a ConfigError naming the key."""
    doc = {"name": "t", "samples": {"planar": 8}, "defaults": {"gravity": [0.0, 0.0]},
           "sweep": {"gravity": [[0.0, -9.81], [4.9, -8.5]]}, "systems": {"s": sys_dict()}}
    cfg = parse_sweep(doc)
    assert [c.spec.gravity for c in cfg.cases] == [(0.0, -9.81), (4.9, -8.5)]
    with pytest.raises(ConfigError, match="gravity"):
        parse_sweep({**doc, "sweep": {"gravity": [[0.0, -9.81, 1.0]]}})


# =========================================================================== the reference

@pytest.mark.parametrize("mus", [(0.5, 0.5), (0.1, 0.9)])
def test_reference_without_bias_is_the_case_radius(mus):
    """g = 0, v = 0: the reference's first exit is today's Case.radius (optimal_force, l2)."""
    spec = S.case_I_spec(*mus, policy="optimal_force")
    ref = R.BiasReference(spec, balance="force", norm="l2")
    assert ref.hold_torque() == pytest.approx(0.0, abs=1e-8)
    dirs = S.unit_dirs(np.random.default_rng(3), 8)
    got = np.array([ref.radius(d) for d in dirs])
    np.testing.assert_allclose(got, Case(spec).radius(dirs), rtol=1e-7)
    # r(c d) = r(d) / c without bias
    assert ref.radius(2.5 * dirs[0]) == pytest.approx(got[0] / 2.5, rel=1e-7)


def _hand_hold(spec):
    """Brute force of the two opposed horizontal contacts of case I holding the object:
    f_1 = (N, t), f_2 = (-N, m0 g0 - t) (the only balancing forces; x-normals +x and -x),
    friction |t| <= mu_1 N, |m0 g0 - t| <= mu_2 N; minimise ||(G_i + J_i^T f_i) / taumax||
    over (N, t) by SLSQP from several starts (2-link arms: no null space, qd = 0)."""
    m0 = spec.object_mass
    r1, r2 = spec.robots
    G = [R.gravity_torque(r, (0.0, -G0)) for r in spec.robots]
    Js = [S.jacobian(r.length, np.deg2rad(r.q_deg)) for r in spec.robots]
    tm = [np.asarray(r.torque_limit) for r in spec.robots]

    def w(x):
        f1, f2 = np.array([x[0], x[1]]), np.array([-x[0], m0 * G0 - x[1]])
        return np.concatenate([(G[0] + Js[0].T @ f1) / tm[0], (G[1] + Js[1].T @ f2) / tm[1]])

    cons = [{"type": "ineq", "fun": lambda x: r1.mu * x[0] - x[1]},
            {"type": "ineq", "fun": lambda x: r1.mu * x[0] + x[1]},
            {"type": "ineq", "fun": lambda x: r2.mu * x[0] - (m0 * G0 - x[1])},
            {"type": "ineq", "fun": lambda x: r2.mu * x[0] + (m0 * G0 - x[1])}]
    best = np.inf
    for start in ([20.0, 0.0], [60.0, 5.0], [100.0, -5.0]):
        res = scipy.optimize.minimize(lambda x: w(x) @ w(x), start, constraints=cons,
                                      method="SLSQP", options={"ftol": 1e-14, "maxiter": 500})
        if res.success:
            best = min(best, np.sqrt(res.fun))
    return best


@pytest.mark.parametrize("mus", [(0.5, 0.5), (0.3, 0.7), (0.1, 0.9)])
def test_reference_static_hand_case(mus):
    """Gravity (0, -g0) on case I's object held by two opposed horizontal contacts: the least
    total normal force is N_1 + N_2 = 2 m0 g0 / (mu_1 + mu_2) (both contacts press with the
    squeeze N, and the friction forces mu_1 N + mu_2 N must carry m0 g0); the hold torque is the brute-force minimum over the
    balancing forces, and the reference's holding forces press at least that hard."""
    spec = replace(S.case_I_spec(*mus, policy="optimal_force", object_mass=0.3),
                   gravity=(0.0, -G0))
    spec = replace(spec, robots=tuple(replace(r, torque_limit=(20.0, 15.0)) for r in spec.robots))
    ref = R.BiasReference(spec, balance="force", norm="l2")
    need = spec.object_mass * G0 / sum(mus)
    assert ref.least_squeeze(np.zeros(3)) == pytest.approx(2 * need, rel=1e-9)
    hold = ref.hold_torque()
    assert 0 < hold < 1
    assert hold == pytest.approx(_hand_hold(spec), rel=1e-6)
    f1 = ref.hold_forces[0].value
    assert f1[0] >= need * (1 - 1e-7)          # the squeeze N >= m0 g0 / (mu_1 + mu_2)
    # cannot hold: with a heavy object the hold torque exceeds 1 and the radius is 0
    heavy = replace(spec, object_mass=30.0)
    ref_h = R.BiasReference(heavy, balance="force", norm="l2")
    assert ref_h.hold_torque() > 1.0
    assert ref_h.radius(np.array([1.0, 0.0, 0.0])) == 0.0


def _hand_min_norm(spec, u):
    """min over the balancing forces of two robots (force balance: f_2 = m0 (a - g) - f_1,
    f_1 free in its cone) of the stacked l2 weighted torque, SLSQP on (f_1x, f_1y); torques
    from robot_affine with the least-norm null-space motion (w minus its projection on the
    span of H, by least squares)."""
    maps = [R.robot_affine(r, gravity=spec.gravity, velocity=spec.object_velocity)
            for r in spec.robots]
    Q = spec.object_mass * (np.asarray(u)[:2] - np.asarray(spec.gravity))
    K = [S.cone_matrix(r) for r in spec.robots]

    def least(a, H):
        return a - H @ np.linalg.lstsq(H, a, rcond=None)[0] if H.shape[1] else a

    def w(x):
        f1, f2 = x, Q - x
        return np.concatenate([least(T @ u + w0 + S_ @ f, H)
                               for (T, w0, S_, H), f in zip(maps, (f1, f2))])

    cons = [{"type": "ineq", "fun": lambda x: K[0] @ x},
            {"type": "ineq", "fun": lambda x: K[1] @ (Q - x)}]
    best = np.inf
    for start in (np.zeros(2), Q, 0.5 * Q + np.array([2.0, 0.0]), np.array([5.0, 1.0])):
        res = scipy.optimize.minimize(lambda x: w(x) @ w(x), start, constraints=cons,
                                      method="SLSQP", options={"ftol": 1e-15, "maxiter": 500})
        if res.success and np.all(K[0] @ res.x >= -1e-9) and np.all(K[1] @ (Q - res.x) >= -1e-9):
            best = min(best, np.sqrt(res.fun))
    return best


@pytest.mark.parametrize("make, tmax", [(S.case_I_spec, (4.0, 3.0)),
                                        (S.case_II_spec, (4.0, 3.0, 2.0))])
def test_reference_first_exit_with_bias_by_bisection(make, tmax):
    """With gravity and motion the reference's first exit along d is where the brute-force
    least torque norm at s d crosses 1 (bisection on s; the set is convex and holds 0);
    2-link arms (case I) and 3-link arms with a null space (case II)."""
    spec = replace(make(0.5, 0.5, policy="optimal_force", object_mass=0.2),
                   gravity=(0.0, -2.0), object_velocity=(0.1, -0.2, 0.4))
    spec = replace(spec, robots=tuple(replace(r, torque_limit=tmax) for r in spec.robots))
    ref = R.BiasReference(spec, balance="force", norm="l2")
    hold = ref.hold_torque()
    assert 0 < hold < 1
    assert hold == pytest.approx(_hand_min_norm(spec, np.zeros(3)), rel=1e-6)
    for d in S.planar([0.0, 100.0, 200.0, 290.0], alpha=0.3):
        lo, hi = 0.0, 1.0
        while _hand_min_norm(spec, hi * d) <= 1:
            hi *= 2
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if _hand_min_norm(spec, mid * d) <= 1 else (lo, mid)
        assert ref.radius(d) == pytest.approx(lo, rel=1e-5)


@pytest.mark.parametrize("policy, balance", [("optimal_force", "force"), ("optimal_wrench", "wrench")])
@pytest.mark.parametrize("norm", ["l2", "l2_per_robot", "linf"])
def test_reference_runs_every_norm_and_nests(policy, balance, norm):
    """Every (balance, norm) program solves; wrench balance only adds constraints, so its
    hold torque is no smaller and its radius no larger than force balance's."""
    spec = biased(S.case_II_spec(policy=policy), gravity=(0.0, -1.0), velocity=(0.1, 0.0, 0.3))
    spec = replace(spec, object_mass=0.2, robots=tuple(
        replace(r, torque_limit=(4.0, 4.0, 4.0)) for r in spec.robots))
    ref = R.BiasReference(spec, balance=balance, norm=norm)
    force = R.BiasReference(spec, balance="force", norm=norm)
    hold = ref.hold_torque()
    assert 0 < hold < 1
    assert hold >= force.hold_torque() - 1e-8
    for d in S.planar([30.0, 210.0], alpha=0.2):
        r = ref.radius(d)
        assert 0 < r <= force.radius(d) * (1 + 1e-7)


# =========================================================================== biased sets (Case)

def _affine(spec):
    """Per robot (T, w0, S, H) from the closed forms of the reference (not the System)."""
    return [R.robot_affine(r, gravity=spec.gravity, velocity=spec.object_velocity)
            for r in spec.robots]


def _stacked_l2(maps, u, F, norm="l2"):
    """The torque norm (l2: ||w||_2 stacked; l2_per_robot: max_i ||w_i||_2; linf, arms
    without null space only: max_j |w_j|), each robot's best null-space motion by least
    squares (l2 norms)."""
    out = []
    for (T, w0, S_, H), f in zip(maps, F):
        a = T @ u + w0 + S_ @ f
        assert norm != "linf" or not H.shape[1]
        out.append(a - H @ np.linalg.lstsq(H, a, rcond=None)[0] if H.shape[1] else a)
    if norm == "l2_per_robot":
        return float(max(np.linalg.norm(w) for w in out))
    if norm == "linf":
        return float(np.max(np.abs(np.concatenate(out))))
    return float(np.linalg.norm(np.concatenate(out)))


def _in_cone(r, f, tol=1e-10):
    return bool(np.all(S.cone_matrix(r) @ f >= -tol * max(np.linalg.norm(f), 1e-300)))


def _edges(r):
    """The two edge rays of r's cone: the normal turned by +-atan(mu)."""
    a, h = np.deg2rad(r.normal_deg), np.arctan(r.mu)
    return [np.array([np.cos(a + s * h), np.sin(a + s * h)]) for s in (1, -1)]


def _paper_norm(spec, maps, u):
    """The paper policies' torque norm at u, rules written out with Q = m0 (a - g)
    (docs/method.md section 5 with m0 a replaced by Q): Q = 0 -> no force; Q in some cone ->
    one robot applies Q (least norm); else class_B: the pusher i applies Q + lam e on an edge
    of its cone (e from p_i to p_j, -e in C_j, lam >= 0, n_i . Q >= 0), the other -lam e
    (least norm); class_C: both forces on cone edges summing to Q (least total normal force,
    then least norm). inf where no rule applies."""
    r1, r2 = spec.robots
    Q = spec.object_mass * (np.asarray(u[:2]) - np.asarray(spec.gravity))
    z = np.zeros(2)
    nrm = lambda F: _stacked_l2(maps, u, F, spec.torque_norm)
    if not np.any(Q):
        return nrm([z, z])
    inside = [[Q, z], [z, Q]]
    cand = [nrm(F) for i, F in enumerate(inside) if _in_cone(spec.robots[i], Q)]
    if cand:
        return min(cand)
    best = np.inf
    if spec.policy == "class_B":
        for i in (0, 1):
            ri, rj = spec.robots[i], spec.robots[1 - i]
            e = np.subtract(rj.point, ri.point)
            e = e / np.linalg.norm(e)
            if not _in_cone(rj, -e) or S.normal_vec(ri) @ Q < 0:
                continue
            for k in S.cone_matrix(ri)[:2]:
                if k @ e <= 1e-12:
                    continue
                lam = -(k @ Q) / (k @ e)
                fi, fj = Q + lam * e, -lam * e
                if lam >= 0 and _in_cone(ri, fi) and _in_cone(rj, fj):
                    best = min(best, nrm([fi, fj] if i == 0 else [fj, fi]))
        return best
    found = []
    for e1 in _edges(r1):
        for e2 in _edges(r2):
            a = np.linalg.solve(np.column_stack([e1, e2]), Q)
            if np.all(a >= -1e-10 * np.linalg.norm(Q)):
                F = [a[0] * e1, a[1] * e2]
                found.append((S.normal_vec(r1) @ F[0] + S.normal_vec(r2) @ F[1], nrm(F)))
    if found:
        smin = min(f[0] for f in found)
        best = min(n for s, n in found if s <= smin + 1e-9 * (abs(smin) + np.linalg.norm(Q)))
    return best


def _squeeze_norm(spec, maps, u):
    """min_squeeze at u by two conic programs (cvxpy + Clarabel): the least total normal
    force over the balancing cone forces (balance of the spec), then the least stacked l2
    torque norm among those within 1e-7 of it (the solver's accuracy). inf if nothing
    balances."""
    import cvxpy as cp
    F = [cp.Variable(2) for _ in spec.robots]
    cons = [sum(F) == spec.object_mass * (np.asarray(u[:2]) - np.asarray(spec.gravity))]
    if spec.balance == "wrench":
        cons.append(sum(r.point[0] * f[1] - r.point[1] * f[0] for r, f in zip(spec.robots, F))
                    == spec.object_inertia * u[2])
    cons += [S.cone_matrix(r) @ f >= 0 for r, f in zip(spec.robots, F)]
    sq = sum(S.normal_vec(r) @ f for r, f in zip(spec.robots, F))
    lp = cp.Problem(cp.Minimize(sq), cons)
    lp.solve(solver="CLARABEL")
    if lp.status == "infeasible":
        return np.inf
    W = []
    for (T, w0, S_, H), f in zip(maps, F):
        w = T @ u + w0 + S_ @ f
        W.append(w + H @ cp.Variable(H.shape[1]) if H.shape[1] else w)
    qp = cp.Problem(cp.Minimize(cp.norm(cp.hstack(W), 2)),
                    cons + [sq <= lp.value + 1e-7 * (abs(lp.value) + 1.0)])
    qp.solve(solver="CLARABEL")
    assert qp.status in ("optimal", "optimal_inaccurate"), qp.status
    return float(qp.value)


def _brute_exit(norm_at, d, s_max, n=400, iters=45):
    """First s along d where norm_at(s d) > 1: dense sampling on [0, s_max], then bisection
    between the last good and the first bad sample. 0 if s = 0 is already out."""
    grid = np.linspace(0.0, s_max, n + 1)
    if norm_at(0.0 * d) > 1:
        return 0.0
    for a, b in zip(grid[:-1], grid[1:]):
        if norm_at(b * d) > 1:
            for _ in range(iters):
                mid = 0.5 * (a + b)
                a, b = (mid, b) if norm_at(mid * d) <= 1 else (a, mid)
            return a
    raise AssertionError("no exit below s_max")


def _vertical(spec, *, g=(0.0, -G0), v=(0.1, -0.2, 0.4), mass=0.3, tmax=None):
    spec = replace(spec, gravity=tuple(g), object_velocity=tuple(v), object_mass=mass)
    if tmax is not None:
        spec = replace(spec, robots=tuple(replace(r, torque_limit=tuple(tmax[:len(r.length)]))
                                          for r in spec.robots))
    return spec


@pytest.mark.parametrize("make", [S.case_I_spec, S.case_II_spec])
@pytest.mark.parametrize("policy, balance", [("optimal_force", "force"),
                                             ("optimal_wrench", "wrench")])
def test_biased_exact_l2_matches_conic_reference(make, policy, balance):
    """optimal_force / optimal_wrench under l2 with gravity and spin: hold torque and first
    exit against the cvxpy + Clarabel programs of tests/bias_reference.py."""
    spec = _vertical(make(0.5, 0.5, policy=policy), tmax=(20.0, 15.0, 10.0))
    case, ref = Case(spec), R.BiasReference(spec, balance=balance, norm="l2")
    assert case.hold_torque == pytest.approx(ref.hold_torque(), rel=1e-6)
    dirs = np.vstack([S.unit_dirs(np.random.default_rng(5), 6), S.planar([0, 90, 180, 270]),
                      [[0, 0, 1.0], [0, 0, -1.0]]])
    got = case.radius(dirs)
    want = [ref.radius(d) for d in dirs]
    np.testing.assert_allclose(got, want, rtol=1e-6)
    assert case.radius(2.0 * dirs[:1])[0] == pytest.approx(ref.radius(2.0 * dirs[0]), rel=1e-6)


#: a bias component: 0 or at least 0.05 in size (the reference's absolute tolerances, 1e-11,
#: cannot tell a weight of 1e-56 N from none; whether it can be held does not depend on its size)
component = lambda lim: st.one_of(st.just(0.0), st.floats(0.05, lim), st.floats(-lim, -0.05))


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2 ** 32 - 1), g=st.tuples(component(3.0), component(3.0)),
       v=st.tuples(component(0.6), component(0.6), component(0.6)),
       policy=st.sampled_from(["optimal_force", "optimal_wrench"]))
# the reference's hold program failed at 1e-11 (systems.solve_clarabel's retry)
@example(seed=68399, g=(0.0, 0.0), v=(-0.6, 0.0, 0.0), policy="optimal_force")
def test_biased_exact_l2_random_systems_match_reference(seed, g, v, policy):
    """Random systems, gravity vectors and twists: Case's hold torque and first exits are the
    conic programs' (cases that cannot hold: both say so and every radius is 0)."""
    rng = np.random.default_rng(seed)
    spec = replace(S.random_spec(rng, policy=policy), gravity=tuple(g), object_velocity=tuple(v))
    spec = replace(spec, object_mass=0.2)
    balance = "force" if policy == "optimal_force" else "wrench"
    case, ref = Case(spec), R.BiasReference(spec, balance=balance, norm="l2")
    hold = ref.hold_torque()
    if not np.isfinite(hold):
        assert case.hold_torque == np.inf
        return
    assume(abs(hold - 1.0) > 1e-4)
    assert case.hold_torque == pytest.approx(hold, rel=1e-5, abs=1e-9)
    dirs = S.unit_dirs(rng, 4)
    got = case.radius(dirs)
    want = np.array([ref.radius(d) for d in dirs])
    # atol: both sides admit forces within ~1e-10 of a cone, which moves a radius that is
    # nearly 0 (a hold on the edge of feasibility) by ~1e-9
    np.testing.assert_allclose(got, want, rtol=2e-5, atol=1e-7)
    assert case.cannot_hold == (hold > 1)


@pytest.mark.parametrize("policy", ["class_B", "class_C"])
@pytest.mark.parametrize("g", [(0.0, -G0), (3.0, -8.0), (0.0, 0.0)])
def test_biased_paper_policies_first_exit_by_brute_force(policy, g):
    """class_B / class_C with gravity and spin: the hold torque is the written-out rules'
    norm at 0, and the first exit is where the rules' norm along s d first exceeds 1 (dense
    sampling and bisection)."""
    spec = _vertical(S.case_I_spec(0.5, 0.5, policy=policy), g=g, tmax=(20.0, 15.0))
    maps = _affine(spec)
    case = Case(spec)
    norm_at = lambda u: _paper_norm(spec, maps, u)
    assert case.hold_torque == pytest.approx(norm_at(np.zeros(3)), rel=1e-9)
    dirs = np.vstack([S.planar([10.0, 75.0, 160.0, 250.0, 300.0], alpha=0.4),
                      S.planar([45.0, 200.0])])
    if g[0]:        # along g the object force passes through 0 at s = |g| (every class meets);
        # (not for a vertical g: there n_i . Q = 0 exactly, a tie the rules leave to rounding)
        dirs = np.vstack([dirs, np.append(g, 0.0) / np.hypot(*g)])
    got = case.radius(dirs)
    for d, r in zip(dirs, got):
        assert r == pytest.approx(_brute_exit(norm_at, d, 2.0 * r + 1.0), rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("policy", ["class_B", "class_C"])
@pytest.mark.parametrize("norm", ["l2_per_robot", "linf"])
def test_biased_paper_policies_other_norms_by_brute_force(policy, norm):
    """The same written-out rules under l2_per_robot and linf (case I: 2-link arms, no null
    space): hold torque and first exits."""
    spec = replace(_vertical(S.case_I_spec(0.5, 0.5, policy=policy), g=(1.0, -G0),
                             tmax=(20.0, 15.0)), torque_norm=norm)
    maps = _affine(spec)
    case = Case(spec)
    norm_at = lambda u: _paper_norm(spec, maps, u)
    assert case.hold_torque == pytest.approx(norm_at(np.zeros(3)), rel=1e-9)
    dirs = S.planar([20.0, 110.0, 200.0, 290.0], alpha=-0.3)
    for d, r in zip(dirs, case.radius(dirs)):
        assert r == pytest.approx(_brute_exit(norm_at, d, 2.0 * r + 1.0), rel=1e-7, abs=1e-9)


@pytest.mark.parametrize("g", [(0.0, -G0), (2.0, -6.0)])
def test_biased_min_squeeze_first_exit_by_brute_force(g):
    """min_squeeze (wrench balance) with gravity and spin on case II (a null space): first
    exit of the two-program rule (least squeeze, then least torque) by sampling and
    bisection, hold torque at 0."""
    spec = _vertical(S.case_II_spec(0.5, 0.5, policy="min_squeeze"), g=g, tmax=(20.0, 15.0, 10.0))
    maps = _affine(spec)
    case = Case(spec)
    norm_at = lambda u: _squeeze_norm(spec, maps, u)
    assert case.hold_torque == pytest.approx(norm_at(np.zeros(3)), rel=1e-6)
    for d, r in zip(S.planar([30.0, 210.0], alpha=0.3), case.radius(S.planar([30.0, 210.0], alpha=0.3))):
        assert r == pytest.approx(_brute_exit(norm_at, d, 2.0 * r + 1.0, n=60, iters=30),
                                  rel=1e-5)


@pytest.mark.parametrize("mus", [(0.5, 0.5), (0.3, 0.7)])
def test_static_hand_case_through_case(mus):
    """Object of weight m0 g0 held by the two opposed horizontal contacts of case I: class C
    puts both forces on the upper cone edges with the least squeeze, normal force
    N = m0 g0 / (mu_1 + mu_2) each, f_1 = (N, mu_1 N), f_2 = (-N, mu_2 N); its hold torque is
    ||(G_i + J_i^T f_i) / taumax_i|| by hand; optimal_force's is the brute-force minimum. The
    hold is feasible or not as the limits allow: cannot_hold with weak arms."""
    base = _vertical(S.case_I_spec(*mus, policy="class_C"), v=(0, 0, 0), tmax=(20.0, 15.0))
    m0, N = base.object_mass, base.object_mass * G0 / sum(mus)
    F = [np.array([N, mus[0] * N]), np.array([-N, mus[1] * N])]
    want = np.linalg.norm(np.concatenate([
        (R.gravity_torque(r, (0.0, -G0)) + S.jacobian(r.length, np.deg2rad(r.q_deg)).T @ f)
        / np.asarray(r.torque_limit) for r, f in zip(base.robots, F)]))
    case = Case(base)
    assert case.hold_torque == pytest.approx(want, rel=1e-10)
    assert not case.cannot_hold and case.radius([[1.0, 0, 0]])[0] > 0
    opt = Case(replace(base, policy="optimal_force"))
    assert opt.hold_torque == pytest.approx(_hand_hold(replace(base, policy="optimal_force")), rel=1e-6)
    assert opt.hold_torque <= case.hold_torque * (1 + 1e-12)
    scale = 0.9 * want                                   # limits too weak: hold torque > 1
    weak = replace(base, robots=tuple(replace(r, torque_limit=tuple(np.multiply(r.torque_limit, scale)))
                                      for r in base.robots))
    wk = Case(weak)
    assert wk.hold_torque == pytest.approx(want / scale, rel=1e-10) and wk.cannot_hold
    assert m0 > 0


def test_cannot_hold_gives_zero_set_and_no_nan():
    """A heavy object on weak arms: hold torque > 1, every radius 0, area and volume 0, and
    the boundary rows carry no NaN."""
    spec = _vertical(S.case_I_spec(policy="class_B"), mass=30.0, tmax=(1.0, 1.0))
    case = Case(spec)
    assert case.hold_torque > 1 and case.cannot_hold
    dirs = S.unit_dirs(np.random.default_rng(0), 50)
    np.testing.assert_array_equal(case.radius(dirs), 0.0)
    s = case.summary()
    assert s["area"] == 0 and s["volume"] == 0 and s["alpha_max"] == 0 and s["r_max"] == 0
    assert not any(np.isnan(v) for v in s.values() if v is not None)
    b = case.boundary(dirs)
    for arr in (b.radius, b.point, b.forces, b.torques, b.internal):
        assert np.all(np.isfinite(arr))


@pytest.mark.parametrize("policy", ["class_B", "class_C", "optimal_force", "optimal_wrench",
                                    "min_squeeze"])
def test_zero_bias_keys_give_exactly_todays_case(policy):
    """gravity [0, 0] and velocity [0, 0, 0] written in the config: the very numbers of a spec
    without the keys (hold torque 0)."""
    from pipeline import case_from_dict
    d = S.case_I_dict(policy=policy)
    plain = case_from_dict(d)
    zero = case_from_dict({**d, "gravity": [0.0, 0.0],
                           "object": {"mass": 1.0, "inertia": 1 / 6, "velocity": [0.0, 0.0, 0.0]}})
    plain2 = case_from_dict({**d, "object": {"mass": 1.0, "inertia": 1 / 6}})
    dirs = S.unit_dirs(np.random.default_rng(2), 200)
    np.testing.assert_array_equal(zero.radius(dirs), plain2.radius(dirs))
    assert zero.summary(volume=False) == plain2.summary(volume=False)
    assert zero.hold_torque == 0.0 and plain.hold_torque == 0.0
    assert [p.area for p in zero.pieces()] == [p.area for p in plain2.pieces()]


def test_sweep_writes_hold_torque_cannot_hold_and_singular_rows(tmp_path):
    """A real sweep over gravity (whole vector), object mass and a singular posture with the
    object moving: hold_torque in every computed row (0 without bias), cannot_hold rows with
    zero numbers and no NaN, the singular posture a singular row; biased boundary rows are
    finite."""
    from pipeline.config import load_sweep
    from pipeline.storage import read_table
    from pipeline.sweep.runner import run_sweep

    text = f"""
name: bias-sweep
samples: {{planar: 24, spatial: 10, sections: 0}}
parallel: {{workers: 1, backend: loky, batch_size: 4}}
sweep:
  gravity: [[0.0, 0.0], [0.0, -9.81]]
  object.mass: [0.3, 30.0]
  robots.0.q_deg.1: [-90, 0]
defaults:
  gravity: [0.0, 0.0]
  object: {{mass: 0.3, inertia: 0.05, velocity: [0.0, 0.0, 0.5]}}
  policy: class_B
systems:
  case-I:
{S.case_I_yaml(mu=0.5, indent=4)}"""
    text = text.replace("mass: [1, 1]", "mass: [1, 1], torque_limit: [20, 15]")
    cfg_path = tmp_path / "bias.yaml"
    cfg_path.write_text(text)
    cfg = load_sweep(cfg_path)
    run_sweep(cfg, out_dir=tmp_path / "d", workers=1, progress=False)
    cases = read_table(tmp_path / "d", "cases")
    assert len(cases) == 8
    sing = cases[cases["robots.0.q_deg.1"] == 0.0]
    assert (sing["status"] == "singular").all()
    done = cases[cases["robots.0.q_deg.1"] != 0.0]
    assert done["hold_torque"].notna().all()
    weighs = done["gravity"].map(lambda g: g[1] != 0)
    heavy = done[(done["object.mass"] == 30.0) & weighs]
    assert len(heavy) == 1
    assert (heavy["status"] == "cannot_hold").all() and (heavy["hold_torque"] > 1).all()
    nums = ["area", "volume", "alpha_max", "alpha_min", "r_min", "r_max"]
    assert (heavy[nums] == 0).all().all()
    rest = done.drop(heavy.index)          # spinning only, or a light object: held
    assert (rest["status"] == "ok").all() and (rest["hold_torque"] < 1).all()
    assert (rest["hold_torque"] > 0).all()
    assert not done[nums + ["hold_torque", "area_error", "volume_error"]].isna().any().any()
    bnd = read_table(tmp_path / "d", "boundary")
    assert np.isfinite(bnd[["radius", "ax", "ay", "alpha", "internal"]].to_numpy()).all()
    # the report has its gravity-and-motion section, with its figures
    from pipeline.report import build_report
    out = build_report(tmp_path / "d", tmp_path / "rep")
    text = (out / "index.md").read_text()
    assert "## Gravity and motion" in text and "cannot hold their object" in text
    assert (out / "figures" / "bias-boundaries-case-i.png").stat().st_size > 0
    assert (out / "figures" / "bias-hold-case-i.png").stat().st_size > 0


@pytest.mark.parametrize("policy", ["class_B", "class_C"])
def test_biased_paper_policies_through_zero_object_force(policy):
    """Along d parallel to g the object force Q = m0 (s - |g|) d vanishes at s = |g|: the
    in-cone rule holds there alone, the outside rule on both sides; the set goes on through
    that point (no gap between the rules' tolerances), as the written-out rules say."""
    g = 9.81 * np.array([np.cos(np.deg2rad(-30.0)), np.sin(np.deg2rad(-30.0))])
    spec = _vertical(S.case_I_spec(0.5, 0.5, policy=policy), g=g, v=(0, 0, 0), mass=0.5,
                     tmax=(40.0, 25.0))
    maps = _affine(spec)
    d = np.append(g / 9.81, 0.0)
    r = Case(spec).radius(d[None])[0]
    assert r > 9.81 * 1.01
    assert r == pytest.approx(_brute_exit(lambda u: _paper_norm(spec, maps, u), d, 3 * r + 5),
                              rel=1e-7)


def _nearly_frictionless_biased(seed: int, policy: str):
    """A random system with mu < 0.05 at every contact and a random gravity and twist,
    drawn from default_rng(seed + 10**6) (the search that found the cases below)."""
    rng = np.random.default_rng(seed + 10 ** 6)
    m = int(rng.integers(2, 5))
    spec = S.random_spec(np.random.default_rng(seed), m=m, n_links=(2, 4), mu=(0.0, 0.05),
                         policy=policy, torque_norm="l2")
    ga, gs = rng.uniform(0, 2 * np.pi), round(rng.uniform(0.05, 9.81), 2)
    tw = tuple(np.round(rng.uniform(-1, 1, 3), 2))
    factor = rng.uniform(3, 30)
    spec = replace(spec, robots=tuple(replace(r, torque_limit=tuple(factor * t for t in r.torque_limit))
                                      for r in spec.robots))
    return replace(spec, gravity=(gs * np.cos(ga), gs * np.sin(ga)), object_velocity=tw)


@pytest.mark.parametrize("seed, policy, balance", [(49, "optimal_force", "force"),
                                                   (7, "optimal_wrench", "wrench"),
                                                   (34, "optimal_wrench", "wrench")])
def test_biased_l2_nearly_frictionless_against_reference(seed, policy, balance):
    """Maps whose offsets are ~1e3 N (nearly parallel cone rows): the admissibility rows'
    constants are relaxed by their rounding (first_exit.OFFSET_TOL), not by 1e-10 of that
    size, which let a contact carry ~1e-7 N outside its cone and put first exits up to
    5e-5 too far. Hold torque and first exits against the conic reference."""
    spec = _nearly_frictionless_biased(seed, policy)
    case, ref = Case(spec), R.BiasReference(spec, balance=balance, norm="l2")
    assert case.hold_torque == pytest.approx(ref.hold_torque(), rel=1e-6) and case.hold_torque < 1
    rng = np.random.default_rng(seed % 97)
    U = np.vstack([S.unit_dirs(rng, 6), [[0, 0, 1.0], [0, 0, -1.0], [0, 1.0, 0], [0, -1.0, 0]]])
    np.testing.assert_allclose(case.radius(U), [ref.radius(u) for u in U], rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("norm", ["l2", "linf"])
@pytest.mark.parametrize("policy", ["class_B", "class_C", "optimal_force"])
def test_first_exits_scale_with_limits_gravity_and_velocity(policy, norm):
    """Torque limits x c, gravity x c and velocities x sqrt(c) scale every torque, force
    and acceleration by c (the torques are linear in the accelerations, in g and in the
    velocities squared), so every first exit is c times as far. The admissibility rows'
    relaxation tol |u|, not relative to the u-part of rows whose constant dominates, made
    class_B's exits drift by 2.6e-5 at c = 1e4 and 2.6e-7 at c = 1e2 (found by a search)."""
    rng = np.random.default_rng(779)
    g, v = tuple(rng.normal(size=2) * 3.0), tuple(rng.normal(size=3) * 0.5)
    base = S.random_spec(np.random.default_rng(2), m=2, n_links=(2, 4), policy=policy,
                         torque_norm=norm)
    base = replace(base, robots=tuple(replace(r, torque_limit=tuple(8 * t for t in r.torque_limit))
                                      for r in base.robots), gravity=g, object_velocity=v)
    U = S.unit_dirs(np.random.default_rng(1), 200)
    r1 = Case(base).radius(U)
    assert np.isfinite(r1).all() and (r1 > 0).all()
    for c in (1e-2, 1e2, 1e4):
        spec = replace(base, robots=tuple(replace(r, torque_limit=tuple(c * t for t in r.torque_limit))
                                          for r in base.robots),
                       gravity=tuple(c * x for x in g),
                       object_velocity=tuple(np.sqrt(c) * x for x in v))
        np.testing.assert_allclose(Case(spec).radius(U), c * r1, rtol=1e-9)
