"""Areas and volumes (sets.py, case.area/volume/pieces) against closed-form ellipse sectors and
ellipsoid wedges built from hand force maps of case I, and against scipy quadrature of the
radial function."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.integrate
import scipy.spatial
import systems as S

from pipeline.mechanics.case import Case
from pipeline.mechanics.selection import quad_coeffs
from pipeline.mechanics.sets import ellipsoid_volume_by_meridians, sphere_integral


def case_I_torque_map(spec, Phi):
    """W (4, 3) with w = W u for the linear force map F = Phi u, from the textbook M, J."""
    T, Sm = [], np.zeros((4, 4))
    for i, r in enumerate(spec.robots):
        q1, q2 = np.deg2rad(r.q_deg)
        M = S.mass_matrix_2link(1.0, 1.0, 1.0, 0.5, 0.5, 1 / 12, 1 / 12, q2)
        J = S.jacobian_2link(1.0, 1.0, q1, q2)
        B = np.array([[1.0, 0.0, -r.point[1]], [0.0, 1.0, r.point[0]]])
        T.append(M @ np.linalg.solve(J, B))
        Sm[2 * i:2 * i + 2, 2 * i:2 * i + 2] = J.T
    return np.vstack(T) + Sm @ Phi


def rows(*r):
    """Force map Phi (4, 3) from rows written in terms of (Qx, Qy) = (ax, ay) (m0 = 1)."""
    return np.array([[a, b, 0.0] for a, b in r])


def case_I_pieces(mu1, mu2, policy):
    """[(start_deg, end_deg, Phi)] of case I for the paper policies (m0 = 1)."""
    a1, a2 = np.rad2deg(np.arctan(mu1)), np.rad2deg(np.arctan(mu2))
    A1 = rows((1, 0), (0, 1), (0, 0), (0, 0))
    A2 = rows((0, 0), (0, 0), (1, 0), (0, 1))
    if policy == "class_B":
        P1u = rows((0, 1 / mu1), (0, 1), (1, -1 / mu1), (0, 0))     # f1 = (Qy/mu1, Qy), f2 = (Qx - Qy/mu1, 0)
        P2u = rows((1, 1 / mu2), (0, 0), (0, -1 / mu2), (0, 1))     # f1 = (Qx + Qy/mu2, 0), f2 = (-Qy/mu2, Qy)
        P2l = rows((1, -1 / mu2), (0, 0), (0, 1 / mu2), (0, 1))
        P1l = rows((0, -1 / mu1), (0, 1), (1, 1 / mu1), (0, 0))
        return [(-a1, a1, A1), (a1, 90, P1u), (90, 180 - a2, P2u), (180 - a2, 180 + a2, A2),
                (180 + a2, 270, P2l), (270, 360 - a1, P1l)]
    s = mu1 + mu2
    # upper: f1 = k1 (1, mu1), f2 = k2 (-1, mu2), k1 = (Qy + mu2 Qx)/s, k2 = (Qy - mu1 Qx)/s
    k1u, k2u = np.array([mu2, 1]) / s, np.array([-mu1, 1]) / s
    Cu = np.array([[*k1u, 0], [*(mu1 * k1u), 0], [*(-k2u), 0], [*(mu2 * k2u), 0]])
    k1l, k2l = np.array([mu2, -1]) / s, np.array([-mu1, -1]) / s
    Cl = np.array([[*k1l, 0], [*(-mu1 * k1l), 0], [*(-k2l), 0], [*(-mu2 * k2l), 0]])
    return [(-a1, a1, A1), (a1, 180 - a2, Cu), (180 - a2, 180 + a2, A2), (180 + a2, 360 - a1, Cl)]


def sector_area(Q2, t0, t1):
    """1/2 int_{t0}^{t1} dt / (v^T Q2 v), v = (cos t, sin t): (phi(t1) - phi(t0)) / (2 sqrt(det Q2)),
    phi the continuous angle of (sqrt(D) cos t, c sin t + b cos t)."""
    a, b, c = Q2[0, 0], Q2[0, 1], Q2[1, 1]
    D = a * c - b * b
    ts = np.linspace(t0, t1, int(np.ceil((t1 - t0) / (np.pi / 4))) + 1)
    z = np.sqrt(D) * np.cos(ts) + 1j * (c * np.sin(ts) + b * np.cos(ts))
    dphi = np.sum(np.angle(z[1:] / z[:-1]))
    return dphi / (2 * np.sqrt(D))


def wedge_volume(Q, t0, t1):
    """1/3 int over the wedge t in [t0, t1] of the sphere of (d^T Q d)^(-3/2): integrating the
    latitude in closed form (x = tan p) gives 2 sqrt(C) / (C v^T Schur v), so the wedge volume is
    (2 / (3 sqrt(C))) * int dt / (v^T Schur v) = (4 / (3 sqrt C)) * sector_area(Schur)."""
    C = Q[2, 2]
    q = Q[:2, 2]
    schur = Q[:2, :2] - np.outer(q, q) / C
    return 4.0 / (3.0 * np.sqrt(C)) * sector_area(schur, t0, t1)


CASES = [(0.5, 0.5, "class_B"), (0.3, 0.7, "class_B"), (0.5, 0.5, "class_C"), (0.1, 0.9, "class_C")]


@pytest.mark.parametrize("mu1,mu2,policy", CASES)
def test_case_I_area_closed_form_sectors(mu1, mu2, policy):
    spec = S.case_I_spec(mu1, mu2, policy)
    case = Case(spec)
    hand = case_I_pieces(mu1, mu2, policy)
    total = 0.0
    want = []
    for t0, t1, Phi in hand:
        W = case_I_torque_map(spec, Phi)
        Q = W.T @ W
        a = sector_area(Q[:2, :2], np.deg2rad(t0), np.deg2rad(t1))
        total += a
        want.append((t0, t1, a, np.pi / np.sqrt(np.linalg.det(Q[:2, :2])),
                     4 * np.pi / 3 / np.sqrt(np.linalg.det(Q))))
    assert case.area() == pytest.approx(total, rel=1e-11)
    got = case.pieces()
    # class B pieces = the six regions; class C: the four classes (P regions of one half merge? no:
    # a piece also keeps one region, so the class-C halves split at 90/270)
    if policy == "class_C":
        split = []
        for t0, t1, a, ea, ev in want:
            if t0 < 90 < t1 or t0 < 270 < t1:
                mid = 90 if t0 < 90 < t1 else 270
                Phi = [h for h in hand if h[0] == t0][0][2]
                Q = (lambda W: W.T @ W)(case_I_torque_map(spec, Phi))
                for lo, hi in ((t0, mid), (mid, t1)):
                    split.append((lo, hi, sector_area(Q[:2, :2], np.deg2rad(lo), np.deg2rad(hi)), ea, ev))
            else:
                split.append((t0, t1, a, ea, ev))
        want = split
    assert len(got) == len(want)
    k = int(np.argmin([abs(((p.theta_start_deg - want[0][0] + 180) % 360) - 180) for p in got]))
    got = got[k:] + got[:k]
    for p, (t0, t1, a, ea, ev) in zip(got, want):
        assert abs(((p.theta_start_deg - t0 + 180) % 360) - 180) < 1e-9
        assert p.theta_end_deg - p.theta_start_deg == pytest.approx(t1 - t0, abs=1e-9)
        assert p.area == pytest.approx(a, rel=1e-10)
        assert p.ellipse_area == pytest.approx(ea, rel=1e-10)
        assert p.ellipsoid_volume == pytest.approx(ev, rel=1e-10)


@pytest.mark.parametrize("mu1,mu2,policy", [(0.5, 0.5, "class_B"), (0.1, 0.9, "class_C")])
def test_case_I_volume_closed_form_wedges(mu1, mu2, policy):
    """Each region's force map depends only on the direction of (ax, ay), so the volume is the
    sum of closed-form ellipsoid wedges."""
    spec = S.case_I_spec(mu1, mu2, policy)
    V = 0.0
    for t0, t1, Phi in case_I_pieces(mu1, mu2, policy):
        W = case_I_torque_map(spec, Phi)
        V += wedge_volume(W.T @ W, np.deg2rad(t0), np.deg2rad(t1))
    assert Case(spec).volume() == pytest.approx(V, rel=1e-4)


def test_wedge_formula_full_turn_is_ellipsoid_volume():
    # sanity of the reference itself: a full turn gives 4 pi / (3 sqrt det Q)
    rng = np.random.default_rng(0)
    A = rng.normal(size=(5, 3))
    Q = A.T @ A
    assert wedge_volume(Q, 0.3, 0.3 + 2 * np.pi) == pytest.approx(4 * np.pi / 3 / np.sqrt(np.linalg.det(Q)), rel=1e-12)
    assert sector_area(Q[:2, :2], -1.0, -1.0 + 2 * np.pi) == pytest.approx(np.pi / np.sqrt(np.linalg.det(Q[:2, :2])),
                                                                          rel=1e-12)


def feasibility_jumps(case, n=7200):
    """Angles (rad) where r jumps between 0 and > 0 (the edge of the feasible force directions,
    where r is discontinuous), located by bisection on the predicate r > 0."""
    planar = lambda t: np.column_stack([np.cos(t), np.sin(t), np.zeros_like(t)])
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pos = case.radius(planar(t)) > 0
    k = np.flatnonzero(pos != np.roll(pos, -1))
    lo, hi = t[k], t[k] + 2 * np.pi / n
    p_lo = pos[k]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        same = (case.radius(planar(mid)) > 0) == p_lo
        lo, hi = np.where(same, mid, lo), np.where(same, hi, mid)
    return 0.5 * (lo + hi)


def quad_area(case, breaks_deg):
    """scipy quad of 1/2 r^2 between the given breaks and the independently located jumps."""
    f = lambda t: 0.5 * case.radius(np.array([[np.cos(t), np.sin(t), 0.0]]))[0] ** 2
    b = np.concatenate([np.deg2rad(breaks_deg), feasibility_jumps(case)])
    b = np.unique(np.round(np.mod(b, 2 * np.pi), 14))
    b = np.append(b, b[0] + 2 * np.pi)
    return sum(scipy.integrate.quad(f, lo, hi, epsabs=0, epsrel=1e-11, limit=200)[0] for lo, hi in zip(b[:-1], b[1:]))


@pytest.mark.parametrize("make", [
    lambda: S.case_III_spec(policy="class_B"),
    lambda: S.case_III_spec(policy="class_B", class_b_squeeze="normal"),
    lambda: S.case_II_spec(0.1, 0.9, policy="class_C"),
    lambda: S.case_III_spec(policy="optimal_wrench"),
    lambda: S.case_II_spec(policy="optimal_force"),
    lambda: S.case_III_spec(policy="min_squeeze"),
    lambda: S.random_spec(np.random.default_rng(2), m=2, policy="class_C"),
])
def test_area_against_scipy_quad(make):
    case = Case(make())
    pieces = case.pieces()
    breaks = [p.theta_start_deg for p in pieces]
    ref = quad_area(case, breaks)
    assert case.area() == pytest.approx(ref, rel=1e-8)
    assert sum(p.area for p in pieces) == pytest.approx(case.area(), rel=1e-12)
    # pieces tile the circle, in increasing angle
    assert sum(p.theta_end_deg - p.theta_start_deg for p in pieces) == pytest.approx(360.0, abs=1e-9)
    for p, nxt in zip(pieces, pieces[1:] + pieces[:1]):
        assert abs(((p.theta_end_deg - nxt.theta_start_deg + 180) % 360) - 180) < 1e-7


def midpoint_sphere(nt: int, npp: int) -> tuple[np.ndarray, np.ndarray]:
    """Directions (nt npp, 3) and weights of the midpoint rule in (longitude t, latitude p)
    on the unit sphere: sum w f(d) ~ integral of f dOmega, w = cos p dt dp."""
    t = (np.arange(nt) + 0.5) * 2 * np.pi / nt
    p = -np.pi / 2 + (np.arange(npp) + 0.5) * np.pi / npp
    T, P = np.meshgrid(t, p, indexing="ij")
    D = np.stack([np.cos(P) * np.cos(T), np.cos(P) * np.sin(T), np.sin(P)], axis=-1).reshape(-1, 3)
    return D, (np.cos(P) * (2 * np.pi / nt) * (np.pi / npp)).ravel()


def test_volume_against_dense_independent_quadrature_on_random_systems():
    """The volume (closed form in latitude for the l2 linear-map policies, tensor quadrature
    otherwise) against a dense midpoint rule in (longitude, latitude) written here:
    V = 1/3 sum r^3 cos p dp dt. Kinks and jumps limit the dense rule to ~1e-4."""
    rng = np.random.default_rng(2024)
    D, w = midpoint_sphere(1200, 600)
    for _ in range(2):
        base = S.random_spec(rng, m=2)
        for policy in ("class_B", "class_C", "optimal_force", "optimal_wrench", "min_squeeze"):
            case = Case(dataclasses.replace(base, policy=policy))
            dense = float(np.sum(case.radius(D) ** 3 * w) / 3.0)
            assert case.volume() == pytest.approx(dense, rel=2e-3, abs=1e-9), policy


@pytest.mark.parametrize("m", [2, 3])
def test_linf_polytope_volume_against_dense_quadrature(m):
    """linf exact sets are polytopes whose volume is taken from their vertices (qhull);
    against the dense midpoint rule of 1/3 r^3 written here, and against a convex hull of
    boundary points r(d) d sampled densely (an inner approximation, so slightly smaller)."""
    rng = np.random.default_rng(77 + m)
    D, w = midpoint_sphere(1000, 500)
    for policy in ("optimal_force", "optimal_wrench"):
        case = Case(S.random_spec(rng, m=m, n_links=(2, 4), policy=policy, torque_norm="linf"))
        r = case.radius(D)
        dense = float(np.sum(r ** 3 * w) / 3.0)
        vol = case.volume()
        assert vol == pytest.approx(dense, rel=2e-3), policy
        pts = np.vstack([(r[:, None] * D)[r > 0], np.zeros((1, 3))])
        inner = scipy.spatial.ConvexHull(pts).volume
        assert inner <= vol * (1 + 1e-9) and inner == pytest.approx(vol, rel=2e-3), policy


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench"])
def test_two_robot_l2_per_robot_volume_against_dense_quadrature(policy):
    """Two robots under l2_per_robot (the faces' kink cones and planes are quadrature
    breaks, exact/per_robot_pair.py): the volume against the dense midpoint rule written
    here, on the paper's three cases and a random system; the estimated error is below the
    usual tolerance."""
    D, w = midpoint_sphere(1200, 600)
    for spec in (S.case_I_spec(), S.case_II_spec(), S.case_III_spec(),
                 S.random_spec(np.random.default_rng(516), m=2)):
        case = Case(dataclasses.replace(spec, policy=policy, torque_norm="l2_per_robot"))
        dense = float(np.sum(case.radius(D) ** 3 * w) / 3.0)
        summary = case.summary()
        assert summary["volume"] == pytest.approx(dense, rel=2e-3)
        assert summary["volume_error"] <= 1e-4 * summary["volume"]


def test_meridian_rule_gauss_legendre_segments_against_ellipsoid_closed_form():
    """ellipsoid_volume_by_meridians with segments marked -2 (not an ellipsoid: integrated by
    Gauss-Legendre of the given r^3): an ellipsoid u^T Q u <= 1 whose pieces on one side of a
    plane and inside a cone are declared numeric still has the volume 4 pi / 3 / sqrt(det Q);
    every segment numeric too; a numeric segment without r^3 is an error."""
    rng = np.random.default_rng(5)
    X = rng.normal(size=(3, 3))
    Q = X @ X.T + 0.5 * np.eye(3)
    exact = 4 * np.pi / 3 / np.sqrt(np.linalg.det(Q))
    h = np.array([0.3, -0.2, 1.0])
    D = np.diag([1.0, 0.5, -0.4])
    cubed = lambda d: np.einsum("ni,ij,nj->n", d, Q, d) ** -1.5
    side = lambda d: np.where((d @ h > 0) | (np.einsum("ni,ij,nj->n", d, D, d) < 0), -2, 0)
    for choose in (side, lambda d: np.full(d.shape[0], -2)):
        v, err = ellipsoid_volume_by_meridians(choose, quad_coeffs(Q)[None], np.array([0.4, 2.0]),
                                               planes=h[None], quadrics=D[None], rtol=1e-10,
                                               cubed_radius=cubed)
        assert v == pytest.approx(exact, rel=1e-9)
    with pytest.raises(ValueError):
        ellipsoid_volume_by_meridians(side, quad_coeffs(Q)[None], np.array([0.4]), planes=h[None],
                                      quadrics=D[None])


def tensor_volume(case, max_points=1_000_000):
    """The volume by the plain tensor Gauss-Legendre rule of r^3 / 3 on the sphere
    (sets.sphere_integral; no closed form, no piece choice), the case's breaks."""
    return sphere_integral(lambda d: case.radius(d) ** 3 / 3.0, case._breaks[1],
                           planes=case._jump_planes(), quadrics=case._kink_quadrics(), rtol=1e-9,
                           max_level=8, max_points=max_points)


