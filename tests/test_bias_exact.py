"""Exact solvers (exact/) with bias terms: hold torque and first-exit radii of ``optimal_force``
and ``optimal_wrench`` under ``linf`` and ``l2_per_robot`` against the independent conic
reference of tests/bias_reference.py (cvxpy + Clarabel from hand-written closed forms), on the
paper's cases I and II in a vertical plane with object spin, a three-robot system and random
systems of 2-4 robots; zero bias gives today's radii exactly; a weak system cannot hold.

The solvers are built from ``System(spec)`` with ``exact.make_solver``; the last tests go
through ``Case`` (radius, boundary, hold torque, area and volume of a biased exact set)."""
from __future__ import annotations

from dataclasses import replace

import bias_reference as R
import numpy as np
import pytest
import systems as S
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.mechanics import exact
from pipeline.mechanics.case import Case
from pipeline.mechanics.exact.linf import LinfSolver
from pipeline.mechanics.system import System

G0 = 9.81
RTOL = 1e-6
NORMS = ["linf", "l2_per_robot"]
POLICIES = [("optimal_force", "force"), ("optimal_wrench", "wrench")]


def strong(spec, factor):
    """The spec with every torque limit times ``factor``."""
    return replace(spec, robots=tuple(replace(r, torque_limit=tuple(factor * t for t in r.torque_limit))
                                      for r in spec.robots))


def vertical(spec, *, gravity=(0.0, -G0), velocity=(0.0, 0.0, 0.5)):
    return replace(spec, gravity=tuple(gravity), object_velocity=tuple(velocity))


def three_robot_spec(**opts):
    """Case I plus a third 2-link arm at q = (0, 90) deg pushing up at (0, -0.5)."""
    return S.case_spec([S.robot((90, -90), (-0.5, 0.0), 0.0, 0.5),
                        S.robot((90, 90), (0.5, 0.0), 180.0, 0.5),
                        S.robot((0, 90), (0.0, -0.5), 90.0, 0.5)], name="three-robot", **opts)


def directions(rng, n):
    """Random unit directions plus +-alpha and the pure vertical ones."""
    U = np.vstack([S.unit_dirs(rng, n), [[0, 0, 1.0], [0, 0, -1.0], [0, 1.0, 0], [0, -1.0, 0]]])
    return U / np.linalg.norm(U, axis=1, keepdims=True)


