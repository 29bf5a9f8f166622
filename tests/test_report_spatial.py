"""The report of spatial systems (docs/method.md section 11): the space geometry of the
figures (pipeline.report.geometry3d) checked against closed forms and invariants."""
from __future__ import annotations

import math
import re

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

import pipeline
from pipeline.config import load_sweep
from pipeline.errors import InputError
from pipeline.mechanics.directions import spatial as fibonacci
from pipeline.mechanics.spatial.spec import SpatialCaseSpec, SpatialRobotSpec
from pipeline.report import build_report
from pipeline.report import figures as F
from pipeline.report import geometry3d as G3
from pipeline.report import tables as T
from pipeline.report.curves import Curves
from pipeline.report.document import Paragraph
from pipeline.report.load import LoadedDataset, load_dataset
from pipeline.report.scene3d import draw_scene3d
from pipeline.report.spatial import spatial_case_blocks, spatial_case_figure
from pipeline.sweep.runner import run_sweep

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


def test_object_box_keeps_the_proportions_and_reaches_the_farthest_contact():
    m, I0 = 1.2, np.diag([0.012, 0.009, 0.015])
    R0, h0 = G3.equivalent_box(m, I0)
    pts = np.array([[-0.15, 0.0, 0.0], [0.15, 0.02, 0.03], [0.0, 0.05, 0.0]])
    R, h = G3.object_box(m, I0, pts)
    np.testing.assert_allclose(R, R0)
    np.testing.assert_allclose(h / h0, h[0] / h0[0])             # same proportions
    local = np.abs(pts @ R) / h                                  # in box units: |x_k| / h_k
    assert local.max() == pytest.approx(1.0)                     # the farthest on a face
    assert np.all(local <= 1 + 1e-12)                            # every one inside or on it
    np.testing.assert_allclose(G3.object_box(m, I0, np.zeros((2, 3)))[1], h0)


def test_box_edges_are_twelve_edges_of_the_right_lengths():
    R = np.linalg.qr(np.random.default_rng(1).normal(size=(3, 3)))[0]
    h = np.array([0.3, 0.2, 0.1])
    e = G3.box_edges(R, h, centre=(1, 2, 3))
    assert e.shape == (12, 2, 3)
    lengths = np.sort(np.linalg.norm(e[:, 1] - e[:, 0], axis=1))
    np.testing.assert_allclose(lengths, np.repeat(np.sort(2 * h), 4))
    np.testing.assert_allclose(e.reshape(-1, 3).mean(axis=0), [1, 2, 3])


# --------------------------------------------------------------- report blocks

Q_LIN = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, 0.2], [0.0, 0.2, 4.0]])   # (m/s^2)^-2
Q_ANG = np.diag([0.05, 0.02, 0.5])                                     # (rad/s^2)^-2
N_SPHERE, N_CIRCLE = 300, 96


def _ellipsoid_r(d, Q):
    return 1.0 / np.sqrt(np.einsum("ij,jk,ik->i", d, Q, d))


def spatial_rows(case_id: str, *, scale: float = 1.0) -> pd.DataFrame:
    """Boundary rows of a spatial case whose linear set is {a : a^T Q_LIN a <= scale^2} and
    angular set {alpha : alpha^T Q_ANG alpha <= scale^2} (the planar rows: the linear set at
    a_z = 0), in the schema's columns."""
    frames = []
    t = 2 * np.pi * np.arange(N_CIRCLE) / N_CIRCLE
    dirs = {"planar": np.column_stack([np.cos(t), np.sin(t), 0 * t]),
            "linear": fibonacci(N_SPHERE), "angular": fibonacci(N_SPHERE)}
    for kind, d3 in dirs.items():
        r = scale * _ellipsoid_r(d3, Q_ANG if kind == "angular" else Q_LIN)
        d6 = np.zeros((len(d3), 6))
        if kind == "angular":
            d6[:, 3:] = d3
        else:
            d6[:, :3] = d3
        cols = dict(zip(["dx", "dy", "dz", "dalpha_x", "dalpha_y", "dalpha"], d6.T))
        cols |= dict(zip(["ax", "ay", "az", "alpha_x", "alpha_y", "alpha"], (r[:, None] * d6).T))
        frames.append(pd.DataFrame({"case_id": case_id, "kind": kind, "k": np.arange(len(d3)),
                                    "radius": r, "region": "spatial", **cols}))
    return pd.concat(frames, ignore_index=True)


