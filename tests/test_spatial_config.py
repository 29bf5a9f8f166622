"""Spatial systems in the config layer: URDF resolution (robots of example-robot-data by
name, files relative to the config's folder) and the validation of ``space: spatial``
systems."""
from __future__ import annotations

import hashlib
import json
import math
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
import spatial_config_systems as SS

from pipeline.config import case_id, load_sweep, parse_sweep, resolve_case
from pipeline.config.plan import Samples
from pipeline.config.urdf import ROBOT_NAMES, resolve_urdf
from pipeline.config.yaml_io import parse_yaml
from pipeline.errors import ConfigError, InputError, UrdfError
from pipeline.mechanics.spatial.spec import SpatialCaseSpec
from pipeline.mechanics.spec import CaseSpec

#: robots the issue asks for by name, with the number of movable joints of their URDF files
#: (counted here from the XML, independently of Pinocchio)
REQUIRED_ROBOTS = ("panda", "ur3", "ur5", "ur10", "kinova", "xarm7", "z1")


def _movable_joints(xml: str) -> list[str]:
    root = ET.fromstring(xml)
    return [j.get("name") for j in root.findall("joint") if j.get("type") != "fixed"]


@pytest.mark.parametrize("name", REQUIRED_ROBOTS)
def test_named_robot_is_a_file_of_the_installed_package(name):
    src = resolve_urdf(name)
    dist = metadata.distribution("example-robot-data")
    package_files = [Path(str(dist.locate_file(f))) for f in dist.files
                     if str(f).endswith(".urdf")]
    matching = [p for p in package_files if p.read_bytes() == src.xml.encode()]
    assert matching, f"{name}: the text is not one of the package's files"
    assert src.ref == name
    assert src.sha256 == hashlib.sha256(src.xml.encode()).hexdigest()
    root = ET.fromstring(src.xml)
    assert root.tag == "robot"
    assert len(_movable_joints(src.xml)) >= 6


def test_names_cover_the_issue():
    assert set(REQUIRED_ROBOTS) <= set(ROBOT_NAMES)


def test_urdf_path_relative_to_base_dir(tmp_path):
    xml = '<robot name="r"><link name="a"/></robot>\n'
    (tmp_path / "arms").mkdir()
    (tmp_path / "arms" / "r.urdf").write_text(xml)
    src = resolve_urdf("arms/r.urdf", base_dir=tmp_path)
    assert src.xml == xml and src.ref == "arms/r.urdf"
    assert src.sha256 == hashlib.sha256(xml.encode()).hexdigest()
    with pytest.raises(UrdfError, match="no such file"):
        resolve_urdf("arms/r.urdf", base_dir=tmp_path / "elsewhere")


@pytest.mark.parametrize(("ref", "near"), [("pandaa", "panda"), ("Panda", "panda"),
                                           ("ur5.urdf", "ur5"), ("xarm", "xarm7")])
def test_unknown_robot_lists_names_with_did_you_mean(ref, near):
    with pytest.raises(UrdfError) as info:
        resolve_urdf(ref)
    msg = str(info.value)
    assert isinstance(info.value, InputError)
    assert all(n in msg for n in REQUIRED_ROBOTS)
    assert f"did you mean '{near}'?" in msg


@pytest.mark.parametrize("ref", ["", None, 3])
def test_bad_reference(ref):
    with pytest.raises(UrdfError, match="valid robot names"):
        resolve_urdf(ref)


# ---------------------------------------------------------------------------------- systems

PANDA_EFFORTS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)   # the Panda's datasheet limits


def set_path(d: dict, path: str, value) -> dict:
    """``d`` with the dotted ``path`` set to ``value`` (``...`` deletes the key)."""
    node = d
    parts = path.split(".")
    for p in parts[:-1]:
        node = node[int(p)] if isinstance(node, list) else node[p]
    last = int(parts[-1]) if isinstance(node, list) else parts[-1]
    if value is ...:
        del node[last]
    else:
        node[last] = value
    return d


def xml_efforts(xml: str, joints) -> list[float]:
    root = ET.fromstring(xml)
    by_name = {j.get("name"): j for j in root.findall("joint")}   # not transmissions' joints
    return [float(by_name[j].find("limit").get("effort")) for j in joints]


