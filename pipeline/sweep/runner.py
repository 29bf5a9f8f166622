"""Run a sweep: evaluate every case in batches on joblib workers and write the dataset.

- Cases are assigned to batches in sweep order (``parallel.batch_size`` per batch), so the
  assignment depends on the config only, never on workers or backend.
- Workers (:func:`run_batch`) plan a batch's cases, evaluate them and build its cases,
  regions and boundary tables; the parent writes each batch as it arrives (one part per
  table) and holds no more than the results in flight
  (``Parallel(return_as="generator_unordered")``).
- Planar and spatial cases (``spec.space``) share the tables; a spatial case is evaluated
  at 6-D directions (:func:`batch_directions`) and has no regions rows.
- A case's status: ``ok``; ``cannot_hold`` when its hold torque (the policy's torque norm at
  u = 0, with gravity or motion) exceeds 1: every radius, the area and the volumes are 0;
  ``infeasible`` when it computes but its area is 0 and its volumes 0 or not sampled; for a
  :class:`~pipeline.errors.MechanicsError`, the class's ``status`` (``singular`` for a
  singular arm, a tip Jacobian of rank < 2 planar or < 3 spatial; ``unbounded`` when a
  radius, area or volume is infinite; ``error`` for a solver failure or a case over its
  time budget); ``error`` for any other exception (message
  = exception text). Cases other than ok, cannot_hold and infeasible get a cases row with null
  numbers and no boundary or regions rows, so an ok row has finite numbers only.
- Time budget: every case runs under :func:`~pipeline.mechanics.deadline.case_deadline` with
  ``parallel.case_timeout_s``; the mechanics check it in their long loops and raise
  :class:`~pipeline.errors.CaseTimeoutError`, so a case over its budget stops computing
  (on every backend) and becomes an ``error`` row while the sweep goes on.
- Signals: SIGTERM is handled like SIGINT (KeyboardInterrupt: joblib stops the workers, the
  command line says "interrupted" and exits 130, a rerun resumes). A loky worker also exits
  by itself within a second once the sweep process is gone (SIGKILL leaves no handler),
  which closes the loky resource tracker too.
- Resume: batches recorded in the manifest whose parts verify (size, sha256) are skipped,
  damaged ones are computed again (with a warning); one sweep at a time writes a directory
  (a lock); see :mod:`pipeline.storage.parquet`.
"""
from __future__ import annotations

import contextlib
import json
import logging
import math
import os
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import joblib
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.config.plan import (
    BACKENDS,
    PlannedCase,
    Samples,
    SweepConfig,
    config_hash,
    path_urdfs,
)
from pipeline.errors import ConfigError, MechanicsError, SolverError, UnboundedError
from pipeline.mechanics.deadline import case_deadline
from pipeline.mechanics.directions import sample_directions, spatial_sample_directions
from pipeline.mechanics.spatial.spec import SpatialCaseSpec
from pipeline.mechanics.spec import CaseSpec
from pipeline.storage.parquet import (
    DatasetWriter,
    Manifest,
    boundaries_table,
    boundary_columns,
    code_version,
    part_metadata,
    region_rows,
)
from pipeline.storage.schema import (
    REGIONS_SCHEMA,
    SUMMARY_KEYS,
    VOLUME_KEYS,
    cases_schema,
)

if TYPE_CHECKING:
    from pipeline.mechanics.case import Boundary, Piece


class SweepCase(Protocol):
    """What the runner reads from one evaluated case (the mechanics core's ``Case``; tests
    inject doubles through ``case_factory``)."""

    def summary(self, *, volume: bool) -> Mapping[str, float | None]:
        """The scalar results, keys :data:`~pipeline.storage.schema.SUMMARY_KEYS`; the
        volumes only when ``volume``."""

    def pieces(self) -> Sequence[Piece]:
        """The planar boundary's pieces (regions table rows)."""

    def boundary(self, directions: np.ndarray) -> Boundary:
        """The boundary in ``directions``: (N, 3) for a planar case, (N, 6) for a spatial
        one."""


class CaseFactory(Protocol):
    """Builds the case of a spec (must be picklable for process backends)."""

    def __call__(self, spec: CaseSpec | SpatialCaseSpec) -> SweepCase: ...


