"""The properties of the planning core (Tables 7.8, 9.1-9.6).

Values (5.1): SetDOFValue / SetDOFAngle. Timing (8.1-8.2): SetDuration, SetHoldTime,
VarySuccession, Synchronize, SetRhythm, SyncToBeats (8.3 on the beats of a scene's audio).
Transition (6.1.3-6.1.4, 6.3): SetTransitionFunction,
SetTension, SetTensionValues, SetDamping, SetShake, ApplyOffsetCurve. Post-burn-in (5.6):
VaryAmplitude, VaryExtent (arms-toward-the-body form). Generator (7.3.3): GenerateWeightShifts.
Shape-solver properties (5.2-5.5, 9.1-9.2) are declared here so sketches load, and are
applied by the plugged-in body shape solver (M2).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from aer_robot.actions import Node, ScriptEntry
from aer_robot.brep import (
    MAX_OFFSET_AMPLITUDE,
    MAX_OFFSET_FREQUENCY_HZ,
    MAX_PLAN_DURATION_S,
    MAX_PLAN_TENSION_NM_PER_RAD,
    Provenance,
    TransitionElement,
)
from aer_robot.curves import DEFAULT_CURVE, PRESETS, Hermite2D, OffsetCurve
from aer_robot.errors import CurveError, InputError, SourceLocation
from aer_robot.formats.ast import Token
from aer_robot.labels import LabelPattern
from aer_robot.properties.base import (
    Affine,
    Category,
    Combine,
    Level,
    Param,
    Property,
    parse_number,
    parse_params,
    register,
)
from aer_robot.timeplanner import SyncLink, TimeSync

if TYPE_CHECKING:
    from aer_robot.mpi import PlanContext


def _prov(p: Property) -> list[Provenance]:
    cached: list[Provenance] | None = p.memo.get("provenance")
    if cached is None:
        cached = [Provenance(s.name, s.origin.channel_name, s.origin.pattern, s.param_string())
                  for s in (p.sources or [p])]
        p.memo["provenance"] = cached
    return cached


def _note(e: TransitionElement, attr: str, p: Property) -> None:
    e.provenance.setdefault(attr, []).extend(_prov(p))


def _tension_unit(p: Property, ctx: PlanContext) -> float:
    """N.m/rad per written unit: thesis units unless the line says ``nm``."""
    return 1.0 if p.values.get("unit") == "nm" else ctx.skeleton.thesis_tension_unit_nm_per_rad


def _refuse_negative(prop: Property, key: str, what: str) -> None:
    """A line asking for a negative absolute value or a negative factor of a quantity that
    cannot be negative (a duration, a hold, a tension, a damping) is an error at its line
    (issue 17, point 5), never clamped to zero."""
    for src in prop.sources or [prop]:
        v = src.values.get(key)
        if isinstance(v, (int, float)) and v < 0 and src.combine in (Combine.ABS, Combine.REL):
            kind = "factor" if src.combine is Combine.REL else what
            raise InputError(src.origin.loc, f"{src.name} {src.combine.value} {v:g}",
                             f"a {kind} >= 0")


def _refuse_result(prop: Property, value: float, what: str, high: float, unit: str,
                   label: object) -> None:
    """The merged value of a line (and the lines it merged with) out of [0, high]."""
    if 0.0 <= value <= high:
        return
    lines = ", ".join(str(s.origin.loc) for s in (prop.sources or [prop]))
    raise InputError(prop.origin.loc, f"{prop.name} giving {what} {value:g} {unit} at "
                     f"{label} (merged from {lines})",
                     f"a {what} in [0, {high:g}] {unit} (docs/formats.md, Limits)")


_UNIT = Param("unit", "choice", choices=("thesis", "nm"), default="thesis", optional=True,
              doc="'thesis' (human-scale gains, scaled by the robot's thesis_tension_unit) "
                  "or 'nm' (N.m/rad on the robot)")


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
        _note(e, "value", self)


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
        what = "duration" if self.attr == "duration_s" else "hold"
        _refuse_negative(self, "value", f"{what} in seconds")
        new = self.effect("value", self.default_s)
        _refuse_result(self, new, what, MAX_PLAN_DURATION_S, "s", e.label)
        setattr(e, self.attr, new)
        _note(e, self.attr, self)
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
                _note(e, "start_s", self)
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
           "the tempo and each action starts on a beat (8.3).")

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
            for k, pose in enumerate(root.at_level(Level.POSE)):
                span = pattern[k % len(pattern)] * beat_s
                o = Origin(self.origin.channel, self.origin.channel_name, Level.POSE,
                           self.origin.order, f"{self.origin.pattern} (rhythm)", self.origin.loc)
                pose.attached.append(SetDuration(Combine.ABS, {"value": span * (1 - hold_frac),
                                                               "mode": "cascade"}, o))
                pose.attached.append(SetHoldTime(Combine.ABS, {"value": span * hold_frac,
                                                               "mode": "cascade"}, o))
            ctx.syncs.append(TimeSync(root.action_id, beat * beat_s, 2))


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
            ctx.syncs.append(TimeSync(root.action_id, start_s, 2))


# ---------------------------------------------------------------------------------------
# Transition (6.1.3, 6.1.4, 6.3)
# ---------------------------------------------------------------------------------------


@register
class SetTransitionFunction(Property):
    name = "SetTransitionFunction"
    aliases = ("SetTransitionCurve", "SetTransitionTangents")
    category = Category.TRANSITION
    min_level = Level.DOF
    combine_types = (Combine.ABS, Combine.AVG)
    params = (Param("tR0", "word", doc="time tangent at start, or a preset name"),
              Param("pR0", optional=True), Param("tR1", optional=True),
              Param("pR1", optional=True))
    numeric = ("tR0", "pR0", "tR1", "pR1")
    writes = ("curve",)
    doc = ("The four 2D Hermite tangents (6.1.2) or a preset name (" + ", ".join(PRESETS)
           + "); ABS overrides, AVG averages tangents (6.1.3).")

    @classmethod
    def parse_args(cls, args: Sequence[Token], loc: SourceLocation) -> dict[str, Any]:
        values = parse_params(cls, args, loc)
        first = values["tR0"]
        rest = [values.get(k) for k in ("pR0", "tR1", "pR1")]
        t: tuple[float, ...]
        if all(v is None for v in rest):
            if first not in PRESETS:
                raise InputError(loc, f"transition {first!r}",
                                 f"four tangents or a preset: {', '.join(PRESETS)}")
            t = PRESETS[first].as_tuple()
        else:
            if any(v is None for v in rest):
                raise InputError(loc, "fewer than four tangents", "tR0 pR0 tR1 pR1")
            t = (parse_number(Token(first, loc), "a tangent"), *(float(v or 0) for v in rest))
        try:
            Hermite2D(*t)
        except CurveError as exc:
            raise InputError(loc, str(exc), "tangents whose time curve does not fold back"
                             ) from None
        return dict(zip(("tR0", "pR0", "tR1", "pR1"), t, strict=True))

    def apply(self, ctx: PlanContext, node: Node) -> None:
        e = ctx.element(node)
        if e is None:
            return
        curve = self.memo.get("curve")
        if curve is None:
            base = DEFAULT_CURVE.as_tuple()
            t = [self.effect(k, b) for k, b in zip(("tR0", "pR0", "tR1", "pR1"), base,
                                                   strict=True)]
            try:
                curve = self.memo["curve"] = Hermite2D(*t)
            except CurveError as exc:
                raise InputError(self.origin.loc, str(exc),
                                 "merged tangents that do not fold back") from None
        e.curve = curve
        _note(e, "curve", self)


class _TensionBase(Property):
    category = Category.TRANSITION
    min_level = Level.DOF
    combine_types: ClassVar[tuple[Combine, ...]] = (Combine.ABS, Combine.REL, Combine.ADD)

    def _set(self, ctx: PlanContext, node: Node, start_key: str, end_key: str,
             attrs: tuple[str, str], default_of: str) -> None:
        e = ctx.element(node)
        if e is None or ctx.skeleton.is_signal(node.track):
            return
        sk = ctx.skeleton
        what = "tension" if default_of == "tension" else "damping"
        for key in dict.fromkeys((start_key, end_key)):
            _refuse_negative(self, key, what)
        for key, attr in zip((start_key, end_key), attrs, strict=True):
            current = getattr(e, attr)
            if current is None:
                current = (sk.default_tension_nm_per_rad if default_of == "tension"
                           else sk.default_damping_ratio * sk.default_tension_nm_per_rad)
            # merge in N.m/rad: each line's own unit converts its absolute and added values
            m = Affine()
            for src in self.sources or [self]:
                v = src.values.get(key)
                if v is None:
                    continue
                if isinstance(v, str):  # a normalised level: absolute, per joint (6.3.5)
                    if src.combine is not Combine.ABS:
                        raise InputError(src.origin.loc, f"{src.combine.value} {v}",
                                         "ABS with a tension level (levels are absolute)")
                    m = m.then(Combine.ABS, sk.tension_level(node.track, v))
                    continue
                scale = 1.0 if src.combine is Combine.REL else _tension_unit(src, ctx)
                m = m.then(src.combine, float(v) * scale)
            value = m(float(current))
            _refuse_result(self, value, what, MAX_PLAN_TENSION_NM_PER_RAD,
                           "N.m/rad" if what == "tension" else "N.m.s/rad", e.label)
            setattr(e, attr, value)
            _note(e, attr, self)


@register
class SetTension(_TensionBase):
    name = "SetTension"
    params = (Param("tension", "tension", doc="T = kL + kH for the whole transition, or a "
                    "level: very_loose, loose, medium, tense, very_tense (per joint, 6.3.5)"),
              _UNIT)
    numeric = ("tension",)
    writes = ("start_tension", "end_tension")
    doc = "Joint tension T = kL + kH during the motion (6.2.3, 6.3)."

    def apply(self, ctx: PlanContext, node: Node) -> None:
        self._set(ctx, node, "tension", "tension", ("start_tension", "end_tension"), "tension")


@register
class SetTensionValues(_TensionBase):
    name = "SetTensionValues"
    params = (Param("start", "tension", doc="tension at the start (number or level)"),
              Param("end", "tension", doc="tension at the end (number or level)"), _UNIT)
    numeric = ("start", "end")
    writes = ("start_tension", "end_tension")
    doc = ("Tension at the start and end of each transition (6.3.1: a decrease starts slow "
           "and ends fast; an increase the reverse).")

    def apply(self, ctx: PlanContext, node: Node) -> None:
        self._set(ctx, node, "start", "end", ("start_tension", "end_tension"), "tension")


@register
class SetDamping(_TensionBase):
    name = "SetDamping"
    combine_types = (Combine.ABS, Combine.REL)
    params = (Param("damping", doc="N.m.s/rad in the same units as the tension"), _UNIT)
    numeric = ("damping",)
    writes = ("start_damping", "end_damping")
    doc = "Damping kd during the transition (6.3.6: about a tenth of the tension by default)."

    def apply(self, ctx: PlanContext, node: Node) -> None:
        self._set(ctx, node, "damping", "damping", ("start_damping", "end_damping"), "damping")


class _OffsetBase(Property):
    category = Category.TRANSITION
    min_level = Level.DOF
    combine_types = (Combine.ABS, Combine.ADD)
    combinable = False
    writes = ("offsets",)

    def curve(self) -> OffsetCurve:
        raise NotImplementedError

    def apply(self, ctx: PlanContext, node: Node) -> None:
        e = ctx.element(node)
        if e is None:
            return
        c = self.curve()
        if not (abs(c.amplitude) <= MAX_OFFSET_AMPLITUDE
                and c.frequency_hz <= MAX_OFFSET_FREQUENCY_HZ and abs(c.phase_rad) <= 1e6):
            raise InputError(self.origin.loc, f"{self.name} amplitude {c.amplitude:g}, "
                             f"frequency {c.frequency_hz:g} Hz, phase {c.phase_rad:g}",
                             f"an amplitude within +-{MAX_OFFSET_AMPLITUDE:g}, a frequency in "
                             f"[0, {MAX_OFFSET_FREQUENCY_HZ:g}] Hz (docs/formats.md, Limits)")
        e.offsets = (c,) if self.combine is Combine.ABS else (*e.offsets, c)
        _note(e, "offsets", self)


@register
class SetShake(_OffsetBase):
    name = "SetShake"
    params = (Param("amplitude", doc="radians"), Param("frequency_hz"))
    doc = "A sinusoidal shake added to the transition, e.g. the old man's forearms (6.1.4)."

    def curve(self) -> OffsetCurve:
        return OffsetCurve(float(self.values["amplitude"]), float(self.values["frequency_hz"]))


@register
class ApplyOffsetCurve(_OffsetBase):
    name = "ApplyOffsetCurve"
    params = (Param("kind", "choice", choices=("sine",)), Param("amplitude"),
              Param("frequency_hz"), Param("phase_rad", default=0.0, optional=True))
    doc = "An offset curve added to the transition curve (6.1.4, Table 7.3)."

    def curve(self) -> OffsetCurve:
        return OffsetCurve(float(self.values["amplitude"]), float(self.values["frequency_hz"]),
                           float(self.values.get("phase_rad") or 0.0), self.values["kind"])


# ---------------------------------------------------------------------------------------
# Post-burn-in (5.6)
# ---------------------------------------------------------------------------------------


def _dof_sequences(ctx: PlanContext, root: Node) -> dict[str, list[TransitionElement]]:
    """The action's elements per joint in time order (its successive poses)."""
    seq: dict[str, list[TransitionElement]] = {}
    for node in root.walk():
        if node.level == Level.DOF and node in ctx.elements:
            seq.setdefault(node.track, []).append(ctx.elements[node])
    for v in seq.values():
        v.sort(key=lambda e: e.start_s)
    return seq


