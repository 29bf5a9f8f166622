"""Dataset integrity against a hostile or unlucky user, with real files (and real processes
where it matters): damaged parts are verified and recomputed on resume, a damaged or missing
manifest is recovered with --fresh, a second writer is refused by the lock, user errors exit 2
with a message and no traceback, the config is kept once, and a report of an incomplete
dataset says so."""
from __future__ import annotations

import errno
import hashlib
import json
import os
import resource
import shutil
import signal
import socket
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pyarrow.parquet as pq
import pytest
import systems as S

from pipeline import cli
from pipeline.config import case_id, load_sweep
from pipeline.report.load import load_dataset, provenance
from pipeline.storage import completeness_warning, read_manifest, read_provenance, read_table
from pipeline.storage import parquet as storage
from pipeline.storage.schema import TABLES

ROOT = Path(__file__).resolve().parents[1]
SORT_KEYS = {"cases": ["case_id"], "regions": ["case_id", "piece"],
             "boundary": ["case_id", "kind", "k"]}

# 6 real cases of the paper's case I in 3 batches of 2 (all ok)
CONFIG = """\
name: integrity-test
samples: {planar: 8, spatial: 0, sections: 4}
parallel: {workers: 1, batch_size: 2}
sweep:
  policy: [class_B, class_C]
  robots.0.q_deg.1: [-120, -90, -60]
systems:
  s:
""" + S.case_I_yaml(mu=0.5)
N_CASES, N_BATCHES = 6, 3


def env() -> dict:
    e = dict(os.environ)
    e["PYTHONPATH"] = os.pathsep.join([str(ROOT), e.get("PYTHONPATH", "")])
    return e


def sweep(config: Path, out: Path | str, *extra: str) -> int:
    return cli.main(["sweep", str(config), "--out", str(out), "--quiet", *extra])


def tables(root: Path) -> dict[str, pd.DataFrame]:
    return {t: read_table(root, t).sort_values(SORT_KEYS[t]).reset_index(drop=True)
            for t in TABLES}


def assert_same_dataset(a: Path, b: Path) -> None:
    ta, tb = tables(a), tables(b)
    for t in TABLES:
        pd.testing.assert_frame_equal(ta[t], tb[t], check_exact=True, obj=t)
    cases = read_table(b, "cases")
    assert len(cases) == N_CASES and cases["case_id"].is_unique


def assert_records_match_files(root: Path) -> None:
    """The manifest says complete and records every batch as its files are (independently:
    hashlib over the bytes, the Parquet footer's row count)."""
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["complete"] is True
    assert sorted(map(int, manifest["parts"])) == list(range(N_BATCHES))
    for batch, record in manifest["parts"].items():
        for t in TABLES:
            path = root / f"{t}.parquet" / f"part-{int(batch):05d}.parquet"
            data = path.read_bytes()
            assert record[t] == {"rows": pq.read_metadata(path).num_rows, "bytes": len(data),
                                 "sha256": hashlib.sha256(data).hexdigest()}


def snapshot(root: Path) -> dict[str, bytes]:
    """Every file under ``root`` (relative path -> bytes), to check that nothing changed."""
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*"))
            if p.is_file()}


