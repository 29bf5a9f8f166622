"""One spatial system (``space: spatial``) -> a validated
:class:`~pipeline.mechanics.spatial.spec.SpatialCaseSpec`.

The input shape (``space``, ``object.mass``, ``object.inertia`` and ``robots`` required)::

    space: spatial
    name: two-pandas
    gravity: [0, 0, -9.81]          # optional, m/s^2 in world axes (default [0, 0, 0])
    object:
      mass: 1.2
      inertia: [0.012, 0.009, 0.015]   # principal moments (world axes), or a 3x3 list
      velocity: [0, 0, 0, 0, 0, 0]     # optional (vx, vy, vz, wx, wy, wz), m/s and rad/s
    policy: optimal_wrench          # optimal_force | optimal_wrench | min_squeeze
    torque_norm: l2                 # l2 | l2_per_robot | linf
    mu: [0.5, 0.5]                  # optional: one coefficient per robot, overrides contact.mu
    robots:
      - urdf: panda                 # a robot of example-robot-data, or a .urdf path
        tip: panda_link8            # the frame whose origin (+ tip_offset) touches the object
        tip_offset: [0, 0, 0.1]     # optional, m in the tip frame
        base_rpy_deg: [0, 0, 0]     # optional, R = Rz(yaw) Ry(pitch) Rx(roll)
        q_deg: [0, -20, 0, -130, 0, 110, 45]   # one per joint of the chain to the tip
        torque_limit: [87, 87, 87, 87, 12, 12, 12]   # optional: default the URDF's efforts
        contact: {point: [-0.15, 0, 0], normal: [1, 0, 0], mu: 0.5, cone: circular}
        # cone: circular | {pyramid: K}, K >= 3

``urdf`` paths are relative to ``base_dir`` (the config file's folder). A robot may also
carry ``urdf_sha256`` (as :meth:`SpatialCaseSpec.to_dict` writes it): it must then be the
file's. Rebuilding a stored case, ``urdfs`` (sha256 -> text, the dataset's URDF texts) gives
the text of a robot whose ``urdf_sha256`` it holds, instead of the file. Every problem raises
:class:`~pipeline.errors.ConfigError` naming the dotted key.
"""
from __future__ import annotations

import difflib
import functools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from pipeline.config.urdf import changed_problem, is_robot_name, resolve_urdf, stored_urdf
from pipeline.config.values import (
    check_balance,
    check_choice,
    check_distinct_points,
    check_int,
    check_mapping,
    check_name,
    check_number,
    check_number_list,
    check_robot_list,
    check_system_mu,
    describe,
    join_key,
    merge_defaults,
)
from pipeline.errors import ConfigError, UnknownFrameError, UrdfError
from pipeline.mechanics.spatial.spec import (
    SPATIAL_POLICIES,
    SpatialCaseSpec,
    SpatialRobotSpec,
)
from pipeline.mechanics.spec import BALANCES, POLICIES, POLICY_BALANCE, TORQUE_NORMS

#: applied under every spatial system before validation (system values win)
SPATIAL_DEFAULTS = {
    "object": {"velocity": [0.0] * 6},
    "gravity": [0.0, 0.0, 0.0],
    "policy": "optimal_wrench",
    "torque_norm": "l2",
}
SPATIAL_SYSTEM_KEYS = ("space", "name", "object", "robots", "balance", "gravity", "policy",
                       "torque_norm", "mu")
#: planar options that a spatial system refuses with a note
PLANAR_ONLY_KEYS = ("class_b_pusher", "class_b_squeeze")
SPATIAL_OBJECT_KEYS = ("mass", "inertia", "velocity")
SPATIAL_ROBOT_KEYS = ("urdf", "urdf_sha256", "tip", "tip_offset", "base_rpy_deg", "q_deg",
                      "torque_limit", "contact")
SPATIAL_CONTACT_KEYS = ("point", "normal", "mu", "cone")
#: most edges of a pyramid cone
MAX_PYRAMID_K = 1000
#: an inertia matrix is symmetric when |I - I^T| <= this times max |I_jk|
SYMMETRY_TOL = 1e-9
#: a normal whose length is within this of 1 is kept as written (so that normalising is
#: idempotent: a spec's ``to_dict`` parses back to the same normal)
UNIT_TOL = 4 * 2.0 ** -52


# ---------------------------------------------------------------------------------- object

