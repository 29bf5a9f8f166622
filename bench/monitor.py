"""The process monitor the sweep benchmarks share.

:func:`run_monitored` runs a command (the sweep CLI) and measures

- ``wall_s``: wall time from start to exit (``time.perf_counter``), Python start-up, imports,
  worker start-up and the final dataset write included;
- ``peak_tree_rss``: the largest sum of the resident set sizes of the process and all its
  descendants (loky workers), sampled every ``POLL_S`` s with psutil (None without psutil);
- ``peak_proc_rss``: the largest RSS of any single process of the tree (same sampling);
- ``rusage_maxrss``: ``getrusage(RUSAGE_CHILDREN).ru_maxrss`` read in a fresh wrapper
  process that only runs the command, i.e. the kernel's exact peak RSS of the largest single
  process of the tree that was waited for (not a sum; workers count if the sweep joins them).
"""
from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

from bench.common import loadavg

POLL_S = 0.05

_WRAPPER = (
    "import json, resource, subprocess, sys\n"
    "rc = subprocess.run(sys.argv[1:]).returncode\n"
    "ru = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
    "print('RUSAGE ' + json.dumps({'rc': rc, 'maxrss_kib': ru.ru_maxrss, "
    "'utime_s': ru.ru_utime, 'stime_s': ru.ru_stime}), file=sys.stderr)\n"
)


def _tree_rss(proc) -> tuple[int, int, int]:
    """(sum of RSS, largest RSS, number of processes) of proc and its descendants."""
    import psutil

    procs = [proc]
    try:
        procs += proc.children(recursive=True)
    except psutil.Error:
        pass
    total = largest = n = 0
    for p in procs:
        try:
            rss = p.memory_info().rss
        except psutil.Error:
            continue
        total += rss
        largest = max(largest, rss)
        n += 1
    return total, largest, n


def run_monitored(cmd: list[str], *, cwd: str | Path | None = None, env: dict | None = None,
                  timeout: float | None = None) -> dict:
    """Run ``cmd`` under the rusage wrapper while sampling the process tree (module doc)."""
    try:
        import psutil
    except ImportError:  # pragma: no cover
        psutil = None

    full = [sys.executable, "-c", _WRAPPER, *cmd]
    load0 = loadavg()
    t0 = time.perf_counter()
    proc = subprocess.Popen(full, cwd=cwd, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    peak = {"tree": 0, "proc": 0, "nproc": 0, "samples": 0}
    stop = threading.Event()

    def poll():
        if psutil is None:
            return
        try:
            root = psutil.Process(proc.pid)
        except psutil.Error:
            return
        while not stop.is_set():
            total, largest, n = _tree_rss(root)
            # the wrapper itself is small and constant; it is part of the tree, say so
            peak["tree"] = max(peak["tree"], total)
            peak["proc"] = max(peak["proc"], largest)
            peak["nproc"] = max(peak["nproc"], n)
            peak["samples"] += 1
            stop.wait(POLL_S)

    th = threading.Thread(target=poll, daemon=True)
    th.start()
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate()
        raise RuntimeError(f"timed out after {timeout} s: {' '.join(cmd)}") from None
    finally:
        stop.set()
        th.join()
    wall = time.perf_counter() - t0
    ru = {}
    lines = []
    for line in err.splitlines():
        if line.startswith("RUSAGE "):
            ru = json.loads(line[len("RUSAGE "):])
        else:
            lines.append(line)
    if ru.get("rc", proc.returncode) != 0:
        raise RuntimeError(f"command failed (exit {ru.get('rc')}): {' '.join(cmd)}\n"
                           + "\n".join(lines[-30:]))
    return {
        "wall_s": wall,
        "peak_tree_rss": peak["tree"] or None,
        "peak_proc_rss": peak["proc"] or None,
        "max_processes": peak["nproc"] or None,
        "rss_samples": peak["samples"],
        "rusage_maxrss": ru.get("maxrss_kib", 0) * 1024 or None,
        "cpu_user_s": ru.get("utime_s"), "cpu_sys_s": ru.get("stime_s"),
        "stdout": out.strip()[-2000:],
        "loadavg_before": load0, "loadavg_after": loadavg(),
    }