@dataclass(frozen=True)
class Batch:
    """Consecutive planned cases written together as one part per table: cases
    ``start .. stop - 1`` of ``plan``, planned when asked for (in the worker that evaluates them),
    so no process holds the whole sweep."""

    index: int
    plan: Sequence[PlannedCase]
    start: int
    stop: int

    @property
    def size(self) -> int:
        return self.stop - self.start

    @property
    def cases(self) -> tuple[PlannedCase, ...]:
        return tuple(self.plan[self.start:self.stop])


@dataclass(frozen=True)
class Outcome:
    """What the cases table needs from one evaluated case."""

    status: str
    message: str | None = None
    summary: dict | None = None


@dataclass
class BatchResult:
    """A worker's result for one batch: its three tables (cases rows in batch order)."""

    index: int
    cases: pa.Table
    regions: pa.Table
    boundary: pa.Table


@dataclass
class RunSummary:
    """What a run did: totals over the whole dataset and the batches computed this time."""

    out_dir: Path
    n_cases: int
    n_batches: int
    computed_batches: int
    status_counts: dict[str, int] = field(default_factory=dict)


def make_batches(cases: Sequence[PlannedCase], *, batch_size: int) -> list[Batch]:
    """Split the planned cases, in order, into batches of ``batch_size``."""
    n = len(cases)
    return [Batch(index=i // batch_size, plan=cases, start=i, stop=min(i + batch_size, n))
            for i in range(0, n, batch_size)]


def default_case_factory(spec: CaseSpec | SpatialCaseSpec) -> SweepCase:
    """The mechanics core's case of ``spec`` (imported lazily, in the worker): a planar
    ``Case`` with its system shared with the worker's other cases of the same posture
    (``shared_system``), or a ``SpatialCase`` for a spatial spec."""
    if spec.space == "spatial":
        from pipeline.mechanics.spatial.case import SpatialCase

        return SpatialCase(spec)
    from pipeline.mechanics.case import Case, shared_system

    return Case(spec, system=shared_system(spec))


# ---------------------------------------------------------------------------------- workers

def _summary(case: SweepCase, *, spatial: bool) -> dict:
    """The case's scalar results; the (costly) volumes only when spatial samples are asked
    for, else they and their errors are null."""
    raw = case.summary(volume=spatial)
    summary = {k: raw.get(k) for k in SUMMARY_KEYS}
    if not spatial:
        summary.update(dict.fromkeys(VOLUME_KEYS))
    return {k: None if v is None else float(v) for k, v in summary.items()}


def _status(summary: dict) -> str:
    """``cannot_hold`` when the hold torque exceeds 1, ``infeasible`` when the set is empty
    wherever sampled (area 0, every volume 0 or absent), else ``ok``."""
    if (summary.get("hold_torque") or 0.0) > 1.0:
        return "cannot_hold"
    empty = summary.get("area") == 0 and all(summary.get(k) in (0, None)
                                             for k in ("volume", "volume_linear",
                                                       "volume_angular"))
    return "infeasible" if empty else "ok"


def _check_finite(summary: dict) -> None:
    """Raise UnboundedError naming the infinite results (a set that is unbounded in some
    direction), SolverError for a NaN (a result the method could not give). A hold torque of
    +inf is a result, not a failure: no admissible distribution holds the object
    (status cannot_hold)."""
    bad = {k: v for k, v in summary.items() if v is not None and not math.isfinite(v)
           and not (k == "hold_torque" and v == math.inf)}
    if any(math.isnan(v) for v in bad.values()):
        raise SolverError("the case gave undefined (NaN) results: " + ", ".join(bad))
    if bad:
        raise UnboundedError("the acceleration set is unbounded: "
                             + ", ".join(f"{k} = {v}" for k, v in bad.items())
                             + " (a direction needs no joint torque, or less than the "
                               "solver resolves)")


def evaluate_case(planned: PlannedCase, *, directions: list, spatial: bool,
                  factory: CaseFactory, timeout_s: float | None = None
                  ) -> tuple[Outcome, list[dict], list[dict]]:
    """Evaluate one case within ``timeout_s`` seconds: ``(outcome, regions rows
    (:func:`~pipeline.storage.parquet.region_rows`), [boundary columns]
    (:func:`~pipeline.storage.parquet.boundary_columns`))``, which :func:`run_batch` makes
    into the batch's tables; a failed case returns its status and message with no rows."""
    try:
        with case_deadline(timeout_s):
            case = factory(planned.spec)
            summary = _summary(case, spatial=spatial)
            _check_finite(summary)
            regions = region_rows(case_id=planned.case_id, pieces=case.pieces())
            # every sample set in one evaluation: one boundary part per case
            bounds = [boundary_columns(case_id=planned.case_id,
                                       kind=[(kind, len(d)) for kind, d in directions],
                                       boundary=case.boundary(np.vstack([d for _, d in directions])))
                      ] if directions else []
    except MechanicsError as exc:
        return Outcome(status=exc.status, message=str(exc)), [], []
    except Exception as exc:  # noqa: BLE001 -- any mechanics failure is a row, not a crash
        return Outcome(status="error", message=f"{type(exc).__name__}: {exc}"), [], []
    return Outcome(status=_status(summary), summary=summary), regions, bounds


_watching_parent = threading.Event()


def _pid_alive(pid: int) -> bool:
    """Whether a process ``pid`` exists (signal 0; another user's process counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _exit_with_parent(parent_pid: int) -> None:
    """The loky workers' initializer: start (once per process) a daemon thread that ends
    the worker within a second of the sweep process ``parent_pid``'s death (the worker is
    then re-parented, so ``os.getppid()`` changes). A worker whose sweep process died
    before this ran (a SIGKILL in the first second, while the workers start: they were left
    idle, re-parented to init, holding the caller's pipes) exits at once. Nothing if the
    parent is another, living process."""
    if os.getpid() == parent_pid or _watching_parent.is_set():
        return
    if os.getppid() != parent_pid:
        if not _pid_alive(parent_pid):
            os._exit(1)
        return
    _watching_parent.set()

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="pipeline-parent-watch", daemon=True).start()


def batch_directions(samples: Samples) -> dict[str, list[tuple[str, np.ndarray]]]:
    """The ``(kind, directions)`` sets of a case by its ``space``: planar cases (N, 3)
    directions (kinds planar, spatial, ax_alpha, ay_alpha), spatial cases (N, 6) ones
    (kinds planar, linear, angular; ``samples.sections`` is not used)."""
    return {"planar": sample_directions(planar_n=samples.planar, spatial_n=samples.spatial,
                                        sections_n=samples.sections),
            "spatial": spatial_sample_directions(planar_n=samples.planar,
                                                 spatial_n=samples.spatial)}


def run_batch(batch: Batch, *, samples: Samples, axis_kinds: dict[str, str],
              factory: CaseFactory = default_case_factory,
              timeout_s: float | None = None) -> BatchResult:
    """Worker entry point: evaluate every case of ``batch``, each within ``timeout_s``
    seconds, and build the batch's tables (``axis_kinds``: the sweep's axis columns)."""
    directions = batch_directions(samples)
    planned = batch.cases           # planned here, in the worker (and only here)
    outcomes, regions, bounds = [], [], []
    for case in planned:
        outcome, r, b = evaluate_case(case, directions=directions[case.spec.space],
                                      spatial=samples.spatial > 0, factory=factory,
                                      timeout_s=timeout_s)
        outcomes.append(outcome)
        regions += r
        bounds += b
    # each table built once, column by column, from every case's rows
    return BatchResult(index=batch.index,
                       cases=cases_table(batch.index, planned, outcomes,
                                         schema=cases_schema(axis_kinds), axis_kinds=axis_kinds),
                       regions=pa.Table.from_pylist(regions, schema=REGIONS_SCHEMA),
                       boundary=boundaries_table(bounds))


# ---------------------------------------------------------------------------------- cases rows

def _axis_cell(value: object, kind: str) -> object:
    if kind == "double":
        return float(value)
    if kind == "list":
        return [float(x) for x in value]
    return str(value)


def case_row(planned: PlannedCase, outcome: Outcome, *, batch: int,
             axis_kinds: dict[str, str]) -> dict:
    """One cases row: identity, options, status, summary numbers, axis values, case JSON."""
    spec = planned.spec
    row = {
        "case_id": planned.case_id, "case_index": planned.index, "batch": batch,
        "system": planned.system, "policy": spec.policy, "balance": spec.balance,
        "torque_norm": spec.torque_norm, "space": spec.space,
        "class_b_pusher": getattr(spec, "class_b_pusher", None),    # planar options: null
        "class_b_squeeze": getattr(spec, "class_b_squeeze", None),  # for a spatial case
        "mu": [r.mu for r in spec.robots],
        "n_robots": spec.m, "status": outcome.status, "message": outcome.message,
        "case": json.dumps(spec.to_dict()),
    }
    row.update({k: (outcome.summary or {}).get(k) for k in SUMMARY_KEYS})
    for key, kind in axis_kinds.items():
        if key not in row:
            value = planned.axis_values.get(key)
            row[key] = None if value is None else _axis_cell(value, kind)
    return row


def cases_table(batch: int, planned: Sequence[PlannedCase], outcomes: Sequence[Outcome], *,
                schema: pa.Schema, axis_kinds: dict[str, str]) -> pa.Table:
    """The cases part of batch ``batch``: one row per planned case and its outcome."""
    rows = [case_row(p, o, batch=batch, axis_kinds=axis_kinds)
            for p, o in zip(planned, outcomes, strict=True)]
    return pa.Table.from_pylist(rows, schema=schema)


# ---------------------------------------------------------------------------------- backends

@contextlib.contextmanager
def parallel_backend(*, backend: str, workers: int, address: str | None) -> Iterator[int]:
    """Activate a joblib backend; yield the ``n_jobs`` to pass to ``Parallel``.

    ``dask``: connect to ``address`` (a running scheduler) or start a ``LocalCluster`` of
    ``workers`` single-threaded processes, then use joblib's dask backend.
    """
    if backend not in BACKENDS:
        raise ConfigError("parallel.backend", f"unknown backend {backend!r}", choices=BACKENDS,
                          got=backend)
    if backend == "threading":
        with joblib.parallel_config(backend=backend, n_jobs=workers):
            yield workers
        return
    if backend == "loky":       # workers that exit with the sweep process, even on SIGKILL
        with joblib.parallel_config(backend=backend, n_jobs=workers,
                                    initializer=_exit_with_parent, initargs=(os.getpid(),)):
            yield workers
        return
    from dask.distributed import Client, LocalCluster

    with contextlib.ExitStack() as stack:
        if address:
            client = stack.enter_context(Client(address))
        else:
            cluster = stack.enter_context(LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=logging.WARNING))
            client = stack.enter_context(Client(cluster))
        with joblib.parallel_config(backend="dask"):
            yield max(1, sum(client.nthreads().values()))


def _progress(*, total: int, initial: int, desc: str, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, unit="case", desc=desc, file=sys.stderr,
                disable=not enabled, dynamic_ncols=True, smoothing=0.1)


def _status_counts(dataset: DatasetWriter) -> dict[str, int]:
    parts = sorted(dataset.table_dir("cases").glob("part-*.parquet"))
    counts: Counter = Counter()
    for part in parts:
        # ParquetFile: one file, without importing pyarrow.dataset (pq.read_table would)
        counts.update(pq.ParquetFile(part).read(columns=["status"]).column("status").to_pylist())
    return dict(sorted(counts.items()))


# ---------------------------------------------------------------------------------- entry

def manifest_for(cfg: SweepConfig, *, code: dict | None = None) -> Manifest:
    """The manifest that identifies ``cfg``'s dataset (``code``: see ``code_version``)."""
    n_batches = -(-len(cfg.cases) // cfg.parallel.batch_size)
    return Manifest(name=cfg.name, config_hash=config_hash(cfg), n_cases=len(cfg.cases),
                    n_batches=n_batches, batch_size=cfg.parallel.batch_size, code=code or {})


def _warn_if_code_changed(previous: dict | None, code: dict, *, n_done: int) -> None:
    """Resuming with other code mixes results of two versions: say so (each part's metadata
    records the commit that wrote it; ``--fresh`` recomputes everything)."""
    before = (previous or {}).get("code")
    if n_done and before and before != code:
        print(f"warning: resuming a dataset whose {n_done} finished batches were computed by "
              f"{before}, this run uses {code}; use --fresh to recompute them",
              file=sys.stderr)


def check_out_dir(cfg: SweepConfig, out_dir: str | Path, *, fresh: bool) -> None:
    """Raise DatasetError if ``out_dir`` may not receive ``cfg``'s dataset (writes nothing)."""
    DatasetWriter(out_dir).check(manifest_for(cfg), fresh=fresh)


def _write_results(results, *, pending: Sequence[Batch],
                   dataset: DatasetWriter, meta: dict[str, str], bar) -> None:
    """Write each batch's parts as its result arrives (memory: one batch at a time)."""
    by_index = {b.index: b for b in pending}
    for result in results:
        batch = by_index[result.index]
        tables = {"cases": result.cases, "regions": result.regions,
                  "boundary": result.boundary}
        dataset.write_batch(batch.index, tables, meta)
        bar.update(batch.size)


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """In the main thread: SIGTERM raises KeyboardInterrupt, as SIGINT does, for the body
    (the previous handler is restored after). Elsewhere a no-op (signals reach the main
    thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run_sweep(cfg: SweepConfig, *, out_dir: str | Path, workers: int | None = None,
              backend: str | None = None, address: str | None = None, fresh: bool = False,
              progress: bool = True, case_timeout_s: float | None = None,
              case_factory: CaseFactory = default_case_factory) -> RunSummary:
    """Evaluate every case of ``cfg`` not yet in ``out_dir`` and write the dataset.

    ``workers``, ``backend``, ``address`` and ``case_timeout_s`` default to the config's
    ``parallel`` section. ``case_factory(spec)`` builds the case object (default: the
    mechanics core's ``Case``); it must be picklable for process backends. SIGTERM is
    handled as SIGINT (KeyboardInterrupt) while it runs. Raises DatasetError if ``out_dir``
    may not be written (foreign, another config's, locked by another sweep, disk full).
    """
    with sigterm_as_interrupt():
        return _run_sweep(cfg, out_dir=out_dir, workers=workers, backend=backend,
                          address=address, fresh=fresh, progress=progress,
                          case_timeout_s=case_timeout_s, case_factory=case_factory)


def _run_sweep(cfg: SweepConfig, *, out_dir, workers, backend, address, fresh, progress,
               case_timeout_s, case_factory) -> RunSummary:
    workers = workers or cfg.parallel.workers
    backend = backend or cfg.parallel.backend
    address = address if address is not None else cfg.parallel.address
    timeout_s = case_timeout_s or cfg.parallel.case_timeout_s
    code = code_version()
    manifest = manifest_for(cfg, code=code)
    dataset = DatasetWriter(out_dir)
    with dataset.writing(manifest, fresh=fresh, config_text=cfg.text,
                         resolved=cfg.resolved(), urdfs=path_urdfs(cfg)) as prepared:
        if prepared.removed:
            print(f"--fresh: deleted the old dataset in {out_dir}: "
                  + ", ".join(prepared.removed), file=sys.stderr)
        batches = make_batches(cfg.cases, batch_size=cfg.parallel.batch_size)
        done, damaged = dataset.verify()
        for problem in damaged:
            print(f"warning: {out_dir}: {problem}; computing it again", file=sys.stderr)
        _warn_if_code_changed(prepared.previous, code, n_done=len(done))
        pending = [b for b in batches if b.index not in done]
        meta = part_metadata(config_hash=manifest.config_hash, code=code)
        initial = sum(b.size for b in batches if b.index in done)
        with _progress(total=len(cfg.cases), initial=initial, desc=cfg.name,
                       enabled=progress) as bar:
            if pending:
                with parallel_backend(backend=backend, workers=workers,
                                      address=address) as n_jobs:
                    results = joblib.Parallel(n_jobs=n_jobs, return_as="generator_unordered")(
                        joblib.delayed(run_batch)(b, samples=cfg.samples,
                                                  axis_kinds=cfg.axis_kinds,
                                                  factory=case_factory, timeout_s=timeout_s)
                        for b in pending)
                    _write_results(results, pending=pending, dataset=dataset,
                                   meta=meta, bar=bar)
        dataset.finish()
        counts = _status_counts(dataset)
    return RunSummary(out_dir=Path(out_dir), n_cases=len(cfg.cases), n_batches=len(batches),
                      computed_batches=len(pending), status_counts=counts)
