"""The time planner (thesis 8.1.3, 8.1.4, 8.2.1 and 8.2.2; Tables 8.1 and 8.2).

After the Movement Property Integrator has applied every time property (durations and holds,
8.1.1) and the successions (8.1.2, 8.2.1), :func:`plan_time` enforces what the properties
only requested, working directly on the BRep as a post-process (8.2.2, Table 8.1):

1. **ScaleLocal** (Table 8.2) for each action in script order: shift element starts so the
   action is locally (linearly) scaled about its origin, the start of its first element
   (8.2.1), then satisfy action-to-action synchronisation links (:class:`SyncLink`, 8.1.3)
   and recurse on the link targets.
2. **StretchTimeline** (8.1.4): remove every overlap by holding the earlier element and
   moving the later element's pose and everything after it forward by the overlap.
3. **ContractTimeline** (8.1.4): close every stretch of time that no element and no spacer
   covers.
4. **SynchWithTimeline** (8.1.3): place actions at time points (:class:`TimeSync`) with the
   three scaling options of 8.1.3.

:func:`spacers_for_gaps` makes the spacers that keep the initial script's gaps (8.1.4).
docs/timing.md states the semantics exactly, including where this goes beyond the thesis
(the exact piecewise local scale, spacers that push, sync segment warps, atomic failure).
Every start, duration or hold the planner changes gets a ``Provenance`` record with
property ``TimePlanner``, channel ``planner`` and the step's name as level. On
:class:`~aer_robot.errors.PlanError` the BRep is left exactly as it was passed in.
"""

from __future__ import annotations

import bisect
import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Final, Literal

import numpy as np
from numpy.typing import NDArray

from aer_robot.brep import SPACER_TRACK, BRep, Provenance, TransitionElement
from aer_robot.errors import PlanError
from aer_robot.labels import Label

EPS: Final = 1e-9  # overlaps and gaps shorter than this are ignored (float noise)
_TINY: Final = 1e-12  # a start that moves by less than this is not recorded as moved
_SYNC_TOL: Final = 1e-6  # how closely an earlier TimeSync must still hold
_POSE_RULE_PASSES: Final = 12  # StretchTimeline scans with the pose rule before a plain scan
_MAX_REASONS: Final = 3  # reasons kept in one provenance record
PROPERTY: Final = "TimePlanner"
CHANNEL: Final = "planner"

SyncKind = Literal["start", "end", "relative"]
SyncOption = Literal[1, 2, 3]
SyncEdge = Literal["start", "end"]
_PoseKey = tuple[int, int, int, int]


@dataclass(frozen=True)
class ActionInstance:
    """One action of the script: its BRep ``action_id``, name, script track and start."""

    action_id: int
    name: str
    script_track: str
    script_start_s: float


@dataclass(frozen=True)
class SyncLink:
    """Action-to-action synchronisation (8.1.3, 8.2.1).

    ``start``: the target's first element starts ``offset_s`` after the base's first start.
    ``end``: the target's last element ends ``offset_s`` after the base's last end.
    ``relative``: the target keeps its original offset from the base's start, scaled by the
    base's average scale, plus ``offset_s``.
    """

    kind: SyncKind
    base: int
    target: int
    offset_s: float = 0.0


@dataclass(frozen=True)
class TimeSync:
    """Fix an action's ``edge`` to ``time_s`` with scaling option 1, 2 or 3 of 8.1.3:
    1 do not scale (leave gaps, PlanError on overlap), 2 scale only to avoid overlap,
    3 scale to avoid overlap or fill gaps."""

    action_id: int
    time_s: float
    option: SyncOption
    edge: SyncEdge = "start"


