"""Golden examples and error cases of the text parsers (aer_robot.formats).

The sketch and posture texts are the thesis's own Tables 9.1-9.6 and the CalcPose example
of 9.2 (Table 9.3 and 9.6 re-split into lines where the OCR ran them into the prose).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from aer_robot.errors import InputError
from aer_robot.formats import (
    format_actions,
    format_posture,
    format_property_lines,
    format_scene,
    parse_actions,
    parse_posture,
    parse_property_lines,
    parse_scene,
    read_actions,
    read_posture,
    read_property_lines,
    read_scene,
)
from aer_robot.formats.ast import ActionNode, PropertyCall, Token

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


# --------------------------------------------------------------------------- property lines


class TestPropertyLines:
    def test_table_9_1_old_man(self) -> None:
        calls = parse_property_lines(TABLE_9_1, "old_man.sketch")
        assert [c.name.text for c in calls] == [
            "SetDuration", "SetHoldTime", "SetCharShapeParam", "SetTransitionFunction",
            "VaryExtent", "VarySuccession", "SetDOFAngle", "SetShake", "SetShake"]
        assert all(c.pattern is not None for c in calls)
        assert calls[0].pattern is not None and calls[0].pattern.text == "{*}"
        assert texts(calls[0].args) == ["REL", "1.8"]
        assert texts(calls[2].args) == ["1", "load", "oldMan.shp"]
        assert texts(calls[3].args) == ["AVG", "0", "0", "0", "0"]
        assert texts(calls[5].args) == ["normal", "0.01"]
        shake = calls[7]
        assert shake.pattern is not None and shake.pattern.text == "{* * * 33}"
        assert (shake.pattern.loc.line, shake.pattern.loc.column) == (16, 10)
        assert texts(shake.args) == ["ABS", "0.017", "7"]
        assert shake.args[2].loc.column == 31
        assert shake.line_text == "SetShake {* * * 33} ABS 0.017 7"
        assert calls[0].loc == calls[0].name.loc
        assert (calls[0].loc.path, calls[0].loc.line, calls[0].loc.column) == (
            "old_man.sketch", 2, 1)

    def test_table_9_3_energetic(self) -> None:
        calls = parse_property_lines(TABLE_9_3, "energetic.sketch")
        assert [(c.name.text, c.loc.line) for c in calls] == [
            ("SetDuration", 2), ("SetHoldTime", 5), ("SetCharShapeParam", 8),
            ("SetTransitionFunction", 12), ("VaryExtent", 15)]
        assert texts(calls[0].args) == ["REL", ".8"]
        assert texts(calls[3].args) == ["AVG", "0", "0", "3", "0"]

    def test_table_9_5_dejected_patterns_with_spaces_and_commas(self) -> None:
        calls = parse_property_lines(TABLE_9_5, "dejected.sketch")
        assert len(calls) == 17
        tension = calls[5]
        assert tension.name.text == "SetTensionValues"
        assert tension.pattern is not None
        assert tension.pattern.text == "{* * * 20-22, 29-31}"
        assert tension.pattern.loc.column == 18
        assert texts(tension.args) == ["ABS", "400", "100"]
        assert tension.args[0].loc.column == 39
        assert texts(calls[-1].args) == ["ABS", ".5"]
        patterns = [c.pattern.text for c in calls[5:] if c.pattern]
        assert "{* * * 18-19, 27-28}" in patterns

    def test_unbraced_label_fields_of_8_1_1(self) -> None:
        calls = parse_property_lines(
            "SetDuration Wave 0 1 ABS 4\nSetDuration Wave 0 1 ABS 2\n"
            "SetDuration Wave 0 1 REL 1.5\n", "timing.edits")
        assert [c.pattern.text if c.pattern else None for c in calls] == ["{Wave 0 1}"] * 3
        first = calls[0]
        assert first.pattern is not None
        assert (first.pattern.loc.line, first.pattern.loc.column) == (1, 13)
        assert texts(first.args) == ["ABS", "4"]
        assert texts(calls[2].args) == ["REL", "1.5"]
        assert first.line_text == "SetDuration Wave 0 1 ABS 4"

    @pytest.mark.parametrize(("line", "args"), [
        ("SetTransitionFunction AVG 0 0 0 0", ["AVG", "0", "0", "0", "0"]),
        ("VarySuccession normal 0.01", ["normal", "0.01"]),
        ("SetDuration abs 2", ["abs", "2"]),  # merge keywords are case-sensitive
        ("Flag", []),
    ])
    def test_no_pattern(self, line: str, args: list[str]) -> None:
        (call,) = parse_property_lines(line, "e.edits")
        assert call.pattern is None
        assert texts(call.args) == args

    def test_merge_keyword_splits_at_first_occurrence(self) -> None:
        (call,) = parse_property_lines("SetX wave 2 REL ABS 3", "e")
        assert call.pattern is not None and call.pattern.text == "{wave 2}"
        assert texts(call.args) == ["REL", "ABS", "3"]

    def test_comments_and_lexical_rules(self) -> None:
        text = ("\ufeff  # header\n\n\tSetDuration {*} REL 1.8   # slower\r\n"
                "SetX {*}#glued comment\n"
                "SetY {* # not a comment} a#b\n"
                "SetZ{*}ABS .9 -.3 1. 4\n")
        calls = parse_property_lines(text, "e")
        assert [c.name.text for c in calls] == ["SetDuration", "SetX", "SetY", "SetZ"]
        assert calls[0].loc.column == 2 and calls[0].loc.line == 3
        assert calls[0].line_text == "SetDuration {*} REL 1.8"
        assert calls[1].args == ()
        assert calls[2].pattern is not None
        assert calls[2].pattern.text == "{* # not a comment}"
        assert texts(calls[2].args) == ["a#b"]
        assert texts(calls[3].args) == ["ABS", ".9", "-.3", "1.", "4"]

    def test_pattern_after_arguments_is_an_error(self) -> None:
        err = error(parse_property_lines, "SetY a#b {* # x}")
        at(err, 1, 10)
        assert "label pattern after arguments" in err.found

    def test_2dhermite_is_the_one_digit_name(self) -> None:
        (call,) = parse_property_lines("2DHermite 1 0 1 0", "e")
        assert call.name.text == "2DHermite"
        err = error(parse_property_lines, "\n3DHermite 1 0 1 0")
        at(err, 2, 1)
        assert "'3DHermite'" in err.found

    @pytest.mark.parametrize(("text", "line", "col", "found", "expected"), [
        ("SetShake {* * * 33 ABS 0.017 7", 1, 10, "unclosed label pattern", "'}'"),
        ("# c\nSetShake * * * 33} ABS", 2, 18, "stray '}'", "'{'"),
        ("SetShake {* {1} }", 1, 13, "'{' inside the label pattern", "'}'"),
        ("Set-Duration {*} REL 2", 1, 1, "'Set-Duration'", "property name"),
        ("  Sét {*} REL 2", 1, 3, "'Sét'", "letters, digits and _"),
        ("{*} SetDuration REL 2", 1, 1, "label pattern '{*}'", "property name before"),
        ("SetDuration {*} {*} REL 2", 1, 17, "second label pattern", "at most one"),
        ("SetDuration REL {*} 2", 1, 17, "label pattern after arguments", "right after"),
        ("<Pose>", 1, 1, "'<Pose>'", "property name"),
    ])
    def test_errors(self, text: str, line: int, col: int, found: str, expected: str) -> None:
        err = error(parse_property_lines, text, "x.edits")
        at(err, line, col)
        assert found in err.found
        assert expected in err.expected
        assert str(err).startswith(f"x.edits:{line}:{col}: found ")

    def test_round_trip(self) -> None:
        for text in (TABLE_9_1, TABLE_9_3, TABLE_9_5, "SetDuration Wave 0 1 ABS 4\n"):
            calls = parse_property_lines(text, "a")
            again = parse_property_lines(format_property_lines(calls), "b")
            assert shape(again) == shape(calls)


# --------------------------------------------------------------------------- actions


class TestActions:
    def test_full_example(self) -> None:
        (action,) = parse_actions(BRIEF_ACTION, "wave.action")
        assert action.name == "wave"
        assert (action.loc.line, action.loc.column) == (1, 1)
        assert [c.name.text for c in action.properties] == ["SetTension"]
        assert texts(action.properties[0].args) == ["ABS", "3", "3"]
        (cycle,) = action.cycles
        assert cycle.repetitions == 2 and cycle.loc.line == 3
        (pose,) = cycle.poses
        assert [c.name.text for c in pose.properties] == ["SetDuration", "Time", "2DHermite"]
        assert texts(pose.properties[1].args) == ["transition", "0.8"]
        assert [d.dof.text for d in pose.dofs] == ["r_shoulder_roll", "r_elbow_pitch"]
        block, short = pose.dofs
        assert block.loc.line == 8 and block.dof.loc.column == 7
        assert [c.name.text for c in block.properties] == ["SetDOFValue"]
        (call,) = short.properties
        assert call.name.text == "SetDOFValue" and call.pattern is None
        assert texts(call.args) == ["ABS", "-1.5"]
        assert (call.name.loc.line, call.name.loc.column) == (11, 1)
        assert (short.dof.loc.line, short.dof.loc.column) == (11, 5)
        assert (call.args[1].loc.line, call.args[1].loc.column) == (11, 19)
        assert call.line_text == "dof r_elbow_pitch -1.5"
        assert pose.calc is not None and pose.calc.loc.line == 12
        (reach,) = pose.calc.properties
        assert texts(reach.args) == ["beautyLine", "-.5", "-.3", "-.9", ".8"]

    def test_thesis_9_2_reach_for_object(self) -> None:
        (action,) = parse_actions(REACH_FOR_OBJECT, "reach.action")
        assert action.name == "ReachForObject"
        (cycle,) = action.cycles
        assert cycle.repetitions == 1 and cycle.properties == ()
        (pose,) = cycle.poses
        assert [(c.name.text, texts(c.args)) for c in pose.properties] == [
            ("Time", ["transition", "1"]), ("Time", ["hold", "0.1"]),
            ("2DHermite", ["1", "0", "1", "0"])]
        (dof,) = pose.dofs
        assert dof.dof.text == "Right_Hand_z"
        assert [(c.name.text, texts(c.args)) for c in dof.properties] == [
            ("DesiredAngle", ["-.3"])]
        assert pose.calc is not None
        assert pose.calc.properties[0].name.text == "SetReach"

    def test_bare_poses_form_implicit_cycles_in_order(self) -> None:
        text = """<Action> a
