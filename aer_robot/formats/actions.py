"""Action descriptions: the Action > Cycle > Pose > DOFEntry files of thesis 7.3.2 and 9.2.

Tags on lines of their own (``<Action> NAME``, ``<Cycle> [N]``, ``<Pose>``, ``<dofN> NAME``,
``<CalcPose>``), property lines in between, one-line ``dof NAME VALUE`` entries. Tags are
case-insensitive, any ``</dofN>`` closes any ``<dofN>``, bare poses in an action form
implicit cycles, a file may hold several actions. Syntax only: property lines are captured as
:class:`PropertyCall` and bound elsewhere. The syntax with the thesis's example:
docs/formats.md, "Action descriptions" and "aer_robot/formats/actions.py".
"""

from __future__ import annotations

import os
import re
import threading
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Final, NoReturn

from aer_robot.errors import InputError, SourceLocation, did_you_mean
from aer_robot.formats.ast import (
    ActionNode,
    CalcPoseNode,
    CycleNode,
    DofEntryNode,
    PoseNode,
    PropertyCall,
    Token,
)
from aer_robot.formats.lexer import (
    INTEGER_RE,
    NAME_RE,
    NAME_RULE,
    Line,
    is_pattern,
    lex,
    quote,
    read_text,
)
from aer_robot.formats.properties import (
    MERGE_KEYWORDS,
    format_property_call,
    property_call,
)

MAX_REPETITIONS: Final = 1_000_000
_TAG_RE: Final = re.compile(r"<(/?)([A-Za-z][A-Za-z0-9]*)>\Z")
_DOF_TAG_RE: Final = re.compile(r"dof[0-9]*\Z")
# kind -> how the thesis spells the tag
_TAG_NAMES: Final = {"action": "Action", "cycle": "Cycle", "pose": "Pose", "dof": "dof",
                     "calcpose": "CalcPose"}
# kind -> the kinds that may directly contain it ("" = the top of the file)
_PARENTS: Final = {"action": ("",), "cycle": ("action",), "pose": ("action", "cycle"),
                   "dof": ("pose",), "calcpose": ("pose",)}
_SHORTHAND: Final = "dof NAME [ABS|REL|AVG|ADD] VALUE"
_DOF_RULE: Final = "a DOF or signal name (letters, digits, _ . -)"


def _tag_kind(token: Token) -> tuple[bool, str] | None:
    """(closing?, kind) when ``token`` is a known tag, else None."""
    m = _TAG_RE.match(token.text)
    if not m:
        return None
    name = m.group(2).lower()
    kind = "dof" if _DOF_TAG_RE.match(name) else name
    if kind not in _TAG_NAMES:
        return None
    return m.group(1) == "/", kind


def _open(kind: str) -> str:
    return f"<{_TAG_NAMES[kind]}>"


def _close(kind: str) -> str:
    return f"'</{_TAG_NAMES[kind]}>'"


@dataclass
class _Block:
    """An open tag while its content is read; ``name`` is the tag itself when unnamed."""

    kind: str
    tag: Token
    name: Token
    repetitions: int = 1
    properties: list[PropertyCall] = field(default_factory=list)
    cycles: list[CycleNode] = field(default_factory=list)
    bare_poses: list[PoseNode] = field(default_factory=list)
    poses: list[PoseNode] = field(default_factory=list)
    dofs: list[DofEntryNode] = field(default_factory=list)
    calc: CalcPoseNode | None = None

    @property
    def opened(self) -> str:
        return f"{_open(self.kind)} (opened at line {self.tag.loc.line})"

    def flush_bare_poses(self) -> None:
        """Close the current run of poses written without a <Cycle> into an implicit cycle."""
        if self.bare_poses:
            first = self.bare_poses[0]
            self.cycles.append(CycleNode(1, (), tuple(self.bare_poses), first.loc))
            self.bare_poses = []


def _end(line: Line, count: int, form: str) -> None:
    """Raise when ``line`` has more than ``count`` tokens."""
    if len(line.tokens) > count:
        extra = line.tokens[count]
        raise InputError(extra.loc, f"{quote(extra.text)} after {form}", "the end of the line")


