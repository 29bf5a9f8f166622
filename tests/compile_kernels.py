"""Compile the project's numba kernels into numba's on-disk cache before the suite runs.

    python tests/compile_kernels.py per_robot|other

Each group runs small systems through the compiled paths (every policy and torque norm of
two- to four-robot planar cases, with and without gravity; spatial cases with circular and
pyramid cones); it checks nothing. ``tests/conftest.py`` starts both groups at once, in two
processes, before the xdist workers start, so that each kernel is compiled once on the
machine instead of once per worker (a cold compile is minutes of CPU), and the workers load
it from the cache. Results do not depend on it: a kernel missing from the cache is compiled
where it is first called, as without this step.
"""
from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))

import spatial_systems as SS  # noqa: E402
import systems as S  # noqa: E402

from pipeline.mechanics.case import Case  # noqa: E402
from pipeline.mechanics.spatial.case import SpatialCase  # noqa: E402
from pipeline.mechanics.spatial.spec import SPATIAL_POLICIES as POLICIES  # noqa: E402
from pipeline.mechanics.spec import PAPER_POLICIES, TORQUE_NORMS  # noqa: E402


def per_robot() -> None:
    """Three and four robots under l2_per_robot: the active-set kernels (the longest compile)."""
    rng = np.random.default_rng(0)
    D = S.unit_dirs(rng, 64)
    for policy in POLICIES:
        spec = S.three_arm_spec(policy=policy, torque_norm="l2_per_robot")
        Case(spec).summary()
        Case(S.with_options(spec, gravity=(0.0, -9.81))).radius(D)
        Case(S.random_spec(rng, m=4, policy=policy, torque_norm="l2_per_robot")).radius(D)


def other() -> None:
    """Every other planar path (two and three robots, each policy and norm, with and without
    gravity), then spatial cases with circular and pyramid cones."""
    rng = np.random.default_rng(0)
    D = S.unit_dirs(rng, 64)
    for make in (S.case_I_spec, S.three_arm_spec):
        for policy in POLICIES:
            for norm in TORQUE_NORMS:
                if make is S.three_arm_spec and norm == "l2_per_robot":
                    continue
                spec = make(policy=policy, torque_norm=norm)
                Case(spec).radius(D)
                Case(S.with_options(spec, gravity=(0.0, -9.81))).radius(D)
    for policy in PAPER_POLICIES:
        Case(S.case_I_spec(policy=policy)).summary()
    D6 = rng.normal(size=(64, 6))
    D6 /= np.linalg.norm(D6, axis=1, keepdims=True)
    for policy in POLICIES:
        for norm in TORQUE_NORMS:
            for gravity in ((0.0, 0.0, 0.0), (0.0, 0.0, -9.81)):
                SpatialCase(SS.three_arms_box(policy=policy, torque_norm=norm,
                                              gravity=gravity)).radius(D6)
    pyramid = SS.case([SS.arm3((-0.1, 0.0, 0.0), (1.0, 0.0, 0.0), cone="pyramid", pyramid_k=4),
                       SS.arm4((0.1, 0.0, 0.0), (-1.0, 0.0, 0.0))], policy="optimal_force")
    SpatialCase(pyramid).summary()


GROUPS = {"per_robot": per_robot, "other": other}

if __name__ == "__main__":
    GROUPS[sys.argv[1]]()
