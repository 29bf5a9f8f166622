"""Radii with bias terms against the same policy without them (gravity and motion,
docs/method.md section 10).

For each linear-map policy of case I (l2, mu = (0.5, 0.5), torque limits (40, 25) N m so that
the object of 1 kg is held): ``Case.radius(U)`` at N random unit directions (seeded) with
gravity (0, -9.81) m/s^2 (first exit, first_exit.py) and without (today's 1 / norm). After one
warm-up call of each, the two calls alternate for ``rounds`` rounds, so that both see the same
load on the machine; ratio = median over the rounds of (biased / unbiased wall time), and the
same of the process CPU times (cpu_ratio). plain_s and biased_s are the median wall times.
Target: the ratio within 2.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import replace

from bench.common import case_spec, loadavg, random_unit
from pipeline.mechanics.case import Case

POLICIES = ("class_B", "class_C", "optimal_force", "optimal_wrench", "min_squeeze")
GRAVITY = (0.0, -9.81)
TORQUE_LIMIT = (40.0, 25.0)
TARGET_RATIO = 2.0


def _timed(fn) -> tuple[float, float]:
    """(wall, CPU) seconds of one call of fn."""
    c0, t0 = time.process_time(), time.perf_counter()
    fn()
    return time.perf_counter() - t0, time.process_time() - c0


def bias_ratio(*, n: int = 100_000, policies=POLICIES, rounds: int = 7, log=print) -> list[dict]:
    """Rows {policy, n, rounds, plain_s, biased_s, ratio, cpu_ratio, hold_torque, loadavg}."""
    U = random_unit(n)
    out = []
    for policy in policies:
        spec = case_spec("case-I", policy=policy, torque_norm="l2")
        spec = replace(spec, robots=tuple(replace(r, torque_limit=TORQUE_LIMIT)
                                          for r in spec.robots))
        plain, biased = Case(spec), Case(replace(spec, gravity=GRAVITY))
        plain.radius(U), biased.radius(U)                       # warm-up
        pairs = [(_timed(lambda: plain.radius(U)), _timed(lambda: biased.radius(U)))
                 for _ in range(rounds)]
        row = {"policy": policy, "n": n, "rounds": rounds,
               "plain_s": statistics.median(p[0] for p, _ in pairs),
               "biased_s": statistics.median(b[0] for _, b in pairs),
               "ratio": statistics.median(b[0] / p[0] for p, b in pairs),
               "cpu_ratio": statistics.median(b[1] / p[1] for p, b in pairs if p[1] > 0),
               "hold_torque": biased.hold_torque, "loadavg": loadavg()}
        log(f"  {policy}: plain {row['plain_s'] * 1e3:.1f} ms, with gravity "
            f"{row['biased_s'] * 1e3:.1f} ms, ratio {row['ratio']:.2f} "
            f"(CPU {row['cpu_ratio']:.2f})")
        out.append(row)
    return out
