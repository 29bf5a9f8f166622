"""SpatialCase against an independent reference (tests/spatial_systems.SpatialReference:
cvxpy + Clarabel in the joint accelerations, one direction at a time) and against invariants:
pyramids inside circular cones, containment of the policies, the contact line that cannot
spin the object, the sets' integrals, the direction checks."""
from __future__ import annotations

import zlib
from dataclasses import replace

import numpy as np
import pytest
import spatial_systems as ss
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pipeline.mechanics import conic
from pipeline.mechanics.directions import spatial as fibonacci
from pipeline.mechanics.spatial import programs
from pipeline.mechanics.spatial.case import SpatialCase, build_case, sphere_levels

RTOL = 1e-6
#: the accuracy of a biased min_squeeze norm with circular cones (test_min_squeeze_against_the_reference)
SLAB_RTOL = 1e-4


def unit(rng, n, dim=6):
    d = rng.normal(size=(n, dim))
    return d / np.linalg.norm(d, axis=1)[:, None]


def assert_radii(r, ref, *, rtol=RTOL):
    r, ref = np.asarray(r), np.asarray(ref)
    assert np.all(np.isinf(r) == np.isinf(ref)), (r, ref)
    fin = np.isfinite(ref)
    assert np.allclose(r[fin], ref[fin], rtol=rtol, atol=1e-9 * max(1.0, np.abs(ref[fin]).max(initial=1))), (r, ref)


CASES = [(policy, norm, bias) for policy in ("optimal_force", "optimal_wrench")
         for norm in ("l2", "l2_per_robot", "linf") for bias in (False, True)]


@pytest.mark.parametrize("policy,norm,bias", CASES)
def test_radius_against_the_reference_on_random_systems(policy, norm, bias):
    # a seed fixed by the parameters (str hashes change from process to process)
    rng = np.random.default_rng(zlib.crc32(f"{policy}-{norm}-{bias}".encode()))
    # two contacts cannot spin the object about their line: under wrench balance nearly every
    # 6-D direction has radius 0 there (test_two_contacts_...), so wrench systems have 3-4 arms
    for m in ((2, 3, 4) if policy == "optimal_force" else (3, 4)):
        spec = ss.random_system(rng, m=m, policy=policy, torque_norm=norm, bias=bias)
        case = SpatialCase(spec)
        ref = ss.SpatialReference(case)
        if bias:
            assert case.hold_torque == pytest.approx(ref.norm_at(np.zeros(6)), rel=RTOL, abs=1e-9)
        D = unit(rng, 5)
        r = case.radius(D)
        if case.cannot_hold:
            assert np.all(r == 0)
            continue
        assert_radii(r, [ref.radius(d) for d in D])


# seed 35: a degenerate system (radius 0 on a third of the directions), where the
# certificate fails nearly everywhere and the interior point answers instead
CIRC, MIXED, PYR = ("circular",), ("circular", "pyramid"), ("pyramid",)


@pytest.mark.parametrize("policy,norm,bias,seed,cones", [
    ("optimal_wrench", "l2", False, 32, CIRC), ("optimal_wrench", "l2", True, 30, CIRC),
    ("optimal_force", "l2", True, 32, CIRC), ("optimal_force", "l2_per_robot", False, 33, CIRC),
    ("optimal_wrench", "l2", False, 35, CIRC),
    ("optimal_wrench", "l2", True, 36, MIXED), ("optimal_force", "l2", False, 38, MIXED),
    ("optimal_wrench", "linf", True, 36, CIRC), ("optimal_force", "linf", True, 36, MIXED),
    ("optimal_wrench", "l2_per_robot", False, 37, PYR)])
def test_active_set_path_equals_the_interior_point_and_the_reference(policy, norm, bias, seed,
                                                                     cones):
    """The certified Newton path (programs._active_set) against the interior point on
    every direction and against cvxpy + Clarabel on some: directions along a great circle
    of the 6-D sphere in sample order (neighbours close, cone patterns changing along it)
    and random ones; circular cones, pyramids (linear rows) and linf (linear rows)."""
    rng = np.random.default_rng(seed)
    for _ in range(20):
        case = SpatialCase(ss.random_system(rng, m=3, policy=policy, torque_norm=norm, bias=bias,
                                            cones=cones))
        if not case.cannot_hold:
            break
    a, b = np.linalg.qr(rng.normal(size=(6, 2)))[0].T
    t = np.linspace(0, 2 * np.pi, 240, endpoint=False)
    D = np.vstack([np.cos(t)[:, None] * a + np.sin(t)[:, None] * b, unit(rng, 120)])
    pr = case.programs
    t_fast, _ = pr.exit_t(D, fast=True)
    stats = dict(pr.stats)
    t_ipm, _ = pr.exit_t(D, fast=False)
    if seed != 35:                     # the path is taken, across patterns
        assert stats["certified"] > 0.5 * len(D) and stats["patterns"] >= 2, stats
    with np.errstate(divide="ignore"):
        assert_radii(1.0 / t_fast, 1.0 / t_ipm, rtol=1e-8)
    r = case.radius(D)
    ref = ss.SpatialReference(case)
    k = rng.choice(len(D), 8, replace=False)
    assert_radii(r[k], [ref.radius(d) for d in D[k]])


