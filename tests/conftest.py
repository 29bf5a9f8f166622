"""Test set-up: ``tests/`` on ``sys.path`` (so test files import the shared builders of
``tests/systems.py`` as ``systems``) and the hypothesis profile for CI."""
from __future__ import annotations

import os
import sys

from hypothesis import settings

sys.path.insert(0, os.path.dirname(__file__))

# CI runs the property tests on a fixed sequence of examples (set by CI=true), so that a
# landing never depends on the draw; locally every run explores new random systems.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


# The order the suite runs in, for ``pytest -n 2 --dist worksteal`` (pyproject addopts):
# worksteal gives the first worker the first half of the collection and the second worker
# the second half, and an idle worker takes the tail of the other's queue. A cold numba
# cache compiles every kernel where it is first called (minutes of CPU for the per-robot
# active-set kernel), so the files that first call the large kernels head the two halves,
# one group per half: the per-robot (planar, m >= 3) files first in one half, the spatial
# files first in the other; each worker compiles its group's kernels while the other works
# on the other group, and later calls load them from numba's cache. The files of many
# short tests come last in each half, where the other worker takes them from. No test
# depends on the order (xdist spreads them over the workers anyway).
_FIRST_HALF = ("test_per_robot_active.py", "test_exact.py", "test_bias_exact.py",
               "test_first_exit_paths.py", "test_limits.py", "test_sets.py", "test_policies.py",
               "test_bias.py", "test_per_robot_pair.py", "test_piecewise_volume.py")
_SECOND_HALF = ("test_spatial_case.py", "test_report_spatial.py", "test_spatial_config.py",
                "test_spatial_storage.py", "test_spatial_arms.py", "test_report_browser.py",
                "test_report.py", "test_dataset_urdfs.py", "test_signals.py",
                "test_pipeline_end_to_end.py", "test_integrity.py", "test_sweep.py", "test_cli.py")


def pytest_collection_modifyitems(session, config, items):
    def rank(item, names):
        name = item.path.name
        return names.index(name) if name in names else None

    first = sorted((it for it in items if rank(it, _FIRST_HALF) is not None),
                   key=lambda it: rank(it, _FIRST_HALF))
    second = sorted((it for it in items if rank(it, _SECOND_HALF) is not None),
                    key=lambda it: rank(it, _SECOND_HALF))
    rest = [it for it in items if rank(it, _FIRST_HALF) is None and rank(it, _SECOND_HALF) is None]
    # fill the first half up to half the collection with the rest, the remainder after the second
    k = max(0, min(len(rest), len(items) // 2 - len(first)))
    items[:] = first + rest[:k] + second + rest[k:]
