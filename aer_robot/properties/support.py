"""Helpers shared by the shipped properties (thesis 7.3.3, 7.4.2): provenance notes on
transition elements, the per-joint element sequences of an action, the tension unit
(6.2.2) and the refusal of negative or out-of-range values (issue 17).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from aer_robot.actions import Node
from aer_robot.brep import (
    Provenance,
    TransitionElement,
)
from aer_robot.errors import InputError
from aer_robot.properties.base import (
    Combine,
    Level,
    Param,
    Property,
)

if TYPE_CHECKING:
    from aer_robot.mpi import PlanContext


def provenance(p: Property) -> list[Provenance]:
    cached: list[Provenance] | None = p.memo.get("provenance")
    if cached is None:
        cached = [_record(s) for s in (p.sources or [p])]
        p.memo["provenance"] = cached
    return cached


def _record(s: Property) -> Provenance:
    """The provenance record of one line, made once (a sketch's line is a source of the
    merged property of every pose it reaches)."""
    rec: Provenance | None = s.memo.get("record")
    if rec is None:
        rec = s.memo["record"] = Provenance(s.name, s.origin.channel_name, s.origin.pattern,
                                            s.param_string())
    return rec


def note_provenance(e: TransitionElement, attr: str, p: Property) -> None:
    e.provenance.setdefault(attr, []).extend(provenance(p))


def tension_unit(p: Property, ctx: PlanContext) -> float:
    """N.m/rad per written unit: thesis units unless the line says ``nm``."""
    return 1.0 if p.values.get("unit") == "nm" else ctx.skeleton.thesis_tension_unit_nm_per_rad


def refuse_negative(prop: Property, key: str, what: str) -> None:
    """A line asking for a negative absolute value or a negative factor of a quantity that
    cannot be negative (a duration, a hold, a tension, a damping) is an error at its line
    (issue 17, point 5), never clamped to zero. Checked once per (merged) instance."""
    checked: set[str] = prop.memo.setdefault("nonnegative", set())
    if key in checked:
        return
    for src in prop.sources or [prop]:
        v = src.values.get(key)
        if isinstance(v, (int, float)) and v < 0 and src.combine in (Combine.ABS, Combine.REL):
            kind = "factor" if src.combine is Combine.REL else what
            raise InputError(src.origin.loc, f"{src.name} {src.combine.value} {v:g}",
                             f"a {kind} >= 0")
    checked.add(key)


def refuse_result(prop: Property, value: float, what: str, high: float, unit: str,
                   label: object) -> None:
    """The merged value of a line (and the lines it merged with) out of [0, high]."""
    if 0.0 <= value <= high:
        return
    lines = ", ".join(str(s.origin.loc) for s in (prop.sources or [prop]))
    raise InputError(prop.origin.loc, f"{prop.name} giving {what} {value:g} {unit} at "
                     f"{label} (merged from {lines})",
                     f"a {what} in [0, {high:g}] {unit} (docs/formats.md, Limits)")


UNIT_PARAM = Param("unit", "choice", choices=("thesis", "nm"), default="thesis", optional=True,
              doc="'thesis' (human-scale gains, scaled by the robot's thesis_tension_unit) "
                  "or 'nm' (N.m/rad on the robot)")


def dof_sequences(ctx: PlanContext, root: Node) -> dict[str, list[TransitionElement]]:
    """The action's elements per joint in time order (its successive poses)."""
    seq: dict[str, list[TransitionElement]] = {}
    dof = Level.DOF  # read once (an Enum class's attribute costs a __getattr__ call in 3.11)
    for node in root.walk():
        if node.level == dof and node in ctx.elements:
            seq.setdefault(node.track, []).append(ctx.elements[node])
    for v in seq.values():
        v.sort(key=lambda e: e.start_s)
    return seq