def test_programs_the_interior_point_leaves_go_to_clarabel():
    """solve_programs: the compiled interior point's optima (the first-exit t*) are
    Clarabel's on the same programs (cvxpy-free: Clarabel called directly), every pair
    it returns is certified, programs it does not converge are taken from its last point
    where that certifies (polished), else solved by Clarabel."""
    rng = np.random.default_rng(40)
    case = SpatialCase(ss.random_system(rng, m=3, policy="optimal_force", bias=True,
                                        cones=("circular",)))
    assert not case.cannot_hold
    pr = case.programs
    D = unit(rng, 40)                   # scaled as exit_t does: t* about 1
    D /= np.linalg.norm(D @ pr.rows.Pd[~pr.rows.force_rows].T, axis=1)[:, None]
    h = D @ pr.rows.Pd.T
    x, z, ok = programs.solve_programs(pr.c, pr.exit_G, h, pr.rows.cones)
    xc, zc, okc = programs.clarabel_batch(pr.c, pr.exit_G, h, pr.rows.cones)
    both = ok & okc
    assert both.sum() >= 30
    np.testing.assert_allclose(x[both, 0], xc[both, 0], rtol=1e-8, atol=1e-12)
    assert programs.certify(pr.c, pr.exit_G, h[ok], x[ok], z[ok], pr.rows.cones,
                            tol=1e-7).all()
    real = conic.solve_conic

    def half(lost):                     # the interior point "fails" on every other program
        def run(*a, **k):
            res = real(*a, **k)
            res.converged[::2] = False
            if lost:                    # ... and its last point is lost
                res.x[::2] = np.nan
            return res
        return run
    try:
        # where it stops short its last point is polished (or certified as it is): here
        # the converged points, so the same optima
        conic.solve_conic = half(False)
        x1, z1, ok1 = programs.solve_programs(pr.c, pr.exit_G, h, pr.rows.cones)
        conic.solve_conic = half(True)
        x2, z2, ok2 = programs.solve_programs(pr.c, pr.exit_G, h, pr.rows.cones)
    finally:
        conic.solve_conic = real
    assert np.array_equal(ok1, ok)
    np.testing.assert_allclose(x1[ok, 0], x[ok, 0], rtol=1e-9)
    assert programs.certify(pr.c, pr.exit_G, h[ok1], x1[ok1], z1[ok1], pr.rows.cones).all()
    # without a point, Clarabel's
    assert np.array_equal(ok2[::2], okc[::2])
    np.testing.assert_allclose(x2[::2][okc[::2], 0], xc[::2][okc[::2], 0], rtol=1e-12)


def test_clarabel_answers_that_fail_the_certificate_are_polished():
    """Clarabel's answers at its tight tolerance can be Solved and still 1e-7 off the
    optimum (degenerate linf vertices, active rows at s ~ 1e-7): on such a system,
    clarabel_solve and clarabel_batch replace an answer that fails the certificate by
    Newton's method on its cone states (programs.polish). The polished optima are the
    active-set path's (exit_t: its own patterns from neighbouring directions, a different
    algorithm) to 1e-9 where raw Clarabel was more than 1e-8 off, and certified."""
    import clarabel
    rng = np.random.default_rng(24)     # three arms, optimal_force, linf, pyramids, bias
    case = SpatialCase(ss.random_system(rng, m=3, policy="optimal_force", torque_norm="linf",
                                        bias=True, cones=("pyramid",)))
    pr = case.programs
    D = unit(rng, 150)
    t_fast, _ = pr.exit_t(D)
    scale = np.linalg.norm(D @ pr.rows.Pd[~pr.rows.force_rows].T, axis=1)
    H = (D / scale[:, None]) @ pr.rows.Pd.T
    c, G, cones = pr.c, pr.exit_G, pr.rows.cones
    P, A, cl = programs._clarabel_data(G, cones)
    raw = np.array([clarabel.DefaultSolver(P, c, A, h, cl, programs._clarabel_settings(
        programs.CLARABEL_TOLS[0])).solve().x[0] for h in H]) * scale
    off = np.abs(raw - t_fast) / t_fast > 1e-8
    assert off.sum() >= 3
    X, Z, ok = programs.clarabel_batch(c, G, H[off], cones)
    cert = programs.certify(c, G, H[off], X, Z, cones)
    assert ok.all() and cert.sum() >= off.sum() - 2
    np.testing.assert_allclose(X[cert, 0] * scale[off][cert], t_fast[off][cert], rtol=1e-9)
    for k in np.flatnonzero(off)[:3]:
        x = programs.clarabel_solve(c, G, H[k], cones)
        assert x[0] * scale[k] == pytest.approx(t_fast[k], rel=1e-9)


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_later_calls_start_from_earlier_solutions(policy):
    """The second call of a case's first exit starts from the first call's solutions (no
    seed where an earlier solved direction is within SEED_DEG) and gives the interior point's
    radii on a fresh case; the first call's radii are unchanged by the history."""
    rng = np.random.default_rng(41)
    spec = ss.random_system(rng, m=3, policy=policy, bias=True, cones=("circular",))
    case = SpatialCase(spec)
    D1 = unit(rng, 400)
    D2 = D1 + 0.01 * rng.normal(size=D1.shape)          # each within ~3 deg of a D1 row
    r1 = case.radius(D1)
    r2 = case.radius(D2)
    stats = dict(case.programs.stats)
    # seeds only for the rows whose D1 neighbour was not kept (solved otherwise)
    assert stats["warm"] >= 300 and stats["seeds"] <= len(D1) - stats["warm"], stats
    assert stats["certified"] > 300, stats
    fresh = SpatialCase(spec).programs
    with np.errstate(divide="ignore"):
        assert_radii(r2, 1.0 / fresh.exit_t(D2, fast=False)[0], rtol=1e-8)
        assert_radii(r1, 1.0 / fresh.exit_t(D1, fast=False)[0], rtol=1e-8)
        assert_radii(case.radius(D1), r1, rtol=1e-8)

