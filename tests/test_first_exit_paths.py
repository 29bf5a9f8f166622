"""The first exit of the linear-map policies with bias terms (first_exit.py and its
shortcuts) against an independent brute-force exit, on many rays.

Reference: the policy's set is evaluated point by point at u = s d, with the force maps of
policies.py (F = phi u + f0, guards guard @ u + guard0 >= 0) and the rules written out here:
the stage by Q = m0 (u_xy - g) (in some cone: ``in_cone``, else ``outside``; ``all``),
admissible maps (cone rows K F >= 0, guards), rule ``best`` the least torque norm, rule
``least_squeeze`` the least total normal force n . F (ties within 1e-9) and then the least
norm; the torque norm is the stacked l2 norm of the weighted torques from the closed forms of
tests/bias_reference.py (w_i = T_i u + w0_i + S_i f_i, its null-space part removed). Along each
ray s is sampled on [0, 2 r + 1] (r the code's exit), the first sample outside the set
brackets the exit and bisection refines it; r = 0 exactly where u = 0 is outside.
"""
from __future__ import annotations

from dataclasses import replace

import bias_reference as R
import numpy as np
import pytest
import systems as S

from pipeline.mechanics import first_exit
from pipeline.mechanics.case import Case
from pipeline.mechanics.policies import policy_stages
from pipeline.mechanics.system import System

POLICIES = ("class_B", "class_C", "optimal_force", "optimal_wrench", "min_squeeze")
#: samples per ray on [0, 2 r + 1] and bisection steps in the bracket
GRID, STEPS = 240, 40
TOL = 1e-10


def _minimax_1d(a, h):
    """min over z of max_j |a_j + h_j z| (n,) for a (n, k), h (k,): the minimum of a convex
    piecewise-linear function lies where two of the lines +-(a_j + h_j z) cross, so it is
    the least of its values at all those crossings (a one-dimensional null space)."""
    slope = np.concatenate([h, -h])
    icpt = np.concatenate([a, -a], axis=1)
    cands = []
    for p in range(len(slope)):
        for q in range(p + 1, len(slope)):
            if slope[p] != slope[q]:
                cands.append((icpt[:, q] - icpt[:, p]) / (slope[p] - slope[q]))
    z = np.stack(cands, axis=1)                                  # (n, crossings)
    return np.min(np.max(np.abs(a[:, :, None] + h[None, :, None] * z[:, None, :]), axis=1),
                  axis=1)


def _torque_norm(spec, P, F):
    """Torque norm (n,) of the weighted torques at points P (n, 3) with forces F (n, 2m),
    each robot's null-space motion chosen to minimise it: stacked l2 (projection onto
    range(H)^perp), or linf (:func:`_minimax_1d`; arms of at most one redundant joint)."""
    if spec.torque_norm == "linf":
        worst = np.zeros(len(P))
        for i, r in enumerate(spec.robots):
            T, w0, S_, H = R.robot_affine(r, gravity=spec.gravity, velocity=spec.object_velocity)
            a = P @ T.T + w0 + F[:, 2 * i:2 * i + 2] @ S_.T
            assert H.shape[1] <= 1
            worst = np.maximum(worst, _minimax_1d(a, H[:, 0]) if H.shape[1]
                               else np.abs(a).max(axis=1))
        return worst
    total = np.zeros(len(P))
    for i, r in enumerate(spec.robots):
        T, w0, S_, H = R.robot_affine(r, gravity=spec.gravity, velocity=spec.object_velocity)
        a = P @ T.T + w0 + F[:, 2 * i:2 * i + 2] @ S_.T
        if H.shape[1]:
            Qh = np.linalg.qr(H)[0]
            a = a - (a @ Qh) @ Qh.T
        total += np.sum(a * a, axis=1)
    return np.sqrt(total)


