"""The paper's force-distribution policies (docs/method.md section 5) against hand-worked examples
on case I / case III and an independent re-derivation on random two-robot systems."""
from __future__ import annotations

import numpy as np
import pytest
import systems as S
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.mechanics.case import Case

HSET = settings(max_examples=25, deadline=None)


# ----------------------------------------------------------------- hand torques, case I

def hand_torques_case_I(spec, u, F):
    """Case I by hand: unit rods, taumax 1, so w_i = M_i J_i^-1 B_i u + J_i^T f_i with the
    textbook 2-link M and J (no null space)."""
    w = []
    for i, r in enumerate(spec.robots):
        q1, q2 = np.deg2rad(r.q_deg)
        M = S.mass_matrix_2link(1.0, 1.0, 1.0, 0.5, 0.5, 1 / 12, 1 / 12, q2)
        J = S.jacobian_2link(1.0, 1.0, q1, q2)
        B = np.array([[1.0, 0.0, -r.point[1]], [0.0, 1.0, r.point[0]]])
        w.append(M @ np.linalg.solve(J, B @ u) + J.T @ F[2 * i:2 * i + 2])
    return np.concatenate(w)


def check_boundary(bd, k, u, F_hand, w_hand):
    r = 1.0 / np.linalg.norm(w_hand)
    assert bd.radius[k] == pytest.approx(r, rel=1e-12)
    np.testing.assert_allclose(bd.forces[k], r * F_hand, atol=1e-12)
    np.testing.assert_allclose(bd.torques[k], r * w_hand, atol=1e-12)
    np.testing.assert_allclose(bd.point[k], r * u, atol=1e-14)
    assert np.linalg.norm(bd.torques[k]) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("policy", ["class_B", "class_C"])
@pytest.mark.parametrize("theta,alpha,robot", [(10.0, 0.0, 1), (-20.0, 0.7, 1), (170.0, -1.3, 2), (200.0, 0.0, 2)])
def test_class_A_by_hand_case_I(policy, theta, alpha, robot):
    spec = S.case_I_spec(0.5, 0.5, policy)
    u = S.planar(theta, alpha)[0]
    F = np.zeros(4)
    F[2 * robot - 2:2 * robot] = u[:2]              # m0 = 1: the robot applies the whole force
    bd = Case(spec).boundary(u[None])
    check_boundary(bd, 0, u, F, hand_torques_case_I(spec, u, F))
    assert bd.klass[0] == "A" and bd.pusher[0] == str(robot)
    assert bd.region[0] == f"C{robot}"


@pytest.mark.parametrize("mu1", [0.5, 0.3])
@pytest.mark.parametrize("theta,alpha", [(60.0, 0.0), (45.0, 0.9), (80.0, -0.4)])
def test_class_B_by_hand_case_I(mu1, theta, alpha):
    """Upper P1 region: robot 1 pushes, the squeeze is along +x (p2 - p1): f1 = (Qy/mu1, Qy)
    on the upper edge of C1, f2 = (Qx - Qy/mu1, 0) along -x, inside C2."""
    spec = S.case_I_spec(mu1, 0.7, "class_B")
    u = S.planar(theta, alpha)[0]
    Qx, Qy = u[:2]
    lam = Qy / mu1 - Qx
    assert lam > 0
    F = np.array([Qy / mu1, Qy, -lam, 0.0])
    bd = Case(spec).boundary(u[None])
    check_boundary(bd, 0, u, F, hand_torques_case_I(spec, u, F))
    assert (bd.klass[0], bd.pusher[0], bd.region[0]) == ("B", "1", "P1")
    # pusher force on its cone edge, other along the contact line
    f1 = bd.forces[0, :2]
    assert abs(f1[1]) == pytest.approx(mu1 * f1[0], rel=1e-12)


def test_class_B_mirror_case_I():
    """Lower P2 region: robot 2 pushes, f2 = (-|Qy|/mu2, Qy), f1 = (lam, 0)."""
    mu2 = 0.7
    spec = S.case_I_spec(0.5, mu2, "class_B")
    u = S.planar(250.0, 0.2)[0]
    Qx, Qy = u[:2]
    lam = -Qy / mu2 + Qx                         # = |Qy|/mu2 - |Qx|
    assert lam > 0
    F = np.array([lam, 0.0, Qx - lam, Qy])
    bd = Case(spec).boundary(u[None])
    check_boundary(bd, 0, u, F, hand_torques_case_I(spec, u, F))
    assert (bd.klass[0], bd.pusher[0], bd.region[0]) == ("B", "2", "P2")


