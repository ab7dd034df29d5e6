"""The one tokeniser behind every text format of the project (thesis 7.3 script files).

Action descriptions, animator edits and character sketches (7.3.2, 7.3.4, 7.3.5, Tables
9.1-9.6) share these lexical rules: lines split at ``\\n`` (CRLF and a BOM accepted), tokens
separated by whitespace, ``#`` comments where a token begins, ``{...}`` one token with
``braces=True``, blank lines dropped. Columns are 1-based code points; numbers as the thesis
writes them (``.9``, ``-.3``, ``1.``), no ``nan``/``inf``. The rules in full:
docs/formats.md, "Common rules" and "aer_robot/formats/lexer.py".
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from aer_robot.errors import InputError, SourceLocation
from aer_robot.formats.ast import Token

NUMBER_RE: Final = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?\Z")
INTEGER_RE: Final = re.compile(r"[0-9]+\Z")
IDENT_RE: Final = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
# Names that label patterns can address (action names, aliases, tracks, objects): no glob
# characters, no spaces, no braces.
NAME_RE: Final = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.\-]*\Z")
NAME_RULE: Final = "a name of letters, digits, _ . - (not starting with . or -)"

_MAX_QUOTE: Final = 40


def quote(text: str) -> str:
    """``text`` quoted for an error message, shortened when long."""
    if len(text) > _MAX_QUOTE:
        text = text[: _MAX_QUOTE - 3] + "..."
    return repr(text)


@dataclass(frozen=True)
class Line:
    """One non-blank line: its tokens, its text without the comment, where it ends."""

    number: int
    tokens: tuple[Token, ...]
    text: str
    indent: int
    end: SourceLocation

    @property
    def loc(self) -> SourceLocation:
        return self.tokens[0].loc


@dataclass(frozen=True)
class Lexed:
    """The lines of a file and the place just past its last token (for end-of-file errors)."""

    lines: tuple[Line, ...]
    eof: SourceLocation


#: a maximal run of non-whitespace (``\s`` is ``str.isspace``'s set for str patterns)
_WORD_RE: Final = re.compile(r"\S+")


def _lex_plain(raw: str, number: int, path: str) -> tuple[list[Token], int]:
    """The tokens of a line without braces, and where its comment starts: the same rules
    as the character loop of :func:`_lex_line` (a token is a maximal run of non-whitespace;
    ``#`` starts a comment where a token starts), by one regex scan."""
    tokens: list[Token] = []
    if "#" not in raw:
        # no comment: str.split's words (the same whitespace set), each found after the last
        pos = 0
        for text in raw.split():
            pos = raw.find(text, pos)
            tokens.append(Token(text, SourceLocation(path, number, pos + 1)))
            pos += len(text)
        return tokens, len(raw)
    for m in _WORD_RE.finditer(raw):
        text = m.group()
        if text[0] == "#":
            return tokens, m.start()
        tokens.append(Token(text, SourceLocation(path, number, m.start() + 1)))
    return tokens, len(raw)


def _lex_line(raw: str, number: int, path: str, braces: bool) -> Line | None:
    if not braces or ("{" not in raw and "}" not in raw):
        tokens, stop = _lex_plain(raw, number, path)
    else:
        tokens, stop = _lex_braces(raw, number, path)
    if not tokens:
        return None
    body = raw[:stop].rstrip()
    indent = len(body) - len(body.lstrip())
    return Line(
        number=number,
        tokens=tuple(tokens),
        text=body.strip(),
        indent=indent,
        end=SourceLocation(path, number, len(body) + 1),
    )


def _lex_braces(raw: str, number: int, path: str) -> tuple[list[Token], int]:
    """The tokens of a line with braces (label patterns), character by character."""
    braces = True
    tokens: list[Token] = []
    n = len(raw)
    stop = n
    i = 0
    while i < n:
        c = raw[i]
        if c.isspace():
            i += 1
            continue
        if c == "#":
            stop = i
            break
        loc = SourceLocation(path, number, i + 1)
        if braces and c == "{":
            close = raw.find("}", i + 1)
            inner_open = raw.find("{", i + 1)
            if inner_open >= 0 and (close < 0 or inner_open < close):
                raise InputError(
                    SourceLocation(path, number, inner_open + 1),
                    f"a '{{' inside the label pattern opened at column {i + 1}",
                    "'}' closing the first pattern (patterns do not nest)",
                )
            if close < 0:
                raise InputError(
                    loc,
                    f"an unclosed label pattern {quote(raw[i:].rstrip())}",
                    "'}' closing the label pattern on the same line",
                )
            tokens.append(Token(raw[i : close + 1], loc))
            i = close + 1
            continue
        if braces and c == "}":
            raise InputError(loc, "a stray '}'", "a '{' opening a label pattern before it")
        j = i
        while j < n and not raw[j].isspace() and not (braces and raw[j] in "{}"):
            j += 1
        tokens.append(Token(raw[i:j], loc))
        i = j
    return tokens, stop


def lex(text: str, path: str, *, braces: bool = True) -> Lexed:
    """Split ``text`` into non-blank :class:`Line` s of tokens (see the module docstring)."""
    if text.startswith("\ufeff"):
        text = text[1:]
    lines: list[Line] = []
    for index, raw in enumerate(text.split("\n")):
        line = _lex_line(raw.removesuffix("\r"), index + 1, path, braces)
        if line is not None:
            lines.append(line)
    eof = lines[-1].end if lines else SourceLocation(path, 1, 1)
    return Lexed(tuple(lines), eof)


def is_pattern(token: Token) -> bool:
    """Whether ``token`` is a brace label pattern (only the lexer makes tokens with '{')."""
    return token.text.startswith("{")


def parse_number(token: Token, expected: str = "a number") -> float:
    """The finite number ``token`` spells in the thesis's notation, else an InputError.

    ``expected`` is the message's "expected" phrase, e.g. ``"a number for the start time"``.
    """
    if NUMBER_RE.match(token.text):
        value = float(token.text)
        if math.isfinite(value):
            return value
        raise InputError(token.loc, f"{quote(token.text)}, which is too large",
                         f"{expected} (a finite one)")
    raise InputError(token.loc, quote(token.text), expected)


def read_text(path: str | os.PathLike[str]) -> str:
    """The UTF-8 text of ``path``; unreadable or undecodable files raise InputError there."""
    name = os.fspath(path)
    try:
        data = Path(name).read_bytes()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(SourceLocation(name), f"a file that cannot be read ({reason})",
                         "a readable text file") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line_start = data.rfind(b"\n", 0, exc.start) + 1
        line = data.count(b"\n", 0, exc.start) + 1
        column = len(data[line_start : exc.start].decode("utf-8", "replace")) + 1
        raise InputError(
            SourceLocation(name, line, column),
            f"byte 0x{data[exc.start]:02x} that is not UTF-8",
            "UTF-8 text",
        ) from None
