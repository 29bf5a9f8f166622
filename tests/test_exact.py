"""Exact policies (optimal_force, optimal_wrench, min_squeeze) against conic programs solved
here with cvxpy + Clarabel from independent kinematics/dynamics (systems.ExactReference),
and the containments between policies (docs/method.md section 5)."""
from __future__ import annotations

import dataclasses

import bias_reference as R
import numpy as np
import pytest
import systems as S
from hypothesis import given, settings
from hypothesis import strategies as st

from pipeline.mechanics.case import Case
from pipeline.mechanics.regions import region_labels
from pipeline.mechanics.system import System

HSET = settings(max_examples=6, deadline=None)
NORMS = ["l2", "l2_per_robot", "linf"]
RTOL, ATOL = 1e-7, 1e-9


def directions(spec, n=8, seed=0):
    """Random unit directions plus pure +-alpha and the direction against the summed normals
    (often outside every admissible force distribution)."""
    rng = np.random.default_rng(seed)
    nsum = -sum(S.normal_vec(r) for r in spec.robots)
    extra = [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [*nsum, 0.0], [*nsum, 0.3]]
    U = np.vstack([S.unit_dirs(rng, n), extra])
    return U / np.linalg.norm(U, axis=1, keepdims=True)


def narrow_spec(policy, torque_norm="l2"):
    """Two robots pushing roughly upwards (normals 80, 100 deg, mu 0.3): under force balance
    object forces outside [63.3, 116.7] deg cannot be produced (radius 0)."""
    return S.case_spec([S.robot((60, 70), (-0.4, -0.3), 80.0, 0.3),
                        S.robot((120, -70, 30), (0.4, -0.3), 100.0, 0.3)],
                       policy=policy, torque_norm=torque_norm)


def compare(spec, U, *, kind="max", case=None):
    """Case(spec).radius(U) (or ``case``'s, a Case of ``spec`` built already) against the
    cvxpy + Clarabel reference."""
    balance = "force" if spec.policy == "optimal_force" else "wrench"
    ref = S.ExactReference(spec, balance, spec.torque_norm)
    got = (Case(spec) if case is None else case).radius(U)
    want = np.array([ref.radius(u) if kind == "max" else ref.min_squeeze_radius(u) for u in U])
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)
    return got, want


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
@pytest.mark.parametrize("m", [2, 3])
def test_optimal_against_clarabel(policy, norm, m):
    @HSET
    @given(S.spec_strategy(m=m, n_links=(2, 4)))
    def run(spec):
        spec = S.with_options(spec, policy=policy, torque_norm=norm)
        compare(spec, directions(spec))
    run()


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench", "min_squeeze"])
def test_exact_paper_cases_with_infeasible_directions(policy, norm):
    """Case III and a narrow-cone system; both contain directions with radius 0."""
    th = np.linspace(0.0, 357.0, 60)
    U = np.vstack([S.planar(th), S.planar(th[::3], alpha=0.8)])
    U /= np.linalg.norm(U, axis=1, keepdims=True)
    zeros = 0
    for spec in (S.case_III_spec(policy=policy, torque_norm=norm), narrow_spec(policy, norm)):
        got, want = compare(spec, U, kind="squeeze" if policy == "min_squeeze" else "max")
        zeros += int(np.sum(want < 1e-9))
        if policy == "optimal_force" and spec.name == "test":
            # force directions outside the cone sum [63.3, 116.7] deg are infeasible
            a = np.rad2deg(np.arctan(0.3))
            outside = (np.mod(th, 360) < 90 - 10 - a - 1e-6) | (np.mod(th, 360) > 90 + 10 + a + 1e-6)
            assert np.all(got[:60][outside] == 0) and np.all(got[:60][~outside] > 0)
    assert zeros > 0


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy", ["optimal_wrench", "min_squeeze"])
def test_contacts_at_one_point_balance_the_object_on_a_plane_only(policy, norm):
    """Both contacts at one point p: their forces have no moment about p, so the wrench
    balance holds only where J0 alpha = m0 p x a, a plane of directions (the balance matrix
    has rank 2). Off it the radius is 0, on it Clarabel's, and the area and volume are 0
    (under l2 the active-set maps once ignored the condition: positive radii everywhere,
    forces that did not balance the object)."""
    spec = S.random_spec(np.random.default_rng(12), m=2, n_links=(2, 3), policy=policy,
                         torque_norm=norm)
    p0 = spec.robots[0].point
    spec = dataclasses.replace(spec, robots=tuple(dataclasses.replace(r, point=p0)
                                                  for r in spec.robots))
    th = np.linspace(0.0, 2 * np.pi, 7)[:-1]
    a = np.column_stack([np.cos(th), np.sin(th)])
    alpha = spec.object_mass * (p0[0] * a[:, 1] - p0[1] * a[:, 0]) / spec.object_inertia
    on = np.column_stack([a, alpha])
    U = np.vstack([on / np.linalg.norm(on, axis=1)[:, None], directions(spec, n=6)])
    got, want = compare(spec, U, kind="squeeze" if policy == "min_squeeze" else "max")
    assert np.all(want[:6] > 0.1) and np.all(want[6:] < 1e-9)
    case = Case(spec)
    assert case.area() == pytest.approx(0.0, abs=1e-12)
    assert case.volume() == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("policy", ["optimal_wrench", "min_squeeze"])
