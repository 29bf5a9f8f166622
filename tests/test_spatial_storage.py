"""Schema 3 for spatial cases: the new columns and their null/0 conventions, 6-D boundary
rows, the direction sets of spatial cases, and a sweep of spatial (and planar) systems run
with a test double of the mechanics (the storage and runner logic alone)."""
from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pyarrow as pa
import pytest
import spatial_config_systems as SS
import systems as S

import pipeline
from pipeline.config import parse_sweep
from pipeline.config.yaml_io import parse_yaml
from pipeline.errors import SingularArmError
from pipeline.mechanics import directions as dirs
from pipeline.mechanics.case import Boundary, Piece
from pipeline.mechanics.spatial.spec import SpatialCaseSpec
from pipeline.storage import parquet as storage
from pipeline.storage import read_table
from pipeline.storage.schema import BOUNDARY_SCHEMA, CASE_FIXED_COLUMNS, cases_schema
from pipeline.sweep.runner import run_sweep

# ---------------------------------------------------------------------------------- schema


def test_cases_columns_of_schema_3():
    """The spatial columns come after the schema-2 ones, before the axes and ``case``."""
    schema2 = ["case_id", "case_index", "batch", "system", "policy", "balance", "torque_norm",
               "class_b_pusher", "class_b_squeeze", "mu", "n_robots", "status", "message",
               "area", "area_error", "volume", "volume_error", "alpha_max", "alpha_min",
               "r_min", "r_max", "hold_torque"]
    new = ["space", "volume_linear", "volume_linear_error", "volume_angular",
           "volume_angular_error"]
    assert list(CASE_FIXED_COLUMNS) == schema2 + new + ["case"]
    schema = cases_schema({"robots.0.q_deg.3": "double", "mu": "list"})
    assert schema.names == schema2 + new + ["robots.0.q_deg.3", "case"]
    assert schema.field("space").type == pa.string()
    assert all(schema.field(c).type == pa.float64() for c in new[1:])


def test_boundary_columns_of_schema_3():
    schema2 = ["case_id", "kind", "k", "dx", "dy", "dalpha", "radius", "ax", "ay", "alpha",
               "region", "klass", "pusher", "forces", "torques", "internal"]
    new = ["dz", "dalpha_x", "dalpha_y", "az", "alpha_x", "alpha_y"]
    assert BOUNDARY_SCHEMA.names == schema2 + new
    assert all(BOUNDARY_SCHEMA.field(c).type == pa.float64() for c in new)


def _boundary(d: np.ndarray, r: np.ndarray, m: int, width: int) -> Boundary:
    n = len(d)
    return Boundary(d, r, d * r[:, None], np.array(["spatial"] * n), np.array(["exact"] * n),
                    np.array([""] * n), np.arange(n * width * m, dtype=float).reshape(n, -1),
                    np.ones((n, 5)), np.full(n, 2.0))


def test_planar_rows_have_zero_spatial_components():
    d = dirs.planar(6)
    d[:, 2] = 0.25
    r = np.linspace(1, 2, 6)
    t = storage.boundary_table(case_id="c", kind="planar", boundary=_boundary(d, r, 2, 2))
    df = t.to_pandas()
    assert np.array_equal(df[["dx", "dy", "dalpha"]].to_numpy(), d)
    assert np.array_equal(df[["ax", "ay", "alpha"]].to_numpy(), d * r[:, None])
    for c in ("dz", "dalpha_x", "dalpha_y", "az", "alpha_x", "alpha_y"):
        assert (df[c] == 0.0).all()
    assert df["forces"].map(len).eq(4).all()


