"""Command line: ``pipeline {sweep,validate,report} ...`` (also ``python -m pipeline``).

Exit codes: 0 success; 2 bad input (config, paths, options, an unreachable dask scheduler --
the message names the file, key or address and what was expected, and nothing is written);
1 unexpected failure; 130 interrupted.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from collections.abc import Sequence
from pathlib import Path

from pipeline import __version__
from pipeline.config.plan import BACKENDS, MAX_WORKERS
from pipeline.errors import DatasetError, InputError

PROG = "pipeline"
DESCRIPTION = ("Acceleration sets of an object carried by cooperating robot arms through "
               "frictional contacts: validate a sweep config, run the sweep into a Parquet "
               "dataset, build the dataset's report.")
EPILOG = ("Exit codes: 0 success; 2 bad input (the message names the file, key or address; "
          "nothing is written); 1 unexpected failure; 130 interrupted (rerun to resume). "
          "Run 'pipeline COMMAND --help' for a command's options.")
#: seconds a dask scheduler has to answer before ``sweep`` gives up (exit 2)
DASK_CONNECT_TIMEOUT = 3


def _workers(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer from 1 to {MAX_WORKERS}, got "
                                         f"{text!r}") from None
    if not 1 <= value <= MAX_WORKERS:
        raise argparse.ArgumentTypeError(f"expected an integer from 1 to {MAX_WORKERS}, got "
                                         f"{value}")
    return value


def _out_path(text: str | None) -> Path | None:
    """The ``--out`` directory, None when not given; an empty path is refused (it would
    silently mean the default)."""
    if text is None:
        return None
    if not text.strip():
        raise InputError(f"--out: empty path {text!r}; expected a directory (leave --out out "
                         f"for the default)")
    return Path(text)


def cmd_validate(args: argparse.Namespace) -> int:
    """Validate a config and print how many cases it expands to."""
    from pipeline.config.load import load_sweep

    cfg = load_sweep(args.config)
    per_system: dict[str, int] = {}
    for case in cfg.cases:
        per_system[case.system] = per_system.get(case.system, 0) + 1
    n_batches = -(-len(cfg.cases) // cfg.parallel.batch_size)
    systems = ", ".join(f"{k}: {v}" for k, v in per_system.items())
    print(f"{cfg.source}: ok, {len(cfg.cases)} cases in {n_batches} batches ({systems})")
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    """Validate the whole config and the output directory, then run the sweep."""
    from pipeline.config.load import load_sweep

    cfg = load_sweep(args.config)
    from pipeline.sweep.runner import check_out_dir, run_sweep  # after validation: fast errors

    out = _out_path(args.out) or Path("data") / cfg.name
    check_out_dir(cfg, out, fresh=args.fresh)
    backend = args.backend or cfg.parallel.backend
    address = args.address if args.address is not None else cfg.parallel.address
    if backend == "dask" and address:
        check_scheduler(address, source="--address" if args.address is not None
                        else f"{cfg.source}: parallel.address")
    result = run_sweep(cfg, out_dir=out, workers=args.workers, backend=backend,
                       address=address, fresh=args.fresh, progress=not args.quiet)
    counts = ", ".join(f"{v} {k}" for k, v in result.status_counts.items())
    print(f"{cfg.name}: {result.n_cases} cases ({counts}) in {out} "
          f"[{result.computed_batches} of {result.n_batches} batches computed now]")
    return 0


def check_scheduler(address: str, *, source: str) -> None:
    """Connect to the dask scheduler at ``address`` and disconnect; raise InputError (one
    line naming the address and where it was given, ``source``) if it does not answer
    within :data:`DASK_CONNECT_TIMEOUT` seconds or the address is malformed."""
    try:
        from distributed import Client
    except ImportError:
        raise InputError("backend dask needs the dask extra (pip install 'pipeline[dask]')") from None
    try:
        with Client(address, timeout=DASK_CONNECT_TIMEOUT):
            pass
    except Exception as exc:  # noqa: BLE001 - whatever the cause, the scheduler is unusable
        cause = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise InputError(f"cannot reach the dask scheduler at {address} (from {source}): "
                         f"{cause}; start it with 'dask scheduler' or fix the address") from None


def cmd_report(args: argparse.Namespace) -> int:
    """Build the report of a dataset with ``pipeline.report.build_report`` (if installed); an
    incomplete dataset is reported with a warning here and a banner at the report's top."""
    from pipeline.storage import completeness_warning, read_manifest

    data = Path(args.data_dir)
    if not (data / "manifest.json").is_file():
        raise DatasetError(f"{data}: not a dataset directory (no manifest.json)")
    import matplotlib

    matplotlib.use("Agg")  # headless: the report only writes files
    out_dir = _out_path(args.out)
    try:
        module = importlib.import_module("pipeline.report")
        build_report = module.build_report
    except (ImportError, AttributeError) as exc:
        print(f"error: the report builder is not available ({exc})", file=sys.stderr)
        return 1
    warning = completeness_warning(read_manifest(data), root=data)
    if warning:
        print(f"warning: {warning}", file=sys.stderr)
    out = build_report(data, out_dir)
    print(f"report of {data} written to {out or out_dir}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (argparse errors exit with code 2)."""
    parser = argparse.ArgumentParser(prog=PROG, description=DESCRIPTION, epilog=EPILOG)
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("sweep", help="run a sweep and write its dataset (resumable)")
    p.add_argument("config", help="sweep YAML file")
    p.add_argument("--out", help="dataset directory (default data/<name>)")
    p.add_argument("--workers", type=_workers, help="worker processes (default: config)")
    p.add_argument("--backend", choices=BACKENDS, help="joblib backend (default: config)")
    p.add_argument("--address", help="dask scheduler address (backend dask; default: config, "
                                     "else a local cluster)")
    p.add_argument("--fresh", action="store_true", help="delete the old dataset first")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("validate", help="validate a sweep config and count its cases")
    p.add_argument("config", help="sweep YAML file")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("report", help="build figures and tables from a dataset")
    p.add_argument("data_dir", metavar="DATA_DIR", help="dataset directory")
    p.add_argument("--out", help="report directory (default: the report builder's, "
                                 "reports/<dataset name>)")
    p.set_defaults(func=cmd_report)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted; rerun the same command to resume", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001
        traceback.print_exc(file=sys.stderr)
        print(f"error: unexpected failure: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