def class_c_hand_case_I(mu1, mu2, Qx, Qy):
    """Upper half: f1 = k1 (1, mu1), f2 = k2 (-1, mu2) (edges 1+ and 2-); lower half mirrored."""
    sgn = 1.0 if Qy >= 0 else -1.0
    y = sgn * Qy
    k1 = (y + mu2 * Qx) / (mu1 + mu2)
    k2 = (y - mu1 * Qx) / (mu1 + mu2)
    return np.array([k1, sgn * mu1 * k1, -k2, sgn * mu2 * k2]), k1 + k2


@pytest.mark.parametrize("mu1,mu2,theta,alpha", [(0.5, 0.5, 60.0, 0.0), (0.5, 0.5, 120.0, 0.5),
                                                 (0.1, 0.9, 120.0, 0.0), (0.1, 0.9, 60.0, -0.3),
                                                 (0.1, 0.9, 300.0, 0.1), (0.1, 0.9, 225.0, 0.0)])
def test_class_C_by_hand_case_I(mu1, mu2, theta, alpha):
    spec = S.case_I_spec(mu1, mu2, "class_C")
    u = S.planar(theta, alpha)[0]
    F, _ = class_c_hand_case_I(mu1, mu2, *u[:2])
    assert np.all(F[[0]] >= 0) and F[2] <= 0
    bd = Case(spec).boundary(u[None])
    check_boundary(bd, 0, u, F, hand_torques_case_I(spec, u, F))
    assert bd.klass[0] == "C"


def test_class_C_least_normal_force_choice_by_hand():
    """(0.1, 0.9) at 120 deg: both edge pairs (1+, 2-) and (1-, 2-) are admissible; the first
    needs total normal force (2 Qy + 0.8 Qx)/1.0 = 1.3321, the second (2 Qy + Qx)/0.8 = 1.5401."""
    Qx, Qy = np.cos(np.deg2rad(120)), np.sin(np.deg2rad(120))
    assert (2 * Qy + 0.8 * Qx) == pytest.approx(1.33205, abs=1e-5)
    assert (2 * Qy + Qx) / 0.8 == pytest.approx(1.54006, abs=1e-5)
    bd = Case(S.case_I_spec(0.1, 0.9, "class_C")).boundary(S.planar(120.0))
    r = bd.radius[0]
    f1, f2 = bd.forces[0, :2] / r, bd.forces[0, 2:] / r
    assert f1[0] + (-f2[0]) == pytest.approx(2 * Qy + 0.8 * Qx, rel=1e-12)   # n1.f1 + n2.f2
    assert f1[1] == pytest.approx(0.1 * f1[0], rel=1e-12) and f2[1] == pytest.approx(0.9 * -f2[0], rel=1e-12)
    assert bd.pusher[0] == "1+2-"


# ------------------------------------------------------------- generic properties, random

def check_forces(spec, bd, k, *, balance="force"):
    u = bd.point[k]
    F = bd.forces[k]
    fs = F.reshape(-1, 2)
    np.testing.assert_allclose(fs.sum(0), spec.object_mass * u[:2], atol=1e-10)
    if balance == "wrench":
        mom = sum(r.point[0] * f[1] - r.point[1] * f[0] for r, f in zip(spec.robots, fs))
        assert mom == pytest.approx(spec.object_inertia * u[2], abs=1e-9)
    for r, f in zip(spec.robots, fs):
        assert S.in_cone_ref(r, f, tol=1e-8, scale=np.abs(fs).max())


@HSET
@given(S.spec_strategy(m=2), st.sampled_from(["best", "1", "2"]), st.sampled_from(["contact_line", "normal"]),
       st.sampled_from(["l2", "l2_per_robot", "linf"]))
