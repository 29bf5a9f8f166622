"""Shared helpers of the benchmarks: machine and library information, the git commit, a
timing helper, the benchmark systems (docs/method.md section 7 plus a three-robot system) and
direction sets.

Timing convention (everywhere in bench/): wall-clock ``time.perf_counter`` around one call,
one untimed warm-up call first, then the median of ``repeats`` timed calls (:func:`timeit`);
where a ratio of two speeds is the result (the spatial bench against Clarabel, the corners
against case I's l2), the two are timed alternately in one process (:func:`alternated`).
"""
from __future__ import annotations

import os
import platform
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from importlib import metadata
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as ``python bench/run.py`` from a source tree
    sys.path.insert(0, str(ROOT))

from pipeline.mechanics.spec import CaseSpec, RobotSpec  # noqa: E402

LIBRARIES = ("numpy", "scipy", "pandas", "pyarrow", "joblib", "pin", "pyyaml", "tqdm",
             "clarabel", "cvxpy", "psutil")
REPORT_DIR = ROOT / "reports" / "bench"


# ---------------------------------------------------------------------------------- machine

def _cpuinfo() -> dict:
    model, physical = "unknown", set()
    phys_id = core_id = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            key, value = key.strip(), value.strip()
            if key == "model name" and model == "unknown":
                model = value
            elif key == "physical id":
                phys_id = value
            elif key == "core id":
                core_id = value
            elif not key and phys_id is not None:
                physical.add((phys_id, core_id))
                phys_id = core_id = None
        if phys_id is not None:
            physical.add((phys_id, core_id))
    except OSError:
        pass
    return {"cpu_model": model, "physical_cores": len(physical) or None}


def _ram_bytes() -> int | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _affinity() -> int | None:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return None


