"""Shared fixtures for the mechanics tests. The builders themselves live in
``tests/systems.py`` (plain functions, importable as ``systems``)."""
from __future__ import annotations

import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))

import systems  # noqa: E402


@pytest.fixture
def rng():
    return np.random.default_rng(20240611)


@pytest.fixture
def case_I_spec():
    return systems.case_I_spec


@pytest.fixture
def case_II_spec():
    return systems.case_II_spec


@pytest.fixture
def case_III_spec():
    return systems.case_III_spec


@pytest.fixture
def random_spec():
    return systems.random_spec


# CI runs the property tests on a fixed sequence of examples (set by CI=true), so that a
# landing never depends on the draw; locally every run explores new random systems.
from hypothesis import settings as _hsettings  # noqa: E402

_hsettings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    _hsettings.load_profile("ci")