def spatial_dataset(tmp_path, *, n: int = 3) -> LoadedDataset:
    """An in-memory dataset of one spatial system swept over robots.0.q_deg.3 (n cases) with
    the ellipsoid sets of :func:`spatial_rows` shrinking along the sweep."""
    rows, bnd = [], []
    for i in range(n):
        cid, s = f"sp-{i}", 1.0 / (1 + i)
        bnd.append(spatial_rows(cid, scale=s))
        rows.append({
            "case_id": cid, "system": "two-arms", "policy": "optimal_wrench", "status": "ok",
            "message": "", "space": "spatial", "mu_pair": (0.5, 0.5), "friction": "(0.5, 0.5)",
            "spec": {"space": "spatial", "robots": [{"urdf": "missing.urdf",
                                                     "urdf_sha256": "0" * 64}]},
            "robots.0.q_deg.3": -120.0 + 10 * i,
            # the closed forms: the area of the a_z = 0 section is that of the ellipse
            # {a : a^T Q_LIN a = s^2, a_z = 0}; volumes 4 pi / 3 s^3 / sqrt(det Q)
            "area": math.pi * s ** 2 / math.sqrt(np.linalg.det(Q_LIN[:2, :2])),
            "volume": np.nan,
            "volume_linear": 4 / 3 * math.pi * s ** 3 / math.sqrt(np.linalg.det(Q_LIN)),
            "volume_angular": 4 / 3 * math.pi * s ** 3 / math.sqrt(np.linalg.det(Q_ANG)),
            "hold_torque": 0.2 + 0.1 * i, "alpha_max": s / math.sqrt(Q_ANG[2, 2]),
            "alpha_min": s / math.sqrt(Q_ANG[2, 2]), "r_min": np.nan, "r_max": np.nan,
        })
    return LoadedDataset(path=tmp_path, manifest={"name": "spatial-demo"},
                         cases=pd.DataFrame(rows), regions=pd.DataFrame(
                             columns=["case_id", "piece", "region"]),
                         boundary=pd.concat(bnd, ignore_index=True),
                         sweep_axes=["robots.0.q_deg.3"])


