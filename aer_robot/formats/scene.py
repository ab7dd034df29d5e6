"""Scenes: the script of thesis 7.3.1 plus what a run needs around it (robot, files, world).

A scene names the robot, the action files, the sketches (7.3.5) and edits (7.3.4) to layer,
world objects, shoves (6.3.4), settings, the audio, and the script's tracks of ``start_s
action [as alias]`` entries. A directive other than ``track`` ends the current track; start
times must not decrease within a track. Syntax only: files and names are not resolved here.
The directives with an example: docs/formats.md, "Scenes" and "aer_robot/formats/scene.py".
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final

from aer_robot.errors import InputError, SourceLocation, did_you_mean
from aer_robot.formats.ast import (
    AudioNode,
    SceneNode,
    ScriptEntry,
    ScriptTrackNode,
    ShoveNode,
    Token,
    WorldObject,
)
from aer_robot.formats.lexer import (
    IDENT_RE,
    NAME_RE,
    NAME_RULE,
    Line,
    lex,
    parse_number,
    quote,
    read_text,
)

DIRECTIVES: Final = ("robot", "actions", "sketch", "edits", "object", "shove", "set", "audio",
                     "track")
_AUDIO_FORM: Final = "'audio FILE [offset S]'"
_SHOVE_FORM: Final = "'shove BODY FX FY FZ at START for DURATION'"
_ENTRY_FORM: Final = "'START ACTION [as ALIAS]'"


@dataclass
class _Track:
    name: Token
    loc: SourceLocation
    entries: list[ScriptEntry] = field(default_factory=list)


@dataclass
class _Scene:
    path: str
    robot: Token | None = None
    action_paths: list[Token] = field(default_factory=list)
    tracks: list[_Track] = field(default_factory=list)
    sketches: list[Token] = field(default_factory=list)
    edits: list[Token] = field(default_factory=list)
    objects: list[WorldObject] = field(default_factory=list)
    shoves: list[ShoveNode] = field(default_factory=list)
    settings: dict[str, Token] = field(default_factory=dict)
    audio: AudioNode | None = None
    aliases: dict[str, SourceLocation] = field(default_factory=dict)
    open_track: _Track | None = None
    closed_by: Token | None = None


def _count(line: Line, low: int, high: int | None, form: str) -> Sequence[Token]:
    """The arguments of a directive line, checking there are ``low``..``high`` of them."""
    args = line.tokens[1:]
    if len(args) < low:
        raise InputError(line.end, f"the end of the line, with {len(args)} of the {low} words "
                                   f"after {quote(line.tokens[0].text)}", form)
    if high is not None and len(args) > high:
        extra = args[high]
        raise InputError(extra.loc, f"extra {quote(extra.text)}", f"the end of the line: {form}")
    return args


def _name(tok: Token, what: str, regex: re.Pattern[str] = NAME_RE, rule: str = NAME_RULE) -> str:
    if not regex.match(tok.text):
        raise InputError(tok.loc, f"{what} {quote(tok.text)}", rule)
    return tok.text


def _unique(seen: dict[str, SourceLocation], tok: Token, what: str) -> None:
    first = seen.get(tok.text)
    if first is not None:
        raise InputError(tok.loc, f"a second {what} {quote(tok.text)} (the first is at line "
                                  f"{first.line})", f"a unique {what} name")
    seen[tok.text] = tok.loc


def _directive(scene: _Scene, line: Line, seen: dict[str, dict[str, SourceLocation]]) -> None:
    word = line.tokens[0]
    kind = word.text
    if kind != "track":
        scene.closed_by = word if scene.open_track is not None else scene.closed_by
        scene.open_track = None
    if kind == "robot":
        (name,) = _count(line, 1, 1, "'robot NAME'")
        if scene.robot is not None:
            raise InputError(word.loc, f"a second 'robot' line (the first is at line "
                                       f"{scene.robot.loc.line})",
                             "at most one 'robot' line")
        scene.robot = name
    elif kind == "actions":
        scene.action_paths += _count(line, 1, None, "'actions PATH [PATH...]'")
    elif kind == "sketch":
        scene.sketches += _count(line, 1, None, "'sketch NAME_OR_PATH [...]'")
    elif kind == "edits":
        scene.edits += _count(line, 1, None, "'edits PATH [PATH...]'")
    elif kind == "object":
        name, *coords = _count(line, 4, 4, "'object NAME X Y Z' (metres)")
        _name(name, "object name")
        _unique(seen["object"], name, "object")
        x, y, z = (parse_number(t, "a number for the coordinate (m)") for t in coords)
        scene.objects.append(WorldObject(name.text, (x, y, z), word.loc))
    elif kind == "shove":
        body, fx, fy, fz, at, start, for_, duration = _count(line, 8, 8, _SHOVE_FORM)
        _name(body, "body name")
        for tok, keyword in ((at, "at"), (for_, "for")):
            if tok.text != keyword:
                raise InputError(tok.loc, quote(tok.text), f"{keyword!r} in {_SHOVE_FORM}")
        force = tuple(parse_number(t, "a number for the force (N)") for t in (fx, fy, fz))
        start_s = parse_number(start, "a number for the start time (s)")
        duration_s = parse_number(duration, "a number for the duration (s)")
        if start_s < 0:
            raise InputError(start.loc, f"negative start time {start.text}",
                             "a start time >= 0 s")
        if duration_s <= 0:
            raise InputError(duration.loc, f"duration {duration.text}", "a duration > 0 s")
        scene.shoves.append(ShoveNode(body.text, (force[0], force[1], force[2]),
                                      start_s + 0.0, duration_s, word.loc))
    elif kind == "audio":
        file, *rest = _count(line, 1, 3, _AUDIO_FORM)
        if scene.audio is not None:
            raise InputError(word.loc, f"a second 'audio' line (the first is at line "
                                       f"{scene.audio.loc.line})", "at most one 'audio' line")
        offset_s = 0.0
        if rest:
            if rest[0].text != "offset":
                raise InputError(rest[0].loc, quote(rest[0].text),
                                 f"'offset' or the end of the line: {_AUDIO_FORM}")
            if len(rest) == 1:
                raise InputError(line.end, "the end of the line after 'offset'",
                                 f"the offset in seconds: {_AUDIO_FORM}")
            offset_s = parse_number(rest[1], "a number for the offset (s)") + 0.0
        scene.audio = AudioNode(file, offset_s, word.loc)
    elif kind == "set":
        key, value = _count(line, 2, 2, "'set KEY VALUE'")
        _name(key, "setting name", IDENT_RE, "a setting name (letters, digits and _)")
        _unique(seen["set"], key, "setting")
        scene.settings[key.text] = value
    else:
        (name,) = _count(line, 1, 1, "'track NAME'")
        _name(name, "track name")
        _unique(seen["track"], name, "track")
        scene.open_track = _Track(name, word.loc)
        scene.closed_by = None
        scene.tracks.append(scene.open_track)


def _entry(scene: _Scene, line: Line) -> None:
    start, *rest = line.tokens
    track = scene.open_track
    if track is None:
        if scene.closed_by is not None:
            raise InputError(start.loc, f"a script entry after the {quote(scene.closed_by.text)} "
                                        f"line {scene.closed_by.loc.line}, which ended the track",
                             "'track NAME' before it (entries follow their track line)")
        raise InputError(start.loc, "a script entry before any track",
                         "'track NAME' before it")
    if not rest:
        raise InputError(line.end, f"the end of the line after start {quote(start.text)}",
                         f"an action name: {_ENTRY_FORM}")
    start_s = parse_number(start, "a number for the start time (s)") + 0.0
    if start_s < 0:
        raise InputError(start.loc, f"negative start time {start.text}", "a start time >= 0 s")
    if track.entries and start_s < track.entries[-1].start_s:
        prev = track.entries[-1]
        raise InputError(start.loc,
                         f"start {start.text} after an entry starting at {prev.start_s:g} "
                         f"(line {prev.loc.line})",
                         f"start times in non-decreasing order within track "
                         f"{quote(track.name.text)}")
    action, *alias_part = rest
    _name(action, "action name")
    alias: str | None = None
    if alias_part:
        if alias_part[0].text != "as":
            raise InputError(alias_part[0].loc, quote(alias_part[0].text),
                             f"'as ALIAS' or the end of the line: {_ENTRY_FORM}")
        if len(alias_part) == 1:
            raise InputError(line.end, "the end of the line after 'as'",
                             f"an alias: {_ENTRY_FORM}")
        if len(alias_part) > 2:
            raise InputError(alias_part[2].loc, f"extra {quote(alias_part[2].text)}",
                             f"the end of the line: {_ENTRY_FORM}")
        alias_tok = alias_part[1]
        alias = _name(alias_tok, "alias")
        _unique(scene.aliases, alias_tok, "alias")
    track.entries.append(ScriptEntry(start_s, action, alias, start.loc))


def _looks_numeric(text: str) -> bool:
    return text[:1] in ("+", "-", ".") or text[:1].isdigit()


def parse_scene(text: str, path: str) -> SceneNode:
    """The scene described in ``text``."""
    scene = _Scene(path)
    seen: dict[str, dict[str, SourceLocation]] = {k: {} for k in ("object", "set", "track")}
    for line in lex(text, path, braces=False).lines:
        first = line.tokens[0]
        if first.text in DIRECTIVES:
            _directive(scene, line, seen)
        elif _looks_numeric(first.text) or (line.indent > 0 and scene.open_track is not None):
            _entry(scene, line)
        else:
            raise InputError(first.loc, f"unknown directive {quote(first.text)}",
                             f"one of {', '.join(DIRECTIVES)}, or a script entry "
                             f"{_ENTRY_FORM} under a track",
                             suggestion=did_you_mean(first.text, DIRECTIVES))
    return SceneNode(
        path=path,
        robot=scene.robot,
        action_paths=tuple(scene.action_paths),
        tracks=tuple(ScriptTrackNode(t.name.text, tuple(t.entries), t.loc)
                     for t in scene.tracks),
        sketches=tuple(scene.sketches),
        edits=tuple(scene.edits),
        objects=tuple(scene.objects),
        shoves=tuple(scene.shoves),
        settings=dict(scene.settings),
        audio=scene.audio,
    )


def read_scene(path: str | os.PathLike[str]) -> SceneNode:
    """:func:`parse_scene` of the file at ``path``."""
    return parse_scene(read_text(path), os.fspath(path))


def format_scene(scene: SceneNode) -> str:
    """Text that :func:`parse_scene` reads back as ``scene`` (locations aside)."""
    out: list[str] = []
    if scene.robot is not None:
        out.append(f"robot {scene.robot.text}")
    out += [f"actions {t.text}" for t in scene.action_paths]
    out += [f"sketch {t.text}" for t in scene.sketches]
    out += [f"edits {t.text}" for t in scene.edits]
    out += [f"object {o.name} {' '.join(repr(v) for v in o.position_m)}" for o in scene.objects]
    out += [f"shove {s.body} {' '.join(repr(v) for v in s.force_n)} at {s.start_s!r} "
            f"for {s.duration_s!r}" for s in scene.shoves]
    out += [f"set {k} {v.text}" for k, v in scene.settings.items()]
    if scene.audio is not None:
        out.append(f"audio {scene.audio.file.text}"
                   + (f" offset {scene.audio.offset_s!r}" if scene.audio.offset_s else ""))
    for track in scene.tracks:
        out.append(f"track {track.name}")
        for e in track.entries:
            out.append(f"  {e.start_s!r} {e.action.text}" + (f" as {e.alias}" if e.alias else ""))
    return "".join(line + "\n" for line in out)
