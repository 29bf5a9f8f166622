"""Test set-up: ``tests/`` on ``sys.path`` (so test files import the shared builders of
``tests/systems.py`` as ``systems``), the hypothesis profile for CI, and, for a run on
several xdist workers, the numba kernels compiled once before the workers start
(``tests/compile_kernels.py``)."""
from __future__ import annotations

import os
import subprocess
import sys
import warnings

from hypothesis import settings

HERE = os.path.dirname(__file__)
sys.path.insert(0, HERE)

# CI runs the property tests on a fixed sequence of examples (set by CI=true), so that a
# landing never depends on the draw; locally every run explores new random systems.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")


def pytest_configure(config) -> None:
    """On the xdist controller of a run with two or more workers: fill numba's cache with
    both groups of ``compile_kernels.py`` at once, one process each, and wait. Without it
    every worker compiles the same kernels itself (minutes of CPU each); a failure here only
    warns, since the tests then compile what they call and report any error themselves."""
    workers = getattr(config.option, "numprocesses", None)
    if os.environ.get("PYTEST_XDIST_WORKER") or not isinstance(workers, int) or workers < 2:
        return
    script = os.path.join(HERE, "compile_kernels.py")
    runs = [subprocess.Popen([sys.executable, script, group], stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
            for group in ("per_robot", "other")]
    for run in runs:
        _, err = run.communicate()
        if run.returncode:
            warnings.warn(f"compile_kernels.py {run.args[-1]} failed: {err[-2000:]}", stacklevel=1)