def test_two_frictionless_contacts_under_wrench_balance_hold_nothing(policy, norm):
    """mu = 0 at both contacts: two normal force magnitudes cannot meet the three equations
    of the wrench balance but on a set of measure zero, so Clarabel's radii are 0 (to its
    tolerance) and so are the case's radii, area and volume (the volume's quadrature once
    failed on a policy without any map ever chosen: IndexError)."""
    spec = S.random_spec(np.random.default_rng(2), m=2, n_links=(2, 3), policy=policy,
                         torque_norm=norm)
    spec = dataclasses.replace(spec, robots=tuple(dataclasses.replace(r, mu=0.0)
                                                  for r in spec.robots))
    got, want = compare(spec, directions(spec),
                        kind="squeeze" if policy == "min_squeeze" else "max")
    assert np.all(want < 1e-9) and np.all(got == 0.0)
    case = Case(spec)
    assert case.area() == pytest.approx(0.0, abs=1e-12)
    assert case.volume() == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("seed, m, policy, norm", [
    (1068, 4, "min_squeeze", "l2"),       # a map's active rows left at 2e-12 by one solve
    (1068, 4, "min_squeeze", "l2_per_robot"),
    (51, 3, "optimal_wrench", "linf"),    # no cutting-plane seed in the admissible cone
    (123, 3, "optimal_wrench", "linf"),
])
def test_nearly_frictionless_contacts_against_clarabel(seed, m, policy, norm):
    """Random systems with mu < 0.05 at every contact (found by random search: nearly
    parallel cone rows, admissible cones that hold little more than pure rotations)."""
    spec = S.random_spec(np.random.default_rng(seed), m=m, n_links=(2, 4), mu=(0.0, 0.05),
                         policy=policy, torque_norm=norm)
    got, want = compare(spec, directions(spec),
                        kind="squeeze" if policy == "min_squeeze" else "max")
    assert (want > 1e-3).any()


def test_linf_cutting_planes_close_where_highs_default_tolerance_left_a_vertex_open():
    """A three-robot linf system (found by hypothesis locally) whose cutting planes, with
    HiGHS's default feasibility tolerance 1e-7, kept a vertex whose LP value stayed above
    1 + 1e-9 with a basis already cut: Case raised SolverError after 200 rounds. Its radii
    are Clarabel's."""
    spec = S.random_spec(np.random.default_rng(8749), m=3, n_links=(2, 4),
                         policy="optimal_force", torque_norm="linf")
    got, want = compare(spec, directions(spec))
    assert (want > 1e-3).sum() >= 5


@pytest.mark.parametrize("norm", ["l2_per_robot", "linf"])
@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_four_robots_with_four_link_arms_against_clarabel(policy, norm):
    """The general case beyond the paper: m = 4 robots with 4-link arms (linf: found by
    cutting planes, too many bases to enumerate; l2_per_robot: the batched barrier)."""
    rng = np.random.default_rng(11)
    spec = S.random_spec(rng, m=4, n_links=(4, 4), policy=policy, torque_norm=norm)
    compare(spec, directions(spec, n=12, seed=3))


