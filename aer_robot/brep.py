"""The base representation, BRep (thesis 7.2): the plan every simulator and the streamer run.

A BRep holds one time-ordered track per DOF and per signal parameter of the robot's
:class:`~aer_robot.skeleton.Skeleton`, each a list of :class:`TransitionElement`, plus a
spacer track (8.1.4) and per-step :class:`ControlParam` overrides written by reactive
controllers (7.5). It implements the structural, attribute and meta-data commands of
Tables 7.2-7.4 and the queries of Table 7.5, vectorised sampling of the whole plan at any
array of times (the hot path of simulation and streaming), and a lossless, deterministic
JSON form (``aer-brep/1``, documented in docs/plan-format.md).

Values in a track: an element moves its track from the value at its start (the previous
element's end value, or the track's rest value) to its own ``value`` over ``duration_s``
along its transition curve, then holds it for ``hold_s``. Tension and damping move from
their start to their end values with the same progress, clipped to [0, 1] so overshooting
and anticipating curves move the set point, never the gains, past their ends.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aer_robot.curves import DEFAULT_CURVE, CurveBank, Hermite2D, OffsetCurve
from aer_robot.errors import (
    AerError,
    CurveError,
    InputError,
    PlanError,
    SkeletonError,
    SourceLocation,
    did_you_mean,
)
from aer_robot.labels import Label, LabelPattern
from aer_robot.skeleton import DofSpec, SignalSpec, Skeleton

FORMAT: Final = "aer-brep/1"
SPACER_TRACK: Final = "__spacer__"
FloatArray = NDArray[np.float64]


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
        if not (np.isfinite(self.start_s) and self.duration_s >= 0 and self.hold_s >= 0):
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


class BRep:
    """Tracks of transition elements for one robot (7.2)."""

    def __init__(self, skeleton: Skeleton) -> None:
        self.skeleton = skeleton
        self.tracks: dict[str, list[TransitionElement]] = {n: [] for n in skeleton.track_names}
        self.spacers: list[TransitionElement] = []
        self.control_params: dict[tuple[str, int], ControlParam] = {}
        self.warnings: list[str] = []
        self.meta: dict[str, Any] = {}
        #: the plan's own rest values (track -> value; a character sketch's posture, 9.2):
        #: each track holds its rest before its first element, and the soft start goes there
        self.rest: dict[str, float] = {}
        self._compiled: _Compiled | None = None

    # ----- structural commands (Table 7.2) -------------------------------------------
    def _track(self, name: str) -> list[TransitionElement]:
        if name == SPACER_TRACK:
            return self.spacers
        try:
            return self.tracks[name]
        except KeyError:
            raise SkeletonError(self.skeleton.unknown_track_message(name)) from None

    def add_transition_element(self, element: TransitionElement) -> TransitionElement:
        """AddTransitionElement: add to its track, keeping the track time-ordered."""
        track = self._track(element.track)
        if track and _order_key(track[-1]) > _order_key(element):
            track.append(element)
            track.sort(key=_order_key)
        else:
            track.append(element)
        self._compiled = None
        return element

    def insert_pose(self, elements: Iterable[TransitionElement], at_s: float) -> None:
        """InsertPose: put elements into the midst of the timeline at ``at_s``; elements of
        their tracks (and every later element) that start at or after ``at_s`` are pushed back
        by the inserted span so the new pose happens there and nothing overlaps."""
        new = list(elements)
        if not new:
            return
        span = max(e.end_s for e in new) - at_s
        if span > 0:
            self.shift_from(at_s, span)
        for e in new:
            self.add_transition_element(e)

    def remove_transition_element(self, element: TransitionElement) -> None:
        """RemoveTransitionElement."""
        track = self._track(element.track)
        for i, e in enumerate(track):
            if e is element:
                del track[i]
                self._compiled = None
                return
        raise PlanError(f"{element.label} is not in track {element.track}")

    def set_control_params(self, track: str, step: int, params: ControlParam) -> None:
        """SetControlParams: override the plan on one track for one simulation step."""
        self._track(track)
        self.control_params[(track, step)] = params

    # ----- attribute commands (Table 7.3) --------------------------------------------
    # Elements are plain mutable records; these helpers exist so properties write through
    # one place that keeps the compiled sampling cache honest.
    def touched(self) -> None:
        """Call after changing elements in place."""
        self._compiled = None

    def set_start_time(self, e: TransitionElement, t_s: float) -> None:
        e.start_s = t_s
        self._track(e.track).sort(key=_order_key)
        self._compiled = None

    def set_stop_time(self, e: TransitionElement, t_s: float) -> None:
        e.hold_s = max(0.0, t_s - e.start_s - e.duration_s)
        self._compiled = None

    def shift_times(self, e: TransitionElement, delta_s: float) -> None:
        self.set_start_time(e, e.start_s + delta_s)

    def shift_from(self, t_s: float, delta_s: float) -> None:
        """Shift every element (and spacer) starting at or after ``t_s`` by ``delta_s``."""
        for e in self.all_elements(include_spacers=True):
            if e.start_s >= t_s - 1e-12:
                e.start_s += delta_s
        self._resort()

    def _resort(self) -> None:
        for tr in self.tracks.values():
            tr.sort(key=_order_key)
        self.spacers.sort(key=_order_key)
        self._compiled = None

    # ----- meta-data commands (Table 7.4) --------------------------------------------
    @staticmethod
    def set_tag(e: TransitionElement, name: str, value: Any, *, blend: bool = False) -> None:
        """SetTag: override a tag, or blend (average numeric values) with an existing one."""
        if blend and name in e.tags and isinstance(e.tags[name], (int, float)):
            e.tags[name] = (e.tags[name] + value) / 2.0
        else:
            e.tags[name] = value

    @staticmethod
    def set_action_label(e: TransitionElement, label: Label) -> None:
        e.label = label

    # ----- queries (Table 7.5) -------------------------------------------------------
    def all_elements(self, *, include_spacers: bool = False) -> Iterator[TransitionElement]:
        for tr in self.tracks.values():
            yield from tr
        if include_spacers:
            yield from self.spacers

    def get_elements_with_name(self, pattern: LabelPattern | Label) -> list[TransitionElement]:
        """GetTElementsWithName: elements whose label matches a pattern or equals a label."""
        if isinstance(pattern, Label):
            return [e for e in self.all_elements() if e.label == pattern]
        return [e for e in self.all_elements() if pattern.matches(e.label)]

    def elements_of_action(self, action_id: int) -> list[TransitionElement]:
        return [e for e in self.all_elements(include_spacers=True) if e.action_id == action_id]

    @staticmethod
    def get_dof_value(e: TransitionElement) -> float | None:
        return e.value

    @staticmethod
    def get_start_time(e: TransitionElement) -> float:
        return e.start_s

    @staticmethod
    def get_stop_time(e: TransitionElement) -> float:
        return e.end_s

    @staticmethod
    def get_duration(e: TransitionElement) -> float:
        return e.duration_s

    @staticmethod
    def get_tag(e: TransitionElement, name: str, default: Any = None) -> Any:
        return e.tags.get(name, default)

    def rest_value(self, track: str) -> float:
        """A track's value before any element acts on it: the plan's rest (a character's
        posture) where it has one, else the skeleton's."""
        value = self.rest.get(track)
        return self.skeleton.rest_value(track) if value is None else value

    def set_rest(self, values: dict[str, float]) -> None:
        """Set the plan's rest values (clipped into each track's limits)."""
        for track, v in values.items():
            lo, hi = self.skeleton.limits(track)
            self.rest[track] = min(max(float(v), lo), hi)
        self._compiled = None

    def start_value(self, e: TransitionElement) -> float:
        """The track's value when ``e`` begins (previous element's end value or rest)."""
        track = self._track(e.track)
        value = self.rest_value(e.track)
        for x in track:
            if x is e:
                return value
            if x.value is not None:
                value = x.value
        raise PlanError(f"{e.label} is not in track {e.track}")

    @property
    def duration_s(self) -> float:
        ends = [e.end_s for e in self.all_elements(include_spacers=True)]
        return max(ends, default=0.0)

    def validate(self) -> None:
        """Elements valid and disjoint within each track (7.2)."""
        for name, tr in self.tracks.items():
            prev: TransitionElement | None = None
            for e in tr:
                e.validate()
                if prev is not None and e.start_s < prev.end_s - 1e-9:
                    raise PlanError(
                        f"track {name}: {prev.label} [{prev.start_s:.3f}, {prev.end_s:.3f}] "
                        f"overlaps {e.label} starting {e.start_s:.3f}"
                    )
                prev = e

    def check_order(self, name: str, since_s: float = -math.inf, why: str = "") -> None:
        """Raise :class:`PlanError` naming the track and the times if the elements of track
        ``name`` that end after ``since_s`` are out of time order or overlap (7.2: a track
        is a time-ordered sequence of disjoint elements). Scans back from the track's end
        only as far as ``since_s``, so checking what an edit at ``since_s`` changed costs
        the few elements after it."""
        tr = self._track(name)
        for i in range(len(tr) - 1, 0, -1):
            a, b = tr[i - 1], tr[i]
            if b.start_s < a.end_s - 1e-9:
                what = "out of time order after" if b.start_s < a.start_s else "overlapping"
                where = f" ({why})" if why else ""
                raise PlanError(
                    f"track {name}: {b.label} starting {b.start_s:.3f} s is {what} "
                    f"{a.label} [{a.start_s:.3f}, {a.end_s:.3f}] s{where}")
            if a.end_s < since_s - 1e-9:
                return

    # ----- sampling ------------------------------------------------------------------
    def sample(self, times_s: ArrayLike) -> Samples:
        """Evaluate every track at the given times (any order), vectorised."""
        t = np.asarray(times_s, dtype=np.float64).ravel()
        if self._compiled is None:
            self._compiled = _Compiled.build(self)
        order = None
        if t.size > 1 and np.any(np.diff(t) < 0):
            order = np.argsort(t, kind="stable")
            t = t[order]
        s = self._compiled.evaluate(t)
        if order is not None:
            inv = np.empty_like(order)
            inv[order] = np.arange(order.size)
            s = Samples(
                times_s=s.times_s[inv], tracks=s.tracks, n_dofs=s.n_dofs, value=s.value[inv],
                tension=s.tension[inv], damping=s.damping[inv], k_low=s.k_low[inv],
                k_high=s.k_high[inv],
            )
        return s

    def sample_rate(self, rate_hz: float, *, end_s: float | None = None) -> Samples:
        if rate_hz <= 0:
            raise AerError(f"sampling rate must be > 0 Hz, got {rate_hz}")
        end = self.duration_s if end_s is None else end_s
        n = int(np.floor(end * rate_hz + 1e-9)) + 1
        return self.sample(np.arange(n) / rate_hz)

    # ----- JSON ----------------------------------------------------------------------
    def to_json(self) -> dict[str, Any]:
        sk = self.skeleton
        return {
            "format": FORMAT,
            "robot": sk.robot,
            "duration_s": self.duration_s,
            "dofs": [_dof_json(d) for d in sk.dofs],
            "signals": [_signal_json(s) for s in sk.signals],
            "defaults": {
                "tension_nm_per_rad": sk.default_tension_nm_per_rad,
                "damping_ratio": sk.default_damping_ratio,
            },
            "tracks": {n: [e.to_json() for e in tr] for n, tr in self.tracks.items()},
            "spacers": [e.to_json() for e in self.spacers],
            "warnings": list(self.warnings),
            "meta": self.meta,
            **({"rest": dict(self.rest)} if self.rest else {}),
        }

    def dumps(self) -> str:
        """Canonical JSON text: byte-identical for identical plans."""
        return json.dumps(self.to_json(), sort_keys=True, indent=1, allow_nan=False) + "\n"

    def plan_hash(self) -> str:
        return hashlib.sha256(self.dumps().encode()).hexdigest()

    @staticmethod
    def from_json(data: dict[str, Any], skeleton: Skeleton, source: str = "<plan>") -> BRep:
        """A plan read back from its JSON, every field checked first (:func:`check_plan_json`:
        an :class:`InputError` naming ``source`` and the field)."""
        check_plan_json(data, skeleton, source)
        b = BRep(skeleton)
        for name, elements in data["tracks"].items():
            b._track(name).extend(TransitionElement.from_json(name, e) for e in elements)
        b.spacers.extend(TransitionElement.from_json(SPACER_TRACK, e) for e in data["spacers"])
        b.warnings = list(data.get("warnings", []))
        b.meta = dict(data.get("meta", {}))
        b.rest = {str(k): float(v) for k, v in data.get("rest", {}).items()}
        b._resort()
        try:
            b.validate()
        except PlanError as exc:
            raise InputError(SourceLocation(source), str(exc),
                             "disjoint elements in each track (7.2)") from None
        return b