def _policy_norm(spec, stages, P):
    """The policy's torque norm (n,) at the points P (n, 3) (inf where no map applies)."""
    K = [S.cone_matrix(r) for r in spec.robots]
    normals = np.concatenate([S.normal_vec(r) for r in spec.robots])
    Q = spec.object_mass * (P[:, :2] - np.asarray(spec.gravity, float))
    qn = np.linalg.norm(Q, axis=1)
    incone = np.zeros(len(P), bool)
    for Ki in K:
        incone |= np.all(Q @ Ki.T >= -TOL * qn[:, None], axis=1)
    scope = {"all": np.ones(len(P), bool), "zero": qn == 0.0,
             "in_cone": (qn > 0) & incone, "outside": (qn > 0) & ~incone}
    out = np.full(len(P), np.inf)
    for st in stages:
        where = scope[st.scope]
        if not st.maps or not where.any():
            continue
        norms, squeeze = [], []
        for mp in st.maps:
            F = P @ mp.phi.T + (mp.offset if mp.offset is not None else 0.0)
            size = 1.0 + np.linalg.norm(F, axis=1) + np.linalg.norm(P, axis=1)
            ok = np.ones(len(P), bool)
            for i, Ki in enumerate(K):
                ok &= np.all(F[:, 2 * i:2 * i + 2] @ Ki.T >= -TOL * size[:, None], axis=1)
            if len(mp.guard):
                g0 = mp.guard0 if mp.guard0 is not None else 0.0
                ok &= np.all(P @ mp.guard.T + g0 >= -TOL * size[:, None], axis=1)
            norms.append(np.where(ok, _torque_norm(spec, P, F), np.inf))
            squeeze.append(np.where(ok, F @ normals, np.inf))
        norms, squeeze = np.array(norms), np.array(squeeze)
        if st.rule == "least_squeeze":
            smin = squeeze.min(axis=0)
            scale = np.abs(np.where(np.isfinite(smin), smin, 0.0)) + spec.object_mass * (
                np.linalg.norm(P, axis=1) + np.linalg.norm(spec.gravity))
            with np.errstate(invalid="ignore"):
                norms = np.where(squeeze <= smin + 1e-9 * scale, norms, np.inf)
        out = np.where(where, norms.min(axis=0), out)
    return out


def _brute_exit(spec, stages, U, r):
    """The first exit (n,) along the rays U (n, 3) by sampling s on [0, 2 r + 1] and
    bisecting the bracket of the first sample outside; NaN where no sample is outside.
    The samples include r (1 -+ 1e-9): the set may leave just after r and come back before
    the next grid sample (a gap between two maps' parts), which the grid alone would miss;
    an r short of the exit leaves both inside and changes nothing."""
    inside = lambda s, D: _policy_norm(spec, stages, s[:, None] * D) <= 1.0
    n = len(U)
    t = np.linspace(0.0, 1.0, GRID + 1)
    s = np.sort(np.column_stack([(2.0 * r + 1.0)[:, None] * t[None],
                                 r * (1.0 - 1e-9), r * (1.0 + 1e-9) + 1e-12]), axis=1)
    ins = inside(s.ravel(), np.repeat(U, s.shape[1], axis=0)).reshape(s.shape)
    out = ~ins
    k = np.argmax(out, axis=1)
    exit_ = np.full(n, np.nan)
    exit_[out[:, 0]] = 0.0
    brk = out.any(axis=1) & ~out[:, 0]
    a, b = s[brk, k[brk] - 1], s[brk, k[brk]]
    for _ in range(STEPS):
        mid = 0.5 * (a + b)
        good = inside(mid, U[brk])
        a, b = np.where(good, mid, a), np.where(good, b, mid)
    exit_[brk] = a
    return exit_


CASES = {"I": (S.case_I_spec, (20.0, 15.0)), "II": (S.case_II_spec, (50.0, 40.0, 25.0))}


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("g, v", [((0.0, -9.81), (0.0, 0.0, 0.0)),
                                  ((4.0, -8.0), (0.1, -0.2, 0.5)),
                                  ((-7.0, -5.0), (0.0, 0.0, 1.5))])