def test_panda_pair_against_the_reference():
    """Two Pandas on the x axis: force balance anywhere; wrench balance without spin about
    the contact line (alpha_x = 0, and omega x I0 omega = 0 for omega along z)."""
    rng = np.random.default_rng(7)
    for kw in (dict(policy="optimal_force"),
               dict(policy="optimal_force", gravity=(0, 0, -9.81), velocity=(0.05, 0, 0.1, 0.3, -0.2, 0.4)),
               dict(policy="optimal_force", torque_norm="l2_per_robot", gravity=(0, 0, -9.81)),
               dict(gravity=(0, 0, -9.81), velocity=(0.05, 0, 0.1, 0, 0, 0.4))):
        case = SpatialCase(ss.panda_pair(**kw))
        ref = ss.SpatialReference(case)
        D = unit(rng, 6)
        if case.spec.policy == "optimal_wrench":
            D[:, 3] = 0.0
        assert_radii(case.radius(D), [ref.radius(d) for d in D])
        assert case.hold_torque == pytest.approx(ref.norm_at(np.zeros(6)), rel=RTOL, abs=1e-9)


def test_bench_system_against_the_reference():
    rng = np.random.default_rng(8)
    case = SpatialCase(ss.bench_three(gravity=(0, 0, -9.81)))
    ref = ss.SpatialReference(case)
    D = unit(rng, 6)
    assert_radii(case.radius(D), [ref.radius(d) for d in D])


@pytest.mark.parametrize("bias", [False, True])
def test_min_squeeze_against_the_reference(bias):
    rng = np.random.default_rng(11 + bias)
    spec = ss.three_arms_box(policy="min_squeeze",
                             **(dict(gravity=(0, 0, -9.81), velocity=(0, 0, 0, 0.2, 0, 0.3)) if bias else {}))
    case = SpatialCase(spec)
    ref = ss.SpatialReference(case)
    D = unit(rng, 4)
    r = case.radius(D)
    if not bias:                       # homogeneous: r = 1 / norm(d)
        assert_radii(r, [1.0 / ref.squeeze_norm(d) for d in D])
        return
    # With circular cones the distributions within tie_rtol (1e-9) of the least normal force
    # form a slab of width ~ sqrt(tie_rtol) ~ 3e-5 around a unique least-force point, and both
    # solvers place its edge only to their feasibility tolerance: the tied norm is determined
    # to ~1e-5 (seen: the reference itself gives 0.4809107-0.4809139 for this hold, and is not
    # monotone in tie_rtol over 1e-11..1e-7), so the comparison is to SLAB_RTOL.
    assert case.hold_torque == pytest.approx(ref.squeeze_norm(np.zeros(6)), rel=SLAB_RTOL)
    for d, rr in zip(D, r):            # the exit: inside just before, norm 1 at the point
        assert ref.squeeze_norm(rr * d) == pytest.approx(1.0, rel=SLAB_RTOL)
        assert ref.squeeze_norm(0.98 * rr * d) <= 1.0


@pytest.mark.parametrize("norm", ["l2", "l2_per_robot", "linf"])
def test_biased_min_squeeze_exit_on_random_systems(norm):
    """The biased min_squeeze exit (a root of norm - 1 bracketed by the wrench exit) on
    random three- and four-arm systems with circular and pyramid cones: inside the
    optimal_wrench exit, and against the reference's norms along the ray: the point is on
    the budget (or at the wrench exit, which ends every distribution within it), and the
    ray is inside before it."""
    rng = np.random.default_rng({"l2": 1, "l2_per_robot": 2, "linf": 3}[norm])
    for m in (3, 4):
        spec = ss.random_system(rng, m=m, policy="min_squeeze", torque_norm=norm, bias=True)
        case = SpatialCase(spec)
        if case.cannot_hold:
            continue
        D = unit(rng, 3)
        r = case.radius(D)
        rw = SpatialCase(replace(spec, policy="optimal_wrench")).radius(D)
        assert np.all(r <= rw * (1 + 1e-7) + 1e-9)
        ref = ss.SpatialReference(case)
        for d, rr, rrw in zip(D, r, rw):
            assert np.isfinite(rr) and rr > 0
            on = ref.squeeze_norm(rr * d)
            assert on == pytest.approx(1.0, rel=SLAB_RTOL) or rr == pytest.approx(rrw, rel=1e-6)
            assert ref.squeeze_norm(0.98 * rr * d) <= 1.0 + SLAB_RTOL