@pytest.mark.parametrize("seed, m, policy, norm", [
    (4, 3, "optimal_force", "linf"),       # cutting planes: SolverError at limits x 3e-3
    (0, 4, "optimal_wrench", "linf"),
    (0, 2, "optimal_wrench", "linf"),      # enumerated bases: radii 0.92 off at x 1e-4
    (1, 2, "optimal_force", "linf"),       # 0.11 off at x 1e4
    (0, 4, "optimal_force", "l2"),         # 15 of 59 maps pruned at x 1e4, radii 5 % off
    (4, 3, "optimal_force", "l2_per_robot"),   # certificates 4e-5 loose at x 1e4
])
def test_radii_scale_with_the_torque_limits(seed, m, policy, norm):
    """Without bias t*(u) is homogeneous in the torque limits: limits times c make every
    radius c times as large (the balance and cones do not see the limits). Absolute
    tolerances broke this at limits 1e-4 or 1e4 times a random system's (found by random
    search; each case here failed before its fix)."""
    base = S.random_spec(np.random.default_rng(seed), m=m, n_links=(2, 4), policy=policy,
                         torque_norm=norm)
    U = S.unit_dirs(np.random.default_rng(2), 400)
    r1 = Case(base).radius(U)
    assert (r1 > 0).any()
    for c in (1e-4, 1e4):
        spec = dataclasses.replace(base, robots=tuple(
            dataclasses.replace(r, torque_limit=tuple(c * t for t in r.torque_limit))
            for r in base.robots))
        np.testing.assert_allclose(Case(spec).radius(U), c * r1, rtol=1e-9,
                                   atol=1e-12 * c * r1.max())


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_linf_cutting_planes_equal_enumeration(policy, monkeypatch):
    """The dual vertices found by cutting planes give the same t*(u) as enumerating every
    dual-feasible basis, on every direction (and the same infeasible ones)."""
    from pipeline.mechanics.exact.linf import LinfSolver

    @settings(max_examples=3, deadline=None)
    @given(S.spec_strategy(m=3, n_links=(2, 3)))
    def run(spec):
        spec = S.with_options(spec, policy=policy, torque_norm="linf")
        system = System(spec)
        balance = "force" if policy == "optimal_force" else "wrench"
        enum = LinfSolver(system, balance)
        with monkeypatch.context() as mp:
            mp.setattr(LinfSolver, "ENUMERATE_MAX", 0)
            cuts = LinfSolver(system, balance)
        assert len(cuts.h) <= len(enum.h)
        U = S.unit_dirs(np.random.default_rng(5), 3000)
        a, b = enum(U, details=False).norm, cuts(U, details=False).norm
        assert np.array_equal(np.isfinite(a), np.isfinite(b))
        f = np.isfinite(a)
        np.testing.assert_allclose(b[f], a[f], rtol=1e-10)
    run()


def test_per_robot_interior_point_solves_almost_every_direction_itself(monkeypatch):
    """Three robots, l2_per_robot: the batched interior-point method and polish solve the directions; the
    one-by-one Clarabel fallback is for the few without an interior or a clean active set."""
    from pipeline.mechanics.exact.per_robot_conic import ConicPerRobotSolver
    calls = []
    orig = ConicPerRobotSolver._solve_one
    monkeypatch.setattr(ConicPerRobotSolver, "_solve_one",
                        lambda self, d: calls.append(1) or orig(self, d))
    rng = np.random.default_rng(8)
    for policy in ("optimal_force", "optimal_wrench"):
        spec = S.random_spec(rng, m=3, n_links=(2, 4), policy=policy, torque_norm="l2_per_robot")
        U = S.unit_dirs(rng, 2000)
        r = Case(spec).radius(U)
        assert np.count_nonzero(r) > 0
    assert len(calls) <= 0.02 * 4000


def parallel_normals_spec(seed: int, m: int):
    """random_spec's arms with every contact normal at 90 deg (pushing up) and random mu:
    every balancing distribution has the same total normal force m0 a_y."""
    rng = np.random.default_rng(seed)
    spec = S.random_spec(rng, m=m, n_links=(2, 4))
    return dataclasses.replace(spec, robots=tuple(
        dataclasses.replace(r, normal_deg=90.0, mu=float(rng.uniform(0.3, 0.9)))
        for r in spec.robots))