@dataclass(frozen=True)
class TimeReport:
    """What the planner did: human-readable steps in order, the total time the stretch
    inserted and the total time the contraction removed (seconds)."""

    steps: tuple[str, ...] = ()
    stretch_s: float = 0.0
    contraction_s: float = 0.0

    def lines(self) -> list[str]:
        head = (f"time planner: {len(self.steps)} step(s), stretched +{self.stretch_s:.3f} s, "
                f"contracted -{self.contraction_s:.3f} s")
        return [head, *(f"  {s}" for s in self.steps)]

    def __str__(self) -> str:
        return "\n".join(self.lines())


# ----- helpers --------------------------------------------------------------------------
def _order_key(e: TransitionElement) -> tuple[float, float]:
    return (e.start_s, e.end_s)  # the BRep's own track order


def _base_start(e: TransitionElement) -> float:
    v = e.tags.get("base_start_s")
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
        return float(v)
    return e.start_s


def _base_span(e: TransitionElement) -> float:
    d = e.duration_s if e.base_duration_s is None else e.base_duration_s
    h = e.hold_s if e.base_hold_s is None else e.base_hold_s
    return d + h


def _ratio(e: TransitionElement) -> float:
    """How much timing edits scaled the element: span / base span (1 for a zero base)."""
    b = _base_span(e)
    return e.span_s / b if b > _TINY else 1.0


def _timing(e: TransitionElement) -> tuple[float, float, float, float]:
    """(base start, base end, span scale, transition scale) of an element in one go (the
    ScaleLocal hot path); the transition scale is -1 when the base duration is 0."""
    v = e.tags.get("base_start_s")
    bs = float(v) if (v.__class__ is float or v.__class__ is int) and math.isfinite(v) \
        else e.start_s
    d, h = e.duration_s, e.hold_s
    bd = d if e.base_duration_s is None else e.base_duration_s
    bh = h if e.base_hold_s is None else e.base_hold_s
    b = bd + bh
    return (bs, bs + b, (d + h) / b if b > _TINY else 1.0, d / bd if bd > _TINY else -1.0)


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


def _pose_key(e: TransitionElement) -> _PoseKey:
    return (e.action_id, e.label.cycle, e.label.rep, e.label.pose)


def _interp(xs: Sequence[float], ys: Sequence[float], x: float) -> float:
    """The piecewise-linear function through (xs, ys) at x (xs strictly increasing)."""
    i = bisect.bisect_right(xs, x)
    if i == 0:
        return ys[0] + (x - xs[0])
    if i >= len(xs):
        return ys[-1] + (x - xs[-1])
    x0, x1, y0, y1 = xs[i - 1], xs[i], ys[i - 1], ys[i]
    return y0 + (x - x0) * (y1 - y0) / (x1 - x0)


def _mean(v: Sequence[float]) -> float:
    return sum(v) / len(v) if v else 1.0


def spacers_for_gaps(intervals: Sequence[tuple[float, float]]) -> list[TransitionElement]:
    """Spacers (8.1.4) covering every gap in the union of ``intervals``, from t = 0.

    The MPI passes the initial script's action spans, so the gaps the script wrote are kept
    by the elastic timeline. Spacers live on :data:`~aer_robot.brep.SPACER_TRACK` with
    ``action_id`` -1 and label ``{spacer}``; their base duration and ``base_start_s`` tag are
    set so time edits can scale them like any element.
    """
    spans = sorted((float(a), float(b)) for a, b in intervals)
    for a, b in spans:
        if not (math.isfinite(a) and math.isfinite(b)) or b < a:
            raise PlanError(f"spacers: interval [{a}, {b}] is not a finite, ordered span")
    out: list[TransitionElement] = []
    covered = 0.0
    for a, b in spans:
        if a > covered + EPS:
            gap = a - covered
            out.append(TransitionElement(
                track=SPACER_TRACK, label=Label("spacer"), action_id=-1, start_s=covered,
                duration_s=gap, hold_s=0.0, base_duration_s=gap, base_hold_s=0.0,
                tags={"base_start_s": covered},
            ))
        covered = max(covered, b)
    return out