def test_pyramid_inside_the_circular_cone():
    rng = np.random.default_rng(5)
    for bias in (False, True):
        circ = ss.random_system(np.random.default_rng(9), m=3, bias=bias, cones=("circular",))
        pyr = replace(circ, robots=tuple(replace(r, cone="pyramid", pyramid_k=4) for r in circ.robots))
        D = unit(rng, 40)
        rc, rp = SpatialCase(circ).radius(D), SpatialCase(pyr).radius(D)
        assert np.all(rp <= rc * (1 + 1e-7) + 1e-9)
        assert np.any(rp < rc * (1 - 1e-3))


@pytest.mark.parametrize("bias", [False, True])
def test_containment_force_wrench_squeeze(bias):
    rng = np.random.default_rng(21)
    kw = dict(gravity=(0, 0, -9.81)) if bias else {}
    D = unit(rng, 12)
    r = {p: SpatialCase(ss.three_arms_box(policy=p, **kw)).radius(D)
         for p in ("optimal_force", "optimal_wrench", "min_squeeze")}
    tol = 1e-7
    assert np.all(r["optimal_force"] >= r["optimal_wrench"] * (1 - tol))
    assert np.all(r["optimal_wrench"] >= r["min_squeeze"] * (1 - tol))


def test_two_contacts_on_a_line_through_the_mass_centre_cannot_spin_about_it():
    spec = ss.two_arms_squeeze()           # contacts at (-0.1, 0, 0) and (0.1, 0, 0)
    case = SpatialCase(spec)
    spin = np.array([[0, 0, 0, 1.0, 0, 0], [0, 0, 0, -1.0, 0, 0], [0.3, 0.1, 0, 1.0, 0, 0]])
    assert np.all(case.radius(spin) == 0)
    # no interior in 6-D: random directions have radius 0 ...
    rng = np.random.default_rng(2)
    assert np.all(case.radius(unit(rng, 20)) == 0)
    # ... but accelerations without spin about the line are reachable
    assert np.all(case.radius([[1.0, 0, 0, 0, 0, 0], [0, 0.5, 0, 0, 0, 1.0]]) > 0)
    # force balance ignores moments: it can
    assert np.all(SpatialCase(replace(spec, policy="optimal_force")).radius(spin) > 0)
    # the angular set lies in the plane alpha_x = 0: its volume is 0, not the positive
    # number a quadrature grid with nodes on that plane would give
    assert case.summary(volume=True)["volume_angular"] == 0


def test_homogeneity_and_direction_checks():
    case = SpatialCase(ss.three_arms_box())
    d = unit(np.random.default_rng(1), 5)
    assert np.allclose(case.radius(3.0 * d), case.radius(d) / 3.0, rtol=1e-9)
    with pytest.raises(ValueError, match=r"\(N, 6\)"):
        case.radius([[1.0, 0.0, 0.0]])
    with pytest.raises(ValueError, match="finite"):
        case.radius([[np.nan, 0, 0, 0, 0, 1.0]])


def test_cannot_hold():
    spec = ss.three_arms_box(gravity=(0, 0, -9.81), mass=200.0)
    case = SpatialCase(spec)
    assert case.cannot_hold and case.hold_torque > 1
    assert np.all(case.radius(unit(np.random.default_rng(0), 4)) == 0)
    s = case.summary(volume=True)
    assert s["area"] == 0 and s["volume_linear"] == 0 and s["volume_angular"] == 0


def test_boundary_balances_the_object_at_the_exit_point():
    spec = ss.three_arms_box(gravity=(0, 0, -9.81), velocity=(0, 0, 0, 0.2, -0.1, 0.3))
    case = SpatialCase(spec)
    D = unit(np.random.default_rng(4), 6)
    b = case.boundary(D)
    assert np.allclose(b.radius, case.radius(D))
    I0 = np.asarray(spec.object_inertia)
    om = np.asarray(spec.object_velocity[3:])
    for k in range(len(D)):
        f = b.forces[k].reshape(-1, 3)
        u = b.point[k]
        assert np.allclose(f.sum(0), spec.object_mass * (u[:3] - np.asarray(spec.gravity)), atol=1e-6)
        mom = sum(np.cross(r.point, fi) for r, fi in zip(spec.robots, f))
        assert np.allclose(mom, I0 @ u[3:] + np.cross(om, I0 @ om), atol=1e-6)
        assert np.linalg.norm(b.torques[k]) == pytest.approx(1.0, rel=1e-6)   # on the boundary
        normals = [np.asarray(r.normal) / np.linalg.norm(r.normal) for r in spec.robots]
        assert b.internal[k] == pytest.approx(sum(n @ fi for n, fi in zip(normals, f)))
    assert set(b.region) == {"spatial"} and set(b.klass) == {"exact"}


