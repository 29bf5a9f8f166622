"""Regions of force direction (docs/method.md section 6).

A region is a maximal arc of the force-direction angle theta (deg) on which the flags
(in C_1, in P_1, ..., in C_m, in P_m) are constant. Its label names the cones it lies in
("C1", "C2", "C1C2", ...), else the robots that can push ("P1", "P2", "P1P2", ...), else
"none". With two robots and opposed normals there are six regions; with the normals of the
paper's case III, eight.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.mechanics.contacts import Contact, boundary_angles_deg, in_cone, in_push

#: label of directions that need no contact force (ax = ay = 0 under force balance)
ZERO_FORCE = "zero"


@dataclass(frozen=True)
class RegionArc:
    """One region: force-direction angles [theta_start_deg, theta_end_deg), deg.

    theta_start_deg is in [0, 360); theta_end_deg > theta_start_deg and may exceed 360
    when the arc wraps past 0.
    """

    label: str
    theta_start_deg: float
    theta_end_deg: float
    cones: tuple[bool, ...]
    pushes: tuple[bool, ...]


def region_label(cones, pushes) -> str:
    """Label for one direction's flags (sequences of bools, one per robot)."""
    inside = [i + 1 for i, c in enumerate(cones) if c]
    if inside:
        return "".join(f"C{i}" for i in inside)
    pushers = [i + 1 for i, p in enumerate(pushes) if p]
    if pushers:
        return "".join(f"P{i}" for i in pushers)
    return "none"


def direction_flags(contacts: list[Contact], forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cone and push flags of object forces ``forces`` (N, 2): two bool arrays (N, m)."""
    cones = np.stack([in_cone(c, forces) for c in contacts], axis=-1)
    pushes = np.stack([in_push(c, forces) for c in contacts], axis=-1)
    return cones, pushes


def region_labels(contacts: list[Contact], forces: np.ndarray) -> np.ndarray:
    """Region label (object array of str, shape (N,)) of each object force (N, 2);
    ZERO_FORCE where the force vanishes."""
    cones, pushes = direction_flags(contacts, forces)
    m = len(contacts)
    # each distinct flag pattern is labelled once (at most 4^m patterns)
    code = (cones.astype(np.int64) @ (1 << np.arange(m))) * (1 << m) + pushes.astype(np.int64) @ (1 << np.arange(m))
    _, first, inv = np.unique(code, return_index=True, return_inverse=True)
    names = np.array([region_label(cones[i], pushes[i]) for i in first] + [""], dtype=object)
    labels = names[inv.reshape(-1)]
    labels[np.linalg.norm(forces, axis=-1) == 0] = ZERO_FORCE
    return labels


def region_boundaries_deg(contacts: list[Contact]) -> np.ndarray:
    """Sorted distinct angles in [0, 360) where some flag may change (deg)."""
    angles = np.sort(np.concatenate([boundary_angles_deg(c) for c in contacts]))
    keep = np.concatenate([[True], np.diff(angles) > 1e-9])
    angles = angles[keep]
    if len(angles) > 1 and angles[-1] - angles[0] > 360 - 1e-9:
        angles = angles[:-1]
    return angles


def region_arcs(contacts: list[Contact]) -> list[RegionArc]:
    """The maximal arcs of constant flags, in increasing start angle, covering 360 deg."""
    b = region_boundaries_deg(contacts)
    ends = np.append(b[1:], b[0] + 360.0)
    mids = np.deg2rad(0.5 * (b + ends))
    cones, pushes = direction_flags(contacts, np.column_stack([np.cos(mids), np.sin(mids)]))
    flags = [(tuple(map(bool, c)), tuple(map(bool, p))) for c, p in zip(cones, pushes)]
    arcs: list[list] = []
    for start, end, fl in zip(b, ends, flags):
        if arcs and arcs[-1][2] == fl:
            arcs[-1][1] = end
        else:
            arcs.append([start, end, fl])
    if len(arcs) > 1 and arcs[0][2] == arcs[-1][2]:
        first = arcs.pop(0)
        arcs[-1][1] = first[1] + 360.0
    out = []
    for start, end, (c, p) in arcs:
        s = float(np.mod(start, 360.0))
        out.append(RegionArc(region_label(c, p), s, float(s + (end - start)), c, p))
    return sorted(out, key=lambda a: a.theta_start_deg)
