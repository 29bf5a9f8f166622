"""Dataset storage: readers (pandas, polars, DuckDB), schema, provenance metadata, manifest,
the ``case`` JSON round trip."""
from __future__ import annotations

import hashlib
import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

import pipeline
from pipeline.config import case_id, config_hash, load_sweep, resolve_case
from pipeline.errors import DatasetError, SingularArmError
from pipeline.storage import parquet as storage
from pipeline.storage import read_dataset, read_provenance, read_table
from pipeline.storage.schema import (
    BOUNDARY_SCHEMA,
    REGIONS_SCHEMA,
    TABLES,
    cases_schema,
)
from pipeline.sweep.runner import run_sweep

ROOT = Path(__file__).resolve().parents[1]

# two systems: case I (2 robots, swept mu x mass x policy) and a 3-robot system whose
# per-system sweep drops the global policy axis (policy optimal_wrench: 6 forces, 7 torques)
CONFIG = """\
name: storage-test
samples: {planar: 12, spatial: 0, sections: 4}
parallel: {batch_size: 3}
sweep:
  mu: [[0.5, 0.5], [0.1, 0.9]]
  object.mass: [1.0, 2.0]
  policy: [class_B, optimal_force]
systems:
  pair:
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180}
  trio:
    policy: optimal_wrench
    sweep: {policy: null, mu: [[0.5, 0.5, 0.5]]}
    robots:
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0}
      - links: {length: [1, 1], mass: [1, 1]}
        q_deg: [90, 90]
        contact: {point: [0.5, 0.0], normal_deg: 180}
      - links: {length: [1, 1, 1], mass: [1, 1, 1]}
        q_deg: [0, 90, 45]
        contact: {point: [0.0, -0.5], normal_deg: 90}
"""
N_PAIR, N_TRIO = 8, 2
N_CASES = N_PAIR + N_TRIO
ROWS_PER_CASE = 12 + 2 * 4


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("storage")
    path = tmp / "sweep.yaml"
    path.write_text(CONFIG)
    cfg = load_sweep(path)
    run_sweep(cfg, out_dir=tmp / "data", workers=1, progress=False)
    return cfg, tmp / "data"


def parts(root: Path, table: str) -> list[Path]:
    return sorted((root / f"{table}.parquet").glob("part-*.parquet"))


def rerecord(root: Path, table: str) -> None:
    """Record the parts of ``table`` as they are now in the manifest (rows from the footer,
    size, sha256 by hashlib), as a writer that wrote them so would have."""
    path = root / "manifest.json"
    manifest = json.loads(path.read_text())
    for part in parts(root, table):
        batch = str(int(part.stem.split("-")[1]))
        manifest["parts"][batch][table] = {
            "rows": pq.read_metadata(part).num_rows, "bytes": part.stat().st_size,
            "sha256": hashlib.sha256(part.read_bytes()).hexdigest()}
    path.write_text(json.dumps(manifest))


# ---------------------------------------------------------------------------------- readers

def test_pandas_polars_and_duckdb_read_the_same_tables(dataset):
    polars = pytest.importorskip("polars")
    duckdb = pytest.importorskip("duckdb")
    _, root = dataset
    for table in TABLES:
        pdf = pd.read_parquet(root / f"{table}.parquet")
        pl_dir = polars.read_parquet(root / f"{table}.parquet")
        pl_glob = polars.read_parquet(str(root / f"{table}.parquet" / "*.parquet"))
        con = duckdb.connect()
        ddf = con.sql(f"SELECT * FROM read_parquet('{root}/{table}.parquet/*.parquet')").df()
        assert len(pdf) == len(pl_dir) == len(pl_glob) == len(ddf) > 0
        assert list(pdf.columns) == pl_dir.columns == list(ddf.columns)
        key = {"cases": "case_id", "regions": "case_id", "boundary": "case_id"}[table]
        assert sorted(pdf[key]) == sorted(pl_dir[key].to_list()) == sorted(ddf[key])
    assert len(pd.read_parquet(root / "boundary.parquet")) == N_CASES * ROWS_PER_CASE


def test_duckdb_can_join_cases_and_boundary(dataset):
    duckdb = pytest.importorskip("duckdb")
    _, root = dataset
    rows = duckdb.sql(f"""
        SELECT c.system, count(*) AS n, max(b.radius) AS r
        FROM read_parquet('{root}/cases.parquet/*.parquet') c
        JOIN read_parquet('{root}/boundary.parquet/*.parquet') b USING (case_id)
        WHERE b.kind = 'planar' GROUP BY c.system ORDER BY c.system""").fetchall()
    assert [(s, n) for s, n, _ in rows] == [("pair", N_PAIR * 12), ("trio", N_TRIO * 12)]
    assert all(r > 0 for _, _, r in rows)