@pytest.mark.parametrize("norm", NORMS)
def test_min_squeeze_with_every_distribution_tied_against_two_stage_clarabel(norm):
    """Parallel normals: the total normal force is the same for every distribution, so the
    tie-break, the least torque norm, runs over every admissible distribution. Under
    l2_per_robot and linf the l2 program's candidate maps gave radii 1.6 % and 8.7 % below
    the two-stage reference (parallel_normals_spec(3, 3)); the radii are the reference's,
    with and without gravity and spin (then against the biased cone program under the
    wrench balance, the same optimum), and the boundary's class is still ``squeeze``."""
    from pipeline.mechanics import exact
    rng = np.random.default_rng(3)
    for seed, m in ((3, 3), (3, 2), (0, 4)):
        spec = S.with_options(parallel_normals_spec(seed, m), policy="min_squeeze",
                              torque_norm=norm)
        case = Case(spec)
        assert exact.squeeze_is_constant(case.system)
        U = np.column_stack([rng.normal(0, 0.3, 8), np.ones(8), rng.normal(0, 0.3, 8)])
        U /= np.linalg.norm(U, axis=1, keepdims=True)        # mostly upwards: pushed up
        got, want = compare(spec, U, kind="squeeze", case=case)
        assert np.count_nonzero(want) >= 4
        assert set(case.boundary(U).klass[got > 0]) == {"squeeze"}
        biased = dataclasses.replace(spec, gravity=(0.0, -2.0), object_velocity=(0.1, 0.0, 0.3),
                                     robots=tuple(dataclasses.replace(
                                         r, torque_limit=tuple(30.0 * t for t in r.torque_limit))
                                         for r in spec.robots))
        ref = R.BiasReference(biased, balance="wrench", norm=norm)
        np.testing.assert_allclose(Case(biased).radius(U[:4]), [ref.radius(u) for u in U[:4]],
                                   rtol=RTOL, atol=ATOL)
    # normals that are not all parallel: the squeeze varies, the linear maps decide
    spec = parallel_normals_spec(3, 3)
    spec = dataclasses.replace(spec, robots=(dataclasses.replace(spec.robots[0], normal_deg=80.0),)
                               + spec.robots[1:])
    assert not exact.squeeze_is_constant(Case(S.with_options(spec, policy="min_squeeze")).system)


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("m", [2, 3, 4])
def test_min_squeeze_against_two_stage_clarabel(norm, m):
    @HSET
    @given(S.spec_strategy(m=m, n_links=(2, 4)))
    def run(spec):
        spec = S.with_options(spec, policy="min_squeeze", torque_norm=norm)
        U = directions(spec)
        compare(spec, U, kind="squeeze")
        # the realised forces: wrench balance, in the cones, least total normal force
        bd = Case(spec).boundary(U)
        ref = S.ExactReference(spec, "wrench", norm)
        for k, u in enumerate(U):
            if bd.radius[k] == 0:
                continue
            fs = bd.forces[k].reshape(-1, 2) / bd.radius[k]
            np.testing.assert_allclose(fs.sum(0), spec.object_mass * u[:2], atol=1e-9)
            mom = sum(r.point[0] * f[1] - r.point[1] * f[0] for r, f in zip(spec.robots, fs))
            assert mom == pytest.approx(spec.object_inertia * u[2], abs=1e-9)
            assert all(S.in_cone_ref(r, f, tol=1e-8, scale=np.abs(fs).max()) for r, f in zip(spec.robots, fs))
            sq = sum(S.normal_vec(r) @ f for r, f in zip(spec.robots, fs))
            assert sq == pytest.approx(ref.least_squeeze(u), rel=1e-7, abs=1e-9)
    run()


@pytest.mark.parametrize("norm", NORMS)
def test_optimal_boundary_forces_are_admissible(norm):
    rng = np.random.default_rng(4)
    for policy, m in (("optimal_force", 2), ("optimal_wrench", 2), ("optimal_force", 3), ("optimal_wrench", 3)):
        spec = S.random_spec(rng, m=m, n_links=(2, 4), policy=policy, torque_norm=norm)
        U = directions(spec)
        bd = Case(spec).boundary(U)
        for k, u in enumerate(bd.point):
            if bd.radius[k] == 0:
                continue
            fs = bd.forces[k].reshape(-1, 2)
            np.testing.assert_allclose(fs.sum(0), spec.object_mass * u[:2], atol=1e-9)
            if policy == "optimal_wrench":
                mom = sum(r.point[0] * f[1] - r.point[1] * f[0] for r, f in zip(spec.robots, fs))
                assert mom == pytest.approx(spec.object_inertia * u[2], abs=1e-9)
            assert all(S.in_cone_ref(r, f, tol=1e-8, scale=np.abs(fs).max()) for r, f in zip(spec.robots, fs))
            # the reported torques are those of the reported forces (independent torque maps)
            assert S.total_norm(spec, u, bd.forces[k], norm) == pytest.approx(1.0, rel=1e-8)


