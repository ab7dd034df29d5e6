"""StretchTimeline (thesis 8.1.4, 8.2.2): remove every overlap by holding the earlier element
and moving the later element's pose and everything after it forward; first, script-track
order (7.3.1): an action lengthened into the next one on its track pushes that one back."""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.brep import SPACER_TRACK, Provenance, TransitionElement
from aer_robot.timeplanner.model import CHANNEL, EPS, PROPERTY, TINY, ActionInstance
from aer_robot.timeplanner.state import TimelineState

_POSE_RULE_PASSES: Final = 12  # StretchTimeline scans with the pose rule before a plain scan
_MAX_REASONS: Final = 3  # reasons kept in one provenance record
_PoseKey = tuple[int, int, int, int]


def _overlapping(start: Sequence[float], span: Sequence[float], track: Sequence[int],
                 gap_track: int, empty_track: int, push: bool) -> bool:
    """Whether two elements of one track overlap by more than EPS, or (``push``) a gap
    spacer and any other element do; empty-pose placeholders (``empty_track``) conflict
    with gap spacers only. Vectorised, so the common no-overlap case costs no scan."""
    s = np.asarray(start, dtype=np.float64)
    d = np.asarray(span, dtype=np.float64)
    e = s + d
    t = np.asarray(track, dtype=np.int64)
    lasting = d > EPS  # instants sort first among equal starts, as in the scan
    keep = t != empty_track
    s1, e1, t1 = s[keep], e[keep], t[keep]
    if s1.size > 1:
        order = np.lexsort((lasting[keep], s1, t1))
        s1, e1, t1 = s1[order], e1[order], t1[order]
        # running max of ends within each track: lift each track above the previous ones
        lift = (t1 - t1.min()).astype(np.float64) * (
            2.0 * (np.abs(e1).max() + np.abs(s1).max()) + 1.0)
        run = np.maximum.accumulate(e1 + lift) - lift
        if np.any((t1[1:] == t1[:-1]) & (run[:-1] - s1[1:] > EPS)):
            return True
    if not push or gap_track < 0:
        return False
    is_gap = t == gap_track
    if not is_gap.any() or is_gap.all():
        return False
    order = np.lexsort((~is_gap, lasting, s))  # the scan's order: start, instants, spacers
    s, e, is_gap = s[order], e[order], is_gap[order]
    neg = np.full(s.shape, -np.inf)
    other_before = np.maximum.accumulate(
        np.concatenate(([-np.inf], np.where(is_gap, neg, e)[:-1])))
    gap_before = np.maximum.accumulate(np.concatenate(([-np.inf], np.where(is_gap, e, neg)[:-1])))
    return bool(np.any(np.where(is_gap, other_before, gap_before) - s > EPS))



@dataclass
class _Scan:
    """Flat state of StretchTimeline: elements with their starts, spans, tracks, poses."""

    els: list[TransitionElement]
    start: list[float]
    span: list[float]
    track: list[int]  # 0: gap spacers, 1: empty-pose placeholders, then DOF/signal tracks
    pose: list[int]  # pose occurrence index, -1 for gap spacers
    tie: NDArray[np.int64]  # rank of each element in the tie order at equal starts
    n_tracks: int
    n_poses: int
    total: list[float] = field(default_factory=list)  # accumulated shift per element
    via: list[str] = field(default_factory=list)  # latest "moved with the timeline" reason
    own: dict[int, list[str]] = field(default_factory=dict)  # overlap / pose-mate reasons

    def __post_init__(self) -> None:
        self.total = [0.0] * len(self.els)
        self.via = [""] * len(self.els)



