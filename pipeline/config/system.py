"""One system (YAML/dict shape) -> a validated :class:`~pipeline.mechanics.spec.CaseSpec`.

The input shape (every key but ``robots`` optional; built-in defaults fill the rest)::

    name: case-I
    object: {mass: 1.0, inertia: 0.1666666667}   # optional: velocity: [vx, vy, omega]
    gravity: [0.0, -9.81]           # optional, m/s^2 in world axes (default [0, 0])
    policy: class_B                 # see pipeline.mechanics.spec.POLICIES
    torque_norm: l2                 # l2 | l2_per_robot | linf
    class_b_pusher: best            # best | 1 | 2  (ints accepted, stored as str)
    class_b_squeeze: contact_line   # contact_line | normal
    mu: [0.5, 0.5]                  # optional: one coefficient per robot, overrides contact.mu
    robots:
      - links: {length: [1, 1], mass: [1, 1]}   # optional: com, inertia, torque_limit
        q_deg: [90, -90]
        contact: {point: [-0.5, 0.0], normal_deg: 0, mu: 0.5}

Every problem raises :class:`~pipeline.errors.ConfigError` naming the dotted key path
(``<key>.robots.0.links.length``), the bad value and what was expected.
"""
from __future__ import annotations

import copy
import math
import numbers
import reprlib
from collections.abc import Mapping, Sequence

from pipeline.errors import ConfigError
from pipeline.mechanics.spec import (
    BALANCES,
    CLASS_B_PUSHERS,
    CLASS_B_SQUEEZES,
    PAPER_POLICIES,
    POLICIES,
    POLICY_BALANCE,
    TORQUE_NORMS,
    CaseSpec,
    RobotSpec,
)

#: object of the paper's case studies: a unit square of unit mass
DEFAULT_OBJECT = {"mass": 1.0, "inertia": 1.0 / 6.0}
#: applied under every system before validation (system values win)
BUILTIN_DEFAULTS = {
    "object": {**DEFAULT_OBJECT, "velocity": [0.0, 0.0, 0.0]},
    "gravity": [0.0, 0.0],
    "policy": "class_B",
    "torque_norm": "l2",
    "class_b_pusher": "best",
    "class_b_squeeze": "contact_line",
}
#: top-level keys that set one option of the case (sweepable without a dotted path)
OPTION_KEYS = ("policy", "torque_norm", "class_b_pusher", "class_b_squeeze", "mu")
SYSTEM_KEYS = ("name", "object", "robots", "balance", "gravity") + OPTION_KEYS
OBJECT_KEYS = ("mass", "inertia", "velocity")
ROBOT_KEYS = ("links", "q_deg", "contact")
LINK_KEYS = ("length", "mass", "com", "inertia", "torque_limit")
CONTACT_KEYS = ("point", "normal_deg", "mu")
#: two contact points closer than this are the same point
COINCIDENT_TOL = 1e-12


