"""The report (pipeline.report) on a small dataset written here with storage's own table
builders and writer (so its schema is the sweep's): boundary points from known ellipses (so
the plot can be checked against them), a friction grid, one numeric sweep axis and one failed
case."""
from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
import systems as S
import yaml

from pipeline.errors import DatasetError
from pipeline.mechanics.directions import spatial as spatial_directions
from pipeline.report import build_report, claims
from pipeline.report import figures as F
from pipeline.report import geometry as G
from pipeline.report import geometry3d as G3
from pipeline.report import view3d as V
from pipeline.report.claims import check_claims, claim_class_a, identify_systems
from pipeline.report.load import load_dataset
from pipeline.storage import DatasetWriter, Manifest
from pipeline.storage.parquet import boundary_table, concat, part_metadata, regions_table
from pipeline.storage.schema import (
    BOUNDARY_SCHEMA,
    REGIONS_SCHEMA,
    TABLES,
    cases_schema,
)

ROOT = Path(__file__).resolve().parents[1]
N_PLANAR, N_SECTION, N_SPATIAL = 120, 60, 162
#: the spatial samples' ellipsoid, 1/r^2 = sum SPATIAL_Q d^2 (mass 1): semi-axes 1/2, 1/3, 2
SPATIAL_Q = (4.0, 9.0, 0.25)
#: the quadratic form of each policy's ellipse in the (ax, ay) plane, 1/r^2 = a c^2 + 2b cs + c s^2
ELLIPSES = {"class_B": (4.0, 0.5, 9.0), "class_C": (6.0, -0.8, 12.0),
            "optimal_force": (3.0, 0.2, 5.0), "optimal_wrench": (3.5, 0.2, 6.0)}
#: class A piece (cone of robot 1 about +x) shared by every policy
A_ELLIPSE = (2.0, 0.0, 2.0)
PIECES = [("C1", -15.0, 15.0, "A", "1"), ("P1", 15.0, 180.0, "B", "1"),
          ("P2", 180.0, 345.0, "B", "2")]


def _r(abc, t):
    a, b, c = abc
    return 1.0 / np.sqrt(a * np.cos(t) ** 2 + 2 * b * np.cos(t) * np.sin(t) + c * np.sin(t) ** 2)


def _piece_abc(policy, piece, mass):
    abc = A_ELLIPSE if piece[3] == "A" else ELLIPSES[policy]
    return tuple(v * mass ** 2 for v in abc)  # radii scale as 1 / mass


def _case_json(system, policy, mu, mass):
    return {"name": system, "object": {"mass": mass, "inertia": 1 / 6}, "policy": policy,
            "torque_norm": "l2", "class_b_pusher": "best", "class_b_squeeze": "contact_line",
            "robots": [
                {"links": {"length": [1, 1]}, "q_deg": [90, -90],
                 "contact": {"point": [-0.5, 0], "normal_deg": 0, "mu": mu[0]}},
                {"links": {"length": [1, 1]}, "q_deg": [90, 90],
                 "contact": {"point": [0.5, 0], "normal_deg": 180, "mu": mu[1]}}]}