def test_spatial_rows_map_the_six_components():
    """u = (ax, ay, az, alpha_x, alpha_y, alpha_z): alpha_z is the planar ``alpha``."""
    rng = np.random.default_rng(3)
    d = rng.normal(size=(5, 6))
    r = rng.uniform(1, 2, size=5)
    t = storage.boundary_table(case_id="c", kind="linear", boundary=_boundary(d, r, 3, 3))
    df = t.to_pandas()
    cols = ["dx", "dy", "dz", "dalpha_x", "dalpha_y", "dalpha"]
    assert np.array_equal(df[cols].to_numpy(), d)
    assert np.array_equal(df[["ax", "ay", "az", "alpha_x", "alpha_y", "alpha"]].to_numpy(),
                          d * r[:, None])
    assert df["forces"].map(len).eq(9).all()            # three components per contact
    assert df["k"].tolist() == list(range(5))


def test_other_widths_are_refused():
    d = np.ones((2, 4))
    with pytest.raises(ValueError, match="3 \\(planar\\) or 6 \\(spatial\\)"):
        storage.boundary_table(case_id="c", kind="x", boundary=_boundary(d, np.ones(2), 2, 2))


# ---------------------------------------------------------------------------------- directions

def fibonacci(n: int) -> np.ndarray:
    """The Fibonacci sphere, written out here: z_k = 1 - (2k + 1)/n, phi_k = k * golden."""
    k = np.arange(n)
    z = 1 - (2 * k + 1) / n
    phi = k * np.pi * (3 - np.sqrt(5))
    rho = np.sqrt(1 - z * z)
    return np.column_stack([rho * np.cos(phi), rho * np.sin(phi), z])


def test_spatial_direction_sets():
    n = 50
    lin, ang, pl = dirs.linear(n), dirs.angular(n), dirs.planar_6d(12)
    assert lin.shape == ang.shape == (n, 6) and pl.shape == (12, 6)
    assert np.allclose(lin[:, :3], fibonacci(n), atol=1e-15) and not lin[:, 3:].any()
    assert np.allclose(ang[:, 3:], fibonacci(n), atol=1e-15) and not ang[:, :3].any()
    t = 2 * np.pi * np.arange(12) / 12
    assert np.allclose(pl[:, :2], np.column_stack([np.cos(t), np.sin(t)])) and not pl[:, 2:].any()
    for d in (lin, ang, pl):
        assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    kinds = [k for k, _ in dirs.spatial_sample_directions(planar_n=4, spatial_n=0)]
    assert kinds == ["planar"]
    kinds = [k for k, _ in dirs.spatial_sample_directions(planar_n=4, spatial_n=3)]
    assert kinds == list(dirs.SPATIAL_KINDS) == ["planar", "linear", "angular"]


# ---------------------------------------------------------------------------------- sweeps

class FakeSpatialCase:
    """A stand-in for the mechanics' cases, planar and spatial, set by the object mass:
    1 ok, 2 singular, 3 cannot hold (hold torque 1.5, radius 0), 4 infeasible (radius 0)."""

    def __init__(self, spec):
        self.spec = spec
        self.kind = spec.object_mass
        self.spatial = isinstance(spec, SpatialCaseSpec)
        if self.kind == 2:
            raise SingularArmError("robot 1: the tip Jacobian has rank 2 < 3")

    def boundary(self, d):
        d = np.asarray(d, float)
        assert d.shape[1] == (6 if self.spatial else 3)
        n, m = len(d), self.spec.m
        r = np.zeros(n) if self.kind in (3, 4) else np.full(n, 2.0)
        width = 3 if self.spatial else 2
        nw = sum(len(rb.q_deg) for rb in self.spec.robots)
        return Boundary(d, r, d * r[:, None], np.array(["spatial"] * n),
                        np.array(["exact"] * n), np.array([""] * n),
                        np.ones((n, width * m)), np.ones((n, nw)), np.zeros(n))

    def pieces(self):
        if self.spatial:
            return []
        return [Piece(0, "C1", 0.0, 360.0, "A", "1", float(np.pi), None, None)]

    def summary(self, *, volume: bool):
        zero = self.kind in (3, 4)
        out = dict(area=0.0 if zero else 4 * np.pi, area_error=0.0, volume=None,
                   volume_error=None, alpha_max=0.0 if zero else 2.0,
                   alpha_min=0.0 if zero else 2.0, r_min=0.0 if zero else 2.0,
                   r_max=0.0 if zero else 2.0, hold_torque=1.5 if self.kind == 3 else 0.25,
                   volume_linear=None, volume_linear_error=None, volume_angular=None,
                   volume_angular_error=None)
        if volume and self.spatial:
            v = 0.0 if zero else 32 * np.pi / 3
            out.update(volume_linear=v, volume_linear_error=1e-3, volume_angular=v,
                       volume_angular_error=2e-3)
        elif volume:
            out.update(volume=0.0 if zero else 1.0, volume_error=0.0)
        return out


