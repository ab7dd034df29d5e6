"""The roles of the thesis skeleton an imported robot's joints are mapped onto (thesis 1.6.2, 7.2).

The project's DOF names (``r_shoulder_pitch``, ``l_knee_pitch``, ...) are the roles: every
action, sketch, posture, shape set and live mapping addresses them. The reference list is the
shipped ``aer_humanoid`` robot, the full thesis skeleton with its segments, zones, thesis axes,
thesis DOF indices and limits; an imported joint takes its role's entry from there.

A robot that lacks a role (no spine, no wrist, one nod joint) hands the role's thesis DOF
indices to the nearest substitute (:data:`SUBSTITUTES`), or the role is reported missing.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from typing import Final

from aer_robot.skeleton import load_toml, robots_dir

#: the robot whose joints define the roles
REFERENCE_ROBOT: Final = "aer_humanoid"

#: missing role -> the roles that stand in for it, nearest first (thesis 5.2: the spine's and
#: neck's bends are shared by the neighbouring joints of the same axis)
SUBSTITUTES: Final[dict[str, tuple[str, ...]]] = {
    "neck_pitch": ("head_pitch",),
    "head_pitch": ("neck_pitch",),
    "head_roll": (),
    "chest_pitch": ("abdomen_pitch",),
    "chest_roll": ("abdomen_roll",),
    "abdomen_pitch": ("chest_pitch",),
    "abdomen_roll": ("chest_roll",),
    "abdomen_yaw": ("neck_yaw",),
    "l_collar_yaw": ("l_shoulder_yaw",), "r_collar_yaw": ("r_shoulder_yaw",),
    "l_collar_roll": ("l_shoulder_roll",), "r_collar_roll": ("r_shoulder_roll",),
    "l_shoulder_yaw": ("l_forearm_yaw",), "r_shoulder_yaw": ("r_forearm_yaw",),
    "l_forearm_yaw": ("l_shoulder_yaw",), "r_forearm_yaw": ("r_shoulder_yaw",),
}

#: the sites the rehearsal and the shape solver expect (sim/shape/body.py, sim/sim_model.py)
SITES: Final = ("l_foot", "r_foot", "l_hand", "r_hand", "l_shoulder", "r_shoulder",
                "head_gaze", "torso")


@dataclass(frozen=True)
class Role:
    """One DOF of the thesis skeleton as the reference robot declares it."""

    name: str
    segment: str
    zone: str
    side: str
    thesis_axis: str
    thesis_dofs: tuple[int, ...]
    lower_rad: float
    upper_rad: float


@cache
def roles() -> dict[str, Role]:
    """Every role by name, in the reference robot's order."""
    data, _ = load_toml(robots_dir() / f"{REFERENCE_ROBOT}.toml")
    out: dict[str, Role] = {}
    for j in data["joint"]:
        out[j["name"]] = Role(
            name=j["name"], segment=j["segment"], zone=j["zone"], side=j.get("side", ""),
            thesis_axis=j.get("thesis_axis", ""), thesis_dofs=tuple(j.get("thesis_dofs", [])),
            lower_rad=float(j["lower_rad"]), upper_rad=float(j["upper_rad"]))
    return out


@cache
def segment_parents() -> dict[str, str]:
    """The reference robot's segment hierarchy (segment -> parent, "" at the root)."""
    data, _ = load_toml(robots_dir() / f"{REFERENCE_ROBOT}.toml")
    return {str(k): str(v) for k, v in data["segments"].items()}


def present_segments(role_names: set[str]) -> dict[str, str]:
    """The segments of the given roles (plus the root), each parented to its nearest present
    ancestor of the reference hierarchy (a robot without a spine hangs its neck and shoulders
    off the pelvis)."""
    parents = segment_parents()
    used = {roles()[r].segment for r in role_names} | {"pelvis"}
    out: dict[str, str] = {}
    for seg in parents:
        if seg not in used:
            continue
        p = parents[seg]
        while p and p not in used:
            p = parents[p]
        out[seg] = p
    return out


def substituted_thesis_dofs(role_names: set[str]) -> tuple[dict[str, tuple[int, ...]],
                                                            list[str]]:
    """Per present role its thesis DOF indices including those of the missing roles it stands
    in for; and the missing roles no present one stands in for."""
    table = roles()
    dofs = {r: list(table[r].thesis_dofs) for r in role_names}
    unserved: list[str] = []
    for name, role in table.items():
        if name in role_names:
            continue
        sub = next((s for s in SUBSTITUTES.get(name, ()) if s in role_names), None)
        if sub is None:
            unserved.append(name)
            continue
        for idx in role.thesis_dofs:
            if idx not in dofs[sub]:
                dofs[sub].append(idx)
    return {r: tuple(sorted(v)) for r, v in dofs.items()}, unserved


__all__ = ["REFERENCE_ROBOT", "SITES", "SUBSTITUTES", "Role", "present_segments", "roles",
           "segment_parents", "substituted_thesis_dofs"]
