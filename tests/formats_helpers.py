"""Thesis texts and helpers shared by the text-parser tests (tests/test_formats_*.py).

The sketch and posture texts are the thesis's own Tables 9.1-9.6 and the CalcPose example
of 9.2 (Table 9.3 and 9.6 re-split into lines where the OCR ran them into the prose).
"""

from __future__ import annotations

import dataclasses

import pytest

from aer_robot.errors import InputError
from aer_robot.formats.ast import Token

# --------------------------------------------------------------------------- thesis data

TABLE_9_1 = """\
#Scale duration (increase it)
SetDuration {*} REL 1.8
#Scale hold time (increase it)
SetHoldTime {*} REL 3
#adjust shape settings
SetCharShapeParam {*} 1 load oldMan.shp
#flatten the transition functions
SetTransitionFunction {*} AVG 0 0 0 0
#reduce extent
VaryExtent {*} 0.8
#add a normal succession
VarySuccession {*} normal 0.01
#reduce neck y rotations
SetDOFAngle {* * * 16} REL 0.5
#add some shake to the right forearm
SetShake {* * * 33} ABS 0.017 7
#add some shake to the left forearms
SetShake {* * * 24} ABS 0.017 7
"""

TABLE_9_2 = """\
#add a slight bend to the arms
RArmLen .9
LArmLen .9
#create a hunch in the spine
SagClass SmallC
SagCentre 1.6
#create a forward and downward hunch with the collar bones
ColYCentre 1
ColZCentre -2.6
#arms should hang down when not in use
ArmsVertical true
#add some bend to the knees
rKnee .5
lKnee .5
"""

TABLE_9_3 = """\
#increase the speed of movements
SetDuration {*} REL .8

#almost eliminate the hold time between movements
SetHoldTime {*} REL .02

#specify a default posture
SetCharShapeParam {*} 1 load energetic.shp

#warp motion envelope to start more quickly
#this could also be done with a tension edit
SetTransitionFunction {*} AVG 0 0 3 0

#increase the extent of actions
VaryExtent {*} 1.3
"""

TABLE_9_4 = """\
#slightly shorten the arms
RArmLen .95
LArmLen .95
#keep the arms out from the character's side (slight asymmetry)
#angle of arm relative to side
RArmAngle 10
LArmAngle 10
LArmAngle 6.5
#arch backwards in the sagittal plane
SagClass SmallS
SagCentre 1.4
#raise the shoulders and pull them back
ColYCentre -.9
ColZCentre 1
#arms should hang down when not in use
ArmsVertical true
"""

TABLE_9_5 = """\
#increase the duration
SetDuration {*} REL 1.3
#increase the hold time by a factor of 5
SetHoldTime {*} REL 5
#set the default posture
SetCharShapeParam {*} 1 load dejected.shp
#apply a slight forward succession
VarySuccession {*} normal 0.1
#reduce the extent of actions
VaryExtent {*} 0.9
#decrease shoulder tension during each movement
SetTensionValues {* * * 20-22, 29-31} ABS 400 100
#scale damping to match tension
SetDamping {* * * 20-22, 29-31} ABS 10
#decrease tension for abdomen and chest joints in the spine
SetTensionValues {* * * 6-11} ABS 800 500
#scale damping appropriately
SetDamping {* * * 6-11} ABS 60
#decrease tension for neck and head joints in the spine
SetTensionValues {* * * 12-17} ABS 100 50
#scale damping appropriately
SetDamping {* * * 12-17} ABS 8
#decrease tension in the collar bones
SetTensionValues {* * * 18-19, 27-28} ABS 200 60
#set an appropriate damping
SetDamping {* * * 18-19, 27-28} ABS 8
#decrease forearm tension
SetTensionValues {* * * 23-24, 32-33} ABS 400 200
#set appropriate damping
SetDamping {* * * 23-24, 32-33} ABS 30
#decrease hand tension
SetTensionValues {* * * 25-26, 34-35} ABS 10 1
#set appropriate damping
SetDamping {* * * 25-26, 34-35} ABS .5
"""

TABLE_9_6 = """\
#arch the character to the right in the coronal plane
CorClass LargeC
CorCentre .4
#arch the character forward in the sagittal plane
SagClass LargeC
SagCentre 1.
#adjust the arms so they hang close to the character's side given the torso position
#angle of arm relative to side
RArmAngle 4

LArmAngle -3

#hunch the shoulders down
ColZCentre -1

#arms should hang down when not in use
ArmsVertical true
"""

# 9.2: the ReachForObject pose, wrapped in its action.
REACH_FOR_OBJECT = """\
<Action> ReachForObject
<Pose>
Time transition 1
Time hold 0.1
2DHermite 1 0 1 0
<dof2> Right_Hand_z
DesiredAngle -.3
</dof>

<CalcPose>
SetReach beautyLine -.5 -.3 -.9 .8
</CalcPose>

</Pose>
</Action>
"""

BRIEF_ACTION = """\
<Action> wave            # the action's name follows the tag
SetTension ABS 3 3       # property lines at action level
<Cycle> 2                # optional repetition count
<Pose>
SetDuration ABS 0.8
Time transition 0.8      # a thesis alias form
2DHermite 1 0 1 0
<dof> r_shoulder_roll
SetDOFValue ABS -1.2
</dof>
dof r_elbow_pitch -1.5   # one-line DOF entry
<CalcPose>
SetReach beautyLine -.5 -.3 -.9 .8
</CalcPose>
</Pose>
</Cycle>
</Action>
"""

BRIEF_SCENE = """\
robot aer_humanoid             # at most once
actions actions/               # a directory or file relative to the scene file
sketch old_man                 # a name or path
edits refine.edits             # repeatable
object cup 0.30 -0.20 0.90     # name x y z in metres
shove torso 0 40 0 at 3.0 for 0.2   # body, force x y z (N), start (s), duration (s)
set duration_scale 1.0         # free-form settings
track arms                     # a script track
  0.0 wave                     # start_s action_name
  3.0 beckon as beckon1        # optional instance alias
track head
  0.5 nod
"""


def texts(tokens: tuple[Token, ...]) -> list[str]:
    return [t.text for t in tokens]


def shape(obj: object) -> object:
    """``obj`` without locations and line texts, for round-trip comparisons."""
    if isinstance(obj, Token):
        return obj.text
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return tuple(shape(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                     if f.name not in ("loc", "line_text"))
    if isinstance(obj, (tuple, list)):
        return tuple(shape(x) for x in obj)
    if isinstance(obj, dict):
        return tuple((k, shape(v)) for k, v in obj.items())
    return obj


def error(parse: object, text: str, path: str = "f.txt") -> InputError:
    assert callable(parse)
    with pytest.raises(InputError) as info:
        parse(text, path)
    err = info.value
    assert err.location.path == path
    return err


def at(err: InputError, line: int, column: int) -> None:
    assert (err.location.line, err.location.column) == (line, column), str(err)
