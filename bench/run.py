"""Benchmarks entry point (``make bench``): writes reports/bench/results.json and summary.md.

    python bench/run.py            # full run (tens of minutes)
    python bench/run.py --quick    # reduced smoke run (< ~60 s)
    python bench/run.py --only radial,reference   # a subset of the parts
    python bench/run.py --summary-only             # summary.md again from results.json

Parts: ``radial`` (item 1), ``reference`` (item 2), ``sweep`` (items 3 and 5: throughput,
floor, profile), ``memory`` (item 4), ``bias`` (radii with gravity against without), ``spatial`` (a
three-arm spatial system against Clarabel), ``corners`` (every exact policy x torque norm,
bench/corners.py). See bench/README.md for what is measured and how.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench import bias as bias_bench  # noqa: E402
from bench import common, corners, monitor, radial, throughput  # noqa: E402
from bench import memory as memory_bench  # noqa: E402
from bench import spatial as spatial_bench  # noqa: E402
from bench.common import fmt_rate  # noqa: E402

PARTS = ("radial", "reference", "sweep", "memory", "bias", "spatial", "corners")

SMALL = {"planar": 90, "spatial": 0, "sections": 45}
QUICK = dict(
    radial=dict(systems=("case-I", "three-robot"), n_random=10_000, call_cap_s=0.05,
                time_budget_s=0.3, min_n=100),
    reference=dict(systems=("case-I",), n_clarabel=20, n_cvxpy=6),
    sweep=dict(n_cases=20, samples=SMALL, mus=throughput.MUS[:2]),
    profile=dict(n_cases=10, samples=SMALL, mus=throughput.MUS[:1]),
    memory=dict(n_small=20, n_large=60, samples=SMALL, mus=throughput.MUS[:2]),
    bias=dict(n=10_000),
    spatial=dict(n=500, n_clarabel=50),
    corners=dict(systems=("case-I",), n=2_000, volume_cap_s=5.0),
)
FULL = dict(
    radial=dict(n_random=radial.N_RANDOM, call_cap_s=3.0),
    reference=dict(n_clarabel=200, n_cvxpy=100),
    sweep=dict(n_cases=2000, budget_s=900.0),
    memory=dict(n_small=2000, n_large=20000, budget_s=600.0),
    bias=dict(n=100_000),
    spatial=dict(n=4000, n_clarabel=200),
    corners=dict(n=corners.N_DIRECTIONS, volume_cap_s=corners.VOLUME_CAP_S),
)
MEMORY_SCALED_SAMPLES = {"planar": 90, "spatial": 0, "sections": 45}


def log(msg: str) -> None:
    print(msg, flush=True)


def run_sweep_part(quick: bool, workdir: Path) -> dict:
    if quick:
        q = QUICK["sweep"]
        cfg = throughput.bench_config(workdir / "sweep.yaml", n_cases=q["n_cases"],
                                       samples=q["samples"], mus=q["mus"])
        runs = {}
        for w in (1, 2):
            res = throughput.run_cli(cfg["path"], workdir / f"sweep-data-{w}", workers=w)
            res["cases_per_s"] = cfg["n_cases"] / res["wall_s"]
            runs[str(w)] = res
            log(f"  sweep  {cfg['n_cases']} cases {q['samples']}, {w} worker(s): "
                f"{res['wall_s']:.1f} s = {res['cases_per_s']:.1f} cases/s")
        out = {"n_cases": cfg["n_cases"], "samples": q["samples"], "config": cfg["config"],
               "runs": runs, "speedup_2_vs_1": runs["1"]["wall_s"] / runs["2"]["wall_s"],
               "samples_note": "quick run: reduced samples and case count"}
        out["floor"] = throughput.parquet_floor(throughput._read_batches(workdir / "sweep-data-2"),
                                                 cfg["n_cases"], workdir)
        p = QUICK["profile"]
        pcfg = throughput.bench_config(workdir / "profile.yaml", n_cases=p["n_cases"],
                                        samples=p["samples"], mus=p["mus"], name="bench-profile")
        out["profiles"] = {"reduced": throughput.profile_sweep(pcfg["path"], workdir / "prof")}
        return out
    f = FULL["sweep"]
    out = throughput.throughput(workdir=workdir, n_cases=f["n_cases"], budget_s=f["budget_s"],
                                 log=log)
    profiles = {}
    # the full-sample pilot sweep (10 cases: every system x policy), where volumes dominate
    profiles["full_samples_pilot"] = throughput.profile_sweep(workdir / "pilot.yaml",
                                                               workdir / "prof-full")
    log(f"  profile full-sample pilot: {profiles['full_samples_pilot']['wall_s']:.1f} s")
    # the samples the large sweep used, on 80 cases of its shape
    pcfg = throughput.bench_config(workdir / "profile.yaml", n_cases=80, samples=out["samples"],
                                    name="bench-profile")
    profiles["sweep_samples_80"] = throughput.profile_sweep(pcfg["path"], workdir / "prof-red")
    log(f"  profile 80 cases {out['samples']}: {profiles['sweep_samples_80']['wall_s']:.1f} s")
    out["profiles"] = profiles
    out["issue15"] = throughput.issue_sweep(workdir=workdir, log=log)
    return out


def run_memory_part(quick: bool, workdir: Path, sweep_res: dict | None) -> dict:
    if quick:
        q = QUICK["memory"]
        res = memory_bench.memory(workdir=workdir, samples=q["samples"], n_small=q["n_small"],
                                  n_large=q["n_large"], workers=2, mus=q["mus"], log=log)
        res["samples_note"] = "quick run: reduced samples and case counts"
        return res
    f = FULL["memory"]
    samples = dict((sweep_res or {}).get("samples") or throughput.REDUCED_SAMPLES)
    note = None
    two = ((sweep_res or {}).get("runs") or {}).get("2")
    if two:
        rate = sweep_res["n_cases"] / two["wall_s"]
        predicted = f["n_large"] / rate
        if predicted > f["budget_s"]:
            note = (f"the {f['n_large']}-case sweep at samples {samples} was predicted to take "
                    f"{predicted:.0f} s (> {f['budget_s']:.0f} s) from the {sweep_res['n_cases']}-"
                    f"case 2-worker run ({rate:.1f} cases/s): both memory runs use samples "
                    f"{MEMORY_SCALED_SAMPLES}")
            samples = dict(MEMORY_SCALED_SAMPLES)
    res = memory_bench.memory(workdir=workdir, samples=samples, n_small=f["n_small"],
                              n_large=f["n_large"], workers=2, log=log)
    res["samples_note"] = note or f"both memory runs use the sweep benchmark's samples {samples}"
    return res


# ---------------------------------------------------------------------------------- summary

def _mib(x) -> str:
    return "n/a" if not x else f"{x / 2**20:.0f} MiB"


def _floor_detail(fl: dict) -> str:
    if fl.get("plain_write_s") is None:
        return ""
    return (f" (plain pq.write_table without fsync/rename {fl['plain_write_s']:.2f} s, "
            f"encoding to memory only {fl['encode_only_s']:.2f} s)")


def _f(x, fmt="{:.3g}") -> str:
    return "n/a" if x is None else fmt.format(x)


def targets(res: dict) -> list[dict]:
    out = []
    rad = {(r["system"], r["policy"], r["torque_norm"]): r for r in res.get("radial", [])}
    for pol in ("class_B", "class_C", "optimal_force", "optimal_wrench", "min_squeeze"):
        r = rad.get(("case-I", pol, "l2"))
        if r and r.get("status") == "ok":
            out.append({"target": f"case I mu (0.5,0.5) {pol} l2: radius at N=720 < 5 ms",
                        "value": f"{r['circle_ms']:.2f} ms", "met": r["circle_ms"] < radial.TARGET_MS_720})
    refs = [r for r in res.get("reference", []) if r.get("status") == "ok"
            and r["torque_norm"] == "l2" and r["system"] in ("case-I", "case-II")]
    for r in refs:
        ratio = r.get("ratio_vs_clarabel")
        acc = r["accuracy_clarabel"]
        out.append({"target": f"{r['system']} {r['policy']} l2: >= 1000x Clarabel one by one "
                              f"({r['reference']}), radii within 1e-7",
                    "value": f"{_f(ratio, '{:.0f}')}x, max rel {acc['max_rel_diff']:.1e}, "
                             f"zero mismatches {acc['n_zero_mismatch']}",
                    "met": bool(ratio is not None and ratio >= 1000 and acc["max_rel_diff"] <= 1e-7
                                and acc["n_zero_mismatch"] == 0)})
    for r in res.get("radial", []):
        if r.get("status") == "ok" and r["m"] == 2 and r["torque_norm"] == "l2" \
                and r["system"] in ("case-I", "case-II"):
            out.append({"target": f"{r['system']} {r['policy']} l2: ~8M directions/s on one core "
                                  f"(N={r['random_n_measured']})",
                        "value": f"{fmt_rate(r['random_dirs_per_s'])}/s",
                        "met": r["random_dirs_per_s"] >= 8e6})
    sw = res.get("sweep")
    if sw and sw.get("runs"):
        full = sw.get("samples") == throughput.FULL_SAMPLES
        two = sw["runs"].get("2")
        pilot2 = ((sw.get("pilot") or {}).get("runs") or {}).get("2")
        if full and two:
            out.append({"target": "sweep >= 1000 cases/s, 2 workers, full samples",
                        "value": f"{two['cases_per_s']:.1f} cases/s", "met": two["cases_per_s"] >= 1000})
        elif pilot2:
            out.append({"target": "sweep >= 1000 cases/s, 2 workers, full samples",
                        "value": f"{pilot2['cases_per_s']:.3f} cases/s (full-sample pilot, "
                                 f"{sw['pilot']['n_cases']} cases); {two['cases_per_s']:.1f} "
                                 f"cases/s at {sw['samples']}",
                        "met": False})
        elif two:
            out.append({"target": "sweep >= 1000 cases/s, 2 workers, full samples",
                        "value": f"{two['cases_per_s']:.1f} cases/s at {sw['samples']} (not full)",
                        "met": None})
        iss = sw.get("issue15")
        if iss:
            out.append({"target": f"issue-15 sweep ({iss['n_cases']} cases, 2 workers) within "
                                  f"{iss['target_ratio']:g}x of its pyarrow write floor",
                        "value": f"{iss['ratio']:.1f}x ({iss['cases_per_s']:.0f} cases/s; floor "
                                 f"{iss['floor']['plain_write_s']:.2f} s)",
                        "met": iss["ratio"] <= iss["target_ratio"]})
        if sw.get("speedup_2_vs_1") is not None:
            out.append({"target": "2 workers >= 1.8x 1 worker",
                        "value": f"{sw['speedup_2_vs_1']:.2f}x ({sw['n_cases']} cases, {sw['samples']}; "
                                 f"1-min load before the runs: "
                                 f"{'/'.join(str((r.get('loadavg_before') or ['?'])[0]) for r in sw['runs'].values())})",
                        "met": sw["speedup_2_vs_1"] >= 1.8})
    mem = res.get("memory")
    if mem and mem.get("runs"):
        g = mem.get("growth_peak_tree_rss")
        out.append({"target": f"{mem['runs'][1]['n_cases']}-case peak memory within 10% of the "
                              f"{mem['runs'][0]['n_cases']}-case one",
                    "value": f"{_f(None if g is None else 100 * g, '{:+.1f}')} % (process tree sum); "
                             f"{_f(None if mem.get('growth_rusage_maxrss') is None else 100 * mem['growth_rusage_maxrss'], '{:+.1f}')} % (rusage)",
                    "met": mem.get("target_within_10pct")})
    for r in res.get("bias", []):
        out.append({"target": f"case I {r['policy']} l2: radii with gravity within "
                              f"{bias_bench.TARGET_RATIO:g}x of without (N = {r['n']})",
                    "value": f"{r['ratio']:.2f}x", "met": r["ratio"] <= bias_bench.TARGET_RATIO})
    for r in res.get("spatial", []):
        if r.get("variant", "circular") != "circular":
            continue
        out.append({"target": f"spatial three arms {r['policy']} l2 ({r['directions']}): >= {spatial_bench.TARGET_RATIO:g}x "
                              f"Clarabel per direction, radii within {spatial_bench.TARGET_RDIFF:g}",
                    "value": f"{r['ratio']:.1f}x, max rel diff {r['max_rel_diff']:.1e}"
                             + (f", certified {r['certified']:.0%}" if "certified" in r else ""),
                    "met": r["ratio"] >= spatial_bench.TARGET_RATIO
                    and r["max_rel_diff"] <= spatial_bench.TARGET_RDIFF})
    rows = (res.get("corners") or {}).get("rows", [])
    exact = [r for r in rows if r["torque_norm"] != "l2"]
    rated = [r for r in rows if r.get("rate_ratio_vs_case_I_l2") is not None
             and not (r["system"] == "case-I" and r["torque_norm"] == "l2")]
    if rated:
        low = sorted((r for r in rated if r["rate_ratio_vs_case_I_l2"] < corners.TARGET_RATE_RATIO),
                     key=lambda r: r["rate_ratio_vs_case_I_l2"])
        worst = min(rated, key=lambda r: r["rate_ratio_vs_case_I_l2"])
        out.append({"target": f"corners: every row's rate >= {corners.TARGET_RATE_RATIO:g}x case I's "
                              f"l2 rate of its policy ({len(rated)} rows)",
                    "value": (f"{len(low)} below: " + "; ".join(
                        f"{r['system']} {r['policy']} {r['torque_norm']} "
                        f"{r['rate_ratio_vs_case_I_l2']:.3g}x" for r in low)) if low
                    else f"least {worst['rate_ratio_vs_case_I_l2']:.3g}x "
                         f"({worst['system']} {worst['policy']} {worst['torque_norm']})",
                    "met": not low})
    vols = [r for r in exact if r.get("volume_ratio_vs_l2") is not None]
    if vols:
        bad = [r for r in vols if r["volume_capped"]
               or r["volume_ratio_vs_l2"] > corners.TARGET_VOLUME_RATIO
               or r["volume_cpu_s"] > corners.TARGET_VOLUME_S]
        out.append({"target": f"corners: every non-l2 volume within {corners.TARGET_VOLUME_RATIO:g}x "
                              f"its l2 time and <= {corners.TARGET_VOLUME_S:g} s CPU ({len(vols)} rows)",
                    "value": f"at most {max(r['volume_ratio_vs_l2'] for r in vols):.2g}x, "
                             f"{max(r['volume_cpu_s'] for r in vols):.2f} s"
                             + (f"; {len(bad)} beyond" if bad else ""),
                    "met": not bad})
    return out


def summary_md(res: dict) -> str:
    m, lib, g = res["machine"], res["libraries"], res["git"]
    L = []
    L.append("# Benchmarks\n")
    L.append(f"Run {res['started']} ({'quick' if res['quick'] else 'full'} run, "
             f"{res['elapsed_s']:.0f} s). What is measured and how: bench/README.md. "
             f"Raw numbers: results.json.\n")
    L.append("## Machine\n")
    L.append(f"- CPU: {m['cpu_model']}; logical cores {m['logical_cores']}, physical "
             f"{m['physical_cores']}, usable by this process {m['usable_cores']}")
    L.append(f"- RAM: {m['ram_gib']} GiB; {m['platform']}")
    L.append(f"- Python {m['python']} ({m['python_implementation']}); BLAS thread env "
             f"{m['blas_threads_env']}")
    L.append("- Libraries: " + ", ".join(f"{k} {v}" for k, v in lib.items()))
    L.append(f"- Commit: {g['commit']}{' (tracked files had uncommitted changes)' if g['dirty'] else ''}")
    L.append(f"- Load average (1, 5, 15 min) at start {res.get('loadavg_start')}, at end "
             f"{res.get('loadavg_end')}; each measurement records its own in results.json. "
             f"A load above the core count means other work shared the cores and wall times "
             f"are inflated (the CPU-time columns are less affected).\n")

    L.append("## Targets\n")
    L.append("| target | measured | met |\n|---|---|---|")
    for t in res.get("targets", []):
        met = {True: "yes", False: "**no**", None: "n/a"}[t["met"]]
        L.append(f"| {t['target']} | {t['value']} | {met} |")
    L.append("")

    if res.get("radial"):
        L.append("## 1. Radial function `Case.radius` (single process)\n")
        L.append("Median of 5 timed calls after one warm-up call (`time.perf_counter`). "
                 "720: the alpha = 0 circle, ms per call. Random: uniform unit directions "
                 "(seeded), directions per second = N / median call time; N' < 100000 where a "
                 "call would exceed the per-call cap (the first N' of the same directions). "
                 "Build: `Case(spec)` construction. Systems: "
                 + "; ".join(f"{k}: {v}" for k, v in common.SYSTEM_NOTES.items())
                 + ". mu = (0.5, 0.5[, 0.5]).\n")
        L.append("| system | policy | norm | build ms | 720: ms/call | 720: CPU ms/call | random N' | "
                 "random: dirs/s | random: dirs per CPU-s | in 10k blocks: dirs/s (per CPU-s) | "
                 "zero radii | load |\n|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in res["radial"]:
            if r["status"] != "ok":
                L.append(f"| {r['system']} | {r['policy']} | {r['torque_norm']} | n/a | n/a | n/a "
                         f"| n/a | n/a | n/a | n/a | n/a: {r['reason'][:90]} | |")
                continue
            L.append(f"| {r['system']} | {r['policy']} | {r['torque_norm']} | {r['build_ms']:.1f} | "
                     f"{r['circle_ms']:.2f} | {r['circle_cpu_ms']:.2f} | "
                     f"{r['random_n_measured']} | {fmt_rate(r['random_dirs_per_s'])} | "
                     f"{fmt_rate(r['random_dirs_per_cpu_s'])} | "
                     + (f"{fmt_rate(r['random_chunked_dirs_per_s'])} ({fmt_rate(r['random_chunked_dirs_per_cpu_s'])}) | "
                        if r.get('random_chunked_dirs_per_s') else "| ")
                     + f"{100 * r['random_zero_fraction']:.0f} % | {(r.get('loadavg_before') or ['?'])[0]} |")
        L.append("")

    if res.get("reference"):
        refs = res["reference"]
        n = next((r["n_directions"] for r in refs if r.get("status") == "ok"), 0)
        ncv = next((r.get("cvxpy_n_directions") for r in refs if r.get("status") == "ok"), 0)
        L.append("## 2. One direction at a time: Clarabel and cvxpy\n")
        L.append(f"{n} directions (half from the 720-circle, half from the random set); "
                 f"cvxpy on {ncv} of them. Time per direction = median over directions of the "
                 f"wall time of one direction's solve(s), problem assembly included "
                 f"(Clarabel: a new `DefaultSolver` per solve; cvxpy: one DPP problem with "
                 f"parameters, compiled once in a warm-up, then `solve(solver=CLARABEL)` per "
                 f"direction). Clarabel tolerances tol_gap_abs = tol_gap_rel = tol_feas = "
                 f"{radial.CLARABEL_TOL:g} (defaults 1e-8), the same through cvxpy. Ratio = "
                 f"reference time per direction x vectorised rate at N' (table 1). Reference "
                 f"kinds: single-stage = max s over all admissible distributions (the "
                 f"optimal_* problem); two-stage = min_squeeze (LP least normal force, then "
                 f"least torque norm; its ratio is also given against the single-stage solve); "
                 f"policy-rules = class_B/class_C rules written out per direction with Clarabel "
                 f"LPs (class-B squeeze) and SOCPs (torque norm over null-space motion), ratio "
                 f"also against the single-stage solve. Relative difference over directions "
                 f"with nonzero radius; a radius below 1e-7 x the subset's largest counts as 0.\n")
        L.append("| system | policy | norm | reference | Clarabel ms/dir | ratio | ratio vs single-stage | "
                 "max rel diff | zeros (both / mismatch) | cvxpy ms/dir | ratio vs cvxpy | cvxpy max rel |\n"
                 "|---|---|---|---|---|---|---|---|---|---|---|---|")
        for r in refs:
            if r["status"] != "ok":
                L.append(f"| {r['system']} | {r['policy']} | {r['torque_norm']} | n/a | | | | | | | | |")
                continue
            a = r["accuracy_clarabel"]
            cva = r.get("accuracy_cvxpy") or r.get("cvxpy_vs_clarabel_single_stage") or {}
            L.append(f"| {r['system']} | {r['policy']} | {r['torque_norm']} | {r['reference']} | "
                     f"{r['clarabel_ms_per_dir']:.3f} | {_f(r.get('ratio_vs_clarabel'), '{:.1f}')} | "
                     f"{_f(r.get('ratio_vs_clarabel_single_stage'), '{:.1f}')} | "
                     f"{a['max_rel_diff']:.1e} | {a['n_zero_both']} / {a['n_zero_mismatch']} | "
                     f"{_f(r.get('cvxpy_ms_per_dir'), '{:.2f}')} | {_f(r.get('ratio_vs_cvxpy'), '{:.0f}')} | "
                     f"{_f(cva.get('max_rel_diff'), '{:.1e}')}{'' if 'accuracy_cvxpy' in r else ' (vs Clarabel single-stage)'} |")
        L.append("")

    sw = res.get("sweep")
    if sw:
        L.append("## 3. End-to-end sweep\n")
        L.append("`python -m pipeline sweep CONFIG --out DIR --workers N --fresh --quiet` in a "
                 "subprocess (loky backend); cases/s = cases / wall time of the whole command "
                 "(start-up, imports, worker start-up and Parquet writing included). Sweep: "
                 "systems case-I and case-II x robot 1 joint 2 linspace(-170, -10) deg x mu "
                 "(0.5,0.5), (0.3,0.7), (0.1,0.9), (0.7,0.3) x the five policies, l2, batch size "
                 f"{throughput.BATCH_SIZE}. Floor: the same rows written again with "
                 "`DatasetWriter.write_batch` alone (zstd, fsync, atomic rename), median of 3.\n")
        if sw.get("samples_note"):
            L.append(f"Samples: {sw['samples_note']}.\n")
        if sw.get("pilot"):
            p = sw["pilot"]
            L.append(f"Full-sample pilot ({p['n_cases']} cases: each system x policy, mu "
                     f"(0.5,0.5), joint -90 deg, batch size 1, samples {p['samples']}):")
            for w, r in p["runs"].items():
                L.append(f"- {w} worker(s): {r['wall_s']:.1f} s, {r['cases_per_s']:.3f} cases/s, "
                         f"CPU user {r['cpu_user_s']:.1f} s")
            fl = p["floor_full_samples"]
            L.append(f"- predicted time of the {sw['n_cases_requested']}-case sweeps at full samples: "
                     f"{p['predicted_full_sweep_s']:.0f} s")
            L.append(f"- Parquet floor at full samples ({fl['n_cases']} cases = the pilot's rows "
                     f"replicated in {fl['n_batches']} batches, {fl['rows']['boundary']} boundary "
                     f"rows, {fl['bytes'] / 2**20:.1f} MiB): {fl['write_s']:.2f} s = "
                     f"{fl['cases_per_s']:.0f} cases/s" + _floor_detail(fl) + "\n")
        L.append(f"{sw['n_cases']} cases, samples {sw['samples']}:\n")
        L.append("| workers | wall s | cases/s | CPU user+sys s (rusage: the CLI process and the "
                 "children it waited for; loky workers are not reaped, so not counted) | "
                 "peak tree RSS | load before |\n"
                 "|---|---|---|---|---|---|")
        for w, r in sw["runs"].items():
            L.append(f"| {w} | {r['wall_s']:.1f} | {r['cases_per_s']:.1f} | "
                     f"{r['cpu_user_s'] + r['cpu_sys_s']:.1f} | {_mib(r['peak_tree_rss'])} | "
                     f"{(r.get('loadavg_before') or ['?'])[0]} |")
        if sw.get("speedup_2_vs_1") is not None:
            L.append(f"\nSpeed-up 2 vs 1 worker: {sw['speedup_2_vs_1']:.2f}x.")
        fl = sw["floor"]
        L.append(f"Parquet floor (same rows, {fl['rows']['boundary']} boundary rows, "
                 f"{fl['bytes'] / 2**20:.1f} MiB in {fl['n_batches']} batches): {fl['write_s']:.2f} s "
                 f"= {fl['cases_per_s']:.0f} cases/s" + _floor_detail(fl) + ".\n")
        iss = sw.get("issue15")
        if iss:
            f15 = iss["floor"]
            L.append(f"Issue-15 sweep (`{iss['config']}`, {iss['n_cases']} cases, "
                     f"{iss['workers']} workers): {iss['wall_s']:.1f} s median of "
                     f"{len(iss['wall_s_all'])} = {iss['cases_per_s']:.0f} cases/s; write floor "
                     f"(plain pq.write_table of its parts) {f15['plain_write_s']:.2f} s: "
                     f"**{iss['ratio']:.1f}x** (target <= {iss['target_ratio']:g}x); with the "
                     f"dataset's write options {f15['plain_write_dataset_options_s']:.2f} s "
                     f"({iss['ratio_vs_dataset_options']:.1f}x), DatasetWriter "
                     f"{f15['write_s']:.2f} s ({iss['ratio_vs_dataset_writer']:.1f}x); 1-min load "
                     f"before the runs: "
                     f"{'/'.join(str((r.get('loadavg_before') or ['?'])[0]) for r in iss['runs'])}.\n")

    mem = res.get("memory")
    if mem:
        L.append("## 4. Peak memory\n")
        L.append("Sweep CLI with 2 workers, same shape as section 3, only the joint-angle grid "
                 "grows. Peak tree RSS: largest sum of RSS over the sweep process and all its "
                 f"descendants, sampled every {monitor.POLL_S} s with psutil; peak process: "
                 "largest single process in those samples; rusage: "
                 "`getrusage(RUSAGE_CHILDREN).ru_maxrss` in a wrapper process (kernel peak of the "
                 "largest single waited-for process). " + (mem.get("samples_note") or "") + "\n")
        L.append("| cases | wall s | cases/s | peak tree RSS | peak process RSS | rusage maxrss | "
                 "processes |\n|---|---|---|---|---|---|---|")
        for r in mem["runs"]:
            L.append(f"| {r['n_cases']} | {r['wall_s']:.1f} | {r['cases_per_s']:.1f} | "
                     f"{_mib(r['peak_tree_rss'])} | {_mib(r['peak_proc_rss'])} | "
                     f"{_mib(r['rusage_maxrss'])} | {r['max_processes']} |")
        gs = [f"{k.replace('growth_', '')} {100 * v:+.1f} %" for k, v in mem.items()
              if k.startswith("growth_")]
        L.append(f"\nGrowth large vs small: {', '.join(gs)}.\n")

    if sw and sw.get("profiles"):
        L.append("## 5. Profile\n")
        L.append("cProfile of `run_sweep` in-process with one worker (joblib runs the batches "
                 "sequentially in this process). Top entries by cumulative time (paths relative "
                 "to the repository or the venv).\n")
        for name, p in sw["profiles"].items():
            L.append(f"### {name}: {p['n_cases']} cases, samples {p['samples']}, "
                     f"{p['wall_s']:.1f} s under the profiler\n")
            L.append("| function | calls | tottime s | cumtime s |\n|---|---|---|---|")
            for e in p["top_cumulative"][:20]:
                L.append(f"| `{e['function']}` | {e['ncalls']} | {e['tottime_s']:.2f} | "
                         f"{e['cumtime_s']:.2f} |")
            L.append("\nTop by own time:\n")
            L.append("| function | calls | tottime s | cumtime s |\n|---|---|---|---|")
            for e in p["top_tottime"][:10]:
                L.append(f"| `{e['function']}` | {e['ncalls']} | {e['tottime_s']:.2f} | "
                         f"{e['cumtime_s']:.2f} |")
            L.append("")
    if res.get("bias"):
        L.append("## 6. Radii with gravity against without (case I, l2)\n")
        L.append("`Case.radius(U)` at N random unit directions with gravity (0, -9.81) m/s^2 "
                 "(first exit) and without, same policy, torque limits (40, 25) N m; the two "
                 "calls alternate after a warm-up, ratio = median of the per-round ratios "
                 "(bench/bias.py). Target: ratio <= 2.\n")
        L.append("| policy | N | without ms | with gravity ms | ratio | hold torque |\n"
                 "|---|---|---|---|---|---|")
        for r in res["bias"]:
            L.append(f"| {r['policy']} | {r['n']} | {r['plain_s'] * 1e3:.1f} | "
                     f"{r['biased_s'] * 1e3:.1f} | {r['ratio']:.2f} | {r['hold_torque']:.3f} |")
        L.append("")
    if res.get("spatial"):
        L.append("## 7. Spatial radial function against Clarabel (Panda, UR5, Kinova; l2)\n")
        L.append("`SpatialCase.radius(D)` at N random unit 6-D directions and at the volume's "
                 "sphere nodes (each call without earlier calls' solutions), and `case-work`: a "
                 "fresh case's area and both volumes (their directions per second), against "
                 "Clarabel one direction at a time on the same cone program (matrices built "
                 "once), the two timed alternately in one process and each rate from its least "
                 "CPU time, bench/spatial.py. Target: >= 20x (aim "
                 "100x), radii within 1e-6 relative.\n")
        L.append("| policy | cones, norm | directions | N | ours dirs/s | Clarabel dirs/s | ratio | max rel diff |\n"
                 "|---|---|---|---|---|---|---|---|")
        for r in res["spatial"]:
            cones = "circular, l2" if r.get("variant", "circular") == "circular" else "one pyramid, linf"
            L.append(f"| {r['policy']} | {cones} | {r['directions']} | {r['n']} | {r['ours_dirs_per_s']:,.0f} | "
                     f"{r['clarabel_dirs_per_s']:,.0f} | {r['ratio']:.1f} | {r['max_rel_diff']:.1e} |")
        L.append("")
    if res.get("corners"):
        L.append("## 9. The slow corners (bench/corners.py)\n")
        L.append(corners.table_md(res["corners"]))
    if res.get("notes"):
        L.append("## Notes\n")
        L += [f"- {n}" for n in res["notes"]]
        L.append("")
    if res.get("errors"):
        L.append("## Errors\n")
        for k, v in res["errors"].items():
            L.append(f"- {k}: {v}")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="reduced smoke run (< ~60 s)")
    ap.add_argument("--only", help=f"comma-separated parts of {','.join(PARTS)}")
    ap.add_argument("--out", default=str(common.REPORT_DIR), help="output directory")
    ap.add_argument("--summary-only", action="store_true",
                    help="rewrite OUT/summary.md (and the targets) from OUT/results.json")
    args = ap.parse_args(argv)
    if args.summary_only:
        path = Path(args.out) / "results.json"
        res = json.loads(path.read_text())
        res["targets"] = targets(res)
        path.write_text(json.dumps(res, indent=2, default=str) + "\n")
        (Path(args.out) / "summary.md").write_text(summary_md(res))
        log(f"rewrote {Path(args.out) / 'summary.md'}")
        return 0
    parts = args.only.split(",") if args.only else list(PARTS)
    bad = set(parts) - set(PARTS)
    if bad:
        ap.error(f"unknown parts {sorted(bad)}; choose from {PARTS}")
    out_dir = Path(args.out)
    t0 = time.perf_counter()
    res = {"quick": args.quick, "started": time.strftime("%Y-%m-%d %H:%M:%S %Z"),
           "machine": common.machine_info(), "libraries": common.library_versions(),
           "git": common.git_info(), "parts": parts, "errors": {},
           "loadavg_start": common.loadavg()}
    cfg = QUICK if args.quick else FULL
    log(f"bench: {'quick' if args.quick else 'full'} run, parts {parts}")
    with tempfile.TemporaryDirectory(prefix="bench-") as tmp:
        tmp = Path(tmp)
        if "radial" in parts or "reference" in parts:
            log("1. radial-function throughput")
            res["radial"] = radial.throughput(**cfg["radial"], log=log)
        if "reference" in parts:
            log("2. one by one with Clarabel / cvxpy")
            res["reference"] = radial.reference(res["radial"], **cfg["reference"], log=log)
        if "sweep" in parts:
            log("3./5. sweep throughput, floor, profile")
            try:
                res["sweep"] = run_sweep_part(args.quick, tmp / "sweep")
            except Exception as exc:  # noqa: BLE001 -- report it, keep the other parts
                res["errors"]["sweep"] = f"{type(exc).__name__}: {exc}"
                log(f"  sweep failed: {exc}")
        if "bias" in parts:
            log("6. radii with gravity against without")
            res["bias"] = bias_bench.bias_ratio(**cfg["bias"], log=log)
        if "spatial" in parts:
            log("7. spatial radial function against Clarabel")
            res["spatial"] = spatial_bench.run(**cfg["spatial"])
        if "corners" in parts:
            log("9. the slow corners: exact policies x torque norms")
            res["corners"] = corners.corners(**cfg["corners"], log=log)
        if "memory" in parts:
            log("4. peak memory")
            try:
                res["memory"] = run_memory_part(args.quick, tmp / "memory", res.get("sweep"))
            except Exception as exc:  # noqa: BLE001
                res["errors"]["memory"] = f"{type(exc).__name__}: {exc}"
                log(f"  memory failed: {exc}")
    res["elapsed_s"] = time.perf_counter() - t0
    res["loadavg_end"] = common.loadavg()
    res["targets"] = targets(res)
    out_dir.mkdir(parents=True, exist_ok=True)
    for p in (res.get("sweep") or {}).get("profiles", {}).values():
        p.pop("pstats_text", None)
    (out_dir / "results.json").write_text(json.dumps(res, indent=2, default=str) + "\n")
    (out_dir / "summary.md").write_text(summary_md(res))
    log(f"wrote {out_dir / 'results.json'} and {out_dir / 'summary.md'} "
        f"({res['elapsed_s']:.0f} s)")
    return 1 if res["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
