"""Radii with bias terms against the same policy without them (gravity and motion,
docs/method.md section 10).

For each linear-map policy of case I (l2, mu = (0.5, 0.5), torque limits (40, 25) N m so that
the object of 1 kg is held): ``Case.radius(U)`` at N random unit directions (seeded) with
gravity (0, -9.81) m/s^2 (first exit, first_exit.py) and without (today's 1 / norm), median of
5 timed calls after one warm-up call; ratio = biased / unbiased median wall time. Target: the
ratio within 2.
"""
from __future__ import annotations

from dataclasses import replace

from bench.common import case_spec, loadavg, random_unit, timeit
from pipeline.mechanics.case import Case

POLICIES = ("class_B", "class_C", "optimal_force", "optimal_wrench", "min_squeeze")
GRAVITY = (0.0, -9.81)
TORQUE_LIMIT = (40.0, 25.0)
TARGET_RATIO = 2.0


def bias_ratio(*, n: int = 100_000, policies=POLICIES, log=print) -> list[dict]:
    """Rows {policy, n, plain_s, biased_s, ratio, hold_torque, loadavg}."""
    U = random_unit(n)
    out = []
    for policy in policies:
        spec = case_spec("case-I", policy=policy, torque_norm="l2")
        spec = replace(spec, robots=tuple(replace(r, torque_limit=TORQUE_LIMIT)
                                          for r in spec.robots))
        plain, biased = Case(spec), Case(replace(spec, gravity=GRAVITY))
        tp = timeit(lambda c=plain: c.radius(U))
        tb = timeit(lambda c=biased: c.radius(U))
        row = {"policy": policy, "n": n, "plain_s": tp["median_s"], "biased_s": tb["median_s"],
               "ratio": tb["median_s"] / tp["median_s"], "hold_torque": biased.hold_torque,
               "loadavg": loadavg()}
        log(f"  {policy}: plain {row['plain_s'] * 1e3:.1f} ms, with gravity "
            f"{row['biased_s'] * 1e3:.1f} ms, ratio {row['ratio']:.2f}")
        out.append(row)
    return out