def test_a_dataset_of_failed_cases_only_is_still_readable(tmp_path):
    polars = pytest.importorskip("polars")
    duckdb = pytest.importorskip("duckdb")

    def singular(spec):
        raise SingularArmError("always")

    path = tmp_path / "s.yaml"
    path.write_text(CONFIG)
    run_sweep(load_sweep(path), out_dir=tmp_path / "d", workers=1, progress=False,
              case_factory=singular)
    root = tmp_path / "d"
    assert len(parts(root, "boundary")) == 4  # empty parts keep the batch bookkeeping
    assert len(pd.read_parquet(root / "boundary.parquet")) == 0
    assert polars.read_parquet(root / "regions.parquet").height == 0
    n = duckdb.sql(f"SELECT count(*) FROM '{root}/cases.parquet/*.parquet' "
                   "WHERE status = 'singular' AND area IS NULL").fetchall()[0][0]
    assert n == N_CASES


# ---------------------------------------------------------------------------------- schema

def test_columns_and_types(dataset):
    cfg, root = dataset
    cases = pq.read_table(root / "cases.parquet")
    names = cases.schema.names
    for col in ("case_id", "system", "policy", "balance", "torque_norm", "mu", "status",
                "message", "area", "volume", "alpha_max", "alpha_min", "r_min", "r_max",
                "area_error", "object.mass", "case"):
        assert col in names, col
    assert names.count("mu") == names.count("policy") == 1  # axes that are columns already
    assert cases.schema.field("mu").type == pa.list_(pa.float64())
    assert cases.schema.field("object.mass").type == pa.float64()
    boundary = pq.read_table(root / "boundary.parquet")
    assert boundary.schema.equals(BOUNDARY_SCHEMA)
    assert pq.read_table(root / "regions.parquet").schema.equals(REGIONS_SCHEMA)
    # every part of a table has the same schema
    for table in TABLES:
        schemas = {pq.read_schema(p).remove_metadata().to_string() for p in parts(root, table)}
        assert len(schemas) == 1, table


def test_values_are_consistent(dataset):
    _, root = dataset
    cases = read_table(root, "cases").set_index("case_id")
    assert (cases["status"] == "ok").all() and cases["volume"].isna().all()
    assert cases.loc[cases.policy == "optimal_wrench", "balance"].eq("wrench").all()
    assert cases.loc[cases.policy != "optimal_wrench", "balance"].eq("force").all()
    trio = cases[cases.system == "trio"]
    assert trio["object.mass"].tolist() == [1.0, 2.0]
    assert [list(m) for m in trio["mu"]] == [[0.5, 0.5, 0.5]] * 2
    b = read_table(root, "boundary")
    b = b.join(cases[["system"]], on="case_id")
    widths = b.groupby("system").agg(f=("forces", lambda s: {len(x) for x in s}),
                                     t=("torques", lambda s: {len(x) for x in s}))
    assert widths.loc["pair", "f"] == {4} and widths.loc["pair", "t"] == {4}
    assert widths.loc["trio", "f"] == {6} and widths.loc["trio", "t"] == {7}
    pt = b[["ax", "ay", "alpha"]].to_numpy()
    d = b[["dx", "dy", "dalpha"]].to_numpy()
    assert np.allclose(pt, d * b["radius"].to_numpy()[:, None])
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    planar = b[b.kind == "planar"]
    assert np.allclose(planar["dalpha"], 0) and set(planar["k"]) == set(range(12))
    regions = read_table(root, "regions")
    per_case = regions.groupby("case_id")["area"].sum()
    assert np.allclose(per_case.sort_index(), cases["area"].sort_index(), rtol=1e-9)


# ---------------------------------------------------------------------------------- provenance

def test_every_part_carries_provenance(dataset):
    cfg, root = dataset
    head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True,
                          text=True)
    for table in TABLES:
        for part in parts(root, table):
            meta = {k.decode(): v.decode() for k, v in pq.read_schema(part).metadata.items()}
            assert set(meta) == {"pipeline.schema_version", "pipeline.version",
                                 "pipeline.git_commit", "pipeline.git_dirty",
                                 "pipeline.config_hash", "pipeline.library_versions"}
            assert meta["pipeline.schema_version"] == "4"
            assert meta["pipeline.version"] == pipeline.__version__
            assert meta["pipeline.config_hash"] == config_hash(cfg)
            if head.returncode == 0:
                assert meta["pipeline.git_commit"] == head.stdout.strip()
            assert re.fullmatch(r"[0-9a-f]{40}|unknown", meta["pipeline.git_commit"])
            libs = json.loads(meta["pipeline.library_versions"])
            assert libs["numpy"] == np.__version__ and libs["pyarrow"] == pa.__version__
            assert {"pandas", "joblib", "pin"} <= set(libs)