def _inertia(value: object, key: str, source: str | None) -> tuple[tuple[float, ...], ...]:
    """Three principal moments (> 0) or a symmetric positive definite 3 x 3 list (kg m^2,
    world axes) -> the 3 x 3 matrix as row tuples (a given matrix is symmetrised:
    (I + I^T) / 2)."""
    import numpy as np

    expected = ("three principal moments > 0 (kg m^2), or a 3x3 list: symmetric positive "
                "definite, world axes")
    if not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 3:
        raise ConfigError(key, f"got {describe(value)}", expected=expected, source=source,
                          got=value)
    if all(isinstance(v, Sequence) and not isinstance(v, str) for v in value):
        rows = [check_number_list(v, join_key(key, i), source=source, length=3,
                                  what=" (a row of the inertia matrix)")
                for i, v in enumerate(value)]
        m = np.array(rows)
        scale = float(np.max(np.abs(m)))
        if np.max(np.abs(m - m.T)) > SYMMETRY_TOL * scale:
            raise ConfigError(key, f"not symmetric: {rows}", expected=expected, source=source)
        m = 0.5 * m + 0.5 * m.T                 # (I + I^T) / 2 without overflow
        low = float(np.linalg.eigvalsh(m / scale)[0]) * scale if scale > 0 else 0.0
        if not low > 0.0:
            raise ConfigError(key, f"not positive definite (smallest eigenvalue {low:.6g})",
                              expected=expected, source=source)
        return tuple(tuple(float(x) for x in row) for row in m)
    moments = check_number_list(value, key, source=source, length=3, lower=0, strict=True,
                                what=" (principal moments > 0, kg m^2), or a 3x3 list")
    return tuple(tuple(moments[i] if i == j else 0.0 for j in range(3)) for i in range(3))


def _object(value: object, key: str, source: str | None):
    """Mass (> 0), inertia (3 x 3) and twist (6) at the mass centre."""
    obj = check_mapping(value, key, source=source, allowed=SPATIAL_OBJECT_KEYS,
                        required=SPATIAL_OBJECT_KEYS)
    mass = check_number(obj["mass"], join_key(key, "mass"), source=source, lower=0, strict=True)
    inertia = _inertia(obj["inertia"], join_key(key, "inertia"), source)
    velocity = check_number_list(obj["velocity"], join_key(key, "velocity"), source=source,
                                 length=6, what=" (vx, vy, vz, wx, wy, wz) in m/s and rad/s")
    return mass, inertia, velocity


# ---------------------------------------------------------------------------------- robots

@functools.lru_cache(maxsize=256)
def _chain(xml: str, tip: str):
    """The chain to ``tip`` (cached: a sweep plans many cases of one URDF)."""
    from pipeline.mechanics.spatial.arms import read_chain  # Pinocchio: only when needed

    return read_chain(xml, tip=tip)


def closest_first(name: str, names: Sequence[str]) -> list[str]:
    """``names`` sorted by similarity to ``name`` (difflib ratio, highest first; ties in
    their given order)."""
    ratio = {n: difflib.SequenceMatcher(None, name, n).ratio() for n in names}
    return sorted(names, key=lambda n: -ratio[n])


def _urdf(robot: Mapping, key: str, *, base_dir: Path | None, urdfs: Mapping[str, str] | None,
          source: str | None):
    """The robot's URDF: from ``urdfs`` (a dataset's texts) when it holds the robot's
    ``urdf_sha256``, else the named robot or the file; its sha256 must be ``urdf_sha256``."""
    ukey = join_key(key, "urdf")
    want = robot.get("urdf_sha256")
    try:
        urdf = stored_urdf(robot["urdf"], want, urdfs) if urdfs else None
        if urdf is None:
            urdf = resolve_urdf(robot["urdf"], base_dir=base_dir)
    except UrdfError as exc:
        hint = ""
        if urdfs is not None and isinstance(want, str) and isinstance(robot["urdf"], str) \
                and not is_robot_name(robot["urdf"]):
            hint = (f"; the dataset holds no text of sha256 {want} (a dataset of schema < 4 "
                    f"holds none: rebuild with pipeline.case_from_dict(json.loads(row.case), "
                    f"base_dir=the config file's folder))")
        raise ConfigError(ukey, f"{exc}{hint}", source=source) from None
    if "urdf_sha256" in robot and want != urdf.sha256:
        raise ConfigError(join_key(key, "urdf_sha256"),
                          changed_problem(urdf.ref, recorded=describe(want), found=urdf.sha256),
                          expected="the sha256 of the URDF file, or no key", source=source)
    return urdf


