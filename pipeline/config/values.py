"""Checks of config values shared by the config modules: numbers, lists of numbers,
choices (with did-you-mean), mappings (unknown keys refused), integers; descriptions of bad
values for messages; dotted key paths; copies and deep merges of YAML data.

Every check returns the value in its canonical type or raises
:class:`~pipeline.errors.ConfigError` naming the dotted key, the bad value and what was
expected.
"""
from __future__ import annotations

import copy
import math
import numbers
import reprlib
from collections.abc import Mapping, Sequence

from pipeline.errors import ConfigError


def plain_copy(value: object) -> object:
    """A deep copy that shares nothing: unlike ``copy.deepcopy`` it also unshares objects
    that appear several times (YAML aliases such as ``links: *two_links``), so that setting
    one robot's value never changes another's. (The plain YAML types are told by their type
    first: the abstract ``Mapping`` check was most of a sweep's planning time.)"""
    kind = type(value)
    if kind in _IMMUTABLE:                      # copy.copy returns these themselves
        return value
    if kind is dict or (kind is not list and isinstance(value, Mapping)):
        return {k: plain_copy(v) for k, v in value.items()}
    if kind is list or isinstance(value, (list, tuple)):
        return [plain_copy(v) for v in value]
    return copy.copy(value)


#: the scalar types YAML gives, which ``copy.copy`` returns unchanged
_IMMUTABLE = frozenset({int, float, str, bool, type(None)})


def merge_defaults(defaults: Mapping | None, system: Mapping | None) -> dict:
    """Deep-merge ``system`` over ``defaults``: mappings merge key by key, anything else
    (numbers, strings, lists) from ``system`` replaces the default. Inputs are not modified
    and the result shares no object with them (see :func:`plain_copy`)."""
    out = plain_copy(dict(defaults or {}))
    for k, v in (system or {}).items():
        if isinstance(v, Mapping) and isinstance(out.get(k), Mapping):
            out[k] = merge_defaults(out[k], v)
        else:
            out[k] = plain_copy(v)
    return out


def join_key(prefix: str, *parts: object) -> str:
    """Dotted key path ``prefix.part1.part2`` (an empty prefix is dropped)."""
    return ".".join([prefix, *map(str, parts)] if prefix else list(map(str, parts)))


def describe(value: object) -> str:
    """A short description of a bad value for messages: its repr and its YAML type."""
    kinds = {bool: "a boolean", str: "a string", list: "a list", dict: "a mapping",
             type(None): "null", int: "an integer", float: "a number"}
    kind = next((name for t, name in kinds.items() if type(value) is t), type(value).__name__)
    text = _SHORT_REPR.repr(value)           # bounded work, however large the value
    if len(text) > 60:
        text = text[:59] + "…"
    return f"{text} ({kind})"


def _short_repr() -> reprlib.Repr:
    """A repr that elides beyond 3 levels, 8 list items, 6 mapping items, 60 characters."""
    r = reprlib.Repr()
    r.maxlevel, r.maxlist, r.maxtuple, r.maxdict = 3, 8, 8, 6
    r.maxstring = r.maxother = r.maxlong = 60
    return r


_SHORT_REPR = _short_repr()


def is_number(value: object) -> bool:
    kind = type(value)
    return kind is float or kind is int or (isinstance(value, numbers.Real)
                                            and not isinstance(value, bool))


def _number_hint(value: object) -> str:
    """Hint for YAML 1.1's habit of reading ``1e-3`` as a string."""
    if isinstance(value, str):
        try:
            float(value)
        except ValueError:
            return ""
        return " (YAML reads exponents without a dot as text: write 1.0e-3, not 1e-3)"
    return ""


