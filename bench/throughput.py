"""End-to-end sweep benchmarks (issue items 3 and 5).

Sweep shape (:func:`bench_config`): systems case-I and case-II (docs/method.md 7), axes
``robots.0.q_deg.1`` (robot 1's second joint, a linspace over [-170, -10] deg whose length
sets the case count) x ``mu`` (four friction pairs) x ``policy`` (all five), torque norm l2,
``batch_size`` 20; 40 cases per joint angle. The config is written to a temporary directory.

Throughput: ``python -m pipeline sweep CONFIG --out DIR --workers N --fresh --quiet`` is run
as a subprocess with 1 and 2 workers (loky); cases/s = cases / wall time of the whole command
(start-up, imports, worker start-up and Parquet writing included).

Floor: the same rows (every part of every table of the dataset just written, read back into
memory first) are written again with the project's own ``DatasetWriter.write_batch`` (zstd,
fsync, atomic rename, sha256 and manifest record, as the runner does), batch by batch;
cases/s = cases / median write time of 3 repeats. Breakdown: the same tables with plain ``pq.write_table`` (no fsync, no rename), and
encoded to memory only. At full samples the rows come from the pilot sweep's cases, replicated to the
benchmark's batch size and case count.

Pilot: when the full-sample sweep (planar 720, spatial 642, sections 360) of the requested
size would take longer than the time budget, a small full-sample pilot sweep (one case per
system x policy) is timed with 1 and 2 workers, and the large sweeps run at reduced samples
(spatial 0: no volume), stated in the results.

Profile: ``cProfile`` of ``pipeline.sweep.runner.run_sweep`` in this process with one worker
(joblib then runs batches sequentially in-process, so the profile sees the mechanics).

Issue-15 sweep (:func:`issue_sweep`): the fixed config ``bench/sweep-1452.yaml`` (1452
two-robot case-I cases with volumes: samples planar 360, spatial 200, sections 90; policies
class_B, class_C, optimal_wrench), run with the CLI (2 workers) ``repeats`` times; its write
floor is plain ``pq.write_table`` (zstd) of every part the sweep wrote, read back into memory
first, to files without fsync or rename (pyarrow alone, its default options), median of 3;
ratio = median sweep wall time / floor (the issue's target: <= 8). Reported next to it: the
same write with the dataset's options (dictionary encoding for string columns only, which
the ``DatasetWriter`` uses) and the ``DatasetWriter`` write itself (fsync, rename, sha256).
"""
from __future__ import annotations

import cProfile
import io
import math
import pstats
import shutil
import statistics
import sys
import time
from pathlib import Path

import yaml

from bench.common import ROOT, system_yaml
from bench.monitor import run_monitored
from pipeline.mechanics.spec import POLICIES

#: the issue-15 sweep config (module docstring)
ISSUE_CONFIG = ROOT / "bench" / "sweep-1452.yaml"
#: its target: the sweep within this many times its write floor
ISSUE_RATIO_TARGET = 8.0
FULL_SAMPLES = {"planar": 720, "spatial": 642, "sections": 360}
REDUCED_SAMPLES = {"planar": 720, "spatial": 0, "sections": 360}
MUS = [[0.5, 0.5], [0.3, 0.7], [0.1, 0.9], [0.7, 0.3]]
SYSTEM_NAMES = ("case-I", "case-II")
BATCH_SIZE = 20
Q_RANGE = (-170.0, -10.0)


