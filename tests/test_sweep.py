"""Sweep runner: directions, batches, statuses, determinism across workers/backends,
resume after a crash or SIGKILL."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
import systems as S

from pipeline.config import load_sweep, parse_sweep
from pipeline.errors import DatasetError, SingularArmError
from pipeline.mechanics import directions as dirs
from pipeline.mechanics.case import Boundary, Piece
from pipeline.storage import parquet as storage
from pipeline.storage import read_table
from pipeline.storage.schema import TABLES
from pipeline.sweep.runner import make_batches, run_sweep

ROOT = Path(__file__).resolve().parents[1]
SORT_KEYS = {"cases": ["case_id"], "regions": ["case_id", "piece"],
             "boundary": ["case_id", "kind", "k"]}

# 18 cases of the paper's case I (6 batches of 3); the elbow angle 0 is singular
CONFIG = """\
name: runner-test
samples: {planar: 24, spatial: 0, sections: 6}
parallel: {workers: 2, batch_size: 3}
sweep:
  policy: [class_B, class_C, optimal_wrench]
  mu: [[0.5, 0.5], [0.1, 0.9]]
  robots.0.q_deg.1: [-120, -60, 0]
systems:
  s:
""" + S.case_I_yaml()
N_CASES, N_BATCHES, N_SINGULAR = 18, 6, 6
# a longer sweep (48 cases, 12 batches; elbow 0 and -180 singular) that can be killed mid-run
KILL_CONFIG = CONFIG.replace("batch_size: 3", "batch_size: 4").replace(
    "[-120, -60, 0]", "[-150, -120, -90, -60, -30, 0, -180, -135]")
KILL_CASES, KILL_BATCHES = 48, 12


def write_config(tmp_path: Path, text: str = CONFIG) -> Path:
    path = tmp_path / "sweep.yaml"
    path.write_text(text)
    return path


def read_all(root: Path) -> dict[str, pd.DataFrame]:
    """Every table, sorted by its key, index reset (for equality checks)."""
    return {t: read_table(root, t).sort_values(SORT_KEYS[t]).reset_index(drop=True)
            for t in TABLES}


def assert_same_dataset(a: Path, b: Path) -> None:
    ta, tb = read_all(a), read_all(b)
    for t in TABLES:
        pd.testing.assert_frame_equal(ta[t], tb[t], check_exact=True, obj=t)


def subprocess_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return env


@pytest.fixture(scope="module")
def clean(tmp_path_factory) -> Path:
    """An uninterrupted sequential run of CONFIG (the reference dataset)."""
    tmp = tmp_path_factory.mktemp("clean")
    cfg = load_sweep(write_config(tmp))
    summary = run_sweep(cfg, out_dir=tmp / "data", workers=1, progress=False)
    assert summary.status_counts == {"ok": N_CASES - N_SINGULAR, "singular": N_SINGULAR}
    return tmp / "data"


@pytest.fixture(scope="module")
def fake_clean(tmp_path_factory) -> Path:
    """An uninterrupted run of CONFIG with the fast FakeCase (for storage-logic tests)."""
    tmp = tmp_path_factory.mktemp("fake")
    run_fake(load_sweep(write_config(tmp)), tmp / "data")
    return tmp / "data"


def run_fake(cfg, out: Path, **kw):
    return run_sweep(cfg, out_dir=out, workers=1, progress=False, case_factory=FakeCase, **kw)


# ---------------------------------------------------------------------------------- directions

def test_planar_directions_follow_t_k():
    d = dirs.planar(8)
    t = np.deg2rad(360 * np.arange(8) / 8)
    assert np.allclose(d, np.column_stack([np.cos(t), np.sin(t), np.zeros(8)]))
    assert np.allclose(d[2], [0, 1, 0])


def test_sections_lie_in_the_alpha_planes():
    ax = dirs.section(12, kind="ax_alpha")
    ay = dirs.section(12, kind="ay_alpha")
    assert np.all(ax[:, 1] == 0) and np.all(ay[:, 0] == 0)
    assert np.allclose(ax[3], [0, 0, 1]) and np.allclose(ay[6], [0, -1, 0])
    with pytest.raises(ValueError):
        dirs.section(4, kind="ax_ay")


def test_spatial_directions_are_unit_deterministic_and_quasi_uniform():
    d = dirs.spatial(642)
    assert d.shape == (642, 3) and np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert np.array_equal(d, dirs.spatial(642))
    assert np.linalg.norm(d.mean(axis=0)) < 1e-2  # no preferred side
    for axis in range(3):  # each hemisphere holds half of the points
        assert abs(np.sum(d[:, axis] > 0) - 321) <= 6
    # nearest-neighbour spacing is even: no clumps, no holes (about sqrt(4 pi / N))
    g = d @ d.T
    np.fill_diagonal(g, -1)
    nearest = np.arccos(np.clip(g.max(axis=1), -1, 1))
    assert nearest.min() > 0.5 * np.sqrt(4 * np.pi / 642)
    assert nearest.max() < 1.5 * np.sqrt(4 * np.pi / 642)


def test_sample_directions_leaves_out_empty_sets():
    kinds = [k for k, _ in dirs.sample_directions(planar_n=4, spatial_n=0, sections_n=3)]
    assert kinds == ["planar", "ax_alpha", "ay_alpha"]


# ---------------------------------------------------------------------------------- batches

def test_batches_are_consecutive_and_cover_every_case_once(tmp_path):
    cfg = load_sweep(write_config(tmp_path))
    batches = make_batches(cfg.cases, batch_size=5)
    assert [len(b.cases) for b in batches] == [5, 5, 5, 3]
    assert [c.index for b in batches for c in b.cases] == list(range(N_CASES))
    assert [b.index for b in batches] == list(range(4))


# ---------------------------------------------------------------------------------- statuses

class FakeCase:
    """A stand-in for Case whose behaviour is set by the object mass: 1 ok, 2 singular,
    3 an arbitrary exception, 4 infeasible (radius 0 everywhere)."""

    def __init__(self, spec):
        self.spec = spec
        self.kind = spec.object_mass
        if self.kind == 2:
            raise SingularArmError("robot 1 is singular")
        if self.kind == 3:
            raise ZeroDivisionError("boom")

    def radius(self, d):
        return np.zeros(len(d)) if self.kind == 4 else np.ones(len(d))

    def boundary(self, d):
        d = np.asarray(d, float)
        n, r = len(d), self.radius(d)
        return Boundary(d, r, d * r[:, None], np.array(["C1"] * n), np.array(["A"] * n),
                        np.array(["1"] * n), np.ones((n, 4)), np.ones((n, 4)), np.zeros(n))

    def pieces(self):
        return [Piece(0, "C1", 0.0, 360.0, "A", "1", float(np.pi), None, None)]

    def summary(self, *, volume: bool):
        area = 0.0 if self.kind == 4 else np.pi
        return dict(area=area, area_error=0.0, volume=4.0, volume_error=0.0, alpha_max=1.0,
                    alpha_min=1.0, r_min=1.0, r_max=1.0)


def test_statuses_and_failed_cases_have_null_numbers_and_no_rows(tmp_path):
    text = CONFIG.replace("sweep:\n  policy: [class_B, class_C, optimal_wrench]\n  mu: "
                          "[[0.5, 0.5], [0.1, 0.9]]\n  robots.0.q_deg.1: [-120, -60, 0]",
                          "sweep:\n  object.mass: [1, 2, 3, 4]")
    text = text.replace(S.case_I_yaml(), S.case_I_yaml(mu=0.5))
    cfg = load_sweep(write_config(tmp_path, text))
    run_sweep(cfg, out_dir=tmp_path / "d", workers=1, progress=False, case_factory=FakeCase)
    cases = read_table(tmp_path / "d", "cases").set_index("object.mass")
    assert cases["status"].to_dict() == {1.0: "ok", 2.0: "singular", 3.0: "error",
                                         4.0: "infeasible"}
    assert cases.loc[2.0, "message"] == "robot 1 is singular"
    assert cases.loc[3.0, "message"] == "ZeroDivisionError: boom"
    assert pd.isna(cases.loc[1.0, "message"])
    for failed in (2.0, 3.0):
        assert cases.loc[failed, ["area", "r_max", "alpha_max"]].isna().all()
    assert cases.loc[1.0, "area"] == pytest.approx(np.pi)
    assert pd.isna(cases.loc[1.0, "volume"])  # spatial = 0: no volume even if computed
    assert cases.loc[4.0, "area"] == 0.0
    boundary = read_table(tmp_path / "d", "boundary")
    regions = read_table(tmp_path / "d", "regions")
    ok_ids = set(cases.loc[[1.0, 4.0], "case_id"])
    assert set(boundary["case_id"]) == ok_ids == set(regions["case_id"])
    assert len(boundary) == 2 * (24 + 2 * 6)


def test_volume_is_kept_when_spatial_samples_are_asked_for(tmp_path):
    text = CONFIG.replace("spatial: 0", "spatial: 10").replace(
        "  policy: [class_B, class_C, optimal_wrench]\n", "")
    text = text.replace("batch_size: 3", "batch_size: 100")
    cfg = load_sweep(write_config(tmp_path, text))
    run_sweep(cfg, out_dir=tmp_path / "d", workers=1, progress=False, case_factory=FakeCase)
    cases = read_table(tmp_path / "d", "cases")
    assert (cases["volume"] == 4.0).all()
    kinds = read_table(tmp_path / "d", "boundary").groupby("kind").size().to_dict()
    n = len(cases)
    assert n == 6 and kinds == {"planar": 24 * n, "spatial": 10 * n, "ax_alpha": 6 * n,
                                "ay_alpha": 6 * n}


# ---------------------------------------------------------------------------------- real cases

def test_clean_run_has_real_results(clean):
    cases = read_table(clean, "cases")
    assert len(cases) == N_CASES and cases["case_id"].is_unique
    ok = cases[cases.status == "ok"]
    assert (ok["area"] > 0).all() and (ok["r_max"] >= ok["r_min"]).all()
    sing = cases[cases.status == "singular"]
    assert set(sing["robots.0.q_deg.1"]) == {0.0}
    assert sing["message"].str.contains("Jacobian").all()
    assert cases.groupby(["policy", "robots.0.q_deg.1"]).size().eq(2).all()
    assert sorted(cases["case_index"]) == list(range(N_CASES))
    boundary = read_table(clean, "boundary")
    per_case = boundary.groupby("case_id").size()
    assert set(per_case.index) == set(ok["case_id"]) and (per_case == 24 + 12).all()
    first = boundary[boundary.kind == "planar"].iloc[0]
    assert np.isclose(first["ax"], first["radius"] * first["dx"])
    assert len(first["forces"]) == 4 and len(first["torques"]) == 4


def test_resolved_case_sets_agree_with_direct_computation(clean):
    """The stored radii are the mechanics core's, for the case stored in the row."""
    import json

    import pipeline

    cases = read_table(clean, "cases")
    row = cases[(cases.status == "ok") & (cases.policy == "class_C")].iloc[0]
    case = pipeline.case_from_dict(json.loads(row["case"]))
    b = read_table(clean, "boundary")
    b = b[(b.case_id == row["case_id"]) & (b.kind == "planar")].sort_values("k")
    d = b[["dx", "dy", "dalpha"]].to_numpy()
    assert np.allclose(case.radius(d), b["radius"].to_numpy(), rtol=1e-12, atol=0)
    assert case.summary(volume=False)["area"] == row["area"]