def check_number(value: object, key: str, *, source: str | None, lower: float | None = None,
                 strict: bool = False) -> float:
    """Return ``value`` as a finite float, or raise naming ``key``.

    ``lower`` is a bound: ``value > lower`` if ``strict`` else ``value >= lower``.
    Booleans are rejected although Python counts them as integers.
    """
    def fail(problem: str) -> ConfigError:
        bound = "" if lower is None else f" {'>' if strict else '>='} {lower:g}"
        return ConfigError(key, problem, expected=f"a finite number{bound}", source=source,
                           got=value)

    if not is_number(value):
        raise fail(f"got {describe(value)}{_number_hint(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise fail(f"got {value!r}, not finite")
    if lower is not None and (x <= lower if strict else x < lower):
        raise fail(f"got {value!r}")
    return x


def check_number_list(value: object, key: str, *, source: str | None, length: int | None = None,
                      what: str = "", lower: float | None = None,
                      strict: bool = False) -> tuple[float, ...]:
    """Return ``value`` (a list of numbers, of ``length`` entries if given) as a float tuple."""
    n = f"{length} " if length is not None else ""
    expected = f"a list of {n}numbers{what}"
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise ConfigError(key, f"got {describe(value)}", expected=expected, source=source,
                          got=value)
    if length is not None and len(value) != length:
        raise ConfigError(key, f"has {len(value)} entries", expected=expected, source=source,
                          got=value)
    return tuple(check_number(v, join_key(key, i), source=source, lower=lower, strict=strict)
                 for i, v in enumerate(value))


def check_choice(value: object, key: str, choices: Sequence[str], *, source: str | None) -> str:
    """Return ``value`` if it is one of ``choices`` (strings), else raise with did-you-mean."""
    if isinstance(value, str) and value in choices:
        return value
    problem = f"unknown value {describe(value)}"
    same = [c for c in choices if isinstance(value, str) and c.lower() == value.lower()]
    if same:  # difflib is case-sensitive: 'class_b' would suggest 'class_C'
        problem += f" (did you mean '{same[0]}'? values are case-sensitive)"
        value = None
    raise ConfigError(key, problem, choices=choices, source=source, got=value)


def check_mapping(value: object, key: str, *, source: str | None,
                  allowed: Sequence[str] | None = None,
                  required: Sequence[str] = ()) -> Mapping:
    """Check that ``value`` is a mapping with only ``allowed`` keys and every ``required`` one."""
    if not isinstance(value, Mapping):
        raise ConfigError(key or "<top>", f"got {describe(value)}", expected="a mapping",
                          source=source, got=value)
    if allowed is not None:
        for k in value:
            if k not in allowed:
                raise ConfigError(join_key(key, k), "unknown key", choices=allowed,
                                  source=source, got=str(k))
    for k in required:
        if k not in value:
            raise ConfigError(join_key(key, k), "missing required key", source=source)
    return value


def check_int(value: object, key: str, *, source: str, lower: int,
              upper: int | None = None) -> int:
    """``value`` as an int >= ``lower`` (and <= ``upper`` if given), or ConfigError naming
    ``key``."""
    if (isinstance(value, bool) or not isinstance(value, int) or value < lower
            or (upper is not None and value > upper)):
        bound = f">= {lower}" if upper is None else f"from {lower} to {upper:,}"
        raise ConfigError(key, f"got {describe(value)}", expected=f"an integer {bound}",
                          source=source, got=value)
    return int(value)


# ---------------------------------------------------------------------------------- systems
# the system-level parts that planar (:mod:`.system`) and spatial (:mod:`.spatial`) systems
# share

#: two contact points closer than this (m) are the same point
COINCIDENT_TOL = 1e-12


def check_name(value: object, key: str, source: str | None) -> str:
    """A system name: a non-empty string."""
    if not isinstance(value, str) or not value:
        raise ConfigError(key, f"got {describe(value)}", expected="a non-empty string",
                          source=source, got=value)
    return value


def check_robot_list(value: object, key: str, source: str | None) -> Sequence:
    """``robots``: a list of at least two entries (each checked by the caller)."""
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise ConfigError(key, f"got {describe(value)}", expected="a list of robots",
                          source=source, got=value)
    if len(value) < 2:
        raise ConfigError(key, f"fewer than two robots ({len(value)})",
                          expected="a list of at least 2 robots", source=source)
    return value


def check_system_mu(value: object, key: str, *, n_robots: int,
                    source: str | None) -> tuple[float, ...] | None:
    """The system-level ``mu`` (one coefficient >= 0 per robot, overriding each
    ``contact.mu``), None if absent."""
    if value is None:
        return None
    return check_number_list(value, key, source=source, length=n_robots, lower=0,
                             what=" (one friction coefficient >= 0 per robot)")


def check_balance(value: object, key: str, *, policy: str, policy_balance: Mapping[str, str],
                  choices: Sequence[str], source: str | None) -> None:
    """The optional ``balance`` key must be the one the policy implies."""
    balance = check_choice(value, key, choices, source=source)
    if balance != policy_balance[policy]:
        raise ConfigError(key, f"policy {policy} uses {policy_balance[policy]} balance, got "
                          f"{balance}",
                          expected="the policy's balance (class_B, class_C, optimal_force: "
                                   "force; optimal_wrench, min_squeeze: wrench) or no key",
                          source=source)


def check_distinct_points(points: Sequence[Sequence[float]], key: str,
                          source: str | None) -> None:
    """No two robots' contact points coincide (within :data:`COINCIDENT_TOL`)."""
    for i, a in enumerate(points):
        for j in range(i):
            if math.dist(a, points[j]) <= COINCIDENT_TOL:
                raise ConfigError(join_key(key, "robots", i, "contact", "point"),
                                  f"coincides with robots.{j}.contact.point {list(points[j])}",
                                  expected="distinct contact points", source=source,
                                  got=list(a))