def bench_config(path: Path, *, n_cases: int, samples: dict, workers: int = 2,
                 name: str = "bench-sweep", systems=SYSTEM_NAMES, mus=MUS,
                 policies=POLICIES, batch_size: int = BATCH_SIZE, n_q: int | None = None) -> dict:
    """Write a sweep YAML of at least ``n_cases`` cases (module docstring)."""
    per_q = len(systems) * len(mus) * len(policies)
    n_q = n_q or max(1, math.ceil(n_cases / per_q))
    q_axis = ({"linspace": [Q_RANGE[0], Q_RANGE[1], n_q]} if n_q > 1
              else [0.5 * (Q_RANGE[0] + Q_RANGE[1])])
    cfg = {
        "name": name,
        "samples": dict(samples),
        "parallel": {"workers": workers, "backend": "loky", "batch_size": batch_size},
        "sweep": {"robots.0.q_deg.1": q_axis, "mu": [list(m) for m in mus],
                  "policy": list(policies)},
        "defaults": {"object": {"mass": 1.0, "inertia": 1.0 / 6.0}, "torque_norm": "l2"},
        "systems": {s: system_yaml(s) for s in systems},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return {"path": path, "n_cases": n_q * per_q, "config": cfg}


def run_cli(config: Path, out: Path, *, workers: int, timeout: float | None = None) -> dict:
    """Run the sweep CLI in a subprocess under the memory monitor."""
    cmd = [sys.executable, "-m", "pipeline", "sweep", str(config), "--out", str(out),
           "--workers", str(workers), "--fresh", "--quiet"]
    res = run_monitored(cmd, cwd=ROOT, timeout=timeout)
    res["command"] = " ".join(["python", *cmd[1:]])
    return res


# ---------------------------------------------------------------------------------- floor

def _read_batches(data: Path) -> list[dict]:
    import pyarrow.parquet as pq

    from pipeline.storage.schema import TABLES

    parts = sorted((data / "cases.parquet").glob("part-*.parquet"))
    out = []
    for p in parts:
        out.append({t: pq.read_table(data / f"{t}.parquet" / p.name) for t in TABLES})
    return out


def _meta(table) -> dict:
    md = table.schema.metadata or {}
    return {k.decode(): v.decode() for k, v in md.items()}


def plain_write(batches: list[dict], meta: dict, target: Path, *, dictionary: bool = False) -> float:
    """Seconds to write every table of ``batches`` with plain ``pq.write_table`` (zstd; with
    ``dictionary`` the dataset's dictionary columns) into a fresh ``target`` (removed after)."""
    import pyarrow.parquet as pq

    from pipeline.storage.parquet import dictionary_columns
    from pipeline.storage.schema import TABLES

    shutil.rmtree(target, ignore_errors=True)
    target.mkdir(parents=True)
    t0 = time.perf_counter()
    for i, b in enumerate(batches):
        for t in TABLES:
            opts = {"use_dictionary": dictionary_columns(b[t].schema)} if dictionary else {}
            pq.write_table(b[t].replace_schema_metadata(meta), target / f"{t}-{i}.parquet",
                           compression="zstd", **opts)
    seconds = time.perf_counter() - t0
    shutil.rmtree(target, ignore_errors=True)
    return seconds


def parquet_floor(batches: list[dict], n_cases: int, workdir: Path, *, repeats: int = 3) -> dict:
    """Write ``batches`` (dicts table -> pyarrow Table) with ``DatasetWriter.write_batch``; for a
    breakdown also the same tables with plain ``pq.write_table`` (zstd, pyarrow's defaults
    otherwise; and with the dataset's dictionary columns) to files without fsync or rename,
    and encoded into memory only (``pa.BufferOutputStream``)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from pipeline.storage.parquet import DatasetWriter, Manifest
    from pipeline.storage.schema import TABLES

    meta = _meta(batches[0]["cases"])
    times, plain, plain_opts, encode = [], [], [], []
    bytes_ = 0
    for k in range(repeats):
        target = workdir / f"floor-{k}"
        shutil.rmtree(target, ignore_errors=True)
        ds = DatasetWriter(target)
        manifest = Manifest(name="floor", config_hash="floor", n_cases=n_cases,
                            n_batches=len(batches),
                            batch_size=max(b["cases"].num_rows for b in batches))
        with ds.writing(manifest, fresh=False, config_text="", resolved={}):
            t0 = time.perf_counter()
            for i, b in enumerate(batches):
                ds.write_batch(i, b, meta)
            times.append(time.perf_counter() - t0)
        bytes_ = sum(f.stat().st_size for f in target.rglob("*.parquet"))
        plain.append(plain_write(batches, meta, target))
        plain_opts.append(plain_write(batches, meta, target, dictionary=True))
        t0 = time.perf_counter()
        for b in batches:
            for t in TABLES:
                sink = pa.BufferOutputStream()
                pq.write_table(b[t].replace_schema_metadata(meta), sink, compression="zstd")
        encode.append(time.perf_counter() - t0)
    rows = {t: sum(b[t].num_rows for b in batches) for t in TABLES}
    med = statistics.median(times)
    return {"write_s": med, "write_s_min": min(times), "repeats": repeats,
            "plain_write_s": statistics.median(plain),
            "plain_write_dataset_options_s": statistics.median(plain_opts),
            "encode_only_s": statistics.median(encode),
            "n_cases": n_cases, "n_batches": len(batches), "rows": rows, "bytes": bytes_,
            "cases_per_s": n_cases / med}


def replicated_batches(data: Path, *, n_cases: int, batch_size: int) -> tuple[list[dict], int]:
    """The pilot's rows replicated into ``n_cases / batch_size`` batches of ``batch_size``
    cases (whole copies of the pilot cases; case ids repeat, which Parquet does not mind)."""
    import pyarrow as pa

    src = _read_batches(data)
    whole = {t: pa.concat_tables([b[t] for b in src]) for t in src[0]}
    n_src = whole["cases"].num_rows
    copies = max(1, round(batch_size / n_src))
    batch = {t: pa.concat_tables([tab] * copies) for t, tab in whole.items()}
    n_batches = max(1, round(n_cases / (copies * n_src)))
    return [batch] * n_batches, n_batches * copies * n_src


# ---------------------------------------------------------------------------------- profile

def profile_sweep(config: Path, out: Path, *, top: int = 25) -> dict:
    """cProfile of run_sweep (one worker, in-process); top entries by cumulative time."""
    from pipeline.config.load import load_sweep
    from pipeline.sweep.runner import run_sweep

    cfg = load_sweep(config)
    shutil.rmtree(out, ignore_errors=True)
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    run_sweep(cfg, out_dir=out, workers=1, fresh=True, progress=False)
    prof.disable()
    wall = time.perf_counter() - t0
    st = pstats.Stats(prof)
    total = st.total_tt

    def entries(key):
        rows = []
        for (fn, line, name), (_cc, nc, tt, ct, _) in st.stats.items():
            short = fn
            for root in (str(ROOT) + "/", str(Path(sys.prefix)) + "/"):
                short = short.replace(root, "")
            rows.append({"function": f"{short}:{line}({name})", "ncalls": nc,
                         "tottime_s": tt, "cumtime_s": ct})
        rows.sort(key=lambda r: -r[key])
        return rows

    cum = [r for r in entries("cumtime_s")
           if not r["function"].startswith(("~:0(<built-in method builtins.exec>",))]
    text = io.StringIO()
    pstats.Stats(prof, stream=text).sort_stats("cumulative").print_stats(top)
    return {"config": str(config), "n_cases": len(cfg.cases), "samples": cfg.samples.to_dict(),
            "wall_s": wall, "profiled_total_s": total, "top_cumulative": cum[:top],
            "top_tottime": entries("tottime_s")[:15], "pstats_text": text.getvalue()}


# ---------------------------------------------------------------------------------- throughput

def throughput(*, workdir: Path, n_cases: int = 2000, workers=(1, 2), budget_s: float = 600.0,
               force_full: bool = False, pilot: bool = True, log=print) -> dict:
    """Items 3 (throughput, speed-up, floor); see the module docstring."""
    out: dict = {"n_cases_requested": n_cases, "workers": list(workers)}
    samples = FULL_SAMPLES
    pilot_res = None
    if pilot:
        cfg = bench_config(workdir / "pilot.yaml", n_cases=1, samples=FULL_SAMPLES, mus=MUS[:1],
                           n_q=1, batch_size=1, name="bench-pilot")
        pilot_res = {"n_cases": cfg["n_cases"], "samples": FULL_SAMPLES, "batch_size": 1,
                     "runs": {}}
        for w in workers:
            res = run_cli(cfg["path"], workdir / "pilot-data", workers=w)
            res["cases_per_s"] = cfg["n_cases"] / res["wall_s"]
            pilot_res["runs"][str(w)] = res
            log(f"  pilot  full samples {cfg['n_cases']} cases, {w} worker(s): "
                f"{res['wall_s']:.1f} s = {res['cases_per_s']:.3f} cases/s")
        rate = max(r["cases_per_s"] for r in pilot_res["runs"].values())
        predicted = n_cases / rate * (1 + 1 / max(workers))   # the 1-worker run is slower
        pilot_res["predicted_full_sweep_s"] = predicted
        batches, n_rep = replicated_batches(workdir / "pilot-data", n_cases=n_cases,
                                            batch_size=BATCH_SIZE)
        pilot_res["floor_full_samples"] = parquet_floor(batches, n_rep, workdir)
        log(f"  floor  full samples ({n_rep} cases, pilot rows replicated): "
            f"{pilot_res['floor_full_samples']['cases_per_s']:.0f} cases/s")
        if predicted > budget_s and not force_full:
            samples = REDUCED_SAMPLES
            out["samples_note"] = (
                f"full samples predicted to take {predicted:.0f} s for the {n_cases}-case "
                f"sweeps with {'/'.join(map(str, workers))} workers (pilot "
                f"{rate:.3f} cases/s), above the {budget_s:.0f} s budget: the large sweeps "
                f"use spatial 0 (no volume), planar and sections kept")
        out["pilot"] = pilot_res
    out["samples"] = samples
    cfg = bench_config(workdir / "sweep.yaml", n_cases=n_cases, samples=samples)
    out["n_cases"] = cfg["n_cases"]
    out["config"] = cfg["config"]
    runs = {}
    for w in workers:
        res = run_cli(cfg["path"], workdir / f"sweep-data-{w}", workers=w)
        res["cases_per_s"] = cfg["n_cases"] / res["wall_s"]
        runs[str(w)] = res
        log(f"  sweep  {cfg['n_cases']} cases {samples}, {w} worker(s): {res['wall_s']:.1f} s "
            f"= {res['cases_per_s']:.1f} cases/s")
    out["runs"] = runs
    if "1" in runs and "2" in runs:
        out["speedup_2_vs_1"] = runs["1"]["wall_s"] / runs["2"]["wall_s"]
    last = workdir / f"sweep-data-{max(workers)}"
    out["floor"] = parquet_floor(_read_batches(last), cfg["n_cases"], workdir)
    log(f"  floor  {cfg['n_cases']} cases: write {out['floor']['write_s']:.2f} s = "
        f"{out['floor']['cases_per_s']:.0f} cases/s")
    for w in workers:
        shutil.rmtree(workdir / f"sweep-data-{w}", ignore_errors=True)
    return out


def issue_sweep(*, workdir: Path, workers: int = 2, repeats: int = 3, log=print) -> dict:
    """The issue-15 sweep against its write floor (module docstring)."""
    out_dir = workdir / "issue-data"
    runs = []
    for _ in range(repeats):
        runs.append(run_cli(ISSUE_CONFIG, out_dir, workers=workers))
    walls = [r["wall_s"] for r in runs]
    wall = statistics.median(walls)
    batches = _read_batches(out_dir)
    n_cases = sum(b["cases"].num_rows for b in batches)
    floor = parquet_floor(batches, n_cases, workdir)
    ratio = wall / floor["plain_write_s"]
    out = {"config": str(ISSUE_CONFIG.relative_to(ROOT)), "workers": workers,
           "n_cases": n_cases, "runs": runs, "wall_s": wall, "wall_s_all": walls,
           "cases_per_s": n_cases / wall, "floor": floor,
           "floor_cases_per_s": n_cases / floor["plain_write_s"], "ratio": ratio,
           "ratio_vs_dataset_writer": wall / floor["write_s"],
           "ratio_vs_dataset_options": wall / floor["plain_write_dataset_options_s"],
           "target_ratio": ISSUE_RATIO_TARGET}
    log(f"  issue-15 sweep {n_cases} cases, {workers} workers: {wall:.1f} s "
        f"(median of {repeats}) = {out['cases_per_s']:.0f} cases/s; floor (pq.write_table) "
        f"{floor['plain_write_s']:.2f} s: ratio {ratio:.1f}x (with the dataset's options "
        f"{floor['plain_write_dataset_options_s']:.2f} s: {out['ratio_vs_dataset_options']:.1f}x; "
        f"DatasetWriter {floor['write_s']:.2f} s: {out['ratio_vs_dataset_writer']:.1f}x)")
    shutil.rmtree(out_dir, ignore_errors=True)
    return out