@pytest.mark.parametrize("backend", ["loky", "threading"])
def test_two_workers_give_the_same_tables_as_one(clean, tmp_path, backend):
    cfg = load_sweep(write_config(tmp_path))
    run_sweep(cfg, out_dir=tmp_path / "d", workers=2, backend=backend, progress=False)
    assert_same_dataset(clean, tmp_path / "d")
    # stronger: batch-numbered parts make even the unsorted row order identical
    for t in TABLES:
        pd.testing.assert_frame_equal(read_table(clean, t), read_table(tmp_path / "d", t))


def test_dask_backend_on_a_local_cluster(clean, tmp_path):
    pytest.importorskip("dask.distributed")
    cfg = load_sweep(write_config(tmp_path))
    summary = run_sweep(cfg, out_dir=tmp_path / "d", workers=2, backend="dask", progress=False)
    assert summary.computed_batches == N_BATCHES
    assert_same_dataset(clean, tmp_path / "d")


# ---------------------------------------------------------------------------------- resume

def test_rerun_skips_done_batches_and_redoes_missing_ones(fake_clean, tmp_path):
    cfg = load_sweep(write_config(tmp_path))
    out = tmp_path / "d"
    run_fake(cfg, out)
    again = run_fake(cfg, out)
    assert again.computed_batches == 0
    (out / "cases.parquet" / "part-00003.parquet").unlink()       # batch 3 not done
    (out / "regions.parquet" / "part-00001.parquet").unlink()     # batch 1 damaged
    (out / ".tmp").mkdir()
    (out / ".tmp" / "boundary.part-00005.parquet.123.tmp").write_bytes(b"PAR1 trunc")
    third = run_fake(cfg, out)
    assert third.computed_batches == 2
    assert not (out / ".tmp").exists()
    assert_same_dataset(fake_clean, out)


