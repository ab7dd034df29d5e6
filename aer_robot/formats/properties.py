"""Property lines: animator edits and character sketches (thesis 7.3.4, 7.3.5, 8.1.1, 9.3).

An edit ``(name_P, L, merge, params)`` (7.3.4) is written ``Name [{pattern}] [args...]``
(Tables 9.1, 9.3, 9.5), or as in 8.1.1 without braces (``SetDuration Wave 0 1 ABS 4``: the
words before the first merge keyword become the pattern ``{Wave 0 1}``). Syntax only: the
pattern is interpreted by ``aer_robot.labels``, names and parameters are bound by
``aer_robot.properties``. :func:`property_call` is the one place for the line grammar.
docs/formats.md, "Property lines" and "aer_robot/formats/properties.py".
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from typing import Final

from aer_robot.errors import InputError
from aer_robot.formats.ast import PropertyCall, Token
from aer_robot.formats.lexer import IDENT_RE, Line, is_pattern, lex, quote, read_text

MERGE_KEYWORDS: Final = ("ABS", "REL", "AVG", "ADD")
# The thesis's transition-curve line (6.1.2) is the one property name starting with a digit.
DIGIT_NAMES: Final = ("2DHermite",)
_NAME_RULE: Final = "a property name (letters, digits and _, not starting with a digit)"


def is_property_name(text: str) -> bool:
    return bool(IDENT_RE.match(text)) or text in DIGIT_NAMES


def property_call(line: Line) -> PropertyCall:
    """The :class:`PropertyCall` a lexed line spells (``Name [{pattern}] [args...]``)."""
    name, *rest = line.tokens
    if is_pattern(name):
        raise InputError(name.loc, f"label pattern {quote(name.text)} at the start of the line",
                         "a property name before the label pattern")
    if not is_property_name(name.text):
        raise InputError(name.loc, f"property name {quote(name.text)}", _NAME_RULE)
    pattern: Token | None = None
    if rest and is_pattern(rest[0]):
        pattern, *rest = rest
    for tok in rest:
        if is_pattern(tok):
            where = "a second label pattern" if pattern else "a label pattern after arguments"
            raise InputError(tok.loc, f"{where} {quote(tok.text)}",
                             "at most one label pattern, right after the property name")
    if pattern is None:
        first_merge = next((i for i, t in enumerate(rest) if t.text in MERGE_KEYWORDS), 0)
        if first_merge > 0:
            fields = rest[:first_merge]
            pattern = Token("{" + " ".join(t.text for t in fields) + "}", fields[0].loc)
            rest = rest[first_merge:]
    return PropertyCall(name=name, pattern=pattern, args=tuple(rest), loc=name.loc,
                        line_text=line.text)


def parse_property_lines(text: str, path: str) -> list[PropertyCall]:
    """The property lines of a character sketch (.sketch) or an edit file (.edits)."""
    return [property_call(line) for line in lex(text, path).lines]


def read_property_lines(path: str | os.PathLike[str]) -> list[PropertyCall]:
    """:func:`parse_property_lines` of the file at ``path``."""
    return parse_property_lines(read_text(path), os.fspath(path))


def format_property_call(call: PropertyCall) -> str:
    """One line that parses back to ``call`` (locations aside)."""
    words = [call.name.text]
    if call.pattern is not None:
        words.append(call.pattern.text)
    words.extend(t.text for t in call.args)
    return " ".join(words)


def format_property_lines(calls: Iterable[PropertyCall]) -> str:
    """Text that :func:`parse_property_lines` reads back as ``calls``."""
    return "".join(format_property_call(c) + "\n" for c in calls)