def _read_chain(xml: str, tip: object, key: str, *, urdf: str, source: str | None):
    tkey = join_key(key, "tip")
    if not isinstance(tip, str) or not tip:
        raise ConfigError(tkey, f"got {describe(tip)}", expected="the name of a frame of the "
                          "URDF", source=source, got=tip)
    try:
        return _chain(xml, tip)
    except UnknownFrameError as exc:
        raise ConfigError(tkey, f"the URDF {urdf!r} has no frame {tip!r}",
                          choices=closest_first(tip, exc.frames), source=source,
                          got=tip) from None
    except UrdfError as exc:
        raise ConfigError(join_key(key, "urdf"), f"{urdf!r}: {exc}", source=source) from None


def _torque_limit(robot: Mapping, key: str, chain, *, source: str | None) -> tuple[float, ...]:
    """The given limits (> 0, one per chain joint), else the URDF's effort limits."""
    n = len(chain.joints)
    lkey = join_key(key, "torque_limit")
    joints = ", ".join(chain.joints)
    if "torque_limit" in robot:
        return check_number_list(robot["torque_limit"], lkey, source=source, length=n,
                                 lower=0, strict=True,
                                 what=f" > 0 (N m), one per joint: {joints}")
    for name, effort in zip(chain.joints, chain.effort):
        if not (math.isfinite(effort) and effort > 0):
            raise ConfigError(lkey, f"not given, and the URDF {robot['urdf']!r} gives joint "
                              f"{name!r} no effort limit (effort {effort:g})",
                              expected=f"a list of {n} torque limits > 0 (N m), one per "
                                       f"joint: {joints}", source=source)
    return tuple(float(e) for e in chain.effort)


def _normal(value: object, key: str, source: str | None) -> tuple[float, float, float]:
    """A non-zero 3-vector -> the unit vector along it (kept as written when already unit
    within :data:`UNIT_TOL`)."""
    n = check_number_list(value, key, source=source, length=3,
                          what=" (the inward normal, any non-zero length)")
    length = math.hypot(*n)
    if length == 0.0:
        raise ConfigError(key, f"the zero vector {list(n)}", expected="a non-zero vector "
                          "(the inward contact normal; it is normalised)", source=source)
    if abs(length - 1.0) <= UNIT_TOL:
        return n  # type: ignore[return-value]
    return tuple(x / length for x in n)  # type: ignore[return-value]


def _cone(value: object, key: str, source: str | None) -> tuple[str, int]:
    """``circular`` -> ("circular", 0); ``{pyramid: K}`` -> ("pyramid", K), 3 <= K."""
    expected = f"circular, or {{pyramid: K}} with an integer 3 <= K <= {MAX_PYRAMID_K}"
    if value == "circular":
        return "circular", 0
    if isinstance(value, Mapping):
        check_mapping(value, key, source=source, allowed=("pyramid",), required=("pyramid",))
        k = check_int(value["pyramid"], join_key(key, "pyramid"), source=source, lower=3)
        if k > MAX_PYRAMID_K:
            raise ConfigError(join_key(key, "pyramid"), f"got {k}", expected=expected,
                              source=source, got=k)
        return "pyramid", k
    problem = f"got {describe(value)}"
    if value == "pyramid":
        problem += " (a pyramid needs its number of edges: {pyramid: 4})"
    raise ConfigError(key, problem, expected=expected, source=source)


def _contact(value: object, key: str, *, mu_given: bool, source: str | None) -> dict:
    required = ("point", "normal") if mu_given else ("point", "normal", "mu")
    contact = check_mapping(value, key, source=source, allowed=SPATIAL_CONTACT_KEYS,
                            required=required)
    point = check_number_list(contact["point"], join_key(key, "point"), source=source,
                              length=3, what=" (x, y, z) from the object's mass centre, m")
    cone, k = _cone(contact.get("cone", "circular"), join_key(key, "cone"), source)
    out = {"point": point, "normal": _normal(contact["normal"], join_key(key, "normal"), source),
           "cone": cone, "pyramid_k": k}
    if "mu" in contact:
        out["mu"] = check_number(contact["mu"], join_key(key, "mu"), source=source, lower=0)
    return out