def test_class_B_random_against_independent_rules(spec, pusher, squeeze, norm):
    spec = S.with_options(spec, policy="class_B", class_b_pusher=pusher, class_b_squeeze=squeeze,
                          torque_norm=norm)
    U = S.unit_dirs(np.random.default_rng(len(spec.robots[0].length)), 12)
    bd = Case(spec).boundary(U)
    for k, u in enumerate(U):
        assert bd.radius[k] == pytest.approx(S.paper_radius(spec, u), rel=1e-8, abs=1e-12)
        if bd.radius[k] == 0:
            assert bd.klass[k] == "none"
            continue
        check_forces(spec, bd, k)
        if bd.klass[k] == "B":
            i = int(bd.pusher[k]) - 1
            j = 1 - i
            fi, fj = bd.forces[k, 2 * i:2 * i + 2], bd.forces[k, 2 * j:2 * j + 2]
            assert S.on_edge_ref(spec.robots[i], fi, tol=1e-9)
            e = (-S.normal_vec(spec.robots[j]) if squeeze == "normal"
                 else np.subtract(spec.robots[j].point, spec.robots[i].point))
            e = e / np.linalg.norm(e)
            assert abs(fj[0] * e[1] - fj[1] * e[0]) <= 1e-9 * max(1, np.linalg.norm(fj)) and fj @ e <= 1e-12
            if pusher != "best":
                assert bd.pusher[k] == pusher


@HSET
@given(S.spec_strategy(m=2), st.sampled_from(["l2", "l2_per_robot", "linf"]))
def test_class_C_random_against_independent_rules(spec, norm):
    spec = S.with_options(spec, policy="class_C", torque_norm=norm)
    U = S.unit_dirs(np.random.default_rng(7), 12)
    bd = Case(spec).boundary(U)
    for k, u in enumerate(U):
        assert bd.radius[k] == pytest.approx(S.paper_radius(spec, u), rel=1e-8, abs=1e-12)
        if bd.radius[k] == 0:
            continue
        check_forces(spec, bd, k)
        if bd.klass[k] == "C":
            for r, f in zip(spec.robots, bd.forces[k].reshape(2, 2)):
                assert S.on_edge_ref(r, f, tol=1e-9)
            # least total normal force among the independently enumerated edge pairs
            cands = S.class_c_candidates(spec, bd.point[k])
            sq = sum(S.normal_vec(r) @ f for r, f in zip(spec.robots, bd.forces[k].reshape(2, 2)))
            assert sq == pytest.approx(min(c[2] for c in cands), rel=1e-9)


@HSET
@given(S.spec_strategy(m=2))
def test_class_B_best_is_max_of_single_pushers(spec):
    U = S.unit_dirs(np.random.default_rng(3), 40)
    r = {p: Case(S.with_options(spec, class_b_pusher=p)).radius(U) for p in ("best", "1", "2")}
    np.testing.assert_allclose(r["best"], np.maximum(r["1"], r["2"]), rtol=1e-12, atol=0)


def test_class_b_pusher_case_I_at_90_deg():
    """At 90 deg both robots may push (boundary of P1 and P2): pusher 1 gives f1 = (2, 1),
    f2 = (-2, 0); pusher 2 gives f2 = (-2, 1), f1 = (2, 0); best is the larger radius."""
    u = S.planar(90.0)[0]
    spec = S.case_I_spec(0.5, 0.5, "class_B")
    r1 = 1 / np.linalg.norm(hand_torques_case_I(spec, u, np.array([2.0, 1.0, -2.0, 0.0])))
    r2 = 1 / np.linalg.norm(hand_torques_case_I(spec, u, np.array([2.0, 0.0, -2.0, 1.0])))
    got = {p: Case(S.with_options(spec, class_b_pusher=p)).radius(u[None])[0] for p in ("1", "2", "best")}
    assert got["1"] == pytest.approx(r1, rel=1e-12)
    assert got["2"] == pytest.approx(r2, rel=1e-12)
    assert got["best"] == pytest.approx(max(r1, r2), rel=1e-12)
    # off the line only one robot can push
    spec1 = S.with_options(spec, class_b_pusher="1")
    assert Case(spec1).radius(S.planar(120.0))[0] == 0.0
    assert Case(S.with_options(spec, class_b_pusher="2")).radius(S.planar(60.0))[0] == 0.0


