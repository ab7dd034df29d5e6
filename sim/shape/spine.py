"""Spine shape classes, their weights and the torso map onto a robot (thesis 5.4.2-5.4.4).

The thesis spine has four 3-DOF joints: abdomen, chest, neck and head (its DOF indices 6-17:
abdomen X/Y/Z = 6/7/8, chest 9/10/11, head 12/13/14, neck 15/16/17; X bends in the sagittal
plane, Y twists, Z bends in the coronal plane, Fig 5.2). A shape class gives each X (or Z)
joint a weight; the joint's value is the class's weight times the plane's amplitude
(eqs 5.1-5.4), plus the abdomen X offset (eq 5.5) and the default posture's base values
(eqs 5.7-5.10). The transverse amplitude is spread evenly: every Y joint gets the same
weight. The collars have Y (forward/back) and Z (up/down) amplitudes, each aligned (both
shoulders move the same way) or opposed (5.4.4).

Reconstructed weights (Tables 5.1 and 5.2)
-------------------------------------------
The OCR of Tables 5.1-5.2 lost signs and leading decimal points ("Large S .15 1 12 1").
Every entry that kept its point is positive (Large C ".15 .15 .15 .1" bends every joint the
same way, as a C must); every entry that lost its point lost the two characters "-." together
("12" was "-.12", "1" was "-.1", "15" was "-.15"). Read that way the tables say exactly what
the text says of the classes:

- **C** classes bend every spinal joint (chest, neck, head) the same way.
- **S** classes reverse the bend along the spine.
- **Large** classes include the lower body: the abdomen, where the spine meets the pelvis,
  bends with the first curve of the letter (Large C: all four the same way; Large S: the
  abdomen one way, the whole spine above it the other).
- **Small** classes stay within the spine: Small C counter-rotates the abdomen (-.15) so the
  chest's base stays over the pelvis and the curl (.3 at the chest) is the spine's alone;
  Small S bends the abdomen and chest against each other (.15, -.2) and the neck and head
  back again, an S drawn by the spine.

Positive amplitudes bend forward (sagittal) and, in the coronal plane, to the character's
right (a positive rotation about the thesis's forward Z axis): the old man's ``SmallC
SagCentre 1.6`` hunches, the energetic ``SmallS SagCentre 1.4`` arches back with the chest out.

Every amplitude in the thesis's tables is on one scale (SagAmp 2.2-3.7, CorAmp 3.1, TranAmp
5.7 theta and -3.9 f(theta), collar amplitudes 0.9-2.6, the abdomen offset -0.7 and -2.4
in Tables 5.4, 5.6, 5.7, 9.2), so each is read through a weight of the class weights' size:

- transverse: 0.1 per thesis spine joint (AbY, ChestY, NeckY, HeadY: spread evenly), which
  turns the keen reach toward a target at theta by about theta itself;
- abdomen X offset (eq 5.5): 0.15 rad per unit, the Large classes' abdomen weight (read as
  radians, Table 5.7's -2.4i would bend the abdomen 137 degrees back);
- collars: 0.12 rad per unit, mapping the thesis's collar amplitudes (up to 2.6, Table 9.2)
  into a servo collar's +-0.35 rad.

Robot map
---------
Each thesis spine DOF is found on the robot through the robot config's ``thesis_dofs``
(aer_humanoid: abdomen_pitch = AbX, abdomen_yaw = AbY and ChestY, abdomen_roll = AbZ,
chest_pitch = ChestX, chest_roll = ChestZ, neck_pitch = NeckX, neck_yaw = NeckY and HeadY,
head_pitch = HeadX, head_roll = HeadZ and NeckZ). A robot joint standing for several thesis
DOFs gets the sum of their weights. A thesis DOF the robot lacks falls to the pelvis when it
is an abdomen or chest DOF (aer_small20's trunk is its pelvis, so the Large classes' lower
curve tilts the pelvis through the lower-body solver) and is dropped otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.skeleton import Skeleton

SPINE_CLASSES: Final = ("LargeS", "LargeC", "SmallS", "SmallC", "Straight")
COLLAR_STATES: Final = ("oppose", "align")

#: Table 5.1, sagittal weights of (AbX, ChestX, NeckX, HeadX), reconstructed (module doc)
SAGITTAL_WEIGHTS: Final[dict[str, tuple[float, float, float, float]]] = {
    "LargeS": (0.15, -0.10, -0.12, -0.10),
    "LargeC": (0.15, 0.15, 0.15, 0.10),
    "SmallS": (0.15, -0.20, 0.06, -0.10),
    "SmallC": (-0.15, 0.30, 0.15, 0.10),
    "Straight": (0.0, 0.0, 0.0, 0.0),
}
#: Table 5.2, coronal weights of (AbZ, ChestZ, NeckZ, HeadZ), reconstructed (module doc)
CORONAL_WEIGHTS: Final[dict[str, tuple[float, float, float, float]]] = {
    "LargeS": (0.08, -0.10, -0.12, -0.06),
    "LargeC": (0.15, 0.15, 0.12, 0.06),
    "SmallS": (0.15, -0.20, 0.12, 0.06),
    "SmallC": (-0.15, 0.30, 0.12, 0.06),
    "Straight": (0.0, 0.0, 0.0, 0.0),
}
#: transverse amplitude spread evenly: this weight on each of AbY, ChestY, NeckY, HeadY
TRANSVERSE_WEIGHT: Final = 0.10
#: collar angle per unit of collar amplitude, rad
COLLAR_WEIGHT_RAD: Final = 0.12
#: abdomen X angle per unit of the abdomen offset amplitude (eq 5.5), rad
ABX_WEIGHT_RAD: Final = 0.15

#: thesis skeleton DOF indices (Fig 1.2, reconstructed in docs/formats.md)
SAG_INDICES: Final = (6, 9, 15, 12)    # AbX, ChestX, NeckX, HeadX
TRAN_INDICES: Final = (7, 10, 16, 13)  # AbY, ChestY, NeckY, HeadY
COR_INDICES: Final = (8, 11, 17, 14)   # AbZ, ChestZ, NeckZ, HeadZ
#: thesis indices of the abdomen and chest: fall back to the pelvis when the robot lacks them
TRUNK_INDICES: Final = frozenset({6, 7, 8, 9, 10, 11})
#: collars: (Y index, Z index) per side
COLLAR_INDICES: Final = {"l": (18, 19), "r": (27, 28)}

#: the amplitude axes of the torso optimisation (5.4.4), in this order
AMPLITUDES: Final = ("SagAmp", "CorAmp", "TranAmp", "AbXAmp", "ColYAmp", "ColZAmp")
#: virtual pelvis "joints" the spine map may fall back to (lower-body solver inputs)
PELVIS_AXES: Final = ("pelvis_x", "pelvis_y", "pelvis_z")


@dataclass(frozen=True)
class TorsoMap:
    """Linear map from the amplitude vector to torso joint angles for one set of states.

    ``joints`` are robot DOF names; ``matrix[j, k]`` is the angle (rad) of joint j per unit
    of amplitude k (:data:`AMPLITUDES` order); ``pelvis`` (3, 6) maps amplitudes to the
    pelvis orientation offsets (X, Y, Z rad) for thesis DOFs the robot lacks.
    """

    joints: tuple[str, ...]
    matrix: FloatArray
    pelvis: FloatArray

    def angles(self, amplitudes: FloatArray) -> FloatArray:
        """Joint angles (rad), shape (len(joints),), for amplitudes (6,)."""
        out: FloatArray = self.matrix @ amplitudes
        return out

    def active_axes(self) -> tuple[int, ...]:
        """Amplitude axes that move any joint (the others are left out of the search)."""
        used = (np.abs(self.matrix).sum(axis=0) + np.abs(self.pelvis).sum(axis=0)) > 0
        return tuple(int(k) for k in np.flatnonzero(used))


def _joint_of(skeleton: Skeleton, index: int) -> str | None:
    names = skeleton.thesis_index_map.get(index, ())
    return names[0] if names else None


def torso_joints(skeleton: Skeleton) -> tuple[str, ...]:
    """Robot joints the torso solver sets: spine (all planes) and collars, DOF order."""
    wanted: set[str] = set()
    for idx in (*SAG_INDICES, *TRAN_INDICES, *COR_INDICES,
                *COLLAR_INDICES["l"], *COLLAR_INDICES["r"]):
        j = _joint_of(skeleton, idx)
        if j is not None:
            wanted.add(j)
    return tuple(n for n in skeleton.dof_names if n in wanted)


def torso_map(skeleton: Skeleton, sag_class: str, cor_class: str, col_y_state: str,
              col_z_state: str) -> TorsoMap:
    """The amplitude-to-angle map for these states on this robot (module doc)."""
    for name, value, choices in (("SagClass", sag_class, SPINE_CLASSES),
                                 ("CorClass", cor_class, SPINE_CLASSES),
                                 ("ColYState", col_y_state, COLLAR_STATES),
                                 ("ColZState", col_z_state, COLLAR_STATES)):
        if value not in choices:
            raise ValueError(f"{name} = {value!r}: expected one of {choices}")
    joints = torso_joints(skeleton)
    row = {j: i for i, j in enumerate(joints)}
    mat = np.zeros((len(joints), len(AMPLITUDES)))
    pelvis = np.zeros((3, len(AMPLITUDES)))

    def put(index: int, amp: int, weight: float, pelvis_axis: int) -> None:
        j = _joint_of(skeleton, index)
        if j is not None:
            mat[row[j], amp] += weight
        elif index in TRUNK_INDICES:
            pelvis[pelvis_axis, amp] += weight

    for idx, w in zip(SAG_INDICES, SAGITTAL_WEIGHTS[sag_class], strict=True):
        put(idx, 0, w, 0)
    for idx, w in zip(COR_INDICES, CORONAL_WEIGHTS[cor_class], strict=True):
        put(idx, 1, w, 2)
    for idx in TRAN_INDICES:
        put(idx, 2, TRANSVERSE_WEIGHT, 1)
    put(SAG_INDICES[0], 3, ABX_WEIGHT_RAD, 0)  # eq 5.5: the abdomen X offset
    for side, sign in (("l", 1.0), ("r", -1.0)):
        y_idx, z_idx = COLLAR_INDICES[side]
        # Robot collars (no mirroring): yaw + swings the left shoulder back and the right
        # one forward; roll + lifts the left shoulder and drops the right one. Positive
        # amplitudes move the shoulders forward (Y) and up (Z); opposed: the left one that
        # way and the right one the other.
        fwd = -sign if col_y_state == "align" else -1.0
        up = sign if col_z_state == "align" else 1.0
        put(y_idx, 4, fwd * COLLAR_WEIGHT_RAD, -1)
        put(z_idx, 5, up * COLLAR_WEIGHT_RAD, -1)
    return TorsoMap(joints, mat, pelvis)


__all__ = [
    "ABX_WEIGHT_RAD", "AMPLITUDES", "COLLAR_STATES", "COLLAR_WEIGHT_RAD", "CORONAL_WEIGHTS",
    "PELVIS_AXES", "SAGITTAL_WEIGHTS", "SPINE_CLASSES", "TRANSVERSE_WEIGHT", "TorsoMap",
    "torso_joints", "torso_map",
]
