"""The slow corners: every exact policy under every torque norm (issue 15's table).

    python bench/corners.py [--n 20000] [--volume-cap 60] [--systems case-I,three-3link]
                            [--policies optimal_force,min_squeeze] [--norms l2,linf]
                            [--out FILE.json]

For each system x policy (optimal_force, optimal_wrench, min_squeeze) x torque norm (l2,
l2_per_robot, linf):

- rate: ``Case.radius(U)`` on N (2e4) seeded random unit directions in one call, timed
  alternately with case I's ``radius`` under l2 and the same policy on the same directions
  (common.alternated: one untimed call each, then 5 rounds of one call each); directions per
  CPU second from the least CPU time of each (``rate_cpu_min``, ``reference_rate_cpu_min``;
  the medians are recorded too);
- volume: ``Case(spec).volume()`` on a fresh case (so the alpha = 0 section it needs for its
  breaks is included), one call, wall time; capped at ``--volume-cap`` seconds by the case
  budget (pipeline.mechanics.deadline), a capped volume is reported as "> cap".

Ratios (the issue's targets): rate / case I's l2 rate of the same policy, both least CPU of
the alternated calls (target >= 0.1; timed minutes apart, the two were measured in different
phases of the machine's CPU speed, ~1.6x apart, and rows moved by up to 1.45x between runs),
volume CPU time / the same system and policy's l2 volume CPU time (target <= 10, and a few
seconds).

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

from bench.common import alternated, case_spec, loadavg, random_unit, robot  # noqa: E402
from pipeline.errors import CaseTimeoutError  # noqa: E402
from pipeline.mechanics.case import Case  # noqa: E402
from pipeline.mechanics.deadline import case_deadline  # noqa: E402
from pipeline.mechanics.spec import CaseSpec, RobotSpec  # noqa: E402

POLICIES = ("optimal_force", "optimal_wrench", "min_squeeze")
NORMS = ("l2", "l2_per_robot", "linf")
SYSTEMS = ("case-I", "three-3link", "random-2", "random-3", "random-4")
N_DIRECTIONS = 20_000
VOLUME_CAP_S = 60.0
#: issue 15's targets: rate >= TARGET_RATE_RATIO x case I's l2 rate of the same policy;
#: volume CPU time <= TARGET_VOLUME_RATIO x its l2 time and "never above a few seconds"
TARGET_RATE_RATIO, TARGET_VOLUME_RATIO, TARGET_VOLUME_S = 0.1, 10.0, 5.0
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
            rounds: int = 5, reference: Case | None = None) -> dict:
    """Rate of Case.radius on n random directions and the time of one fresh volume; with
    ``reference`` (case I under l2, the same policy) its radius on the same directions timed
    alternately with this one (common.alternated), the rate ratio from their least CPU."""
    spec = spec_of(system, policy=policy, torque_norm=norm)
    U = random_unit(n)
    load0 = loadavg()
    case = Case(spec)
    case.radius(U[:200])
    fns = {"row": lambda: case.radius(U)}
    if reference is not None:
        fns["reference"] = lambda: reference.radius(U)
    t = alternated(fns, rounds=rounds)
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
    row = t["row"]
    out = {"system": system, "policy": policy, "torque_norm": norm, "m": spec.m,
           "n": n, "rate": n / row["wall_median_s"], "radius_s": row["wall_median_s"],
           "repeats": row["rounds"], "rate_cpu": n / max(row["cpu_median_s"], 1e-12),
           "rate_cpu_min": n / max(row["cpu_min_s"], 1e-12),
           "volume": volume, "volume_s": vt, "volume_cpu_s": vc, "volume_capped": capped,
           "volume_error": None if capped else fresh._volume[1],
           "loadavg_before": load0}
    if reference is not None:
        out["reference_rate_cpu_min"] = n / max(t["reference"]["cpu_min_s"], 1e-12)
        out["rate_ratio_vs_case_I_l2"] = out["rate_cpu_min"] / out["reference_rate_cpu_min"]
    return out


def corners(*, systems=SYSTEMS, policies=POLICIES, norms=NORMS, n: int = N_DIRECTIONS,
            volume_cap_s: float = VOLUME_CAP_S, rounds: int = 5, log=print) -> dict:
    """Every row of the table (module doc) and the ratios against l2: each row's rate
    against case I's l2 rate of its policy timed alternately with it (every policy), its
    volume against the l2 row of its system and policy (None without that row)."""
    rows = []
    references = {p: Case(spec_of("case-I", policy=p, torque_norm="l2")) for p in policies}
    for system, policy, norm in product(systems, policies, norms):
        row = measure(system, policy, norm, n=n, volume_cap_s=volume_cap_s, rounds=rounds,
                      reference=references[policy])
        rows.append(row)
        vol = (f"> {volume_cap_s:.0f} s" if row["volume_capped"]
               else f"{row['volume_s']:.2f} s (CPU {row['volume_cpu_s']:.2f} s)")
        log(f"  corners {system:12s} {policy:14s} {norm:12s} {row['rate_cpu_min']:10.0f} dirs/s "
            f"(least CPU; case I l2 {row['reference_rate_cpu_min']:10.0f}, ratio "
            f"{row['rate_ratio_vs_case_I_l2']:.3g})  volume {vol}")
    base_vol = {(r["system"], r["policy"]): r["volume_cpu_s"] for r in rows
                if r["torque_norm"] == "l2"}
    for r in rows:
        b = base_vol.get((r["system"], r["policy"]))
        r["volume_ratio_vs_l2"] = None if b is None else r["volume_cpu_s"] / max(b, 1e-9)
    return {"n": n, "volume_cap_s": volume_cap_s, "rounds": rounds, "rows": rows}


def rate_str(x: float) -> str:
    for unit, div in (("M", 1e6), ("k", 1e3)):
        if x >= div:
            return f"{x / div:.3g} {unit}/s"
    return f"{x:.3g} /s"


def table_md(res: dict) -> str:
    """The table as Markdown: rate (ratio vs case-I l2), volume time (ratio vs its l2)."""
    L = [f"Rate: `Case.radius` on {res['n']} random unit directions in one call, timed "
         f"alternately with case I's `radius` under l2 and the same policy "
         f"({res.get('rounds', 5)} rounds after one untimed call each): directions per CPU "
         f"second of the process from the least CPU time of each, and their ratio; the "
         f"median wall rate beside it. Volume: one `Case(spec).volume()` on a fresh case "
         f"(section included), wall and CPU seconds, ratio (CPU) to the same system and "
         f"policy under l2; capped at {res['volume_cap_s']:.0f} s wall.\n",
         "| system | policy | norm | rate wall (median) | rate CPU (least) | case I l2 (least) | "
         "ratio | volume wall s | volume CPU s (x l2) | load |",
         "|---|---|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        rr = r.get("rate_ratio_vs_case_I_l2")
        ref = r.get("reference_rate_cpu_min")
        cap = f"> {res['volume_cap_s']:.0f}"
        vol = cap if r["volume_capped"] else f"{r['volume_s']:.2f}"
        vcpu = cap if r["volume_capped"] else f"{r['volume_cpu_s']:.2f}"
        vr = r["volume_ratio_vs_l2"]
        L.append(f"| {r['system']} | {r['policy']} | {r['torque_norm']} | {rate_str(r['rate'])} | "
                 f"{rate_str(r.get('rate_cpu_min', r['rate_cpu']))} | "
                 f"{'' if ref is None else rate_str(ref)} | {'' if rr is None else f'{rr:.3g}'} | "
                 f"{vol} | {vcpu}"
                 f"{'' if vr is None or r['torque_norm'] == 'l2' or r['volume_capped'] else f' ({vr:.2g})'} | "
                 f"{(r.get('loadavg_before') or ['?'])[0]} |")
    return "\n".join(L) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=N_DIRECTIONS)
    ap.add_argument("--volume-cap", type=float, default=VOLUME_CAP_S)
    ap.add_argument("--systems", default=",".join(SYSTEMS))
    ap.add_argument("--policies", default=",".join(POLICIES))
    ap.add_argument("--norms", default=",".join(NORMS),
                    help="the ratios need l2 among them")
    ap.add_argument("--rounds", type=int, default=5, help="alternated rounds per row")
    ap.add_argument("--out", help="write the rows as JSON here")
    args = ap.parse_args(argv)
    res = corners(systems=tuple(args.systems.split(",")), policies=tuple(args.policies.split(",")),
                  norms=tuple(args.norms.split(",")), n=args.n, volume_cap_s=args.volume_cap, rounds=args.rounds)
    print(table_md(res))
    if args.out:
        Path(args.out).write_text(json.dumps(res, indent=2, default=str) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