def sweep_mixed(tmp_path, *, spatial: int):
    planar = S.case_I_dict()
    text = SS.sweep_yaml({"planar": planar, "box": SS.two_arm3_dict()},
                         sweep={"object.mass": [1, 2, 3, 4]},
                         samples={"planar": 8, "spatial": spatial, "sections": 4},
                         batch_size=3)
    cfg = parse_sweep(parse_yaml(text, source="s.yaml"), source="s.yaml", text=text)
    out = tmp_path / "d"
    summary = run_sweep(cfg, out_dir=out, workers=1, progress=False,
                        case_factory=FakeSpatialCase)
    return cfg, out, summary


@pytest.fixture(scope="module")
def mixed(tmp_path_factory):
    return sweep_mixed(tmp_path_factory.mktemp("mixed"), spatial=10)


def test_cases_rows_of_planar_and_spatial_cases(mixed):
    cfg, out, summary = mixed
    assert summary.status_counts == {"cannot_hold": 2, "infeasible": 2, "ok": 2, "singular": 2}
    cases = read_table(out, "cases").set_index(["system", "object.mass"])
    assert cases["space"].to_dict() == {**{("planar", m): "planar" for m in (1., 2., 3., 4.)},
                                        **{("box", m): "spatial" for m in (1., 2., 3., 4.)}}
    box, plan = cases.loc["box"], cases.loc["planar"]
    assert box["class_b_pusher"].isna().all() and box["class_b_squeeze"].isna().all()
    assert (plan["class_b_pusher"] == "best").all()
    assert box["status"].to_dict() == {1.0: "ok", 2.0: "singular", 3.0: "cannot_hold",
                                       4.0: "infeasible"}
    assert box.loc[1.0, "volume_linear"] == pytest.approx(32 * np.pi / 3)
    assert box.loc[1.0, "volume_angular_error"] == 2e-3
    assert box["volume"].isna().all()                       # volume is planar's
    for c in ("volume_linear", "volume_linear_error", "volume_angular", "volume_angular_error"):
        assert plan[c].isna().all()                         # and these spatial
        assert pd.isna(box.loc[2.0, c])                     # failed case: null numbers
    assert box.loc[3.0, "hold_torque"] == 1.5 and box.loc[3.0, "volume_linear"] == 0.0
    assert box.loc[1.0, "n_robots"] == 2 and list(box.loc[1.0, "mu"]) == [0.5, 0.5]
    spec = json.loads(box.loc[1.0, "case"])
    assert spec["space"] == "spatial" and "urdf_xml" not in json.dumps(spec)