@pytest.fixture(scope="module")
def config(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("cfg") / "sweep.yaml"
    path.write_text(CONFIG)
    return path


@pytest.fixture(scope="module")
def reference(config, tmp_path_factory) -> Path:
    """An uninterrupted run of CONFIG."""
    out = tmp_path_factory.mktemp("ref") / "data"
    assert sweep(config, out) == 0
    assert_records_match_files(out)
    return out


@pytest.fixture
def copy(reference, tmp_path) -> Path:
    out = tmp_path / "d"
    shutil.copytree(reference, out)
    return out


# ---------------------------------------------------------------------------------- parts

def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _damage_pages(path: Path) -> None:
    """Overwrite bytes in the data pages, leaving the size and the footer intact."""
    data = bytearray(path.read_bytes())
    for i in range(8, 8 + 64):
        data[i] ^= 0xFF
    path.write_bytes(bytes(data))


def _swap(path: Path) -> None:
    """Overwrite with the same table's part of another batch (a valid Parquet file)."""
    shutil.copyfile(path.with_name("part-00000.parquet"), path)


@pytest.mark.parametrize("table, damage", [
    ("regions", _truncate), ("boundary", _truncate), ("boundary", _damage_pages),
    ("cases", _damage_pages), ("cases", _swap), ("regions", _swap),
])
def test_a_damaged_part_is_recomputed_on_resume(copy, reference, config, table, damage,
                                                capsys):
    part = copy / f"{table}.parquet" / "part-00001.parquet"
    rows = pq.read_metadata(part).num_rows
    damage(part)
    if damage is not _truncate:  # the footer still reads: a row-count check alone passes
        assert pq.read_metadata(part).num_rows == rows
    capsys.readouterr()
    assert sweep(config, copy) == 0
    out = capsys.readouterr()
    assert f"batch 1: its {table} part" in out.err and "computing it again" in out.err
    assert "[1 of 3 batches computed now]" in out.out
    assert_same_dataset(reference, copy)
    assert_records_match_files(copy)


def test_unrecorded_and_stray_parts_are_recomputed_or_removed(copy, reference, config,
                                                              capsys):
    """A batch written but not recorded (killed before its manifest update) is computed
    again; a part file of no batch is removed."""
    manifest = json.loads((copy / "manifest.json").read_text())
    del manifest["parts"]["2"]
    (copy / "manifest.json").write_text(json.dumps(manifest))
    shutil.copyfile(copy / "cases.parquet" / "part-00000.parquet",
                    copy / "cases.parquet" / "part-00007.parquet")
    assert sweep(config, copy) == 0
    out = capsys.readouterr()
    assert "[1 of 3 batches computed now]" in out.out and "warning" not in out.err
    assert not (copy / "cases.parquet" / "part-00007.parquet").exists()
    assert_same_dataset(reference, copy)
    assert_records_match_files(copy)


# ---------------------------------------------------------------------------------- manifest

DAMAGED_MANIFESTS = {"garbage": "garbage{", "array": "[]", "empty": "", "null": "null",
                     "other format": '{"format": "something-else", "name": "x"}',
                     "deleted": None}


@pytest.mark.parametrize("kind", list(DAMAGED_MANIFESTS))
def test_a_damaged_manifest_needs_fresh_which_recovers(copy, reference, config, kind,
                                                       capsys):
    text = DAMAGED_MANIFESTS[kind]
    if text is None:
        (copy / "manifest.json").unlink()
    else:
        (copy / "manifest.json").write_text(text)
    before = snapshot(copy)
    capsys.readouterr()
    assert sweep(config, copy) == 2
    err = capsys.readouterr().err
    assert "--fresh" in err and "Traceback" not in err
    assert snapshot(copy) == before
    assert sweep(config, copy, "--fresh") == 0
    err = capsys.readouterr().err
    assert f"--fresh: deleted the old dataset in {copy}" in err
    assert "cases.parquet (3 part files)" in err and "boundary.parquet (3 part files)" in err
    assert ("manifest.json (damaged)" in err) == (kind in ("garbage", "array", "empty", "null"))
    assert_same_dataset(reference, copy)
    assert_records_match_files(copy)


@pytest.mark.parametrize("old", ["1", "2", "3"])
def test_a_dataset_of_an_older_schema_needs_fresh(copy, config, capsys, old):
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["schema_version"] = old
    (copy / "manifest.json").write_text(json.dumps(manifest))
    before = snapshot(copy)
    assert sweep(config, copy) == 2
    err = capsys.readouterr().err
    assert f"schema version '{old}'" in err and "writes schema '4'" in err and "--fresh" in err
    assert snapshot(copy) == before


@pytest.mark.parametrize("manifest", ["garbage{", None, '{"format": "pipeline-dataset"}'])
def test_a_directory_that_is_not_a_dataset_is_never_touched(config, tmp_path, manifest,
                                                            capsys):
    """Part tables beside a user's file, a table directory holding a foreign file, or a
    foreign manifest alone: refused with and without --fresh, nothing written or deleted."""
    mine = [tmp_path / "a", tmp_path / "b", tmp_path / "c"]
    for d in mine:
        (d / "cases.parquet").mkdir(parents=True)
        (d / "cases.parquet" / "part-00000.parquet").write_bytes(b"PAR1")
        if manifest is not None:
            (d / "manifest.json").write_text(manifest)
    (mine[0] / "thesis.tex").write_text("precious")
    (mine[1] / "cases.parquet" / "notes.txt").write_text("precious")
    shutil.rmtree(mine[2] / "cases.parquet")   # a web app's manifest.json, alone
    (mine[2] / "manifest.json").write_text('{"name": "webapp", "icons": []}')
    for d in mine:
        before = snapshot(d)
        for fresh in ((), ("--fresh",)):
            assert sweep(config, d, *fresh) == 2
            assert "even with --fresh" in capsys.readouterr().err
            assert snapshot(d) == before


# ---------------------------------------------------------------------------------- lock

HOLDER = """
import sys, threading
from pipeline.config import load_sweep
from pipeline.sweep.runner import default_case_factory, run_sweep
gate = threading.Event()
threading.Thread(target=lambda: (sys.stdin.read(), gate.set()), daemon=True).start()

def waiting(spec):          # the first case waits until stdin is closed
    print("computing", flush=True)
    gate.wait()
    return default_case_factory(spec)

run_sweep(load_sweep(sys.argv[1]), out_dir=sys.argv[2], workers=1, backend="threading",
          progress=False, case_factory=waiting)
print("done", flush=True)
"""


def test_a_second_writer_is_refused_naming_the_holder(config, reference, tmp_path, capsys):
    out = tmp_path / "d"
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(config), str(out)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=env())
    try:
        assert holder.stdout.readline() == "computing\n"
        lock = json.loads((out / ".lock").read_text())
        assert lock["pid"] == holder.pid and lock["host"] == socket.gethostname()
        before = snapshot(out)
        for fresh in ((), ("--fresh",)):
            capsys.readouterr()
            assert sweep(config, out, *fresh) == 2
            err = capsys.readouterr().err
            assert "another sweep is writing into this directory" in err
            assert f"pid {holder.pid} on host {socket.gethostname()}, started " \
                   f"{lock['started']}" in err
            assert snapshot(out) == before          # --fresh deleted nothing
        # a real CLI process is refused the same way
        second = subprocess.run([sys.executable, "-m", "pipeline", "sweep", str(config),
                                 "--out", str(out), "--quiet"], capture_output=True,
                                text=True, env=env(), timeout=120)
        assert second.returncode == 2 and f"pid {holder.pid}" in second.stderr
        assert "Traceback" not in second.stderr
        stdout, stderr = holder.communicate(input="", timeout=120)
    finally:
        holder.kill()
        holder.wait()
    assert holder.returncode == 0, stderr
    assert stdout.endswith("computing\ndone\n")
    capsys.readouterr()
    assert sweep(config, out) == 0                  # the lock is free again
    assert "[0 of 3 batches computed now]" in capsys.readouterr().out
    assert_same_dataset(reference, out)