class _Parser:
    def __init__(self) -> None:
        self.stack: list[_Block] = []
        self.actions: list[ActionNode] = []
        self.names: dict[str, SourceLocation] = {}

    def line(self, line: Line) -> None:
        for tok in line.tokens[1:]:
            if _tag_kind(tok) is not None:
                raise InputError(tok.loc,
                                 f"tag {quote(tok.text)} after {quote(line.tokens[0].text)}",
                                 "each tag at the start of its own line")
        first = line.tokens[0]
        if first.text.startswith("<"):
            tag = _tag_kind(first)
            if tag is None:
                _unknown_tag(first)
            elif tag[0]:
                self._close_tag(line, tag[1])
            else:
                self._open_tag(line, tag[1])
        elif first.text.lower() == "dof":
            self._shorthand(line)
        else:
            self._property(line)

    def _check_place(self, loc: SourceLocation, what: str, kind: str) -> None:
        """Raise unless something of tag kind ``kind`` may appear here."""
        parents = _PARENTS[kind]
        if not self.stack:
            if kind == "action":
                return
            raise InputError(loc, f"{what} outside any action", "'<Action> NAME' before it")
        top = self.stack[-1]
        if top.kind in parents:
            return
        if kind == "action" or any(b.kind in parents for b in self.stack):
            raise InputError(loc, f"{what} inside the {top.opened}", f"{_close(top.kind)} first")
        outer = " or ".join(_open(p) for p in parents)
        raise InputError(loc, f"{what} outside a {outer}", f"a {outer} around it")

    def _open_tag(self, line: Line, kind: str) -> None:
        tag, *args = line.tokens
        self._check_place(tag.loc, quote(tag.text), kind)
        block = _Block(kind, tag, tag)
        if kind == "action":
            if not args:
                raise InputError(tag.loc, f"an action with no name ({quote(tag.text)} alone)",
                                 f"an action name after {quote(tag.text)}")
            name = args[0]
            if not NAME_RE.match(name.text):
                raise InputError(name.loc, f"action name {quote(name.text)}", NAME_RULE)
            _end(line, 2, f"{quote(tag.text)} NAME")
            first = self.names.get(name.text)
            if first is not None:
                raise InputError(name.loc,
                                 f"a second action named {quote(name.text)} "
                                 f"(the first is at line {first.line})",
                                 "a unique action name in this file")
            self.names[name.text] = name.loc
            block.name = name
        elif kind == "dof":
            if not args:
                raise InputError(tag.loc, f"a DOF entry with no name ({quote(tag.text)} alone)",
                                 f"a DOF name after {quote(tag.text)}")
            if not NAME_RE.match(args[0].text):
                raise InputError(args[0].loc, f"DOF name {quote(args[0].text)}", _DOF_RULE)
            _end(line, 2, f"{quote(tag.text)} NAME")
            block.name = args[0]
        elif kind == "cycle":
            if args:
                count = args[0]
                if not INTEGER_RE.match(count.text):
                    raise InputError(count.loc, f"cycle count {quote(count.text)}",
                                     "a whole number of repetitions >= 1")
                # bounded before int(): Python refuses to convert very long digit strings
                digits = count.text.lstrip("0")
                if len(digits) > len(str(MAX_REPETITIONS)) or not 1 <= int(digits or "0") <= (
                        MAX_REPETITIONS):
                    raise InputError(count.loc, f"cycle count {quote(count.text)}",
                                     f"a whole number of repetitions from 1 to {MAX_REPETITIONS}")
                block.repetitions = int(digits)
            _end(line, 2, f"{quote(tag.text)} [COUNT]")
            self.stack[-1].flush_bare_poses()
        else:
            _end(line, 1, quote(tag.text))
            parent = self.stack[-1]
            if kind == "calcpose" and parent.calc is not None:
                raise InputError(tag.loc,
                                 f"a second {quote(tag.text)} in the {parent.opened} (the first "
                                 f"is at line {parent.calc.loc.line})",
                                 "at most one <CalcPose> per pose")
        self.stack.append(block)

    def _close_tag(self, line: Line, kind: str) -> None:
        tag = line.tokens[0]
        if not self.stack:
            raise InputError(tag.loc, f"{quote(tag.text)} with no open tag", "'<Action> NAME'")
        top = self.stack[-1]
        if top.kind != kind:
            raise InputError(tag.loc, f"{quote(tag.text)} closing a {top.opened}",
                             _close(top.kind))
        _end(line, 1, quote(tag.text))
        self.stack.pop()
        if kind == "action":
            top.flush_bare_poses()
            if not top.cycles:
                raise InputError(tag.loc,
                                 f"{quote(tag.text)} closing the empty action "
                                 f"{quote(top.name.text)}",
                                 "at least one <Pose> in the action")
            self.actions.append(ActionNode(top.name.text, tuple(top.properties),
                                           tuple(top.cycles), top.tag.loc))
            return
        parent = self.stack[-1]  # every other tag has a parent, see _check_place
        if kind == "dof":
            parent.dofs.append(DofEntryNode(top.name, tuple(top.properties), top.tag.loc))
        elif kind == "calcpose":
            parent.calc = CalcPoseNode(tuple(top.properties), top.tag.loc)
        elif kind == "pose":
            pose = PoseNode(tuple(top.properties), tuple(top.dofs), top.calc, top.tag.loc)
            (parent.poses if parent.kind == "cycle" else parent.bare_poses).append(pose)
        else:
            if not top.poses:
                raise InputError(tag.loc, f"{quote(tag.text)} closing a <Cycle> with no poses",
                                 "at least one <Pose> in the cycle")
            parent.cycles.append(CycleNode(top.repetitions, tuple(top.properties),
                                           tuple(top.poses), top.tag.loc))

    def _shorthand(self, line: Line) -> None:
        kw, *args = line.tokens
        self._check_place(kw.loc, f"one-line DOF entry {quote(kw.text)}", "dof")
        if not args:
            raise InputError(kw.loc, f"a DOF entry with no name ({quote(kw.text)} alone)",
                             f"'{_SHORTHAND}'")
        name, *values = args
        if not NAME_RE.match(name.text):
            raise InputError(name.loc, f"DOF name {quote(name.text)}", _DOF_RULE)
        if not values:
            raise InputError(line.end, f"the end of the line after DOF {quote(name.text)}",
                             f"a value: '{_SHORTHAND}'")
        if len(values) >= 2 and values[0].text in MERGE_KEYWORDS:
            merge, value = values[0], values[1]
            _end(line, 4, f"'{_SHORTHAND}'")
        elif len(values) == 1:
            merge, value = Token("ABS", values[0].loc), values[0]
        else:
            raise InputError(values[1].loc, f"{quote(values[1].text)} after the value",
                             f"the end of the line: '{_SHORTHAND}'")
        for tok in (merge, value):
            if is_pattern(tok):
                raise InputError(tok.loc, f"label pattern {quote(tok.text)}",
                                 f"'{_SHORTHAND}'")
        call = PropertyCall(Token("SetDOFValue", kw.loc), None, (merge, value), kw.loc,
                            line.text)
        self.stack[-1].dofs.append(DofEntryNode(name, (call,), kw.loc))

    def _property(self, line: Line) -> None:
        call = property_call(line)
        if not self.stack:
            raise InputError(call.loc,
                             f"property line {quote(call.name.text)} outside any action",
                             "'<Action> NAME' before it")
        self.stack[-1].properties.append(call)

    def finish(self, eof: SourceLocation) -> list[ActionNode]:
        if self.stack:
            top = self.stack[-1]
            raise InputError(eof, f"the end of the file inside the {top.opened}",
                             _close(top.kind))
        return self.actions


