"""Value and timing properties (thesis 5.1, 8.1-8.3, Table 7.8).

Values (5.1): SetDOFValue / SetDOFAngle. Timing (8.1-8.2): SetDuration, SetHoldTime,
VarySuccession, Synchronize, SetRhythm, SyncToBeats (8.3 on the beats of a scene's audio).
A rhythm follows the sketch's tempo, and actions on a beat layer on their own DOFs (M2, 8.3).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, ClassVar

import numpy as np

from aer_robot.actions import Node
from aer_robot.brep import (
    MAX_PLAN_DURATION_S,
)
from aer_robot.errors import InputError, SourceLocation
from aer_robot.formats.ast import Token
from aer_robot.properties.base import (
    Category,
    Channel,
    Combine,
    Level,
    Param,
    Property,
    parse_number,
    register,
)
from aer_robot.properties.composite import CompositeProperty
from aer_robot.properties.support import (
    note_provenance,
    refuse_negative,
    refuse_result,
)
from aer_robot.timeplanner import BeatSync, SyncLink, TimeSync

if TYPE_CHECKING:
    from aer_robot.mpi import PlanContext


# ---------------------------------------------------------------------------------------
# Values (5.1)
# ---------------------------------------------------------------------------------------


@register
class SetDOFValue(Property):
    name = "SetDOFValue"
    aliases = ("SetDOFAngle",)
    category = Category.SHAPE
    min_level = Level.DOF
    combine_types = (Combine.ABS, Combine.REL, Combine.ADD)
    params = (Param("value", doc="radians for a joint (or with a 'deg' suffix), the "
                                 "signal's unit for a signal track"),)
    numeric = ("value",)
    writes = ("value",)
    doc = "Desired value of a DOF (or signal) at the end of the transition (5.1)."

    def apply(self, ctx: PlanContext, node: Node) -> None:
        e = ctx.element(node)
        if e is None:
            return
        m = self.merged.get("value")
        if m is None:
            return
        if m.absolute:
            e.value = m.offset
        elif e.value is not None:
            e.value = m(e.value)
        else:
            return  # relative edit of an entry that sets no value: nothing to scale
        note_provenance(e, "value", self)


# ---------------------------------------------------------------------------------------
# Timing (8.1-8.2)
# ---------------------------------------------------------------------------------------


class _TimeLength(Property):
    category = Category.TIMING
    min_level = Level.DOF
    combine_types = (Combine.ABS, Combine.REL)
    params = (Param("value", doc="seconds (ABS) or a factor (REL)"),
              Param("mode", "choice", choices=("cascade", "local"), default="cascade",
                    optional=True, doc="'local' keeps later elements' starts (8.2.1)"))
    numeric = ("value",)
    attr: ClassVar[str] = "duration_s"
    default_s: ClassVar[float] = 1.0

    def apply(self, ctx: PlanContext, node: Node) -> None:
        e = ctx.element(node)
        if e is None:
            return
        new = self.memo.get("length_s")  # checked once per (merged) instance
        if new is None:
            what = "duration" if self.attr == "duration_s" else "hold"
            refuse_negative(self, "value", f"{what} in seconds")
            new = self.effect("value", self.default_s)
            refuse_result(self, new, what, MAX_PLAN_DURATION_S, "s", e.label)
            self.memo["length_s"] = new
        setattr(e, self.attr, new)
        note_provenance(e, self.attr, self)
        if self.values.get("mode") == "local":
            e.tags["local_scale"] = False


@register
class SetDuration(_TimeLength):
    name = "SetDuration"
    attr = "duration_s"
    default_s = 1.0
    writes = ("duration_s",)
    doc = "Transition time to the pose (8.1.1): ABS seconds or REL factor."


@register
class SetHoldTime(_TimeLength):
    name = "SetHoldTime"
    aliases = ("SetHold",)
    attr = "hold_s"
    default_s = 0.0
    writes = ("hold_s",)
    doc = "How long the pose is held after its transition (8.1.1): ABS seconds or REL factor."


@register
class VarySuccession(Property):
    name = "VarySuccession"
    category = Category.TIMING
    min_level = Level.POSE
    combine_types = (Combine.ABS, Combine.ADD)
    params = (Param("direction", "choice", choices=("normal", "reverse", "none")),
              Param("offset_s", doc="delay per joint step along the hierarchy"))
    numeric = ("offset_s",)
    writes = ("start_s",)
    doc = ("Offsets joints' start times by k x offset along the joint hierarchy, from the "
           "base of the spine out (normal) or from the extremities in (reverse), all "
           "branches in parallel (8.2.1).")

    def apply(self, ctx: PlanContext, node: Node) -> None:
        offset = self.effect("offset_s", 0.0)
        direction = self.values["direction"]
        if direction == "none" or offset == 0.0:
            return
        sk = ctx.skeleton
        joints = [(c, ctx.elements[c]) for c in node.children
                  if c in ctx.elements and not sk.is_signal(c.track)]
        if not joints:
            return
        depths = {c.track: sk.dof_depth(c.track) for c, _ in joints}
        lo, hi = min(depths.values()), max(depths.values())
        for c, e in joints:
            k = depths[c.track] - lo if direction == "normal" else hi - depths[c.track]
            if k:
                e.start_s += k * offset
                note_provenance(e, "start_s", self)
        ctx.brep.touched()


@register
class Synchronize(Property):
    name = "Synchronize"
    category = Category.TIMING
    min_level = Level.ACTION
    combinable = False
    params = (Param("kind", "choice", choices=("start", "end", "relative", "time")),
              Param("reference", "word", doc="base action's name, or a time in s for 'time'"),
              Param("option", "word", default="", optional=True,
                    doc="offset in s for start/end/relative; scaling option 1-3 for time"))
    doc = ("Links this action to another (start together, end together, keep relative "
           "spacing) or to a time point with the three scaling options of 8.1.3.")

    def apply(self, ctx: PlanContext, node: Node) -> None:
        kind = self.values["kind"]
        ref = str(self.values["reference"])
        opt = str(self.values.get("option") or "")
        loc = self.origin.loc
        if kind == "time":
            t = parse_number(Token(ref, loc), "a time in seconds")
            option = opt or "1"
            if option not in ("1", "2", "3"):
                raise InputError(loc, f"scaling option {option!r}", "1, 2 or 3 (8.1.3)")
            ctx.syncs.append(TimeSync(node.action_id, t, int(option)))  # type: ignore[arg-type]
            return
        bases = [r for r in ctx.roots_named(ref) if r.action_id != node.action_id]
        if not bases:
            raise InputError(loc, f"no action {ref!r} in the script",
                             "the name of another action instance to synchronise with")
        offset = parse_number(Token(opt or "0", loc), "an offset in seconds")
        ctx.links.append(SyncLink(kind, bases[0].action_id, node.action_id, offset))


def beat_pattern(pat: str, loc: SourceLocation) -> list[float]:
    """Beats per pose, cycled, from ``1,1,2`` or a measure ``4/4`` (SetRhythm,
    SyncToBeats)."""
    if "/" in pat:
        num, _, _den = pat.partition("/")
        if not num.isdigit() or int(num) < 1:
            raise InputError(loc, f"rhythm {pat!r}", "beats/measure like 4/4 or 3/3")
        return [1.0] * int(num)
    try:
        out = [float(x) for x in pat.split(",")]
    except ValueError:
        raise InputError(loc, f"rhythm {pat!r}", "beats per pose like 1,1,2") from None
    if not out or min(out) <= 0:
        raise InputError(loc, f"rhythm {pat!r}", "positive beat counts")
    return out


@register
class SetRhythm(Property):
    name = "SetRhythm"
    category = Category.APPLICATOR
    min_level = Level.ACTION
    combinable = False
    params = (Param("tempo_bpm", doc="beats per minute"),
              Param("pattern", "word", doc="beats per pose, cycled: e.g. 1,1,2 or 4/4"),
              Param("hold_fraction", default=0.25, optional=True,
                    doc="fraction of each pose's beats spent holding"),
              Param("start_beat", default=-1.0, optional=True,
                    doc="beat on which the first matched action starts (-1: nearest)"))
    doc = ("Lays the matched actions on a beat grid: each pose lasts its pattern's beats at "
           "the tempo and each action starts on a beat (8.3); a sketch's SetDuration {*} "
           "REL factor scales the beat (the character's tempo).")

    def beats(self) -> list[float]:
        return beat_pattern(str(self.values["pattern"]), self.origin.loc)

    def attach_to(self, ctx: PlanContext, roots: Sequence[Node]) -> None:
        from aer_robot.properties.base import Origin

        bpm = float(self.values["tempo_bpm"])
        if bpm <= 0:
            raise InputError(self.origin.loc, f"tempo {bpm:g}", "a tempo above 0 bpm")
        beat_s = 60.0 / bpm
        pattern = self.beats()
        hold_frac = float(self.values.get("hold_fraction") or 0.25)
        if not 0 <= hold_frac < 1:
            raise InputError(self.origin.loc, f"hold fraction {hold_frac:g}", "a value in [0, 1)")
        start_beat = float(self.values.get("start_beat", -1.0))
        for root in roots:
            inst = ctx.instances[root.action_id]
            beat = round(inst.script_start_s / beat_s) if start_beat < 0 else start_beat
            tempo = sketch_tempo(root)
            grid_s = beat_s if tempo is None else beat_s * tempo
            o = Origin(self.origin.channel, self.origin.channel_name, Level.POSE,
                       self.origin.order, f"{self.origin.pattern} (rhythm" + (
                           ")" if tempo is None else f" at the sketch's tempo x{tempo:g})"),
                       self.origin.loc)
            spans: list[tuple[int, int, float]] = []
            for k, pose in enumerate(root.at_level(Level.POSE)):
                span = pattern[k % len(pattern)] * grid_s
                pose.attached.append(SetDuration(Combine.ABS, {"value": span * (1 - hold_frac),
                                                               "mode": "cascade"}, o))
                pose.attached.append(SetHoldTime(Combine.ABS, {"value": span * hold_frac,
                                                               "mode": "cascade"}, o))
                spans.append((pose.label.cycle, pose.label.pose, span))
            ctx.syncs.append(BeatSync(root.action_id, beat * grid_s, 2, "start", tuple(spans),
                                      str(self.origin.loc)))


def sketch_tempo(root: Node) -> float | None:
    """The character's tempo on a rhythm: the factor by which the sketch's action-wide
    SetDuration (``{*}``, composites expanded) scales a move, or None if it scales none (no
    such line, or one that sets lengths, ABS/ADD, rather than a tempo). The beat grid is
    scaled by it, so the rhythm's pattern (moving and holding parts) is kept at the
    character's tempo (8 intro; docs/thesis-deviations.md)."""
    props: list[Property] = []
    for p in root.attached:
        if p.origin.channel is Channel.SKETCH:
            props.extend(p.expand() if isinstance(p, CompositeProperty) else [p])
    mine = sorted((p for p in props if isinstance(p, SetDuration)),
                  key=lambda p: p.origin.sort_key())
    if not mine:
        return None
    f = SetDuration.combine_all(mine).merged["value"]
    if f.offset != 0.0:
        return None
    if f.scale <= 0:
        raise InputError(mine[-1].origin.loc, f"a tempo of x{f.scale:g} for the rhythm's beat",
                         "a sketch SetDuration REL factor above 0 (a beat of some length)")
    return f.scale


