"""Configuration: one system -> :class:`CaseSpec` (:mod:`.system`); sweep files: YAML
(:mod:`.yaml_io`), axes (:mod:`.axes`), the validated config and its cases (:mod:`.plan`),
report-section checks (:mod:`.report_figures`), and the entry points (:mod:`.load`)."""
from pipeline.config.axes import Axis
from pipeline.config.load import load_sweep, parse_sweep
from pipeline.config.plan import (
    ParallelConfig,
    PlannedCase,
    Samples,
    SweepConfig,
    case_id,
    config_hash,
    expand_cases,
)
from pipeline.config.system import BUILTIN_DEFAULTS, resolve_case
from pipeline.config.values import merge_defaults

__all__ = [
    "Axis", "BUILTIN_DEFAULTS", "ParallelConfig", "PlannedCase", "Samples", "SweepConfig",
    "case_id", "config_hash", "expand_cases", "load_sweep", "merge_defaults", "parse_sweep",
    "resolve_case",
]