def test_boundary_rows_of_spatial_cases(mixed):
    cfg, out, _ = mixed
    cases = read_table(out, "cases")
    b = read_table(out, "boundary").merge(cases[["case_id", "space", "status"]], on="case_id")
    spatial = b[b.space == "spatial"]
    assert set(spatial["status"]) == {"ok", "cannot_hold", "infeasible"}
    per_case = spatial.groupby(["case_id", "kind"]).size().unstack()
    assert (per_case["planar"] == 8).all() and (per_case["linear"] == 10).all()
    assert (per_case["angular"] == 10).all() and list(per_case.columns) == ["angular", "linear",
                                                                           "planar"]
    planar_kinds = set(b[b.space == "planar"]["kind"])
    assert planar_kinds == {"planar", "spatial", "ax_alpha", "ay_alpha"}
    one = spatial[spatial.case_id == spatial.case_id.iloc[0]]
    six = ["dx", "dy", "dz", "dalpha_x", "dalpha_y", "dalpha"]
    lin = one[one.kind == "linear"].sort_values("k")[six].to_numpy()
    ang = one[one.kind == "angular"].sort_values("k")[six].to_numpy()
    pl = one[one.kind == "planar"].sort_values("k")[six].to_numpy()
    assert np.allclose(lin[:, :3], fibonacci(10), atol=1e-15) and not lin[:, 3:].any()
    assert np.allclose(ang[:, 3:], fibonacci(10), atol=1e-15) and not ang[:, :3].any()
    t = 2 * np.pi * np.arange(8) / 8
    assert np.allclose(pl[:, :2], np.column_stack([np.cos(t), np.sin(t)]))
    assert spatial["forces"].map(len).eq(6).all()
    assert b[b.space == "planar"]["forces"].map(len).eq(4).all()
    for c in ("dz", "dalpha_x", "dalpha_y", "az", "alpha_x", "alpha_y"):
        assert (b[b.space == "planar"][c] == 0.0).all()
    regions = read_table(out, "regions").merge(cases[["case_id", "space"]], on="case_id")
    assert set(regions["space"]) == {"planar"}          # spatial cases have no pieces


def test_volumes_are_null_without_spatial_samples(tmp_path):
    _, out, _ = sweep_mixed(tmp_path, spatial=0)
    cases = read_table(out, "cases")
    for c in ("volume", "volume_linear", "volume_angular", "volume_linear_error"):
        assert cases[c].isna().all()
    kinds = set(read_table(out, "boundary").merge(cases, on="case_id")
                .query("space == 'spatial'")["kind"])
    assert kinds == {"planar"}


def test_a_mixed_dataset_reads_with_one_schema(mixed):
    _, out, _ = mixed
    ds = pipeline.load(out)
    assert ds.manifest["complete"] is True and ds.manifest["schema_version"] == "4"
    assert set(ds.cases["space"]) == {"planar", "spatial"}


def test_readme_snippets_for_spatial_rows(mixed):
    """The README's pandas, polars and DuckDB snippets for spatial rows run on a dataset and
    select what they say."""
    pytest.importorskip("polars")
    pytest.importorskip("duckdb")
    from pathlib import Path

    _, out, _ = mixed
    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    part = readme.split("Spatial rows (schemas 3 and 4)")[1].split("Rebuild a case")[0]
    blocks = [b.split("```", 1)[0] for b in part.split("```python\n")[1:]]
    assert len(blocks) == 3
    env: dict = {}
    for code in blocks:
        exec(code.replace("data/spatial", str(out)), env)  # noqa: S102 -- our own README
    assert set(env["spatial"]["space"]) == {"spatial"}
    ok = read_table(out, "cases").query("space == 'spatial' and status != 'singular'")
    assert len(env["lin"]) == 10 * len(ok) and set(env["lin"]["system"]) == {"box"}
    assert env["ang"].height == 10 * len(ok)


# ---------------------------------------------------------------------------------- real cases

@pytest.fixture(scope="module")
def real(tmp_path_factory):
    """A small sweep of real spatial cases (two test arms squeezing a 1 kg box against
    gravity): ok, cannot hold (a 200 kg box), singular (an arm stretched along its first
    joint's axis)."""
    tmp = tmp_path_factory.mktemp("real")
    text = SS.sweep_yaml({"box": SS.two_arm3_dict()},
                         sweep={"object.mass": [1.0, 200.0],
                                "robots.0.q_deg": [[0.0, 30.0, 60.0], [0.0, 0.0, 0.0]]},
                         samples={"planar": 12, "spatial": 8, "sections": 0}, batch_size=2)
    cfg = parse_sweep(parse_yaml(text, source="s.yaml"), source="s.yaml", text=text)
    summary = run_sweep(cfg, out_dir=tmp / "d", workers=1, progress=False)
    return cfg, tmp / "d", summary


