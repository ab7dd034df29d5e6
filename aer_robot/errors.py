"""One root exception for the project, with a class per layer.

Input errors carry where they happened (file, line, column), what was found and what was
expected, plus an optional did-you-mean suggestion, so the command line can print one clear
message and nothing is half-applied.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable
from dataclasses import dataclass


class AerError(Exception):
    """Root of every error this project raises on purpose."""


@dataclass(frozen=True)
class SourceLocation:
    """A place in a text file: 1-based line and column."""

    path: str
    line: int = 0
    column: int = 0

    def __str__(self) -> str:
        if self.line <= 0:
            return self.path
        if self.column <= 0:
            return f"{self.path}:{self.line}"
        return f"{self.path}:{self.line}:{self.column}"


class InputError(AerError):
    """A malformed input file or argument.

    The message reads ``FILE:LINE:COL: found X, expected Y (did you mean Z?)``.
    """

    def __init__(
        self,
        location: SourceLocation,
        found: str,
        expected: str,
        *,
        suggestion: str | None = None,
    ) -> None:
        self.location = location
        self.found = found
        self.expected = expected
        self.suggestion = suggestion
        msg = f"{location}: found {found}, expected {expected}"
        if suggestion:
            msg += f" (did you mean {suggestion!r}?)"
        super().__init__(msg)


class PlanError(AerError):
    """The planner cannot honour the request (e.g. a synchronisation overlap, 8.1.3)."""


class SkeletonError(AerError):
    """A robot's skeleton description is inconsistent."""


class CurveError(AerError):
    """A transition curve is invalid (e.g. its time curve folds back, 6.1.2)."""


def did_you_mean(word: str, choices: Iterable[str]) -> str | None:
    """The closest of ``choices`` to ``word``, or None when nothing is close."""
    matches = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    if not matches:
        lowered = {c.lower(): c for c in choices}
        if word.lower() in lowered:
            return lowered[word.lower()]
        return None
    return matches[0]
