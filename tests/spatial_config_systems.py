"""Spatial systems in the YAML/dict shape for config, storage and sweep tests: two or three
arms around a box, built from the test URDFs in ``tests/urdf`` or from example-robot-data."""
from __future__ import annotations

import copy
from pathlib import Path

import yaml

URDF_DIR = Path(__file__).resolve().parent / "urdf"
#: a three-joint arm (joints z, y, y; efforts 40, 40, 20 N m; tip frame ``tool``)
ARM3 = URDF_DIR / "arm3.urdf"
ARM3_EFFORTS = (40.0, 40.0, 20.0)
#: a box of 1 kg, 0.3 x 0.2 x 0.1 m: principal moments m (b^2 + c^2) / 12, ...
BOX_MASS = 1.0
BOX_INERTIA = [BOX_MASS * (0.2**2 + 0.1**2) / 12, BOX_MASS * (0.3**2 + 0.1**2) / 12,
               BOX_MASS * (0.3**2 + 0.2**2) / 12]


def arm3_robot(x: float, *, mu: float = 0.5, cone: object = "circular", **extra) -> dict:
    """A test arm pushing on the box face at ``x`` (inward normal towards the centre)."""
    robot = {"urdf": str(ARM3), "tip": "tool", "q_deg": [0.0, 30.0, 60.0],
             "contact": {"point": [x, 0.0, 0.0], "normal": [-1.0 if x > 0 else 1.0, 0.0, 0.0],
                         "mu": mu, "cone": cone}}
    robot.update(extra)
    return robot


def two_arm3_dict(**extra) -> dict:
    """Two test arms squeezing the box along x, with gravity along -z."""
    d = {"space": "spatial", "name": "two-arms", "gravity": [0.0, 0.0, -9.81],
         "object": {"mass": BOX_MASS, "inertia": list(BOX_INERTIA)},
         "robots": [arm3_robot(-0.15), arm3_robot(0.15, base_rpy_deg=[0.0, 0.0, 180.0])]}
    d.update(copy.deepcopy(extra))
    return d


def panda_robot(x: float, *, mu: float = 0.5, **extra) -> dict:
    robot = {"urdf": "panda", "tip": "panda_link8", "tip_offset": [0.0, 0.0, 0.1],
             "q_deg": [0.0, -20.0, 0.0, -130.0, 0.0, 110.0, 45.0],
             "contact": {"point": [x, 0.0, 0.0], "normal": [-1.0 if x > 0 else 1.0, 0.0, 0.0],
                         "mu": mu}}
    robot.update(extra)
    return robot


def two_pandas_dict(**extra) -> dict:
    d = {"space": "spatial", "name": "two-pandas", "gravity": [0.0, 0.0, -9.81],
         "object": {"mass": BOX_MASS, "inertia": list(BOX_INERTIA)},
         "robots": [panda_robot(-0.15), panda_robot(0.15, base_rpy_deg=[0.0, 0.0, 180.0])]}
    d.update(copy.deepcopy(extra))
    return d


def sweep_yaml(systems: dict, *, name: str = "spatial-test", sweep: dict | None = None,
               samples: dict | None = None, batch_size: int = 2) -> str:
    """A sweep file holding ``systems`` (name -> system dict; a system's own ``name`` is
    left out: in a sweep file the key names it)."""
    systems = {key: {k: v for k, v in d.items() if k != "name"} for key, d in systems.items()}
    doc = {"name": name, "samples": samples or {"planar": 8, "spatial": 0, "sections": 0},
           "parallel": {"workers": 1, "batch_size": batch_size}, "systems": systems}
    if sweep:
        doc["sweep"] = sweep
    return yaml.safe_dump(doc, sort_keys=False)
