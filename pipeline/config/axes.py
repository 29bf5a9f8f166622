"""Sweep axes: parsing an axis (values, ``linspace``, one column type), the dotted paths an
axis points at, and setting an axis value in a case dict.

An axis key is an option key (:data:`~pipeline.config.system.OPTION_KEYS`), a whole vector
(:data:`VECTOR_KEYS`: ``gravity``, values [gx, gy], or [gx, gy, gz] for a spatial system) or
a dotted path into the system
(``robots.0.q_deg.1``); its values are a non-empty list of distinct values or
``{linspace: [start, stop, num]}``.
"""
from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from pipeline.config.system import OPTION_KEYS
from pipeline.config.values import check_int, check_mapping, check_number, describe, plain_copy
from pipeline.errors import ConfigError

#: system keys that are swept as whole vectors (a path of one segment; values: lists)
VECTOR_KEYS = ("gravity",)
#: axis value kinds, each one column type in the cases table
AXIS_KINDS = ("double", "list", "string")
#: most values one axis may have (a list or a linspace)
MAX_AXIS_VALUES = 100_000


@dataclass(frozen=True)
class Axis:
    """One sweep axis: a key (option name or dotted path) and its values."""

    key: str
    values: tuple
    kind: str  # one of AXIS_KINDS


def _axis_values(value: object, key: str, source: str) -> list:
    """An axis: a non-empty list of distinct values, or ``{linspace: [start, stop, num]}``."""
    if isinstance(value, Mapping):
        check_mapping(value, key, source=source, allowed=("linspace",), required=("linspace",))
        spec = value["linspace"]
        lkey = f"{key}.linspace"
        if not isinstance(spec, list) or len(spec) != 3:
            raise ConfigError(lkey, f"got {describe(spec)}", expected="[start, stop, num]",
                              source=source, got=spec)
        start = check_number(spec[0], f"{lkey}.0", source=source)
        stop = check_number(spec[1], f"{lkey}.1", source=source)
        num = check_int(spec[2], f"{lkey}.2", source=source, lower=1)
        _check_length(num, f"{lkey}.2", source)
        import numpy as np  # here: keeps `validate` and error paths fast to start

        return [float(x) for x in np.linspace(start, stop, num)]
    if not isinstance(value, list) or not value:
        raise ConfigError(key, f"got {describe(value)}",
                          expected="a non-empty list of values or {linspace: [start, stop, num]}",
                          source=source, got=value)
    _check_length(len(value), key, source)
    return list(value)


def _check_length(n: int, key: str, source: str) -> None:
    if n > MAX_AXIS_VALUES:
        raise ConfigError(key, f"an axis of {n:,} values", expected=f"at most "
                          f"{MAX_AXIS_VALUES:,} values per axis", source=source)


def _same_number(v: object) -> object:
    """``v`` with each number (not a bool) as a float and -0.0 as 0.0: values that make the
    same case compare equal (``1`` and ``1.0``, ``0.0`` and ``-0.0``)."""
    if isinstance(v, (list, tuple)):
        return [_same_number(x) for x in v]
    if isinstance(v, dict):
        return {k: _same_number(x) for k, x in v.items()}
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return float(v) + 0.0
    return v


def _check_distinct(values: Sequence, key: str, source: str) -> None:
    seen: dict[str, int] = {}
    for i, v in enumerate(values):
        text = json.dumps(_same_number(v), sort_keys=True, default=str)
        if text in seen:
            raise ConfigError(f"{key}.{i}", f"duplicate of entry {seen[text]} ({describe(v)})",
                              expected="distinct axis values", source=source, got=v)
        seen[text] = i


def _value_kind(v: object) -> str | None:
    if isinstance(v, bool):
        return None
    if isinstance(v, (int, float)):
        return "double"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list) and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                   for x in v):
        return "list"
    return None


def _axis_kind(values: Sequence, key: str, source: str) -> str:
    """The one column type of an axis; ``class_b_pusher`` values are always strings."""
    if key.split(".")[-1] == "class_b_pusher":
        return "string"
    kinds = {_value_kind(v) for v in values}
    if len(kinds) != 1 or None in kinds:
        raise ConfigError(key, f"values {describe(list(values))} mix types",
                          expected="all numbers, all lists of numbers, or all strings",
                          source=source, got=list(values))
    return kinds.pop()