def test_spatial_system_resolves_with_defaults():
    spec = resolve_case(SS.two_arm3_dict())
    assert isinstance(spec, SpatialCaseSpec) and spec.space == "spatial"
    assert spec.policy == "optimal_wrench" and spec.torque_norm == "l2"
    assert spec.object_velocity == (0.0,) * 6 and spec.gravity == (0.0, 0.0, -9.81)
    assert np.array_equal(spec.object_inertia, np.diag(SS.BOX_INERTIA))
    r0, r1 = spec.robots
    assert r0.torque_limit == SS.ARM3_EFFORTS
    assert r0.urdf_xml == SS.ARM3.read_text()
    assert r0.urdf_sha256 == hashlib.sha256(SS.ARM3.read_bytes()).hexdigest()
    assert r0.tip_offset == (0.0, 0.0, 0.0) and r1.base_rpy_deg == (0.0, 0.0, 180.0)
    assert (r0.cone, r0.pyramid_k) == ("circular", 0)


def test_panda_defaults_are_the_urdf_effort_limits():
    spec = resolve_case(SS.two_pandas_dict())
    r = spec.robots[0]
    joints = [f"panda_joint{i}" for i in range(1, 8)]
    assert r.torque_limit == PANDA_EFFORTS == tuple(xml_efforts(r.urdf_xml, joints))
    assert len(r.q_deg) == 7


def test_kinova_chain_counts_continuous_joints_once():
    """Kinova's chain has 6 joints (3 continuous: nq = 9 but one angle each)."""
    src = resolve_urdf("kinova")
    root = ET.fromstring(src.xml)
    kinds = {j.get("name"): j.get("type") for j in root.findall("joint")}
    chain = [f"j2s6s200_joint_{i}" for i in range(1, 7)]
    assert sum(kinds[j] == "continuous" for j in chain) == 3
    robot = SS.panda_robot(-0.15, urdf="kinova", tip="j2s6s200_end_effector",
                           q_deg=[0, 180, 90, 0, 60, 0])
    robot.pop("tip_offset")
    d = SS.two_pandas_dict()
    d["robots"][0] = robot
    spec = resolve_case(d)
    assert spec.robots[0].torque_limit == tuple(xml_efforts(src.xml, chain))
    set_path(d, "robots.0.q_deg", [0] * 9)
    with pytest.raises(ConfigError, match="has 9 joint angles but the chain .* has 6 joints"):
        resolve_case(d)


def test_normal_is_normalised_and_inertia_matrix_accepted():
    inertia = [[0.02, 0.001, 0.0], [0.001, 0.03, -0.002], [0.0, -0.002, 0.025]]
    d = set_path(SS.two_arm3_dict(), "robots.0.contact.normal", [3.0, 4.0, 0.0])
    set_path(d, "object.inertia", inertia)
    set_path(d, "robots.1.contact.cone", {"pyramid": 4})
    spec = resolve_case(d)
    assert np.allclose(spec.robots[0].normal, [0.6, 0.8, 0.0], rtol=0, atol=1e-15)
    assert math.isclose(np.linalg.norm(spec.robots[0].normal), 1.0, abs_tol=1e-15)
    assert np.array_equal(spec.object_inertia, inertia)
    assert (spec.robots[1].cone, spec.robots[1].pyramid_k) == ("pyramid", 4)


def test_round_trip_through_to_dict_and_json():
    d = set_path(SS.two_arm3_dict(mu=[0.3, 0.7], policy="min_squeeze", torque_norm="linf"),
                 "robots.0.contact.normal", [1.0, 1.0, 1.0])
    set_path(d, "robots.1.contact.cone", {"pyramid": 5})
    set_path(d, "object.velocity", [0.1, 0, 0, 0, 0, 0.5])
    spec = resolve_case(d)
    text = json.dumps(spec.to_dict())
    assert "<robot" not in text and str(SS.URDF_DIR) not in text.replace(str(SS.ARM3), "")
    again = resolve_case(json.loads(text))
    assert again == spec
    assert case_id(again, Samples()) == case_id(spec, Samples())
    assert [r.mu for r in spec.robots] == [0.3, 0.7]


def test_case_id_names_the_urdf_by_its_content(tmp_path):
    """Two files with the same text at two paths: the ids differ only by the path as written;
    the same path with other text: another id (the sha256)."""
    a = tmp_path / "a.urdf"
    a.write_text(SS.ARM3.read_text())
    d = SS.two_arm3_dict()
    for r in d["robots"]:
        r["urdf"] = "a.urdf"
    spec = resolve_case(d, base_dir=tmp_path)
    assert "a.urdf" in json.dumps(spec.to_dict()) and str(tmp_path) not in json.dumps(spec.to_dict())
    before = case_id(spec, Samples())
    a.write_text(SS.ARM3.read_text().replace('effort="20"', 'effort="21"'))
    other = resolve_case(d, base_dir=tmp_path)
    assert other.robots[0].torque_limit[2] == 21.0
    assert case_id(other, Samples()) != before
    with pytest.raises(ConfigError, match="changed since this case was written"):
        resolve_case(spec.to_dict(), base_dir=tmp_path)    # the old sha256


