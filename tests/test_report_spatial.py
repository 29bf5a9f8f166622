"""The report of spatial systems (docs/method.md section 11): the space geometry of the
figures (pipeline.report.geometry3d) checked against closed forms and invariants."""
from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.errors import InputError
from pipeline.mechanics.directions import spatial as fibonacci
from pipeline.report import geometry3d as G3

# ------------------------------------------------------------------- sphere surfaces


@pytest.mark.parametrize("n", [50, 400, 3000])
def test_fibonacci_hull_has_2n_minus_4_faces_and_is_closed(n):
    d = fibonacci(n)
    f = G3.sphere_faces(d)
    assert len(f) == 2 * n - 4                               # Euler, all points on the hull
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)


@pytest.mark.parametrize("n", [200, 2000])
def test_constant_radius_surface_encloses_the_ball_within_its_inscribed_bound(n):
    """The polyhedron inscribed in the sphere of radius R lies between the ball of radius
    min_f dist(origin, face f) and the ball of radius R."""
    R = 1.7
    v, f = G3.radial_surface(fibonacci(n), np.full(n, R))
    vol = G3.enclosed_volume(v, f)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    nrm = np.cross(b - a, c - a)
    dist = np.einsum("ij,ij->i", a, nrm) / np.linalg.norm(nrm, axis=1)
    assert np.all(dist > 0)                                  # outward faces
    ball = 4.0 / 3.0 * math.pi
    assert ball * dist.min() ** 3 <= vol <= ball * R ** 3
    # and the error shrinks like the faces' area, O(1/n)
    assert abs(vol / (ball * R ** 3) - 1) < 20.0 / n