def make_dataset(root: Path, *, name="demo", figures=None) -> Path:
    """Write a dataset: system 'demo', object.mass in {1, 2}, a 2 x 2 friction grid, four
    policies, plus one singular case."""
    mus = [[0.3, 0.3], [0.3, 0.6], [0.6, 0.3], [0.6, 0.6]]
    masses = [1.0, 2.0]
    if figures is None:
        figures = [{"id": "Fig. A", "system": "demo", "mu": [0.3, 0.6], "policy": "class_B"},
                   {"id": "Fig. Bad", "system": "demo", "mu": [0.3, 0.3], "policy": "class_B",
                    "object.mass": 3.0},
                   {"id": "Fig. Missing", "system": "nope", "mu": [0.3, 0.3], "policy": "class_B"}]
    config = {"name": name, "sweep": {"mu": mus, "policy": list(ELLIPSES), "object.mass": masses},
              "systems": {"demo": {"robots": []}}, "report": {"figures": figures}}
    raw = yaml.safe_dump(config, sort_keys=False)
    resolved = {"name": name, "sweep": config["sweep"],
                "systems": {"demo": {"system": {"object": {"mass": 1.0, "inertia": 1 / 6}},
                                     "sweep": {}}}}
    cases, regions, bnd = [], [], []
    t_p = 2 * np.pi * np.arange(N_PLANAR) / N_PLANAR
    t_s = 2 * np.pi * np.arange(N_SECTION) / N_SECTION
    i = 0
    for mass in masses:
        for mu in mus:
            for pol in ELLIPSES:
                cid = f"demo-{i:03d}"
                deg = np.degrees(t_p)
                r = np.zeros(N_PLANAR)
                lab = np.empty(N_PLANAR, object)
                kl = np.empty(N_PLANAR, object)
                area = 0.0
                pieces = []
                for n, pc in enumerate(PIECES):
                    m = G.in_arc(deg, pc[1] % 360, pc[1] % 360 + pc[2] - pc[1])
                    abc = _piece_abc(pol, pc, mass)
                    r[m] = _r(abc, t_p[m])
                    lab[m], kl[m] = pc[0], pc[3]
                    # exact piece area of the ellipse sector is not needed: use the samples
                    parea = float(np.sum(0.5 * r[m] ** 2) * 2 * np.pi / N_PLANAR)
                    area += parea
                    pieces.append(SimpleNamespace(
                        piece=n, region=pc[0], theta_start_deg=pc[1] % 360,
                        theta_end_deg=pc[1] % 360 + pc[2] - pc[1], klass=pc[3], pusher=pc[4],
                        area=parea, ellipsoid_volume=1.0,
                        ellipse_area=math.pi / math.sqrt(abc[0] * abc[2] - abc[1] ** 2)))
                regions.append(regions_table(case_id=cid, pieces=pieces))
                d = np.column_stack([np.cos(t_p), np.sin(t_p), np.zeros(N_PLANAR)])
                bnd.append(boundary_table(case_id=cid, kind="planar", boundary=_boundary(
                    d, r, region=lab, klass=kl)))
                rs = _r((4.0 * mass ** 2, 0.3, 0.25), t_s)
                zero = np.zeros(N_SECTION)
                for kind in ("ax_alpha", "ay_alpha"):
                    c, s = np.cos(t_s), np.sin(t_s)
                    d = np.column_stack([c, zero, s] if kind == "ax_alpha" else [zero, c, s])
                    bnd.append(boundary_table(case_id=cid, kind=kind, boundary=_boundary(
                        d, rs, region=["P1"] * N_SECTION, klass=["B"] * N_SECTION)))
                # spatial samples on the ellipsoid x^T diag(SPATIAL_Q) x = 1 / mass^2
                ds_ = spatial_directions(N_SPATIAL)
                rsp = 1.0 / (mass * np.sqrt(ds_ ** 2 @ np.array(SPATIAL_Q)))
                bnd.append(boundary_table(case_id=cid, kind="spatial", boundary=_boundary(
                    ds_, rsp, region=np.where(ds_[:, 1] >= 0, "P1", "P2"),
                    klass=["B"] * N_SPATIAL)))
                cases.append(_case_row(cid, i, pol, mu, mass, status="ok", message="",
                                       area=area, area_error=1e-12, volume=area * 3.0,
                                       alpha_max=2.0, alpha_min=2.0, r_min=float(r.min()),
                                       r_max=float(r.max())))
                i += 1
    cases.append(_case_row("demo-bad", i, "class_B", [0.3, 0.3], 3.0, status="singular",
                           message="robot 1: tip Jacobian has rank 1 < 2"))
    regions.append(REGIONS_SCHEMA.empty_table())
    bnd.append(BOUNDARY_SCHEMA.empty_table())
    # two batches, written by storage's writer with its provenance metadata
    chash = hashlib.sha256(raw.encode()).hexdigest()
    size = -(-len(cases) // 2)
    writer = DatasetWriter(root)
    manifest = Manifest(name=name, config_hash=chash, n_cases=len(cases), n_batches=2,
                        batch_size=size)
    meta = part_metadata(config_hash=chash, code={"version": "0.1.0", "git_commit": "abc1234",
                                                  "git_dirty": "false"})
    schema = cases_schema({"mu": "list", "policy": "string", "object.mass": "double"})
    with writer.writing(manifest, fresh=False, config_text=raw, resolved=resolved):
        for batch, sl in enumerate((slice(0, size), slice(size, None))):
            writer.write_batch(batch, {
                "cases": pa.Table.from_pylist(cases[sl], schema=schema),
                "regions": concat(regions[sl], REGIONS_SCHEMA),
                "boundary": concat(bnd[sl], BOUNDARY_SCHEMA)}, meta)
        writer.finish()
    return root


def _boundary(d, r, *, region, klass):
    """A boundary sample (the fields ``Case.boundary`` returns) of radii ``r`` along the
    unit directions ``d`` (N, 3); two robots, zero forces and torques."""
    n = len(r)
    return SimpleNamespace(directions=d, radius=r, point=r[:, None] * d, region=region,
                           klass=klass, pusher=["1"] * n, forces=np.zeros((n, 4)),
                           torques=np.zeros((n, 4)), internal=np.zeros(n))


def _case_row(cid, index, policy, mu, mass, *, status, message, **summary):
    """A cases row of storage's schema (summary numbers null unless given)."""
    row = dict(case_id=cid, case_index=index, batch=0, system="demo", policy=policy, space="planar",
               balance="wrench" if policy == "optimal_wrench" else "force", torque_norm="l2",
               class_b_pusher="best", class_b_squeeze="contact_line", mu=mu, n_robots=2,
               status=status, message=message,
               case=json.dumps(_case_json("demo", policy, mu, mass)), **{"object.mass": mass})
    keys = ("area", "area_error", "volume", "volume_error", "alpha_max", "alpha_min",
            "r_min", "r_max")
    return row | {k: summary.get(k) for k in keys}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return make_dataset(tmp_path_factory.mktemp("data") / "demo")


@pytest.fixture(scope="module")
def report_and_stderr(dataset, tmp_path_factory) -> tuple[Path, str]:
    """The report of ``dataset`` built with ``progress=False``, and what it wrote to stderr."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        out = build_report(dataset, tmp_path_factory.mktemp("rep") / "out", progress=False)
    return out, err.getvalue()


@pytest.fixture(scope="module")
def report(report_and_stderr) -> Path:
    return report_and_stderr[0]


@pytest.fixture(scope="module")
def default_report(dataset, tmp_path_factory) -> tuple[Path, Path, Path, str]:
    """The report of ``dataset`` built with no ``out_dir`` from a fresh working directory,
    with ``progress=True``: (returned path, working directory, the report's directory
    there, what the build wrote to stderr)."""
    cwd = tmp_path_factory.mktemp("cwd")
    err = io.StringIO()
    old = os.getcwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stderr(err):
            out = build_report(dataset, progress=True)
    finally:
        os.chdir(old)
    return out, cwd, cwd / out, err.getvalue()


class _Parser(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.tags, self.links = [], [], []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append(tag)
        if tag == "img":
            self.imgs.append(a.get("src", ""))
        if tag == "a":
            self.links.append(a.get("href", ""))


def test_every_file_exists_and_opens(report):
    assert (report / "index.md").is_file() and (report / "index.html").is_file()
    pngs = sorted((report / "figures").glob("*.png"))
    pdfs = sorted((report / "figures").glob("*.pdf"))
    assert pngs and len(pngs) == len(pdfs)
    for p in pngs:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", p
    for p in pdfs:
        assert p.read_bytes()[:5] == b"%PDF-", p
    names = {p.stem for p in pngs}
    assert "fig-a" in names                              # the config's figure
    assert any(n.startswith("overlay-demo") for n in names)
    assert "sweep-demo-object-mass" in names             # numeric sweep axis
    assert "friction-grid-demo" in names                 # 2 x 2 friction grid
    for stem in ("cases", "regions", "policy_comparison"):
        for ext in ("csv", "md", "tex"):
            f = report / "tables" / f"{stem}.{ext}"
            assert f.is_file() and f.stat().st_size > 0, f
    tex = (report / "tables" / "cases.tex").read_text()
    assert "\\begin{tabular}" in tex and "\\end{tabular}" in tex and "class\\_B" in tex
    # markdown links point at existing files
    md = (report / "index.md").read_text()
    import re
    for link in re.findall(r"\]\(([^)]+)\)", md):
        assert (report / link).is_file(), link
    # the HTML parses, embeds every figure and needs no external resource
    p = _Parser()
    p.feed((report / "index.html").read_text())
    p.close()
    assert "table" in p.tags and p.imgs
    assert all(src.startswith("data:image/png;base64,") for src in p.imgs)
    assert len(p.imgs) == len(pngs)
    # provenance from the Parquet metadata
    assert "abc1234" in md and "0.1.0" in md


def test_tables_content(report, dataset):
    import pandas as pd
    ct = pd.read_csv(report / "tables" / "cases.csv")
    assert len(ct) == 33
    assert set(ct["status"]) == {"ok", "singular"}
    ok = ct[ct["status"] == "ok"]
    assert np.allclose(ok["isotropy"], ok["r_min"] / ok["r_max"])
    pt = pd.read_csv(report / "tables" / "policy_comparison.csv")
    ref = pt[pt["policy"] == "optimal_force"]
    assert np.allclose(ref["area_ratio_to_optimal_force"], 1.0)
    rt = pd.read_csv(report / "tables" / "regions.csv")
    assert set(rt["region"]) == {"C1", "P1", "P2"}


def test_plotted_boundary_matches_dataset(dataset):
    ds = load_dataset(dataset)
    cid = "demo-001"  # class_C, mu (0.3, 0.3), mass 1
    fig = F.case_figure(ds, cid, "test", palette=F.RegionPalette())
    lines = {ln.get_gid(): ln for a in fig.axes for ln in a.get_lines() if ln.get_gid()}
    b = ds.boundary_of(cid, "planar")
    x, y = lines["boundary-planar"].get_xdata(), lines["boundary-planar"].get_ydata()
    assert len(x) == N_PLANAR + 1                       # closed loop
    np.testing.assert_allclose(x[:-1], b["ax"].to_numpy(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(y[:-1], b["ay"].to_numpy(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.hypot(x[:-1], y[:-1]), b["radius"].to_numpy(), rtol=1e-12)
    # the sections
    bx = ds.boundary_of(cid, "ax_alpha")
    np.testing.assert_allclose(lines["boundary-ax_alpha"].get_ydata()[:-1], bx["alpha"], atol=1e-12)
    by = ds.boundary_of(cid, "ay_alpha")
    np.testing.assert_allclose(lines["boundary-ay_alpha"].get_xdata()[:-1], by["ay"], atol=1e-12)
    # the dashed full ellipse of piece 1 is the known ellipse of class_C
    ex, ey = lines["ellipse-1"].get_xdata(), lines["ellipse-1"].get_ydata()
    a, bb, c = ELLIPSES["class_C"]
    np.testing.assert_allclose(a * ex ** 2 + 2 * bb * ex * ey + c * ey ** 2, 1.0, rtol=1e-9)
    assert lines["ellipse-1"].get_linestyle() != "-"
    # equal aspect on the (ax, ay) panel, units on every axis
    assert fig.axes[0].get_aspect() == 1.0
    for ax in fig.axes[:2]:
        assert "m/s" in ax.get_xlabel() and "/s" in ax.get_ylabel()
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_fit_ellipse_is_exact():
    t = np.linspace(0.3, 1.9, 17)
    abc = (3.0, -0.7, 5.0)
    got = G.fit_ellipse(np.degrees(t), _r(abc, t))
    np.testing.assert_allclose(got, abc, rtol=1e-10)
    assert G.ellipse_area(got) == pytest.approx(math.pi / math.sqrt(15 - 0.49))
    assert G.fit_ellipse([0, 1], [1, 1]) is None


def test_failed_cases_are_listed_not_crashing(report):
    md = (report / "index.md").read_text()
    assert "Failed cases" in md
    assert "demo-bad" in md and "singular" in md and "rank 1 < 2" in md
    assert "Fig. Bad" in md and "no figure" in md          # the spec on the failed case
    assert "Fig. Missing" in md and "no case in the dataset matches" in md
    html = (report / "index.html").read_text()
    assert 'class="failed"' in html


def test_default_out_dir_uses_manifest_name(default_report):
    out, cwd, _, _ = default_report
    assert out == Path("reports") / "demo"
    assert (cwd / "reports" / "demo" / "index.html").is_file()


def test_claims_on_synthetic_dataset(dataset):
    ds = load_dataset(dataset)
    ids = identify_systems(ds)
    assert ids.get("I") == "demo"  # 2-link arms, opposed normals
    cl = claim_class_a(ds, ids)
    assert cl.verdict == "shown"
    assert cl.table["same"].all()
    found = {c.key: c for c in check_claims(ds, strict=True)}
    assert found["links"].verdict.startswith("not testable")
    assert found["p1p2"].verdict.startswith("not testable")
    # every optimal_force set here is larger than class_B / class_C except class_B (4, 9)
    # vs optimal_force (3, 5): optimal_force is the larger ellipse, so containment holds
    assert found["containment"].verdict == "shown"


def test_a_failing_claim_raises_when_strict_else_is_an_error_verdict(dataset, monkeypatch):
    def claim_links(ds, ids):
        raise RuntimeError("boom")

    monkeypatch.setattr(claims, "claim_links", claim_links)
    ds = load_dataset(dataset)
    with pytest.raises(RuntimeError, match="boom"):
        check_claims(ds, strict=True)
    shown = {c.key: c for c in check_claims(ds)}
    assert shown["links"].verdict.startswith("not testable")
    assert "check failed: RuntimeError: boom" in shown["links"].summary


def test_region_palette_is_per_palette():
    a, b = F.RegionPalette(), F.RegionPalette()
    assert a.colour("P1") == F.REGION_COLOURS["P1"]
    first, second = a.colour("X"), a.colour("Y")
    assert first != second and a.colour("X") == first
    assert b.colour("Y") == first  # a new palette starts its own cycle


def test_missing_or_foreign_directory_raises(tmp_path):
    with pytest.raises(DatasetError, match="no such dataset"):
        load_dataset(tmp_path / "nope")
    with pytest.raises(DatasetError, match="no manifest.json"):
        build_report(tmp_path, tmp_path / "out")
    (tmp_path / "manifest.json").write_text(json.dumps({"name": "x"}))
    with pytest.raises(DatasetError, match="missing cases.parquet"):
        build_report(tmp_path)
    (tmp_path / "manifest.json").write_text("[1, 2]")
    with pytest.raises(DatasetError, match="foreign manifest"):
        build_report(tmp_path)
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(DatasetError, match="not a directory"):
        build_report(f)


def test_foreign_tables_raise(tmp_path):
    root = tmp_path / "d"
    root.mkdir()
    (root / "manifest.json").write_text(json.dumps({"name": "x"}))
    for t in TABLES:
        (root / f"{t}.parquet").mkdir()
        pq.write_table(pa.table({"foo": [1, 2]}), root / f"{t}.parquet" / "part-0.parquet")
    with pytest.raises(DatasetError, match="missing columns"):
        build_report(root)


def test_cli_report_bad_dir_exits_2(tmp_path, dataset):
    r = subprocess.run([sys.executable, "-m", "pipeline", "report", str(tmp_path / "bad")],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2, r.stderr
    out = tmp_path / "rep"
    r = subprocess.run([sys.executable, "-m", "pipeline", "report", str(dataset), "--out",
                        str(out)], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert (out / "index.html").is_file()


def test_sweep_figure_plots_area_and_volume_and_tells_frictions_apart(dataset):
    ds = load_dataset(dataset)
    g = ds.cases[(ds.cases["status"] == "ok")
                 & ds.cases["friction"].isin(["(0.3, 0.3)", "(0.6, 0.6)"])]
    fig = F.sweep_figure(g, "object.mass", system="demo", fixed=["x = 1"])
    area_ax, vol_ax = fig.axes[:2]
    assert "area" in area_ax.get_ylabel() and "volume" in vol_ax.get_ylabel()
    assert "area and volume" in fig._suptitle.get_text()
    assert "held fixed: x = 1" in fig._suptitle.get_text()
    lines = {ln.get_gid(): ln for ln in vol_ax.get_lines() if ln.get_gid()}
    # the plotted volumes are the dataset's, per policy and friction pair
    for (pol, fr), h in g.groupby(["policy", "friction"]):
        ln = lines[f"sweep-volume-{pol}-{fr}"]
        h = h.sort_values("object.mass")
        np.testing.assert_allclose(ln.get_ydata(), h["volume"], rtol=1e-12)
    # the two friction pairs of one policy differ in style; two policies differ in colour
    a, b = lines["sweep-volume-class_B-(0.3, 0.3)"], lines["sweep-volume-class_B-(0.6, 0.6)"]
    assert (a.get_linestyle(), a.get_marker()) != (b.get_linestyle(), b.get_marker())
    assert a.get_color() == b.get_color()
    assert a.get_color() != lines["sweep-volume-class_C-(0.3, 0.3)"].get_color()
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_sweep_caption_states_what_is_held_fixed(report):
    md = (report / "index.md").read_text()
    cap = next(line for line in md.splitlines()
               if line.startswith("*demo: area of the alpha") and "against" in line)
    assert "(left) and volume of the 3-D set (right) against object.mass" in cap
    # four friction pairs are too many for one plot: one is kept, and the caption says so
    assert "colour: policy, mu = (" in cap and "Held fixed: mu = (" in cap


# ------------------------------------------------------------------- 3-D views


def test_sphere_faces_close_the_sphere_outward():
    d = spatial_directions(200)
    f = G3.sphere_faces(d)
    assert len(f) == 2 * len(d) - 4                        # Euler: V - E + F = 2
    det = np.einsum("ij,ij->i", d[f[:, 0]], np.cross(d[f[:, 1]], d[f[:, 2]]))
    assert np.all(det > 0)                                 # counter-clockwise from outside
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    assert np.all(counts == 2)                             # closed: every edge in two faces
    with pytest.raises(ValueError, match="not on the hull"):
        G3.sphere_faces(np.vstack([d, 0.5 * d[:1]]))


def _mesh_volume(mesh) -> float:
    """Volume of the closed outward mesh by the divergence theorem: sum det[a, b, c] / 6."""
    v = np.array(mesh["vertices"]) * np.array(mesh["scale"])
    f = np.array(mesh["faces"])
    return float(np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])).sum() / 6)


def test_meshes_enclose_the_ellipsoid_volume(dataset):
    semi = 1.0 / np.sqrt(SPATIAL_Q)                        # mass 1
    exact = 4 * np.pi / 3 * np.prod(semi)
    ds = load_dataset(dataset)
    mesh = V.stored_mesh(ds.boundary_of("demo-001", "spatial"), colour_of=F.RegionPalette().colour)
    # inscribed; 162 raw Fibonacci directions miss much of the tips of a 6:1 ellipsoid
    assert 0.75 * exact < _mesh_volume(mesh) < exact
    assert np.all(np.array(mesh["scale"]) <= semi) and np.allclose(mesh["scale"], semi, rtol=0.1)
    assert {lab for lab, _ in mesh["legend"]} == {"P1", "P2"}
    assert dict(mesh["legend"])["P1"] == F.REGION_COLOURS["P1"]
    assert len(mesh["face_colour"]) == len(mesh["faces"])

    # directions uniform in the scaled view: the ellipsoid becomes a sphere there, and a
    # 642-vertex sphere polyhedron holds > 99 % of the ball
    def boundary(d):
        r = 1.0 / np.sqrt(d ** 2 @ np.array(SPATIAL_Q))
        return SimpleNamespace(point=r[:, None] * d, region=np.where(d[:, 2] >= 0, "up", "down"))

    fine = V.case_mesh(SimpleNamespace(boundary=boundary), scale=semi, n=642,
                       colour_of=F.RegionPalette().colour)
    assert 0.99 * exact < _mesh_volume(fine) < exact
    np.testing.assert_allclose(np.linalg.norm(fine["vertices"], axis=1), 1.0, rtol=3e-3)
    np.testing.assert_allclose(fine["scale"], semi, rtol=3e-3)


class _ViewParser(HTMLParser):
    def __init__(self):
        super().__init__()
        self.canvases, self.scripts, self.external = [], [], []
        self._in = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "canvas":
            self.canvases.append(a)
        if tag == "script":
            self._in = a
            self.scripts.append([a, ""])
            if a.get("src"):
                self.external.append(a["src"])
        if tag in ("link", "img") and (a.get("href") or a.get("src") or "").startswith("http"):
            self.external.append(a.get("href") or a.get("src"))

    def handle_data(self, data):
        if self._in is not None:
            self.scripts[-1][1] += data

    def handle_endtag(self, tag):
        if tag == "script":
            self._in = None


def test_html_embeds_the_3d_view_and_its_renderer(report):
    p = _ViewParser()
    p.feed((report / "index.html").read_text())
    assert [c["data-mesh"] for c in p.canvases] == ["mesh-fig-a"]  # the one ok paper figure
    assert p.external == []                                # nothing outside the page
    data = {a.get("id"): text for a, text in p.scripts if a.get("type") == "application/json"}
    mesh = json.loads(data["mesh-fig-a"])
    assert len(mesh["vertices"]) == N_SPATIAL and len(mesh["faces"]) == 2 * N_SPATIAL - 4
    renderer = [text for a, text in p.scripts if not a.get("type")]
    assert len(renderer) == 1 and "getContext(\"2d\")" in renderer[0]
    md = (report / "index.md").read_text()
    assert "Fig. A in 3-D" in md and "stored spatial samples" in md


# ------------------------------------------------- refined boundaries on a real sweep

REAL_CONFIG = """\
name: real
samples: {planar: 72, spatial: 162, sections: 36}
parallel: {workers: 1, batch_size: 2}
sweep:
  mu: [[0.5, 0.5]]
  policy: [class_C, optimal_wrench]
systems:
  case-II:
    object: {mass: 1.0, inertia: 0.16666666666666666}
    robots:
      - links: {length: [1, 1, 1], mass: [1, 1, 1]}
        q_deg: [90, -45, -45]
        contact: {point: [-0.5, 0.0], normal_deg: 0}
      - links: {length: [1, 1, 1], mass: [1, 1, 1]}
        q_deg: [90, 45, 45]
        contact: {point: [0.5, 0.0], normal_deg: 180}
report:
  figures:
    - {id: "Fig. 15a", system: case-II, policy: class_C, mu: [0.5, 0.5]}
"""


def _swept(root: Path, config: str) -> Path:
    """The dataset of a real sweep of the YAML text ``config`` (one worker), in root/data."""
    from pipeline.config import load_sweep
    from pipeline.sweep.runner import run_sweep

    (root / "sweep.yaml").write_text(config)
    run_sweep(load_sweep(root / "sweep.yaml"), out_dir=root / "data", workers=1, progress=False)
    return root / "data"


@pytest.fixture(scope="module")
def real_dataset(tmp_path_factory) -> Path:
    return _swept(tmp_path_factory.mktemp("real"), REAL_CONFIG)


def _polyline_distance(p, x, y):
    """Distance of points p (M, 2) from the closed polyline (x, y) (first point repeated)."""
    a = np.column_stack([x[:-1], y[:-1]])
    b = np.column_stack([x[1:], y[1:]])
    out = np.empty(len(p))
    for k in range(0, len(p), 200):
        q = p[k:k + 200, None, :]
        ab = b - a
        s = np.clip(np.einsum("mij,ij->mi", q - a, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        out[k:k + 200] = np.linalg.norm(q - (a + s[..., None] * ab), axis=2).min(axis=1)
    return out


def test_refined_sections_follow_the_true_boundary(real_dataset):
    import matplotlib.pyplot as plt

    import pipeline
    from pipeline.report.curves import REFINE_TOL

    ds = load_dataset(real_dataset)
    cid = ds.cases[ds.cases["policy"] == "class_C"]["case_id"].iloc[0]
    fig = F.case_figure(ds, cid, "Fig. 15a", palette=F.RegionPalette())
    lines = {ln.get_gid(): ln for a in fig.axes for ln in a.get_lines() if ln.get_gid()}
    axr = fig.axes[1]
    span = np.array([np.diff(axr.get_xlim())[0], np.diff(axr.get_ylim())[0]])
    plt.close(fig)
    # an independent reference: the case built afresh from its JSON, 7200 directions
    case = pipeline.case_from_dict(ds.cases.set_index("case_id").loc[cid, "spec"])
    t = 2 * np.pi * np.arange(7200) / 7200
    r = case.radius(np.column_stack([np.cos(t), np.zeros_like(t), np.sin(t)]))
    ref = np.column_stack([r * np.cos(t), r * np.sin(t)])
    ln = lines["boundary-ax_alpha"]
    x, y = ln.get_xdata(), ln.get_ydata()
    stored = ds.boundary_of(cid, "ax_alpha")
    assert len(x) > len(stored) + 1                         # points were added
    # every stored sample is a vertex of the line
    d = np.hypot(x[:-1, None] - stored["ax"].to_numpy()[None],
                 y[:-1, None] - stored["alpha"].to_numpy()[None])
    assert d.min(axis=0).max() < 1e-12
    # every vertex is on the boundary: its distance from the origin is r of its direction
    th = np.arctan2(y, x)
    np.testing.assert_allclose(np.hypot(x, y), case.radius(
        np.column_stack([np.cos(th), np.zeros_like(th), np.sin(th)])), rtol=1e-9)
    # the reference curve is within REFINE_TOL of the panel from the drawn line
    dev = _polyline_distance(ref / span, x / span[0], y / span[1])
    assert dev.max() < REFINE_TOL
    # the alpha tip: reached by the refined line, not by the 36 stored samples
    tip = ref[:, 1].max()
    assert tip - y.max() < REFINE_TOL * span[1]
    assert tip - stored["alpha"].max() > 10 * REFINE_TOL * span[1]


def test_report_of_a_real_sweep_refines_and_recomputes_the_3d_view(real_dataset, tmp_path):
    import pipeline
    from pipeline.report.curves import Curves

    ds = load_dataset(real_dataset)
    cv = Curves(ds)
    cid = ds.cases[ds.cases["policy"] == "class_C"]["case_id"].iloc[0]
    assert cv.case(cid) is not None and cv.note(cid) == ""
    stored = V.stored_mesh(ds.boundary_of(cid, "spatial"), colour_of=F.RegionPalette().colour)
    mesh = V.case_mesh(cv.case(cid), scale=np.array(stored["scale"]), n=400,
                       colour_of=F.RegionPalette().colour)
    # the vertices are boundary points: |p| = r(p / |p|) of a case built afresh
    case = pipeline.case_from_dict(ds.cases.set_index("case_id").loc[cid, "spec"])
    p = np.array(mesh["vertices"]) * np.array(mesh["scale"])
    n = np.linalg.norm(p, axis=1)
    np.testing.assert_allclose(n, case.radius(p / n[:, None]), rtol=1e-4)   # 5 digits kept
    out = build_report(real_dataset, tmp_path / "rep")
    md = (out / "index.md").read_text()
    assert "Boundaries refined adaptively between the stored samples" in md
    assert "Fig. 15a in 3-D" in md and "2000 directions uniform in the scaled view" in md


def test_progress_bar_on_stderr_only_when_asked(default_report, report_and_stderr):
    err = default_report[3]                     # progress=True
    assert "report demo" in err and "7/7" in err
    assert report_and_stderr[1] == ""           # progress=False


# --------------------------------------- a policy's variants under several torque norms

NORMS_CONFIG = """\
name: norms
samples: {planar: 72, spatial: 0, sections: 0}
parallel: {workers: 1, batch_size: 4}
sweep:
  mu: [[0.5, 0.5], [0.3, 0.7]]
  policy: [optimal_force, optimal_wrench, min_squeeze]
  torque_norm: [l2, linf]
systems:
  case-I:
    object: {mass: 1.0, inertia: 0.16666666666666666}
""" + S.case_I_yaml()


@pytest.fixture(scope="module")
def norms_dataset(tmp_path_factory) -> Path:
    return _swept(tmp_path_factory.mktemp("norms"), NORMS_CONFIG)


def _raw_cases(data: Path):
    import pandas as pd
    raw = pd.read_parquet(data / "cases.parquet")
    assert (raw["status"] == "ok").all() and len(raw) == 12
    raw["mu_key"] = raw["mu"].map(lambda m: tuple(float(x) for x in m))
    return raw


def test_comparison_rows_keep_torque_norms_apart(norms_dataset):
    """Every case is one row of the policy comparison, told apart by its torque norm, and
    its ratio is to optimal_force under the same norm and friction (read from the raw
    cases table): a linf set is not compared with an l2 one."""
    from pipeline.report.tables import comparison_table
    raw = _raw_cases(norms_dataset)
    t = comparison_table(load_dataset(norms_dataset))
    assert len(t) == len(raw) and "torque_norm" in t.columns
    assert not t.duplicated(["friction", "policy", "torque_norm"]).any()
    for _, row in t.iterrows():
        hit = raw[(raw["policy"] == row["policy"]) & (raw["torque_norm"] == row["torque_norm"])
                  & np.isclose(raw["area"], row["area"], rtol=1e-12)]
        assert len(hit) == 1
        ref = raw[(raw["policy"] == "optimal_force") & (raw["torque_norm"] == row["torque_norm"])
                  & (raw["mu_key"] == hit["mu_key"].iloc[0])]
        assert row["area_ratio_to_optimal_force"] == pytest.approx(
            hit["area"].iloc[0] / ref["area"].iloc[0], rel=1e-12)
    # the sets grow with the norm's box: linf contains l2 (|w_j| <= ||w||_2)
    lin = t[t["torque_norm"] == "linf"].set_index(["friction", "policy"])["area"]
    l2 = t[t["torque_norm"] == "l2"].set_index(["friction", "policy"])["area"]
    assert (lin >= l2 * (1 - 1e-9)).all()


def test_containment_claim_pairs_policies_under_one_norm(norms_dataset):
    """min_squeeze is checked inside optimal_wrench once per friction pair and torque norm,
    and each area ratio is that of the raw cases of that norm."""
    raw = _raw_cases(norms_dataset)
    cl = next(c for c in check_claims(load_dataset(norms_dataset)) if c.key == "containment")
    t = cl.table
    assert cl.verdict == claims.SHOWN and len(t) == 4
    assert sorted(t["torque_norm"]) == ["l2", "l2", "linf", "linf"]
    want = sorted(float(raw[(raw["policy"] == "min_squeeze") & (raw["torque_norm"] == n)
                            & (raw["mu_key"] == m)]["area"].iloc[0]
                        / raw[(raw["policy"] == "optimal_wrench") & (raw["torque_norm"] == n)
                              & (raw["mu_key"] == m)]["area"].iloc[0])
                  for n in ("l2", "linf") for m in set(raw["mu_key"]))
    assert sorted(t["area ratio"]) == pytest.approx(want, rel=1e-12)


def test_policy_bars_draw_one_bar_per_variant(norms_dataset):
    """The bars figure has a bar for every case (policy x torque norm x friction pair),
    each as high as that case's area, and a legend entry per variant."""
    from pipeline.report.tables import comparison_table
    raw = _raw_cases(norms_dataset)
    fig = F.policy_bars(comparison_table(load_dataset(norms_dataset)), "norms")
    ax = fig.axes[0]
    heights = sorted(p.get_height() for p in ax.patches)
    assert heights == pytest.approx(sorted(raw["area"]), rel=1e-12)
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert len(labels) == 6 and "optimal_wrench (torque_norm linf)" in labels
    import matplotlib.pyplot as plt
    plt.close(fig)


SYSTEM_AXIS_CONFIG = """\
name: system-axis
samples: {planar: 36, spatial: 0, sections: 0}
parallel: {workers: 1, batch_size: 10}
sweep:
  policy: [class_C, optimal_force]
systems:
  with-axis:
""" + S.case_I_yaml(mu=0.5) + """\
    sweep:
      robots.0.q_deg.1: [-90.0, -60.0]
  without:
""" + S.case_I_yaml(mu=0.3)


def test_comparison_keeps_the_systems_without_an_axis(tmp_path):
    """An axis of one system only is null in the other system's cases; the comparison table
    still has one row per case (its docstring), each with the raw case's area, and its
    ratio to optimal_force of the same system and axis value. (It grouped with pandas'
    default dropna=True and lost every case of the system without the axis; a dataset of
    a planar and a spatial system with their own axes lost all rows and the report failed
    with KeyError 'system'.)"""
    import pandas as pd

    from pipeline.report.tables import comparison_table
    data = _swept(tmp_path, SYSTEM_AXIS_CONFIG)
    raw = pd.read_parquet(data / "cases.parquet")
    t = comparison_table(load_dataset(data))
    assert len(t) == len(raw) == 6
    assert t["system"].value_counts().to_dict() == {"with-axis": 4, "without": 2}
    for _, row in t.iterrows():
        same = raw[(raw["system"] == row["system"])]
        if row["system"] == "with-axis":
            same = same[same["robots.0.q_deg.1"] == row["robots.0.q_deg.1"]]
        hit = same[same["policy"] == row["policy"]]
        ref = same[same["policy"] == "optimal_force"]
        assert len(hit) == 1 and len(ref) == 1
        assert row["area"] == hit["area"].iloc[0]
        assert row["area_ratio_to_optimal_force"] == pytest.approx(
            hit["area"].iloc[0] / ref["area"].iloc[0], rel=1e-12)


def test_paper_claims_read_the_cases_of_the_systems_own_norm(norms_dataset):
    """The paper's claims are under its norm: with torque_norm swept they read the l2 cases
    only (the config sets no other), the containment check every norm."""
    ds = load_dataset(norms_dataset)
    raw = _raw_cases(norms_dataset)
    paper = claims._base(ds)
    assert set(paper["torque_norm"]) == {"l2"}
    assert sorted(paper["case_id"]) == sorted(raw.loc[raw["torque_norm"] == "l2", "case_id"])
    assert len(claims._base(ds, any_norm=True)) == len(raw)


def test_gravity_figures_draw_each_torque_norm_apart(tmp_path):
    """The gravity section's boundary figure has a panel per policy variant, and each panel
    draws the stored boundary of the case of its own torque norm (read from the raw table)."""
    import matplotlib.pyplot as plt
    import pandas as pd

    from pipeline.report import bias
    text = NORMS_CONFIG.replace("name: norms", "name: norms-g").replace(
        "  mu: [[0.5, 0.5], [0.3, 0.7]]\n  policy: [optimal_force, optimal_wrench, min_squeeze]\n",
        "  gravity: [[0.0, 0.0], [0.0, -9.81]]\n  policy: [optimal_wrench]\n").replace(
        "    object: {mass: 1.0,", "    mu: [0.5, 0.5]\n    object: {mass: 0.2,").replace(
        "mass: [1, 1]}", "mass: [1, 1], torque_limit: [40, 30]}")
    data = _swept(tmp_path, text)
    raw = pd.read_parquet(data / "cases.parquet")
    bnd = pd.read_parquet(data / "boundary.parquet")
    assert len(raw) == 4 and (raw["status"] == "ok").all()
    ds = load_dataset(data)
    frame = bias.bias_frame(ds)
    fig = bias._boundaries_figure(ds, frame, "t")
    axes = [a for a in fig.axes if a.get_title()]
    assert [a.get_title().replace("\n", " ") for a in axes] == [
        "optimal_wrench", "optimal_wrench (torque_norm linf)"]
    for a, norm in zip(axes, ("l2", "linf")):
        lines = [ln for ln in a.get_lines() if len(ln.get_xdata()) > 2]
        assert len(lines) == 2                          # one per gravity vector
        want = set()
        for cid in raw.loc[raw["torque_norm"] == norm, "case_id"]:
            b = bnd[(bnd["case_id"] == cid) & (bnd["kind"] == "planar")].sort_values("k")
            want.add(round(float(b["ax"].sum()), 9))
        got = {round(float(np.sum(ln.get_xdata()[:-1])), 9) for ln in lines}
        assert got == want
    plt.close(fig)


def test_gravity_figures_hold_the_other_axes_fixed(tmp_path, monkeypatch):
    """With a posture axis and two friction pairs beside the gravity axis, the gravity
    section's figures draw the cases at the posture's base value and the first friction
    pair only (one point per gravity direction on each line, the panel's boundaries those
    of exactly those cases, read from the raw tables) and say so; the table keeps every
    case with the posture and friction as columns. (Before, a line ran through all postures
    and frictions at one gravity direction, and a panel drew whichever case came first.)"""
    import matplotlib.pyplot as plt
    import pandas as pd

    from pipeline.report import bias
    from pipeline.report.document import Figure, Table
    text = NORMS_CONFIG.replace("name: norms", "name: held").replace(
        "  policy: [optimal_force, optimal_wrench, min_squeeze]\n  torque_norm: [l2, linf]\n",
        "  gravity: [[0.0, -2.0], [2.0, 0.0]]\n  robots.0.q_deg.1: [-90.0, -60.0]\n"
        "  policy: [optimal_force]\n").replace(
        "mass: [1, 1]}", "mass: [1, 1], torque_limit: [40, 30]}")
    data = _swept(tmp_path, text)
    raw = pd.read_parquet(data / "cases.parquet")
    assert len(raw) == 8 and (raw["status"] == "ok").all()
    shown = raw[(raw["robots.0.q_deg.1"] == -90.0)
                & raw["mu"].map(lambda m: list(m) == [0.5, 0.5])]
    assert len(shown) == 2                              # one per gravity vector
    ds = load_dataset(data)
    drawn = {}
    for name in ("_sweep_figure", "_boundaries_figure"):
        orig = getattr(bias, name)

        def spy(*args, _orig=orig, _name=name):
            drawn[_name] = set(args[-2]["case_id"])     # the cases frame the figure gets
            return _orig(*args)
        monkeypatch.setattr(bias, name, spy)
    blocks = bias.bias_section(ds, tmp_path / "fig")
    assert drawn == {"_sweep_figure": set(shown["case_id"]),
                     "_boundaries_figure": set(shown["case_id"])}
    figs = [b for b in blocks if isinstance(b, Figure)]
    assert len(figs) == 2
    assert all("Held fixed: robots.0.q_deg.1 = -90, mu = (0.5, 0.5)." in f.caption for f in figs)
    (table,) = [b for b in blocks if isinstance(b, Table)]
    assert len(table.frame) == len(raw)
    assert {"friction", "robots.0.q_deg.1"} <= set(table.frame.columns)
    # each line of the hold-torque figure: one point per gravity direction
    frame = bias.bias_frame(ds)
    fig = bias._sweep_figure(frame[frame["case_id"].isin(shown["case_id"])], "t")
    for ax in fig.axes[:2]:
        for ln in ax.get_lines():
            x = np.asarray(ln.get_xdata(), float)
            assert len(x) in (0, 2) and len(set(x)) == len(x)
    plt.close("all")


@pytest.fixture(scope="module")
def hold_dataset(tmp_path_factory) -> Path:
    """Case I under gravity, optimal_wrench, l2 and linf: under l2 it cannot hold its
    object (hold torque > 1), under linf it can."""
    text = NORMS_CONFIG.replace("name: norms", "name: norms-g1").replace(
        "  mu: [[0.5, 0.5], [0.3, 0.7]]\n  policy: [optimal_force, optimal_wrench, min_squeeze]\n",
        "  policy: [optimal_wrench]\n").replace(
        "    object: {mass: 1.0,", "    mu: [0.5, 0.5]\n    gravity: [0.0, -9.81]\n"
        "    object: {mass: 0.2,").replace(
        "mass: [1, 1]}", "mass: [1, 1], torque_limit: [10, 7.5]}")
    return _swept(tmp_path_factory.mktemp("hold"), text)


def test_gravity_legend_names_the_vectors_when_the_first_panel_failed(hold_dataset):
    """The boundary figure's legend lists the gravity vectors drawn in any panel: under l2
    case I cannot hold its object (the first panel draws no line) while under linf it can.
    (The legend took the first panel's lines only, and was an empty title.)"""
    import matplotlib.pyplot as plt
    import pandas as pd

    from pipeline.report import bias
    data = hold_dataset
    raw = pd.read_parquet(data / "cases.parquet").set_index("torque_norm")
    assert raw.loc["l2", "status"] == "cannot_hold" and raw.loc["linf", "status"] == "ok"
    ds = load_dataset(data)
    fig = bias._boundaries_figure(ds, bias.bias_frame(ds), "t")
    (legend,) = fig.legends
    assert [t.get_text() for t in legend.get_texts()] == ["g = (0, -9.81)"]
    plt.close(fig)


def test_an_empty_set_is_a_result_not_a_failure(hold_dataset, tmp_path):
    """A cannot_hold case is computed (its area and volume are 0 in the cases table, as the
    runner documents): the report lists it under the cases with an empty set, not under the
    failed cases, and the comparison table shows its 0 area and volume, not blanks."""
    import pandas as pd

    from pipeline.report import tables as T
    raw = pd.read_parquet(hold_dataset / "cases.parquet").set_index("torque_norm")
    assert raw.loc["l2", "status"] == "cannot_hold"
    assert raw.loc["l2", "area"] == 0.0 and raw.loc["l2", "hold_torque"] > 1.0
    ds = load_dataset(hold_dataset)
    assert list(ds.empty_cases["case_id"]) == [raw.loc["l2", "case_id"]]
    assert not len(ds.failed_cases)
    ct = T.comparison_table(ds).set_index("torque_norm")
    assert ct.loc["l2", "area"] == 0.0
    np.testing.assert_equal(ct.loc["l2", "volume"], raw.loc["l2", "volume"])   # 0, or NaN
    assert ct.loc["linf", "area"] == pytest.approx(raw.loc["linf", "area"], rel=1e-12)
    out = build_report(hold_dataset, tmp_path / "out", progress=False)
    md = (out / "index.md").read_text()
    assert "Failed cases" not in md and "## Cases with an empty set" in md
    assert "2 cases (1 ok, 1 with an empty set, 0 failed)" in md
    html = (out / "index.html").read_text()
    assert 'class="failed"' not in html


def test_case_titles_name_the_variant(norms_dataset):
    """A case figure's title names the torque norm of a non-default variant (the raw
    table's torque_norm), so that two figures of one policy are told apart."""
    ds = load_dataset(norms_dataset)
    raw = _raw_cases(norms_dataset).set_index("case_id")
    for cid, row in ds.cases.set_index("case_id").iterrows():
        title = F.case_title(row.rename(cid))
        assert ("(torque_norm linf)" in title) == (raw.loc[cid, "torque_norm"] == "linf")


def test_gravity_ticks_tell_two_sizes_along_one_direction_apart():
    """The hold-torque figure's x axis: one tick per gravity vector, g = 0 first; by
    direction (deg from +x, atan2) where every nonzero vector has one size, else by the
    vectors (two sizes along -y shared the tick -90 and drew a vertical line)."""
    import pandas as pd

    from pipeline.report.bias import gravity_ticks

    def frame(vectors):
        g = np.array(vectors, float)
        n = np.hypot(g[:, 0], g[:, 1])
        deg = np.where(n > 0, np.degrees(np.arctan2(g[:, 1], g[:, 0])), np.nan)
        return pd.DataFrame({"gx": g[:, 0], "gy": g[:, 1], "g_norm": n, "g_deg": deg})

    x, names, label = gravity_ticks(frame([(0, -9.81), (0, 0), (0, -4), (0, -9.81)]))
    assert names == ["(0, 0)", "(0, -4)", "(0, -9.81)"] and "vector" in label
    assert list(x) == [2, 0, 1, 2]
    x, names, label = gravity_ticks(frame([(9.81, 0), (0, -9.81), (0, 0)]))
    assert names == ["none", "-90", "0"] and "direction" in label
    assert list(x) == [2, 1, 0]


def test_policy_bars_show_each_system_at_its_base_case(dataset, tmp_path, monkeypatch):
    """The bars hold the other sweep axes at the system's base value (object.mass = 1, the
    resolved config's) and say so: one bar per friction pair and policy, each the area of
    that case in the cases table (the bars took the first row of each pair, whatever its
    mass, without saying which)."""
    from pipeline import report as R
    from pipeline.report import tables as T
    ds = load_dataset(dataset)
    seen = []
    real = F.policy_bars
    monkeypatch.setattr(F, "policy_bars", lambda g, title: seen.append(g) or real(g, title))
    blocks = R._comparison_section(ds, T.comparison_table(ds), {}, tmp_path)
    (g,) = seen
    base = ds.cases[(ds.cases["object.mass"] == 1.0) & (ds.cases["status"] == "ok")]
    want = sorted(zip(base["friction"].astype(str), base["policy"], base["area"]))
    got = g[g["status"] == "ok"]
    assert sorted(zip(got["friction"].astype(str), got["policy"], got["area"])) == want
    (fig,) = [b for b in blocks if isinstance(b, R.Figure)]
    assert "Held fixed: object.mass = 1" in fig.caption


def test_alpha_sections_of_an_empty_set_keep_unit_axes():
    """Every radius 0 (an empty set, e.g. two frictionless contacts under the wrench
    balance): the angular sections are drawn on axes of +-1.12, not a singular range
    (matplotlib warned and picked one itself)."""
    import warnings

    import matplotlib.pyplot as plt

    from pipeline.report import figures

    t = np.linspace(0.0, 2 * np.pi, 24, endpoint=False)
    d = np.column_stack([np.cos(t), np.zeros_like(t), np.sin(t)])
    fig, ax = plt.subplots()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        figures.draw_alpha_sections(ax, {"ax_alpha": (d, np.zeros(t.size))})
    assert ax.get_xlim() == pytest.approx((-1.12, 1.12))
    assert ax.get_ylim() == pytest.approx((-1.12, 1.12))
    plt.close(fig)
