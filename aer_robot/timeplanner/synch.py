"""SynchWithTimeline (thesis 8.1.3, 8.2.2): place actions at points in time with the three
scaling options of 8.1.3 (shift and leave gaps, scale to avoid overlap, or scale to fill)."""

from __future__ import annotations

import math
from collections.abc import Sequence

from aer_robot.brep import SPACER_TRACK, TransitionElement
from aer_robot.errors import PlanError
from aer_robot.timeplanner.model import (
    EPS,
    SYNC_TOL,
    TINY,
    BeatSync,
    TimeSync,
    base_start_of,
    sort_tracks,
)
from aer_robot.timeplanner.state import TimelineState


class SynchWithTimeline(TimelineState):
    """SynchWithTimeline of 8.1.3 (:meth:`synch_all`)."""

    def edge_time(self, sy: TimeSync) -> float:
        return (self.first_start(sy.action_id) if sy.edge == "start"
                else self.last_end(sy.action_id))

    def moved_from(self, cs: float, *, whole: bool) -> list[TransitionElement]:
        """What a sync shift moves. ``whole``: every action that starts at or after ``cs``
        (a layered action that started earlier is not cut apart) and the gap spacers that
        start at or after ``cs``. Otherwise every element and spacer starting at or after
        ``cs`` (the literal rule, which inserts or removes time at ``cs``)."""
        lo = cs - TINY
        if not whole:
            return [e for e in self.brep.all_elements(include_spacers=True) if e.start_s >= lo]
        out: list[TransitionElement] = []
        for aid, els in self.by_action.items():
            if aid >= 0 and min(e.start_s for e in els) >= lo:
                out.extend(els)
        out.extend(sp for sp in self.brep.spacers if sp.action_id < 0 and sp.start_s >= lo)
        return out

    def shift_clash(self, moved: list[TransitionElement], delta: float
                    ) -> tuple[str, TransitionElement, TransitionElement] | None:
        """The first overlap on a DOF/signal track that shifting ``moved`` by ``delta``
        would make between a moved and a held element: (track, held, moved)."""
        ids = {id(e) for e in moved}
        for name, tr in self.brep.tracks.items():
            if not any(id(e) in ids for e in tr):
                continue
            rows = sorted(((e.start_s + delta, e.end_s + delta, True, e) if id(e) in ids
                           else (e.start_s, e.end_s, False, e) for e in tr),
                          key=lambda r: (r[0], r[1]))
            run_end, run_moved, run_e = -math.inf, False, tr[0]
            for s0, e0, mv, e in rows:
                if run_end - s0 > EPS and mv != run_moved:
                    return (name, run_e, e) if mv else (name, e, run_e)
                if e0 > run_end:
                    run_end, run_moved, run_e = e0, mv, e
        return None

    def synch_all(self, syncs: Sequence[TimeSync]) -> None:
        sort_tracks(self.brep)
        anchor = 0.0
        done: list[TimeSync] = []
        for sy in sorted(syncs, key=lambda s: s.time_s):
            name = self.aname(sy.action_id)
            cs = self.first_start(sy.action_id)
            current = self.edge_time(sy)
            delta = sy.time_s - current
            ds = cs + delta
            what = f"{name} {sy.edge} -> {sy.time_s:.3f} s (option {sy.option})"
            head = f"SynchWithTimeline: {what}"
            if abs(delta) <= EPS:
                self.steps.append(f"{head}: already there")
            else:
                warp = sy.option == 3
                moved: list[TransitionElement] = []
                if not warp:
                    moved = self.moved_from(cs, whole=True)
                    clash = self.shift_clash(moved, delta)
                    if clash is not None:
                        moved = self.moved_from(cs, whole=False)
                        clash = self.shift_clash(moved, delta) if delta < 0 else None
                    if clash is not None:
                        if sy.option == 1:
                            track, held, mv = clash
                            raise PlanError(
                                f"time sync option 1 (do not scale): moving {name} {sy.edge} "
                                f"from {current:.3f} s to {sy.time_s:.3f} s would make "
                                f"{mv.label} of {self.aname(mv.action_id)} "
                                f"[{mv.start_s + delta:.3f}, {mv.end_s + delta:.3f}] s overlap "
                                f"{held.label} of {self.aname(held.action_id)} "
                                f"[{held.start_s:.3f}, {held.end_s:.3f}] s on {track}; use "
                                "option 2 or 3 to scale instead"
                            )
                        warp = True
                if warp and (cs - anchor <= EPS or ds < anchor - EPS):
                    if delta < 0:
                        raise PlanError(
                            f"time sync option {sy.option}: {name} would have to start at "
                            f"{ds:.3f} s to {sy.edge} at {sy.time_s:.3f} s, but the timeline "
                            f"before it from {anchor:.3f} s (the previous synchronisation point)"
                            f" to {cs:.3f} s cannot be scaled to fit"
                        )
                    warp = False
                    moved = self.moved_from(cs, whole=False)
                    self.steps.append(f"{head}: nothing between {anchor:.3f} s and "
                                      f"{cs:.3f} s to scale, a gap is left")
                if warp:
                    self.warp(anchor, cs, delta, what)
                else:
                    self.shift(moved, cs, delta, what)
            for prev in done:
                t = self.edge_time(prev)
                if abs(t - prev.time_s) > SYNC_TOL:
                    raise PlanError(
                        f"time syncs conflict: placing {name} {sy.edge} at {sy.time_s:.3f} s "
                        f"moves {self.aname(prev.action_id)} {prev.edge} from its "
                        f"synchronisation point {prev.time_s:.3f} s to {t:.3f} s (it starts at "
                        f"or after {name}); synchronise them in time order or link them"
                    )
            done.append(sy)
            anchor = sy.time_s

    def beat_poses(self, sy: TimeSync) -> list[tuple[float, list[TransitionElement]]]:
        """The pose occurrences of an action on a beat grid in base order, each with the
        beats it lasts; empty for another sync, or if the poses are not the rhythm's."""
        if not isinstance(sy, BeatSync) or not sy.pose_spans_s:
            return []
        span = {(c, p): s for c, p, s in sy.pose_spans_s}
        occ: dict[tuple[int, int, int], list[TransitionElement]] = {}
        for e in self.elements(sy.action_id):
            occ.setdefault((e.label.cycle, e.label.rep, e.label.pose), []).append(e)
        if any((c, p) not in span for c, _, p in occ):
            return []
        rows = sorted(occ.items(), key=lambda kv: (min(map(base_start_of, kv[1])), kv[0]))
        return [(span[(c, p)], els) for (c, _, p), els in rows]

    def note_beats(self, syncs: Sequence[TimeSync]) -> None:
        """Remember, after ScaleLocal, where each element of an action on a beat grid sits
        in its pose (its offset from the pose's first start: a succession) and its length."""
        self.beat_shape: dict[int, tuple[float, float, float]] = {}
        for sy in syncs:
            for _, els in self.beat_poses(sy):
                t0 = min(e.start_s for e in els)
                for e in els:
                    self.beat_shape[id(e)] = (e.start_s - t0, e.duration_s, e.hold_s)

    def pack_beats(self, syncs: Sequence[TimeSync]) -> None:
        """Each pose of an action on a beat grid on its beats (SetRhythm: each pose lasts its
        pattern's beats, 8.3): from the action's first start, each pose occurrence its beats
        after the one before, its elements as ScaleLocal left them (:meth:`note_beats`).
        The elastic timeline can push poses apart (a hold a sketch lengthened past a kept
        gap pushes everything after the gap) and a scaling sync can squeeze them. An
        overlap this makes on a track is refused (PlanError)."""
        shape = getattr(self, "beat_shape", {})
        for sy in syncs:
            if not isinstance(sy, BeatSync):
                continue
            poses = self.beat_poses(sy)
            if not poses:
                continue
            name = self.aname(sy.action_id)
            t = min(e.start_s for e in poses[0][1])  # the action's start, on its beat
            moved: list[TransitionElement] = []
            for span_s, els in poses:
                why = f"{name}'s pose on its beat at {t:.3f} s"
                for e in els:
                    off, d, h = shape.get(id(e), (e.start_s - t, e.duration_s, e.hold_s))
                    changed = False
                    for attr, new in (("start_s", t + off), ("duration_s", d), ("hold_s", h)):
                        old = getattr(e, attr)
                        if abs(new - old) > EPS:
                            self.note(e, attr, "SetRhythm", f"{old:.3f} -> {new:.3f} s: {why}")
                            setattr(e, attr, new)
                            changed = True
                    if changed:
                        moved.append(e)
                t += span_s
            if moved:
                self.steps.append(f"SetRhythm: {name}: {len(moved)} element(s) put back on "
                                  "their beats")
                sort_tracks(self.brep)
                self.refuse_beat_overlap(name, moved, sy)

    def refuse_beat_overlap(self, name: str, moved: list[TransitionElement], sy: BeatSync
                            ) -> None:
        """PlanError if an element ``moved`` onto its beat overlaps another on its track."""
        ids = {id(e) for e in moved}
        where = f"{sy.source}: " if sy.source else ""
        for track in sorted({e.track for e in moved} - {SPACER_TRACK}):
            run: TransitionElement | None = None  # the element running longest so far
            for b in self.brep.tracks[track]:
                a = run
                if a is not None and b.start_s < a.end_s - EPS and (id(a) in ids or id(b) in ids):
                    mine, other = (a, b) if id(a) in ids else (b, a)
                    raise PlanError(
                        f"{where}rhythm: on its beat, {mine.label} of {name} [{mine.start_s:.3f}"
                        f", {mine.end_s:.3f}] s overlaps {other.label} of "
                        f"{self.aname(other.action_id)} [{other.start_s:.3f}, "
                        f"{other.end_s:.3f}] s on {track}; actions on a beat must move "
                        "different joints at one time (another beat: SetRhythm's start_beat)")
                if run is None or b.end_s > run.end_s:
                    run = b

    def shift(self, moved: list[TransitionElement], cs: float, delta: float, what: str
              ) -> None:
        for e in moved:
            e.start_s += delta
            self.note(e, "start_s", "SynchWithTimeline", f"{delta:+.3f} s: {what}")
        gap = " (leaves a gap)" if delta > 0 else ""
        self.steps.append(f"SynchWithTimeline: {what}: shifted {len(moved)} element(s) from "
                          f"{cs:.3f} s by {delta:+.3f} s{gap}")

    def warp(self, anchor: float, cs: float, delta: float, what: str) -> None:
        f = (cs + delta - anchor) / (cs - anchor)

        def t_map(t: float) -> float:
            if t <= anchor:
                return t
            if t < cs:
                return anchor + (t - anchor) * f
            return t + delta

        why = f"{what}: segment [{anchor:.3f}, {cs:.3f}) s scaled x{f:.3f}"
        n = 0
        for e in self.brep.all_elements(include_spacers=True):
            s0, d0, h0 = e.start_s, e.duration_s, e.hold_s
            if e.end_s <= anchor:
                continue
            if s0 >= cs - TINY:
                e.start_s = s0 + delta
            elif s0 >= anchor and e.end_s <= cs:
                e.start_s, e.duration_s, e.hold_s = t_map(s0), d0 * f, h0 * f
            else:  # straddles a segment edge: map its start, transition end and end
                ns, nm, ne = t_map(s0), t_map(s0 + d0), t_map(e.end_s)
                e.start_s, e.duration_s, e.hold_s = ns, max(0.0, nm - ns), max(0.0, ne - nm)
            n += 1
            if abs(e.start_s - s0) > TINY:
                self.note(e, "start_s", "SynchWithTimeline", f"{e.start_s - s0:+.3f} s: {why}")
            if abs(e.duration_s - d0) > TINY:
                self.note(e, "duration_s", "SynchWithTimeline",
                          f"x{e.duration_s / d0 if d0 else 0.0:.3f}: {why}")
            if abs(e.hold_s - h0) > TINY:
                self.note(e, "hold_s", "SynchWithTimeline",
                          f"x{e.hold_s / h0 if h0 else 0.0:.3f}: {why}")
        self.steps.append(f"SynchWithTimeline: {what}: scaled [{anchor:.3f}, {cs:.3f}) s "
                          f"x{f:.3f} and shifted what follows {delta:+.3f} s ({n} element(s))")