def _unknown_tag(tok: Token) -> NoReturn:
    m = re.match(r"</?([A-Za-z0-9]*)", tok.text)
    word = m.group(1) if m else ""
    guess = did_you_mean(word, _TAG_NAMES.values()) if word else None
    slash = "/" if tok.text.startswith("</") else ""
    raise InputError(tok.loc, f"unknown tag {quote(tok.text)}",
                     "one of <Action> <Cycle> <Pose> <dof> <dofN> <CalcPose> or a closing "
                     "</...> of them",
                     suggestion=f"<{slash}{guess}>" if guess else None)


def parse_actions(text: str, path: str) -> list[ActionNode]:
    """The actions described in ``text`` (an action description file), in file order."""
    lexed = lex(text, path)
    parser = _Parser()
    for line in lexed.lines:
        parser.line(line)
    return parser.finish(lexed.eof)


#: parsed action files by (path, text): the syntax tree is a pure function of both and
#: immutable, so a file read again unchanged (the shipped library, on every scene load of
#: ``aer explore`` and ``aer live``) is not parsed again; at most ``_PARSED_MAX`` kept
_PARSED: OrderedDict[tuple[str, str], tuple[ActionNode, ...]] = OrderedDict()
_PARSED_MAX: Final = 256
_PARSED_LOCK = threading.Lock()


def read_actions(path: str | os.PathLike[str]) -> list[ActionNode]:
    """:func:`parse_actions` of the file at ``path`` (the file is read every time; its
    parse is reused while its text is unchanged)."""
    name = os.fspath(path)
    key = (name, read_text(path))
    with _PARSED_LOCK:
        hit = _PARSED.get(key)
        if hit is not None:
            _PARSED.move_to_end(key)
            return list(hit)
    nodes = tuple(parse_actions(key[1], name))
    with _PARSED_LOCK:
        _PARSED[key] = nodes
        while len(_PARSED) > _PARSED_MAX:
            _PARSED.popitem(last=False)
    return list(nodes)


def _format_calls(calls: Iterable[PropertyCall], indent: str) -> list[str]:
    return [indent + format_property_call(c) for c in calls]


def format_actions(actions: Iterable[ActionNode]) -> str:
    """Text that :func:`parse_actions` reads back as ``actions`` (locations aside).

    Every cycle is written as an explicit ``<Cycle>``; DOF entries use the block form.
    """
    out: list[str] = []
    for action in actions:
        out.append(f"<Action> {action.name}")
        out += _format_calls(action.properties, "  ")
        for cycle in action.cycles:
            out.append(f"  <Cycle> {cycle.repetitions}")
            out += _format_calls(cycle.properties, "    ")
            for pose in cycle.poses:
                out.append("    <Pose>")
                out += _format_calls(pose.properties, "      ")
                for dof in pose.dofs:
                    out.append(f"      <dof> {dof.dof.text}")
                    out += _format_calls(dof.properties, "        ")
                    out.append("      </dof>")
                if pose.calc is not None:
                    out.append("      <CalcPose>")
                    out += _format_calls(pose.calc.properties, "        ")
                    out.append("      </CalcPose>")
                out.append("    </Pose>")
            out.append("  </Cycle>")
        out.append("</Action>")
    return "".join(line + "\n" for line in out)