def _on_polyline(x, line, tol=1e-9) -> bool:
    """Whether x lies on a segment of the polyline (distance to the segment <= tol)."""
    a, b = line[:-1], line[1:]
    s = np.clip(np.einsum("ij,ij->i", x - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
    return bool(np.min(np.linalg.norm(a + s[:, None] * (b - a) - x, axis=1)) <= tol)


def test_clip_polyline_keeps_exactly_the_part_inside_the_box():
    """Against dense sampling: a point of the polyline is inside the box iff it lies on a kept
    part; every kept point is inside."""
    rng = np.random.default_rng(5)
    P = rng.uniform(-2, 2, size=(7, 3))
    lo, hi = np.array([-1.0, -0.8, -1.2]), np.array([1.0, 0.9, 0.7])
    parts = G3.clip_polyline(P, lo, hi)
    kept = np.vstack(parts) if parts else np.zeros((0, 3))
    assert np.all((kept >= lo - 1e-12) & (kept <= hi + 1e-12))
    s = np.linspace(0, 1, 2001)
    for p, q in zip(P[:-1], P[1:]):
        pts = p + s[:, None] * (q - p)
        inside = np.all((pts > lo + 1e-9) & (pts < hi - 1e-9), axis=1)
        for x in pts[inside]:                                  # each inside point is covered
            assert any(_on_polyline(x, part) for part in parts)
    whole = G3.clip_polyline(P, P.min(axis=0), P.max(axis=0))
    assert len(whole) == 1 and np.allclose(whole[0], P)      # a box holding it all: unchanged


def test_spatial_case_blocks_draw_the_sets_and_say_why_there_is_no_scene(tmp_path):
    ds = spatial_dataset(tmp_path)
    notes: list[str] = []
    row = ds.cases.iloc[0]
    blocks = spatial_case_blocks(ds, row, "Case 1", tmp_path, curves=Curves(ds), notes=notes,
                                 stem="case-1")
    kinds = [type(b).__name__ for b in blocks]
    assert kinds == ["Figure", "View3D", "View3D", "Paragraph"]
    assert blocks[0].png.exists() and f"{row['area']:.4g} m^2/s^4" in blocks[0].caption
    assert "m^3/s^6" in blocks[0].caption and "rad^3/s^6" in blocks[0].caption
    assert "could not be rebuilt" in blocks[3].text and notes
    for view, Q, unit in ((blocks[1], Q_LIN, "m/s^2"), (blocks[2], Q_ANG, "rad/s^2")):
        m = view.mesh
        assert len(set(m["scale"])) == 1                      # one scale: the shape is kept
        assert [a[1] for a in m["axes"]] == [unit] * 3
        v = np.array(m["vertices"]) * m["scale"][0]
        vol = G3.enclosed_volume(v, np.array(m["faces"]))
        exact = 4 / 3 * math.pi / math.sqrt(np.linalg.det(Q))
        # w = Q^(1/2) v maps the ellipsoid onto the unit sphere and the mesh onto a polyhedron
        # inscribed in it, scaling volumes by sqrt(det Q): that polyhedron holds the ball of
        # radius h = its faces' least distance from the origin (vertices rounded to 5 digits)
        w = v @ np.linalg.cholesky(Q)
        f = np.array(m["faces"])
        a, b, c = w[f[:, 0]], w[f[:, 1]], w[f[:, 2]]
        nrm = np.cross(b - a, c - a)
        h = np.min(np.einsum("ij,ij->i", a, nrm) / np.linalg.norm(nrm, axis=1))
        assert exact * h ** 3 * (1 - 1e-4) <= vol <= exact * (1 + 1e-4)


def test_sphere_set_figure_has_equal_axes_and_units(tmp_path):
    ds = spatial_dataset(tmp_path)
    fig = spatial_case_figure(ds, "sp-0", "t", curves=Curves(ds))
    a2, lin, ang = fig.axes
    assert "m/s$^2$" in a2.get_xlabel() and "m/s$^2$" in a2.get_ylabel()
    for ax, unit in ((lin, "m/s$^2$"), (ang, "rad/s$^2$")):
        spans = [np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())]
        np.testing.assert_allclose(spans, spans[0], rtol=1e-12)
        assert all(unit in lab for lab in (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()))
        fig.canvas.draw()
        surf = [c for c in ax.collections if c.get_gid() and c.get_gid().startswith("set-")]
        assert len(surf) == 1 and len(surf[0].get_paths()) == 2 * N_SPHERE - 4
    plt.close(fig)


def _spec(cones=(("circular", 0), ("pyramid", 4))):
    robots = tuple(SpatialRobotSpec(
        urdf="arm.urdf", urdf_sha256="0" * 64, urdf_xml="", tip="tip", q_deg=(0.0,) * 3,
        torque_limit=(1.0,) * 3, point=(s * 0.15, 0.0, 0.0), normal=(-s, 0.0, 0.0), mu=0.4,
        cone=c, pyramid_k=k) for s, (c, k) in zip((-1, 1), cones))
    return SpatialCaseSpec(robots=robots, object_mass=1.2,
                           object_inertia=((0.012, 0, 0), (0, 0.009, 0), (0, 0, 0.015)))


JOINTS = [np.array([[-0.7, 0, -0.4], [-0.7, 0, 0.0], [-0.4, 0, 0.3], [-0.15, 0, 0]]),
          np.array([[0.7, 0.1, -0.4], [0.6, 0.1, 0.1], [0.15, 0, 0]])]


def test_scene3d_draws_the_given_arms_cones_and_the_equivalent_box():
    spec = _spec()
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    draw_scene3d(ax, spec, JOINTS)
    for i, q in enumerate(JOINTS):
        (line,) = [ln for ln in ax.lines if ln.get_gid() == f"arm-{i + 1}"]
        np.testing.assert_allclose(np.column_stack(line.get_data_3d()), q)
    fig.canvas.draw()                                         # 3-D collections project now
    gids = {c.get_gid(): c for c in ax.collections if c.get_gid()}
    # circular: rim (48 segments) + 8 generators; pyramid K = 4: rim (4) + 4 edges
    assert len(gids["cone-1"].get_segments()) == 48 + 8
    assert len(gids["cone-2"].get_segments()) == 4 + 4
    assert len(gids["object"].get_segments()) == 12
    spans = [np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())]
    np.testing.assert_allclose(spans, spans[0])
    plt.close(fig)


