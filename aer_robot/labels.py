"""Action labels and label patterns (7.3.2, 7.3.4).

A :class:`Label` names one level of an action, ``(action, cycle, pose, dof, rep)``, fields
that do not apply being -1 (or ""); cycles, poses and repetitions count from zero. A
:class:`LabelPattern` is what edits and sketches write in braces, ``{name cycle pose dof
rep}``: fields left off mean any, ``*``, globs, lists and ranges; in the DOF field a number is
a thesis DOF index, a word a track name or glob, ``@zone`` a body zone. docs/core.md,
"aer_robot/labels.py".
"""

from __future__ import annotations

import fnmatch
import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Final

from aer_robot.errors import InputError, SourceLocation, did_you_mean
from aer_robot.skeleton import ZONES, Skeleton


@dataclass(frozen=True, order=True)
class Label:
    """(name, cycleCnt, poseCnt, DOF, cycleRep) of 7.3.2; -1 / "" where not relevant."""

    action: str
    cycle: int = -1
    pose: int = -1
    dof: str = ""
    rep: int = -1

    def to_json(self) -> dict[str, object]:
        return {"action": self.action, "cycle": self.cycle, "pose": self.pose,
                "dof": self.dof, "rep": self.rep}

    @staticmethod
    def from_json(d: dict[str, object]) -> Label:
        return Label(str(d["action"]), int(d["cycle"]), int(d["pose"]),  # type: ignore[call-overload]
                     str(d["dof"]), int(d["rep"]))  # type: ignore[call-overload]

    def __str__(self) -> str:
        parts = [self.action]
        for v in (self.cycle, self.pose):
            parts.append("*" if v < 0 else str(v))
        parts.append(self.dof or "*")
        if self.rep >= 0:
            parts.append(str(self.rep))
        return "{" + " ".join(parts) + "}"


@dataclass(frozen=True)
class IntSet:
    """A set of non-negative integers from ``*``, ``3``, ``1-4`` or lists of those."""

    values: frozenset[int] | None = None  # None = any

    def __contains__(self, v: int) -> bool:
        return self.values is None or v in self.values

    @property
    def any(self) -> bool:
        return self.values is None


_RANGE: Final = re.compile(r"^(\d+)(?:-(\d+))?$")


def _parse_intset(text: str, loc: SourceLocation, what: str) -> IntSet:
    if text == "*":
        return IntSet(None)
    out: set[int] = set()
    for part in text.split(","):
        m = _RANGE.match(part.strip())
        if not m:
            raise InputError(loc, repr(part),
                             f"a {what}: '*', a number, a range like 1-3 or a list")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) else lo
        if hi < lo:
            raise InputError(loc, f"range {part!r}", "a range whose end is not below its start")
        out.update(range(lo, hi + 1))
    return IntSet(frozenset(out))


@dataclass(frozen=True)
class LabelPattern:
    """A brace pattern ``{name cycle pose dof rep}``; ``depth`` is how many of the first four
    fields were given (1 = action level ... 4 = DOFEntry level)."""

    name: str = "*"
    cycle: IntSet = field(default_factory=IntSet)
    pose: IntSet = field(default_factory=IntSet)
    dofs: tuple[str, ...] | None = None  # resolved track names; None = any
    rep: IntSet = field(default_factory=IntSet)
    depth: int = 1
    text: str = "{*}"
    missing: tuple[str, ...] = ()  # DOFs the pattern names that this robot lacks

    def matches_action(self, action_name: str) -> bool:
        return fnmatch.fnmatchcase(action_name, self.name)

    def matches_dof(self, track: str) -> bool:
        return self.dofs is None or track in self.dofs

    def matches(self, label: Label) -> bool:
        """Whether a label at DOFEntry level lies under the node this pattern addresses."""
        if not self.matches_action(label.action):
            return False
        if self.depth >= 2 and label.cycle >= 0 and label.cycle not in self.cycle:
            return False
        if self.depth >= 3 and label.pose >= 0 and label.pose not in self.pose:
            return False
        if self.depth >= 4 and label.dof and not self.matches_dof(label.dof):
            return False
        return not (label.rep >= 0 and label.rep not in self.rep)

    def __str__(self) -> str:
        return self.text


