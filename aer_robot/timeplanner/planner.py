"""The time planner of thesis Table 8.1 (8.2.2): ScaleLocal, StretchTimeline,
ContractTimeline and SynchWithTimeline run in order on a BRep, atomically (docs/timing.md)."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from aer_robot.brep import BRep
from aer_robot.errors import PlanError
from aer_robot.timeplanner.contract import ContractTimeline
from aer_robot.timeplanner.model import (
    ActionInstance,
    Snapshot,
    SyncLink,
    TimeReport,
    TimeSync,
    settle,
)
from aer_robot.timeplanner.scale_local import ScaleLocal
from aer_robot.timeplanner.stretch import StretchTimeline
from aer_robot.timeplanner.synch import SynchWithTimeline


class TimePlanner(ScaleLocal, StretchTimeline, ContractTimeline, SynchWithTimeline):
    """One run of the planner: the four operators over one :class:`TimelineState`."""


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
    StretchTimeline, ContractTimeline (each can be switched off) and SynchWithTimeline, the
    poses of actions on a SetRhythm grid put back on their beats before and after it.
    ``spacers_push``: a spacer conflicts with elements of every track, so a lengthened
    spacer pushes what follows and a lengthened action pushes past a kept gap (see
    docs/timing.md); False restricts overlaps to elements of the same track.

    Raises PlanError (leaving the BRep untouched) for unknown actions, link cycles, an
    action targeted by two links, conflicting syncs, or an option-1 sync that overlaps.
    """
    snap = Snapshot.take(brep)
    try:
        planner = TimePlanner(brep, list(instances), spacers_push)
        planner.check_syncs(syncs)
        planner.scale_local_all(links)
        planner.note_beats(syncs)
        if stretch:
            planner.keep_script_order(list(instances))
            planner.stretch()
        if contract:
            planner.contract()
        if syncs:
            planner.pack_beats(syncs)
            planner.synch_all(syncs)
            planner.pack_beats(syncs)
    except PlanError:
        snap.restore(brep)
        raise
    settle(brep)
    return TimeReport(steps=tuple(planner.steps), stretch_s=planner.stretch_s,
                      contraction_s=planner.contraction_s)
