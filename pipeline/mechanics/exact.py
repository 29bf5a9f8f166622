"""Exact sets that are not a finite choice of linear force maps (placeholder, filled below)."""
from __future__ import annotations

from pipeline.mechanics.spec import CaseSpec


def uses_linear_maps(spec: CaseSpec) -> bool:
    """Whether the case's policy is a finite choice of linear force maps (policies.py)."""
    return spec.policy in ("class_B", "class_C", "min_squeeze") or spec.torque_norm == "l2"


def make_solver(system):
    raise NotImplementedError