@pytest.mark.parametrize("norm", NORMS)
def test_containment_between_policies(norm):
    """Every policy's set lies inside the exact set of its balance model, and wrench balance
    (more constraints) inside force balance: r(B), r(C) <= r(opt_force);
    r(min_squeeze) <= r(opt_wrench) <= r(opt_force)."""
    @settings(max_examples=12, deadline=None)
    @given(S.spec_strategy(m=2, n_links=(2, 4)))
    def run(spec):
        U = directions(spec, n=40, seed=1)
        r = {p: Case(S.with_options(spec, policy=p, torque_norm=norm)).radius(U)
             for p in ("class_B", "class_C", "optimal_force", "optimal_wrench", "min_squeeze")}
        slack = 1 + 1e-9
        assert np.all(r["class_B"] <= r["optimal_force"] * slack + 1e-12)
        assert np.all(r["class_C"] <= r["optimal_force"] * slack + 1e-12)
        assert np.all(r["min_squeeze"] <= r["optimal_wrench"] * slack + 1e-12)
        assert np.all(r["optimal_wrench"] <= r["optimal_force"] * slack + 1e-12)
    run()


@pytest.mark.parametrize("policy", ["class_B", "class_C", "optimal_force", "optimal_wrench", "min_squeeze"])
@pytest.mark.parametrize("norm", NORMS)
def test_radius_positively_homogeneous(policy, norm):
    """r(c d) = r(d) / c for c > 0 (degree -1) over random systems."""
    @settings(max_examples=10, deadline=None)
    @given(S.spec_strategy(m=2), st.floats(0.05, 20.0))
    def run(spec, c):
        case = Case(S.with_options(spec, policy=policy, torque_norm=norm))
        U = directions(spec, n=20, seed=2)
        np.testing.assert_allclose(case.radius(c * U), case.radius(U) / c, rtol=1e-10, atol=0)
    run()


@pytest.mark.parametrize("norm", NORMS)
@pytest.mark.parametrize("m", [2, 3])
def test_frictionless_contact_against_clarabel(norm, m):
    """mu = 0 at one contact: its cone is a ray (the +-t rows cancel), so the admissible
    set has no interior and a Farkas ray of the pair vanishes identically."""
    rng = np.random.default_rng(60 + m)
    base = S.random_spec(rng, m=m, n_links=(2, 3))
    robots = list(base.robots)
    robots[0] = dataclasses.replace(robots[0], mu=0.0)
    base = dataclasses.replace(base, robots=tuple(robots))
    for policy in ("optimal_force", "optimal_wrench", "min_squeeze"):
        spec = S.with_options(base, policy=policy, torque_norm=norm)
        compare(spec, directions(spec, n=12, seed=m), kind="squeeze" if policy == "min_squeeze" else "max")


@pytest.mark.parametrize("frictionless", [1, 3])
def test_frictionless_contacts_l2_per_robot_three_robots(monkeypatch, frictionless):
    """l2_per_robot, m = 3, with 1 or all 3 contacts frictionless: the opposite cone rows
    become equalities of the parametrisation (with all three and wrench balance no internal
    force is left, p = 0), so the interior-point path solves the directions itself (few
    Clarabel fallbacks) and agrees with cvxpy + Clarabel."""
    from pipeline.mechanics.exact.per_robot_conic import ConicPerRobotSolver
    calls = []
    orig = ConicPerRobotSolver._solve_one
    monkeypatch.setattr(ConicPerRobotSolver, "_solve_one",
                        lambda self, d: calls.append(1) or orig(self, d))
    rng = np.random.default_rng(70 + frictionless)
    base = S.random_spec(rng, m=3, n_links=(2, 3))
    robots = [dataclasses.replace(r, mu=0.0) if k < frictionless else r
              for k, r in enumerate(base.robots)]
    base = dataclasses.replace(base, robots=tuple(robots))
    n_dirs = 0
    for policy in ("optimal_force", "optimal_wrench"):
        spec = S.with_options(base, policy=policy, torque_norm="l2_per_robot")
        U = directions(spec, n=20, seed=frictionless)
        compare(spec, U)
        n_dirs += len(U)
        if frictionless == 3 and policy == "optimal_wrench":
            assert Case(spec)._solver.p == 0
    assert len(calls) <= 0.1 * n_dirs