def test_area_and_volumes_against_plain_quadrature():
    case = SpatialCase(ss.three_arms_box())
    s = case.summary(volume=True)
    t = 2 * np.pi * np.arange(4000) / 4000
    d = np.zeros((t.size, 6))
    d[:, 0], d[:, 1] = np.cos(t), np.sin(t)
    area = 0.5 * np.mean(case.radius(d) ** 2) * 2 * np.pi      # periodic trapezoid
    assert s["area"] == pytest.approx(area, rel=1e-4)
    f = fibonacci(6000)
    for key, half in (("volume_linear", slice(0, 3)), ("volume_angular", slice(3, 6))):
        d = np.zeros((len(f), 6))
        d[:, half] = f
        vol = 4 * np.pi / 3 * np.mean(case.radius(d) ** 3)
        assert s[key] == pytest.approx(vol, rel=1e-2)
        assert 0 <= s[key + "_error"] < 1e-2 * s[key]
    assert s["volume"] is None and s["alpha_max"] == pytest.approx(case.radius([[0, 0, 0, 0, 0, 1.0]])[0])
    assert s["r_min"] <= s["r_max"]
    assert "area=" in repr(case) and "volume_linear=" in repr(case)
    assert case.pieces() == []


def test_linf_boundary_torques_are_on_the_budget():
    """Under linf the boundary's torques (each redundant arm's null-space motion by the exact
    minimax of system.chebyshev) have max |w_j| = 1 at the exit point: the Panda's 7 x 4
    null-space map has entries ~1e-2, whose vertex systems an absolute determinant threshold
    once dropped (a torque of 1.0044 was stored)."""
    case = SpatialCase(ss.bench_three(torque_norm="linf", gravity=(0, 0, -9.81)))
    D = unit(np.random.default_rng(4), 8)
    b = case.boundary(D)
    assert np.all(b.radius > 0)
    np.testing.assert_allclose(np.max(np.abs(b.torques), axis=1), 1.0, rtol=1e-6)


def test_biased_min_squeeze_area_against_plain_quadrature():
    """The area of a biased min_squeeze section (quadrature tolerance SQUEEZE_AREA_RTOL: its
    exit is determined to ~1e-5) against the periodic trapezoid of 2000 radii."""
    spec = ss.two_arms_squeeze(policy="min_squeeze", gravity=(0, 0, -9.81),
                               velocity=(0, 0, 0, 0.2, 0, 0.3))
    case = SpatialCase(spec)
    s = case.summary(volume=False)
    t = 2 * np.pi * np.arange(2000) / 2000
    d = np.zeros((t.size, 6))
    d[:, 0], d[:, 1] = np.cos(t), np.sin(t)
    area = 0.5 * np.mean(case.radius(d) ** 2) * 2 * np.pi
    assert s["area"] == pytest.approx(area, rel=1e-4)
    assert 0 <= s["area_error"] <= 1e-5 * s["area"]


def test_sphere_levels_exact_for_polynomials_and_nested():
    # closed forms: int x^2 = 4 pi / 3, int z^4 = 4 pi / 5, int x^2 y^2 z^2 = 4 pi / 105,
    # and odd monomials vanish
    seen = []

    def f(d):
        seen.append(d.copy())
        x, y, z = d.T
        return 1.0 + 3 * x ** 2 + 5 * z ** 4 + 105 * (x * y * z) ** 2 + x * z ** 3 + y ** 3
    exact = 4 * np.pi * (1 + 1 + 1 + 1)
    out = list(sphere_levels(f, max_points=10_000))
    assert [k for k, _, _ in out] == [0, 1, 2, 3]
    for _, _, val in out:
        assert val == pytest.approx(exact, rel=1e-12)
    allpts = np.vstack(seen)
    assert len(allpts) == out[-1][1]                      # every node evaluated once only
    assert len(np.unique(np.round(allpts, 12), axis=0)) == len(allpts)
    assert np.allclose(np.linalg.norm(allpts, axis=1), 1.0)
    # a kinked integrand converges to the closed form: int |z| = 2 pi
    vals = [v for _, _, v in sphere_levels(lambda d: np.abs(d[:, 2]), max_points=40_000)]
    assert abs(vals[-1] - 2 * np.pi) < abs(vals[0] - 2 * np.pi) and vals[-1] == pytest.approx(2 * np.pi, rel=1e-3)


def test_scene_and_dispatch():
    spec = ss.three_arms_box()
    case = build_case(spec)
    assert isinstance(case, SpatialCase)
    sc = case.scene()
    assert np.allclose([rb.joints[-1] for rb in sc.robots], [r.point for r in spec.robots], atol=1e-12)
    assert [rb.joints.shape for rb in sc.robots] == [(5, 3), (6, 3), (5, 3)]
    # the URDFs put joint 1 at 0.05 m above the base origin (the base is not rotated here)
    assert np.allclose(sc.robots[0].joints[1] - sc.robots[0].joints[0], [0, 0, 0.05])
    assert [rb.cone for rb in sc.robots] == ["circular"] * 3
    rb = sc.robots[0]
    assert rb.edges.shape == (24, 3)
    assert np.allclose(np.arccos(rb.edges @ rb.normal), np.arctan(0.5))


