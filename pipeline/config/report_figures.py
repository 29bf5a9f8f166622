"""Light checks of a sweep file's ``report`` section against the planned cases."""
from __future__ import annotations

import math
from collections.abc import Mapping

from pipeline.config.plan import PlannedCase, SweepConfig, canonical_json
from pipeline.config.system import OPTION_KEYS
from pipeline.config.values import check_choice, check_mapping, describe
from pipeline.errors import ConfigError
from pipeline.mechanics.spec import POLICIES, CaseSpec


def _case_option(spec: CaseSpec, key: str) -> object:
    if key == "mu":
        return [r.mu for r in spec.robots]
    return getattr(spec, key)


def _same_value(a: object, b: object) -> bool:
    """Equality of config values with ints and floats alike (``1 == 1.0``, ``[1] == [1.0]``)."""
    def norm(v: object) -> object:
        if isinstance(v, (list, tuple)):
            return [norm(x) for x in v]
        if isinstance(v, int) and not isinstance(v, bool):
            return float(v)
        return v

    return canonical_json(norm(a)) == canonical_json(norm(b))


def _figure_matches(fig: Mapping, case: PlannedCase) -> bool:
    for k, v in fig.items():
        if k in OPTION_KEYS:
            want = str(v) if k == "class_b_pusher" else v
            if not _same_value(_case_option(case.spec, k), want):
                return False
        elif k in case.axis_values and not _same_value(case.axis_values[k], v):
            return False
    return True


def _check_finite(value: object, key: str, source: str) -> None:
    """A figure's value: no NaN or infinite number anywhere in it (lists included)."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(key, f"got {value!r}, not finite", expected="finite numbers",
                          source=source, got=value)
    if isinstance(value, (list, tuple)):
        for i, v in enumerate(value):
            _check_finite(v, f"{key}.{i}", source)
    elif isinstance(value, Mapping):
        for k, v in value.items():
            _check_finite(v, f"{key}.{k}", source)


#: the keys of the ``report`` section, and a figure's keys besides the options and the
#: sweep's axis keys
REPORT_KEYS = ("figures",)
FIGURE_KEYS = ("id", "system")


def check_report(report: Mapping, cfg: SweepConfig) -> None:
    """Checks of the ``report`` section: only REPORT_KEYS; figures are mappings with a
    unique string ``id`` and keys among FIGURE_KEYS, the options (OPTION_KEYS) and the
    sweep's axis keys (a misspelt key would otherwise be ignored by the report's matching);
    a figure naming a ``system`` must match at least one case of the sweep (by the options
    and axis keys it gives)."""
    check_mapping(report, "report", source=cfg.source, allowed=REPORT_KEYS)
    axis_keys = sorted({k for c in cfg.cases for k in c.axis_values})
    figure_keys = FIGURE_KEYS + OPTION_KEYS + tuple(k for k in axis_keys if k not in OPTION_KEYS)
    figures = report.get("figures")
    if figures is None:
        return
    if not isinstance(figures, list):
        raise ConfigError("report.figures", f"got {describe(figures)}",
                          expected="a list of figure mappings", source=cfg.source)
    ids = set()
    for i, fig in enumerate(figures):
        key = f"report.figures.{i}"
        check_mapping(fig, key, source=cfg.source, required=("id",), allowed=figure_keys)
        if not isinstance(fig["id"], str) or fig["id"] in ids:
            raise ConfigError(f"{key}.id", f"missing, non-string or duplicate id {fig['id']!r}",
                              expected="a unique string", source=cfg.source)
        ids.add(fig["id"])
        for k, v in fig.items():
            _check_finite(v, f"{key}.{k}", cfg.source)
        if "policy" in fig:
            check_choice(fig["policy"], f"{key}.policy", POLICIES, source=cfg.source)
        if "system" not in fig:
            continue
        check_choice(fig["system"], f"{key}.system", list(cfg.systems), source=cfg.source)
        cases = [c for c in cfg.cases if c.system == fig["system"]]
        if not any(_figure_matches(fig, c) for c in cases):
            raise ConfigError(key, f"figure {fig['id']!r} matches no case of system "
                              f"'{fig['system']}' in the sweep",
                              expected="policy/mu/axis values that the sweep contains",
                              source=cfg.source)