# ---------------------------------------------------------------------------------- user errors

def _exits_2(argv: list[str], capsys, *expected: str) -> None:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "error: " in err
    for text in expected:
        assert text in err


def test_out_below_a_file_empty_or_under_proc_exits_2(config, reference, tmp_path, monkeypatch,
                                                     capsys):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    _exits_2(["sweep", str(config), "--out", "afile/sub/d", "--quiet"], capsys,
             "is a file, not a directory")
    _exits_2(["sweep", str(config), "--out", "", "--quiet"], capsys, "--out: empty path")
    _exits_2(["report", str(reference), "--out", ""], capsys, "--out: empty path")
    _exits_2(["report", str(reference), "--out", "afile/sub"], capsys,
             "afile/sub: cannot create the report directory: Not a directory")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]     # no data/<name>
    if Path("/proc/self").is_dir():
        _exits_2(["sweep", str(config), "--out", "/proc/pipeline-test/d", "--quiet"], capsys,
                 "cannot create the dataset directory")
        _exits_2(["sweep", str(config), "--out", "/proc", "--quiet"], capsys,
                 "not a pipeline dataset")
        _exits_2(["report", str(reference), "--out", "/proc/pipeline-test"], capsys,
                 "cannot create the report directory")


@pytest.mark.parametrize("nesting", ["[" * 600 + "]" * 600,
                                     "{a: " * 400 + "1" + "}" * 400])
