"""Spatial serial arms from URDF text (docs/method.md, spatial systems).

:func:`read_chain` reads which joints carry a tip frame (for the config layer's checks and
defaults). The arm of a spatial robot is that chain; every other joint is locked at 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from pipeline.errors import UnknownFrameError, UrdfError


@dataclass(frozen=True)
class Chain:
    """The joints that move a tip frame.

    Attributes:
        joints: names of the joints carrying the tip frame, base to tip (movable only).
        effort: the URDF effort limit of each (N m); nan where the URDF gives none (or inf).
        continuous: whether each is a continuous (unbounded revolute) joint, whose
            configuration is (cos q, sin q).
        frames: every frame name of the model.
    """

    joints: tuple[str, ...]
    effort: tuple[float, ...]
    continuous: tuple[bool, ...]
    frames: tuple[str, ...]


def build_model(urdf_xml: str) -> pin.Model:
    """Pinocchio model of a URDF text (fixed base; meshes are not read).

    Raises:
        UrdfError: if the text is not a URDF Pinocchio can read.
    """
    try:
        return pin.buildModelFromXML(urdf_xml)
    except (ValueError, RuntimeError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UrdfError(f"the URDF does not parse: {first}") from None


def chain_joint_ids(model: pin.Model, tip: str) -> tuple[int, list[int]]:
    """(tip frame id, ids of the joints carrying it, base to tip, universe excluded).

    Raises:
        UnknownFrameError: if ``tip`` is not a frame of the model.
        UrdfError: if a chain joint has more than one degree of freedom (floating,
            planar or spherical joints are not arm joints).
    """
    frames = tuple(f.name for f in model.frames)
    if not model.existFrame(tip):
        raise UnknownFrameError(tip, frames)
    fid = model.getFrameId(tip)
    ids = [j for j in model.supports[model.frames[fid].parentJoint] if j != 0]
    for j in ids:
        if model.joints[j].nv != 1:
            raise UrdfError(f"joint '{model.names[j]}' on the chain to '{tip}' has "
                            f"{model.joints[j].nv} degrees of freedom; expected revolute, "
                            f"continuous or prismatic joints")
    return fid, ids


def read_chain(urdf_xml: str, *, tip: str) -> Chain:
    """The chain of joints carrying frame ``tip`` in a URDF text.

    Raises:
        UrdfError: if the XML does not parse (or a chain joint is not one-degree-of-freedom).
        UnknownFrameError: if ``tip`` is not a frame (attributes ``tip``, ``frames``).
    """
    model = build_model(urdf_xml)
    _, ids = chain_joint_ids(model, tip)
    effort = []
    for j in ids:
        e = float(model.effortLimit[model.joints[j].idx_v])
        effort.append(e if np.isfinite(e) else float("nan"))
    return Chain(joints=tuple(model.names[j] for j in ids), effort=tuple(effort),
                 continuous=tuple(model.joints[j].nq == 2 for j in ids),
                 frames=tuple(f.name for f in model.frames))
