"""The time planner's data (thesis 8.1.3, 8.2.2): action instances, synchronisation links
and time points, the report, and the undo and float-noise helpers every operator shares.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Final, Literal

from aer_robot.brep import BRep, TransitionElement

EPS: Final = 1e-9  # overlaps and gaps shorter than this are ignored (float noise)
TINY: Final = 1e-12  # a start that moves by less than this is not recorded as moved
SYNC_TOL: Final = 1e-6  # how closely an earlier TimeSync must still hold
PROPERTY: Final = "TimePlanner"
CHANNEL: Final = "planner"

SyncKind = Literal["start", "end", "relative"]
SyncOption = Literal[1, 2, 3]
SyncEdge = Literal["start", "end"]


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
class BeatSync(TimeSync):
    """The TimeSync of an action laid on a beat grid (SetRhythm, SyncToBeats). ``pose_spans_s``:
    (cycle, pose, seconds) for each of its poses, the beats it lasts, which the planner keeps
    packed on the grid (:meth:`SynchWithTimeline.pack_beats`); empty: only the start is kept.
    ``source``: the line that laid it (file:line), for the planner's errors."""

    pose_spans_s: tuple[tuple[int, int, float], ...] = ()
    source: str = ""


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


def order_key(e: TransitionElement) -> tuple[float, float]:
    return (e.start_s, e.end_s)  # the BRep's own track order


def base_start_of(e: TransitionElement) -> float:
    v = e.tags.get("base_start_s")
    if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v):
        return float(v)
    return e.start_s



_NO_PROV: Final[dict[str, int]] = {}


@dataclass
class Snapshot:
    """Enough of every element to undo a failed plan (nothing is half-applied)."""

    rows: list[tuple[TransitionElement, float, float, float, dict[str, int]]]
    orders: list[tuple[list[TransitionElement], list[TransitionElement]]]
    n_warnings: int

    @staticmethod
    def take(brep: BRep) -> Snapshot:
        rows = [(e, e.start_s, e.duration_s, e.hold_s,
                 {k: len(v) for k, v in e.provenance.items()} if e.provenance else _NO_PROV)
                for e in brep.all_elements(include_spacers=True)]
        orders = [(tr, list(tr)) for tr in [*brep.tracks.values(), brep.spacers]]
        return Snapshot(rows, orders, len(brep.warnings))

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


def sort_tracks(brep: BRep) -> None:
    for tr in brep.tracks.values():
        tr.sort(key=order_key)
    brep.spacers.sort(key=order_key)
    brep.touched()


def settle(brep: BRep) -> None:
    """Remove float noise the planner's arithmetic leaves at coincident starts.

    Starts on one track that agree within EPS are made equal (the latest of them), so the
    track order (start, end) puts an instantaneous element before one that starts with it;
    otherwise 1e-17 of rounding could sort a zero-length element into the middle of its
    neighbour. Moves are below EPS and are not recorded as provenance.
    """
    for tr in [*brep.tracks.values(), brep.spacers]:
        tr.sort(key=order_key)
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
            tr.sort(key=order_key)
    brep.touched()

