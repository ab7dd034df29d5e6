"""A live session's bookkeeping (thesis 10.2.6): the :class:`Input` protocol, the session's
counters, the event feed and the snapshot the live screen reads (:mod:`aer_robot.live.screen`),
and the coalescing of one control step's events.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol

from aer_robot.live.events import Command, Event, Gaze, SetControl, Trigger

# ---------------------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------------------


class Input(Protocol):
    """A source of events, polled once per control step with the session time."""

    name: str

    def poll(self, now_s: float) -> list[Event]: ...

    def close(self) -> None: ...


@dataclass
class SessionStats:
    steps: int = 0
    events: int = 0
    #: events the planner refused (an unknown action or control reaching it, a bad value)
    rejected: int = 0
    errors: list[str] = field(default_factory=list)
    #: blocks pushed (in lockstep: one per step) and the rows beyond one per block (the
    #: loop fell behind and caught up: those rows reached the output late)
    blocks: int = 0
    late_rows: int = 0
    #: per handled event: (event, wall time received, wall time its first changed command
    #: was pushed, or NaN while unchanged)
    latencies: list[tuple[str, float, float]] = field(default_factory=list)


@dataclass(frozen=True)
class FeedLine:
    """One line of the event feed: session time (s), where it came from, what it asked
    for and what became of it (``ok``, ``rejected: ...``, ``error: ...``, or why an input
    dropped it: ``unknown``, ``out of range``, ``rate-limited``)."""

    t_s: float
    source: str
    what: str
    outcome: str


def describe_event(ev: Event) -> str:
    """An event in a few words (``trigger wave``, ``tension = 0.5``, ``gaze 0.6 0``)."""
    if isinstance(ev, Trigger):
        return f"{ev.mode if ev.mode == 'queue' else 'trigger'} {ev.action}"
    if isinstance(ev, Command):
        return ev.name.replace("_", " ")
    if isinstance(ev, SetControl):
        if ev.relative:
            return f"{ev.name} {ev.value:+g}"
        return f"{ev.name} = {ev.value:g}"
    return f"gaze {ev.yaw_rad:g} {ev.pitch_rad:g}"


@dataclass(frozen=True)
class LiveSnapshot:
    """The session as it is now, for the live screen: session time (s), steps, the
    actions running and queued (instance aliases), every control's value (None: never
    set), gaze (yaw, pitch rad), idle on or off, the session's counters, every input's
    counters (``InputStats.as_dict``) and the latest feed lines (oldest first)."""

    t_s: float
    rate_hz: float
    steps: int
    running: tuple[str, ...]
    queued: tuple[str, ...]
    controls: dict[str, float | None]
    gaze_rad: tuple[float, float]
    idle_on: bool
    events: int
    rejected: int
    errors: int
    late_rows: int
    inputs: dict[str, dict[str, int]]
    feed: tuple[FeedLine, ...]


def coalesce(events: Sequence[Event]) -> list[Event]:
    """Keep every trigger and command in order; of continuous controls (and gaze) only the
    latest per name within one control step."""
    last: dict[str, int] = {}
    for i, ev in enumerate(events):
        if isinstance(ev, SetControl) and not ev.relative:
            last[f"c:{ev.name}"] = i
        elif isinstance(ev, Gaze):
            last["gaze"] = i
    out = []
    for i, ev in enumerate(events):
        if isinstance(ev, SetControl) and not ev.relative and last[f"c:{ev.name}"] != i:
            continue
        if isinstance(ev, Gaze) and last["gaze"] != i:
            continue
        out.append(ev)
    return out