def test_truncated_cases_part_is_redone(fake_clean, tmp_path):
    cfg = load_sweep(write_config(tmp_path))
    out = tmp_path / "d"
    run_fake(cfg, out)
    part = out / "cases.parquet" / "part-00002.parquet"
    part.write_bytes(part.read_bytes()[:100])
    assert run_fake(cfg, out).computed_batches == 1
    assert_same_dataset(fake_clean, out)


def test_crash_between_parts_of_a_batch_leaves_a_resumable_dataset(fake_clean, tmp_path,
                                                                  monkeypatch):
    """Fail while writing batch 3's regions part (its boundary part is already in place): a
    DatasetError naming the cause; the batch's parts and temp file are removed."""
    cfg = load_sweep(write_config(tmp_path))
    out = tmp_path / "d"
    real = storage.pq.write_table

    def failing(table, path, **kw):
        name = Path(path).name
        if name.startswith("regions") and "part-00003" in name:
            real(table.slice(0, 1), path, **kw)  # a partial file in .tmp, then die
            raise OSError("disk on fire")
        return real(table, path, **kw)

    monkeypatch.setattr(storage.pq, "write_table", failing)
    with pytest.raises(DatasetError, match="part-00003.parquet: cannot write: disk on fire"):
        run_fake(cfg, out)
    for table in TABLES:
        assert not (out / f"{table}.parquet" / "part-00003.parquet").exists()
    assert not any((out / ".tmp").iterdir())
    monkeypatch.setattr(storage.pq, "write_table", real)
    summary = run_fake(cfg, out)
    assert summary.computed_batches == N_BATCHES - 3
    assert_same_dataset(fake_clean, out)