<Pose>
P 1
</Pose>
<Cycle> 3
<Pose>
P 2
</Pose>
</Cycle>
<Pose>
P 3
</Pose>
SetTension ABS 1 1
<Pose>
P 4
</Pose>
<Cycle>
<Pose>
P 5
</Pose>
</Cycle>
<Pose>
P 6
</Pose>
</Action>
"""
        (action,) = parse_actions(text, "a")
        got = [(c.repetitions, [p.properties[0].args[0].text for p in c.poses])
               for c in action.cycles]
        assert got == [(1, ["1"]), (3, ["2"]), (1, ["3", "4"]), (1, ["5"]), (1, ["6"])]
        assert action.cycles[0].loc.line == 2  # an implicit cycle sits at its first pose
        assert [c.name.text for c in action.properties] == ["SetTension"]

    def test_only_bare_poses(self) -> None:
        text = "<Action> nod\n<Pose>\n</Pose>\n<Pose>\n</Pose>\n</Action>\n"
        (action,) = parse_actions(text, "a")
        (cycle,) = action.cycles
        assert cycle.repetitions == 1 and len(cycle.poses) == 2

    def test_several_actions_case_insensitive_tags_and_dofn(self) -> None:
        text = """<action> one
<POSE>
<dof12> neck_y
SetDOFValue REL .5
</DOF3>
dof r_elbow REL .5
DOF l_elbow ABS .2
<calcpose>
</CALCPOSE>
</pose>
</ACTION>
# a second action
<Action> two
<Cycle> 10
<Pose>
</Pose>
</Cycle>
</Action>
"""
        one, two = parse_actions(text, "a")
        assert (one.name, two.name) == ("one", "two")
        pose = one.cycles[0].poses[0]
        assert [d.dof.text for d in pose.dofs] == ["neck_y", "r_elbow", "l_elbow"]
        assert texts(pose.dofs[1].properties[0].args) == ["REL", ".5"]
        assert pose.dofs[1].properties[0].args[0].loc.column == 13
        assert pose.calc is not None and pose.calc.properties == ()
        assert two.cycles[0].repetitions == 10 and two.loc.line == 13

    def test_cycle_counts(self) -> None:
        text = "<Action> a\n<Cycle> 0002\n<Pose>\n</Pose>\n</Cycle>\n</Action>"
        assert parse_actions(text, "a")[0].cycles[0].repetitions == 2
        text = text.replace("0002", "1000000")
        assert parse_actions(text, "a")[0].cycles[0].repetitions == 1_000_000
        err = error(parse_actions, text.replace("1000000", "1000001"))
        assert "from 1 to 1000000" in err.expected

    def test_empty_file(self) -> None:
        assert parse_actions("", "a") == []
        assert parse_actions("# nothing\n\n", "a") == []

    @pytest.mark.parametrize(("text", "line", "col", "found", "expected"), [
        # mismatched and missing closing tags name the open tag and where it opened
        ("<Action> a\n<Cycle>\n<Pose>\n</Pose>\n</Pose>\n", 5, 1,
         "'</Pose>' closing a <Cycle> (opened at line 2)", "'</Cycle>'"),
        ("<Action> a\n<Pose>\n</Action>\n", 3, 1,
         "'</Action>' closing a <Pose> (opened at line 2)", "'</Pose>'"),
        ("<Action> a\n<Pose>\n<dof2> x\n</Pose>", 4, 1,
         "closing a <dof> (opened at line 3)", "'</dof>'"),
        ("<Action> a\n<Pose>\nP 1  # c\n", 3, 4,
         "end of the file inside the <Pose> (opened at line 2)", "'</Pose>'"),
        ("<Action> a\n<Pose>\n</Pose>\n", 3, 8,
         "end of the file inside the <Action> (opened at line 1)", "'</Action>'"),
        ("</Pose>\n", 1, 1, "'</Pose>' with no open tag", "'<Action> NAME'"),
        ("<Action> a\n<Pose>\n</Pose>\n</Action> b\n", 4, 11, "'b' after", "end of the line"),
        # things in the wrong place
        ("# c\nSetTension ABS 1 1\n", 2, 1, "property line 'SetTension' outside any action",
         "'<Action> NAME'"),
        ("<Action> a\n<Cycle>\n<dof> x\n", 3, 1, "'<dof>' outside a <Pose>", "<Pose>"),
        ("<Action> a\ndof x 1\n", 2, 1, "one-line DOF entry 'dof' outside a <Pose>", "<Pose>"),
        ("<Action> a\n<CalcPose>\n", 2, 1, "'<CalcPose>' outside a <Pose>", "<Pose>"),
        ("<Pose>\n", 1, 1, "'<Pose>' outside any action", "'<Action> NAME'"),
        ("<Action> a\n<Action> b\n", 2, 1, "'<Action>' inside the <Action> (opened at line 1)",
         "'</Action>' first"),
        ("<Action> a\n<Cycle>\n<Cycle>\n", 3, 1, "inside the <Cycle> (opened at line 2)",
         "'</Cycle>' first"),
        ("<Action> a\n<Pose>\n<dof> x\n<dof> y\n", 4, 1, "inside the <dof> (opened at line 3)",
         "'</dof>' first"),
        ("<Action> a\n<Pose>\n<CalcPose>\ndof x 1\n", 4, 1,
         "inside the <CalcPose> (opened at line 3)", "'</CalcPose>' first"),
        ("<Action> a\n<Pose>\n<CalcPose>\n</CalcPose>\n<CalcPose>\n", 5, 1,
         "a second '<CalcPose>' in the <Pose> (opened at line 2) (the first is at line 3)",
         "at most one <CalcPose>"),
        ("<Action> a\nSetX ABS 1 <Pose>\n", 2, 12, "tag '<Pose>' after 'SetX'",
         "start of its own line"),
        # names
        ("<Action>\n", 1, 1, "an action with no name", "an action name"),
        ("<Action> # wave\n", 1, 1, "an action with no name", "an action name"),
        ("<Action> {wave}\n", 1, 10, "action name '{wave}'", "letters, digits"),
        ("<Action> a b\n", 1, 12, "'b' after", "end of the line"),
        ("<Action> a\n<Pose>\n</Pose>\n</Action>\n\n<Action>   a\n", 6, 12,
         "a second action named 'a' (the first is at line 1)", "unique action name"),
        ("<Action> a\n<Pose>\n<dof>\n", 3, 1, "a DOF entry with no name", "a DOF name"),
        ("<Action> a\n<Pose>\n<dof> {x}\n", 3, 7, "DOF name '{x}'", "DOF or signal name"),
        ("<Action> a\n<Pose>\n  dof\n", 3, 3, "a DOF entry with no name", "dof NAME"),
        ("<Action> a\n<Pose>\ndof elbow\n", 3, 10, "end of the line after DOF 'elbow'",
         "a value"),
        ("<Action> a\n<Pose>\ndof elbow 1 2\n", 3, 13, "'2' after the value", "end of the line"),
        ("<Action> a\n<Pose>\ndof elbow ABS 1 2\n", 3, 17, "'2' after", "end of the line"),
        # empty things and counts
        ("<Action> a\nSetTension ABS 1 1\n</Action>\n", 3, 1,
         "'</Action>' closing the empty action 'a'", "at least one <Pose>"),
        ("<Action> a\n<Cycle>\n</Cycle>\n", 3, 1, "closing a <Cycle> with no poses",
         "at least one <Pose>"),
        ("<Action> a\n<Cycle> 2.5\n", 2, 9, "cycle count '2.5'", "whole number"),
        ("<Action> a\n<Cycle> two\n", 2, 9, "cycle count 'two'", "whole number"),
        ("<Action> a\n<Cycle> 0\n", 2, 9, "cycle count '0'", "from 1 to"),
        ("<Action> a\n<Cycle> 0002\n<Pose>\n</Pose>\n</Cycle>\n\n", 5, 9,
         "end of the file inside the <Action>", "'</Action>'"),
        ("<Action> a\n<Cycle> -1\n", 2, 9, "cycle count '-1'", "whole number"),
        ("<Action> a\n<Cycle> 99999999999999999999\n", 2, 9, "cycle count", "whole number"),
        ("<Action> a\n<Cycle> 2 3\n", 2, 11, "'3' after", "end of the line"),
        # tags
        ("<Acton> a\n", 1, 1, "unknown tag '<Acton>'", "<Action>"),
        ("<Action> a\n<Pose>\n</Pse>\n", 3, 1, "unknown tag '</Pse>'", "<Pose>"),
        ("<Action>a\n", 1, 1, "unknown tag '<Action>a'", "<Action>"),
    ])
    def test_errors(self, text: str, line: int, col: int, found: str, expected: str) -> None:
        err = error(parse_actions, text, "a.action")
        at(err, line, col)
        assert found in err.found
        assert expected in err.expected

    def test_unknown_tag_suggests(self) -> None:
        err = error(parse_actions, "<Action> a\n<Pose>\n</Pse>\n")
        assert err.suggestion == "</Pose>"
        assert "did you mean '</Pose>'?" in str(err)
        assert error(parse_actions, "<calcpos>\n").suggestion == "<CalcPose>"

    def test_property_line_errors_come_from_the_shared_grammar(self) -> None:
        err = error(parse_actions, "<Action> a\n<Pose>\nSetX {* * ABS 1\n")
        at(err, 3, 6)
        assert "unclosed label pattern" in err.found

    def test_round_trip(self) -> None:
        for text in (BRIEF_ACTION, REACH_FOR_OBJECT):
            actions = parse_actions(text, "a")
            formatted = format_actions(actions)
            assert shape(parse_actions(formatted, "b")) == shape(actions)
            assert isinstance(actions[0], ActionNode)


# --------------------------------------------------------------------------- scenes


class TestScene:
    def test_full_example(self) -> None:
        scene = parse_scene(BRIEF_SCENE, "demo.scene")
        assert scene.path == "demo.scene"
        assert scene.robot is not None and scene.robot.text == "aer_humanoid"
        assert (scene.robot.loc.line, scene.robot.loc.column) == (1, 7)
        assert texts(scene.action_paths) == ["actions/"]
        assert texts(scene.sketches) == ["old_man"]
        assert texts(scene.edits) == ["refine.edits"]
        (cup,) = scene.objects
        assert cup.name == "cup" and cup.position_m == (0.30, -0.20, 0.90)
        (shove,) = scene.shoves
        assert shove.body == "torso" and shove.force_n == (0.0, 40.0, 0.0)
        assert (shove.start_s, shove.duration_s) == (3.0, 0.2)
        assert scene.settings["duration_scale"].text == "1.0"
        arms, head = scene.tracks
        assert arms.name == "arms" and arms.loc.line == 8
        assert [(e.start_s, e.action.text, e.alias) for e in arms.entries] == [
            (0.0, "wave", None), (3.0, "beckon", "beckon1")]
        assert (arms.entries[1].loc.line, arms.entries[1].loc.column) == (10, 3)
        assert (arms.entries[1].action.loc.column) == 7
        assert [(e.start_s, e.action.text) for e in head.entries] == [(0.5, "nod")]

    def test_repeatable_and_multi_path_lines(self) -> None:
        scene = parse_scene(
            "actions a/ b.action\nactions c/\nsketch old_man ./mine.sketch\nsketch energetic\n"
            "edits one.edits\nedits two.edits three.edits\n", "s")
        assert texts(scene.action_paths) == ["a/", "b.action", "c/"]
        assert texts(scene.sketches) == ["old_man", "./mine.sketch", "energetic"]
        assert texts(scene.edits) == ["one.edits", "two.edits", "three.edits"]
        assert scene.robot is None and scene.tracks == ()

    def test_entries_unindented_equal_starts_and_thesis_numbers(self) -> None:
        scene = parse_scene("track t\n0 a\n.5 b\n.5 c as c2\n1. d\n2e0 e\n", "s")
        (track,) = scene.tracks
        assert [e.start_s for e in track.entries] == [0.0, 0.5, 0.5, 1.0, 2.0]
        assert track.entries[2].alias == "c2"

    def test_directive_ends_a_track_then_a_new_track_starts(self) -> None:
        scene = parse_scene("track a\n 0 x\ntrack b\n 0 y\n", "s")
        assert [t.name for t in scene.tracks] == ["a", "b"]
        scene = parse_scene("track a\n", "s")
        assert scene.tracks[0].entries == ()

    @pytest.mark.parametrize(("text", "line", "col", "found", "expected"), [
        ("robt aer\n", 1, 1, "unknown directive 'robt'", "one of robot, actions"),
        ("# c\n  trak arms\n", 2, 3, "unknown directive 'trak'", "track"),
        ("0.0 wave\n", 1, 1, "a script entry before any track", "'track NAME'"),
        ("track a\n  0 x\nset k v\n  1 y\n", 4, 3, "after the 'set' line 3", "'track NAME'"),
        ("track a\n  soon wave\n", 2, 3, "'soon'", "a number for the start time"),
        ("track a\n  nan wave\n", 2, 3, "'nan'", "a number for the start time"),
        ("track a\n  1e999 wave\n", 2, 3, "'1e999', which is too large", "a finite one"),
        ("track a\n  -1 wave\n", 2, 3, "negative start time -1", ">= 0"),
        ("track a\n  3 wave\n  1.5 nod\n", 3, 3,
         "start 1.5 after an entry starting at 3 (line 2)", "non-decreasing order"),
        ("track a\n  3\n", 2, 4, "end of the line after start '3'", "an action name"),
        ("track a\n  3 wave beckon\n", 2, 10, "'beckon'", "'as ALIAS'"),
        ("track a\n  3 wave as\n", 2, 12, "end of the line after 'as'", "an alias"),
        ("track a\n  3 wave as w x\n", 2, 15, "extra 'x'", "end of the line"),
        ("track a\n  3 wave as {w}\n", 2, 13, "alias '{w}'", "letters, digits"),
        ("track a\n 0 x as w\ntrack b\n 0 y as w\n", 4, 9,
         "a second alias 'w' (the first is at line 2)", "unique alias"),
        ("track a\ntrack a\n", 2, 7, "a second track 'a' (the first is at line 1)",
         "unique track"),
        ("track\n", 1, 6, "end of the line", "'track NAME'"),
        ("track a b\n", 1, 9, "extra 'b'", "'track NAME'"),
        ("robot a\nrobot b\n", 2, 1, "a second 'robot' line (the first is at line 1)",
         "at most one"),
        ("robot\n", 1, 6, "with 0 of the 1 words after 'robot'", "'robot NAME'"),
        ("actions\n", 1, 8, "end of the line", "'actions PATH"),
        ("object cup 0.3 -0.2\n", 1, 20, "with 3 of the 4 words after 'object'",
         "'object NAME X Y Z'"),
        ("object cup 0.3 -0.2 0.9 1\n", 1, 25, "extra '1'", "'object NAME X Y Z'"),
        ("object cup 0.3 x 0.9\n", 1, 16, "'x'", "a number for the coordinate (m)"),
        ("object cup 0 0 0\nobject cup 1 1 1\n", 2, 8, "a second object 'cup'", "unique"),
        ("shove torso 0 40 0 at 3.0\n", 1, 26, "with 6 of the 8 words", "'shove BODY"),
        ("shove torso 0 40 0 after 3.0 for 1\n", 1, 20, "'after'", "'at' in 'shove"),
        ("shove torso 0 40 0 at 3.0 during 1\n", 1, 27, "'during'", "'for' in"),
        ("shove torso 0 forty 0 at 3.0 for 1\n", 1, 15, "'forty'", "a number for the force (N)"),
        ("shove torso 0 40 0 at -3 for 1\n", 1, 23, "negative start time", ">= 0"),
        ("shove torso 0 40 0 at 3 for 0\n", 1, 29, "duration 0", "> 0"),
        ("set duration_scale\n", 1, 19, "with 1 of the 2 words", "'set KEY VALUE'"),
        ("set a.b 1\n", 1, 5, "setting name 'a.b'", "letters, digits and _"),
        ("set k 1\nset k 2\n", 2, 5, "a second setting 'k'", "unique"),
        ("set k 1 2\n", 1, 9, "extra '2'", "'set KEY VALUE'"),
    ])
    def test_errors(self, text: str, line: int, col: int, found: str, expected: str) -> None:
        err = error(parse_scene, text, "s.scene")
        at(err, line, col)
        assert found in err.found
        assert expected in err.expected

    def test_unknown_directive_suggests(self) -> None:
        err = error(parse_scene, "tracks arms\n")
        assert err.suggestion == "track"
        assert error(parse_scene, "Robot x\n").suggestion == "robot"
        assert error(parse_scene, "zzz x\n").suggestion is None

    def test_round_trip(self) -> None:
        scene = parse_scene(BRIEF_SCENE, "a")
        assert shape(parse_scene(format_scene(scene), "a")) == shape(scene)


# --------------------------------------------------------------------------- postures


class TestPosture:
    def test_table_9_2_old_man(self) -> None:
        entries = parse_posture(TABLE_9_2, "oldMan.shp")
        assert [(e.key.text, texts(e.values)) for e in entries] == [
            ("RArmLen", [".9"]), ("LArmLen", [".9"]), ("SagClass", ["SmallC"]),
            ("SagCentre", ["1.6"]), ("ColYCentre", ["1"]), ("ColZCentre", ["-2.6"]),
            ("ArmsVertical", ["true"]), ("rKnee", [".5"]), ("lKnee", [".5"])]
        assert (entries[0].loc.line, entries[0].loc.column) == (2, 1)
        assert entries[0].values[0].loc.column == 9

    def test_table_9_4_energetic_keeps_repeated_keys(self) -> None:
        entries = parse_posture(TABLE_9_4, "energetic.shp")
        angles = [(e.key.text, e.values[0].text, e.loc.line) for e in entries
                  if e.key.text == "LArmAngle"]
        assert angles == [("LArmAngle", "10", 7), ("LArmAngle", "6.5", 8)]
        assert len(entries) == 10

    def test_table_9_6_dejected(self) -> None:
        entries = parse_posture(TABLE_9_6, "dejected.shp")
        assert [(e.key.text, texts(e.values)) for e in entries] == [
            ("CorClass", ["LargeC"]), ("CorCentre", [".4"]), ("SagClass", ["LargeC"]),
            ("SagCentre", ["1."]), ("RArmAngle", ["4"]), ("LArmAngle", ["-3"]),
            ("ColZCentre", ["-1"]), ("ArmsVertical", ["true"])]

    def test_several_values_and_braces_are_plain(self) -> None:
        (entry,) = parse_posture("Gaze 0.1 -.2 {x} # look\n", "p")
        assert texts(entry.values) == ["0.1", "-.2", "{x}"]

    @pytest.mark.parametrize(("text", "line", "col", "found", "expected"), [
        ("# c\nSagClass\n", 2, 9, "end of the line after key 'SagClass'", "a value"),
        ("SagClass   # nothing\n", 1, 9, "end of the line", "'SagClass VALUE"),
        (".9 RArmLen\n", 1, 1, "posture key '.9'", "a posture key"),
    ])
    def test_errors(self, text: str, line: int, col: int, found: str, expected: str) -> None:
        err = error(parse_posture, text, "p.shp")
        at(err, line, col)
        assert found in err.found
        assert expected in err.expected

    def test_round_trip(self) -> None:
        for text in (TABLE_9_2, TABLE_9_4, TABLE_9_6):
            entries = parse_posture(text, "a")
            assert shape(parse_posture(format_posture(entries), "b")) == shape(entries)


# --------------------------------------------------------------------------- files


class TestReadFiles:
    def test_each_reader_parses_its_file(self, tmp_path: Path) -> None:
        files = {"old_man.sketch": TABLE_9_1, "oldMan.shp": TABLE_9_2,
                 "wave.action": BRIEF_ACTION, "demo.scene": BRIEF_SCENE}
        for name, text in files.items():
            (tmp_path / name).write_text(text, encoding="utf-8")
        calls = read_property_lines(tmp_path / "old_man.sketch")
        assert calls[0].loc.path == str(tmp_path / "old_man.sketch")
        assert len(read_posture(tmp_path / "oldMan.shp")) == 9
        assert read_actions(tmp_path / "wave.action")[0].name == "wave"
        assert read_scene(tmp_path / "demo.scene").path == str(tmp_path / "demo.scene")

    def test_crlf_and_bom(self, tmp_path: Path) -> None:
        path = tmp_path / "e.edits"
        path.write_bytes(b"\xef\xbb\xbfSetDuration {*} REL 1.8\r\n# c\r\nVaryExtent {*} .9\r\n")
        calls = read_property_lines(path)
        assert [(c.name.text, c.loc.line, c.loc.column) for c in calls] == [
            ("SetDuration", 1, 1), ("VaryExtent", 3, 1)]
        assert calls[1].args[0].text == ".9"

    def test_missing_file(self, tmp_path: Path) -> None:
        path = tmp_path / "nope.scene"
        with pytest.raises(InputError) as info:
            read_scene(path)
        assert info.value.location.path == str(path)
        assert info.value.location.line == 0
        assert "cannot be read" in info.value.found

    def test_directory(self, tmp_path: Path) -> None:
        with pytest.raises(InputError) as info:
            read_actions(tmp_path)
        assert info.value.location.path == str(tmp_path)

    def test_undecodable_file_points_at_the_byte(self, tmp_path: Path) -> None:
        path = tmp_path / "p.shp"
        path.write_bytes(b"RArmLen .9\nSagClass Sm\xc3\xa9\xff\n")
        with pytest.raises(InputError) as info:
            read_posture(path)
        loc = info.value.location
        assert (loc.path, loc.line, loc.column) == (str(path), 2, 13)
        assert "0xff" in info.value.found and "UTF-8" in info.value.expected

    def test_str_paths_work_too(self, tmp_path: Path) -> None:
        path = tmp_path / "x.edits"
        path.write_text("SetDuration {*} REL 2\n", encoding="utf-8")
        assert isinstance(read_property_lines(str(path))[0], PropertyCall)