def test_scene3d_close_up_clips_the_arms_to_its_limits():
    fig = plt.figure()
    ax = fig.add_subplot(projection="3d")
    draw_scene3d(ax, _spec(), JOINTS, close_up=True)
    lo = np.array([ax.get_xlim()[0], ax.get_ylim()[0], ax.get_zlim()[0]])
    hi = np.array([ax.get_xlim()[1], ax.get_ylim()[1], ax.get_zlim()[1]])
    arms = [np.column_stack(ln.get_data_3d()) for ln in ax.lines
            if str(ln.get_gid()).startswith("arm-")]
    assert arms and all(np.all((a >= lo - 1e-12) & (a <= hi + 1e-12)) for a in arms)
    assert np.all(hi - lo < 1.0)                               # the object's scale, not the arms'
    plt.close(fig)


def test_spatial_sweep_figure_plots_the_spatial_columns(tmp_path):
    ds = spatial_dataset(tmp_path)
    fig = F.sweep_figure(ds.cases, "robots.0.q_deg.3", system="two-arms", fixed=[],
                         columns=F.SPATIAL_SWEEP)
    assert [a.get_ylabel() for a in fig.axes] == [F.SWEEP_LABELS[c] for c in F.SPATIAL_SWEEP]
    for ax, col in zip(fig.axes, F.SPATIAL_SWEEP):
        (line,) = [ln for ln in ax.lines if str(ln.get_gid()).startswith(f"sweep-{col}-")]
        np.testing.assert_allclose(line.get_ydata(), ds.cases[col])
    plt.close(fig)


def test_tables_add_the_spatial_volumes_and_their_ratios(tmp_path):
    ds = spatial_dataset(tmp_path)
    ref = ds.cases.iloc[[0]].assign(case_id="sp-ref", policy="optimal_force",
                                    volume_linear=2.0, volume_angular=8.0, area=3.0)
    ds.cases = pd.concat([ds.cases.iloc[[0]], ref], ignore_index=True)
    ct = T.cases_table(ds)
    assert {"space", "volume_linear", "volume_angular", "hold_torque"} <= set(ct.columns)
    pt = T.comparison_table(ds)
    row = pt[pt["policy"] == "optimal_wrench"].iloc[0]
    c0 = ds.cases.iloc[0]
    assert row["volume_linear_ratio_to_optimal_force"] == pytest.approx(c0["volume_linear"] / 2)
    assert row["volume_angular_ratio_to_optimal_force"] == pytest.approx(c0["volume_angular"] / 8)
    assert row["area_ratio_to_optimal_force"] == pytest.approx(c0["area"] / 3)
    assert np.isnan(row["volume"])


