"""Posture files: default postures of character sketches (thesis 9.3, Tables 9.2, 9.4, 9.6).

One ``Key value [value...]`` per line, the shape solver's low-level parameters (9.3), kept
in file order with repeated keys (Table 9.4 sets ``LArmAngle`` twice; the later one wins in
the solver). Syntax only: keys are not checked and values not converted here. A sketch loads
such a file with ``SetCharShapeParam {*} 1 load oldMan.shp``. docs/formats.md, "Posture
files".
"""

from __future__ import annotations

import os
import re
from collections.abc import Iterable
from typing import Final

from aer_robot.errors import InputError
from aer_robot.formats.ast import PostureEntry
from aer_robot.formats.lexer import lex, quote, read_text

_KEY_RE: Final = re.compile(r"[A-Za-z_][A-Za-z0-9_.\-]*\Z")


def parse_posture(text: str, path: str) -> list[PostureEntry]:
    """The ``Key value [value...]`` entries of a posture file, in file order."""
    entries: list[PostureEntry] = []
    for line in lex(text, path, braces=False).lines:
        key, *values = line.tokens
        if not _KEY_RE.match(key.text):
            raise InputError(key.loc, f"posture key {quote(key.text)}",
                             "a posture key (a name starting with a letter or _)")
        if not values:
            raise InputError(line.end, f"the end of the line after key {quote(key.text)}",
                             f"a value: '{key.text} VALUE [VALUE...]'")
        entries.append(PostureEntry(key, tuple(values), key.loc))
    return entries


def read_posture(path: str | os.PathLike[str]) -> list[PostureEntry]:
    """:func:`parse_posture` of the file at ``path``."""
    return parse_posture(read_text(path), os.fspath(path))


def format_posture(entries: Iterable[PostureEntry]) -> str:
    """Text that :func:`parse_posture` reads back as ``entries`` (locations aside)."""
    return "".join(
        " ".join([e.key.text, *(v.text for v in e.values)]) + "\n" for e in entries
    )
