"""Events of a live session: what inputs ask for (thesis 10.2.6).

Every input (keyboard, MIDI, OSC) turns its messages into these; the session hands them
to the planner at the first control step not yet streamed. ``received_wall_s`` is the
wall-clock time the input saw the message (for the input-to-command latency benchmark).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal


def _now() -> float:
    return time.perf_counter()


@dataclass(frozen=True)
class Trigger:
    """Play an action: ``cut`` interrupts what runs (blended), ``queue`` plans it to follow."""

    action: str
    mode: Literal["cut", "queue"] = "cut"
    source: str = field(default="", compare=False)
    received_wall_s: float = field(default_factory=_now, compare=False)


@dataclass(frozen=True)
class Command:
    """hold, rest, stop, idle_on, idle_off or idle_toggle."""

    name: str
    source: str = field(default="", compare=False)
    received_wall_s: float = field(default_factory=_now, compare=False)


@dataclass(frozen=True)
class SetControl:
    """A continuous control at an absolute value (range-checked by the input), or, with
    ``relative``, a step added to the present value (clamped to the range)."""

    name: str
    value: float
    relative: bool = False
    source: str = field(default="", compare=False)
    received_wall_s: float = field(default_factory=_now, compare=False)


@dataclass(frozen=True)
class Gaze:
    """Look toward a yaw and pitch (rad, robot frame: yaw left positive, pitch down)."""

    yaw_rad: float
    pitch_rad: float
    source: str = field(default="", compare=False)
    received_wall_s: float = field(default_factory=_now, compare=False)


Event = Trigger | Command | SetControl | Gaze
COMMANDS = ("hold", "rest", "stop", "idle_on", "idle_off", "idle_toggle")

__all__ = ["COMMANDS", "Command", "Event", "Gaze", "SetControl", "Trigger"]
