"""The BRep's parts (thesis 7.2): transition elements, control parameters, provenance.

A :class:`TransitionElement` moves one track to a value over a duration along a
transition curve (6.1) and holds it; tension and damping (6.2-6.3) at its start and end;
:class:`Provenance` records which property set each attribute (Table 7.4). A
:class:`ControlParam` is a per-step override written by reactive controllers (7.5).
:class:`Samples` is the plan at an array of times; :func:`track_gains` resolves a track's
unset gains. Re-exported by :mod:`aer_robot.brep`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Final

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.curves import DEFAULT_CURVE, Hermite2D, OffsetCurve
from aer_robot.errors import AerError, PlanError
from aer_robot.labels import Label

if TYPE_CHECKING:
    from aer_robot.brep import BRep

SPACER_TRACK: Final = "__spacer__"


@dataclass(frozen=True)
class Provenance:
    """Who set an attribute: property, channel (action/sketch:NAME/edits:NAME/planner),
    the label pattern or level it was attached at, and its parameters as written."""

    property: str
    channel: str
    level: str
    params: str

    def to_json(self) -> list[str]:
        return [self.property, self.channel, self.level, self.params]

    @staticmethod
    def from_json(v: Sequence[str]) -> Provenance:
        return Provenance(*v)


@dataclass(frozen=True)
class ControlParam:
    """(v, kL, kH, kd; thL, thH) valid for one time step (7.2)."""

    value: float
    k_low: float
    k_high: float
    k_damping: float
    theta_low: float
    theta_high: float

    def __post_init__(self) -> None:
        if min(self.k_low, self.k_high, self.k_damping) < 0:
            raise AerError("control params: gains must be >= 0 (7.2)")
        if not self.theta_low < self.value < self.theta_high:
            raise AerError("control params: value must lie between thL and thH (7.2)")


@dataclass(slots=True)
class TransitionElement:
    """([t0, t1], d, h, f_v, f_kL, f_kH, f_kd, tags; L) of 7.2.

    The value curve is ``curve`` from the start value to ``value`` (None: stay where the
    track is). Gains are given as tension T = kL + kH (N.m/rad) at start and end, and damping
    (N.m.s/rad); None means the robot's default (damping: ``default_damping_ratio`` x T).
    ``base_duration_s``/``base_hold_s`` are the values before timing edits (the time planner
    derives the local scale from them, 8.2.1). ``action_id`` numbers the script's action
    instances; the label names the action level.
    """

    track: str
    label: Label
    action_id: int
    start_s: float
    duration_s: float = 1.0
    hold_s: float = 0.0
    value: float | None = None
    curve: Hermite2D = DEFAULT_CURVE
    start_tension: float | None = None
    end_tension: float | None = None
    start_damping: float | None = None
    end_damping: float | None = None
    offsets: tuple[OffsetCurve, ...] = ()
    tags: dict[str, Any] = field(default_factory=dict)
    provenance: dict[str, list[Provenance]] = field(default_factory=dict)
    base_duration_s: float | None = None
    base_hold_s: float | None = None

    @property
    def end_s(self) -> float:
        return self.start_s + self.duration_s + self.hold_s

    @property
    def span_s(self) -> float:
        return self.duration_s + self.hold_s

    def note(self, attribute: str, source: Provenance) -> None:
        self.provenance.setdefault(attribute, []).append(source)

    def validate(self) -> None:
        start = self.start_s
        finite = math.isfinite(start) if type(start) is float else np.isfinite(start)
        if not (finite and self.duration_s >= 0 and self.hold_s >= 0):
            raise PlanError(f"{self.label}: duration and hold must be >= 0 (7.2), got "
                            f"d={self.duration_s}, h={self.hold_s}")
        for name in ("start_tension", "end_tension", "start_damping", "end_damping"):
            v = getattr(self, name)
            if v is not None and not v >= 0:
                raise PlanError(f"{self.label}: {name} must be >= 0, got {v}")

    # ----- JSON ----------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        return {
            "label": self.label.to_json(),
            "action_id": self.action_id,
            "start_s": self.start_s,
            "duration_s": self.duration_s,
            "hold_s": self.hold_s,
            "end_s": self.end_s,
            "value": self.value,
            "curve": list(self.curve.as_tuple()),
            "tension": [self.start_tension, self.end_tension],
            "damping": [self.start_damping, self.end_damping],
            "offsets": [
                {"kind": o.kind, "amplitude": o.amplitude, "frequency_hz": o.frequency_hz,
                 "phase_rad": o.phase_rad, "envelope": o.envelope}
                for o in self.offsets
            ],
            "tags": self.tags,
            "base": [self.base_duration_s, self.base_hold_s],
            "provenance": {k: [p.to_json() for p in v] for k, v in sorted(self.provenance.items())},
        }

    @staticmethod
    def from_json(track: str, d: dict[str, Any]) -> TransitionElement:
        return TransitionElement(
            track=track,
            label=Label.from_json(d["label"]),
            action_id=int(d["action_id"]),
            start_s=float(d["start_s"]),
            duration_s=float(d["duration_s"]),
            hold_s=float(d["hold_s"]),
            value=None if d["value"] is None else float(d["value"]),
            curve=Hermite2D(*d["curve"]),
            start_tension=d["tension"][0],
            end_tension=d["tension"][1],
            start_damping=d["damping"][0],
            end_damping=d["damping"][1],
            offsets=tuple(OffsetCurve(**o) for o in d["offsets"]),
            tags=dict(d["tags"]),
            base_duration_s=d["base"][0],
            base_hold_s=d["base"][1],
            provenance={k: [Provenance.from_json(p) for p in v]
                        for k, v in d["provenance"].items()},
        )


@dataclass(frozen=True)
class Samples:
    """The plan at an array of times. Arrays are (n_times, n_tracks) for values and
    (n_times, n_dofs) for gains; DOF columns come first in ``tracks``."""

    times_s: FloatArray
    tracks: tuple[str, ...]
    n_dofs: int
    value: FloatArray
    tension: FloatArray
    damping: FloatArray
    k_low: FloatArray
    k_high: FloatArray

    def column(self, track: str) -> FloatArray:
        return self.value[:, self.tracks.index(track)]


@dataclass(frozen=True)
class Gains:
    """Effective tension and damping of an element (N.m/rad, N.m.s/rad) at its start and
    end, resolving the BRep's None = carry on (7.2); ``explicit_damping``: the damping is
    a carried or set value rather than the default ratio x tension (6.3.6)."""

    tension_start_nm_per_rad: float
    tension_end_nm_per_rad: float
    damping_start_nm_s_per_rad: float
    damping_end_nm_s_per_rad: float
    explicit_damping: bool


def track_gains(brep: BRep, track: str) -> list[Gains]:
    """Per element of a track, its effective gains: the one place that resolves unset
    tension (the previous element's end, first the robot's default) and unset damping (the
    last one set, else the default ratio of the tension)."""
    sk = brep.skeleton
    tension = sk.default_tension_nm_per_rad
    ratio = sk.default_damping_ratio
    damping: float | None = None
    out = []
    for e in brep.tracks[track]:
        t_start = tension if e.start_tension is None else e.start_tension
        t_end = t_start if e.end_tension is None else e.end_tension
        if e.start_damping is not None:
            damping = e.start_damping
        d_start = ratio * t_start if damping is None else damping
        if e.end_damping is not None:
            damping = e.end_damping
        d_end = ratio * t_end if damping is None else damping
        out.append(Gains(t_start, t_end, d_start, d_end, damping is not None))
        tension = t_end
    return out
