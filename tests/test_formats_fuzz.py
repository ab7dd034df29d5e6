"""Fuzzing the text parsers: they return or raise one located InputError, nothing else.

Inputs are random texts over a grammar-ish alphabet (tags, braces, '#', numbers in the
thesis's notations, keywords, odd whitespace and unicode), mutations of the valid golden
files, and random bytes for the file readers. Whatever parses must survive a round trip
through the ``format_*`` writers unchanged (locations aside).
"""

from __future__ import annotations

import dataclasses
import importlib.util
import random
import re
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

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
from aer_robot.formats.ast import Token


def _golden_texts() -> dict[str, list[str]]:
    """The valid golden files of formats_helpers.py (loaded by path: tests/ is no package)."""
    spec = importlib.util.spec_from_file_location(
        "_formats_golden", Path(__file__).with_name("formats_helpers.py"))
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    names = {"properties": ("TABLE_9_1", "TABLE_9_3", "TABLE_9_5"),
             "posture": ("TABLE_9_2", "TABLE_9_4", "TABLE_9_6"),
             "actions": ("BRIEF_ACTION", "REACH_FOR_OBJECT"),
             "scene": ("BRIEF_SCENE",)}
    return {kind: [str(getattr(module, n)) for n in ns] for kind, ns in names.items()}


FUZZ = settings(max_examples=200, deadline=None,
                suppress_health_check=[HealthCheck.too_slow])

FRAGMENTS = [
    "<Action>", "</Action>", "<action>", "<Cycle>", "</Cycle>", "<Pose>", "</Pose>",
    "<dof>", "<dof2>", "</dof>", "</DOF7>", "<CalcPose>", "</CalcPose>", "<Pse>", "<", ">",
    "</", "{", "}", "{*}", "{* * * 20-22, 29-31}", "#", "# c", " ", "  ", "\t", "\n", "\n",
    "\r\n", "\r", "\ufeff", "\u2028", "\x00", "\x0c", "é", "١", "日本", "\U0001f600",
    "ABS", "REL", "AVG", "ADD", "abs", "SetDuration", "Time", "2DHermite", "3D", "dof",
    "wave", "r_elbow", "Wave 0 1", ".9", "-.3", "1.", "4", "0", "-1", "1e999", "nan",
    "inf", "1_000", "99999999999999999999", "2.5", "robot", "actions", "sketch", "edits",
    "object", "shove", "set", "track", "at", "for", "as", "cup", "SagClass", "true", ",",
    "-", "*", "'", '"', "\\", "=",
]

PARSERS: dict[str, Callable[[str, str], object]] = {
    "properties": parse_property_lines,
    "actions": parse_actions,
    "scene": parse_scene,
    "posture": parse_posture,
}

FORMATTERS: dict[str, Callable[[Any], str]] = {
    "properties": format_property_lines,
    "actions": format_actions,
    "scene": format_scene,
    "posture": format_posture,
}

VALID_BY_KIND = _golden_texts()
VALID = [text for texts in VALID_BY_KIND.values() for text in texts]

fragment = st.sampled_from(FRAGMENTS) | st.text(max_size=3)
# Characters glued at random, and lines of a few space-separated words: the second reaches
# wrong word counts and misplaced keywords that the first rarely spells.
grammarish = st.lists(fragment, max_size=60).map("".join) | st.lists(
    st.lists(fragment, max_size=5).map(" ".join), max_size=12).map("\n".join)


_OPS = ("delete", "insert", "replace_char", "truncate", "dup_line", "drop_line", "swap_lines",
        "drop_word", "swap_words", "dup_word")


def _mutate(text: str, rnd: random.Random) -> str:
    """One random edit of ``text``: characters, whole lines or single words."""
    op = rnd.choice(_OPS)
    lines = text.split("\n")
    k, m = rnd.randrange(len(lines)), rnd.randrange(len(lines))
    if op in ("delete", "insert", "replace_char", "truncate"):
        i = rnd.randrange(len(text) + 1)
        j = min(len(text), i + rnd.randint(1, 8))
        piece = rnd.choice(FRAGMENTS)
        return {"delete": text[:i] + text[j:], "insert": text[:i] + piece + text[i:],
                "replace_char": text[:i] + piece + text[i + 1:], "truncate": text[:i]}[op]
    if op == "dup_line":
        lines.insert(k, lines[k])
    elif op == "drop_line":
        del lines[k]
    elif op == "swap_lines":
        lines[k], lines[m] = lines[m], lines[k]
    else:
        words = lines[k].split()
        if words:
            a, b = rnd.randrange(len(words)), rnd.randrange(len(words))
            if op == "drop_word":
                del words[a]
            elif op == "swap_words":
                words[a], words[b] = words[b], words[a]
            else:
                words.insert(a, words[b])
            lines[k] = lines[k][: len(lines[k]) - len(lines[k].lstrip())] + " ".join(words)
    return "\n".join(lines)