def _check_mu_axis(values: Sequence, key: str, source: str) -> None:
    for i, v in enumerate(values):
        if not isinstance(v, list):
            raise ConfigError(f"{key}.{i}", f"got {describe(v)}",
                              expected="a list with one friction coefficient per robot, "
                                       "e.g. mu: [[0.5, 0.5], [0.3, 0.7]]",
                              source=source, got=v)


def _axis(key: object, value: object, *, prefix: str, source: str) -> Axis:
    akey = f"{prefix}.{key}"
    if not isinstance(key, str) or not key:
        raise ConfigError(akey, "axis key must be a non-empty string", source=source)
    if "." not in key and key not in OPTION_KEYS + VECTOR_KEYS:
        raise ConfigError(akey, "unknown sweep axis", choices=OPTION_KEYS + VECTOR_KEYS,
                          expected="an option key, a whole vector (gravity) or a dotted path "
                                   "such as robots.0.q_deg.1",
                          source=source, got=key)
    values = _axis_values(value, akey, source)
    if key == "mu":
        _check_mu_axis(values, akey, source)
    _check_distinct(values, akey, source)
    if key.split(".")[-1] == "class_b_pusher":
        values = [str(v) if isinstance(v, int) and not isinstance(v, bool) else v
                  for v in values]
    return Axis(key=key, values=tuple(values), kind=_axis_kind(values, akey, source))


def parse_axes(value: object, *, prefix: str, source: str) -> dict[str, Axis | None]:
    """Parse a ``sweep`` mapping; a ``null`` axis (per-system only) removes a global axis."""
    d = check_mapping({} if value is None else value, prefix, source=source)
    out: dict[str, Axis | None] = {}
    for k, v in d.items():
        if v is None and prefix != "sweep":
            out[k] = None
        else:
            out[k] = _axis(k, v, prefix=prefix, source=source)
    return out


# ---------------------------------------------------------------------------------- paths

def walk_path(system: Mapping, path: str) -> tuple[object, object]:
    """Return ``(container, last_segment)`` for a dotted path, or raise LookupError(message,
    choices) describing where the path leaves the system."""
    parts = path.split(".")
    node: object = system
    for depth, seg in enumerate(parts):
        where = ".".join(parts[:depth]) or "<system>"
        if isinstance(node, Mapping):
            if seg not in node:
                raise LookupError(f"'{seg}' is not a key of {where}", [str(k) for k in node],
                                  seg)
            key: object = seg
        elif isinstance(node, list):
            if not (seg.isascii() and seg.isdigit()) or int(seg) >= len(node):
                raise LookupError(f"'{seg}' is not an index of {where} "
                                  f"(a list of {len(node)})", [str(i) for i in range(len(node))],
                                  seg)
            key = int(seg)
        else:
            raise LookupError(f"{where} is {describe(node)}, not a mapping or list", None, seg)
        if depth == len(parts) - 1:
            return node, key
        node = node[key]  # type: ignore[index]
    raise AssertionError("unreachable")


def check_path(system: Mapping, axis: Axis, *, key: str, system_name: str,
                source: str) -> None:
    """A dotted axis must point at an existing key / list index (option keys always do)."""
    if axis.key in OPTION_KEYS:
        return
    if axis.key.split(".")[0] == "name":
        raise ConfigError(key, "the system name cannot be swept", source=source)
    try:
        walk_path(system, axis.key)
    except LookupError as exc:
        message, choices, segment = exc.args
        raise ConfigError(key, f"path into nothing in system '{system_name}': {message}",
                          expected="a path to a value written in the system or its defaults "
                                   "(write optional lists such as links.com out to sweep them)",
                          choices=choices, source=source, got=segment) from None


def apply_axis(case: dict, key: str, value: object) -> None:
    """Set ``key`` (an option key or a dotted path) of ``case`` to a copy of ``value``."""
    if key in OPTION_KEYS:
        case[key] = plain_copy(value)
        return
    container, last = walk_path(case, key)
    container[last] = plain_copy(value)  # type: ignore[index]


def system_axes(global_axes: Mapping[str, Axis], local: Mapping[str, Axis | None]
                ) -> tuple[Axis, ...]:
    """Global axes in order (overridden or removed by the system's own), then new ones."""
    axes = [local[k] if k in local else a for k, a in global_axes.items()]
    axes += [a for k, a in local.items() if k not in global_axes]
    return tuple(a for a in axes if a is not None)
