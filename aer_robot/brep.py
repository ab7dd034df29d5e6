"""The base representation, BRep (thesis 7.2): the plan every simulator and the streamer run.

One time-ordered track of :class:`TransitionElement` per DOF and signal parameter of the
robot's :class:`~aer_robot.skeleton.Skeleton`, a spacer track (8.1.4) and per-step
:class:`ControlParam` overrides of reactive controllers (7.5). It implements the commands of
Tables 7.2-7.4 and the queries of Table 7.5, vectorised sampling of the whole plan at any
array of times, and a lossless JSON form (``aer-brep/1``, docs/plan-format.md). How a
track's values, tension and damping move: docs/core.md, "aer_robot/brep.py".
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterable, Iterator
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from aer_robot.arrays import FloatArray
from aer_robot.brep_check import (
    FORMAT,
    MAX_OFFSET_AMPLITUDE,
    MAX_OFFSET_FREQUENCY_HZ,
    MAX_PLAN_DURATION_S,
    MAX_PLAN_ELEMENTS,
    MAX_PLAN_TENSION_NM_PER_RAD,
    check_plan_json,
)
from aer_robot.brep_elements import (
    SPACER_TRACK,
    ControlParam,
    Gains,
    Provenance,
    Samples,
    TransitionElement,
    track_gains,
)
from aer_robot.brep_sample import _Compiled
from aer_robot.errors import AerError, InputError, PlanError, SkeletonError, SourceLocation
from aer_robot.labels import Label, LabelPattern
from aer_robot.skeleton import DofSpec, SignalSpec, Skeleton

__all__ = [
    "FORMAT", "MAX_OFFSET_AMPLITUDE", "MAX_OFFSET_FREQUENCY_HZ", "MAX_PLAN_DURATION_S",
    "MAX_PLAN_ELEMENTS", "MAX_PLAN_TENSION_NM_PER_RAD", "SPACER_TRACK", "BRep", "ControlParam",
    "FloatArray", "Gains", "Provenance", "Samples", "TransitionElement", "check_plan_json",
    "track_gains",
]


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
        last = track[-1] if track else None
        # _order_key(last) > _order_key(element), without the two tuples (the base layout
        # appends every element of the plan, nearly all in order)
        if last is not None and (last.start_s > element.start_s or (
                last.start_s == element.start_s and last.end_s > element.end_s)):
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

    def neutral_to_rest(self, prop: str, channel: str) -> None:
        """An element that sets a DOF back to the skeleton's rest (an action's return to
        neutral) goes to the plan's rest instead, where it has one (noted as ``prop``)."""
        for track, elements in self.tracks.items():
            if track not in self.rest or self.skeleton.is_signal(track):
                continue
            neutral = self.skeleton.rest_value(track)
            for e in elements:
                if e.value is not None and abs(e.value - neutral) <= 1e-12:
                    e.value = self.rest_value(track)
                    e.note("value", Provenance(
                        prop, channel, str(e.label), f"the action's neutral {neutral:g} is "
                        f"the character's rest {e.value:.4f}"))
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
