"""One system (YAML/dict shape) -> a validated :class:`~pipeline.mechanics.spec.CaseSpec`,
or, with ``space: spatial``, a :class:`~pipeline.mechanics.spatial.spec.SpatialCaseSpec`
(:mod:`pipeline.config.spatial`; :func:`resolve_case` dispatches on ``space``).

The planar input shape (every key but ``robots`` optional; built-in defaults fill the rest)::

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

import math
from collections.abc import Mapping
from pathlib import Path

from pipeline.config.spatial import SPATIAL_DEFAULTS, SPATIAL_SYSTEM_KEYS, resolve_spatial_case
from pipeline.config.values import (
    check_balance,
    check_choice,
    check_distinct_points,
    check_mapping,
    check_name,
    check_number,
    check_number_list,
    check_robot_list,
    check_system_mu,
    is_number,
    join_key,
    merge_defaults,
)
from pipeline.errors import ConfigError
from pipeline.mechanics.spatial.spec import SpatialCaseSpec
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
SYSTEM_KEYS = ("space", "name", "object", "robots", "balance", "gravity") + OPTION_KEYS
#: a system's ``space``: planar (the default; this module) or spatial (:mod:`.spatial`)
SPACES = ("planar", "spatial")
OBJECT_KEYS = ("mass", "inertia", "velocity")
ROBOT_KEYS = ("links", "q_deg", "contact")
LINK_KEYS = ("length", "mass", "com", "inertia", "torque_limit")
CONTACT_KEYS = ("point", "normal_deg", "mu")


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
    if is_number(value) and value in (1, 2):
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
    if "inertia" in links:
        out["inertia"] = get("inertia", lower=0, strict=True)
    else:
        out["inertia"] = tuple(m * l * l / 12 for m, l in zip(mass, length))
        if not all(math.isfinite(i) for i in out["inertia"]):
            raise ConfigError(join_key(key, "length"), "the default inertia m l^2 / 12 of a "
                              f"link overflows (lengths {length}, masses {mass})",
                              expected="link lengths and masses whose m l^2 / 12 is a finite "
                              "number, or give links.inertia", source=source)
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


def _robots(system: Mapping, key: str, source: str | None) -> tuple[RobotSpec, ...]:
    rkey = join_key(key, "robots")
    robots = check_robot_list(system["robots"], rkey, source)
    mus = check_system_mu(system.get("mu"), join_key(key, "mu"), n_robots=len(robots),
                          source=source)
    return tuple(_robot(r, join_key(rkey, i), mu=None if mus is None else mus[i], source=source)
                 for i, r in enumerate(robots))


# ---------------------------------------------------------------------------------- entry

def system_space(d: Mapping, *, key: str, source: str | None) -> str:
    """The system's ``space`` (one of :data:`SPACES`; default ``planar``)."""
    check_mapping(d, key, source=source)
    return check_choice(d.get("space", "planar"), join_key(key, "space"), SPACES, source=source)


def builtin_defaults(space: str) -> dict:
    """The built-in defaults of a system of ``space`` (merged under it before validation)."""
    return BUILTIN_DEFAULTS if space == "planar" else SPATIAL_DEFAULTS


def system_keys(space: str) -> tuple[str, ...]:
    """The keys a system of ``space`` may have."""
    return SYSTEM_KEYS if space == "planar" else SPATIAL_SYSTEM_KEYS


def resolve_case(d: Mapping, *, source: str | None = None, key: str = "",
                 base_dir: Path | None = None,
                 urdfs: Mapping[str, str] | None = None) -> CaseSpec | SpatialCaseSpec:
    """Validate one system and return its :class:`CaseSpec` (``space: planar``, the
    default) or :class:`~pipeline.mechanics.spatial.spec.SpatialCaseSpec`
    (``space: spatial``, see :mod:`pipeline.config.spatial`).

    Args:
        d: the system in the YAML shape (defaults may already be merged in; the built-in
            defaults of its space, :func:`builtin_defaults`, fill anything still missing).
        source: file name for messages.
        key: dotted prefix of this system in the file (e.g. ``systems.case-I``).
        base_dir: the folder that relative URDF paths of a spatial system are relative to
            (the config file's; default the working directory).
        urdfs: sha256 -> URDF text (a dataset's): spatial robots whose ``urdf_sha256`` it
            holds are built from it instead of their file.

    Raises:
        ConfigError: naming the dotted key, the bad value and what was expected.
    """
    if system_space(d, key=key, source=source) == "spatial":
        return resolve_spatial_case(d, source=source, key=key, base_dir=base_dir, urdfs=urdfs)
    check_mapping(d, key, source=source, allowed=SYSTEM_KEYS, required=("robots",))
    full = merge_defaults(BUILTIN_DEFAULTS, d)
    mass, inertia, velocity = _object(full["object"], join_key(key, "object"), source)
    gravity = check_number_list(full["gravity"], join_key(key, "gravity"), source=source,
                                length=2, what=" (gx, gy) in m/s^2")
    policy = check_choice(full["policy"], join_key(key, "policy"), POLICIES, source=source)
    if "balance" in full:                      # optional: must agree with the policy's
        check_balance(full["balance"], join_key(key, "balance"), policy=policy,
                      policy_balance=POLICY_BALANCE, choices=BALANCES, source=source)
    robots = _robots(full, key, source)
    if policy in PAPER_POLICIES and len(robots) != 2:
        raise ConfigError(join_key(key, "robots"),
                          f"policy {policy} is defined for two robots, got {len(robots)}",
                          expected="exactly 2 robots, or policy optimal_force, optimal_wrench "
                                   "or min_squeeze", source=source)
    check_distinct_points([r.point for r in robots], key, source)
    return CaseSpec(
        robots=robots, object_mass=mass, object_inertia=inertia, policy=policy,
        torque_norm=check_choice(full["torque_norm"], join_key(key, "torque_norm"),
                                 TORQUE_NORMS, source=source),
        class_b_pusher=_pusher(full["class_b_pusher"], join_key(key, "class_b_pusher"), source),
        class_b_squeeze=check_choice(full["class_b_squeeze"], join_key(key, "class_b_squeeze"),
                                     CLASS_B_SQUEEZES, source=source),
        name=check_name(full.get("name", "system"), join_key(key, "name"), source),
        gravity=gravity, object_velocity=velocity,
    )