def test_first_exit_against_brute_force(policy, case, g, v):
    """160 random rays (and the axes, along which some maps' intervals meet, and a ring):
    the first exit (every shortcut of first_exit.py included) is the sampled and bisected
    exit of the policy evaluated point by point."""
    make, tmax = CASES[case]
    spec = make(0.5, 0.5, policy=policy)
    spec = replace(spec, gravity=g, object_velocity=v, object_mass=0.3,
                   robots=tuple(replace(r, torque_limit=tmax[:len(r.length)]) for r in spec.robots))
    c = Case(spec)
    assert c.hold_torque < 1.0
    rng = np.random.default_rng(12)
    U = np.vstack([S.unit_dirs(rng, 160), np.eye(3), -np.eye(3),
                   S.planar(np.arange(0.0, 360.0, 15.0), alpha=0.3)])
    r = c.radius(U)
    want = _brute_exit(spec, policy_stages(System(spec)), U, r)
    assert np.all(np.isfinite(want)), "the set continues beyond 2 r + 1 on some ray"
    np.testing.assert_allclose(r, want, rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("policy", ("class_B", "class_C", "min_squeeze"))
def test_first_exit_linf_redundant_arms_against_brute_force(policy):
    """linf with redundant (3-link) arms and gravity: the rows of System.linf_rows (the dual
    form of the best null-space motion) give the exit that the point-by-point policy with a
    direct one-dimensional minimax over the null-space motion gives."""
    spec = S.case_II_spec(0.5, 0.5, policy=policy)
    spec = replace(spec, gravity=(3.0, -9.81), object_velocity=(0.1, 0.0, 0.8), object_mass=0.3,
                   torque_norm="linf",
                   robots=tuple(replace(r, torque_limit=(50.0, 40.0, 25.0)) for r in spec.robots))
    c = Case(spec)
    assert c.hold_torque < 1.0
    U = np.vstack([S.unit_dirs(np.random.default_rng(5), 200), np.eye(3), -np.eye(3)])
    r = c.radius(U)
    want = _brute_exit(spec, policy_stages(System(spec)), U, r)
    assert np.all(np.isfinite(want))
    np.testing.assert_allclose(r, want, rtol=1e-7, atol=1e-9)
    # the hold torque is the policy's norm at u = 0
    np.testing.assert_allclose(c.hold_torque, _policy_norm(spec, policy_stages(System(spec)),
                                                           np.zeros((1, 3)))[0], rtol=1e-9)


@pytest.mark.parametrize("policy", POLICIES)
@pytest.mark.parametrize("case", sorted(CASES))
def test_exit_without_index_is_the_indexed_exit(policy, case):
    """The shortcuts taken when no index is wanted (Case.radius: the maps starting at 0
    merged, empty atoms dropped, block by block) give the exit of the scan that also finds
    the index, bit for bit: on rays over several blocks, the axes and the zero direction."""
    make, tmax = CASES[case]
    spec = make(0.5, 0.5, policy=policy)
    spec = replace(spec, gravity=(4.0, -8.0), object_velocity=(0.1, -0.2, 0.5), object_mass=0.3,
                   robots=tuple(replace(r, torque_limit=tmax[:len(r.length)]) for r in spec.robots))
    c = Case(spec)
    rng = np.random.default_rng(5)
    U = np.vstack([S.unit_dirs(rng, 3 * first_exit.RAY_BLOCK), np.eye(3), -np.eye(3),
                   np.zeros((1, 3)), 3.0 * S.unit_dirs(rng, 50)])
    rays = first_exit.compile_ray_stages(c.system, policy_stages(c.system))
    plain = first_exit.first_exit(c.system, rays, U, with_index=False)[0]
    indexed = first_exit.first_exit(c.system, rays, U, with_index=True)[0]
    assert np.array_equal(plain, indexed)
    assert np.array_equal(c.radius(U), plain)