def test_ellipsoid_surface_volume_converges_to_the_closed_form():
    """r(d) = 1 / sqrt(d^T Q d) bounds the ellipsoid of volume 4 pi / 3 / sqrt(det Q)."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(3, 3))
    Q = A @ A.T + 0.5 * np.eye(3)
    exact = 4.0 * math.pi / 3.0 / math.sqrt(np.linalg.det(Q))
    errs = []
    for n in (500, 4000):
        d = fibonacci(n)
        r = 1.0 / np.sqrt(np.einsum("ij,jk,ik->i", d, Q, d))
        errs.append(abs(G3.enclosed_volume(*G3.radial_surface(d, r)) / exact - 1))
    assert errs[1] < 2e-2 and errs[1] < errs[0] / 4           # O(1/n): 8x the points


def test_radial_surface_refuses_unbounded_radii():
    d = fibonacci(20)
    r = np.ones(20)
    r[3] = np.inf
    with pytest.raises(ValueError, match="not finite"):
        G3.radial_surface(d, r)


# ------------------------------------------------------------------------ cones


@pytest.mark.parametrize("normal", [(1, 0, 0), (0, 0, -2), (0.3, -0.4, 0.8), (1e-9, 0, 1)])
def test_cone_frame_is_right_handed_with_t1_from_world_z(normal):
    t1, t2, n = G3.cone_frame(normal)
    F = np.column_stack([t1, t2, n])
    np.testing.assert_allclose(F.T @ F, np.eye(3), atol=1e-12)
    assert np.linalg.det(F) == pytest.approx(1.0)
    np.testing.assert_allclose(n, np.asarray(normal, float) / np.linalg.norm(normal))
    nz = abs(n[2])
    ref = np.array([1.0, 0, 0]) if nz > 1 - 1e-6 else np.array([0, 0, 1.0])
    proj = ref - (ref @ n) * n                                # the rule, written out
    np.testing.assert_allclose(t1, proj / np.linalg.norm(proj), atol=1e-12)


def test_cone_frame_refuses_a_zero_normal():
    with pytest.raises(InputError, match="non-zero"):
        G3.cone_frame((0, 0, 0))


@pytest.mark.parametrize("cone,k", [("circular", 0), ("pyramid", 4), ("pyramid", 5)])
def test_cone_wire_has_half_angle_atan_mu(cone, k):
    p, n, mu, L = np.array([0.1, -0.2, 0.3]), np.array([1.0, 2.0, -0.5]), 0.6, 0.25
    lines = G3.cone_wire(p, n, mu=mu, length=L, cone=cone, pyramid_k=k)
    rim, gens = lines[0], lines[1:]
    np.testing.assert_allclose(rim[0], rim[-1])                # closed rim
    nu = n / np.linalg.norm(n)
    for g in gens:
        np.testing.assert_allclose(g[0], p)                    # from the apex
        e = g[1] - p
        assert np.linalg.norm(e) == pytest.approx(L)
        assert math.acos(e @ nu / L) == pytest.approx(math.atan(mu), abs=1e-12)
    for q in rim:
        assert math.acos((q - p) @ nu / L) == pytest.approx(math.atan(mu), abs=1e-12)
    if cone == "pyramid":
        assert len(gens) == k and len(rim) == k + 1


def test_pyramid_edges_follow_t1_t2_and_lie_in_the_circular_cone():
    """Edge j of docs/method.md section 11: n + mu (cos(2 pi j/K) t1 + sin(2 pi j/K) t2);
    for n = +x, t1 = +z (the projection of z) and t2 = n x t1 = -y."""
    e = G3.cone_rays((1, 0, 0), mu=0.5, k=4) * math.sqrt(1.25)
    np.testing.assert_allclose(e, [[1, 0, 0.5], [1, -0.5, 0], [1, 0, -0.5], [1, 0.5, 0]],
                               atol=1e-12)


def test_cone_wire_refuses_unknown_kinds():
    with pytest.raises(InputError, match="circular, pyramid"):
        G3.cone_wire((0, 0, 0), (1, 0, 0), mu=0.5, length=1, cone="square")
    with pytest.raises(InputError, match="pyramid_k >= 3"):
        G3.cone_wire((0, 0, 0), (1, 0, 0), mu=0.5, length=1, cone="pyramid", pyramid_k=2)


# ------------------------------------------------------------------------ object


def test_equivalent_box_reproduces_mass_and_inertia():
    """The box of sides 2h has I = m/12 (L_y^2 + L_z^2, ...) on its axes: rebuild the inertia
    from the returned box and compare, also for a rotated inertia."""
    rng = np.random.default_rng(7)
    Rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    m, L = 1.3, np.array([0.3, 0.2, 0.12])
    Ib = m / 12 * np.diag([L[1] ** 2 + L[2] ** 2, L[0] ** 2 + L[2] ** 2, L[0] ** 2 + L[1] ** 2])
    I0 = Rot @ Ib @ Rot.T
    R, h = G3.equivalent_box(m, I0)
    assert np.linalg.det(R) == pytest.approx(1.0)
    side = 2 * h
    J = m / 12 * np.diag([side[1] ** 2 + side[2] ** 2, side[0] ** 2 + side[2] ** 2,
                          side[0] ** 2 + side[1] ** 2])
    np.testing.assert_allclose(R @ J @ R.T, I0, atol=1e-12)
    np.testing.assert_allclose(np.sort(side), np.sort(L))


def test_equivalent_box_refuses_impossible_moments():
    with pytest.raises(InputError, match="triangle inequality"):
        G3.equivalent_box(1.0, np.diag([1.0, 0.2, 0.2]))
    with pytest.raises(InputError, match="positive definite"):
        G3.equivalent_box(1.0, np.diag([1.0, 1.0, -0.1]))


def test_box_edges_are_twelve_edges_of_the_right_lengths():
    R = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
    h = np.array([0.3, 0.2, 0.1])
    e = G3.box_edges(R, h, centre=(1, 2, 3))
    assert e.shape == (12, 2, 3)
    lengths = np.sort(np.linalg.norm(e[:, 1] - e[:, 0], axis=1))
    np.testing.assert_allclose(lengths, np.repeat(np.sort(2 * h), 4))
    np.testing.assert_allclose(e.reshape(-1, 3).mean(axis=0), [1, 2, 3])