def test_planar_systems_are_unchanged():
    """``space: planar`` is the default: the same spec and the same dict (no space key)."""
    import systems as S

    plain = resolve_case(S.case_I_dict())
    assert resolve_case({**S.case_I_dict(), "space": "planar"}) == plain
    assert isinstance(plain, CaseSpec) and plain.space == "planar"
    assert "space" not in plain.to_dict()
    with pytest.raises(ConfigError, match="gravity: has 3 entries; expected a list of 2"):
        resolve_case({**S.case_I_dict(), "gravity": [0, 0, -9.81]})
    with pytest.raises(ConfigError, match="robots.0.urdf: unknown key"):
        resolve_case(set_path(S.case_I_dict(), "robots.0.urdf", "panda"))


#: (path, value, key named, texts in the message); ``...`` deletes the key
BAD = [
    ("space", "spatail", "space", ["valid choices: planar, spatial", "did you mean 'spatial'"]),
    ("gravity", [0, -9.81], "gravity", ["has 2 entries", "3 numbers"]),
    ("object.velocity", [0, 0, 0], "object.velocity", ["has 3 entries", "6 numbers"]),
    ("object.inertia", 0.1, "object.inertia", ["three principal moments", "3x3"]),
    ("object.inertia", [0.1, -0.1, 0.1], "object.inertia.1", ["> 0", "got -0.1"]),
    ("object.inertia", [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]], "object.inertia",
     ["not symmetric"]),
    ("object.inertia", [[1, 2, 0], [2, 1, 0], [0, 0, 1]], "object.inertia",
     ["not positive definite", "smallest eigenvalue -1"]),
    ("object.mass", 0, "object.mass", ["> 0"]),
    ("object.mas", 1.0, "object.mas", ["unknown key", "did you mean 'mass'"]),
    ("object.inertia", ..., "object.inertia", ["missing required key"]),
    ("policy", "class_B", "policy", ["planar systems only",
                                     "optimal_force, optimal_wrench, min_squeeze"]),
    ("policy", "class_C", "policy", ["planar systems only", "optimal_wrench"]),
    ("policy", "optimal_forse", "policy", ["did you mean 'optimal_force'"]),
    ("torque_norm", "l3", "torque_norm", ["l2, l2_per_robot, linf"]),
    ("balance", "force", "balance", ["policy optimal_wrench uses wrench balance"]),
    ("class_b_pusher", "1", "class_b_pusher", ["planar systems only"]),
    ("mu", [0.5], "mu", ["has 1 entries", "one friction coefficient"]),
    ("robots", [SS.arm3_robot(0.1)], "robots", ["fewer than two robots"]),
    ("robots.0.tipp", "tool", "robots.0.tipp", ["unknown key", "did you mean 'tip'"]),
    ("robots.0.urdf", "pand", "robots.0.urdf", ["unknown robot 'pand'",
                                                "did you mean 'panda'", "ur10", "xarm7"]),
    ("robots.0.urdf", "no/such.urdf", "robots.0.urdf", ["no such file", "panda, ur3"]),
    ("robots.0.tip", "tol", "robots.0.tip", ["has no frame 'tol'", "did you mean 'tool'",
                                             "valid choices: tool"]),
    ("robots.0.q_deg", [0, 0], "robots.0.q_deg",
     ["has 2 joint angles", "3 joints (joint1, joint2, joint3)"]),
    ("robots.0.q_deg", [0, "a", 0], "robots.0.q_deg.1", ["a finite number"]),
    ("robots.0.torque_limit", [1, 2], "robots.0.torque_limit",
     ["has 2 entries", "3 numbers", "joint1, joint2, joint3"]),
    ("robots.0.torque_limit", [1, 0, 2], "robots.0.torque_limit.1", ["> 0"]),
    ("robots.0.urdf", str(SS.URDF_DIR / "arm3_zero_effort.urdf"), "robots.0.torque_limit",
     ["not given", "joint 'joint2' no effort limit"]),
    ("robots.0.urdf", str(SS.URDF_DIR / "arm3_continuous.urdf"), "robots.0.torque_limit",
     ["joint 'joint3' no effort limit"]),
    ("robots.0.tip_offset", [0, 0], "robots.0.tip_offset", ["3 numbers"]),
    ("robots.0.base_rpy_deg", [0, 0, "x"], "robots.0.base_rpy_deg.2", ["a finite number"]),
    ("robots.0.contact.normal", [0, 0, 0], "robots.0.contact.normal",
     ["the zero vector", "non-zero"]),
    ("robots.0.contact.normal", [1, 0], "robots.0.contact.normal", ["3 numbers"]),
    ("robots.0.contact.point", [1, 0], "robots.0.contact.point", ["3 numbers"]),
    ("robots.0.contact.normal_deg", 0, "robots.0.contact.normal_deg",
     ["unknown key", "did you mean 'normal'"]),
    ("robots.0.contact.mu", -0.1, "robots.0.contact.mu", [">= 0"]),
    ("robots.0.contact.mu", ..., "robots.0.contact.mu", ["missing required key"]),
    ("robots.0.contact.cone", "square", "robots.0.contact.cone",
     ["circular, or {pyramid: K}"]),
    ("robots.0.contact.cone", "pyramid", "robots.0.contact.cone", ["{pyramid: 4}"]),
    ("robots.0.contact.cone", {"pyramid": 2}, "robots.0.contact.cone.pyramid",
     ["an integer >= 3"]),
    ("robots.0.contact.cone", {"pyramid": 4.5}, "robots.0.contact.cone.pyramid",
     ["an integer >= 3"]),
    ("robots.0.contact.cone", {"pyramid": True}, "robots.0.contact.cone.pyramid",
     ["an integer >= 3"]),
    ("robots.0.contact.cone", {"pyramid": 10**6}, "robots.0.contact.cone.pyramid",
     ["K <= 1000"]),
    ("robots.0.contact.cone", {"pyramd": 4}, "robots.0.contact.cone.pyramd",
     ["did you mean 'pyramid'"]),
    ("robots.1.contact.point", [-0.15, 0.0, 0.0], "robots.1.contact.point",
     ["coincides with robots.0.contact.point"]),
    ("robots.0.urdf_sha256", "0" * 64, "robots.0.urdf_sha256", ["changed since"]),
]