@pytest.mark.parametrize("policy", ["optimal_force", "optimal_wrench", "min_squeeze"])
def test_two_robot_l2_per_robot_meridian_volume_against_tensor_quadrature(policy):
    """Two robots under l2_per_robot, volume by the meridian rule (closed form in latitude on
    the ellipsoidal pieces, Gauss-Legendre on the others, case.py): against the tensor rule of
    r^3 (tensor_volume) to 5e-5 relative, the tensor rule's own error estimate below 2e-5
    (both converge in longitude alike; the dense midpoint test above is the coarser check
    independent of the breaks)."""
    for spec in (S.case_I_spec(), S.case_III_spec(), S.random_spec(np.random.default_rng(516), m=2)):
        case = Case(dataclasses.replace(spec, policy=policy, torque_norm="l2_per_robot"))
        ref, ref_err = tensor_volume(case)
        assert ref_err <= 2e-5 * ref
        assert case.volume() == pytest.approx(ref, rel=5e-5), spec.name


@pytest.mark.parametrize(("v", "equal_z"), [(3, False), (5, False), (9, False), (4, True)])
def test_meridian_rule_polyhedral_pieces_against_qhull(v, equal_z):
    """ellipsoid_volume_by_meridians with polyhedral pieces (lin: r = 1 / max |lin . d|, the
    max's kinks no breaks, sets._envelope_integral) on the polytope {u : |L u|_inf <= 1} of
    random L (v, 3) against its volume by qhull (halfspace intersection); as two
    pieces, either side of a random plane, whose rows are the same in another order.
    ``equal_z``: every row with the same alpha component, so all rows tie at the poles
    (case I's torque maps do)."""
    rng = np.random.default_rng(40 + v)
    L = rng.normal(size=(v, 3))
    if equal_z:
        L[:, 2] = L[0, 2]
    hs = np.vstack([np.hstack([L, -np.ones((len(L), 1))]), np.hstack([-L, -np.ones((len(L), 1))])])
    ref = scipy.spatial.ConvexHull(scipy.spatial.HalfspaceIntersection(hs, np.zeros(3)).intersections).volume
    h = rng.normal(size=3)
    # two "maps" with the same rows on either side of the plane h . u = 0
    choose = lambda d: (d @ h > 0).astype(np.int64)
    vol, err = ellipsoid_volume_by_meridians(choose, None, np.array([0.1, 3.0]), planes=h[None],
                                             quadrics=np.zeros((0, 3, 3)), rtol=1e-11,
                                             lin=np.stack([L, L[::-1]]))
    assert vol == pytest.approx(ref, rel=1e-6)         # longitude quadrature across vertices


