"""The time planner (thesis 8.1.3, 8.1.4, 8.2.1, 8.2.2; Tables 8.1 and 8.2): one module per
operator of Table 8.1 (ScaleLocal, StretchTimeline, ContractTimeline, SynchWithTimeline),
:func:`plan_time` running them, :func:`spacers_for_gaps` for the elastic timeline's spacers.
Semantics, and where they go beyond the thesis: docs/timing.md."""

from __future__ import annotations

from aer_robot.timeplanner.contract import ContractTimeline
from aer_robot.timeplanner.model import (
    CHANNEL,
    EPS,
    PROPERTY,
    ActionInstance,
    BeatSync,
    SyncEdge,
    SyncKind,
    SyncLink,
    SyncOption,
    TimeReport,
    TimeSync,
)
from aer_robot.timeplanner.planner import TimePlanner, plan_time
from aer_robot.timeplanner.scale_local import ScaleLocal
from aer_robot.timeplanner.spacers import spacers_for_gaps
from aer_robot.timeplanner.state import TimelineState
from aer_robot.timeplanner.stretch import StretchTimeline
from aer_robot.timeplanner.synch import SynchWithTimeline

__all__ = [
    "CHANNEL", "EPS", "PROPERTY", "ActionInstance", "BeatSync", "ContractTimeline", "ScaleLocal",
    "StretchTimeline", "SyncEdge", "SyncKind", "SyncLink", "SyncOption", "SynchWithTimeline",
    "TimePlanner", "TimeReport", "TimeSync", "TimelineState", "plan_time", "spacers_for_gaps",
]
