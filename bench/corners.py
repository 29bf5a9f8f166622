"""The slow corners: every exact policy under every torque norm (issue 15's table).

    python bench/corners.py [--n 20000] [--volume-cap 60] [--systems case-I,three-3link]
                            [--policies optimal_force,...] [--norms l2_per_robot,...]
                            [--out FILE.json]

For each system x policy (optimal_force, optimal_wrench, min_squeeze) x torque norm (l2,
l2_per_robot, linf):

- rate: ``Case.radius(U)`` on N (2e4) seeded random unit directions in one call, directions
  per second = N / median wall time of 3 calls after one warm-up call (common.timeit);
- volume: ``Case(spec).volume()`` on a fresh case (so the alpha = 0 section it needs for its
  breaks is included), one call, wall time; capped at ``--volume-cap`` seconds by the case
  budget (pipeline.mechanics.deadline), a capped volume is reported as "> cap".

Ratios (the issue's targets): rate / the same policy's l2 rate on case I (target >= 0.1),
volume time / the same system and policy's l2 volume time (target <= 10, and a few seconds).

Systems: case-I (docs/method.md 7); three-3link: case II plus a third 3-link arm at
q = (0, 60, 30) deg touching (0, -0.5) with normal 90 deg, mu 0.5 everywhere; random-m
(m = 2, 3, 4): seeded random systems of m robots with 2-4-link arms (:func:`random_spec`).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from itertools import product
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.common import case_spec, loadavg, random_unit, robot, timeit  # noqa: E402
from pipeline.errors import CaseTimeoutError  # noqa: E402
from pipeline.mechanics.case import Case  # noqa: E402
from pipeline.mechanics.deadline import case_deadline  # noqa: E402
from pipeline.mechanics.spec import CaseSpec, RobotSpec  # noqa: E402

POLICIES = ("optimal_force", "optimal_wrench", "min_squeeze")
NORMS = ("l2", "l2_per_robot", "linf")
SYSTEMS = ("case-I", "three-3link", "random-2", "random-3", "random-4")
N_DIRECTIONS = 20_000
VOLUME_CAP_S = 60.0
RANDOM_SEEDS = {2: 7, 3: 11, 4: 5}


def random_arm(rng: np.random.Generator, n: int, point, normal_deg: float, mu: float) -> RobotSpec:
    """A random planar arm of n links touching ``point``, away from singular postures
    (sigma_min / sigma_max of the tip Jacobian > 0.05)."""
    while True:
        length = rng.uniform(0.4, 1.4, n)
        q = rng.uniform(-170, 170, n)
        th = np.cumsum(np.deg2rad(q))
        J = np.array([[-np.sum(length[j:] * np.sin(th[j:])) for j in range(n)],
                      [np.sum(length[j:] * np.cos(th[j:])) for j in range(n)]])
        sv = np.linalg.svd(J, compute_uv=False)
        if sv[-1] / sv[0] > 0.05:
            break
    mass = rng.uniform(0.3, 2.0, n)
    return RobotSpec(length=tuple(length), mass=tuple(mass),
                     com=tuple(length * rng.uniform(0.15, 0.85, n)),
                     inertia=tuple(mass * length ** 2 * rng.uniform(0.02, 0.2, n)),
                     torque_limit=tuple(rng.uniform(0.5, 3.0, n)), q_deg=tuple(q),
                     point=(float(point[0]), float(point[1])), normal_deg=float(normal_deg),
                     mu=float(mu))


def random_spec(m: int, *, policy: str, torque_norm: str) -> CaseSpec:
    """m random robots with 2-4-link arms on a circle around the object (seed RANDOM_SEEDS[m]),
    normals roughly inward, mu in [0.2, 1.0]."""
    rng = np.random.default_rng(RANDOM_SEEDS[m])
    ang = rng.uniform(0, 2 * np.pi) + np.arange(m) * 2 * np.pi / m + rng.uniform(-0.6, 0.6, m) / m
    robots = []
    for i in range(m):
        rad = rng.uniform(0.2, 0.8)
        p = (rad * np.cos(ang[i]), rad * np.sin(ang[i]))
        nd = np.rad2deg(ang[i] + np.pi) + rng.uniform(-60, 60)
        robots.append(random_arm(rng, int(rng.integers(2, 5)), p, nd, rng.uniform(0.2, 1.0)))
    return CaseSpec(robots=tuple(robots), object_mass=float(rng.uniform(0.5, 2.0)),
                    object_inertia=float(rng.uniform(0.05, 0.5)), policy=policy,
                    torque_norm=torque_norm, name=f"random-{m}")


def spec_of(system: str, *, policy: str, torque_norm: str) -> CaseSpec:
    """The CaseSpec of a benchmark system (module doc)."""
    if system == "case-I":
        return case_spec("case-I", policy=policy, torque_norm=torque_norm)
    if system == "three-3link":
        robots = (robot((90, -45, -45), (-0.5, 0.0), 0.0, 0.5),
                  robot((90, 45, 45), (0.5, 0.0), 180.0, 0.5),
                  robot((0, 60, 30), (0.0, -0.5), 90.0, 0.5))
        return CaseSpec(robots=robots, object_mass=1.0, object_inertia=1.0 / 6.0, policy=policy,
                        torque_norm=torque_norm, name=system)
    return random_spec(int(system.split("-")[1]), policy=policy, torque_norm=torque_norm)


def measure(system: str, policy: str, norm: str, *, n: int, volume_cap_s: float,
            repeats: int = 3) -> dict:
    """Rate of Case.radius on n random directions and the time of one fresh volume."""
    spec = spec_of(system, policy=policy, torque_norm=norm)
    U = random_unit(n)
    load0 = loadavg()
    case = Case(spec)
    t = timeit(lambda: case.radius(U), warmup=lambda: case.radius(U[:200]), repeats=repeats,
               budget_s=10.0)
    fresh = Case(spec)
    c0 = time.process_time()
    t0 = time.perf_counter()
    volume = None
    capped = False
    try:
        with case_deadline(volume_cap_s):
            volume = fresh.volume()
    except CaseTimeoutError:
        capped = True
    vt = time.perf_counter() - t0
    vc = time.process_time() - c0
    return {"system": system, "policy": policy, "torque_norm": norm, "m": spec.m,
            "n": n, "rate": n / t["median_s"], "radius_s": t["median_s"], "repeats": t["repeats"],
            "rate_cpu": n / max(t["cpu_median_s"], 1e-12),
            "volume": volume, "volume_s": vt, "volume_cpu_s": vc, "volume_capped": capped,
            "volume_error": None if capped else fresh._volume[1],
            "loadavg_before": load0}


def corners(*, systems=SYSTEMS, n: int = N_DIRECTIONS, volume_cap_s: float = VOLUME_CAP_S,
            policies=POLICIES, norms=NORMS, log=print) -> dict:
    """Every row of the table (module doc), or those of the given systems, policies and
    norms, and the ratios against l2 (None where the l2 row is not among them)."""
    rows = []
    for system, policy, norm in product(systems, policies, norms):
        row = measure(system, policy, norm, n=n, volume_cap_s=volume_cap_s)
        rows.append(row)
        vol = (f"> {volume_cap_s:.0f} s" if row["volume_capped"]
               else f"{row['volume_s']:.2f} s (CPU {row['volume_cpu_s']:.2f} s)")
        log(f"  corners {system:12s} {policy:14s} {norm:12s} {row['rate']:10.0f} dirs/s "
            f"(CPU {row['rate_cpu']:10.0f})  volume {vol}")
    base_rate = {r["policy"]: r["rate_cpu"] for r in rows
                 if r["system"] == "case-I" and r["torque_norm"] == "l2"}
    base_vol = {(r["system"], r["policy"]): r["volume_cpu_s"] for r in rows
                if r["torque_norm"] == "l2"}
    for r in rows:
        r["rate_ratio_vs_case_I_l2"] = (r["rate_cpu"] / base_rate[r["policy"]]
                                        if r["policy"] in base_rate else None)
        b = base_vol.get((r["system"], r["policy"]))
        r["volume_ratio_vs_l2"] = None if b is None else r["volume_cpu_s"] / max(b, 1e-9)
    return {"n": n, "volume_cap_s": volume_cap_s, "rows": rows}


def rate_str(x: float) -> str:
    for unit, div in (("M", 1e6), ("k", 1e3)):
        if x >= div:
            return f"{x / div:.3g} {unit}/s"
    return f"{x:.3g} /s"


def table_md(res: dict) -> str:
    """The table as Markdown: rate (ratio vs case-I l2), volume time (ratio vs its l2)."""
    L = [f"Rate: `Case.radius` on {res['n']} random unit directions in one call (median of "
         f"3 after a warm-up): directions per wall second and per CPU second of the process "
         f"(the latter less affected by other load), ratio (CPU) to the same policy under l2 "
         f"on case I. Volume: one `Case(spec).volume()` on a fresh case (section included), "
         f"wall and CPU seconds, ratio (CPU) to the same system and policy under l2; capped "
         f"at {res['volume_cap_s']:.0f} s wall.\n",
         "| system | policy | norm | rate wall | rate CPU (x case-I l2) | volume wall s | "
         "volume CPU s (x l2) | load |",
         "|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        rr = r["rate_ratio_vs_case_I_l2"]
        cap = f"> {res['volume_cap_s']:.0f}"
        vol = cap if r["volume_capped"] else f"{r['volume_s']:.2f}"
        vcpu = cap if r["volume_capped"] else f"{r['volume_cpu_s']:.2f}"
        vr = r["volume_ratio_vs_l2"]
        L.append(f"| {r['system']} | {r['policy']} | {r['torque_norm']} | {rate_str(r['rate'])} | "
                 f"{rate_str(r['rate_cpu'])}{'' if rr is None else f' ({rr:.2g})'} | {vol} | {vcpu}"
                 f"{'' if vr is None or r['torque_norm'] == 'l2' or r['volume_capped'] else f' ({vr:.2g})'} | "
                 f"{(r.get('loadavg_before') or ['?'])[0]} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=N_DIRECTIONS)
    ap.add_argument("--volume-cap", type=float, default=VOLUME_CAP_S)
    ap.add_argument("--systems", default=",".join(SYSTEMS))
    ap.add_argument("--policies", default=",".join(POLICIES))
    ap.add_argument("--norms", default=",".join(NORMS))
    ap.add_argument("--out", help="write the rows as JSON here")
    args = ap.parse_args(argv)
    res = corners(systems=tuple(args.systems.split(",")), n=args.n, volume_cap_s=args.volume_cap,
                  policies=tuple(args.policies.split(",")), norms=tuple(args.norms.split(",")))
    print(table_md(res))
    if args.out:
        Path(args.out).write_text(json.dumps(res, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
