"""The take timeline: actions planned one at a time by the real MPI and spliced into one BRep.

Shared by a live session (:mod:`aer_robot.live.planner`) and the re-planning of its recording
(:func:`plan_take`), so a take re-plans to the motion performed (thesis 10.2.6). Entries, in
order of (start, sequence), are each planned alone by :class:`~aer_robot.mpi.Planner` with
the sketches and their edits (no generators, no timeline-level timing), then spliced in: a
running action on a track the new one drives is cut, the new one starts from the track's
value and velocity, untaken tracks settle; ``live_tension`` splits the running transition.
The rules in full: docs/live.md, "aer_robot/live/timeline.py".
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

from aer_robot.actions import Script, ScriptEntry
from aer_robot.brep import BRep, TransitionElement
from aer_robot.errors import PlanError
from aer_robot.labels import Label
from aer_robot.live import splice
from aer_robot.live.splice import TrackState
from aer_robot.mpi import Attachment, PlanInputs, Planner
from aer_robot.properties.base import Category
from aer_robot.skeleton import Skeleton

#: actions the live planner generates (their descriptions are written to the take's .act)
HOLD: Final = "live_hold"
STOP: Final = "live_stop"
REST: Final = "live_rest"
IDLE: Final = "live_idle"
GAZE: Final = "live_gaze"
TENSION: Final = "live_tension"
GENERATED: Final = (HOLD, STOP, REST, IDLE, GAZE, TENSION)
KIND_OF: Final[dict[str, str]] = {HOLD: "hold", STOP: "stop", REST: "rest", IDLE: "idle",
                                  GAZE: "gaze", TENSION: "tension"}
#: timing properties that place actions on the global timeline: not part of a take
TIMELINE_PROPERTIES: Final = frozenset({"Synchronize", "SetRhythm", "SyncToBeats"})
_ALIAS_SEQ: Final = re.compile(r"\.(\d+)$")


def alias_for(action: str, seq: int) -> str:
    return f"{action}.{seq}"


def seq_of(alias: str) -> int:
    """The sequence number of a take alias (``wave.12`` -> 12); -1 if it has none."""
    m = _ALIAS_SEQ.search(alias)
    return int(m.group(1)) if m else -1


@dataclass(frozen=True)
class BlendOptions:
    """How joins are made: the settle time of tracks that stop (s), the steepest start
    slope a matched transition may take (progress per normalised time) and the tension
    ramp of a held joint (s)."""

    blend_s: float = 0.25
    max_start_slope: float = 4.0
    tension_ramp_s: float = 0.2


@dataclass
class Planned:
    """One script entry planned by the MPI, not yet spliced: its elements per track."""

    entry: ScriptEntry
    kind: str
    seq: int
    elements: dict[str, list[TransitionElement]]
    warnings: list[str]
    plan_s: float = 0.0

    @property
    def start_s(self) -> float:
        return self.entry.start_s

    @property
    def alias(self) -> str:
        return self.entry.name


@dataclass
class Instance:
    """A spliced action of the take."""

    seq: int
    alias: str
    kind: str
    entry: ScriptEntry
    action_id: int
    tracks: frozenset[str]
    start_s: float
    cut_s: float | None = None
    end_s: float = 0.0

    def active_at(self, t: float) -> bool:
        return self.start_s < t - splice.EPS_S and self.end_s > t + splice.EPS_S


@dataclass
class TakeTimeline:
    """A take's BRep built entry by entry (see the module docstring)."""

    skeleton: Skeleton
    sketches: Sequence[tuple[str, list[Attachment]]]
    edits: Sequence[tuple[str, list[Attachment]]]
    planner: Planner
    options: BlendOptions = field(default_factory=BlendOptions)
    world: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    brep: BRep = field(init=False)
    instances: list[Instance] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.brep = BRep(self.skeleton)
        self.brep.meta = {"timeline": "take", "actions": []}
        self._dropped_props: set[str] = set()

    # ----- planning ----------------------------------------------------------------
    def _channels(self, chans: Iterable[tuple[str, list[Attachment]]], alias: str
                  ) -> list[tuple[str, list[Attachment]]]:
        out = []
        for name, atts in chans:
            keep = []
            for a in atts:
                if a.prop.category is Category.GENERATOR or a.prop.name in TIMELINE_PROPERTIES:
                    if a.prop.name not in self._dropped_props:
                        self._dropped_props.add(a.prop.name)
                        self.warn(f"{a.prop.origin.loc}: {a.prop.name} is not part of a take "
                                  "(generators and timeline synchronisation are left out; "
                                  "the live session makes idle motion itself)")
                    continue
                if a.pattern.matches_action(alias):
                    keep.append(a)
            out.append((name, keep))
        return out

    def plan(self, entry: ScriptEntry, extra: Sequence[tuple[str, list[Attachment]]] = ()
             ) -> Planned:
        """Plan one entry alone at its start (the real MPI); ``extra`` edit channels follow
        the timeline's own."""
        import time

        t0 = time.perf_counter()
        script = Script()
        script.add_action(entry)
        inputs = PlanInputs(
            skeleton=self.skeleton, script=script,
            sketches=self._channels(self.sketches, entry.name),
            edits=self._channels([*self.edits, *extra], entry.name), world=dict(self.world),
            warn_unmatched_edits=False)  # the take's lines are for the other actions too
        sub = self.planner.plan(inputs)
        elements: dict[str, list[TransitionElement]] = {}
        for track, els in sub.tracks.items():
            if els:
                elements[track] = els
        kind = KIND_OF.get(entry.action.name, "action")
        return Planned(entry, kind, seq_of(entry.name), elements, list(sub.warnings),
                       time.perf_counter() - t0)

    # ----- splicing ----------------------------------------------------------------
    def elements_of(self, inst: Instance, track: str) -> list[TransitionElement]:
        return [e for e in self.brep.tracks[track] if e.action_id == inst.action_id]

    def _end_of(self, inst: Instance) -> float:
        ends = [e.end_s for tr in inst.tracks for e in self.elements_of(inst, tr)]
        return max(ends, default=inst.start_s)

    def _running_tracks(self, inst: Instance, t: float) -> frozenset[str]:
        """The tracks of ``inst`` on which one of its elements ends after ``t`` (runs at
        ``t`` or starts later). Tracks are time-ordered and disjoint, so each is scanned back
        from its end only as far as ``t``."""
        out = []
        for tr in inst.tracks:
            for e in reversed(self.brep.tracks[tr]):
                if e.end_s <= t + splice.EPS_S:
                    break
                if e.action_id == inst.action_id:
                    out.append(tr)
                    break
        return frozenset(out)

    def _check_order(self, tracks: Iterable[str], t: float, why: str) -> None:
        """Every changed track still time-ordered and disjoint from ``t`` on (the past
        never changes): a clear error here rather than a wrong sample later."""
        for tr in sorted(tracks):
            self.brep.check_order(tr, t, why)

    def active(self, t: float) -> list[Instance]:
        return [i for i in self.instances if i.active_at(t)]

    def splice(self, op: Planned) -> Instance:
        """Put a planned entry into the take at its start (rules 2-4 of the module)."""
        sk = self.skeleton
        t = op.start_s
        everything = op.kind in ("hold", "stop")
        tracks = frozenset(sk.track_names) if everything else frozenset(op.elements)
        aid = len(self.instances)
        inst = Instance(op.seq, op.alias, op.kind, op.entry, aid, frozenset(op.elements), t)
        victims: list[tuple[Instance, frozenset[str]]] = []
        for y in self.instances:
            if y.end_s <= t + splice.EPS_S or y.start_s > t + splice.EPS_S:
                continue
            # An action cut before whose settles still run drives only those tracks: the
            # others were taken over, and it must neither be cut nor settle there again (a
            # second settle stacked on the taker's track: a pop, elements out of order).
            # An action not cut yet drives all its tracks (nothing else moves them).
            own = self._running_tracks(y, t)
            mine = y.tracks if y.cut_s is None else own
            shared = mine if everything else mine & tracks
            if not shared:
                continue
            # an action is cut on all its tracks; a tension ramp only where it is taken over
            victims.append((y, shared if y.kind == "tension" else own))
        touched = set(tracks) | {tr for _, cut in victims for tr in cut}
        before = {tr: splice.track_state(self.brep, tr, t) for tr in touched}
        why = f"{op.alias} at {t:.3f} s"
        settles: list[TransitionElement] = []
        for y, cut in victims:
            for tr in sorted(cut):
                splice.cut_track(self.brep, tr, self.elements_of(y, tr), t, f"cut by {why}")
            y.cut_s = t
            y.end_s = self._end_of(y)
            if y.kind == "tension":
                continue
            for tr in sorted(cut - frozenset(op.elements)):
                s = splice.settle_element(self.brep, tr, t, before[tr], self.options.blend_s,
                                          (y.action_id, Label(y.alias, -1, -1, tr)),
                                          f"cut by {why}")
                if s is not None:
                    settles.append(s)
                    y.end_s = max(y.end_s, s.end_s)
        for s in settles:
            self.brep.add_transition_element(s)
        for els in op.elements.values():
            for e in els:
                e.action_id = aid
                self.brep.add_transition_element(e)
        if op.kind != "tension":
            self._match(inst, op, before, why)
        self._check_order(touched | set(op.elements), t, why)
        self.instances.append(inst)
        inst.end_s = self._end_of(inst)
        self.brep.meta["actions"].append({
            "action_id": aid, "name": op.entry.action.name, "alias": op.alias,
            "track": op.entry.track, "script_start_s": t, "seq": op.seq})
        self.brep.warnings.extend(w for w in op.warnings if w not in self.brep.warnings)
        return inst

    def _match(self, inst: Instance, op: Planned, before: Mapping[str, TrackState],
               why: str) -> None:
        t = op.start_s
        for tr, els in op.elements.items():
            first = min(els, key=lambda e: e.start_s)
            st = before[tr]
            if abs(first.start_s - t) <= splice.EPS_S:
                v0 = self.brep.start_value(first)
                splice.match_start_velocity(self.brep, first, v0, st.velocity,
                                            self.options.max_start_slope, f"joined by {why}")
            elif abs(st.velocity) > 1e-6:
                gap = first.start_s - t
                if gap <= self.options.blend_s and first.duration_s > 0:
                    # a succession lag on a moving track: the first transition starts now
                    # (keeping its end) so the motion flows on instead of braking for the lag
                    first.duration_s += gap
                    first.start_s = t
                    first.tags["live_lag_absorbed_s"] = gap
                    self.brep.touched()
                    self.brep.tracks[tr].sort(key=lambda e: (e.start_s, e.end_s))
                    v0 = self.brep.start_value(first)
                    splice.match_start_velocity(self.brep, first, v0, st.velocity,
                                                self.options.max_start_slope,
                                                f"joined by {why}")
                    continue
                s = splice.settle_element(self.brep, tr, t, st, self.options.blend_s,
                                          (inst.action_id, Label(inst.alias, -1, -1, tr)),
                                          f"lag before {why}")
                if s is not None:
                    self.brep.add_transition_element(s)
        self.brep.touched()

    # ----- later changes -------------------------------------------------------------
    def replan_from(self, inst: Instance, since_s: float,
                    extra: Sequence[tuple[str, list[Attachment]]] = ()) -> Planned:
        """Re-plan a spliced action with its edit lines as they are now and replace its
        elements that start at or after ``since_s`` (its earlier ones must not change:
        new lines only address poses that have not started)."""
        op = self.plan(inst.entry, extra)
        for tr in inst.tracks | frozenset(op.elements):
            if tr not in inst.tracks:
                raise PlanError(f"re-planning {inst.alias}: it now drives {tr}, which it did "
                                "not when it started")
            keep = [e for e in self.brep.tracks[tr]
                    if e.action_id != inst.action_id or e.start_s < since_s - splice.EPS_S]
            new = [e for e in op.elements.get(tr, []) if e.start_s >= since_s - splice.EPS_S]
            for e in new:
                e.action_id = inst.action_id
            self.brep.tracks[tr][:] = sorted([*keep, *new], key=lambda e: (e.start_s, e.end_s))
        self.brep.touched()
        self._check_order(inst.tracks, since_s, f"re-planning {inst.alias} from {since_s:.3f} s")
        inst.end_s = self._end_of(inst)
        return op

    def apply_tension(self, inst: Instance, values: Mapping[str, float]) -> None:
        """A ``live_tension`` entry: from its start, ramp each joint to its new tension."""
        for dof, value in values.items():
            splice.split_for_tension(self.brep, dof, inst.start_s, value,
                                     self.options.tension_ramp_s,
                                     (inst.action_id, Label(inst.alias, 0, 0, dof)),
                                     f"{inst.alias}: tension -> {value:.3g} N.m/rad")
        inst.tracks = frozenset(values)
        self._check_order(values, inst.start_s, f"{inst.alias} at {inst.start_s:.3f} s")
        inst.end_s = self._end_of(inst)

    def warn(self, msg: str) -> None:
        if msg not in self.warnings:
            self.warnings.append(msg)
            self.brep.warnings.append(msg)