@dataclass
class _Pose:
    b0: float
    b1: float
    elements: list[TransitionElement] = field(default_factory=list)
    ratios: list[float] = field(default_factory=list)  # span scales
    transition: list[float] = field(default_factory=list)  # duration scales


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


_NO_PROV: Final[dict[str, int]] = {}


@dataclass
class _Snapshot:
    """Enough of every element to undo a failed plan (nothing is half-applied)."""

    rows: list[tuple[TransitionElement, float, float, float, dict[str, int]]]
    orders: list[tuple[list[TransitionElement], list[TransitionElement]]]
    n_warnings: int

    @staticmethod
    def take(brep: BRep) -> _Snapshot:
        rows = [(e, e.start_s, e.duration_s, e.hold_s,
                 {k: len(v) for k, v in e.provenance.items()} if e.provenance else _NO_PROV)
                for e in brep.all_elements(include_spacers=True)]
        orders = [(tr, list(tr)) for tr in [*brep.tracks.values(), brep.spacers]]
        return _Snapshot(rows, orders, len(brep.warnings))

    def restore(self, brep: BRep) -> None:
        for e, s, d, h, prov in self.rows:
            e.start_s, e.duration_s, e.hold_s = s, d, h
            for k in list(e.provenance):
                if k in prov:
                    del e.provenance[k][prov[k]:]
                else:
                    del e.provenance[k]
        del brep.warnings[self.n_warnings:]
        for tr, saved in self.orders:
            tr[:] = saved
        brep.touched()


def _sort_tracks(brep: BRep) -> None:
    for tr in brep.tracks.values():
        tr.sort(key=_order_key)
    brep.spacers.sort(key=_order_key)
    brep.touched()


def _settle(brep: BRep) -> None:
    """Remove float noise the planner's arithmetic leaves at coincident starts.

    Starts on one track that agree within EPS are made equal (the latest of them), so the
    track order (start, end) puts an instantaneous element before one that starts with it;
    otherwise 1e-17 of rounding could sort a zero-length element into the middle of its
    neighbour. Moves are below EPS and are not recorded as provenance.
    """
    for tr in [*brep.tracks.values(), brep.spacers]:
        tr.sort(key=_order_key)
        starts = [e.start_s for e in tr]
        if not any(0.0 < b - a <= EPS for a, b in itertools.pairwise(starts)):
            continue  # no near-coincident starts: nothing to settle
        i, n = 0, len(tr)
        changed = False
        while i < n:
            j = i + 1
            first = tr[i].start_s
            while j < n and tr[j].start_s - first <= EPS:
                j += 1
            if j - i > 1:
                latest = tr[j - 1].start_s
                for e in tr[i:j - 1]:
                    if e.start_s != latest:
                        e.start_s = latest
                        changed = True
            i = j
        if changed:
            tr.sort(key=_order_key)
    brep.touched()