def test_class_b_squeeze_case_III():
    """Under the contact-line squeeze robot 2 can never be a class-B pusher in case III (-e = +x is
    outside robot 1's cone at 45 +- 26.6 deg); under the normal squeeze it can, and region P1P2
    then has two class-B boundaries."""
    th = np.linspace(0.5, 359.5, 360)
    U = S.planar(th)
    line2 = Case(S.case_III_spec(class_b_pusher="2")).boundary(U)
    assert not np.any(line2.klass == "B")
    in_cones = np.isin(line2.region, ["C1", "C2"])
    assert np.all(line2.radius[~in_cones] == 0) and np.all(line2.klass[~in_cones] == "none")
    assert np.all(line2.radius[in_cones] > 0)
    # robot 1 can push under the contact line (-e = -x lies in C2) where adding +x turns the
    # force down into C1 (above the cone: 71.6 .. 135 deg), not below it (315 .. 18.4 deg)
    line1 = Case(S.case_III_spec(class_b_pusher="1")).boundary(U)
    above = (th > 45 + 26.57) & (th < 135)
    below = (th > 315) | (th < 45 - 26.57)
    assert np.all(line1.radius[above] > 0) and set(line1.pusher[above]) == {"1"}
    assert np.all(line1.radius[below] == 0)
    norm2 = Case(S.case_III_spec(class_b_pusher="2", class_b_squeeze="normal")).boundary(U)
    norm1 = Case(S.case_III_spec(class_b_pusher="1", class_b_squeeze="normal")).boundary(U)
    best = Case(S.case_III_spec(class_b_squeeze="normal")).boundary(U)
    p1p2 = best.region == "P1P2"
    assert p1p2.sum() == 45
    assert np.all(norm2.radius[p1p2] > 0) and np.all(norm1.radius[p1p2] > 0)
    # two distinct boundaries (they cross at most at isolated angles)
    assert np.sum(np.abs(norm1.radius[p1p2] - norm2.radius[p1p2]) > 1e-6) >= 40
    np.testing.assert_allclose(best.radius, np.maximum(norm1.radius, norm2.radius), rtol=1e-12)
    assert set(best.pusher[p1p2]) <= {"1", "2"}
    # robot 2's pushes put f1 = -lam e = lam n1 along robot 1's normal
    k = np.flatnonzero(norm2.klass == "B")
    assert k.size
    n1 = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4)])
    f1 = norm2.forces[k, :2]
    np.testing.assert_allclose(f1 - (f1 @ n1)[:, None] * n1, 0, atol=1e-12)
    # region "none": nobody can push, radius 0 under every option
    none = best.region == "none"
    assert none.sum() == 45 and np.all(best.radius[none] == 0)
    # paper's class-B: independent rule on every direction
    for spec in (S.case_III_spec(), S.case_III_spec(class_b_squeeze="normal")):
        r = Case(spec).radius(U[::7])
        np.testing.assert_allclose(r, [S.paper_radius(spec, u) for u in U[::7]], rtol=1e-9, atol=1e-14)


@pytest.mark.parametrize("policy, pusher", [("class_B", "1"), ("class_B", "2"), ("class_B", "best"),
                                            ("class_C", "best")])
def test_l2_per_robot_is_intersection_of_per_robot_sets(policy, pusher):
    """With the same force map, the l2_per_robot radius is min_i 1/||w_i||. The forces are
    taken from the l2 case at each direction and the torques recomputed independently."""
    rng = np.random.default_rng(11)
    for spec in (S.case_I_spec(0.3, 0.7, policy, class_b_pusher=pusher),
                 S.case_III_spec(policy=policy, class_b_pusher=pusher, class_b_squeeze="normal"),
                 S.random_spec(rng, m=2, policy=policy, class_b_pusher=pusher)):
        U = S.unit_dirs(rng, 60)
        l2 = Case(spec).boundary(U)
        per = Case(S.with_options(spec, torque_norm="l2_per_robot")).radius(U)
        for k, u in enumerate(U):
            if l2.radius[k] == 0:
                assert per[k] == 0
                continue
            F = l2.forces[k] / l2.radius[k]
            if policy == "class_B" and pusher == "best" and l2.klass[k] == "B":
                # the best pusher may differ between the norms: take the best of the admissible ones
                want = max(1 / np.max(S.robot_torque_norms(spec, u, G, "l2"))
                           for _, G in S.class_b_candidates(spec, u))
            elif l2.klass[k] == "A":
                want = max(1 / np.max(S.robot_torque_norms(spec, u, G, "l2"))
                           for G in _class_a_forces(spec, u))
            else:
                want = 1 / np.max(S.robot_torque_norms(spec, u, F, "l2"))
            assert per[k] == pytest.approx(want, rel=1e-9)
            assert per[k] >= l2.radius[k] * (1 - 1e-12)    # the stacked ball is the smaller set