def test_sweep_section_of_a_spatial_system_plots_its_columns(tmp_path):
    from pipeline.report import _sweep_section

    blocks = _sweep_section(spatial_dataset(tmp_path), tmp_path)
    (fig,) = [b for b in blocks if b.caption.startswith("two-arms (spatial)")]
    assert fig.png.exists()
    for words in ("volume of the linear set (m^3/s^6)", "volume of the angular set (rad^3/s^6)",
                  "hold torque", "against robots.0.q_deg.3"):
        assert words in fig.caption
    assert "No volume" not in fig.caption


# ------------------------------------------------------ a real spatial sweep, reported

SPATIAL_CONFIG = """\
name: spatial-report
samples: {planar: 32, spatial: 42}
sweep:
  robots.0.q_deg.3: [-130, -115]
systems:
  two-pandas:
    space: spatial
    gravity: [0, 0, -9.81]
    object: {mass: 1.2, inertia: [0.012, 0.009, 0.015]}
    policy: optimal_wrench
    robots:
      - urdf: panda
        tip: panda_link8
        tip_offset: [0, 0, 0.1]
        q_deg: [0, -20, 0, -130, 0, 110, 45]
        contact: {point: [-0.15, 0, 0], normal: [1, 0, 0], mu: 0.5}
      - urdf: panda
        tip: panda_link8
        tip_offset: [0, 0, 0.1]
        base_rpy_deg: [0, 0, 180]
        q_deg: [0, -20, 0, -130, 0, 110, 45]
        contact: {point: [0.15, 0, 0], normal: [-1, 0, 0], mu: 0.5, cone: {pyramid: 4}}
"""


@pytest.fixture(scope="module")
def spatial_sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("spatial-sweep")
    (root / "spatial.yaml").write_text(SPATIAL_CONFIG)
    run_sweep(load_sweep(root / "spatial.yaml"), out_dir=root / "data", workers=1,
              progress=False)
    return root / "data", build_report(root / "data", root / "report", progress=False)


def test_report_of_a_spatial_sweep_draws_sets_scene_and_sweep(spatial_sweep):
    data, report = spatial_sweep
    md = (report / "index.md").read_text()
    cases = pd.read_parquet(data / "cases.parquet")
    assert len(cases) == 2 and set(cases["status"]) == {"ok"} and set(cases["space"]) == {"spatial"}
    figs = {p.name for p in (report / "figures").glob("*.png")}
    assert {"case-1.png", "case-1-scene.png", "sweep-two-pandas-robots-0-q-deg-3.png",
            "overlay-two-pandas-0-5-0-5.png"} <= figs
    assert "Case 1, the linear set in 3-D" in md
    # two contacts on the x axis exert no moment about it: the angular set is flat (method 11),
    # every stored angular radius is 0, and the report says so instead of drawing a surface
    b = pd.read_parquet(data / "boundary.parquet")
    assert np.all(b.loc[b["kind"] == "angular", "radius"] == 0)
    assert "the angular set has radius 0 along every stored direction" in md
    assert "Case 1, the angular set in 3-D" not in md
    assert "two-pandas (spatial): from left" in md and "the hold torque" in md
    html = (report / "index.html").read_text()
    assert len(re.findall(r'<canvas class="view3d"[^>]*data-mesh="mesh-', html)) == 1
    ct = pd.read_csv(report / "tables" / "cases.csv")
    np.testing.assert_allclose(ct["volume_linear"], cases["volume_linear"])
    assert ct["volume"].isna().all()