ANY_ACTION: Final = LabelPattern()


def _resolve_dofs(
    text: str, skeleton: Skeleton, loc: SourceLocation
) -> tuple[tuple[str, ...] | None, tuple[str, ...]]:
    if text == "*":
        return None, ()
    names: list[str] = []
    missing: list[str] = []
    for part in (p.strip() for p in text.split(",")):
        if not part:
            raise InputError(loc, "an empty DOF list item", "a DOF name, index or range")
        m = _RANGE.match(part)
        if m:
            lo = int(m.group(1))
            hi = int(m.group(2)) if m.group(2) else lo
            if hi < lo:
                raise InputError(loc, f"range {part!r}", "a range whose end is not below its start")
            for idx in range(lo, hi + 1):
                mapped = skeleton.thesis_index_map.get(idx)
                if mapped:
                    names.extend(mapped)
                else:
                    missing.append(f"thesis DOF {idx}")
        elif part.startswith("@"):
            zone = part[1:]
            if zone not in ZONES:
                raise InputError(loc, f"zone {zone!r}", f"one of {', '.join(ZONES)}",
                                 suggestion=did_you_mean(zone, ZONES))
            names.extend(skeleton.zone_dofs(zone))
        elif any(ch in part for ch in "*?["):
            hits = fnmatch.filter(skeleton.track_names, part)
            if not hits:
                missing.append(part)
            names.extend(hits)
        elif part in skeleton.track_index_map:
            names.append(part)
        else:
            missing.append(part)
    unique = tuple(dict.fromkeys(names))
    return unique, tuple(missing)


def parse_pattern(
    text: str, skeleton: Skeleton, loc: SourceLocation, *, strict_dofs: bool = False
) -> LabelPattern:
    """Parse the inside or whole of a brace pattern.

    Whitespace separates fields; commas join list items (``20-22, 29-31`` is one field).
    DOFs this robot lacks are recorded in ``missing`` (the planner reports them), unless
    ``strict_dofs`` asks for an error with a did-you-mean.
    """
    body = text.strip()
    if body.startswith("{"):
        if not body.endswith("}"):
            raise InputError(loc, repr(text), "a label pattern closed with '}'")
        body = body[1:-1]
    body = re.sub(r"\s*,\s*", ",", body.strip())
    fields = body.split()
    if not fields:
        raise InputError(loc, "an empty label pattern {}", "at least an action name or '*'")
    if len(fields) > 5:
        raise InputError(loc, f"{len(fields)} fields", "at most 5: {name cycle pose dof rep}")
    name = fields[0]
    if not re.fullmatch(r"[A-Za-z0-9_*?.\-\[\]]+", name):
        raise InputError(loc, f"action name {name!r}", "letters, digits, _ - . or wildcards")
    cycle = _parse_intset(fields[1], loc, "cycle number") if len(fields) > 1 else IntSet()
    pose = _parse_intset(fields[2], loc, "pose number") if len(fields) > 2 else IntSet()
    dofs: tuple[str, ...] | None = None
    missing: tuple[str, ...] = ()
    if len(fields) > 3:
        dofs, missing = _resolve_dofs(fields[3], skeleton, loc)
        if strict_dofs and missing:
            raise InputError(loc, f"DOF {missing[0]!r}", f"a DOF of robot {skeleton.robot}",
                             suggestion=did_you_mean(missing[0], skeleton.track_names))
    rep = _parse_intset(fields[4], loc, "repetition number") if len(fields) > 4 else IntSet()
    return LabelPattern(name=name, cycle=cycle, pose=pose, dofs=dofs, rep=rep,
                        depth=min(len(fields), 4), text="{" + " ".join(fields) + "}",
                        missing=missing)


def labels_matching(pattern: LabelPattern, labels: Iterable[Label]) -> list[Label]:
    return [lb for lb in labels if pattern.matches(lb)]