def check_against_reference(spec, balance, U, *, rtol=RTOL):
    """hold_torque and first-exit radii of the project's solver equal the reference's."""
    solver = exact.make_solver(System(spec))
    ref = R.BiasReference(spec, balance=balance, norm=spec.torque_norm)
    hold = ref.hold_torque()
    assert solver.hold_torque == pytest.approx(hold, rel=rtol, abs=1e-9)
    r, _ = solver.first_exit(U)
    want = np.array([ref.radius(u) for u in U])
    np.testing.assert_allclose(r, want, rtol=rtol, atol=1e-9)
    return solver, hold, r


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy, balance", POLICIES)
@pytest.mark.parametrize("make, factor", [(S.case_I_spec, 20.0), (S.case_II_spec, 12.0)])
def test_paper_cases_in_a_vertical_plane_against_reference(make, factor, policy, balance, norm):
    spec = vertical(strong(make(0.5, 0.5, policy=policy, torque_norm=norm), factor))
    U = directions(np.random.default_rng(1), 10)
    solver, hold, r = check_against_reference(spec, balance, U)
    assert 0.2 < hold < 1 and np.all(r > 0)
    # the set shifts towards free fall (a = g needs no contact force): further down than up
    up, down = solver.first_exit(np.array([[0, 1.0, 0], [0, -1.0, 0]]))[0]
    assert down > up


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy, balance", POLICIES)
def test_three_robots_with_gravity_and_spin_against_reference(policy, balance, norm):
    spec = vertical(strong(three_robot_spec(policy=policy, torque_norm=norm), 30.0),
                    gravity=(1.5, -G0), velocity=(0.2, -0.1, 0.8))
    U = directions(np.random.default_rng(2), 10)
    _, hold, r = check_against_reference(spec, balance, U)
    assert 0 < hold < 1 and np.all(r > 0)


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy, balance", POLICIES)
def test_random_systems_random_gravity_and_twist_against_reference(policy, balance, norm):
    @settings(max_examples=6, deadline=None)
    @given(seed=st.integers(0, 2 ** 32 - 1), m=st.integers(2, 4),
           g_angle=st.floats(0.0, 2 * np.pi), g_size=st.floats(0.0, G0),
           twist=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
           factor=st.floats(3.0, 30.0))
    def run(seed, m, g_angle, g_size, twist, factor):
        spec = S.random_spec(np.random.default_rng(seed), m=m, n_links=(2, 4), policy=policy,
                             torque_norm=norm)
        # rounded to 0.01: a bias of 1e-200 is a question for the reference's tolerances
        g_size, twist = round(g_size, 2), tuple(np.round(twist, 2))
        gravity = (g_size * np.cos(g_angle), g_size * np.sin(g_angle))
        spec = vertical(strong(spec, factor), gravity=gravity, velocity=twist)
        if not spec.has_bias:
            return
        check_against_reference(spec, balance, directions(np.random.default_rng(seed % 97), 6))
    run()


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy, balance", POLICIES)
def test_weak_system_cannot_hold(policy, balance, norm):
    """Case I with the paper's unit torque limits cannot hold 1 kg against gravity: the
    reference's hold torque is > 1 and so is the solver's; every radius and the volume are 0."""
    spec = vertical(S.case_I_spec(0.5, 0.5, policy=policy, torque_norm=norm))
    solver = exact.make_solver(System(spec))
    ref = R.BiasReference(spec, balance=balance, norm=norm)
    assert ref.hold_torque() > 1
    assert solver.hold_torque == pytest.approx(ref.hold_torque(), rel=RTOL)
    U = directions(np.random.default_rng(3), 20)
    r, sel = solver.first_exit(U, details=True)
    assert np.all(r == 0) and np.all(sel.piece == -1) and np.all(sel.index == -1)
    assert np.all(np.isfinite(sel.forces)) and np.all(np.isfinite(sel.torques))
    if norm == "linf":
        assert solver.exact_volume() == 0.0


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
@pytest.mark.parametrize("make", [S.case_I_spec, S.case_II_spec, three_robot_spec])
def test_zero_bias_is_todays_radius_bit_for_bit(make, policy, norm):
    """g = 0 and v = 0 (given explicitly) is an unbiased system: the first exit is exactly
    Case's radius (1 / norm, the path without bias), and the hold torque is 0."""
    spec = replace(make(policy=policy, torque_norm=norm), gravity=(0.0, 0.0),
                   object_velocity=(0.0, 0.0, 0.0))
    assert not spec.has_bias
    U = directions(np.random.default_rng(4), 300)
    solver = exact.make_solver(System(spec))
    r, _ = solver.first_exit(U)
    assert solver.hold_torque == 0.0
    assert np.array_equal(r, Case(spec).radius(U))


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_biased_path_with_zero_offsets_gives_the_homogeneous_radius(policy, norm):
    """The biased programs (affine first exit, the homogenised cone program) run on a system
    whose offsets are 0 give 1 / t*(d), the radius of the homogeneous path."""
    spec = S.case_II_spec(policy=policy, torque_norm=norm)
    system = System(spec)
    system.has_bias = True                 # every offset stays 0: only the path changes
    biased = exact.make_solver(system)
    U = directions(np.random.default_rng(5), 200)
    r, _ = biased.first_exit(U)
    want = Case(spec).radius(U)
    np.testing.assert_allclose(r, want, rtol=1e-8)
    assert biased.hold_torque == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_linf_cutting_planes_with_bias_equal_enumeration(policy, monkeypatch):
    """The cutting planes on the biased polytope {t* <= 1} find the vertices that matter:
    the same hold torque, first exits and volume as enumerating every dual-feasible basis."""
    @settings(max_examples=3, deadline=None)
    @given(seed=st.integers(0, 2 ** 32 - 1), g_angle=st.floats(0.0, 2 * np.pi),
           twist=st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3))
    def run(seed, g_angle, twist):
        spec = S.random_spec(np.random.default_rng(seed), m=3, n_links=(2, 3), policy=policy,
                             torque_norm="linf")
        spec = vertical(strong(spec, 20.0), gravity=(G0 * np.cos(g_angle), G0 * np.sin(g_angle)),
                        velocity=twist)
        system = System(spec)
        enum = LinfSolver(system, "force" if policy == "optimal_force" else "wrench")
        with monkeypatch.context() as mp:
            mp.setattr(LinfSolver, "ENUMERATE_MAX", 0)
            cuts = LinfSolver(system, "force" if policy == "optimal_force" else "wrench")
        assert cuts.hold_torque == pytest.approx(enum.hold_torque, rel=1e-10)
        U = S.unit_dirs(np.random.default_rng(6), 3000)
        np.testing.assert_allclose(cuts.first_exit(U)[0], enum.first_exit(U)[0], rtol=1e-10)
        assert cuts.exact_volume() == pytest.approx(enum.exact_volume(), rel=1e-10)
    run()


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_linf_biased_volume_is_the_integral_of_the_first_exit(policy):
    """The polytope's volume (qhull) equals the volume of the star-shaped set of the first
    exit, the sphere integral of r^3 / 3 (Fibonacci points, equal weights)."""
    spec = vertical(strong(S.case_II_spec(policy=policy, torque_norm="linf"), 12.0),
                    gravity=(2.0, -G0), velocity=(0.0, 0.3, 0.6))
    solver = exact.make_solver(System(spec))
    n = 400_000
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5 ** 0.5) * k
    U = np.column_stack([np.sqrt(1 - z * z) * np.cos(phi), np.sqrt(1 - z * z) * np.sin(phi), z])
    r, _ = solver.first_exit(U)
    assert np.all(np.isfinite(r))
    integral = 4 * np.pi * np.mean(r ** 3 / 3)
    assert solver.exact_volume() == pytest.approx(integral, rel=2e-3)


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy, balance", POLICIES)
def test_boundary_point_balances_and_spends_the_budget(policy, balance, norm):
    """At the exit point r d the forces balance m0 (a - g) (and J0 alpha under wrench
    balance), lie in their cones, and (for l2_per_robot, with the hand-written affine
    torques of the reference) the largest robot torque norm is 1."""
    spec = vertical(strong(S.case_II_spec(policy=policy, torque_norm=norm), 12.0),
                    gravity=(0.5, -G0), velocity=(0.1, 0.2, 0.7))
    solver = exact.make_solver(System(spec))
    U = directions(np.random.default_rng(7), 40)
    r, sel = solver.first_exit(U, details=True)
    P = U * r[:, None]
    F = sel.forces
    m = spec.m
    total = sum(F[:, 2 * i:2 * i + 2] for i in range(m))
    np.testing.assert_allclose(total, spec.object_mass * (P[:, :2] - np.asarray(spec.gravity)),
                               atol=1e-7)
    if balance == "wrench":
        mom = sum(r_.point[0] * F[:, 2 * i + 1] - r_.point[1] * F[:, 2 * i]
                  for i, r_ in enumerate(spec.robots))
        np.testing.assert_allclose(mom, spec.object_inertia * P[:, 2], atol=1e-7)
    for i, rb in enumerate(spec.robots):
        assert np.all(F[:, 2 * i:2 * i + 2] @ S.cone_matrix(rb).T >= -1e-7)
    if norm == "l2_per_robot":
        worst = np.zeros(len(U))
        for i, rb in enumerate(spec.robots):
            T, w0, Sm, H = R.robot_affine(rb, gravity=spec.gravity, velocity=spec.object_velocity)
            w = P @ T.T + w0 + F[:, 2 * i:2 * i + 2] @ Sm.T
            w = w - (w @ H) @ np.linalg.pinv(H) if H.shape[1] else w    # best null-space motion
            worst = np.maximum(worst, np.linalg.norm(w, axis=1))
        np.testing.assert_allclose(worst, 1.0, rtol=1e-7)
    np.testing.assert_allclose(sel.norm, 1.0, rtol=1e-7)


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_exit_piece_keys_are_a_function_of_the_direction(policy, norm):
    """The same direction has the same first exit and piece key alone and in a batch."""
    spec = vertical(strong(three_robot_spec(policy=policy, torque_norm=norm), 30.0),
                    gravity=(1.0, -G0), velocity=(0.0, 0.1, 0.4))
    solver = exact.make_solver(System(spec))
    U = directions(np.random.default_rng(8), 60)
    r, sel = solver.first_exit(U)
    for j in (0, 7, 33, len(U) - 1):
        rj, sj = solver.first_exit(U[j:j + 1])
        assert sj.piece[0] == sel.piece[j]
        assert rj[0] == pytest.approx(r[j], rel=1e-12)


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_linf_biased_exit_switches_facet_on_a_kink_plane(policy):
    """Where the facet of the first exit changes along the alpha = 0 circle (located by
    bisection on the piece key), the direction lies on one of kink_planes(), the planes
    c_k a_j - c_j a_k = 0 between two facets a . u <= c."""
    spec = vertical(strong(S.case_II_spec(policy=policy, torque_norm="linf"), 12.0),
                    gravity=(2.0, -G0), velocity=(0.0, 0.3, 0.6))
    solver = exact.make_solver(System(spec))
    key = lambda t: solver.first_exit(S.planar(np.rad2deg(np.atleast_1d(t))))[1].piece
    th = np.linspace(0, 2 * np.pi, 721)
    k = key(th)
    planes = solver.kink_planes()
    planes = planes / np.linalg.norm(planes, axis=1, keepdims=True)
    switches = np.flatnonzero(k[:-1] != k[1:])
    assert switches.size >= 3
    for j in switches:
        lo, hi = th[j], th[j + 1]
        for _ in range(45):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if key(mid)[0] == k[j] else (lo, mid)
        d = S.planar(np.rad2deg([lo]))[0]
        assert np.min(np.abs(planes @ d)) < 1e-8


