"""Golden examples and error cases of the action parser (aer_robot.formats).

Thesis texts and helpers: tests/formats_helpers.py.
"""

from __future__ import annotations

import pytest
from formats_helpers import (
    BRIEF_ACTION,
    REACH_FOR_OBJECT,
    at,
    error,
    shape,
    texts,
)

from aer_robot.formats import (
    format_actions,
    parse_actions,
)
from aer_robot.formats.ast import ActionNode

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