def test_deeply_nested_yaml_exits_2(tmp_path, nesting, capsys):
    path = tmp_path / "deep.yaml"
    path.write_text("name: deep\nx-deep: " + nesting + "\nsystems: {}\n")
    _exits_2(["validate", str(path)], capsys, "nested too deeply")


def test_disk_full_exits_2_and_leaves_nothing_half_written(config, reference, tmp_path,
                                                           monkeypatch, capsys):
    out = tmp_path / "d"
    real = storage.pq.write_table
    calls = []

    def full(table, path, **kw):
        calls.append(path)
        if len(calls) == 5:             # batch 1's regions part
            real(table, path, **kw)
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(table, path, **kw)

    monkeypatch.setattr(storage.pq, "write_table", full)
    _exits_2(["sweep", str(config), "--out", str(out), "--quiet"], capsys,
             "part-00001.parquet: cannot write: No space left on device; free some space")
    assert [p.name for p in (out / "boundary.parquet").iterdir()] == ["part-00000.parquet"]
    assert not any((out / ".tmp").iterdir())
    assert sorted(read_manifest(out)["parts"]) == ["0"]
    monkeypatch.setattr(storage.pq, "write_table", real)
    assert sweep(config, out) == 0
    assert_same_dataset(reference, out)


def _file_size_limit(limit: int):
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)   # writes fail with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


def test_a_write_limit_in_a_real_process_exits_2_then_resumes(config, reference, tmp_path):
    """The sweep runs in a process that may not write files over 3 kB (RLIMIT_FSIZE): each
    write of a bigger part fails with a real EFBIG; the sweep exits 2 with a message, no
    traceback, nothing half-written; rerun without the limit, the dataset equals an
    uninterrupted run's."""
    out = tmp_path / "d"
    argv = [sys.executable, "-B", "-m", "pipeline", "sweep", str(config), "--out", str(out),
            "--quiet"]
    limited = subprocess.run(argv, capture_output=True, text=True, env=env(), timeout=120,
                             preexec_fn=_file_size_limit(3000))
    assert limited.returncode == 2, limited.stderr
    assert "File too large" in limited.stderr and "rerun the same command" in limited.stderr
    assert "Traceback" not in limited.stderr
    assert not any((out / ".tmp").iterdir())
    recorded = read_manifest(out)["parts"]
    for table in TABLES:   # only parts of recorded batches are in place
        names = {p.name for p in (out / f"{table}.parquet").iterdir()}
        assert names == {f"part-{int(b):05d}.parquet" for b in recorded}
    assert sweep(config, out) == 0
    assert_same_dataset(reference, out)
    assert_records_match_files(out)


# ---------------------------------------------------------------------------------- provenance

def test_the_config_is_kept_once_not_in_every_part(tmp_path):
    """A 300 kB ``x-`` block is in provenance.json once, in no part; the readers and the
    report still show the config as written."""
    text = CONFIG + "x-notes: '" + "n" * 300_000 + "'\n"
    path = tmp_path / "big.yaml"
    path.write_text(text)
    out = tmp_path / "d"
    assert sweep(path, out) == 0
    assert all(p.stat().st_size < 30_000 for p in out.rglob("part-*.parquet"))
    assert 300_000 < (out / "provenance.json").stat().st_size < 2 * 300_000
    assert read_provenance(out)["pipeline.config_yaml"] == text
    assert provenance(load_dataset(out))["config"] == text


