"""Transition properties (thesis 6.1.3-6.1.4, 6.3, Table 7.8).

SetTransitionFunction (the 2D Hermite tangents or a preset), SetTension, SetTensionValues,
SetDamping, and the offset curves SetShake and ApplyOffsetCurve.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

from aer_robot.actions import Node
from aer_robot.brep import (
    MAX_OFFSET_AMPLITUDE,
    MAX_OFFSET_FREQUENCY_HZ,
    MAX_PLAN_TENSION_NM_PER_RAD,
)
from aer_robot.curves import DEFAULT_CURVE, PRESETS, Hermite2D, OffsetCurve
from aer_robot.errors import CurveError, InputError, SourceLocation
from aer_robot.formats.ast import Token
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
from aer_robot.properties.support import (
    UNIT_PARAM,
    note_provenance,
    refuse_negative,
    refuse_result,
    tension_unit,
)

if TYPE_CHECKING:
    from aer_robot.mpi import PlanContext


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
        note_provenance(e, "curve", self)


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
            refuse_negative(self, key, what)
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
                scale = 1.0 if src.combine is Combine.REL else tension_unit(src, ctx)
                m = m.then(src.combine, float(v) * scale)
            value = m(float(current))
            refuse_result(self, value, what, MAX_PLAN_TENSION_NM_PER_RAD,
                           "N.m/rad" if what == "tension" else "N.m.s/rad", e.label)
            setattr(e, attr, value)
            note_provenance(e, attr, self)


@register
class SetTension(_TensionBase):
    name = "SetTension"
    params = (Param("tension", "tension", doc="T = kL + kH for the whole transition, or a "
                    "level: very_loose, loose, medium, tense, very_tense (per joint, 6.3.5)"),
              UNIT_PARAM)
    numeric = ("tension",)
    writes = ("start_tension", "end_tension")
    doc = "Joint tension T = kL + kH during the motion (6.2.3, 6.3)."

    def apply(self, ctx: PlanContext, node: Node) -> None:
        self._set(ctx, node, "tension", "tension", ("start_tension", "end_tension"), "tension")


@register
class SetTensionValues(_TensionBase):
    name = "SetTensionValues"
    params = (Param("start", "tension", doc="tension at the start (number or level)"),
              Param("end", "tension", doc="tension at the end (number or level)"), UNIT_PARAM)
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
    params = (Param("damping", doc="N.m.s/rad in the same units as the tension"), UNIT_PARAM)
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
        note_provenance(e, "offsets", self)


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
