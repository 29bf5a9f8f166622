"""Command line: exit codes, messages, the bad-config corpus, nothing written on bad input."""
from __future__ import annotations

import os
import subprocess
import sys
import types
from pathlib import Path

import pandas as pd
import pytest
import systems as S

from pipeline import cli
from pipeline.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
BAD = sorted((ROOT / "tests" / "bad_configs").glob("*.yaml"))

GOOD = """\
name: cli-test
samples: {planar: 8, spatial: 0, sections: 0}
parallel: {workers: 1, batch_size: 2}
sweep:
  policy: [class_B, class_C]
  robots.0.q_deg.1: [-90, 0]
systems:
  s:
""" + S.case_I_yaml(mu=0.5)


def run_cli(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")])
    return subprocess.run([sys.executable, "-m", "pipeline", *map(str, args)], cwd=cwd,
                          env=env, capture_output=True, text=True, timeout=120)


def expectations(path: Path) -> tuple[str, str | None]:
    """The ``# expect-key:`` and optional ``# expect-text:`` header lines of a bad config."""
    lines = path.read_text().splitlines()
    key = next(line.split(":", 1)[1].strip() for line in lines if line.startswith("# expect-key:"))
    text = next((line.split(":", 1)[1].strip() for line in lines
                 if line.startswith("# expect-text:")), None)
    return key, text


def test_corpus_is_there():
    names = {p.stem for p in BAD}
    for kind in ("unknown_top_key", "wrong_type_samples", "missing_systems", "bad_axis_empty",
                 "path_into_nothing_index", "unsafe_name", "yaml_syntax", "empty", "one_link",
                 "length_mismatch", "negative_mu", "nonpositive_mass", "unknown_policy",
                 "class_b_three_robots", "coincident_contacts"):
        assert kind in names


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_bad_config_exits_2_names_the_key_and_writes_nothing(path, tmp_path, monkeypatch, capfd):
    """``sweep BAD --out DIR/out`` from an empty working directory, through ``cli.main`` in
    this process (its exit code is what ``python -m pipeline`` exits with; real processes
    exit 2 on bad input in test_foreign_dataset_exits_2_unless_fresh and test_limits)."""
    key, text = expectations(path)
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    assert cli.main(["sweep", str(path), "--out", str(cwd / "out")]) == 2
    res = capfd.readouterr()
    assert res.out == ""
    msg = res.err.strip()
    assert msg.startswith(f"error: {path}: "), msg  # names the file
    assert f" {key}: " in msg, msg                  # names the dotted key
    if text:
        assert text in msg, msg
    assert "Traceback" not in msg
    assert list(cwd.iterdir()) == []                # no out dir, no data/


@pytest.mark.parametrize("path", BAD, ids=[p.stem for p in BAD])
def test_validate_rejects_the_same_configs(path, capsys):
    key, _ = expectations(path)
    assert cli.main(["validate", str(path)]) == 2
    assert f" {key}: " in capsys.readouterr().err


def test_validate_prints_the_number_of_cases(tmp_path, capsys):
    (tmp_path / "c.yaml").write_text(GOOD)
    assert cli.main(["validate", str(tmp_path / "c.yaml")]) == 0
    out = capsys.readouterr().out
    assert "4 cases in 2 batches" in out
    assert cli.main(["validate", str(ROOT / "configs" / "paper.yaml")]) == 0
    assert "38 cases" in capsys.readouterr().out


def test_sweep_writes_data_name_by_default_and_resumes(tmp_path):
    (tmp_path / "c.yaml").write_text(GOOD)
    res = run_cli("sweep", "c.yaml", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = tmp_path / "data" / "cli-test"
    cases = pd.read_parquet(out / "cases.parquet")
    assert sorted(cases["status"]) == ["ok", "ok", "singular", "singular"]
    assert "4 cases (2 ok, 2 singular)" in res.stdout
    assert "case/s" in res.stderr or "case]" in res.stderr or "it/s" in res.stderr  # tqdm
    again = run_cli("sweep", "c.yaml", "--quiet", cwd=tmp_path)
    assert again.returncode == 0 and "0 of 2 batches computed now" in again.stdout


def test_foreign_dataset_exits_2_unless_fresh(tmp_path):
    (tmp_path / "c.yaml").write_text(GOOD)
    assert cli.main(["sweep", str(tmp_path / "c.yaml"), "--out", str(tmp_path / "d"),
                     "--quiet"]) == 0
    (tmp_path / "c2.yaml").write_text(GOOD.replace("planar: 8", "planar: 6"))
    res = run_cli("sweep", "c2.yaml", "--out", "d", "--quiet", cwd=tmp_path)
    assert res.returncode == 2 and "another config" in res.stderr and "--fresh" in res.stderr
    assert len(pd.read_parquet(tmp_path / "d" / "boundary.parquet")) == 2 * 8
    res = run_cli("sweep", "c2.yaml", "--out", "d", "--quiet", "--fresh", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert len(pd.read_parquet(tmp_path / "d" / "boundary.parquet")) == 2 * 6


@pytest.mark.parametrize("argv", [
    [], ["frobnicate"], ["sweep"], ["sweep", "c.yaml", "--workers", "0"],
    ["sweep", "c.yaml", "--workers", "two"], ["sweep", "c.yaml", "--backend", "spark"],
])
def test_argparse_errors_exit_2(argv, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    assert "usage:" in capsys.readouterr().err


def test_missing_config_file_exits_2(tmp_path, capsys):
    assert cli.main(["sweep", str(tmp_path / "nope.yaml"), "--out", str(tmp_path / "o")]) == 2
    assert "no such config file" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_unexpected_failure_exits_1(tmp_path, monkeypatch, capsys):
    import pipeline.sweep.runner as runner

    def broken(*a, **k):
        raise RuntimeError("mechanics exploded")

    monkeypatch.setattr(runner, "run_sweep", broken)
    (tmp_path / "c.yaml").write_text(GOOD)
    assert cli.main(["sweep", str(tmp_path / "c.yaml"), "--out", str(tmp_path / "o")]) == 1
    assert "unexpected failure: RuntimeError: mechanics exploded" in capsys.readouterr().err


def test_report_hook_calls_build_report(tmp_path, monkeypatch, capsys):
    (tmp_path / "c.yaml").write_text(GOOD)
    data = tmp_path / "d"
    assert cli.main(["sweep", str(tmp_path / "c.yaml"), "--out", str(data), "--quiet"]) == 0
    calls = []
    fake = types.ModuleType("pipeline.report")
    fake.build_report = lambda data_dir, out_dir: calls.append((data_dir, out_dir))
    monkeypatch.setitem(sys.modules, "pipeline.report", fake)
    assert cli.main(["report", str(data), "--out", str(tmp_path / "r")]) == 0
    assert calls == [(data, tmp_path / "r")]
    assert cli.main(["report", str(data)]) == 0
    assert calls[-1] == (data, None)  # the builder picks its default


def test_report_of_a_non_dataset_exits_2(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path)]) == 2
    assert "not a dataset directory" in capsys.readouterr().err


# ------------------------------------------------------------------ version, help, dask

MARKUP = ("``", ":func:", ":mod:", ":class:", ":meth:", ":data:")


def test_version_prints_the_package_version(tmp_path):
    from importlib.metadata import version

    res = run_cli("--version", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stdout == f"pipeline {version('pipeline')}\n"


@pytest.mark.parametrize("command", [None, "sweep", "validate", "report"])
def test_help_says_pipeline_and_has_no_docstring_markup(command, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--help"] if command is None else [command, "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: pipeline " + (f"{command} " if command else ""))
    assert "python -m" not in out
    assert not [m for m in MARKUP if m in out], out


def test_module_entry_point_says_pipeline_too(tmp_path):
    res = run_cli("--help", cwd=tmp_path)
    assert res.returncode == 0 and res.stdout.startswith("usage: pipeline [-h] [--version]")


def test_unreachable_dask_scheduler_is_a_one_line_error_and_writes_nothing(tmp_path):
    pytest.importorskip("distributed")
    import time

    (tmp_path / "c.yaml").write_text(GOOD)
    address = "tcp://127.0.0.1:9"                   # the discard port: nothing listens there
    start = time.monotonic()
    res = run_cli("sweep", "c.yaml", "--out", "out", "--backend", "dask", "--address", address,
                  cwd=tmp_path)
    elapsed = time.monotonic() - start
    assert res.returncode == 2, res.stderr
    assert res.stdout == ""
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert lines[0].startswith(f"error: cannot reach the dask scheduler at {address} "
                               "(from --address)")
    assert elapsed < 25             # distributed's own connect timeout is 30 s (startup included)
    assert not (tmp_path / "out").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml"]


def test_scheduler_check_gives_up_after_its_timeout():
    pytest.importorskip("distributed")
    import time

    start = time.monotonic()
    with pytest.raises(InputError, match=r"^cannot reach the dask scheduler at tcp://127\.0\.0\.1:9 "
                                         r"\(from here\): .*fix the address$"):
        cli.check_scheduler("tcp://127.0.0.1:9", source="here")
    assert time.monotonic() - start < cli.DASK_CONNECT_TIMEOUT + 5
    with pytest.raises(InputError, match="at nonsense .*missing port"):
        cli.check_scheduler("nonsense", source="here")


def test_unreachable_scheduler_of_the_config_names_its_key(tmp_path, monkeypatch, capsys):
    pytest.importorskip("distributed")
    monkeypatch.setattr(cli, "DASK_CONNECT_TIMEOUT", 1)
    cfg = tmp_path / "c.yaml"
    cfg.write_text(GOOD.replace("parallel: {workers: 1, batch_size: 2}",
                                "parallel: {workers: 1, batch_size: 2, backend: dask, "
                                "address: 'tcp://127.0.0.1:9'}"))
    assert cli.main(["sweep", str(cfg), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert f"(from {cfg}: parallel.address)" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


def test_report_refuses_unsafe_names_and_a_directory_inside_the_dataset(tmp_path, capsys,
                                                                        monkeypatch):
    """The default report directory is reports/<the manifest's name>: a name that is not one
    safe path component (a traversal, an absolute path, a list) is refused before anything is
    written, and so is --out at or inside the dataset; a damaged dataset leaves no --out."""
    import json

    (tmp_path / "c.yaml").write_text(GOOD)
    data = tmp_path / "d"
    assert cli.main(["sweep", str(tmp_path / "c.yaml"), "--out", str(data), "--quiet"]) == 0
    capsys.readouterr()
    monkeypatch.chdir(tmp_path)
    for out in (data, data / "r"):
        assert cli.main(["report", str(data), "--out", str(out)]) == 2
        assert "is the dataset directory" in capsys.readouterr().err
    assert not (data / "r").exists() and not (data / "figures").exists()
    path = data / "manifest.json"
    good = path.read_text()
    for name in ("../../escaped", str(tmp_path / "escaped"), ["a", "b"]):
        manifest = json.loads(good)
        manifest["name"] = name
        path.write_text(json.dumps(manifest))
        assert cli.main(["report", str(data)]) == 2
        assert "not a safe directory name" in capsys.readouterr().err
    path.write_text(good)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml", "d"]
    next((data / "cases.parquet").glob("part-*.parquet")).unlink()
    assert cli.main(["report", str(data), "--out", str(tmp_path / "r")]) == 2
    assert "damaged dataset" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.yaml", "d"]


def test_sweep_out_with_a_name_too_long_exits_2_and_creates_nothing(tmp_path, capsys):
    (tmp_path / "c.yaml").write_text(GOOD)
    for out in (tmp_path / ("x" * 300), tmp_path / "deep" / "x" / ("y" * 300)):
        assert cli.main(["sweep", str(tmp_path / "c.yaml"), "--out", str(out)]) == 2
        assert "expected names of at most 255 bytes" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["c.yaml"]


def test_workers_option_is_bounded(tmp_path, capsys):
    (tmp_path / "c.yaml").write_text(GOOD)
    with pytest.raises(SystemExit) as exc:
        cli.main(["sweep", str(tmp_path / "c.yaml"), "--workers", "1000001"])
    assert exc.value.code == 2
    assert "expected an integer from 1 to 1024" in capsys.readouterr().err
    assert [p.name for p in tmp_path.iterdir()] == ["c.yaml"]
