"""What the text parsers produce: positioned, uninterpreted syntax (7.3).

Parsers (``aer_robot.formats.*``) only check syntax. Binding a :class:`PropertyCall` to a
property class of the registry (name lookup with did-you-mean, parameter types, merge
flags) happens in ``aer_robot.properties``, which raises :class:`~aer_robot.errors.InputError`
at the token's own location. Every node keeps its :class:`SourceLocation`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from aer_robot.errors import SourceLocation


@dataclass(frozen=True)
class Token:
    """A word of a property line with where it starts."""

    text: str
    loc: SourceLocation


@dataclass(frozen=True)
class PropertyCall:
    """``Name [{pattern}] [args...]`` as written; ``pattern`` is the brace text (or the
    unbraced label fields of 8.1.1) and None when the line has none."""

    name: Token
    pattern: Token | None
    args: tuple[Token, ...]
    loc: SourceLocation
    line_text: str = ""


@dataclass(frozen=True)
class DofEntryNode:
    dof: Token
    properties: tuple[PropertyCall, ...]
    loc: SourceLocation


@dataclass(frozen=True)
class CalcPoseNode:
    """A ``<CalcPose>`` block (9.2): shape-solver properties for the pose."""

    properties: tuple[PropertyCall, ...]
    loc: SourceLocation


@dataclass(frozen=True)
class PoseNode:
    properties: tuple[PropertyCall, ...]
    dofs: tuple[DofEntryNode, ...]
    calc: CalcPoseNode | None
    loc: SourceLocation


@dataclass(frozen=True)
class CycleNode:
    repetitions: int
    properties: tuple[PropertyCall, ...]
    poses: tuple[PoseNode, ...]
    loc: SourceLocation


@dataclass(frozen=True)
class ActionNode:
    name: str
    properties: tuple[PropertyCall, ...]
    cycles: tuple[CycleNode, ...]
    loc: SourceLocation


@dataclass(frozen=True)
class ScriptEntry:
    """One action placed on a script track: at ``start_s`` perform ``action`` (a name of
    an action file), optionally under the instance name ``alias`` used by label patterns."""

    start_s: float
    action: Token
    alias: str | None
    loc: SourceLocation


@dataclass(frozen=True)
class ScriptTrackNode:
    name: str
    entries: tuple[ScriptEntry, ...]
    loc: SourceLocation


@dataclass(frozen=True)
class WorldObject:
    name: str
    position_m: tuple[float, float, float]
    loc: SourceLocation


@dataclass(frozen=True)
class ShoveNode:
    """An external force from the scene (a shove, 6.3.4): used by the simulator."""

    body: str
    force_n: tuple[float, float, float]
    start_s: float
    duration_s: float
    loc: SourceLocation


@dataclass(frozen=True)
class AudioNode:
    """``audio FILE [offset S]``: the recording a scene plays to (issue 15.4); ``offset_s``
    is the plan time of the file's first sample."""

    file: Token
    offset_s: float
    loc: SourceLocation


@dataclass(frozen=True)
class SceneNode:
    """A scene: robot, where action files live, script tracks, sketches, edits, world."""

    path: str
    robot: Token | None
    action_paths: tuple[Token, ...]
    tracks: tuple[ScriptTrackNode, ...]
    sketches: tuple[Token, ...]
    edits: tuple[Token, ...]
    objects: tuple[WorldObject, ...]
    shoves: tuple[ShoveNode, ...]
    settings: dict[str, Token] = field(default_factory=dict)
    audio: AudioNode | None = None


@dataclass(frozen=True)
class PostureEntry:
    """``Key value [value...]`` of a posture file (Tables 9.2, 9.4, 9.6)."""

    key: Token
    values: tuple[Token, ...]
    loc: SourceLocation