def _parts(out: Path) -> int:
    return len(list((out / "cases.parquet").glob("part-*.parquet")))


# The sweep CLI, killed (SIGKILL to its whole process group, loky workers included) by itself at
# an exact point: when the parent writes its K-th part file, either right after the part is in
# place ("after") or with that part's temp file half written and not yet renamed ("torn").
KILL_DRIVER = """
import os, signal, sys
import pipeline.storage.parquet as storage
k, mode = int(sys.argv[1]), sys.argv[2]
real, count = storage._write_atomic, [0]

def write_atomic(path, write, *, tmp_dir):
    if path.parent.suffix == ".parquet":
        count[0] += 1
    if count[0] == k and mode == "torn":
        tmp_dir.mkdir(parents=True, exist_ok=True)
        tmp = tmp_dir / f"{path.parent.name}.{path.name}.{os.getpid()}.tmp"
        write(tmp)
        with open(tmp, "r+b") as fh:
            fh.truncate(os.path.getsize(tmp) // 2)
        os.killpg(os.getpgrp(), signal.SIGKILL)
    real(path, write, tmp_dir=tmp_dir)
    if count[0] == k and mode == "after":
        os.killpg(os.getpgrp(), signal.SIGKILL)

storage._write_atomic = write_atomic
from pipeline.cli import main
sys.exit(main(sys.argv[3:]))
"""


def _run_killed(config: Path, out: Path, *, part: int, mode: str, workers: int) -> int:
    """Run the sweep until it kills itself at its ``part``-th part write; its return code."""
    proc = subprocess.run(
        [sys.executable, "-c", KILL_DRIVER, str(part), mode, "sweep", str(config), "--out",
         str(out), "--workers", str(workers), "--quiet"], env=subprocess_env(),
        cwd=config.parent, capture_output=True, text=True, timeout=180, start_new_session=True)
    return proc.returncode


def _recorded(out: Path) -> int:
    """The number of batches the manifest records as written."""
    return len(json.loads((out / "manifest.json").read_text())["parts"])