@pytest.mark.parametrize("norm", ["l2_per_robot", "linf"])
def test_piece_keys_are_a_function_of_the_direction(norm):
    """The piece key of a direction does not depend on what was evaluated before or next to
    it: three robots, the keys of a set of directions, evaluated first on a fresh case, equal
    those of the same directions shuffled, after other directions, on another case. Under
    l2_per_robot the key is the optimum's active set: its robot bits are the robots whose
    weighted torque norm is the maximum at the boundary point (checked where the norms are
    clearly tied or clearly apart)."""
    rng = np.random.default_rng(21)
    spec = S.random_spec(rng, m=3, n_links=(2, 3), policy="optimal_force", torque_norm=norm)
    U = S.unit_dirs(rng, 400)
    first = Case(spec).piece_key(U)
    case = Case(spec)
    case.piece_key(S.unit_dirs(rng, 700))
    perm = rng.permutation(len(U))
    np.testing.assert_array_equal(case.piece_key(U[perm]), first[perm])
    if norm != "l2_per_robot":
        return
    bd = case.boundary(U)
    norms = np.column_stack([S.robot_torque_norms(spec, bd.point[k], bd.forces[k], "l2")
                             for k in range(len(U))]).T                       # (N, m)
    ok = first >= 0
    assert ok.sum() > 100
    tight = norms >= norms.max(axis=1, keepdims=True) * (1 - 1e-7)
    loose = norms <= norms.max(axis=1, keepdims=True) * (1 - 1e-3)
    bits = (first[:, None] >> np.arange(spec.m)) & 1
    assert np.all(bits[ok[:, None] & tight] == 1)
    assert np.all(bits[ok[:, None] & loose] == 0)


def test_linf_enumeration_keeps_vertices_under_large_torque_limits(monkeypatch):
    """Large torque limits shrink the lam and z columns of the linf LP and every basis
    determinant with them: the enumeration still finds every dual vertex that matters (the
    same t* as the cutting planes, which solve the LP itself; three robots, limits x 20)."""
    from dataclasses import replace

    from pipeline.mechanics.exact.linf import LinfSolver
    spec = S.random_spec(np.random.default_rng(1), m=3, n_links=(2, 3), policy="optimal_force",
                         torque_norm="linf")
    spec = replace(spec, robots=tuple(replace(r, torque_limit=tuple(20 * t for t in r.torque_limit))
                                      for r in spec.robots))
    system = System(spec)
    enum = LinfSolver(system, "force")
    with monkeypatch.context() as mp:
        mp.setattr(LinfSolver, "ENUMERATE_MAX", 0)
        cuts = LinfSolver(system, "force")
    U = S.unit_dirs(np.random.default_rng(6), 3000)
    np.testing.assert_allclose(enum(U, details=False).norm, cuts(U, details=False).norm, rtol=1e-10)


def _chebyshev_lp(a, H) -> float:
    """min_z max_j |a_j + (H z)_j| by scipy linprog (HiGHS), written from the LP."""
    import scipy.optimize
    n, k = H.shape
    c = np.zeros(k + 1)
    c[-1] = 1.0
    A = np.vstack([np.hstack([H, -np.ones((n, 1))]), np.hstack([-H, -np.ones((n, 1))])])
    res = scipy.optimize.linprog(c, A_ub=A, b_ub=np.concatenate([-a, a]),
                                 bounds=[(None, None)] * (k + 1), method="highs")
    assert res.status == 0, res.message
    return float(res.fun)


def test_chebyshev_rows_against_linprog():
    """max_v |Y_v . a| (system.chebyshev_rows) is the null-space minimax of the LP, for random
    H (n, k) with k = 0..3, and for H with a zero row and with two equal rows (degenerate
    row sets: a dual vertex of smaller support)."""
    from pipeline.mechanics.system import chebyshev_rows
    rng = np.random.default_rng(21)
    cases = [rng.normal(size=(n, k)) for n in (2, 3, 4, 5) for k in range(min(n, 4))]
    zero_row = rng.normal(size=(4, 2))
    zero_row[1] = 0.0
    equal_rows = rng.normal(size=(4, 1))
    equal_rows[2] = equal_rows[0]
    for H in cases + [zero_row, equal_rows]:
        Y = chebyshev_rows(H)
        for a in rng.normal(size=(20, H.shape[0])):
            assert np.max(np.abs(Y @ a)) == pytest.approx(_chebyshev_lp(a, H), rel=1e-9, abs=1e-12)