def tension_values(alias: str, channels: Iterable[tuple[str, list[Attachment]]],
                   skeleton: Skeleton) -> dict[str, float]:
    """The joint tensions a ``live_tension`` entry sets: its ``SetTension {ALIAS * * DOF}
    ABS T nm`` lines (later lines win), in N.m/rad."""
    out: dict[str, float] = {}
    for _, atts in channels:
        for a in atts:
            if a.pattern.name != alias or a.prop.name != "SetTension":
                continue
            v = a.prop.values.get("tension")
            dofs = a.pattern.dofs if a.pattern.dofs is not None else skeleton.dof_names
            for d in dofs:
                if skeleton.is_signal(d):
                    continue
                if isinstance(v, str):
                    out[d] = skeleton.tension_level(d, v)
                elif v is None:
                    continue
                elif a.prop.values.get("unit") == "nm":
                    out[d] = float(v)
                else:
                    out[d] = float(v) * skeleton.thesis_tension_unit_nm_per_rad
    return out


def plan_take(inputs: PlanInputs, planner: Planner | None = None,
              options: BlendOptions | None = None) -> BRep:
    """Plan a recorded take (``set timeline take``) by the rules of the module docstring:
    the same splicing the live session did, entry by entry in (start, sequence) order."""
    tl = TakeTimeline(inputs.skeleton, inputs.sketches, inputs.edits, planner or Planner(),
                      options or options_from_meta(inputs.meta), inputs.world)
    entries = sorted(inputs.script.entries(), key=lambda e: (e.start_s, seq_of(e.name), e.name))
    for entry in entries:
        op = tl.plan(entry)
        inst = tl.splice(op)
        if op.kind == "tension":
            tl.apply_tension(inst, tension_values(entry.name, inputs.edits, inputs.skeleton))
    tl.brep.validate()
    tl.brep.meta.update({k: v for k, v in inputs.meta.items() if k != "actions"})
    tl.brep.meta["timeline"] = "take"
    tl.brep.warnings = [*inputs.warnings, *tl.brep.warnings]
    return tl.brep


def options_from_meta(meta: Mapping[str, Any]) -> BlendOptions:
    """Blend options stored by a recording (``set live_blend_s ...``), else defaults."""
    settings = meta.get("settings", {}) if isinstance(meta.get("settings"), dict) else {}

    def num(key: str, default: float) -> float:
        v = settings.get(key)
        try:
            x = float(str(v)) if v is not None else default
        except (TypeError, ValueError):
            return default
        return x if math.isfinite(x) and x >= 0 else default

    d = BlendOptions()
    return BlendOptions(num("live_blend_s", d.blend_s),
                        num("live_max_start_slope", d.max_start_slope),
                        num("live_tension_ramp_s", d.tension_ramp_s))


__all__ = [
    "GENERATED", "HOLD", "IDLE", "REST", "STOP", "TENSION", "BlendOptions", "Instance",
    "Planned", "TakeTimeline", "alias_for", "plan_take", "seq_of", "tension_values",
]