def test_sigkill_at_any_moment_then_rerun_equals_a_clean_run(tmp_path):
    """Parts are written per batch in the order boundary, regions, cases, then the manifest
    records the batch (it may wait for a later batch, see MANIFEST_FLUSH_FACTOR); a batch
    counts only once it is recorded, so a part killed before its record is computed again."""
    config = write_config(tmp_path, KILL_CONFIG)
    reference = tmp_path / "reference"
    run_sweep(load_sweep(config), out_dir=reference, workers=1, progress=False)
    out = tmp_path / "d"
    # kill 1: two workers, right after the first batch's cases part has landed, unrecorded
    assert _run_killed(config, out, part=3, mode="after", workers=2) == -signal.SIGKILL
    assert (_parts(out), _recorded(out)) == (1, 0)
    # kill 2: the resume redoes batch 0, does batch 1, dies with batch 2's regions part torn
    # in .tmp (its boundary part in place)
    assert _run_killed(config, out, part=8, mode="torn", workers=1) == -signal.SIGKILL
    assert _parts(out) == 2 and _recorded(out) <= 2
    assert any((out / ".tmp").iterdir())
    # kill 3: the next resume dies after a boundary part, before its batch's regions and cases
    assert _run_killed(config, out, part=4, mode="after", workers=2) == -signal.SIGKILL
    assert _recorded(out) <= _parts(out) <= 3
    rerun = subprocess.run(
        [sys.executable, "-m", "pipeline", "sweep", str(config), "--out", str(out), "--quiet",
         "--workers", "1"], env=subprocess_env(), cwd=tmp_path, capture_output=True, text=True,
        timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert_same_dataset(reference, out)
    cases = read_table(out, "cases")
    assert len(cases) == KILL_CASES and cases["case_id"].is_unique
    boundary = read_table(out, "boundary")
    assert not boundary.duplicated(["case_id", "kind", "k"]).any()
    assert not (out / ".tmp").exists()


# ---------------------------------------------------------------------------------- dataset dir

def test_foreign_dataset_is_refused_unless_fresh(tmp_path):
    cfg = load_sweep(write_config(tmp_path))
    out = tmp_path / "d"
    run_fake(cfg, out)
    other = load_sweep(write_config(tmp_path, CONFIG.replace("planar: 24", "planar: 12")))
    with pytest.raises(DatasetError, match="another config"):
        run_fake(other, out)
    n_ok = N_CASES  # FakeCase: all ok
    assert len(read_table(out, "boundary")) == n_ok * (24 + 12)  # untouched
    run_fake(other, out, fresh=True)
    assert len(read_table(out, "boundary")) == n_ok * (12 + 12)


def test_non_dataset_directory_is_never_written_or_deleted(tmp_path):
    cfg = load_sweep(write_config(tmp_path))
    out = tmp_path / "mine"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    for fresh in (False, True):
        with pytest.raises(DatasetError, match="not a pipeline dataset"):
            run_sweep(cfg, out_dir=out, workers=1, progress=False, fresh=fresh)
    assert sorted(p.name for p in out.iterdir()) == ["thesis.tex"]


def test_fresh_rerun_recomputes_everything(tmp_path):
    sys_ = {**load_sweep(write_config(tmp_path)).systems["s"].system, "mu": [0.5, 0.5]}
    cfg = parse_sweep({"name": "f", "samples": {"planar": 4}, "systems": {"s": sys_}})
    out = tmp_path / "d"
    run_fake(cfg, out)
    marker = out / "cases.parquet" / "part-00000.parquet"
    before = marker.stat().st_mtime_ns
    time.sleep(0.01)
    assert run_fake(cfg, out, fresh=True).computed_batches == 1
    assert marker.stat().st_mtime_ns != before


def test_resuming_with_other_code_warns(fake_clean, tmp_path, monkeypatch, capsys):
    import pipeline.sweep.runner as runner

    cfg = load_sweep(write_config(tmp_path))
    out = tmp_path / "d"
    run_fake(cfg, out)
    (out / "cases.parquet" / "part-00001.parquet").unlink()
    capsys.readouterr()
    monkeypatch.setattr(runner, "code_version",
                        lambda: {"version": "9", "git_commit": "f" * 40, "git_dirty": "false"})
    assert run_fake(cfg, out).computed_batches == 1
    err = capsys.readouterr().err
    assert "warning: resuming a dataset whose 5 finished batches were computed by" in err
    assert_same_dataset(fake_clean, out)
    part = pq.read_schema(out / "cases.parquet" / "part-00001.parquet").metadata
    assert part[b"pipeline.git_commit"] == b"f" * 40