def test_chebyshev_against_linprog_at_every_scale():
    """system.chebyshev (the vertex maps of chebyshev_maps) is the null-space minimax of the
    LP, value and residual, for random H (n, k) at scales 1 and 1e-4 (the weighted torques of
    light arms with large limits: a spatial 7-joint arm's H had |H| ~ 2e-3 and every vertex
    system below the old absolute determinant threshold)."""
    from pipeline.mechanics.system import chebyshev, chebyshev_maps
    rng = np.random.default_rng(22)
    for n, k in ((3, 1), (5, 2), (6, 3), (7, 4)):
        for scale in (1.0, 1e-4):
            H = scale * rng.normal(size=(n, k))
            a = scale * rng.normal(size=(10, n))
            val, res = chebyshev(a, H, maps=chebyshev_maps(H))
            for ai, v, r in zip(a, val, res):
                ref = _chebyshev_lp(ai, H)
                assert v == pytest.approx(ref, rel=1e-9, abs=1e-15)
                assert np.max(np.abs(r)) == pytest.approx(v, rel=1e-12)
                # the residual is a + H z for some z
                z = np.linalg.lstsq(H, r - ai, rcond=None)[0]
                assert np.allclose(H @ z, r - ai, rtol=0, atol=1e-9 * max(scale, np.abs(r).max()))