def _robot(value: object, key: str, *, mu: float | None, base_dir: Path | None,
           urdfs: Mapping[str, str] | None, source: str | None) -> SpatialRobotSpec:
    """One spatial robot; ``mu`` (from the system-level list) overrides ``contact.mu``."""
    robot = check_mapping(value, key, source=source, allowed=SPATIAL_ROBOT_KEYS,
                          required=("urdf", "tip", "q_deg", "contact"))
    urdf = _urdf(robot, key, base_dir=base_dir, urdfs=urdfs, source=source)
    chain = _read_chain(urdf.xml, robot["tip"], key, urdf=urdf.ref, source=source)
    n = len(chain.joints)
    qkey = join_key(key, "q_deg")
    q = check_number_list(robot["q_deg"], qkey, source=source)
    if len(q) != n:
        raise ConfigError(qkey, f"has {len(q)} joint angles but the chain of {urdf.ref!r} to "
                          f"{robot['tip']!r} has {n} joints ({', '.join(chain.joints)})",
                          expected=f"a list of {n} numbers (deg, one per joint)",
                          source=source, got=robot["q_deg"])
    contact = _contact(robot["contact"], join_key(key, "contact"), mu_given=mu is not None,
                       source=source)
    if mu is not None:
        contact["mu"] = mu

    def vec3(name: str, what: str) -> tuple[float, ...]:
        return check_number_list(robot.get(name, [0.0, 0.0, 0.0]), join_key(key, name),
                                 source=source, length=3, what=what)

    return SpatialRobotSpec(
        urdf=urdf.ref, urdf_sha256=urdf.sha256, urdf_xml=urdf.xml, tip=robot["tip"], q_deg=q,
        torque_limit=_torque_limit(robot, key, chain, source=source),
        tip_offset=vec3("tip_offset", " (m, in the tip frame)"),  # type: ignore[arg-type]
        base_rpy_deg=vec3("base_rpy_deg", " (roll, pitch, yaw) in deg"),  # type: ignore[arg-type]
        **contact)


# ---------------------------------------------------------------------------------- entry

def _check_keys(d: Mapping, key: str, source: str | None) -> None:
    for k in d:
        if k in PLANAR_ONLY_KEYS:
            raise ConfigError(join_key(key, k), "an option of planar systems only (class_B), "
                              "not of a spatial system", choices=SPATIAL_SYSTEM_KEYS,
                              source=source)
    check_mapping(d, key, source=source, allowed=SPATIAL_SYSTEM_KEYS,
                  required=("robots", "object"))


def _policy(value: object, key: str, source: str | None) -> str:
    if isinstance(value, str) and value in POLICIES and value not in SPATIAL_POLICIES:
        raise ConfigError(key, f"policy {value} is defined for planar systems only",
                          choices=SPATIAL_POLICIES, source=source)
    return check_choice(value, key, SPATIAL_POLICIES, source=source)


def resolve_spatial_case(d: Mapping, *, source: str | None = None, key: str = "",
                         base_dir: Path | None = None,
                         urdfs: Mapping[str, str] | None = None) -> SpatialCaseSpec:
    """Validate one spatial system (see the module docstring) and return its spec.

    Args:
        d: the system in the YAML shape (``space: spatial``; :data:`SPATIAL_DEFAULTS` fill
            what is missing).
        source: file name for messages.
        key: dotted prefix of this system in the file (e.g. ``systems.two-pandas``).
        base_dir: the folder relative URDF paths are relative to (default: the working
            directory).
        urdfs: sha256 -> URDF text (a dataset's, :func:`pipeline.storage.stored_urdfs`):
            the text of each robot whose ``urdf_sha256`` it holds (checked against it).

    Raises:
        ConfigError: naming the dotted key, the bad value and what was expected.
    """
    _check_keys(d, key, source)
    full = merge_defaults(SPATIAL_DEFAULTS, d)
    mass, inertia, velocity = _object(full["object"], join_key(key, "object"), source)
    gravity = check_number_list(full["gravity"], join_key(key, "gravity"), source=source,
                                length=3, what=" (gx, gy, gz) in m/s^2")
    policy = _policy(full["policy"], join_key(key, "policy"), source)
    if "balance" in full:
        check_balance(full["balance"], join_key(key, "balance"), policy=policy,
                      policy_balance=POLICY_BALANCE, choices=BALANCES, source=source)
    rkey = join_key(key, "robots")
    robots = check_robot_list(full["robots"], rkey, source)
    mus = check_system_mu(full.get("mu"), join_key(key, "mu"), n_robots=len(robots),
                          source=source)
    specs = tuple(_robot(r, join_key(rkey, i), mu=None if mus is None else mus[i],
                         base_dir=base_dir, urdfs=urdfs, source=source)
                  for i, r in enumerate(robots))
    check_distinct_points([r.point for r in specs], key, source)
    return SpatialCaseSpec(
        robots=specs, object_mass=mass, object_inertia=inertia, policy=policy,
        torque_norm=check_choice(full["torque_norm"], join_key(key, "torque_norm"),
                                 TORQUE_NORMS, source=source),
        name=check_name(full.get("name", "system"), join_key(key, "name"), source),
        gravity=gravity, object_velocity=velocity)  # type: ignore[arg-type]