@pytest.mark.parametrize(("path", "value", "key", "texts"), BAD,
                         ids=[f"{p}={v!r}"[:60] for p, v, _, _ in BAD])
def test_bad_spatial_system_names_file_key_and_choices(path, value, key, texts):
    d = set_path(SS.two_arm3_dict(), path, value)
    with pytest.raises(ConfigError) as info:
        resolve_case(d, source="f.yaml", key="systems.s")
    msg = str(info.value)
    assert msg.startswith(f"f.yaml: systems.s.{key}: "), msg
    for text in texts:
        assert text in msg, msg


def test_unknown_tip_lists_the_frames_closest_first():
    d = set_path(SS.two_pandas_dict(), "robots.0.tip", "panda_hnd")
    with pytest.raises(ConfigError) as info:
        resolve_case(d)
    msg = str(info.value)
    frames = msg.split("valid choices: ")[1].split(" (did you mean")[0].split(", ")
    root = ET.fromstring(resolve_urdf("panda").xml)
    names = {e.get("name") for tag in ("link", "joint") for e in root.iter(tag)}
    assert names <= set(frames)                         # every link and joint frame listed
    assert frames[0] == "panda_hand" and "did you mean 'panda_hand'?" in msg
    assert frames.index("panda_hand") < frames.index("panda_link0")


# ---------------------------------------------------------------------------------- sweeps

def test_sweep_of_options_and_dotted_paths():
    system = SS.two_arm3_dict()
    system["sweep"] = {"robots.0.contact.point.2": [0.0, 0.01]}
    text = SS.sweep_yaml({"s": system}, sweep={
        "mu": [[0.5, 0.5], [0.3, 0.6]], "policy": ["optimal_force", "min_squeeze"],
        "torque_norm": ["l2", "linf"], "robots.0.q_deg.2": [45.0, 75.0],
        "object.mass": [0.5, 2.0], "gravity.2": [-9.81, -3.0]})
    cfg = parse_sweep(parse_yaml(text, source="s.yaml"), source="s.yaml", text=text)
    assert len(cfg.cases) == 2 ** 7
    for c in cfg.cases:
        spec, v = c.spec, c.axis_values
        assert spec.policy == v["policy"] and spec.torque_norm == v["torque_norm"]
        assert spec.robots[0].q_deg == (0.0, 30.0, v["robots.0.q_deg.2"])
        assert spec.object_mass == v["object.mass"]
        assert spec.gravity == (0.0, 0.0, v["gravity.2"])
        assert spec.robots[0].point == (-0.15, 0.0, v["robots.0.contact.point.2"])
        # the system-level mu overrides contact.mu, as for planar systems
        assert [r.mu for r in spec.robots] == v["mu"]
    assert len({c.case_id for c in cfg.cases}) == len(cfg.cases)