# ----- the planner ----------------------------------------------------------------------
class _Planner:
    def __init__(self, brep: BRep, instances: Sequence[ActionInstance],
                 spacers_push: bool) -> None:
        self.brep = brep
        self.spacers_push = spacers_push
        self.steps: list[str] = []
        self.stretch_s = 0.0
        self.contraction_s = 0.0
        # An action's elements: its DOF/signal elements and the spacer-track placeholders
        # of its empty poses (pauses inside the action); gap spacers (id -1) are no action.
        self.by_action: dict[int, list[TransitionElement]] = {}
        for e in brep.all_elements(include_spacers=True):
            if e.track != SPACER_TRACK or e.action_id >= 0:
                self.by_action.setdefault(e.action_id, []).append(e)
        self.names: dict[int, str] = {}
        seen: set[int] = set()
        for inst in instances:
            if inst.action_id in seen:
                raise PlanError(f"time planner: action id {inst.action_id} ({inst.name}) is "
                                "listed twice in the script's action instances")
            seen.add(inst.action_id)
            self.names[inst.action_id] = inst.name
        scripted = sorted(instances, key=lambda a: (a.script_start_s, a.action_id))
        order = [a.action_id for a in scripted]
        extras = sorted((aid for aid in self.by_action if aid not in seen and aid >= 0),
                        key=lambda aid: (min(_base_start(e) for e in self.by_action[aid]), aid))
        for aid in extras:
            self.names[aid] = self.by_action[aid][0].label.action
        self.order = order + extras
        self.rank = {aid: i for i, aid in enumerate(self.order)}
        self.base_of: dict[int, SyncLink] = {}
        self.first_start0 = {aid: min(e.start_s for e in els)
                             for aid, els in self.by_action.items()}

    # ----- script tracks -------------------------------------------------------------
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

    # ----- naming ------------------------------------------------------------------
    def aname(self, aid: int) -> str:
        if aid < 0:
            return "spacer"
        return f"{self.names.get(aid, '?')} (action {aid})"

    def note(self, e: TransitionElement, attr: str, level: str, params: str) -> None:
        e.note(attr, Provenance(property=PROPERTY, channel=CHANNEL, level=level, params=params))

    def elements(self, aid: int) -> list[TransitionElement]:
        return self.by_action.get(aid, [])

    def first_start(self, aid: int) -> float:
        return min(e.start_s for e in self.elements(aid))

    def last_end(self, aid: int) -> float:
        return max(e.end_s for e in self.elements(aid))

    def warn(self, text: str) -> None:
        self.steps.append(text)
        self.brep.warnings.append(text)

    # ----- validation --------------------------------------------------------------
    def check_known(self, aid: int, what: str) -> None:
        if aid not in self.names:
            known = ", ".join(self.aname(a) for a in self.order) or "none"
            raise PlanError(f"time planner: {what} names unknown action {aid} (known: {known})")

    def link_graph(self, links: Sequence[SyncLink]) -> dict[int, list[SyncLink]]:
        targets_of: dict[int, list[SyncLink]] = {}
        self.base_of = {}
        for ln in links:
            if ln.kind not in ("start", "end", "relative"):
                raise PlanError(f"sync link {ln}: kind must be start, end or relative")
            self.check_known(ln.base, f"sync link {ln.kind}")
            self.check_known(ln.target, f"sync link {ln.kind}")
            if not math.isfinite(ln.offset_s):
                raise PlanError(f"sync link {ln}: offset must be finite")
            if ln.target in self.base_of:
                other = self.base_of[ln.target]
                raise PlanError(
                    f"sync links: {self.aname(ln.target)} is the target of two links "
                    f"({other.kind} from {self.aname(other.base)} and {ln.kind} from "
                    f"{self.aname(ln.base)}); an action can follow only one base"
                )
            self.base_of[ln.target] = ln
            targets_of.setdefault(ln.base, []).append(ln)
        # Each target has one base, so a cycle is a base chain that comes back to itself.
        cleared: set[int] = set()
        for start in self.base_of:
            chain: list[int] = []
            on_chain: set[int] = set()
            aid = start
            while aid in self.base_of and aid not in cleared:
                if aid in on_chain:
                    cyc = [*chain[chain.index(aid):], aid]
                    names = " -> ".join(self.aname(a) for a in reversed(cyc))
                    raise PlanError(f"sync links form a cycle: {names}; "
                                    "a chain of links must start at an unlinked action")
                chain.append(aid)
                on_chain.add(aid)
                aid = self.base_of[aid].base
            cleared.update(chain)
        return targets_of

    def check_syncs(self, syncs: Sequence[TimeSync]) -> None:
        seen: dict[int, TimeSync] = {}
        for sy in syncs:
            self.check_known(sy.action_id, "time sync")
            if sy.option not in (1, 2, 3):
                raise PlanError(f"time sync of {self.aname(sy.action_id)}: option must be 1, 2 "
                                f"or 3 (8.1.3), got {sy.option!r}")
            if sy.edge not in ("start", "end"):
                raise PlanError(f"time sync of {self.aname(sy.action_id)}: edge must be start "
                                f"or end, got {sy.edge!r}")
            if not (math.isfinite(sy.time_s) and sy.time_s >= 0):
                raise PlanError(f"time sync of {self.aname(sy.action_id)}: time must be a "
                                f"finite time >= 0 s, got {sy.time_s}")
            if not self.elements(sy.action_id):
                raise PlanError(f"time sync: {self.aname(sy.action_id)} has no elements on "
                                f"robot {self.brep.skeleton.robot}")
            if sy.action_id in seen:
                raise PlanError(f"time sync: {self.aname(sy.action_id)} is synchronised twice "
                                f"({seen[sy.action_id].time_s:.3f} s and {sy.time_s:.3f} s)")
            seen[sy.action_id] = sy

    # ----- ScaleLocal (Table 8.2) --------------------------------------------------
    def scale_local_all(self, links: Sequence[SyncLink]) -> None:
        targets_of = self.link_graph(links)
        for root in self.order:
            if root in self.base_of:
                continue  # reached through its link
            stack: list[tuple[int, SyncLink | None]] = [(root, None)]
            while stack:
                aid, via = stack.pop()
                self.scale_action(aid)
                if via is not None:
                    self.apply_link(via)
                stack.extend((ln.target, ln) for ln in reversed(targets_of.get(aid, [])))

    def scale_action(self, aid: int) -> None:
        els = self.elements(aid)
        if not els:
            return
        rows = [_timing(e) for e in els]
        if all(abs(r - 1.0) <= _TINY and (a < 0 or abs(a - 1.0) <= _TINY)
               for _, _, r, a in rows):
            return  # unscaled: the local scale is the identity
        poses: dict[tuple[int, int, int], _Pose] = {}
        for e, (bs, be, r, a) in zip(els, rows, strict=True):
            lb = e.label
            key = (lb.cycle, lb.rep, lb.pose)
            p = poses.get(key)
            if p is None:
                p = poses[key] = _Pose(bs, be)
            else:
                if bs < p.b0:
                    p.b0 = bs
                if be > p.b1:
                    p.b1 = be
            p.elements.append(e)
            p.ratios.append(r)
            if a >= 0:
                p.transition.append(a)
        origin_b = min(p.b0 for p in poses.values())
        origin = min(e.start_s for e in els)
        common = origin - origin_b  # a whole-action shift (zero under the MPI contract)
        xs, ys, slope = [origin_b], [origin_b], 1.0
        moved = 0
        scales: list[float] = []
        for (cycle, rep, pose), p in sorted(poses.items(), key=lambda kv: (kv[1].b0, kv[1].b1,
                                                                             kv[0])):
            s_k = _mean(p.ratios)
            a_k = _mean(p.transition) if p.transition else s_k
            scales.append(s_k)
            if p.b0 > xs[-1]:  # a gap between base poses: the previous pose's scale
                ys.append(ys[-1] + (p.b0 - xs[-1]) * slope)
                xs.append(p.b0)
            w0 = _interp(xs, ys, p.b0)
            slope = s_k
            if p.b1 > xs[-1]:
                ys.append(ys[-1] + (p.b1 - xs[-1]) * s_k)
                xs.append(p.b1)
            why = ""
            for e in p.elements:
                if e.tags.get("local_scale", True) is False:
                    continue
                new = common + w0 + (e.start_s - common - p.b0) * a_k
                if abs(new - e.start_s) > _TINY:
                    if not why:
                        lag = "" if a_k == s_k else f", lags x{a_k:.3f}"
                        why = (f" s: local scale x{s_k:.3f}{lag} of pose (cycle {cycle}, "
                               f"rep {rep}, pose {pose}) about the action origin {origin:.3f} s")
                    e.note("start_s", Provenance(PROPERTY, CHANNEL, "ScaleLocal",
                                                 f"{new - e.start_s:+.3f}{why}"))
                    e.start_s = new
                    moved += 1
        if moved:
            self.steps.append(
                f"ScaleLocal {self.aname(aid)}: {len(poses)} pose occurrence(s), scale "
                f"x{min(scales):.3f}..x{max(scales):.3f} about {origin:.3f} s, "
                f"moved {moved} start(s)"
            )

    def apply_link(self, ln: SyncLink) -> None:
        base, tgt = self.elements(ln.base), self.elements(ln.target)
        if not base or not tgt:
            empty = ln.base if not base else ln.target
            self.warn(f"ScaleLocal: {ln.kind} link {self.aname(ln.base)} -> "
                      f"{self.aname(ln.target)} skipped: {self.aname(empty)} has no elements "
                      f"on robot {self.brep.skeleton.robot}")
            return
        if ln.kind == "start":
            desired = self.first_start(ln.base) + ln.offset_s
            current = self.first_start(ln.target)
            what = "starts"
        elif ln.kind == "end":
            desired = self.last_end(ln.base) + ln.offset_s
            current = self.last_end(ln.target)
            what = "ends"
        else:
            scale = _mean([_ratio(e) for e in base])
            original = self.first_start0[ln.target] - self.first_start0[ln.base]
            desired = self.first_start(ln.base) + original * scale + ln.offset_s
            current = self.first_start(ln.target)
            what = f"keeps its offset {original:.3f} s x{scale:.3f} from the start of"
        delta = desired - current
        text = (f"{ln.kind} link: {self.aname(ln.target)} {what} {self.aname(ln.base)} "
                f"{ln.offset_s:+.3f} s")
        if abs(delta) > _TINY:
            for e in tgt:
                e.start_s += delta
                self.note(e, "start_s", "ScaleLocal", f"{delta:+.3f} s: {text}")
        self.steps.append(f"ScaleLocal {text}: moved {delta:+.3f} s")

    # ----- StretchTimeline (8.1.4, 8.2.2) ------------------------------------------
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
            if -_TINY <= total <= _TINY:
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

    # ----- ContractTimeline (8.1.4, 8.2.2) -----------------------------------------
    def contract(self) -> None:
        """Close every stretch of time from t = 0 that no element and no spacer covers."""
        els = list(self.brep.all_elements(include_spacers=True))
        if not els:
            return
        start = np.array([e.start_s for e in els])
        end = start + np.array([e.duration_s + e.hold_s for e in els])
        order = np.argsort(start, kind="stable")
        s, e_ = start[order], end[order]
        covered = np.maximum.accumulate(np.concatenate(([0.0], e_[:-1])))
        covered = np.maximum(covered, 0.0)
        gap = s - covered
        gap_at = np.nonzero(gap > EPS)[0]
        if gap_at.size == 0:
            return
        removed = np.zeros(len(els))
        removed[gap_at] = gap[gap_at]
        removed = np.cumsum(removed)
        source = Provenance(PROPERTY, CHANNEL, "ContractTimeline", "")
        gaps: set[int] = set(gap_at.tolist())
        n_gaps = 0
        first = int(gap_at[0])
        new_start: list[float] = (s - removed).tolist()
        idx: list[int] = order.tolist()
        for k in range(first, len(els)):
            el = els[idx[k]]
            if k in gaps:
                g0, g1 = float(covered[k]), float(s[k])
                n_gaps += 1
                last = f"[{g0:.3f}, {g1:.3f}]"
                self.steps.append(f"ContractTimeline: closed the uncovered gap {last} s "
                                  f"({g1 - g0:.3f} s) before {el.label} of "
                                  f"{self.aname(el.action_id)}")
                source = Provenance(PROPERTY, CHANNEL, "ContractTimeline",
                                    f"{-float(removed[k]):+.3f} s: closed {n_gaps} gap(s) "
                                    f"before, last {last}")
            el.start_s = new_start[k]
            el.note("start_s", source)
        self.contraction_s += float(removed[-1])

    # ----- SynchWithTimeline (8.1.3, 8.2.2) ----------------------------------------
    def edge_time(self, sy: TimeSync) -> float:
        return (self.first_start(sy.action_id) if sy.edge == "start"
                else self.last_end(sy.action_id))

    def moved_from(self, cs: float, *, whole: bool) -> list[TransitionElement]:
        """What a sync shift moves. ``whole``: every action that starts at or after ``cs``
        (a layered action that started earlier is not cut apart) and the gap spacers that
        start at or after ``cs``. Otherwise every element and spacer starting at or after
        ``cs`` (the literal rule, which inserts or removes time at ``cs``)."""
        lo = cs - _TINY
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
        _sort_tracks(self.brep)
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
                if abs(t - prev.time_s) > _SYNC_TOL:
                    raise PlanError(
                        f"time syncs conflict: placing {name} {sy.edge} at {sy.time_s:.3f} s "
                        f"moves {self.aname(prev.action_id)} {prev.edge} from its "
                        f"synchronisation point {prev.time_s:.3f} s to {t:.3f} s (it starts at "
                        f"or after {name}); synchronise them in time order or link them"
                    )
            done.append(sy)
            anchor = sy.time_s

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
            if s0 >= cs - _TINY:
                e.start_s = s0 + delta
            elif s0 >= anchor and e.end_s <= cs:
                e.start_s, e.duration_s, e.hold_s = t_map(s0), d0 * f, h0 * f
            else:  # straddles a segment edge: map its start, transition end and end
                ns, nm, ne = t_map(s0), t_map(s0 + d0), t_map(e.end_s)
                e.start_s, e.duration_s, e.hold_s = ns, max(0.0, nm - ns), max(0.0, ne - nm)
            n += 1
            if abs(e.start_s - s0) > _TINY:
                self.note(e, "start_s", "SynchWithTimeline", f"{e.start_s - s0:+.3f} s: {why}")
            if abs(e.duration_s - d0) > _TINY:
                self.note(e, "duration_s", "SynchWithTimeline",
                          f"x{e.duration_s / d0 if d0 else 0.0:.3f}: {why}")
            if abs(e.hold_s - h0) > _TINY:
                self.note(e, "hold_s", "SynchWithTimeline",
                          f"x{e.hold_s / h0 if h0 else 0.0:.3f}: {why}")
        self.steps.append(f"SynchWithTimeline: {what}: scaled [{anchor:.3f}, {cs:.3f}) s "
                          f"x{f:.3f} and shifted what follows {delta:+.3f} s ({n} element(s))")