class StretchTimeline(TimelineState):
    """StretchTimeline of 8.1.4 (:meth:`stretch`) and the script-track order before it."""

    def keep_script_order(self, instances: Sequence[ActionInstance]) -> None:
        """A script track's actions follow one another (7.3.1: StopTime(a_i) <=
        StartTime(a_i+1)): when a timing edit lengthens an action into the next one on its
        script track, the next action and everything that starts with or after it (except
        the earlier action's own elements) move back by the overlap, so the two are never
        interleaved pose by pose."""
        tracks: dict[str, list[ActionInstance]] = {}
        for inst in instances:
            if self.elements(inst.action_id):
                tracks.setdefault(inst.script_track, []).append(inst)
        for name in sorted(tracks):
            seq = sorted(tracks[name], key=lambda a: (a.script_start_s, a.action_id))
            for a, b in itertools.pairwise(seq):
                overlap = self._track_overlap(a.action_id, b.action_id)
                if overlap <= 1e-9:
                    continue
                start_b = self.first_start(b.action_id)
                mine = {id(e) for e in self.elements(a.action_id)}
                moved = 0
                for e in self.brep.all_elements(include_spacers=True):
                    if id(e) in mine or (e.start_s < start_b - 1e-12
                                         and e.action_id != b.action_id):
                        continue
                    e.start_s += overlap
                    self.note(e, "start_s", "ScriptTrack",
                              f"{overlap:+.3f} s: {self.aname(b.action_id)} follows "
                              f"{self.aname(a.action_id)} on script track {name}")
                    moved += 1
                self.stretch_s += overlap
                self.steps.append(f"ScriptTrack {name}: {self.aname(b.action_id)} moved "
                                  f"{overlap:+.3f} s after {self.aname(a.action_id)} "
                                  f"({moved} element(s))")
        self.brep._resort()

    def _track_overlap(self, a: int, b: int) -> float:
        """How far action ``a`` runs into action ``b`` on the DOF tracks they share (a
        succession that lets ``b`` begin while ``a``'s outer joints finish is no overlap)."""
        end_a: dict[str, float] = {}
        for e in self.elements(a):
            if e.track != SPACER_TRACK:
                end_a[e.track] = max(end_a.get(e.track, -math.inf), e.end_s)
        worst = 0.0
        for e in self.elements(b):
            if e.track in end_a:
                worst = max(worst, end_a[e.track] - e.start_s)
        return worst

    def stretch(self) -> None:
        """Hold the earlier element of each overlap and move the later element's pose
        occurrence and everything scanned after it forward by the overlap (8.1.4).

        A vectorised check finds whether anything overlaps at all; if so, a forward scan
        over flat lists carries the accumulated shift lazily (O(n log n) per scan). Moving
        the already-scanned part of a pose can create overlaps behind the scan, so scans
        repeat while the check finds overlaps; after ``_POSE_RULE_PASSES`` scans a final scan
        without the pose rule (which always completes in one scan) guarantees termination.
        """
        all_els = list(self.brep.all_elements(include_spacers=True))
        if not all_els:
            return
        # Track ids: one per DOF/signal track, one for gap spacers, one for the
        # placeholders of empty poses (spacer-track elements of an action), which conflict
        # with nothing but gap spacers.
        track_ids: dict[str, int] = {SPACER_TRACK: 0, "": 1}
        gap_track, empty_track = 0, 1
        trk0 = [(empty_track if e.action_id >= 0 else gap_track) if e.track == SPACER_TRACK
                else track_ids.setdefault(e.track, len(track_ids)) for e in all_els]
        start0 = [e.start_s for e in all_els]
        span0 = [e.duration_s + e.hold_s for e in all_els]
        push = self.spacers_push
        if not _overlapping(start0, span0, trk0, gap_track, empty_track, push):
            return
        big = len(self.order) + 1
        rank = self.rank
        aids = [e.action_id for e in all_els]
        labels = [e.label for e in all_els]
        ranks = [-1 if a < 0 else rank.get(a, big) for a in aids]
        cycles = [lb.cycle for lb in labels]
        reps = [lb.rep for lb in labels]
        pose_nos = [lb.pose for lb in labels]
        pose_ids: dict[_PoseKey, int] = {}
        poses = [-1 if t == gap_track else pose_ids.setdefault(k, len(pose_ids))
                 for t, k in zip(trk0, zip(aids, cycles, reps, pose_nos, strict=True),
                                 strict=True)]
        # Tie order at equal starts: instants (zero span) first, as in the BRep's own
        # (start, end) order, then the action's script order (gap spacers first), cycle,
        # repetition, pose, track; as a rank so each scan is one lexsort.
        lasting = [1 if sp > EPS else 0 for sp in span0]
        tie = np.empty(len(all_els), dtype=np.int64)
        tie[np.lexsort((trk0, pose_nos, reps, cycles, ranks, lasting))] = np.arange(len(all_els))
        st = _Scan(els=all_els, start=start0, span=span0, track=trk0, pose=poses, tie=tie,
                   n_tracks=len(track_ids), n_poses=len(pose_ids))
        for k in range(_POSE_RULE_PASSES + 1):
            if k and not _overlapping(st.start, st.span, st.track, gap_track, empty_track,
                                      push):
                break
            self.stretch_pass(st, pose_rule=k < _POSE_RULE_PASSES)  # a plain scan completes
        own, via = st.own, st.via
        for i, total in enumerate(st.total):
            if -TINY <= total <= TINY:
                continue
            e = all_els[i]
            e.start_s = st.start[i]
            mine = own.get(i)
            if mine is None:
                text = f"{total:+.3f} s: {via[i]}"
            else:
                reasons = [*mine, via[i]] if via[i] else mine
                more = len(reasons) - _MAX_REASONS
                text = f"{total:+.3f} s: " + "; ".join(reasons[:_MAX_REASONS])
                if more > 0:
                    text += f" (+{more} more)"
            e.note("start_s", Provenance(PROPERTY, CHANNEL, "StretchTimeline", text))

    def stretch_pass(self, st: _Scan, *, pose_rule: bool) -> None:
        """One forward scan in (start, tie) order with a lazily carried shift."""
        start, span, trk, pose, els = st.start, st.span, st.track, st.pose, st.els
        total, via, own = st.total, st.via, st.own
        push = self.spacers_push
        inf = -math.inf
        widest_end = [inf] * st.n_tracks  # per track: the latest end scanned and whose
        widest_who = [-1] * st.n_tracks
        other_end, other_who = inf, -1  # the latest end of anything but a gap spacer
        scanned: list[list[int]] = [[] for _ in range(st.n_poses)]
        delta = 0.0
        ev_reason = ""
        n_events = 0
        order: list[int] = np.lexsort((st.tie, np.asarray(start))).tolist()
        for i in order:  # scan order: (start, tie)
            if delta:
                start[i] += delta
                total[i] += delta
                via[i] = ev_reason
            t = trk[i]
            s = start[i]
            if t == 1:  # an empty pose: only a gap spacer can hold it
                be, bw = (widest_end[0], widest_who[0]) if push else (inf, -1)
            else:
                be, bw = widest_end[t], widest_who[t]
                if push:
                    if t == 0:
                        if other_end > be:
                            be, bw = other_end, other_who
                    elif widest_end[0] > be:
                        be, bw = widest_end[0], widest_who[0]
            ov = be - s
            if ov > EPS:
                held, e = els[bw], els[i]
                where = held.track if trk[bw] == t else "the timeline"
                held_label, e_label = str(held.label), str(e.label)
                reason = f"overlap with {held_label} on {where}"
                self.steps.append(
                    f"StretchTimeline: {ov:.3f} s overlap on {where}: {held_label} of "
                    f"{self.aname(held.action_id)} ends {be:.3f} s, {e_label} of "
                    f"{self.aname(e.action_id)} starts {s:.3f} s; moved its pose and "
                    f"everything after +{ov:.3f} s"
                )
                start[i] = s = s + ov
                total[i] += ov
                own.setdefault(i, []).append(reason)
                delta += ov
                self.stretch_s += ov
                n_events += 1
                ev_reason = f"after {n_events} earlier overlap(s), last {reason}"
                pid = pose[i]
                if pose_rule and pid >= 0 and scanned[pid]:
                    mate_reason = f"pose moves with {e_label}: {reason}"
                    for p in scanned[pid]:
                        start[p] += ov
                        total[p] += ov
                        own.setdefault(p, []).append(mate_reason)
                        pe = start[p] + span[p]
                        tp = trk[p]
                        if pe > widest_end[tp]:
                            widest_end[tp], widest_who[tp] = pe, p
                        if pe > other_end:
                            other_end, other_who = pe, p
            end = s + span[i]
            if end > widest_end[t]:
                widest_end[t], widest_who[t] = end, i
            if t != 0:
                if end > other_end:
                    other_end, other_who = end, i
                scanned[pose[i]].append(i)