HEADS = {
    "properties": ["SetDuration", "SetShake", "2DHermite", "VaryExtent", "{*}", "}", "#"],
    "actions": ["<Action>", "</Action>", "<Cycle>", "</Cycle>", "<Pose>", "</Pose>", "<dof>",
                "<dof2>", "</dof>", "<CalcPose>", "</CalcPose>", "dof", "SetDOFValue", "Time"],
    "scene": ["robot", "actions", "sketch", "edits", "object", "shove", "set", "track", "0",
              "  1.5", "  .5", "  -1", "trak", " x"],
    "posture": ["SagClass", "RArmLen", "ArmsVertical", ".9", "#"],
}
WORDS = ["wave", "nod", "x", "0", ".5", "-.3", "1.", "3", "2.5", "ABS", "REL", "as", "at",
         "for", "{*}", "{* * * 16}", "#", "true", "a.b", "nan", "1e999"]


@st.composite
def line_soup(draw: st.DrawFn, kind: str) -> str:
    """Lines of a kind's leading words and a few plausible words after them."""
    rnd = draw(st.randoms(use_true_random=False))
    lines = []
    for _ in range(rnd.randint(0, 10)):
        head = rnd.choice(HEADS[kind] + FRAGMENTS[:20])
        words = [rnd.choice(WORDS + FRAGMENTS) for _ in range(rnd.randint(0, 5))]
        lines.append(" ".join([head, *words]))
    return "\n".join(lines)


@st.composite
def mutated(draw: st.DrawFn, kind: str | None = None) -> str:
    """A valid golden file (of ``kind``, or any) after one to four random edits.

    The edits use a seeded uniform generator: hypothesis's own choices favour small indices,
    which would keep hitting the first line of each file.
    """
    text = draw(st.sampled_from(VALID_BY_KIND[kind] if kind else VALID))
    rnd = draw(st.randoms(use_true_random=False))
    if rnd.random() < 0.5:  # comments soak up word edits
        text = re.sub(r"(^|\s)#.*", "", text, flags=re.MULTILINE)
    for _ in range(rnd.randint(1, 3)):
        text = _mutate(text, rnd)
    return text


def shape(obj: object) -> object:
    if isinstance(obj, Token):
        return obj.text
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return tuple(shape(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                     if f.name not in ("loc", "line_text", "path"))
    if isinstance(obj, (tuple, list)):
        return tuple(shape(x) for x in obj)
    if isinstance(obj, dict):
        return tuple((k, shape(v)) for k, v in obj.items())
    return obj


def check(kind: str, text: str) -> None:
    """``text`` parses or raises a well-formed InputError; what parses round-trips."""
    path = f"fuzz.{kind}"
    try:
        result = PARSERS[kind](text, path)
    except InputError as err:
        loc = err.location
        assert loc.path == path
        assert 1 <= loc.line <= text.count("\n") + 1
        assert loc.column >= 1
        assert err.found and err.expected
        assert str(err).startswith(f"{path}:{loc.line}:{loc.column}: found ")
        return
    again = PARSERS[kind](FORMATTERS[kind](result), "again")
    assert shape(again) == shape(result)


@FUZZ
@given(grammarish)
def test_property_lines_random_text(text: str) -> None:
    check("properties", text)


@FUZZ
@given(grammarish)
def test_actions_random_text(text: str) -> None:
    check("actions", text)


@FUZZ
@given(grammarish)
def test_scene_random_text(text: str) -> None:
    check("scene", text)


@FUZZ
@given(grammarish)
def test_posture_random_text(text: str) -> None:
    check("posture", text)


@FUZZ
@given(st.data(), st.sampled_from(sorted(PARSERS)))
def test_line_soup(data: st.DataObject, kind: str) -> None:
    check(kind, data.draw(line_soup(kind)))


@FUZZ
@given(st.data(), st.sampled_from(sorted(PARSERS)))
def test_mutated_valid_files(data: st.DataObject, kind: str) -> None:
    check(kind, data.draw(mutated(kind)))


@FUZZ
@given(mutated(), st.sampled_from(sorted(PARSERS)))
def test_valid_files_of_other_formats(text: str, kind: str) -> None:
    check(kind, text)


@FUZZ
@given(st.text(max_size=200), st.sampled_from(sorted(PARSERS)))
def test_arbitrary_unicode(text: str, kind: str) -> None:
    check(kind, text)


# Structured valid inputs, so the round trip is exercised on deep files, not only on the
# (mostly failing) random texts.
word = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,6}", fullmatch=True)
num = st.from_regex(r"-?(?:[0-9]{1,3}(?:\.[0-9]{0,2})?|\.[0-9]{1,2})", fullmatch=True)
arg = word | num
prop_line = st.builds(
    lambda name, pat, args: " ".join([name, *([pat] if pat else []), *args]),
    word, st.none() | st.sampled_from(["{*}", "{* * * 16}", "{wave 0 1 l_* 2}"]),
    st.lists(arg | st.sampled_from(["ABS", "REL"]), max_size=4))


