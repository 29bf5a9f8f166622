"""A time budget for the computation of one case, checked cooperatively.

The sweep runs each case inside :func:`case_deadline`; the long loops of the mechanics
(quadrature refinement, switch multisection, root finding, every evaluation of r through
``Case``) call :func:`check_deadline`, which raises
:class:`~pipeline.errors.CaseTimeoutError` once the budget is spent. The deadline is
thread-local, so it holds for every joblib backend alike: loky and dask run a task in one
thread of a worker process, the threading backend in one thread of the sweep process
(a signal-based timer would only work in a process's main thread). The granularity is one
step of those loops (one batched evaluation of r, at most ``case.CHUNK`` directions for the
exact solvers).
"""
from __future__ import annotations

import contextlib
import threading
import time
from collections.abc import Iterator

from pipeline.errors import CaseTimeoutError

_local = threading.local()


@contextlib.contextmanager
def case_deadline(seconds: float | None) -> Iterator[None]:
    """Run the body with a budget of ``seconds`` (wall clock; None: no budget). Nested
    budgets keep the earlier deadline."""
    previous = getattr(_local, "deadline", None)
    if seconds is not None:
        mine = (time.monotonic() + float(seconds), float(seconds))
        _local.deadline = mine if previous is None or mine[0] < previous[0] else previous
    try:
        yield
    finally:
        _local.deadline = previous


def check_deadline() -> None:
    """Raise CaseTimeoutError if the current thread's case budget is spent."""
    current = getattr(_local, "deadline", None)
    if current is not None and time.monotonic() > current[0]:
        raise CaseTimeoutError(f"the case exceeded its time budget of {current[1]:g} s "
                               f"(parallel.case_timeout_s)")
