"""Bias-term benchmark of the exact solvers (exact/): first-exit radii with gravity against the
same policy without it.

    python bench/bias_exact.py [--n 100000] [--n-conic 20000] [--out results.json]

System: case I (bench/common.py) with every torque limit TORQUE_LIMIT (the paper's unit limits
cannot hold the 1 kg object against gravity), gravity (0, -9.81) m/s^2 and object spin 0.5
rad/s. For ``optimal_force`` and ``optimal_wrench`` under ``linf`` and ``l2_per_robot``:
the solver is built once (``exact.make_solver(System(spec))``, build time reported) and
``first_exit(U)`` timed on N random unit directions, in blocks of BLOCK (what Case does),
median of 3 calls after one warm-up call (common.timeit); the same without bias. For
``l2_per_robot`` two baselines: the two-robot closed form (what an unbiased case I uses) and
the batched cone program (per_robot_conic.py, what the biased case uses for every m), on
``--n-conic`` directions. Ratio = biased time / unbiased time (the issue's target: <= 2).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from bench.common import case_spec, loadavg, random_unit, timeit  # noqa: E402
from pipeline.mechanics import exact  # noqa: E402
from pipeline.mechanics.exact.per_robot_conic import ConicPerRobotSolver  # noqa: E402
from pipeline.mechanics.system import System  # noqa: E402

TORQUE_LIMIT = 20.0
GRAVITY = (0.0, -9.81)
VELOCITY = (0.0, 0.0, 0.5)
BLOCK = 8192


def spec_of(policy: str, norm: str, *, bias: bool):
    spec = case_spec("case-I", policy=policy, torque_norm=norm)
    spec = replace(spec, robots=tuple(replace(r, torque_limit=(TORQUE_LIMIT,) * len(r.torque_limit))
                                      for r in spec.robots))
    return replace(spec, gravity=GRAVITY, object_velocity=VELOCITY) if bias else spec


def radii(solver, U: np.ndarray) -> np.ndarray:
    return np.concatenate([solver.first_exit(U[k:k + BLOCK])[0] for k in range(0, len(U), BLOCK)])


def measure(label: str, make, U: np.ndarray) -> dict:
    t0 = time.perf_counter()
    solver = make()
    build = time.perf_counter() - t0
    t = timeit(lambda: radii(solver, U), repeats=3)
    r = radii(solver, U)
    return {"solver": label, "class": type(solver).__name__, "build_s": build, "n": len(U),
            "time_s": t["median_s"], "cpu_s": t["cpu_median_s"], "hold_torque": solver.hold_torque,
            "radius_median": float(np.median(r)), "load": loadavg()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--n-conic", type=int, default=20_000)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    rows = []
    for policy, balance in (("optimal_force", "force"), ("optimal_wrench", "wrench")):
        for norm in ("linf", "l2_per_robot"):
            n = args.n if norm == "linf" else args.n_conic
            U = random_unit(n)
            biased = measure("bias", lambda: exact.make_solver(System(spec_of(policy, norm, bias=True))), U)
            plain = [measure("no bias", lambda: exact.make_solver(System(spec_of(policy, norm, bias=False))), U)]
            if norm == "l2_per_robot":
                plain.append(measure("no bias, cone program", lambda: ConicPerRobotSolver(
                    System(spec_of(policy, norm, bias=False)), balance), U))
            for p in plain:
                rows.append({"policy": policy, "torque_norm": norm, "n": n, "bias": biased, "plain": p,
                             "ratio": biased["time_s"] / p["time_s"]})
    print(f"case I, torque limits {TORQUE_LIMIT}, gravity {GRAVITY}, spin {VELOCITY[2]} rad/s")
    print(f"{'policy':15} {'norm':13} {'N':>7} {'bias s':>8} {'baseline':24} {'base s':>8} {'ratio':>6} "
          f"{'hold':>6}")
    for row in rows:
        b, p = row["bias"], row["plain"]
        print(f"{row['policy']:15} {row['torque_norm']:13} {row['n']:7d} {b['time_s']:8.3f} "
              f"{p['solver'] + ' (' + p['class'] + ')':24.24} {p['time_s']:8.3f} {row['ratio']:6.2f} "
              f"{b['hold_torque']:6.3f}")
    if args.out:
        args.out.write_text(json.dumps(rows, indent=1, default=float))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
