"""Test set-up: ``tests/`` on ``sys.path`` (so test files import the shared builders of
``tests/systems.py`` as ``systems``) and the hypothesis profile for CI."""
from __future__ import annotations

import os
import sys

from hypothesis import settings

sys.path.insert(0, os.path.dirname(__file__))

# CI runs the property tests on a fixed sequence of examples (set by CI=true), so that a
# landing never depends on the draw; locally every run explores new random systems.
settings.register_profile("ci", derandomize=True)
if os.environ.get("CI"):
    settings.load_profile("ci")