def test_to_dict_carries_no_urdf_text():
    spec = ss.three_arms_box(gravity=(0, 0, -9.81))
    d = spec.to_dict()
    assert d["space"] == "spatial" and "urdf_xml" not in str(d.keys())
    assert all("urdf_xml" not in r and r["urdf_sha256"] for r in d["robots"])
    assert d["robots"][0]["contact"]["cone"] == "circular"
    pyr = replace(spec.robots[0], cone="pyramid", pyramid_k=5)
    assert pyr.to_dict()["contact"]["cone"] == {"pyramid": 5}


@settings(max_examples=6, deadline=None)
@given(g=st.lists(st.floats(-12.0, 12.0), min_size=3, max_size=3),
       twist=st.lists(st.floats(-0.6, 0.6), min_size=6, max_size=6),
       seed=st.integers(0, 2 ** 16))
def test_random_gravity_and_twist_against_the_reference(g, twist, seed):
    spec = ss.three_arms_box(gravity=tuple(g), velocity=tuple(twist))
    case = SpatialCase(spec)
    ref = ss.SpatialReference(case)
    assert case.hold_torque == pytest.approx(ref.norm_at(np.zeros(6)), rel=RTOL, abs=1e-9)
    D = unit(np.random.default_rng(seed), 2)
    r = case.radius(D)
    if case.cannot_hold:
        assert np.all(r == 0)
    else:
        assert_radii(r, [ref.radius(d) for d in D])


@pytest.mark.parametrize("eps", [0.0, 1.0, 2.0])
def test_source_pool_candidates_are_the_nearest_rows(monkeypatch, eps):
    """SourcePool.candidates through a sequence of calls of mixed sizes (so both the
    rebuilt tree and the direct comparison with the rows after it serve, and the oldest
    rows drop past WARM_MAX) against brute force over the pool's rows: no row is its own
    candidate, nearest first; with eps 0 the k nearest distances exactly, with eps the
    i-th within a factor 1 + eps of the true i-th (cKDTree's guarantee for each)."""
    monkeypatch.setattr(programs, "NEIGHBOUR_EPS", eps)
    monkeypatch.setattr(programs, "WARM_MAX", 900)
    rng = np.random.default_rng(3)
    pool = programs.SourcePool(4, 7, 2)
    k = 6
    for n in (300, 5, 40, 1, 200, 8, 500, 3, 64):
        first = pool.append(unit(rng, n))
        assert pool.size <= 900 and first == pool.size - n
        dist, rows = pool.candidates(first, k)
        assert dist.shape == rows.shape == (n, k)
        Q, P = pool.D[first:pool.size], pool.D[:pool.size]
        true = np.linalg.norm(Q[:, None, :] - P[None, :, :], axis=2)
        true[np.arange(n), first + np.arange(n)] = np.inf
        ref = np.sort(true, axis=1)[:, :k]
        fin = rows >= 0
        assert np.all(rows[fin] != (first + np.arange(n))[:, None].repeat(k, 1)[fin])
        np.testing.assert_allclose(dist[fin], np.take_along_axis(true, np.maximum(rows, 0), 1)[fin],
                                   atol=1e-7)
        assert np.all(np.diff(dist, axis=1)[np.isfinite(dist[:, 1:])] >= -1e-12)
        assert np.array_equal(fin, np.isfinite(ref))
        if eps == 0.0:
            np.testing.assert_allclose(dist[fin], ref[fin], atol=1e-7)
        else:
            assert np.all(dist[fin] <= (1 + eps) * ref[fin] + 1e-7)


def test_source_metric_is_the_floored_torque_metric():
    """programs.source_metric: W upper triangular with W^T W = T^T T + (METRIC_FLOOR
    ||T||_2)^2 I (so ||W d|| follows the torque rows, and W is regular where T is not);
    the identity without torque rows."""
    rng = np.random.default_rng(8)
    for T in (rng.normal(size=(9, 6)) * np.r_[1.0, 1.0, 1.0, 1e-2, 1e-2, 1e-3],
              rng.normal(size=(3, 2)) @ rng.normal(size=(2, 6))):       # rank 2
        W = programs.source_metric(T)
        assert W.shape == (6, 6) and np.allclose(np.tril(W, -1), 0.0)
        floor = programs.METRIC_FLOOR * np.linalg.svd(T, compute_uv=False)[0]
        np.testing.assert_allclose(W.T @ W, T.T @ T + floor ** 2 * np.eye(6),
                                   atol=1e-12 * np.abs(T.T @ T).max())
        assert np.linalg.svd(W, compute_uv=False)[-1] >= 0.99 * floor
    assert np.array_equal(programs.source_metric(np.zeros((0, 6))), np.eye(6))