def test_drawn_cones_follow_the_mechanics_cone_edges(spatial_sweep):
    """The report's cone rays (geometry3d, written from docs/method.md section 11) and the
    mechanics' pyramid edges (SpatialCase.scene) are two codings of one convention."""
    data, _ = spatial_sweep
    ds = load_dataset(data)
    case = pipeline.case_from_dict(ds.cases["spec"].iloc[0])
    scene = case.scene()
    for robot, drawn in zip(case.spec.robots, scene.robots):
        np.testing.assert_allclose(drawn.joints[-1], robot.point, atol=1e-9)
        e = drawn.edges / np.linalg.norm(drawn.edges, axis=1)[:, None]
        np.testing.assert_allclose(e, G3.cone_rays(robot.normal, mu=robot.mu, k=len(e)),
                                   atol=1e-12)
        if robot.cone == "pyramid":
            assert len(e) == robot.pyramid_k


def test_a_changed_urdf_is_named_instead_of_drawn(spatial_sweep, tmp_path):
    data, _ = spatial_sweep
    ds = load_dataset(data)
    spec = dict(ds.cases["spec"].iloc[0])
    spec["robots"] = [dict(r) for r in spec["robots"]]
    spec["robots"][0]["urdf_sha256"] = "f" * 64
    ds.cases.at[ds.cases.index[0], "spec"] = spec
    notes: list[str] = []
    blocks = spatial_case_blocks(ds, ds.cases.iloc[0], "Case X", tmp_path, curves=Curves(ds),
                                 notes=notes, stem="x")
    (para,) = [b for b in blocks if isinstance(b, Paragraph) and "the scene" in b.text]
    # the robots are example-robot-data Pandas, given by name: read from the installed
    # package, whose file is then not the one the case records
    assert "not drawn" in para.text and "the installed example-robot-data" in para.text
    assert "differs from the one this case was computed with" in para.text
    assert not (tmp_path / "x-scene.png").exists()
    assert ds.urdfs == {}        # robots given by name only: the dataset holds no URDF text


def test_an_axis_of_one_system_only_is_a_numeric_axis(tmp_path):
    """configs/spatial.yaml sweeps the elbow of one system only: the other system's cases
    leave the column empty, and the axis still gets its sweep figure."""
    ds = spatial_dataset(tmp_path)
    other = ds.cases.iloc[[0]].assign(case_id="other", system="three-arms",
                                      **{"robots.0.q_deg.3": np.nan})
    ds.cases = pd.concat([ds.cases, other], ignore_index=True)
    assert ds.numeric_axes() == ["robots.0.q_deg.3"]
    ds.cases["robots.0.q_deg.3"] = ds.cases["robots.0.q_deg.3"].astype(object)
    ds.cases.at[0, "robots.0.q_deg.3"] = "elbow"              # not a number: no axis
    assert ds.numeric_axes() == []


PYRAMID_LINF_CONFIG = """\
name: pyramid-linf
samples: {planar: 72, spatial: 64}
systems:
  pair:
    space: spatial
    gravity: [0, 0, -9.81]
    object: {mass: 0.8, inertia: [0.01, 0.01, 0.01]}
    policy: optimal_wrench
    torque_norm: linf
    robots:
      - urdf: ur5
        tip: tool0
        q_deg: [0, -60, 90, -120, -90, 0]
        contact: {point: [-0.1, 0, 0], normal: [1, 0, 0.2], mu: 0.7, cone: {pyramid: 6}}
      - urdf: kinova
        tip: j2s6s200_end_effector
        q_deg: [0, 200, 60, 30, 40, 50]
        contact: {point: [0.1, 0, 0], normal: [-1, 0, 0], mu: 0.7}
"""