def test_real_spatial_sweep_statuses(real):
    cfg, out, summary = real
    assert summary.status_counts == {"cannot_hold": 1, "ok": 1, "singular": 2}
    cases = read_table(out, "cases")
    ok = cases[cases.status == "ok"].iloc[0]
    assert ok["object.mass"] == 1.0 and 0 < ok["hold_torque"] < 1
    assert ok["area"] > 0 and ok["volume_linear"] > 0 and ok["r_max"] >= ok["r_min"] > 0
    # two contacts on the x axis through the mass centre: no spin about x, a flat angular set
    assert ok["volume_angular"] == 0.0
    held = cases[cases.status == "cannot_hold"].iloc[0]
    assert held["hold_torque"] > 1 and held["area"] == 0 and held["volume_linear"] == 0
    singular = cases[cases.status == "singular"]
    assert singular["message"].str.contains("rank < 3").all()
    assert singular[["area", "hold_torque", "volume_linear"]].isna().all().all()
    b = read_table(out, "boundary")
    assert set(b["case_id"]) == {ok["case_id"], held["case_id"]}
    assert (b[b.case_id == held["case_id"]]["radius"] == 0).all()


def test_real_boundary_rows_satisfy_newton_euler_and_the_cones(real):
    """At every stored boundary point of the ok case (optimal_wrench: wrench balance, no
    velocity): sum f_i = m0 (a - g), sum r_i x f_i = I0 alpha; each f_i in its circular cone;
    the weighted joint torques on the boundary of the l2 budget."""
    _, out, _ = real
    cases = read_table(out, "cases")
    ok = cases[cases.status == "ok"].iloc[0]
    spec = json.loads(ok["case"])
    m0 = spec["object"]["mass"]
    inertia = np.array(spec["object"]["inertia"])
    g = np.array(spec["gravity"])
    r = np.array([rb["contact"]["point"] for rb in spec["robots"]])
    n = np.array([rb["contact"]["normal"] for rb in spec["robots"]])
    mu = np.array([rb["contact"]["mu"] for rb in spec["robots"]])
    b = read_table(out, "boundary")
    b = b[b.case_id == ok["case_id"]]
    assert b.groupby("kind").size().to_dict() == {"planar": 12, "linear": 8, "angular": 8}
    u = b[["ax", "ay", "az", "alpha_x", "alpha_y", "alpha"]].to_numpy()
    d = b[["dx", "dy", "dz", "dalpha_x", "dalpha_y", "dalpha"]].to_numpy()
    assert np.allclose(u, b["radius"].to_numpy()[:, None] * d, rtol=1e-12, atol=1e-12)
    for (_, row), ui in zip(b.iterrows(), u):
        f = np.asarray(row["forces"]).reshape(2, 3)
        scale = max(1.0, np.abs(f).max())
        assert np.allclose(f.sum(axis=0), m0 * (ui[:3] - g), atol=1e-6 * scale)
        assert np.allclose(np.cross(r, f).sum(axis=0), inertia @ ui[3:], atol=1e-6 * scale)
        fn = (f * n).sum(axis=1)
        tangential = np.linalg.norm(f - fn[:, None] * n, axis=1)
        assert np.all(tangential <= mu * fn + 1e-6 * scale)
        if row["radius"] > 0:
            assert np.linalg.norm(row["torques"]) == pytest.approx(1.0, abs=1e-6)
        assert len(row["torques"]) == 6


def test_real_rows_rebuild_from_the_case_json(real):
    _, out, _ = real
    cases = read_table(out, "cases")
    ok = cases[cases.status == "ok"].iloc[0]
    case = pipeline.case_from_dict(json.loads(ok["case"]))
    b = read_table(out, "boundary")
    b = b[(b.case_id == ok["case_id"]) & (b.kind == "linear")].sort_values("k")
    d = b[["dx", "dy", "dz", "dalpha_x", "dalpha_y", "dalpha"]].to_numpy()
    assert np.allclose(case.radius(d), b["radius"].to_numpy(), rtol=1e-9, atol=0)
    assert case.hold_torque == ok["hold_torque"]
