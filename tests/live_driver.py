"""Driving a :class:`~aer_robot.live.planner.LivePlanner` as the live session does, for the
live tests: one step per tick, the events of each tick first, then ``advance`` and the
streamed sample (shared by tests/test_live_*.py)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aer_robot.live.planner import LivePlanner

DT = 0.01  # the control period of these tests (100 Hz)
CUP = (0.23, -0.13, 0.47)  # the reach target of configs/scenes/reach_keen.scene

# a two-pose shape-set action (Alberts posture, then with a sag of its own)
SLUMP = """
<Action> slump
<Pose>
SetDuration ABS 0.8
SetHoldTime ABS 0.2
<CalcPose>
SetPosture alberts 0.6
</CalcPose>
</Pose>
<Pose>
SetDuration ABS 0.8
SetHoldTime ABS 0.3
<CalcPose>
SetPosture alberts 1.0
SetPosture SagAmp 0.5
</CalcPose>
</Pose>
</Action>
"""

Event = tuple[Any, ...]


def apply_event(lp: LivePlanner, event: Event, t: float) -> None:
    """One event at time ``t``: ``("trigger", ACTION)``, ``("queue", ACTION)``, ``("hold",)``,
    ``("rest",)``, ``("stop",)``, ``("gaze", YAW, PITCH)`` or ``(CONTROL, VALUE)``."""
    kind, *args = event
    if kind == "trigger":
        lp.trigger(args[0], t)
    elif kind == "queue":
        lp.trigger(args[0], t, "queue")
    elif kind in ("hold", "rest", "stop"):
        lp.command(kind, t)
    elif kind == "gaze":
        lp.gaze(args[0], args[1], t)
    else:
        lp.set_control(kind, args[0], t)


def play(lp: LivePlanner, events: dict[int, Event], steps: int, *, tensions: bool = True,
         each_step: Callable[[LivePlanner, int], None] | None = None) -> NDArray[np.float64]:
    """Step ``lp`` ``steps`` times (events keyed by step); one row per step of what was
    streamed: the values, then (``tensions``) the tensions. ``each_step(lp, k)`` runs after
    each step's ``advance`` (a check)."""
    sent = []
    for k in range(steps):
        t = k * DT
        lp.committed_s = t
        ev = events.get(k)
        if ev is not None:
            apply_event(lp, ev, t)
        lp.advance(t, t)
        if each_step is not None:
            each_step(lp, k)
        s = lp.brep.sample([t])
        sent.append(np.concatenate([s.value[0], s.tension[0]]) if tensions else s.value[0])
    return np.array(sent)
