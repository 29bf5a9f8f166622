"""SIGTERM and SIGKILL to a running sweep (real processes): SIGTERM is an interrupt (the
message, exit 130), no worker or loky resource tracker outlives the sweep process, and a
rerun resumes to the same dataset as an uninterrupted run."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import systems as S
from test_sweep import assert_same_dataset, subprocess_env

from pipeline.config import load_sweep
from pipeline.sweep.runner import run_sweep

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")

# 480 quick cases in 12 batches of 40 (about a second each)
CONFIG = """\
name: signals
samples: {planar: 12}
parallel: {workers: 2, backend: loky, batch_size: 40}
sweep:
  policy: [class_B, class_C]
  robots.0.q_deg.1: {linspace: [-150, -31, 240]}
systems:
  s:
""" + S.case_I_yaml(mu=0.5)


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, ppid) of a process from /proc, None when it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    fields = text[text.rindex(")") + 2:].split()
    return fields[0], int(fields[1])


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")


def _descendants(pid: int) -> set[int]:
    """Every live process below ``pid`` (by ppid, transitively)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            st = _stat(int(entry.name))
            if st is not None:
                children.setdefault(st[1], []).append(int(entry.name))
    out, todo = set(), [pid]
    while todo:
        for c in children.get(todo.pop(), []):
            if c not in out:
                out.add(c)
                todo.append(c)
    return {p for p in out if _alive(p)}


def _start(config: Path, out: Path) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "pipeline", "sweep", str(config), "--out",
                             str(out), "--quiet"], env=subprocess_env(), cwd=config.parent,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _n_parts(out: Path) -> int:
    return len(list((out / "cases.parquet").glob("part-*.parquet")))


def _wait_for_workers(proc: subprocess.Popen, out: Path, n: int = 2) -> set[int]:
    """Wait until the sweep runs ``n`` loky workers and has written a batch this run (so
    the workers are initialised); returns every process below the sweep."""
    before = _n_parts(out)
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        kids = _descendants(proc.pid)
        workers = [p for p in kids if b"popen_loky_posix" in _cmdline(p)]
        if len(workers) >= n and _n_parts(out) > before:
            return kids
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError("the sweep did not start its workers")


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


def _assert_all_gone(pids: set[int], within: float = 10.0) -> None:
    deadline = time.monotonic() + within
    while time.monotonic() < deadline and any(_alive(p) for p in pids):
        time.sleep(0.1)
    assert not [p for p in pids if _alive(p)], "processes outlived the sweep"


def test_sigterm_and_sigkill_leave_no_workers_and_the_rerun_resumes(tmp_path):
    config = tmp_path / "s.yaml"
    config.write_text(CONFIG)
    out = tmp_path / "d"
    # SIGTERM: handled as SIGINT
    proc = _start(config, out)
    workers = _wait_for_workers(proc, out)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    _assert_all_gone(workers)
    # SIGKILL: no handler runs; the workers notice their parent is gone
    proc = _start(config, out)
    workers = _wait_for_workers(proc, out)
    proc.kill()
    proc.wait(timeout=30)
    _assert_all_gone(workers)
    # the rerun completes the dataset, equal to an uninterrupted run
    rerun = subprocess.run([sys.executable, "-m", "pipeline", "sweep", str(config), "--out",
                            str(out), "--quiet"], env=subprocess_env(), cwd=tmp_path,
                           capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    reference = tmp_path / "reference"
    run_sweep(load_sweep(config), out_dir=reference, progress=False)
    assert_same_dataset(reference, out)


def test_a_worker_whose_sweep_died_before_it_started_exits_at_once(tmp_path):
    """The loky workers' initializer (runner._exit_with_parent) in a process whose sweep
    process is already gone (killed by SIGKILL while the workers started: the worker was
    re-parented before its initializer ran, and used to stay, idle, holding the caller's
    pipes) exits with status 1; one whose given parent is another, living process returns
    and the process goes on."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    code = ("import sys; from pipeline.sweep import runner; runner._exit_with_parent({pid}); "
            "print('returned'); sys.exit(0)")
    gone = subprocess.run([sys.executable, "-c", code.format(pid=dead.pid)],
                          env=subprocess_env(), capture_output=True, text=True, timeout=120)
    assert gone.returncode == 1 and "returned" not in gone.stdout, gone.stderr
    alive = subprocess.run([sys.executable, "-c", code.format(pid=1)], env=subprocess_env(),
                           capture_output=True, text=True, timeout=120)
    assert alive.returncode == 0 and "returned" in alive.stdout, alive.stderr