@register
class VaryAmplitude(Property):
    name = "VaryAmplitude"
    category = Category.POST_BURN_IN
    min_level = Level.ACTION
    combine_types = (Combine.REL, Combine.ABS)
    params = (Param("amplitude", doc="1 = unchanged, < 1 smaller, > 1 larger"),
              Param("reference", "word", default="", optional=True,
                    doc="a robot pose name (e.g. rest): scale about it instead of the "
                        "inter-pose averages"))
    numeric = ("amplitude",)
    writes = ("value",)
    doc = ("Compresses or expands the joint ranges a motion covers about the inter-pose "
           "averages (eqs 5.11-5.17) or about a reference pose (5.6.1).")

    def apply(self, ctx: PlanContext, node: Node) -> None:
        a = self.effect("amplitude", 1.0)
        if a == 1.0:
            return
        ref_name = self.values.get("reference") or ""
        sk = ctx.skeleton
        ref = sk.pose(ref_name) if ref_name else None
        for track, elems in _dof_sequences(ctx, node).items():
            if sk.is_signal(track):
                continue
            if ref is not None:
                for e in elems:
                    if e.value is not None:
                        e.value = ref[track] + a * (e.value - ref[track])
                        _note(e, "value", self)
                continue
            vals = [ctx.brep.start_value(elems[0])]
            for e in elems:
                vals.append(vals[-1] if e.value is None else e.value)
            new = amplitude_about_averages(np.array(vals), a)
            for e, v in zip(elems, new[1:], strict=True):
                if e.value is not None:
                    e.value = float(v)
                    _note(e, "value", self)
        ctx.brep.touched()