def test_a_rebuilt_spatial_case_is_refined_though_its_last_digits_differ(tmp_path):
    """A spatial radius is a certified optimum to about 1e-9 whose last digits depend on the
    directions solved before (docs/method.md section 11): the sweep solves the stored kinds
    one call each, the report's rebuilt case all of them in one call. On a pyramid cone
    under linf (many directions left to the interior point) the two differed by 4e-9, and
    the report drew the stored samples only. Now the case is refined, and at its stored
    boundary points the least torque norm by cvxpy + Clarabel is 1 (Clarabel's own exit
    program fails on some of these directions; the norm program at a point does not)."""
    from spatial_systems import SpatialReference
    (tmp_path / "c.yaml").write_text(PYRAMID_LINF_CONFIG)
    run_sweep(load_sweep(tmp_path / "c.yaml"), out_dir=tmp_path / "data", workers=1,
              progress=False)
    ds = load_dataset(tmp_path / "data")
    (cid,) = ds.cases["case_id"]
    assert Curves(ds).note(cid) == ""
    b = ds.boundary_of(cid, "planar")
    ref = SpatialReference(pipeline.case_from_dict(ds.cases["spec"].iloc[0], urdfs=ds.urdfs))
    rows = np.linspace(0, len(b) - 1, 8).astype(int)
    points = b[["ax", "ay", "az", "alpha_x", "alpha_y", "alpha"]].to_numpy(float)[rows]
    np.testing.assert_allclose([ref.norm_at(u) for u in points], 1.0, rtol=1e-7)


SQUEEZE_GRAVITY_CONFIG = """\
name: squeeze-gravity
samples: {planar: 24, spatial: 0}
sweep:
  policy: [min_squeeze, optimal_wrench]
systems:
  pair:
    space: spatial
    gravity: [0, 0, -9.81]
    object: {mass: 1.0, inertia: [0.01, 0.01, 0.01]}
    robots:
      - urdf: ARM3
        tip: tool
        q_deg: [0, 30, 60]
        contact: {point: [-0.15, 0, 0], normal: [1, 0, 0], mu: 0.8}
      - urdf: ARM3
        tip: tool
        base_rpy_deg: [0, 0, 180]
        q_deg: [0, 30, 60]
        contact: {point: [0.15, 0, 0], normal: [-1, 0, 0], mu: 0.8, cone: {pyramid: 5}}
"""


def test_a_spatial_min_squeeze_case_with_gravity_is_rebuilt_to_its_own_accuracy(tmp_path):
    """min_squeeze's exit under gravity or motion is determined to about 1e-5 relative
    (docs/method.md section 11: the tie-broken norm): a three-arm case rebuilt by the report
    differed from its sweep by 2e-7 to 1.1e-5, so at the spatial 1e-7 such cases never got a
    refined section or a scene. Now they are held to SQUEEZE_BIAS_RTOL (5e-5), the other
    policies still to 1e-7; and the points of the stored radii so perturbed are within that of the
    boundary by cvxpy + Clarabel (the two-stage norm of min_squeeze is 1 there)."""
    from spatial_config_systems import ARM3
    from spatial_systems import SpatialReference

    (tmp_path / "c.yaml").write_text(SQUEEZE_GRAVITY_CONFIG.replace("ARM3", str(ARM3)))
    run_sweep(load_sweep(tmp_path / "c.yaml"), out_dir=tmp_path / "data", workers=1,
              progress=False)
    ds = load_dataset(tmp_path / "data")
    assert set(ds.cases["status"]) == {"ok"}
    ids = dict(zip(ds.cases["policy"], ds.cases["case_id"]))
    # the stored radii moved by 2e-5 relative (within min_squeeze's accuracy, 200x the
    # other policies' tolerance)
    moved = 2e-5
    ds.boundary["radius"] *= 1 + moved
    curves = Curves(ds)
    assert curves.note(ids["min_squeeze"]) == ""
    assert "does not reproduce" in curves.note(ids["optimal_wrench"])
    case = curves.case(ids["min_squeeze"])
    ref = SpatialReference(case)
    b = ds.boundary_of(ids["min_squeeze"], "planar")
    points = b[["ax", "ay", "az", "alpha_x", "alpha_y", "alpha"]].to_numpy(float)
    for u in points[::6] * (1 + moved):
        assert ref.squeeze_norm(u) == pytest.approx(1.0, abs=1e-4)
