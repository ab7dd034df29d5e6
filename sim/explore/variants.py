"""The variants of an exploration: sketches x edits files x varied lines (thesis 1.2, 9.3).

An axis is a list of choices and a variant takes one from each: ``--sketch`` (``none``: no
sketch), ``--edits`` (``none``: no edits file) and each ``--vary 'LINE'``, an edit line with
one bracketed value list (``SetTension {* * * r_shoulder_*} ABS [50, 150, 400]``). Every
variant is planned from one edits file of its own, ``ID.edits``, holding its edits file's
lines and its varied lines, so re-planning with that file gives the same plan.
"""

from __future__ import annotations

import itertools
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

from aer_robot.errors import InputError, SourceLocation
from aer_robot.formats.properties import parse_property_lines
from aer_robot.shipped import find_named

#: the word that stands for "no sketch" / "no edits file" on an axis
NONE: Final = "none"
_LIST = re.compile(r"\[([^\[\]]*)\]")


@dataclass(frozen=True)
class VaryLine:
    """One ``--vary`` line: the text before and after its value list, and the values."""

    source: str  # where it was given, for messages: "--vary 1"
    before: str
    after: str
    values: tuple[str, ...]

    def line(self, value: str) -> str:
        return f"{self.before}{value}{self.after}"

    @property
    def template(self) -> str:
        return f"{self.before}[{', '.join(self.values)}]{self.after}"


def parse_vary(text: str, index: int = 1) -> VaryLine:
    """A ``--vary`` line; InputError (exit 2) naming the option, the column and what was
    expected. The line with its first value must be a property line (docs/formats.md)."""
    where = f"--vary {index}"
    expected = ("an edit line with one bracketed value list, e.g. "
                "'SetTension {* * * r_shoulder_*} ABS [50, 150, 400]'")
    if "\n" in text or "#" in text:
        raise InputError(SourceLocation(where, 1, 1), "a line break or comment", expected)
    found = [m for m in _LIST.finditer(text) if not _inside_braces(text, m.start())]
    if not found:
        raise InputError(SourceLocation(where, 1, 1), f"no [value, ...] list in {text!r}",
                         expected)
    if len(found) > 1:
        raise InputError(SourceLocation(where, 1, found[1].start() + 1),
                         f"a second value list in {text!r}", expected)
    m = found[0]
    if "[" in text[:m.start()] + text[m.end():] or "]" in text[:m.start()] + text[m.end():]:
        raise InputError(SourceLocation(where, 1, m.start() + 1), f"an unbalanced bracket in "
                         f"{text!r}", expected)
    values = tuple(v.strip() for v in m.group(1).split(","))
    if not values or any(not v for v in values):
        raise InputError(SourceLocation(where, 1, m.start() + 1),
                         f"an empty value in [{m.group(1)}]", "values separated by commas")
    if len(set(values)) != len(values):
        raise InputError(SourceLocation(where, 1, m.start() + 1),
                         f"a value given twice in [{m.group(1)}]", "distinct values")
    vary = VaryLine(where, text[:m.start()], text[m.end():], values)
    for v in values:  # each line must parse; binding it to the script is the variant's work
        calls = parse_property_lines(vary.line(v) + "\n", where)
        if len(calls) != 1:
            raise InputError(SourceLocation(where, 1, 1), f"{len(calls)} property lines",
                             "one edit line")
    return vary


def _inside_braces(text: str, pos: int) -> bool:
    return text.count("{", 0, pos) > text.count("}", 0, pos)


@dataclass(frozen=True)
class Variant:
    """One variant: its id (``v01``...), its sketch and edits file (None: none), its varied
    lines (the value chosen from each ``--vary``) and the text of its ``ID.edits``."""

    id: str
    sketch: str | None
    edits: str | None
    vary: tuple[tuple[VaryLine, str], ...]
    edits_text: str = field(repr=False, default="")

    @property
    def edits_name(self) -> str:
        return f"{self.id}.edits"

    @property
    def vary_values(self) -> tuple[str, ...]:
        return tuple(v for _, v in self.vary)

    def describe(self) -> str:
        parts = [f"sketch {self.sketch or NONE}", f"edits {_short(self.edits)}"]
        parts += [f"{v.source}={val}" for v, val in self.vary]
        return ", ".join(parts)


def _short(path: str | None) -> str:
    return NONE if path is None else Path(path).name


def resolve_sketch(name: str) -> str | None:
    """A ``--sketch`` as given (a shipped name or a path, checked now: exit 2 if unknown),
    an absolute path for a file (the workers' folder may differ), None for ``none``."""
    if name == NONE:
        return None
    path = find_named("sketches", name, (".sketch",))
    return str(path.resolve()) if Path(name).is_file() else name


def resolve_edits(name: str) -> str | None:
    """An ``--edits`` file (checked now), its absolute path; None for ``none``."""
    if name == NONE:
        return None
    return str(find_named("edits", name, (".edits",), (Path.cwd(),)).resolve())


def edits_text(scene: str, variant_id: str, sketch: str | None, edits: str | None,
               vary: Sequence[tuple[VaryLine, str]]) -> str:
    """The text of a variant's ``ID.edits``: a header saying what it is and how to re-plan
    it, the lines of its edits file, then its varied lines (applied last, so they win)."""
    sk = f" --sketch {sketch}" if sketch else ""
    lines = [f"# aer explore: variant {variant_id} of {scene}",
             f"# re-plan: aer plan {scene}{sk} --edits {variant_id}.edits"]
    if edits is not None:
        lines.append(f"# from {Path(edits).name}:")
        lines += Path(edits).read_text(encoding="utf-8").splitlines()
    for v, value in vary:
        lines.append(f"# {v.source}: {v.template}")
        lines.append(v.line(value))
    return "\n".join(lines) + "\n"


def variants(scene: str, sketches: Sequence[str], edits: Sequence[str],
             vary: Sequence[str]) -> list[Variant]:
    """The product of the axes, in order (sketch slowest, the last ``--vary`` fastest).
    Every name is checked before any variant runs (exit 2 on a bad one)."""
    sk_axis = [resolve_sketch(s) for s in sketches] or [None]
    ed_axis = [resolve_edits(e) for e in edits] or [None]
    vary_lines = [parse_vary(v, i + 1) for i, v in enumerate(vary)]
    _no_repeats("--sketch", sketches)
    _no_repeats("--edits", edits)
    combos = [(sk, ed, vals) for sk in sk_axis for ed in ed_axis
              for vals in itertools.product(*[[(v, val) for val in v.values]
                                               for v in vary_lines])]
    width = max(2, len(str(len(combos))))
    out = []
    for k, (sk, ed, vals) in enumerate(combos, start=1):
        vid = f"v{k:0{width}d}"
        out.append(Variant(vid, sk, ed, vals, edits_text(scene, vid, sk, ed, vals)))
    return out


def _no_repeats(option: str, given: Sequence[str]) -> None:
    seen: set[str] = set()
    for g in given:
        if g in seen:
            raise InputError(SourceLocation(option), f"{g!r} given twice",
                             f"each {option} once (each is one choice of the axis)")
        seen.add(g)


__all__ = ["NONE", "Variant", "VaryLine", "edits_text", "parse_vary", "resolve_edits",
           "resolve_sketch", "variants"]