def amplitude_about_averages(theta: np.ndarray, a: float) -> np.ndarray:
    """Eqs 5.11-5.17 along one DOF: theta[0] is the value before the action (fixed);
    each later pose value gets one suggestion from each neighbouring pair's average, and
    the suggestions are averaged.

    The OCR'd eq 5.13 reads Delta_next = avg - theta^{i+1}, which with eq 5.16 would mirror the
    next pose even at a = 1 (the text says 1 means no change); we use theta^{i+1} - avg."""
    n = theta.size
    sums = np.zeros(n)
    counts = np.zeros(n)
    for i in range(n - 1):
        avg = 0.5 * (theta[i] + theta[i + 1])
        if i > 0:
            sums[i] += avg + a * (theta[i] - avg)
            counts[i] += 1
        sums[i + 1] += avg + a * (theta[i + 1] - avg)
        counts[i + 1] += 1
    out = theta.astype(np.float64).copy()
    mask = counts > 0
    out[mask] = sums[mask] / counts[mask]
    return out


@register
class VaryExtent(Property):
    name = "VaryExtent"
    category = Category.POST_BURN_IN
    min_level = Level.POSE
    combine_types = (Combine.REL, Combine.ABS)
    params = (Param("extent", doc="1 = unchanged, < 1 arms nearer the body, > 1 further out"),)
    numeric = ("extent",)
    writes = ("value",)
    doc = ("Blends each pose's arm joints with the robot's 'arms_down' pose (arms straight "
           "down by the torso), pulling movements toward the body or out into space "
           "(5.6.2, first form).")

    def apply(self, ctx: PlanContext, node: Node) -> None:
        x = self.effect("extent", 1.0)
        if x == 1.0:
            return
        sk = ctx.skeleton
        if "arms_down" not in sk.named_poses:
            ctx.warn(f"robot {sk.robot} has no 'arms_down' pose: VaryExtent not applied")
            return
        down = sk.named_poses["arms_down"]
        for c in node.children:
            e = ctx.elements.get(c)
            if e is None or e.value is None or c.track not in down:
                continue
            e.value = down[c.track] + x * (e.value - down[c.track])
            _note(e, "value", self)