class BeatLayers:
    """Actions laid on a beat layer, each on its own DOFs (8.3: "actions can use a subset of
    the character's DOFs and then be overlapped in time"). Under a sketch's posture the
    shape solver writes a pose over the whole zones its action moves (torso, legs), so two
    actions on one beat would claim the same joints and the elastic timeline would push one
    off the beat. So in M2, a pose of an action on a beat keeps to its action's own tracks,
    and no other action's posture fill claims those tracks; the posture elsewhere is the
    plan's rest (9.2). A pose with shape data of its own (a reach) keeps its whole solve."""

    def __init__(self, ctx: PlanContext) -> None:
        self.on_beat = frozenset(s.action_id for s in ctx.syncs if isinstance(s, BeatSync))
        self.own = {r.action_id: frozenset(n.track for n in r.at_level(Level.DOF))
                    for r in ctx.roots} if self.on_beat else {}
        self.beat_tracks = frozenset(t for a in self.on_beat for t in self.own[a])

    def keep(self, root: Node, props: Sequence[Property], solved: Mapping[str, float]
             ) -> dict[str, float]:
        """The solved tracks pose ``root``'s solution writes (``props``: its shape data)."""
        if not self.on_beat or any(s.origin.level >= Level.POSE and s.name != "SetCharShapeParam"
                                   for p in props for s in p.sources or [p]):
            return dict(solved)
        own = self.own[root.action_id]
        if root.action_id in self.on_beat:
            return {k: v for k, v in solved.items() if k in own}
        return {k: v for k, v in solved.items() if k in own or k not in self.beat_tracks}