@pytest.mark.parametrize("m", [2, 3, 4])
def test_min_squeeze_linf_redundant_against_two_stage_clarabel(m):
    """min_squeeze under linf with redundant (3- and 4-link) arms, whose maps' norms are
    evaluated all at once from the dual vertex rows (selection.py): the three-arm system of
    issue 15 and random systems of m robots, against the two-stage cvxpy + Clarabel program;
    the reported torques are those of the reported forces (linprog per robot)."""
    rng = np.random.default_rng(40 + m)
    specs = [S.random_spec(rng, m=m, n_links=(3, 4), policy="min_squeeze", torque_norm="linf")
             for _ in range(2)]
    if m == 3:
        specs.append(S.three_arm_spec(torque_norm="linf"))
    for spec in specs:
        U = directions(spec, n=10, seed=m)
        compare(spec, U, kind="squeeze")
        bd = Case(spec).boundary(U)
        for k, u in enumerate(U):
            if bd.radius[k] > 0:
                F = bd.forces[k] / bd.radius[k]
                assert bd.radius[k] == pytest.approx(1 / S.total_norm(spec, u, F, "linf"), rel=1e-9)


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench", "min_squeeze"])
def test_four_robot_l2_pruned_maps_against_clarabel_and_the_full_set(policy, monkeypatch):
    """Four robots under l2: more candidate active sets than policies.PRUNE_CANDIDATES, so
    only those that can be chosen are kept (optimal_*: a critical region; min_squeeze: the
    least squeeze attainable on their active rows). Their radii are cvxpy + Clarabel's
    (min_squeeze: the two-stage reference; with gravity and spin, optimal_*: the biased
    reference), and with and without gravity and spin the radii, forces and regions equal
    those of every candidate (the pruning switched off) on random directions.

    Equal to the exactness tolerance RTOL, not to rounding: a pruned candidate is optimal on
    a set of measure zero only, but where it nearly duplicates a kept one (forces 1e-9
    apart), the selection, which admits a map whose cone rows are off by up to
    selection.ADMISSIBLE_TOL = 1e-10 |u|, can choose it on a whole region, for a larger
    radius: over 600 biased random systems (seeds 0-24 and 100-299, each policy) up to
    9.3e-9 above, the pruned set's radii the nearer to Clarabel's (random_spec(
    default_rng(244)), optimal_wrench: 1.7e-9 against the full set's 1.1e-8). A pruned map
    that matters moves radii by far more."""
    from pipeline.mechanics import policies

    def n_maps(case):         # the candidate maps of the case's stages (policies.policy_stages)
        return sum(len(st_.maps) for st_ in case._stages)

    @settings(max_examples=3, deadline=None)
    @given(S.spec_strategy(m=4, n_links=(2, 3)), st.booleans())
    def run(spec, bias):
        spec = S.with_options(spec, policy=policy, torque_norm="l2")
        case = Case(spec)
        n_full = n_maps(case)
        compare(spec, directions(spec, n=6), kind="squeeze" if policy == "min_squeeze" else "max",
                case=case)
        if bias:
            spec = dataclasses.replace(spec, gravity=(0.4, -2.0), object_velocity=(0.1, 0.0, 0.6),
                                       robots=tuple(dataclasses.replace(
                                           r, torque_limit=tuple(30.0 * t for t in r.torque_limit))
                                           for r in spec.robots))
            case = Case(spec)
        U = S.unit_dirs(np.random.default_rng(7), 120 if bias else 300)   # the full biased set is slow
        got = case.boundary(U)
        if bias and policy != "min_squeeze":
            ref = R.BiasReference(spec, balance="force" if policy == "optimal_force" else "wrench",
                                  norm="l2")
            np.testing.assert_allclose(got.radius[:6], [ref.radius(u) for u in U[:6]],
                                       rtol=RTOL, atol=ATOL)
        n_kept = n_maps(case)
        monkeypatch.setattr(policies, "PRUNE_CANDIDATES", 10 ** 9)
        full_case = Case(spec)
        full = full_case.boundary(U)
        n_all = n_maps(full_case)
        monkeypatch.setattr(policies, "PRUNE_CANDIDATES", 64)
        assert n_kept < n_all and n_full <= n_all
        np.testing.assert_allclose(got.radius, full.radius, rtol=RTOL, atol=0)
        scale = np.abs(full.forces).max(axis=1, keepdims=True) + 1.0
        assert np.all(np.abs(got.forces - full.forces) <= 1e-7 * scale)
        # the region is that of the object force at the exit point: where it sits on a cone
        # edge (random_spec(default_rng(168)), optimal_force, biased: radii 1.5e-11 apart,
        # labels C2 and P2) the labels may differ, but only where moving the exit point by
        # 1e-8 of its radius changes the label
        differ = np.flatnonzero(got.region != full.region)
        if bias and differ.size:
            sysm = full_case.system
            label = lambda r: region_labels(sysm.contacts, sysm.object_force(
                U[differ] * r[:, None]) + sysm.balance_offset("force"))
            r = full.radius[differ]
            assert np.all(label(r * (1 - 1e-8)) != label(r * (1 + 1e-8)))
        else:
            assert not differ.size
    run()


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_linf_hull_vertices_against_clarabel_and_every_vertex(policy, monkeypatch):
    """linf on four robots: t* = max_k h_k . u evaluated over the dual vertices on their
    convex hull only (exact.linf._hull_vertices, where there are more than LIVE_MIN). The
    radii are cvxpy + Clarabel's, and with and without gravity and spin the radii, pieces
    and forces equal those over every vertex (LIVE_MIN raised past their count): on a
    system with 1404 distinct dual vertices (75 on the hull) and on random ones."""
    from pipeline.mechanics.exact import linf

    def check(spec, bias):
        spec = S.with_options(spec, policy=policy, torque_norm="linf")
        case = Case(spec)
        compare(spec, directions(spec, n=6), case=case)
        if bias:
            spec = dataclasses.replace(spec, gravity=(0.4, -2.0), object_velocity=(0.1, 0.0, 0.6),
                                       robots=tuple(dataclasses.replace(
                                           r, torque_limit=tuple(30.0 * t for t in r.torque_limit))
                                           for r in spec.robots))
            case = Case(spec)
        U = S.unit_dirs(np.random.default_rng(8), 400)
        got = case.boundary(U)
        monkeypatch.setattr(linf, "LIVE_MIN", 10 ** 9)
        full = Case(spec).boundary(U)
        monkeypatch.setattr(linf, "LIVE_MIN", 64)
        np.testing.assert_allclose(got.radius, full.radius, rtol=1e-12, atol=0)
        np.testing.assert_allclose(got.forces, full.forces, rtol=1e-9, atol=1e-9)
        assert np.array_equal(got.region, full.region)

    many = S.random_spec(np.random.default_rng(5), m=4, n_links=(2, 3))
    sv = linf.LinfSolver(System(S.with_options(many, policy="optimal_wrench", torque_norm="linf")),
                         "wrench")
    assert len(sv.live) < len(sv.h) / 5
    for bias in (False, True):
        check(many, bias)

    @settings(max_examples=2, deadline=None)
    @given(S.spec_strategy(m=4, n_links=(2, 3)), st.booleans())
    def run(spec, bias):
        check(spec, bias)
    run()
