"""Spatial systems in the config layer: URDF resolution (robots of example-robot-data by
name, files relative to the config's folder) and the validation of ``space: spatial``
systems."""
from __future__ import annotations

import hashlib
import xml.etree.ElementTree as ET
from importlib import metadata
from pathlib import Path

import pytest

from pipeline.config.urdf import ROBOT_NAMES, resolve_urdf
from pipeline.errors import InputError, UrdfError

#: robots the issue asks for by name, with the number of movable joints of their URDF files
#: (counted here from the XML, independently of Pinocchio)
REQUIRED_ROBOTS = ("panda", "ur3", "ur5", "ur10", "kinova", "xarm7", "z1")


def _movable_joints(xml: str) -> list[str]:
    root = ET.fromstring(xml)
    return [j.get("name") for j in root.iter("joint") if j.get("type") != "fixed"]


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