def beat_time(beats_s: Sequence[float], position: float) -> float:
    """The time (s) of fractional beat index ``position`` on detected beats ``beats_s``:
    linear between beats, continued at the median period before the first and after the
    last (a performance may outlast its music)."""
    b = np.asarray(beats_s, dtype=np.float64)
    if b.size == 1:
        return float(b[0])
    period = float(np.median(np.diff(b)))
    if position <= 0:
        return float(b[0] + position * period)
    last = b.size - 1
    if position >= last:
        return float(b[last] + (position - last) * period)
    i = int(position)
    return float(b[i] + (position - i) * (b[i + 1] - b[i]))


@register
class SyncToBeats(Property):
    name = "SyncToBeats"
    category = Category.APPLICATOR
    min_level = Level.ACTION
    combinable = False
    params = (Param("pattern", "word", default="1", optional=True,
                    doc="beats per pose, cycled: e.g. 1,1,2 or 4/4"),
              Param("hold_fraction", default=0.25, optional=True,
                    doc="fraction of each pose's beats spent holding"),
              Param("start_beat", default=-1.0, optional=True,
                    doc="index of the detected beat the first matched action starts on "
                        "(-1: the beat nearest its script start)"))
    doc = ("Locks the matched actions' poses to the beats detected in the scene's audio "
           "(audio FILE): each action starts on a beat and each pose lasts its pattern's "
           "beats, however the music's tempo drifts (8.3, on a recording).")

    def attach_to(self, ctx: PlanContext, roots: Sequence[Node]) -> None:
        from aer_robot.properties.base import Origin

        loc = self.origin.loc
        beats = ctx.beats_s
        if len(beats) < 2:
            raise InputError(loc, f"SyncToBeats with {len(beats)} beat(s) to lock to",
                             "a scene with 'audio FILE' whose beats can be found (at least "
                             "two)")
        pattern = beat_pattern(str(self.values.get("pattern") or "1"), loc)
        hold_frac = float(self.values.get("hold_fraction") or 0.25)
        if not 0 <= hold_frac < 1:
            raise InputError(loc, f"hold fraction {hold_frac:g}", "a value in [0, 1)")
        start_beat = float(self.values.get("start_beat", -1.0))
        if start_beat >= len(beats):
            raise InputError(loc, f"start beat {start_beat:g}",
                             f"an index below the {len(beats)} beats detected")
        b = np.asarray(beats)
        for root in roots:
            inst = ctx.instances[root.action_id]
            pos = (float(np.argmin(np.abs(b - inst.script_start_s))) if start_beat < 0
                   else start_beat)
            start_s = beat_time(beats, pos)
            if start_s < 0:
                raise InputError(loc, f"action {inst.name!r} on beat {pos:g}, at "
                                      f"{start_s:.3f} s", "a beat at or after 0 s")
            o = Origin(self.origin.channel, self.origin.channel_name, Level.POSE,
                       self.origin.order, f"{self.origin.pattern} (beats)", loc)
            for k, pose in enumerate(root.at_level(Level.POSE)):
                nxt = pos + pattern[k % len(pattern)]
                span = beat_time(beats, nxt) - beat_time(beats, pos)
                pos = nxt
                pose.attached.append(SetDuration(Combine.ABS, {"value": span * (1 - hold_frac),
                                                               "mode": "cascade"}, o))
                pose.attached.append(SetHoldTime(Combine.ABS, {"value": span * hold_frac,
                                                               "mode": "cascade"}, o))
            ctx.syncs.append(BeatSync(root.action_id, start_s, 2))