@pytest.mark.parametrize("policy", ["class_B", "class_C", "min_squeeze"])
def test_linf_linear_map_volume_against_tensor_and_dense_quadrature(policy):
    """Linear-map policies under linf (volume: the meridian rule with the max of |lin . u|
    walked in closed form; the paper policies' norm ties between maps are breaks): against the
    tensor rule of r^3 (tensor_volume, 4 M points) to twice the larger of the two error
    estimates (each below 1e-4 resp. 1e-3) and the dense midpoint rule to 2e-3, on case I (its
    torque rows all tie at the poles), a random two-robot system and (min_squeeze) three."""
    D, w = midpoint_sphere(1000, 500)
    specs = [S.case_I_spec(policy=policy, torque_norm="linf"),
             S.random_spec(np.random.default_rng(61), m=2, policy=policy, torque_norm="linf")]
    if policy == "min_squeeze":
        specs.append(dataclasses.replace(S.three_arm_spec(), torque_norm="linf"))
    for spec in specs:
        case = Case(spec)
        vol = case.volume()
        ref, ref_err = tensor_volume(case, max_points=4_000_000)
        assert ref_err <= 1e-3 * ref            # the kinks are no breaks of the tensor rule
        err = case.summary()["volume_error"]
        assert err <= 1e-4 * vol
        assert abs(vol - ref) <= 2 * max(ref_err, err) + 1e-6 * ref
        assert vol == pytest.approx(float(np.sum(case.radius(D) ** 3 * w) / 3.0), rel=2e-3)


@pytest.mark.parametrize(("policy", "norm", "m"), [("min_squeeze", "l2_per_robot", 2),
                                                   ("class_C", "l2_per_robot", 2),
                                                   ("class_B", "linf", 2),
                                                   ("min_squeeze", "linf", 3)])
def test_conditional_breaks_give_the_volume_of_all_breaks(policy, norm, m, monkeypatch):
    """The meridian rule drops a plane's (cone's) crossing where its condition fails (an
    admissibility row of a map whose other rows fail there, a tie of maps not both
    admissible: Case._conditional_planes / _conditional_quadrics): the volume equals the one
    with every crossing a break (conditions emptied), to rounding."""
    spec = (S.random_spec(np.random.default_rng(8), m=2, policy=policy, torque_norm=norm) if m == 2
            else dataclasses.replace(S.three_arm_spec(), policy=policy, torque_norm=norm))
    vol = Case(spec).volume()
    for name in ("_conditional_planes", "_conditional_quadrics"):
        orig = getattr(Case, name)
        monkeypatch.setattr(Case, name, lambda self, _o=orig, **kw: (lambda h, g: (h, 0 * g))(*_o(self, **kw)))
    assert Case(spec).volume() == pytest.approx(vol, rel=1e-10)
