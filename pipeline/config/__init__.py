"""Configuration: one system -> :class:`CaseSpec` (:mod:`.system`), sweep files (:mod:`.sweep`)."""
from pipeline.config.system import BUILTIN_DEFAULTS, merge_defaults, resolve_case
from pipeline.config.sweep import (
    Axis,
    ParallelConfig,
    PlannedCase,
    Samples,
    SweepConfig,
    case_id,
    config_hash,
    expand_cases,
    load_sweep,
    parse_sweep,
)

__all__ = [
    "Axis", "BUILTIN_DEFAULTS", "ParallelConfig", "PlannedCase", "Samples", "SweepConfig",
    "case_id", "config_hash", "expand_cases", "load_sweep", "merge_defaults", "parse_sweep",
    "resolve_case",
]
