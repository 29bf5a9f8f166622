"""Test set-up: ``tests/`` on ``sys.path`` (so test files import the shared builders of
``tests/systems.py`` as ``systems``), the hypothesis profile for CI, and the xdist group of
the tests of the l2_per_robot active-set kernel."""
from __future__ import annotations

import os
import sys

import pytest
from hypothesis import settings

sys.path.insert(0, os.path.dirname(__file__))

# CI runs the property tests on a fixed sequence of examples (set by CI=true), so that a
# landing never depends on the draw; locally every run explores new random systems.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


def pytest_collection_modifyitems(config, items):
    """The tests of the l2_per_robot solvers (every test whose id names ``per_robot``: the
    parameter ``l2_per_robot``, test_per_robot_*.py) run on one xdist worker (``--dist
    loadgroup``, pyproject's addopts), first, as the largest group. Their compiled kernel,
    per_robot_kernels.attempt_rounds, takes minutes to compile on an empty numba cache (a
    clean clone, CI): with the tests spread over both workers, both compiled it at once,
    each from scratch; now one compiles it while the other runs the rest of the suite, and
    any later process loads it from the cache. Without xdist the mark does nothing."""
    group = pytest.mark.xdist_group("per_robot")
    for item in items:
        if "per_robot" in item.nodeid:
            item.add_marker(group)