# ---------------------------------------------------------------------------------------
# Generator (7.3.3)
# ---------------------------------------------------------------------------------------


@register
class GenerateWeightShifts(Property):
    name = "GenerateWeightShifts"
    category = Category.GENERATOR
    min_level = Level.ACTION
    combinable = False
    params = (Param("period_s", doc="seconds per shift from one side to the other"),
              Param("amplitude_m", doc="sideways centre-of-mass offset of each shift"),
              Param("seed", "int", default=0, optional=True,
                    doc="varies period and amplitude by up to 20 % (0: regular)"))
    doc = ("Adds idle weight shifts to the script: a track of actions moving the balance "
           "point from side to side over the whole performance (7.3.3, 9.3.4).")

    def generate(self, ctx: PlanContext, pattern: LabelPattern) -> None:
        from aer_robot.actions import ActionDesc, CycleDesc, DofEntryDesc, PoseDesc
        from aer_robot.properties.base import Channel, Origin

        period = float(self.values["period_s"])
        amp = float(self.values["amplitude_m"])
        loc = self.origin.loc
        if int(self.values.get("seed") or 0) < 0:
            raise InputError(loc, f"seed {self.values['seed']}", "a seed >= 0")
        if period <= 0.2:
            raise InputError(loc, f"period {period:g} s", "a period above 0.2 s")
        sig = "balance_y_m"
        if sig not in ctx.skeleton.signal_names:
            ctx.warn(f"{loc}: robot {ctx.skeleton.robot} has no {sig} signal: "
                     "GenerateWeightShifts adds nothing")
            return
        end_s = max((e.start_s + _nominal_span(e) for e in ctx.script.entries()), default=0.0)
        rng = np.random.default_rng(int(self.values.get("seed") or 0))
        vary = 0.2 if self.values.get("seed") else 0.0
        o = Origin(Channel.ACTION, f"generator:{self.name}", Level.DOF, 0, "{weight_shift}", loc)
        poses = []
        t = 0.0
        side = 1.0
        while t < end_s:
            p_s = period * (1 + vary * rng.uniform(-1, 1))
            a_m = amp * (1 + vary * rng.uniform(-1, 1)) * side
            props = (SetDOFValue(Combine.ABS, {"value": float(a_m)}, o),
                     SetDuration(Combine.ABS, {"value": 0.6 * p_s, "mode": "cascade"}, o),
                     SetHoldTime(Combine.ABS, {"value": 0.4 * p_s, "mode": "cascade"}, o))
            poses.append(PoseDesc((), (DofEntryDesc(sig, props, loc),), (), loc))
            t += p_s
            side = -side
        if not poses:
            return
        desc = ActionDesc("weight_shift", (), (CycleDesc(1, (), tuple(poses), loc),), loc)
        ctx.script.add_action(ScriptEntry(desc, 0.0, "weight_shift", "__generated__", loc,
                                          generated_by=self.name))


def _nominal_span(entry: ScriptEntry) -> float:
    total = 0.0
    for c in entry.action.cycles:
        for _ in range(c.repetitions):
            for p in c.poses:
                best = 0.0
                for d in p.dofs:
                    dur = next((float(q.values["value"]) for q in (*d.properties, *p.properties)
                                if isinstance(q, SetDuration) and q.combine is Combine.ABS), 1.0)
                    hold = next((float(q.values["value"]) for q in (*d.properties, *p.properties)
                                 if isinstance(q, SetHoldTime) and q.combine is Combine.ABS), 0.0)
                    best = max(best, dur + hold)
                total += best or 1.0
    return total