@pytest.mark.parametrize("policy, balance", POLICIES)
def test_l2_per_robot_clarabel_fallback_takes_the_offsets(policy, balance, monkeypatch):
    """With the batched interior-point method made to fail everywhere, the one-by-one
    Clarabel programs (first exit in (s, lam), least norm at a point for the hold torque)
    give the reference's numbers: the fallback takes the affine terms too."""
    from pipeline.mechanics.exact.per_robot_conic import ConicPerRobotSolver

    def failed(self, a, cu, *, G=None):
        n, q = a.shape[0], self.system.m + self.C.shape[0]
        return np.zeros((n, self.p + 1)), np.ones((n, q)), np.ones(n), np.zeros(n, bool)

    monkeypatch.setattr(ConicPerRobotSolver, "_ipm", failed)
    spec = vertical(strong(three_robot_spec(policy=policy, torque_norm="l2_per_robot"), 30.0),
                    gravity=(-1.0, -G0), velocity=(0.1, 0.0, -0.6))
    check_against_reference(spec, balance, directions(np.random.default_rng(9), 6))


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy, balance", POLICIES)
def test_case_takes_the_biased_exact_sets(policy, balance, norm):
    """Case's radius and hold torque of a biased exact set are the reference's; its boundary
    points spend the budget exactly (largest weighted torque 1 under linf, largest robot norm
    1 under l2_per_robot, recomputed here from the reported torques); under linf the section
    area is finite and positive (l2_per_robot's biased section integral is slow: left out)."""
    spec = strong(vertical(replace(S.case_I_spec(), policy=policy, torque_norm=norm)), 20.0)
    case = Case(spec)
    ref = R.BiasReference(spec, balance=balance, norm=norm)
    assert case.hold_torque == pytest.approx(ref.hold_torque(), rel=RTOL, abs=1e-9)
    U = directions(np.random.default_rng(7), 12)
    want = np.array([ref.radius(u) for u in U])
    np.testing.assert_allclose(case.radius(U), want, rtol=RTOL, atol=1e-9)
    b = case.boundary(U)
    np.testing.assert_allclose(b.radius, want, rtol=RTOL, atol=1e-9)
    w = b.torques
    if norm == "linf":
        spent = np.abs(w).max(axis=1)
    else:
        sl = np.cumsum([0] + [len(r.torque_limit) for r in spec.robots])
        spent = np.max([np.linalg.norm(w[:, a:z], axis=1) for a, z in zip(sl[:-1], sl[1:])], axis=0)
    fin = np.isfinite(want) & (want > 0)
    np.testing.assert_allclose(spent[fin], 1.0, rtol=1e-6)
    if norm == "linf":
        summ = case.summary(volume=False)
        assert np.isfinite(summ["area"]) and summ["area"] > 0
        assert summ["hold_torque"] == case.hold_torque


