"""Text formats of the project: parsers that check syntax and keep locations (thesis 7.3).

- :mod:`~aer_robot.formats.properties`: property lines of character sketches and animator
  edits (7.3.4, 7.3.5, 8.1.1, Tables 9.1, 9.3, 9.5);
- :mod:`~aer_robot.formats.actions`: action descriptions, Action > Cycle > Pose > DOFEntry
  (7.3.2, 9.2);
- :mod:`~aer_robot.formats.scene`: scenes, i.e. the script's tracks (7.3.1) and what a run
  needs around them;
- :mod:`~aer_robot.formats.posture`: default postures (9.3, Tables 9.2, 9.4, 9.6).

Every parser takes ``(text, path)`` and raises exactly one
:class:`~aer_robot.errors.InputError` (file, line, column, found, expected) on a syntax
error and nothing else; each ``read_*`` twin reads a file first. The node types are in
:mod:`~aer_robot.formats.ast`; docs/formats.md describes the syntax.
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
