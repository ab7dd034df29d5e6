"""Golden examples and error cases of the scene parser (aer_robot.formats).

Thesis texts and helpers: tests/formats_helpers.py.
"""

from __future__ import annotations

import pytest
from formats_helpers import (
    BRIEF_SCENE,
    at,
    error,
    shape,
    texts,
)

from aer_robot.formats import (
    format_scene,
    parse_scene,
)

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