def test_stalled_exits_are_refined_on_the_point_program_not_by_clarabel(monkeypatch):
    """Four robots, optimal_force, l2_per_robot, gravity and motion: the homogenised
    exit program's interior point stalls (gap ~1e-9, a degenerate optimum) on 40 % of the
    directions. Those exits are the root of t*(s d) = 1 from its last point (exact, polished
    t*) instead of one Clarabel call each, which was up to 1.2e-7 off (six robots). Checks:
    no Clarabel call, radii against the reference, and the containment r(optimal_wrench) <=
    r(optimal_force) (the wrench balance adds a constraint) to 1e-8 on 4000 directions (it
    was broken by 5.4e-8 on random_spec(default_rng(5)), m = 4)."""
    from pipeline.mechanics.exact import per_robot_conic as PC
    calls = []
    real = PC.ConicPerRobotSolver._solve_one
    monkeypatch.setattr(PC.ConicPerRobotSolver, "_solve_one",
                        lambda self, d: calls.append(d) or real(self, d))
    rng = np.random.default_rng(777)
    U = S.unit_dirs(rng, 4000)
    for seed in (2, 5):
        base = strong(vertical(S.random_spec(np.random.default_rng(seed), m=4, n_links=(2, 4)),
                               gravity=(0.4, -2.0), velocity=(0.1, 0.0, 0.6)), 30.0)
        force = S.with_options(base, policy="optimal_force", torque_norm="l2_per_robot")
        rf = Case(force).radius(U)
        assert not calls and (rf > 0).mean() > 0.9, len(calls)
        rw = Case(S.with_options(base, policy="optimal_wrench", torque_norm="l2_per_robot")
                  ).radius(U)
        assert np.all(rw <= rf * (1 + 1e-8))
        ref = R.BiasReference(force, balance="force", norm="l2_per_robot")
        np.testing.assert_allclose(rf[:8], [ref.radius(u) for u in U[:8]], rtol=1e-7)