def machine_info() -> dict:
    """CPU model (/proc/cpuinfo), logical and physical cores, cores usable by this process,
    RAM (/proc/meminfo), OS and Python."""
    ram = _ram_bytes()
    return {
        **_cpuinfo(),
        "logical_cores": os.cpu_count(),
        "usable_cores": _affinity(),
        "ram_bytes": ram,
        "ram_gib": None if ram is None else round(ram / 2**30, 2),
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "python_implementation": platform.python_implementation(),
        "blas_threads_env": {k: os.environ.get(k) for k in
                             ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")},
    }


def library_versions() -> dict:
    out = {}
    for lib in LIBRARIES:
        try:
            out[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            out[lib] = "not installed"
    return out


def git_info() -> dict:
    """Commit and dirty flag (read-only git commands)."""
    def run(*args):
        try:
            return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                                  timeout=10, check=False)
        except (OSError, subprocess.SubprocessError):
            return None
    head = run("rev-parse", "HEAD")
    status = run("status", "--porcelain", "--untracked-files=no")
    commit = head.stdout.strip() if head is not None and head.returncode == 0 else "unknown"
    dirty = None if status is None or status.returncode != 0 else bool(status.stdout.strip())
    return {"commit": commit, "dirty": dirty}


# ---------------------------------------------------------------------------------- timing

def timeit(fn: Callable[[], object], *, repeats: int = 5, warmup: Callable[[], object] | None = None,
           budget_s: float | None = None, min_repeats: int = 1) -> dict:
    """Median wall time (``time.perf_counter``) of ``fn()`` over ``repeats`` calls, after one
    untimed call of ``warmup`` (default ``fn`` itself); also the median CPU time of this
    process over the same calls (``time.process_time``, all threads), which is less affected
    by other load on the machine.

    With ``budget_s``: stop once the timed calls have used the budget (at least
    ``min_repeats`` calls); the result records how many calls were timed.
    """
    (warmup or fn)()
    times: list[float] = []
    cpu: list[float] = []
    for _ in range(repeats):
        c0 = time.process_time()
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        if budget_s is not None and len(times) >= min_repeats and sum(times) >= budget_s:
            break
    return {"median_s": statistics.median(times), "min_s": min(times), "max_s": max(times),
            "cpu_median_s": statistics.median(cpu), "repeats": len(times)}


def alternated(fns: dict[str, Callable[[], object]], *, rounds: int = 5) -> dict[str, dict]:
    """Time several functions against each other: one untimed call of each, then ``rounds``
    rounds that call every function once, in turn. Per function: the least and the median of
    its process CPU times (``time.process_time``) and wall times (``time.perf_counter``).

    A shared virtual machine's CPU changes speed between levels ~1.6x apart from one minute
    to the next; timed one after the other, two functions can each be measured in a
    different phase, so the ratio of their medians moved by up to 1.45x between runs here.
    Alternated, both see the same phases, and the ratio of their least CPU times (each one's
    speed in the fastest phase seen) is the one to read.
    """
    for fn in fns.values():
        fn()
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    wall: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(rounds):
        for name, fn in fns.items():
            c0, t0 = time.process_time(), time.perf_counter()
            fn()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    return {k: {"cpu_min_s": min(cpu[k]), "cpu_median_s": statistics.median(cpu[k]),
                "wall_min_s": min(wall[k]), "wall_median_s": statistics.median(wall[k]),
                "rounds": rounds} for k in fns}


def loadavg() -> list[float] | None:
    """The 1, 5 and 15 minute load averages (other work on the machine skews timings)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


# ---------------------------------------------------------------------------------- systems

def robot(q_deg, point, normal_deg, mu, *, length=1.0, mass=1.0, torque_limit=1.0) -> RobotSpec:
    """A planar arm of uniform rods (com l/2, inertia m l^2 / 12)."""
    n = len(q_deg)
    return RobotSpec(length=(length,) * n, mass=(mass,) * n, com=(length / 2,) * n,
                     inertia=(mass * length**2 / 12,) * n, torque_limit=(torque_limit,) * n,
                     q_deg=tuple(float(q) for q in q_deg), point=tuple(point),
                     normal_deg=float(normal_deg), mu=float(mu))


#: robots per system: (q_deg, point, normal_deg); docs/method.md section 7 and a 3-robot system
SYSTEMS = {
    "case-I": [((90, -90), (-0.5, 0.0), 0.0), ((90, 90), (0.5, 0.0), 180.0)],
    "case-II": [((90, -45, -45), (-0.5, 0.0), 0.0), ((90, 45, 45), (0.5, 0.0), 180.0)],
    # case I plus a third 2-link arm pushing up on the middle of the bottom side
    "three-robot": [((90, -90), (-0.5, 0.0), 0.0), ((90, 90), (0.5, 0.0), 180.0),
                    ((0, 90), (0.0, -0.5), 90.0)],
}
SYSTEM_NOTES = {
    "case-I": "docs/method.md 7, case I: 2-link arms, q1 (90,-90), q2 (90,90), normals 0/180 deg",
    "case-II": "docs/method.md 7, case II: 3-link arms, q1 (90,-45,-45), q2 (90,45,45), normals 0/180 deg",
    "three-robot": "case I plus robot 3: 2-link arm, q (0,90) deg, contact (0,-0.5), normal 90 deg "
                   "(pushes up on the bottom side); all links l=1, m=1, taumax=1",
}


def case_spec(system: str, *, policy: str, torque_norm: str, mu=(0.5, 0.5)) -> CaseSpec:
    """CaseSpec of a benchmark system (object m0 = 1, J0 = 1/6); ``mu`` is extended with
    its last value for extra robots."""
    rows = SYSTEMS[system]
    mus = list(mu) + [mu[-1]] * (len(rows) - len(mu))
    robots = tuple(robot(q, p, nd, m) for (q, p, nd), m in zip(rows, mus))
    return CaseSpec(robots=robots, object_mass=1.0, object_inertia=1.0 / 6.0, policy=policy,
                    torque_norm=torque_norm, name=system)


def system_yaml(system: str) -> dict:
    """The system in the YAML input shape (for sweep configs)."""
    out = []
    for q, p, nd in SYSTEMS[system]:
        n = len(q)
        out.append({"links": {"length": [1.0] * n, "mass": [1.0] * n},
                    "q_deg": [float(x) for x in q],
                    "contact": {"point": [float(x) for x in p], "normal_deg": float(nd)}})
    return {"robots": out}


# ---------------------------------------------------------------------------------- directions

def circle(n: int) -> np.ndarray:
    """The alpha = 0 circle: (cos t_k, sin t_k, 0), t_k = 2 pi k / n."""
    t = 2 * np.pi * np.arange(n) / n
    return np.column_stack([np.cos(t), np.sin(t), np.zeros(n)])


def random_unit(n: int, *, seed: int = 20240601) -> np.ndarray:
    """n directions uniform on the unit sphere of (ax, ay, alpha) (normalised Gaussians)."""
    v = np.random.default_rng(seed).standard_normal((n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def fmt_rate(x: float | None) -> str:
    if x is None:
        return "n/a"
    for unit, div in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if x >= div:
            return f"{x / div:.3g}{unit}"
    return f"{x:.3g}"
