"""Peak memory of sweeps (issue item 4).

:func:`memory` runs the same sweep shape with ~2,000 and ~20,000 cases (only the joint-angle
grid grows) and compares the peaks measured by :func:`bench.monitor.run_monitored` (the
sweep CLI under the process monitor, :func:`bench.throughput.run_cli`).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:   # python bench/memory.py
    sys.path.insert(0, str(ROOT))

from bench.throughput import bench_config, run_cli  # noqa: E402


def memory(*, workdir: Path, samples: dict, n_small: int, n_large: int, workers: int,
           mus=None, log=print) -> dict:
    """Peak memory of a ~n_small and a ~n_large case sweep with the same samples and
    workers (sweep shape: bench.throughput.bench_config; only the joint-angle grid grows)."""
    out = {"samples": samples, "workers": workers, "runs": []}
    for n in (n_small, n_large):
        extra = {} if mus is None else {"mus": mus}
        cfg = bench_config(workdir / f"mem-{n}.yaml", n_cases=n, samples=samples,
                           workers=workers, name=f"bench-mem-{n}", **extra)
        res = run_cli(cfg["path"], workdir / f"mem-{n}-data", workers=workers)
        res.update(n_cases=cfg["n_cases"], cases_per_s=cfg["n_cases"] / res["wall_s"])
        out["runs"].append(res)
        log(f"  memory {cfg['n_cases']:6d} cases: wall {res['wall_s']:.1f} s, peak tree RSS "
            f"{_mib(res['peak_tree_rss'])} MiB, peak process RSS {_mib(res['peak_proc_rss'])} MiB, "
            f"rusage maxrss {_mib(res['rusage_maxrss'])} MiB")
    small, large = out["runs"]
    for key in ("peak_tree_rss", "peak_proc_rss", "rusage_maxrss"):
        if small.get(key) and large.get(key):
            out[f"growth_{key}"] = large[key] / small[key] - 1.0
    g = out.get("growth_peak_tree_rss", out.get("growth_rusage_maxrss"))
    out["target_within_10pct"] = None if g is None else bool(g <= 0.10)
    return out


def _mib(x) -> str:
    return "n/a" if not x else f"{x / 2**20:.0f}"


if __name__ == "__main__":  # python bench/memory.py: the memory runs alone (quick shape)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        print(json.dumps(memory(workdir=Path(tmp), samples={"planar": 90, "spatial": 0,
                                                             "sections": 45},
                                n_small=200, n_large=2000, workers=2), indent=2, default=str))