def test_the_config_is_kept_once_in_the_provenance_file(dataset):
    cfg, root = dataset
    kept = json.loads((root / "provenance.json").read_text())
    assert kept["pipeline.config_yaml"] == CONFIG
    assert kept["pipeline.config_hash"] == config_hash(cfg)
    resolved = json.loads(kept["pipeline.config_resolved"])
    assert set(resolved["systems"]) == {"pair", "trio"}
    assert resolved["sweep"]["object.mass"] == [1.0, 2.0]
    prov = read_provenance(root)
    assert prov["pipeline.config_yaml"] == CONFIG
    assert prov["pipeline.config_resolved"] == kept["pipeline.config_resolved"]
    assert prov["pipeline.git_commit"] == pq.read_schema(
        parts(root, "cases")[0]).metadata[b"pipeline.git_commit"].decode()
    # a planar sweep gives no URDF by path: the (schema 4) key holds an empty object
    assert kept["pipeline.urdfs"] == "{}" and read_dataset(root).urdfs == {}


def test_git_commit_is_unknown_without_git(monkeypatch):
    monkeypatch.setenv("PATH", "/nonexistent")
    assert storage.git_commit() == ("unknown", "unknown")
    meta = storage.part_metadata(config_hash="h")
    assert meta["pipeline.git_commit"] == "unknown"


def test_manifest_identifies_the_config_and_records_every_part(dataset):
    cfg, root = dataset
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["format"] == "pipeline-dataset" and manifest["schema_version"] == "4"
    assert manifest["name"] == "storage-test" and manifest["config_hash"] == config_hash(cfg)
    assert (manifest["n_cases"], manifest["n_batches"], manifest["complete"]) == \
        (N_CASES, 4, True)
    assert sorted(manifest["parts"], key=int) == ["0", "1", "2", "3"]
    for batch, record in manifest["parts"].items():
        for table in TABLES:
            path = root / f"{table}.parquet" / f"part-{int(batch):05d}.parquet"
            data = path.read_bytes()
            assert record[table] == {"rows": pq.read_metadata(path).num_rows,
                                     "bytes": len(data),
                                     "sha256": hashlib.sha256(data).hexdigest()}
    assert sum(r["cases"]["rows"] for r in manifest["parts"].values()) == N_CASES


# ---------------------------------------------------------------------------------- round trip

def test_case_json_round_trip_rebuilds_the_same_case(dataset):
    cfg, root = dataset
    cases = read_table(root, "cases")
    planned = {c.case_id: c for c in cfg.cases}
    assert set(cases["case_id"]) == set(planned)
    for row in cases.itertuples():
        d = json.loads(row.case)
        spec = resolve_case(d)
        assert spec == planned[row.case_id].spec
        assert case_id(spec, cfg.samples) == row.case_id
    row = cases[cases.policy == "optimal_force"].iloc[0]
    rebuilt = pipeline.case_from_dict(json.loads(row["case"]))
    assert rebuilt.summary(volume=False)["area"] == row["area"]


# ---------------------------------------------------------------------------------- writing

def test_parts_are_written_outside_the_table_dirs_then_renamed(tmp_path, monkeypatch):
    written = []
    real = storage.pq.write_table

    def spy(table, path, **kw):
        written.append(Path(path))
        return real(table, path, **kw)

    monkeypatch.setattr(storage.pq, "write_table", spy)
    ds = storage.DatasetWriter(tmp_path / "d")
    manifest = storage.Manifest(name="x", config_hash="h", n_cases=0, n_batches=1,
                                batch_size=1)
    tables = {"cases": cases_schema({}).empty_table(),
              "regions": REGIONS_SCHEMA.empty_table(),
              "boundary": BOUNDARY_SCHEMA.empty_table()}
    with ds.writing(manifest, fresh=False, config_text="x", resolved={}):
        ds.write_batch(0, tables, {"k": "v"})
    assert [p.parent for p in written] == [tmp_path / "d" / ".tmp"] * 3
    assert [p.name.split(".")[0] for p in written] == ["boundary", "regions", "cases"]
    assert all(not p.exists() for p in written)
    assert pq.read_schema(ds.part_path("cases", 0)).metadata == {b"k": b"v"}