def test_start_scale_solves_the_nearest_multiple_of_the_source():
    """The continuation's start factor (conic_kernels._start_scale): for h = a h_p + e with
    e orthogonal to h_p it is a, and a times the source's solution at h_p solves the program
    of a h_p (Clarabel on both: the first-exit programs are homogeneous in h); where h.h_p
    <= 0, or without the pool's h, the old factor."""
    from pipeline.mechanics import conic_kernels as kern
    rng = np.random.default_rng(12)
    spec = ss.random_system(rng, m=3, policy="optimal_force", cones=("circular",))
    pr = SpatialCase(spec).programs
    for d in unit(rng, 50):               # a direction with an exit (a solvable program)
        hp = pr.rows.Pd @ d
        xp = programs.clarabel_solve(pr.c, pr.exit_G, hp, pr.rows.cones)
        if xp is not None and np.isfinite(xp[0]) and xp[0] > 0:
            break
    e = rng.normal(size=hp.size)
    e -= (e @ hp) / (hp @ hp) * hp
    PH = np.vstack([np.zeros_like(hp), hp])
    for a in (0.3, 1.0, 2.5):
        assert kern._start_scale(a * hp + 0.1 * e, PH, 1, 7.0) == pytest.approx(a, rel=1e-12)
    assert kern._start_scale(-hp + e, PH, 1, 7.0) == 7.0
    assert kern._start_scale(hp, PH[:0], 1, 7.0) == 7.0
    xa = programs.clarabel_solve(pr.c, pr.exit_G, 2.5 * hp, pr.rows.cones)
    assert xp[0] > 0 and xa is not None
    np.testing.assert_allclose(xa[0], 2.5 * xp[0], rtol=1e-6)


@pytest.mark.parametrize("m", [1, 4, 39, 44])
def test_distinct_state_rows_like_numpy_unique(m):
    """programs._distinct_rows (base-3 codes up to 39 states) against np.unique over rows."""
    rng = np.random.default_rng(m)
    S = rng.integers(0, 3, (3000, m))
    S[::3] = S[0]
    S[1::7] = 2
    assert programs._distinct_rows(S) == np.unique(S, axis=0).shape[0]


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), m=st.integers(2, 4),
       policy=st.sampled_from(["optimal_force", "optimal_wrench"]),
       norm=st.sampled_from(["l2", "l2_per_robot", "linf"]),
       cones=st.sampled_from([("circular",), ("pyramid",), ("circular", "pyramid")]),
       bias=st.booleans())
# the interior point's side off by 1.5e-7 (Clarabel's loose retry) and 1.8e-8 (Clarabel's
# uncertified Solved, where the interior point's own last point certified)
@example(seed=4, m=4, policy="optimal_force", norm="l2_per_robot", cones=("pyramid",),
         bias=True)
@example(seed=1578, m=4, policy="optimal_force", norm="linf", cones=("circular", "pyramid"),
         bias=False)
def test_active_set_path_equals_the_interior_point_on_random_systems(seed, m, policy, norm,
                                                                      cones, bias):
    """On random systems of 2-4 arms with any cones and torque norm: the first exits of the
    active-set path (three calls: a great circle in sample order, random directions, then
    the circle again shifted, so the later calls start from the kept sources) equal the
    interior point's on every direction (a different algorithm: no pattern, no start)."""
    rng = np.random.default_rng(seed)
    case = SpatialCase(ss.random_system(rng, m=m, policy=policy, torque_norm=norm, bias=bias,
                                        cones=cones))
    if case.cannot_hold:
        return
    a, b = np.linalg.qr(rng.normal(size=(6, 2)))[0].T
    t = np.linspace(0, 2 * np.pi, 120, endpoint=False)
    calls = [np.cos(t)[:, None] * a + np.sin(t)[:, None] * b, unit(rng, 80),
             np.cos(t + 0.013)[:, None] * a + np.sin(t + 0.013)[:, None] * b]
    pr = case.programs
    for D in calls:
        t_fast, _ = pr.exit_t(D, fast=True)
        t_ipm, _ = pr.exit_t(D, fast=False)
        with np.errstate(divide="ignore"):
            assert_radii(1.0 / t_fast, 1.0 / t_ipm, rtol=1e-8)


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_newton_cone_switches_reach_clarabels_optimum(policy):
    """conic_kernels.pattern_newton_one's cone switches (a boundary cone whose damped steps
    stall at its apex becomes apex; a converged point that contradicts its pattern changes
    the cone it points to), as the continuation uses them: each direction starts from its
    nearest neighbour's solution and cone states, the neighbours solved by Clarabel directly.
    Some runs switch and certify, some certify only with the switches, and every certified
    run (with or without) has Clarabel's optimum t* on its own program."""
    from pipeline.mechanics import conic_kernels as ck
    rng = np.random.default_rng(3)
    case = SpatialCase(ss.bench_three(gravity=(0, 0, -9.81), policy=policy))
    pr, cones = case.programs, case.programs.rows.cones
    D = unit(rng, 500)
    scale = 1.0 / np.linalg.norm(D @ pr.rows.Pd[~pr.rows.force_rows].T, axis=1)
    H = (D * scale[:, None]) @ pr.rows.Pd.T              # exit_t's scaled programs
    G, c = pr.exit_G, pr.c
    X, Z, ok = programs.clarabel_batch(c, G, H, cones)
    assert ok.mean() > 0.9                                 # (the others left out)
    D, H, X, Z, scale = D[ok], H[ok], X[ok], Z[ok], scale[ok]
    cd = programs._cone_data(G, cones)
    l, heads, qs = cones.l, cd["heads"], cd["qs"]
    nq = l + len(qs)
    dist = D @ D.T
    np.fill_diagonal(dist, -np.inf)
    nearest = dist.argmax(axis=1)
    fwork, piv = ck.newton_work(G, l, qs)
    counts = dict(switched=0, only_with=0, certified=0)
    for k, p in enumerate(nearest):
        st0 = np.empty(nq, np.int64)
        ck.cone_states_one(l, heads, H[p] - G @ X[p], Z[p], programs.STATE_RATIO, st0)
        xs = X[p] * scale[k] / scale[p]
        cert = []
        for sw in (0, programs.APEX_SWITCHES):
            xo, zo, so = np.zeros(G.shape[1]), np.zeros(G.shape[0]), np.empty(nq, np.int64)
            run = ck.pattern_newton_one(
                c, G, cd["GG"], H[k], xs, Z[p], l, heads, qs, st0, programs.NEWTON_STEPS,
                programs.NEWTON_ATOL, programs.NEWTON_STEP_RTOL, programs.NEWTON_STALL, sw,
                xo, zo, so, fwork, piv)
            good = bool(run and xo[0] >= 1e-2 and ck.certify_one(c, G, H[k], xo, zo, l, heads,
                                                               qs, programs.CERT_TOL))
            cert.append(good)
            if good:
                counts["certified"] += 1
                assert xo[0] == pytest.approx(X[k, 0], rel=1e-8)
                if sw and not np.array_equal(so, st0):
                    counts["switched"] += 1
        counts["only_with"] += cert == [False, True]
    assert counts["switched"] >= 5 and counts["only_with"] >= 5, counts


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_crossover_reaches_clarabels_optimum(policy, monkeypatch):
    """The continuation's crossover (programs.CROSS_ITER interior-point steps, then Newton on
    the cone states read off that point, the interior point on where it does not certify):
    with no candidate's pattern tried (ATTEMPTS 0) every direction takes it; some certify
    by its Newton, and every radius is Clarabel's on the same program (cvxpy-free: Clarabel
    called directly)."""
    rng = np.random.default_rng(12)
    case = SpatialCase(ss.bench_three(gravity=(0, 0, -9.81), policy=policy))
    pr = case.programs
    D = unit(rng, 200)
    monkeypatch.setattr(programs, "ATTEMPTS", 0)
    t, _ = pr.exit_t(D)
    stats = dict(pr.stats)
    assert stats["certified"] == 0 and stats["crossover"] >= 50, stats
    scale = 1.0 / np.linalg.norm(D @ pr.rows.Pd[~pr.rows.force_rows].T, axis=1)
    X, _, ok = programs.clarabel_batch(pr.c, pr.exit_G, (D * scale[:, None]) @ pr.rows.Pd.T,
                                       pr.rows.cones)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(t[ok], X[ok, 0] / scale[ok], rtol=1e-8)