def plan_time(
    brep: BRep,
    instances: Iterable[ActionInstance],
    links: Sequence[SyncLink] = (),
    syncs: Sequence[TimeSync] = (),
    *,
    stretch: bool = True,
    contract: bool = True,
    spacers_push: bool = True,
) -> TimeReport:
    """Run the time planner of Table 8.1 on ``brep`` in place.

    ScaleLocal for each action in script order (recursing on link targets), then
    StretchTimeline, ContractTimeline (each can be switched off) and SynchWithTimeline.
    ``spacers_push``: a spacer conflicts with elements of every track, so a lengthened
    spacer pushes what follows and a lengthened action pushes past a kept gap (see
    docs/timing.md); False restricts overlaps to elements of the same track.

    Raises PlanError (leaving the BRep untouched) for unknown actions, link cycles, an
    action targeted by two links, conflicting syncs, or an option-1 sync that overlaps.
    """
    snap = _Snapshot.take(brep)
    try:
        planner = _Planner(brep, list(instances), spacers_push)
        planner.check_syncs(syncs)
        planner.scale_local_all(links)
        if stretch:
            planner.keep_script_order(list(instances))
            planner.stretch()
        if contract:
            planner.contract()
        if syncs:
            planner.synch_all(syncs)
    except PlanError:
        snap.restore(brep)
        raise
    _settle(brep)
    return TimeReport(steps=tuple(planner.steps), stretch_s=planner.stretch_s,
                      contraction_s=planner.contraction_s)