def test_read_table_errors(tmp_path):
    with pytest.raises(ValueError):
        read_table(tmp_path, "nope")
    with pytest.raises(DatasetError):
        read_table(tmp_path, "cases")


def test_read_dataset_gives_the_tables_manifest_and_provenance(dataset):
    _, root = dataset
    stored = read_dataset(root)
    for table in TABLES:
        pd.testing.assert_frame_equal(getattr(stored, table),
                                      pd.read_parquet(root / f"{table}.parquet"))
    assert stored.manifest == json.loads((root / "manifest.json").read_text())
    first = pq.read_schema(parts(root, "cases")[0]).metadata
    kept = json.loads((root / "provenance.json").read_text())
    assert stored.provenance == {k.decode(): v.decode() for k, v in first.items()
                                 if k.startswith(b"pipeline.")} | kept
    assert stored.provenance["pipeline.config_yaml"] == CONFIG


def test_read_dataset_refuses_a_table_that_lacks_a_column(dataset, tmp_path):
    _, root = dataset
    copy = tmp_path / "d"
    shutil.copytree(root, copy)
    for part in parts(copy, "regions"):
        pq.write_table(pq.read_table(part).drop_columns(["klass"]), part)
    rerecord(copy, "regions")
    with pytest.raises(DatasetError, match="regions.parquet: foreign table, missing columns "
                                           "klass"):
        read_dataset(copy)


def test_read_dataset_refuses_parts_that_do_not_match_the_manifest(dataset, tmp_path):
    """A complete dataset whose parts are not the ones its manifest records (a part deleted,
    one truncated, one copied in) is damaged: the reader names the batch and what differs,
    instead of reading fewer (or twice the same) cases."""
    _, root = dataset
    cases = lambda d: parts(d, "cases")
    deleted = tmp_path / "deleted"
    shutil.copytree(root, deleted)
    cases(deleted)[1].unlink()
    with pytest.raises(DatasetError, match=r"damaged dataset: batch 1: its cases part is missing"):
        read_dataset(deleted)
    cut = tmp_path / "cut"
    shutil.copytree(root, cut)
    part = parts(cut, "boundary")[0]
    part.write_bytes(part.read_bytes()[:-10])
    with pytest.raises(DatasetError, match=r"batch 0: its boundary part has \d+ bytes, \d+ were"):
        read_dataset(cut)
    extra = tmp_path / "extra"
    shutil.copytree(root, extra)
    n = len(cases(extra))
    shutil.copy(cases(extra)[0], extra / "cases.parquet" / f"part-{n + 3:05d}.parquet")
    with pytest.raises(DatasetError, match=rf"part-{n + 3:05d}.parquet: a part the manifest "
                                           r"does not record"):
        read_dataset(extra)


def test_read_dataset_refuses_a_case_stored_twice(dataset, tmp_path):
    """A part copied over another, with the manifest re-recorded to match: every part is as
    recorded, but the cases table holds one case_id twice, which the report's joins would
    double; refused, naming a repeated id."""
    _, root = dataset
    copy = tmp_path / "d"
    shutil.copytree(root, copy)
    first, second = parts(copy, "cases")[:2]
    shutil.copy(first, second)
    rerecord(copy, "cases")
    twice = str(pq.read_table(first).column("case_id")[0])
    with pytest.raises(DatasetError, match=rf"case_id .*{twice}.* stored more than once"):
        read_dataset(copy)


def test_malformed_part_records_do_not_count(dataset, tmp_path):
    """A record whose row count is not a count (text, null, a bool, negative, a fraction) is
    not a record: the batch counts as not written (the reader's warning and a resume agree),
    no exception."""
    _, root = dataset
    copy = tmp_path / "d"
    shutil.copytree(root, copy)
    good = json.loads((copy / "manifest.json").read_text())
    n_batches = len(good["parts"])
    assert n_batches >= 2
    for value in ("abc", None, True, -1, 2.5):
        manifest = json.loads(json.dumps(good))
        manifest["complete"] = False
        manifest["parts"]["0"]["cases"]["rows"] = value
        recorded = storage._records(manifest)
        assert sorted(recorded) == list(range(1, n_batches))
        warning = storage.completeness_warning(manifest, root=copy)
        rows = sum(good["parts"][str(b)]["cases"]["rows"] for b in range(1, n_batches))
        assert f"{rows} of {good['n_cases']} cases ({n_batches - 1} of" in warning


def test_damaged_manifest_is_a_dataset_error(tmp_path):
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(DatasetError, match="damaged manifest"):
        storage.DatasetWriter(tmp_path).read_manifest()
