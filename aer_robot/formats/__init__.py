"""Text formats of the project: parsers that check syntax and keep locations (thesis 7.3).

``properties`` (property lines of sketches and edits), ``actions`` (action descriptions),
``scene`` (scenes: the script's tracks and what a run needs) and ``posture`` (default
postures); node types in ``ast``, the tokeniser in ``lexer``. Every parser takes ``(text,
path)`` and raises exactly one :class:`~aer_robot.errors.InputError` (file, line, column,
found, expected) on a syntax error; each ``read_*`` twin reads a file first. docs/formats.md
describes the syntax.
"""

from aer_robot.formats.actions import format_actions, parse_actions, read_actions
from aer_robot.formats.posture import format_posture, parse_posture, read_posture
from aer_robot.formats.properties import (
    MERGE_KEYWORDS,
    format_property_lines,
    parse_property_lines,
    read_property_lines,
)
from aer_robot.formats.scene import format_scene, parse_scene, read_scene

__all__ = [
    "MERGE_KEYWORDS",
    "format_actions",
    "format_posture",
    "format_property_lines",
    "format_scene",
    "parse_actions",
    "parse_posture",
    "parse_property_lines",
    "parse_scene",
    "read_actions",
    "read_posture",
    "read_property_lines",
    "read_scene",
]