def _class_a_forces(spec, u):
    Q = S.object_force(spec, u)
    out = []
    for i, r in enumerate(spec.robots):
        if S.in_cone_ref(r, Q, tol=0):
            F = np.zeros(2 * spec.m)
            F[2 * i:2 * i + 2] = Q
            out.append(F)
    return out


@pytest.mark.parametrize("policy", ["class_B", "class_C"])
def test_linf_radius_is_brute_force_minimax(policy):
    """For the realised forces, 1/r = min_z max_j |w_j| solved here by linprog (3- and 4-link arms
    have a null space), and the set under linf contains the l2 set (||w||_inf <= ||w||_2)."""
    rng = np.random.default_rng(5)
    specs = [S.case_II_spec(0.1, 0.9, policy, torque_norm="linf"),
             S.case_III_spec(policy=policy, torque_norm="linf")]
    specs += [S.random_spec(rng, m=2, n_links=(3, 4), policy=policy, torque_norm="linf") for _ in range(3)]
    for spec in specs:
        U = S.unit_dirs(rng, 25)
        bd = Case(spec).boundary(U)
        r_l2 = Case(S.with_options(spec, torque_norm="l2")).radius(U)
        for k, u in enumerate(U):
            if bd.radius[k] == 0:
                assert r_l2[k] == 0
                continue
            F = bd.forces[k] / bd.radius[k]
            assert bd.radius[k] == pytest.approx(1 / S.total_norm(spec, u, F, "linf"), rel=1e-9)
            assert np.max(np.abs(bd.torques[k])) == pytest.approx(1.0, rel=1e-9)
            assert bd.radius[k] >= r_l2[k] * (1 - 1e-12)
            assert bd.radius[k] == pytest.approx(S.paper_radius(spec, u), rel=1e-8)


@pytest.mark.parametrize("norm", ["l2", "l2_per_robot", "linf"])
def test_piece_key_without_norms_is_the_selected_map(norm):
    """Case.piece_key of linear-map policies (selection.select_index: a least-squeeze stage
    computes norms only where maps tie in squeeze) is the map index of the full selection
    (select().index), on random directions and on directions exactly on every squeeze-tie
    plane of min_squeeze (where the norm decides), two and three robots, and class_C."""
    import dataclasses
    rng = np.random.default_rng(12)
    specs = [S.random_spec(rng, m=2, policy="min_squeeze", torque_norm=norm),
             dataclasses.replace(S.three_arm_spec(), torque_norm=norm),
             S.random_spec(rng, m=2, policy="class_C", torque_norm=norm)]
    ties_seen = 0
    for spec in specs:
        case = Case(spec)
        U = [S.unit_dirs(rng, 3000)]
        for cs in case._compiled:
            sq = cs.squeeze
            for a in range(len(sq)):
                for b in range(a + 1, len(sq)):
                    h = sq[a] - sq[b]
                    if np.linalg.norm(h) < 1e-12:
                        continue
                    # unit directions on the plane h . u = 0
                    e1 = np.cross(h, rng.normal(size=3))
                    e1 /= np.linalg.norm(e1)
                    e2 = np.cross(h / np.linalg.norm(h), e1)
                    ang = rng.uniform(0, 2 * np.pi, 8)
                    U.append(np.outer(np.cos(ang), e1) + np.outer(np.sin(ang), e2))
        U = np.vstack(U)
        want = case._select(U, details=False).index
        np.testing.assert_array_equal(case.piece_key(U), want)
        ties_seen += len(U) - 3000
    assert ties_seen > 100