# ---------------------------------------------------------------------------------------
# Limits and the plan JSON check
# ---------------------------------------------------------------------------------------

#: the most transition elements (all tracks and spacers) a plan may hold: about 20 minutes
#: of every joint of a 40-DOF robot moving to a new pose every half second. The planner
#: checks the script against it before laying anything out (docs/formats.md "Limits").
MAX_PLAN_ELEMENTS: Final = 100_000
#: the longest plan, s (six hours: a whole day's installation in one plan)
MAX_PLAN_DURATION_S: Final = 6 * 3600.0
#: the largest tension or damping a plan may hold, N.m/rad (N.m.s/rad)
MAX_PLAN_TENSION_NM_PER_RAD: Final = 1000.0
#: the largest offset-curve amplitude (rad or the signal's unit) and frequency (Hz)
MAX_OFFSET_AMPLITUDE: Final = 2 * math.pi
MAX_OFFSET_FREQUENCY_HZ: Final = 1000.0


class _PlanCheck:
    """The checks of :func:`check_plan_json`, each error naming the file and the field
    (``tracks.r_elbow_pitch[3].tension[0]``) and what was expected."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, value: Any, expected: str) -> InputError:
        shown = repr(value)
        if len(shown) > 60:
            shown = shown[:57] + "..."
        return InputError(SourceLocation(self.source), f"{where} = {shown}", expected)

    def kind(self, where: str, value: Any, typ: type | tuple[type, ...], expected: str) -> Any:
        if (isinstance(value, bool) and typ is not bool) or not isinstance(value, typ):
            raise self.fail(where, value, expected)
        return value

    def number(self, where: str, value: Any, low: float = -math.inf, high: float = math.inf,
               *, optional: bool = False, what: str = "a number") -> float | None:
        if value is None and optional:
            return None
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                math.isfinite(value) and low <= value <= high):
            rng = f" in [{low:g}, {high:g}]" if math.isfinite(low) and math.isfinite(high) \
                else f" >= {low:g}" if math.isfinite(low) else ""
            raise self.fail(where, value, f"{what} (finite{rng}" +
                            (", or null)" if optional else ")"))
        return float(value)

    def pair(self, where: str, value: Any, high: float, what: str) -> None:
        if not isinstance(value, list) or len(value) != 2:
            raise self.fail(where, value, f"[start, end]: each a {what} or null")
        for i, v in enumerate(value):
            self.number(f"{where}[{i}]", v, 0.0, high, optional=True, what=what)

    def element(self, where: str, e: Any, low: float, high: float) -> float:
        if not isinstance(e, dict):
            raise self.fail(where, e, "a transition element (a JSON object)")
        missing = [k for k in ("label", "action_id", "start_s", "duration_s", "hold_s", "value",
                               "curve", "tension", "damping", "offsets", "tags", "base",
                               "provenance") if k not in e]
        if missing:
            raise InputError(SourceLocation(self.source), f"{where} without {missing[0]!r}",
                             "every key of a transition element (docs/plan-format.md)")
        label = self.kind(f"{where}.label", e["label"], dict,
                          "a label {action, cycle, pose, dof, rep}")
        for k, typ in (("action", str), ("cycle", int), ("pose", int), ("dof", str),
                       ("rep", int)):
            if k not in label:
                raise self.fail(f"{where}.label", label, f"a label with {k!r}")
            self.kind(f"{where}.label.{k}", label[k], typ,
                      "a string" if typ is str else "a whole number")
        self.kind(f"{where}.action_id", e["action_id"], int, "a whole number")
        lim = MAX_PLAN_DURATION_S
        start = self.number(f"{where}.start_s", e["start_s"], -lim, lim, what="seconds")
        d = self.number(f"{where}.duration_s", e["duration_s"], 0.0, lim,
                        what="a duration in seconds")
        h = self.number(f"{where}.hold_s", e["hold_s"], 0.0, lim, what="a hold in seconds")
        self.number(f"{where}.value", e["value"], low, high, optional=True,
                    what="a value within the track's set points")
        curve = e["curve"]
        if not isinstance(curve, list) or len(curve) != 4:
            raise self.fail(f"{where}.curve", curve, "[tR0, pR0, tR1, pR1]: four numbers")
        for i, v in enumerate(curve):
            self.number(f"{where}.curve[{i}]", v, -1e6, 1e6, what="a tangent")
        try:
            Hermite2D(*curve)
        except CurveError as exc:
            raise self.fail(f"{where}.curve", curve, f"a valid transition curve ({exc})"
                            ) from None
        self.pair(f"{where}.tension", e["tension"], MAX_PLAN_TENSION_NM_PER_RAD,
                  "tension in N.m/rad")
        self.pair(f"{where}.damping", e["damping"], MAX_PLAN_TENSION_NM_PER_RAD,
                  "damping in N.m.s/rad")
        offsets = self.kind(f"{where}.offsets", e["offsets"], list, "a list of offset curves")
        for i, o in enumerate(offsets):
            w = f"{where}.offsets[{i}]"
            self.kind(w, o, dict, "an offset curve {kind, amplitude, frequency_hz, ...}")
            unknown = set(o) - {"kind", "amplitude", "frequency_hz", "phase_rad", "envelope"}
            if unknown or "amplitude" not in o or "frequency_hz" not in o:
                raise self.fail(w, o, "kind, amplitude, frequency_hz, phase_rad, envelope")
            self.kind(f"{w}.kind", o.get("kind", "sine"), str, "an offset kind ('sine')")
            self.number(f"{w}.amplitude", o["amplitude"], -MAX_OFFSET_AMPLITUDE,
                        MAX_OFFSET_AMPLITUDE, what="an amplitude")
            self.number(f"{w}.frequency_hz", o["frequency_hz"], 0.0, MAX_OFFSET_FREQUENCY_HZ,
                        what="a frequency in Hz")
            self.number(f"{w}.phase_rad", o.get("phase_rad", 0.0), -1e6, 1e6, what="radians")
            self.kind(f"{w}.envelope", o.get("envelope", True), bool, "true or false")
            try:
                OffsetCurve(**o)
            except CurveError as exc:
                raise self.fail(w, o, f"a valid offset curve ({exc})") from None
        self.kind(f"{where}.tags", e["tags"], dict, "an object of planner tags")
        base = e["base"]
        if not isinstance(base, list) or len(base) != 2:
            raise self.fail(f"{where}.base", base, "[duration_s, hold_s] of the base layout")
        for i, v in enumerate(base):
            self.number(f"{where}.base[{i}]", v, 0.0, lim, optional=True, what="seconds")
        prov = self.kind(f"{where}.provenance", e["provenance"], dict,
                         "an object: attribute -> list of [property, channel, level, params]")
        for k, entries in prov.items():
            if not isinstance(entries, list) or not all(
                    isinstance(x, list) and len(x) == 4 and all(isinstance(s, str) for s in x)
                    for x in entries):
                raise self.fail(f"{where}.provenance.{k}", entries,
                                "a list of [property, channel, level, params] strings")
        assert start is not None and d is not None and h is not None
        return start + d + h


def check_plan_json(data: Any, skeleton: Skeleton, source: str = "<plan>") -> None:
    """Check a parsed ``aer-brep/1`` plan before anything is built from it: its format and
    robot, every track a DOF or signal of ``skeleton``, every element complete, every
    number finite and in range (values within the track's set points, tensions and
    damping in [0, MAX_PLAN_TENSION_NM_PER_RAD], durations and holds >= 0), at most
    MAX_PLAN_ELEMENTS elements and MAX_PLAN_DURATION_S seconds. Raises
    :class:`~aer_robot.errors.InputError` naming ``source`` and the field."""
    c = _PlanCheck(source)
    c.kind("the plan", data, dict, f"an {FORMAT} plan (a JSON object)")
    if data.get("format") != FORMAT:
        raise InputError(SourceLocation(source), f"format = {data.get('format')!r}: not an "
                         f"{FORMAT} plan", f"format = {FORMAT!r}")
    if data.get("robot") != skeleton.robot:
        raise InputError(SourceLocation(source), f"a plan for robot {data.get('robot')!r}",
                         f"a plan for {skeleton.robot!r}, the robot it is loaded for")
    tracks = c.kind("tracks", data.get("tracks"), dict,
                    "an object: track name -> list of transition elements")
    spacers = c.kind("spacers", data.get("spacers", []), list, "a list of spacer elements")
    c.kind("warnings", data.get("warnings", []), list, "a list of strings")
    c.kind("meta", data.get("meta", {}), dict, "an object")
    rest = c.kind("rest", data.get("rest", {}), dict, "an object: track name -> rest value")
    for name, v in rest.items():
        if name not in skeleton.track_index_map:
            raise InputError(SourceLocation(source), f"rest.{name}",
                             f"a DOF or signal of robot {skeleton.robot}",
                             suggestion=did_you_mean(name, skeleton.track_names))
        lo, hi = skeleton.limits(name)
        if (not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v)
                or not lo - 1e-9 <= v <= hi + 1e-9):
            raise InputError(SourceLocation(source), f"rest.{name} = {v!r}",
                             f"a number within {name}'s limits [{lo:g}, {hi:g}]")
    n = len(spacers)
    for name, elements in tracks.items():
        if name not in skeleton.track_index_map:
            hint = did_you_mean(name, skeleton.track_names)
            raise InputError(SourceLocation(source), f"track {name!r}",
                             f"a DOF or signal of robot {skeleton.robot}", suggestion=hint)
        c.kind(f"tracks.{name}", elements, list, "a list of transition elements")
        n += len(elements)
    if n > MAX_PLAN_ELEMENTS:
        raise InputError(SourceLocation(source), f"{n} transition elements",
                         f"at most {MAX_PLAN_ELEMENTS} in one plan (docs/formats.md, Limits)")
    end_s = 0.0
    for name, elements in tracks.items():
        if skeleton.is_signal(name):
            s = skeleton.signal(name)
            low, high = s.lower - 1e-9, s.upper + 1e-9
        else:
            d = skeleton.dof(name)
            low, high = d.theta_low_rad, d.theta_high_rad
        for i, e in enumerate(elements):
            end_s = max(end_s, c.element(f"tracks.{name}[{i}]", e, low, high))
    for i, e in enumerate(spacers):
        end_s = max(end_s, c.element(f"spacers[{i}]", e, -math.inf, math.inf))
    if end_s > MAX_PLAN_DURATION_S:
        raise InputError(SourceLocation(source), f"a plan of {end_s:g} s",
                         f"at most {MAX_PLAN_DURATION_S:g} s (docs/formats.md, Limits)")


def _order_key(e: TransitionElement) -> tuple[float, float]:
    return (e.start_s, e.end_s)


def _dof_json(d: DofSpec) -> dict[str, Any]:
    return {"name": d.name, "zone": d.zone, "lower_rad": d.lower_rad, "upper_rad": d.upper_rad,
            "theta_low_rad": d.theta_low_rad, "theta_high_rad": d.theta_high_rad,
            "rest_rad": d.rest_rad}


def _signal_json(s: SignalSpec) -> dict[str, Any]:
    return {"name": s.name, "unit": s.unit, "default": s.default,
            "lower": s.lower if np.isfinite(s.lower) else None,
            "upper": s.upper if np.isfinite(s.upper) else None}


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


@dataclass
class _Compiled:
    """Flat arrays of all elements, built once per plan change, for vectorised sampling."""

    skeleton: Skeleton
    names: tuple[str, ...]
    n_dofs: int
    track_of: NDArray[np.int64]  # per element, grouped by track then time
    start: FloatArray
    dur: FloatArray
    end: FloatArray
    v0: FloatArray
    v1: FloatArray
    curve_id: NDArray[np.int64]
    t0: FloatArray
    t1: FloatArray
    d0: FloatArray
    d1: FloatArray
    offsets: list[tuple[int, tuple[OffsetCurve, ...]]]
    bounds: NDArray[np.int64]  # track k's elements are [bounds[k], bounds[k+1])
    rest: FloatArray
    bank: CurveBank
    damping_is_ratio: bool  # no element sets damping: kd = ratio x T everywhere

    @staticmethod
    def build(b: BRep) -> _Compiled:
        sk = b.skeleton
        names = sk.track_names
        rows: list[tuple[float, ...]] = []
        offsets: list[tuple[int, tuple[OffsetCurve, ...]]] = []
        curves: dict[tuple[float, float, float, float], int] = {}
        bounds = [0]
        rest = np.array([b.rest_value(n) for n in names])
        ratio = sk.default_damping_ratio
        for k, name in enumerate(names):
            value = float(rest[k])
            # the gains as track_gains resolves them (inlined: no Gains per element)
            tension = sk.default_tension_nm_per_rad
            damping: float | None = None
            for e in b.tracks[name]:
                end_val = value if e.value is None else e.value
                cid = curves.setdefault(e.curve.as_tuple(), len(curves))
                t_start = tension if e.start_tension is None else e.start_tension
                t_end = t_start if e.end_tension is None else e.end_tension
                if e.start_damping is not None:
                    damping = e.start_damping
                d_start = ratio * t_start if damping is None else damping
                if e.end_damping is not None:
                    damping = e.end_damping
                d_end = ratio * t_end if damping is None else damping
                tension = t_end
                rows.append((k, e.start_s, e.duration_s, e.end_s, value, end_val, cid,
                             t_start, t_end, d_start, d_end))
                if e.offsets:
                    offsets.append((len(rows) - 1, e.offsets))
                value = end_val
            bounds.append(len(rows))
        arr = np.array(rows, dtype=np.float64).reshape(-1, 11)
        # sampling needs every track's starts in order (one array op: a clear error, not
        # numpy's "repeats may not contain negative values" in _step_fill)
        bad = np.flatnonzero((np.diff(arr[:, 1]) < 0) & (np.diff(arr[:, 0]) == 0))
        if bad.size:
            i = int(bad[0])
            name = names[int(arr[i, 0])]
            raise PlanError(f"track {name}: an element starting {arr[i + 1, 1]:.3f} s is out "
                            f"of time order after one starting {arr[i, 1]:.3f} s (7.2)")
        return _Compiled(
            skeleton=sk, names=names, n_dofs=len(sk.dofs), track_of=arr[:, 0].astype(np.int64),
            start=arr[:, 1], dur=arr[:, 2], end=arr[:, 3], v0=arr[:, 4], v1=arr[:, 5],
            curve_id=arr[:, 6].astype(np.int64), t0=arr[:, 7], t1=arr[:, 8], d0=arr[:, 9],
            d1=arr[:, 10], offsets=offsets, bounds=np.array(bounds, dtype=np.int64), rest=rest,
            bank=CurveBank(list(curves)),
            damping_is_ratio=not any(e.start_damping is not None or e.end_damping is not None
                                     for tr in b.tracks.values() for e in tr),
        )

    def _step_fill(self, i_start: NDArray[np.int64], n_t: int, n_tracks: int,
                   first: FloatArray, after: FloatArray) -> FloatArray:
        """(n_tracks, n_t): per track, ``first[k]`` until its first element starts, then each
        element's ``after`` value from its start until the next element of the track starts."""
        lengths = np.empty(i_start.size + n_tracks, dtype=np.int64)
        values = np.empty(i_start.size + n_tracks)
        pos = 0
        for k in range(n_tracks):
            lo, hi = int(self.bounds[k]), int(self.bounds[k + 1])
            m = hi - lo
            edges = np.concatenate(([0], i_start[lo:hi], [n_t]))
            lengths[pos : pos + m + 1] = np.diff(edges)
            values[pos] = first[k]
            values[pos + 1 : pos + m + 1] = after[lo:hi]
            pos += m + 1
        return np.repeat(values[:pos], lengths[:pos]).reshape(n_tracks, n_t)

    def evaluate(self, t: FloatArray) -> Samples:
        n_t, n_tr, n_d = t.size, len(self.names), self.n_dofs
        sk = self.skeleton
        i_start = np.searchsorted(t, self.start, side="left")
        i_move_end = np.searchsorted(t, self.start + self.dur, side="left")
        # Held and idle samples: the state after the latest element that has started.
        value = self._step_fill(i_start, n_t, n_tr, self.rest, self.v1)
        dof_el = int(self.bounds[n_d])
        tdef = np.full(n_d, sk.default_tension_nm_per_rad)
        tension = self._step_fill(i_start[:dof_el], n_t, n_d, tdef, self.t1[:dof_el])
        # where no damping is set anywhere it is the default ratio of the tension (6.3.6)
        ratio_only = self.damping_is_ratio
        damping = (tension * sk.default_damping_ratio if ratio_only else
                   self._step_fill(i_start[:dof_el], n_t, n_d, sk.default_damping_ratio * tdef,
                                   self.d1[:dof_el]))
        # Moving samples, grouped by curve so each group is one contiguous slice. Per-element
        # quantities are expanded with np.repeat (sequential) rather than gathered per sample.
        counts = i_move_end - i_start
        moving = np.nonzero(counts > 0)[0]
        if moving.size:
            moving = moving[np.argsort(self.curve_id[moving], kind="stable")]
            cnt = counts[moving]
            total = int(cnt.sum())
            csum = np.cumsum(cnt)
            first = csum - cnt  # where each element's run starts in the flat arrays
            si = np.arange(total)  # sample index: the run's start plus the index within it
            si += np.repeat(i_start[moving] - first, cnt)
            tn = t[si]
            tn -= np.repeat(self.start[moving], cnt)
            tn *= np.repeat(1.0 / self.dur[moving], cnt)  # moving elements have dur > 0
            p = np.empty_like(tn)
            cids = self.curve_id[moving]
            edges = np.flatnonzero(np.diff(cids)) + 1
            bounds = [0, *first[edges].tolist(), total]
            gids = [int(cids[0]), *cids[edges].tolist()]
            for g, lo_i, hi_i in zip(gids, bounds[:-1], bounds[1:], strict=True):
                p[lo_i:hi_i] = self.bank.progress(g, tn[lo_i:hi_i])
            trk_m = self.track_of[moving]
            flat = si
            flat += np.repeat(trk_m * n_t, cnt)
            v0 = self.v0[moving]
            moved = p * np.repeat(self.v1[moving] - v0, cnt)
            moved += np.repeat(v0, cnt)
            value.ravel()[flat] = moved
            # Gains change only where an element's start and end gains differ; elsewhere the
            # step fill already holds them.
            ramp_el = (trk_m < n_d) & ((self.t0 != self.t1) | (self.d0 != self.d1))[moving]
            if np.any(ramp_el):
                ramp = np.repeat(ramp_el, cnt)
                el = np.repeat(moving, cnt)[ramp]
                flat = flat[ramp]
                pc = np.clip(p[ramp], 0.0, 1.0)
                tension.ravel()[flat] = self.t0[el] + (self.t1[el] - self.t0[el]) * pc
                if ratio_only:
                    damping.ravel()[flat] = tension.ravel()[flat] * sk.default_damping_ratio
                else:
                    damping.ravel()[flat] = self.d0[el] + (self.d1[el] - self.d0[el]) * pc
        # Offset curves over each element's transition and hold.
        for j, curves in self.offsets:
            a = int(i_start[j])
            z = int(np.searchsorted(t, self.end[j], side="right"))
            if z > a:
                k = int(self.track_of[j])
                elapsed = t[a:z] - self.start[j]
                span = float(self.end[j] - self.start[j])
                for c in curves:
                    value[k, a:z] += c.evaluate(elapsed, span)
        # kH = T (v - thL) / (thH - thL), kL = T - kH (eqs 6.10-6.11, no external torque),
        # computed row-wise in place: the same formula as aer_robot.actuator.isoangle_gains.
        lo = sk.theta_low_rad[:, None]
        set_span = (sk.theta_high_rad - sk.theta_low_rad)[:, None]
        k_high = value[:n_d] - lo
        k_high *= tension
        k_high /= set_span
        np.maximum(k_high, 0.0, out=k_high)
        np.minimum(k_high, tension, out=k_high)
        k_low = tension - k_high
        return Samples(times_s=t, tracks=self.names, n_dofs=n_d, value=value.T,
                       tension=tension.T, damping=damping.T, k_low=k_low.T, k_high=k_high.T)
