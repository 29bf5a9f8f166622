"""The project's own exceptions.

Every error a user can cause is a :class:`PipelineError`. The command line maps
:class:`InputError` (bad config, bad path) to exit code 2 and anything else to 1.

- ``InputError``: the user's input is wrong; the message names where (file, key) and what was expected.
  - ``ConfigError``: a config value or key is wrong.
  - ``DatasetError``: a dataset directory is missing, foreign or damaged.
  - ``UrdfError``: a URDF does not parse or cannot be found.
    - ``UnknownFrameError``: a tip frame the URDF does not have.
- ``MechanicsError``: a valid input describes a system the method cannot evaluate.
  - ``SingularArmError``: an arm's tip Jacobian has rank < 2 (planar) or < 3 (spatial) (status ``singular`` in a sweep).
  - ``SolverError``: an exact solver failed on the system (did not converge, or the system is
    outside what the solver handles); status ``error``.
  - ``CaseTimeoutError``: the case exceeded its time budget (``parallel.case_timeout_s``);
    status ``error``.
  - ``UnboundedError``: the set is unbounded (a radius is infinite); status ``unbounded``.

Every ``MechanicsError`` class has a ``status``: the sweep's status of a case that raises it.
"""
from __future__ import annotations

import difflib
from collections.abc import Iterable


class PipelineError(Exception):
    """Base class of every error the project raises on purpose."""


class InputError(PipelineError):
    """The user's input (config, path, option) is invalid."""


class ConfigError(InputError):
    """A config key or value is invalid.

    The message reads ``<source>: <key>: <problem>; expected <expected>`` and, when
    ``choices`` are given, lists them (with a did-you-mean for a near miss).
    """

    def __init__(self, key: str, problem: str, *, expected: str | None = None,
                 choices: Iterable[str] | None = None, source: str | None = None,
                 got: object = None):
        self.key = key
        self.problem = problem
        self.expected = expected
        self.choices = list(choices) if choices is not None else None
        self.source = source
        self.got = got
        super().__init__(self._format())

    def _format(self) -> str:
        where = f"{self.source}: " if self.source else ""
        msg = f"{where}{self.key or '<top>'}: {self.problem}"
        if self.expected:
            msg += f"; expected {self.expected}"
        if self.choices is not None:
            msg += "; valid choices: " + ", ".join(str(c) for c in self.choices)
            if isinstance(self.got, str):
                near = difflib.get_close_matches(self.got, [str(c) for c in self.choices], n=1)
                if near:
                    msg += f" (did you mean '{near[0]}'?)"
        return msg

    def with_source(self, source: str) -> ConfigError:
        """Return a copy of this error that names ``source`` (a file path)."""
        return ConfigError(self.key, self.problem, expected=self.expected,
                           choices=self.choices, source=source, got=self.got)

    def with_prefix(self, prefix: str) -> ConfigError:
        """Return a copy whose key is prefixed by ``prefix`` (a dotted path)."""
        key = f"{prefix}.{self.key}" if self.key else prefix
        return ConfigError(key, self.problem, expected=self.expected,
                           choices=self.choices, source=self.source, got=self.got)


class DatasetError(InputError):
    """A dataset directory is missing, belongs to another config, or is damaged."""


class UrdfError(InputError):
    """A URDF text does not parse, or a robot's URDF cannot be found."""


class UnknownFrameError(UrdfError):
    """A tip frame that the URDF does not have.

    Attributes:
        tip: the name asked for.
        frames: every frame name of the model (for a did-you-mean).
    """

    def __init__(self, tip: str, frames: Iterable[str]):
        self.tip = tip
        self.frames = tuple(frames)
        msg = f"no frame named '{tip}'; frames: " + ", ".join(self.frames)
        near = difflib.get_close_matches(tip, self.frames, n=1)
        if near:
            msg += f" (did you mean '{near[0]}'?)"
        super().__init__(msg)


class MechanicsError(PipelineError):
    """A valid system that the method cannot evaluate."""

    status = "error"


class SingularArmError(MechanicsError):
    """An arm's tip Jacobian has rank < 2 (planar) or < 3 (spatial) at the given posture."""

    status = "singular"


class SolverError(MechanicsError):
    """An exact solver failed on a valid system: it did not converge, or the system is
    outside what the solver was built for. The message names the solver and the cause."""

    status = "error"


class CaseTimeoutError(MechanicsError):
    """A case's computation exceeded its time budget (``parallel.case_timeout_s``)."""

    status = "error"


class UnboundedError(MechanicsError):
    """The acceleration set is unbounded: some radius, area or volume is infinite (e.g. a
    direction that needs no torque at all). The message names the unbounded quantities."""

    status = "unbounded"
