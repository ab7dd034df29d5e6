"""Golden examples and error cases of the property-line and posture parsers, and the file
readers (aer_robot.formats).

Thesis texts and helpers: tests/formats_helpers.py.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from formats_helpers import (
    BRIEF_ACTION,
    BRIEF_SCENE,
    TABLE_9_1,
    TABLE_9_2,
    TABLE_9_3,
    TABLE_9_4,
    TABLE_9_5,
    TABLE_9_6,
    at,
    error,
    shape,
    texts,
)

from aer_robot.errors import InputError
from aer_robot.formats import (
    format_posture,
    format_property_lines,
    parse_posture,
    parse_property_lines,
    read_actions,
    read_posture,
    read_property_lines,
    read_scene,
)
from aer_robot.formats.ast import PropertyCall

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