def test_swept_contact_mu_without_system_mu():
    system = SS.two_arm3_dict()
    text = SS.sweep_yaml({"s": system}, sweep={"robots.1.contact.mu": [0.2, 0.4],
                                               "robots.0.contact.normal.1": [0.0, 1.0]})
    cfg = parse_sweep(parse_yaml(text, source="s.yaml"), source="s.yaml", text=text)
    got = [([r.mu for r in c.spec.robots], c.spec.robots[0].normal) for c in cfg.cases]
    h = 1 / math.sqrt(2)
    assert got == [([0.5, 0.2], (1.0, 0.0, 0.0)), ([0.5, 0.2], (h, h, 0.0)),
                   ([0.5, 0.4], (1.0, 0.0, 0.0)), ([0.5, 0.4], (h, h, 0.0))]


def test_bad_swept_value_names_the_case():
    system = SS.two_arm3_dict()
    text = SS.sweep_yaml({"s": system}, sweep={"policy": ["optimal_force", "class_B"]})
    with pytest.raises(ConfigError) as info:
        parse_sweep(parse_yaml(text, source="s.yaml"), source="s.yaml", text=text)
    msg = str(info.value)
    assert "systems.s.policy: policy class_B is defined for planar systems only" in msg
    assert 'policy="class_B"' in msg


def test_path_into_a_spatial_system_that_is_not_written():
    text = SS.sweep_yaml({"s": SS.two_arm3_dict()}, sweep={"robots.0.tip_offset.2": [0.1]})
    with pytest.raises(ConfigError, match="path into nothing .* 'tip_offset' is not a key"):
        parse_sweep(parse_yaml(text, source="s.yaml"), source="s.yaml", text=text)


def test_planar_and_spatial_systems_in_one_file(tmp_path):
    import systems as S

    text = SS.sweep_yaml({"planar": S.case_I_dict(), "box": SS.two_arm3_dict()},
                         sweep={"torque_norm": ["l2", "linf"]})
    cfg = parse_sweep(parse_yaml(text, source="s.yaml"), source="s.yaml", text=text)
    spaces = [c.spec.space for c in cfg.cases]
    assert spaces == ["planar", "planar", "spatial", "spatial"]


def test_urdf_paths_are_relative_to_the_config_file(tmp_path, monkeypatch):
    (tmp_path / "cfg" / "arms").mkdir(parents=True)
    (tmp_path / "cfg" / "arms" / "a.urdf").write_text(SS.ARM3.read_text())
    d = SS.two_arm3_dict()
    for r in d["robots"]:
        r["urdf"] = "arms/a.urdf"
    (tmp_path / "cfg" / "s.yaml").write_text(SS.sweep_yaml({"s": d}))
    monkeypatch.chdir(tmp_path)                 # not the config's folder
    cfg = load_sweep("cfg/s.yaml")
    assert cfg.cases[0].spec.robots[0].urdf == "arms/a.urdf"
    assert cfg.cases[0].spec.robots[0].urdf_xml == SS.ARM3.read_text()
    assert "tmp" not in json.dumps(cfg.cases[0].spec.to_dict())
    with pytest.raises(ConfigError, match="robots.0.urdf: .*no such file"):
        parse_sweep(parse_yaml((tmp_path / "cfg" / "s.yaml").read_text(), source="s.yaml"),
                    source="s.yaml")            # no base_dir: the working directory


def test_case_from_dict_builds_a_spatial_case(tmp_path):
    """``pipeline.case_from_dict`` takes a spatial system (relative URDF paths from
    ``base_dir``) and gives the mechanics' spatial case of the same spec."""
    import pipeline
    from pipeline.mechanics.spatial.case import SpatialCase

    case = pipeline.case_from_dict(SS.two_arm3_dict())
    assert isinstance(case, SpatialCase) and case.spec == resolve_case(SS.two_arm3_dict())
    (tmp_path / "a.urdf").write_text(SS.ARM3.read_text())
    d = SS.two_arm3_dict()
    d["robots"][1]["urdf"] = "a.urdf"
    again = pipeline.case_from_dict(d, base_dir=tmp_path)
    assert again.spec.robots[1].urdf_xml == SS.ARM3.read_text()