def test_case_ids_do_not_follow_the_schema_version(config):
    """A case id is sha256[:16] of the canonical JSON of the case, the samples and the case-id
    version "1" (the schema version of the datasets it was defined with), whatever the
    dataset's SCHEMA_VERSION is now."""
    cfg = load_sweep(config)
    for planned in cfg.cases:
        text = json.dumps({"case": planned.spec.to_dict(), "samples": cfg.samples.to_dict(),
                           "schema_version": "1"}, sort_keys=True, separators=(",", ":"))
        assert planned.case_id == hashlib.sha256(text.encode()).hexdigest()[:16]
        assert case_id(planned.spec, cfg.samples) == planned.case_id


# ---------------------------------------------------------------------------------- report

def _interrupt_at_batch(monkeypatch, batch: int) -> None:
    real = storage.DatasetWriter.write_batch

    def write_batch(self, index, tables_, metadata):
        if index == batch:
            raise KeyboardInterrupt
        return real(self, index, tables_, metadata)

    monkeypatch.setattr(storage.DatasetWriter, "write_batch", write_batch)


def test_report_of_an_incomplete_dataset_warns_and_shows_a_banner(reference, tmp_path,
                                                                  monkeypatch, capsys):
    assert completeness_warning(read_manifest(reference), root=reference) is None
    small = tmp_path / "small.yaml"     # 2 cases in 2 batches: the report has 1 case
    small.write_text(CONFIG.replace("batch_size: 2", "batch_size: 1").replace(
        "policy: [class_B, class_C]", "policy: [class_B]").replace("[-120, -90, -60]",
                                                                    "[-120, -90]"))
    out, rep = tmp_path / "d", tmp_path / "rep"
    _interrupt_at_batch(monkeypatch, 1)
    assert sweep(small, out) == 130
    capsys.readouterr()
    assert cli.main(["report", str(out), "--out", str(rep)]) == 0
    err = capsys.readouterr().err
    assert "warning: incomplete dataset: 1 of 2 cases (1 of 2 batches) written" in err
    assert f"--out {out} to finish it" in err
    md = (rep / "index.md").read_text()
    assert md.startswith("> **Warning: incomplete dataset: 1 of 2 cases")
    html = (rep / "index.html").read_text()
    assert html.index('class="banner"') < html.index("<h1")
    assert "incomplete dataset: 1 of 2 cases" in html


def test_report_of_a_dataset_with_no_batch_yet_says_so(config, tmp_path, monkeypatch,
                                                       capsys):
    out = tmp_path / "d"
    _interrupt_at_batch(monkeypatch, 0)
    assert sweep(config, out) == 130
    capsys.readouterr()
    _exits_2(["report", str(out), "--out", str(tmp_path / "rep")], capsys,
             "no batch written yet (0 of 6 cases)", "rerun 'pipeline sweep'")


@pytest.mark.parametrize("factor", [0, 1e12])
def test_records_deferred_by_the_flush_rule_reach_the_manifest_on_interrupt(
        config, reference, tmp_path, monkeypatch, factor):
    """Whether the manifest is rewritten after every batch (factor 0) or never during the
    run (a huge factor), an interrupted run leaves every written batch recorded, and the
    resume computes only the rest."""
    monkeypatch.setattr(storage, "MANIFEST_FLUSH_FACTOR", factor)
    out = tmp_path / "d"
    _interrupt_at_batch(monkeypatch, 2)
    assert sweep(config, out) == 130
    assert sorted(read_manifest(out)["parts"]) == ["0", "1"]
    monkeypatch.undo()
    assert sweep(config, out) == 0
    assert_same_dataset(reference, out)
    assert_records_match_files(out)