@pytest.mark.parametrize("norm", ["l2", "linf"])
def test_warm_started_squeeze_exit_against_cold_solves_and_the_reference(norm, monkeypatch):
    """min_squeeze with bias solves each root step's two programs from the same ray's last
    solutions (Newton on their cone-state pattern, the polish, certified; case.WARM_SQUEEZE):
    along random rays of random biased three- and four-arm systems its norms are those of
    the cold solves and of the reference (cvxpy + Clarabel), and its exits those of the cold
    root search and on the reference's budget."""
    from pipeline.mechanics.spatial import case as case_mod
    rng = np.random.default_rng({"l2": 21, "linf": 22}[norm])
    done, newton = 0, 0
    while done < 2:
        spec = ss.random_system(rng, m=3 + done, policy="min_squeeze", torque_norm=norm, bias=True)
        case = SpatialCase(spec)
        if case.cannot_hold:
            continue
        done += 1
        pr = case.programs
        ref = ss.SpatialReference(case)
        D = unit(rng, 3)
        # the norms along each ray, warm from the point before (as the root steps are)
        store = pr.warm_starts(D.shape[0])
        rows = np.arange(D.shape[0])
        for s in (0.3, 0.6, 0.65, 0.651):
            U = s * D
            warm, _ = pr.squeeze_norm(U, warm=(store, rows))
            cold, _ = pr.squeeze_norm(U)
            assert np.allclose(warm, cold, rtol=SLAB_RTOL, atol=0)
            for u, w in zip(U, warm):
                assert w == pytest.approx(ref.squeeze_norm(u), rel=SLAB_RTOL)
        newton += pr.stats_warm["tied"]["newton"] + pr.stats_warm["least"]["newton"]
        r = case.radius(D)
        monkeypatch.setattr(case_mod, "WARM_SQUEEZE", False)
        r_cold = SpatialCase(spec).radius(D)
        monkeypatch.setattr(case_mod, "WARM_SQUEEZE", True)
        assert np.allclose(r, r_cold, rtol=SLAB_RTOL, atol=0)
        rw = SpatialCase(replace(spec, policy="optimal_wrench")).radius(D)
        for d, rr, rrw in zip(D, r, rw):
            on = ref.squeeze_norm(rr * d)
            assert on == pytest.approx(1.0, rel=SLAB_RTOL) or rr == pytest.approx(rrw, rel=1e-6)
            assert ref.squeeze_norm(0.98 * rr * d) <= 1.0 + SLAB_RTOL
    assert newton > 0                   # the warm path ran (not only its fallbacks)