def plain_copy(value: object) -> object:
    """A deep copy that shares nothing: unlike ``copy.deepcopy`` it also unshares objects
    that appear several times (YAML aliases such as ``links: *two_links``), so that setting
    one robot's value never changes another's."""
    if isinstance(value, Mapping):
        return {k: plain_copy(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain_copy(v) for v in value]
    return copy.copy(value)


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


# ---------------------------------------------------------------------------------- values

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


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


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
    bound = "" if lower is None else f" {'>' if strict else '>='} {lower:g}"
    expected = f"a finite number{bound}"
    if not _is_number(value):
        raise ConfigError(key, f"got {describe(value)}{_number_hint(value)}",
                          expected=expected, source=source, got=value)
    x = float(value)
    if not math.isfinite(x):
        raise ConfigError(key, f"got {value!r}, not finite", expected=expected, source=source,
                          got=value)
    if lower is not None and (x <= lower if strict else x < lower):
        raise ConfigError(key, f"got {value!r}", expected=expected, source=source, got=value)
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


# ---------------------------------------------------------------------------------- parts

def _object(value: object, key: str,
            source: str | None) -> tuple[float, float, tuple[float, ...]]:
    """Mass (> 0), inertia (> 0) and twist (vx, vy, omega) at the mass centre."""
    obj = check_mapping(value, key, source=source, allowed=OBJECT_KEYS, required=OBJECT_KEYS)
    mass = check_number(obj["mass"], join_key(key, "mass"), source=source, lower=0, strict=True)
    inertia = check_number(obj["inertia"], join_key(key, "inertia"), source=source, lower=0,
                           strict=True)
    velocity = check_number_list(obj["velocity"], join_key(key, "velocity"), source=source,
                                 length=3, what=" (vx, vy, omega) in m/s and rad/s")
    return mass, inertia, velocity


def _pusher(value: object, key: str, source: str | None) -> str:
    """``class_b_pusher``: the ints 1 and 2 are accepted and stored as ``"1"``, ``"2"``."""
    if _is_number(value) and value in (1, 2):
        value = str(int(value))
    return check_choice(value, key, CLASS_B_PUSHERS, source=source)


def _links(value: object, key: str, *, n: int, source: str | None) -> dict[str, tuple]:
    """Link lists: length and mass required; com, inertia, torque_limit defaulted."""
    links = check_mapping(value, key, source=source, allowed=LINK_KEYS,
                          required=("length", "mass"))
    what = " (one per link)"

    def get(name: str, *, lower: float, strict: bool) -> tuple[float, ...]:
        return check_number_list(links[name], join_key(key, name), source=source, length=n,
                                 what=what, lower=lower, strict=strict)

    length = get("length", lower=0, strict=True)
    mass = get("mass", lower=0, strict=True)
    out = {"length": length, "mass": mass}
    out["com"] = get("com", lower=0, strict=False) if "com" in links else \
        tuple(l / 2 for l in length)
    out["inertia"] = get("inertia", lower=0, strict=True) if "inertia" in links else \
        tuple(m * l * l / 12 for m, l in zip(mass, length))
    out["torque_limit"] = get("torque_limit", lower=0, strict=True) \
        if "torque_limit" in links else (1.0,) * n
    return out


def _n_links(robot: Mapping, key: str, source: str | None) -> int:
    """The number of links, read from ``links.length``; at least two, matching ``q_deg``."""
    lkey = join_key(key, "links")
    links = check_mapping(robot["links"], lkey, source=source, allowed=LINK_KEYS,
                          required=("length", "mass"))
    length = check_number_list(links["length"], join_key(lkey, "length"), source=source,
                               lower=0, strict=True)
    if len(length) < 2:
        raise ConfigError(join_key(lkey, "length"), f"fewer than two links ({len(length)})",
                          expected="a list of at least 2 link lengths (n_i >= 2)",
                          source=source, got=links["length"])
    q = check_number_list(robot["q_deg"], join_key(key, "q_deg"), source=source)
    if len(q) != len(length):
        raise ConfigError(join_key(key, "q_deg"),
                          f"has {len(q)} joint angles but links.length has {len(length)} links",
                          expected=f"a list of {len(length)} numbers (one per link)",
                          source=source, got=robot["q_deg"])
    return len(length)


def _contact(value: object, key: str, *, mu_given: bool,
             source: str | None) -> tuple[tuple[float, float], float, float | None]:
    """Contact point (a 2-list), normal angle (deg) and friction coefficient (>= 0)."""
    required = ("point", "normal_deg") if mu_given else CONTACT_KEYS
    contact = check_mapping(value, key, source=source, allowed=CONTACT_KEYS, required=required)
    point = check_number_list(contact["point"], join_key(key, "point"), source=source, length=2,
                              what=" (x, y) in the object frame")
    normal = check_number(contact["normal_deg"], join_key(key, "normal_deg"), source=source)
    mu = None
    if "mu" in contact:
        mu = check_number(contact["mu"], join_key(key, "mu"), source=source, lower=0)
    return (point[0], point[1]), normal, mu


def _robot(value: object, key: str, *, mu: float | None, source: str | None) -> RobotSpec:
    """One robot; ``mu`` (from the system-level ``mu`` list) overrides ``contact.mu``."""
    robot = check_mapping(value, key, source=source, allowed=ROBOT_KEYS, required=ROBOT_KEYS)
    n = _n_links(robot, key, source)
    links = _links(robot["links"], join_key(key, "links"), n=n, source=source)
    q = check_number_list(robot["q_deg"], join_key(key, "q_deg"), source=source, length=n)
    point, normal, contact_mu = _contact(robot["contact"], join_key(key, "contact"),
                                         mu_given=mu is not None, source=source)
    return RobotSpec(q_deg=q, point=point, normal_deg=normal,
                     mu=mu if mu is not None else contact_mu, **links)


def _system_mu(value: object, key: str, *, n_robots: int,
               source: str | None) -> tuple[float, ...] | None:
    if value is None:
        return None
    return check_number_list(value, key, source=source, length=n_robots, lower=0,
                             what=" (one friction coefficient >= 0 per robot)")


def _robots(system: Mapping, key: str, source: str | None) -> tuple[RobotSpec, ...]:
    rkey = join_key(key, "robots")
    robots = system["robots"]
    if not isinstance(robots, Sequence) or isinstance(robots, str):
        raise ConfigError(rkey, f"got {describe(robots)}", expected="a list of robots",
                          source=source, got=robots)
    if len(robots) < 2:
        raise ConfigError(rkey, f"fewer than two robots ({len(robots)})",
                          expected="a list of at least 2 robots", source=source)
    mus = _system_mu(system.get("mu"), join_key(key, "mu"), n_robots=len(robots), source=source)
    return tuple(_robot(r, join_key(rkey, i), mu=None if mus is None else mus[i], source=source)
                 for i, r in enumerate(robots))


def _check_contacts_distinct(robots: Sequence[RobotSpec], key: str, source: str | None) -> None:
    for i, a in enumerate(robots):
        for j in range(i):
            b = robots[j]
            if math.dist(a.point, b.point) <= COINCIDENT_TOL:
                raise ConfigError(join_key(key, "robots", i, "contact", "point"),
                                  f"coincides with robots.{j}.contact.point {list(b.point)}",
                                  expected="distinct contact points", source=source,
                                  got=list(a.point))


def _name(value: object, key: str, source: str | None) -> str:
    if not isinstance(value, str) or not value:
        raise ConfigError(key, f"got {describe(value)}", expected="a non-empty string",
                          source=source, got=value)
    return value


# ---------------------------------------------------------------------------------- entry

def resolve_case(d: Mapping, *, source: str | None = None, key: str = "") -> CaseSpec:
    """Validate one system and return its :class:`CaseSpec`.

    Args:
        d: the system in the YAML shape (defaults may already be merged in; the built-in
            defaults :data:`BUILTIN_DEFAULTS` fill anything still missing).
        source: file name for messages.
        key: dotted prefix of this system in the file (e.g. ``systems.case-I``).

    Raises:
        ConfigError: naming the dotted key, the bad value and what was expected.
    """
    check_mapping(d, key, source=source, allowed=SYSTEM_KEYS, required=("robots",))
    full = merge_defaults(BUILTIN_DEFAULTS, d)
    mass, inertia, velocity = _object(full["object"], join_key(key, "object"), source)
    gravity = check_number_list(full["gravity"], join_key(key, "gravity"), source=source,
                                length=2, what=" (gx, gy) in m/s^2")
    policy = check_choice(full["policy"], join_key(key, "policy"), POLICIES, source=source)
    if "balance" in full:                      # optional: must agree with the policy's
        balance = check_choice(full["balance"], join_key(key, "balance"), BALANCES, source=source)
        if balance != POLICY_BALANCE[policy]:
            raise ConfigError(join_key(key, "balance"),
                              f"policy {policy} uses {POLICY_BALANCE[policy]} balance, got {balance}",
                              expected="the policy's balance (class_B, class_C, optimal_force: "
                                       "force; optimal_wrench, min_squeeze: wrench) or no key",
                              source=source)
    robots = _robots(full, key, source)
    if policy in PAPER_POLICIES and len(robots) != 2:
        raise ConfigError(join_key(key, "robots"),
                          f"policy {policy} is defined for two robots, got {len(robots)}",
                          expected="exactly 2 robots, or policy optimal_force, optimal_wrench "
                                   "or min_squeeze", source=source)
    _check_contacts_distinct(robots, key, source)
    return CaseSpec(
        robots=robots, object_mass=mass, object_inertia=inertia, policy=policy,
        torque_norm=check_choice(full["torque_norm"], join_key(key, "torque_norm"),
                                 TORQUE_NORMS, source=source),
        class_b_pusher=_pusher(full["class_b_pusher"], join_key(key, "class_b_pusher"), source),
        class_b_squeeze=check_choice(full["class_b_squeeze"], join_key(key, "class_b_squeeze"),
                                     CLASS_B_SQUEEZES, source=source),
        name=_name(full.get("name", "system"), join_key(key, "name"), source),
        gravity=gravity, object_velocity=velocity,
    )