@st.composite
def action_file(draw: st.DrawFn) -> str:
    out: list[str] = []
    for n in range(draw(st.integers(1, 2))):
        out.append(f"<Action> act{n}")
        out += draw(st.lists(prop_line, max_size=2))
        for _ in range(draw(st.integers(1, 3))):
            explicit = draw(st.booleans())
            if explicit:
                out.append(f"<Cycle> {draw(st.integers(1, 5))}")
                out += draw(st.lists(prop_line, max_size=1))
            for _ in range(draw(st.integers(1, 2))):
                out.append("<Pose>")
                out += draw(st.lists(prop_line, max_size=2))
                for _ in range(draw(st.integers(0, 2))):
                    if draw(st.booleans()):
                        out.append(f"dof {draw(word)} {draw(num)}")
                    else:
                        out.append(f"<dof{draw(st.sampled_from(['', '2']))}> {draw(word)}")
                        out += draw(st.lists(prop_line, max_size=2))
                        out.append("</dof>")
                if draw(st.booleans()):
                    out += ["<CalcPose>", *draw(st.lists(prop_line, max_size=2)),
                            "</CalcPose>"]
                out.append("</Pose>")
            if explicit:
                out.append("</Cycle>")
        out.append("</Action>")
    return "\n".join(out)


@FUZZ
@given(action_file())
def test_generated_action_files_parse_and_round_trip(text: str) -> None:
    actions = parse_actions(text, "gen")
    assert len(actions) >= 1
    assert shape(parse_actions(format_actions(actions), "again")) == shape(actions)


@FUZZ
@given(st.lists(prop_line, max_size=8).map("\n".join))
def test_generated_property_lines_round_trip(text: str) -> None:
    calls = parse_property_lines(text, "gen")
    assert len(calls) == len([ln for ln in text.split("\n") if ln.strip()])
    assert shape(parse_property_lines(format_property_lines(calls), "b")) == shape(calls)


_TMP = Path(tempfile.mkdtemp(prefix="aer-fuzz-"))
READERS: dict[str, Callable[[Path], object]] = {
    "properties": read_property_lines, "actions": read_actions, "scene": read_scene,
    "posture": read_posture,
}


@FUZZ
@given(st.binary(max_size=120) | mutated().map(lambda t: t.encode("utf-8", "replace")),
       st.sampled_from(sorted(READERS)))
def test_readers_on_random_bytes(data: bytes, kind: str) -> None:
    path = _TMP / f"fuzz.{kind}"
    path.write_bytes(data)
    try:
        READERS[kind](path)
    except InputError as err:
        assert err.location.path == str(path)


def _single_edits(text: str) -> list[str]:
    """Every one-step edit of ``text`` at line and word level, and truncations."""
    out = [text[:i] for i in range(0, len(text), 3)]
    lines = text.split("\n")
    for k, line in enumerate(lines):
        out.append("\n".join(lines[:k] + lines[k + 1:]))
        out.append("\n".join(lines[: k + 1] + lines[k:]))
        words = line.split()
        indent = line[: len(line) - len(line.lstrip())]
        for a in range(len(words)):
            variants = [words[:a] + words[a + 1:], words[: a + 1] + words[a:]]
            variants += [[*words[:a], w, *words[a + 1:]]
                         for w in ("x", "{*}", "<Pose>", "</dof>", "#", "1.5", "-1", "ABS")]
            out += ["\n".join([*lines[:k], indent + " ".join(v), *lines[k + 1:]])
                    for v in variants]
    return out


def test_every_single_edit_of_the_golden_files() -> None:
    """Systematic complement of the random mutations: no edit of a valid file slips by."""
    for kind, golden in VALID_BY_KIND.items():
        for text in golden:
            bare = re.sub(r"(^|\s)#.*", "", text, flags=re.MULTILINE)
            for edited in _single_edits(text) + _single_edits(bare):
                check(kind, edited)
