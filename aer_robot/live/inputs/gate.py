"""What every live input shares (thesis 10.2.6; issue 8, issue 17; docs/live.md, Safety):
the :class:`Gate` (range checks against the mapping's ``[controls]``, action-name checks,
token-bucket rate limits on the session clock), the per-cycle :class:`PollBound` and its
budget, the :class:`InputStats` counters, and :class:`Knobs` (a controller or axis
playing a control's range).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Collection
from dataclasses import dataclass, field

from aer_robot.live.events import Command, Event, Gaze, SetControl, Trigger
from aer_robot.live.input_map import DEFAULT_RANGES, LiveMapping


@dataclass(frozen=True)
class PollBound:
    """The input work of one poll (one control cycle): at most ``messages`` handled, and
    once ``time_s`` has passed (None: no time bound; at least one is always handled) no
    more. Past the count, at most ``discard`` more waiting are read unparsed and dropped
    (counted ``over_bound``); what the time bound leaves stays queued for the next poll.
    ``aer live`` takes the mapping's ``[limits]`` (32 messages, 2 ms, 256)."""

    messages: int = 32
    time_s: float | None = None
    discard: int = 256

    def __post_init__(self) -> None:
        if self.messages < 1 or self.discard < 0 or (
                self.time_s is not None and not (math.isfinite(self.time_s)
                                                 and self.time_s >= 0)):
            raise ValueError(f"bad poll bound {self}")


@dataclass
class InputStats:
    """Counts per input: received, accepted and every reason for dropping."""

    received: int = 0
    accepted: int = 0
    malformed: int = 0
    out_of_range: int = 0
    unknown: int = 0
    rate_limited: int = 0
    unauthorised: int = 0
    #: dropped unparsed by the per-cycle bound (:class:`PollBound`)
    over_bound: int = 0
    #: dropped by the kernel from the full socket buffer (OSC on Linux; not in received)
    kernel_dropped: int = 0
    #: polls (one per control cycle)
    polls: int = 0
    #: the most messages one poll handled (parsed), at most ``PollBound.messages``
    busiest_poll: int = 0

    @property
    def dropped(self) -> int:
        return (self.malformed + self.out_of_range + self.unknown + self.rate_limited
                + self.unauthorised + self.over_bound + self.kernel_dropped)

    def as_dict(self) -> dict[str, int]:
        return {"received": self.received, "accepted": self.accepted,
                "malformed": self.malformed, "out_of_range": self.out_of_range,
                "unknown": self.unknown, "rate_limited": self.rate_limited,
                "unauthorised": self.unauthorised, "over_bound": self.over_bound,
                "kernel_dropped": self.kernel_dropped, "dropped": self.dropped,
                "polls": self.polls, "busiest_poll": self.busiest_poll}

    def brief(self) -> str:
        """``12 in, 10 ok`` and the non-zero reasons for dropping (a status line)."""
        parts = [f"{self.received} in", f"{self.accepted} ok"]
        for label, n in (("malformed", self.malformed), ("out of range", self.out_of_range),
                         ("unknown", self.unknown), ("rate-limited", self.rate_limited),
                         ("unauthorised", self.unauthorised),
                         ("over the per-cycle bound", self.over_bound),
                         ("lost in the kernel", self.kernel_dropped)):
            if n:
                parts.append(f"{n} {label}")
        return ", ".join(parts)


class _Budget:
    """One poll's share of a :class:`PollBound` (see there)."""

    def __init__(self, bound: PollBound, stats: InputStats) -> None:
        self.bound = bound
        self.stats = stats
        self.used = 0
        self.deadline = math.inf if bound.time_s is None else time.perf_counter() + bound.time_s
        stats.polls += 1

    def left(self) -> int:
        """How many more messages this poll may handle (0: the count or the time is up)."""
        if self.used >= self.bound.messages:
            return 0
        if self.used and self.expired():
            return 0
        return self.bound.messages - self.used

    @property
    def counted_out(self) -> bool:
        """Whether the count (not the time) ended this poll: the rest is dropped."""
        return self.used >= self.bound.messages

    def take(self, n: int = 1) -> None:
        self.used += n
        if self.used > self.stats.busiest_poll:
            self.stats.busiest_poll = self.used

    def expired(self) -> bool:
        return self.deadline != math.inf and time.perf_counter() >= self.deadline

    def drop(self, n: int = 1) -> None:
        """``n`` messages received and dropped unparsed (over the bound)."""
        self.stats.received += n
        self.stats.over_bound += n


class _Bucket:
    def __init__(self, rate: float) -> None:
        self.rate = rate
        self.tokens = rate
        self.t: float | None = None

    def take(self, now: float) -> bool:
        if self.t is not None:
            self.tokens = min(self.rate, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


@dataclass
class Gate:
    """Range checks, name checks and rate limits shared by every input."""

    actions: Collection[str]
    ranges: dict[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_RANGES))
    messages_per_s: float = 200.0
    triggers_per_s: float = 20.0
    stats: InputStats = field(default_factory=InputStats)
    bound: PollBound = field(default_factory=PollBound)
    #: told of every event the gate drops, with the reason (``unknown``, ``out of range``,
    #: ``rate-limited``): the live screen's feed (``LiveSession.note_dropped``)
    on_drop: Callable[[str, Event], None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        self._all = _Bucket(self.messages_per_s)
        self._trig = _Bucket(self.triggers_per_s)

    def budget(self) -> _Budget:
        """The work one poll may do (:class:`PollBound`)."""
        return _Budget(self.bound, self.stats)

    def admit(self, now: float, ev: Event) -> Event | None:
        """The event if it passes (counted accepted), else None (counted by reason)."""
        reason: str | None = None
        if not self._all.take(now) or (isinstance(ev, (Trigger, Command))
                                       and not self._trig.take(now)):
            self.stats.rate_limited += 1
            reason = "rate-limited"
        elif isinstance(ev, Trigger) and (ev.action not in self.actions
                                          or ev.action.startswith("live_")):
            self.stats.unknown += 1
            reason = "unknown action"
        elif (isinstance(ev, SetControl) and not ev.relative
              and not self.in_range(ev.name, ev.value)) or (
                isinstance(ev, Gaze) and not (self.in_range("gaze_yaw", ev.yaw_rad)
                                              and self.in_range("gaze_pitch", ev.pitch_rad))):
            reason = "out of range"
        if reason is not None:
            if self.on_drop is not None:
                self.on_drop(reason, ev)
            return None
        self.stats.accepted += 1
        return ev

    def in_range(self, name: str, v: float) -> bool:
        lo, hi = self.ranges.get(name, (-math.inf, math.inf))
        if not (math.isfinite(v) and lo <= v <= hi):
            self.stats.out_of_range += 1
            return False
        return True


def gate_for(mapping: LiveMapping, actions: Collection[str]) -> Gate:
    return Gate(actions, dict(mapping.ranges), mapping.messages_per_s, mapping.triggers_per_s,
                bound=PollBound(mapping.messages_per_cycle, mapping.poll_ms / 1000.0,
                                mapping.discard_per_cycle))


class Knobs:
    """Continuous inputs (MIDI controllers, gamepad axes) playing controls: a fraction of
    the control's range becomes its value; the two gaze axes combine into one Gaze."""

    def __init__(self) -> None:
        self.gaze = (0.0, 0.0)

    def play(self, gate: Gate, ctl: str, fraction: float, source: str) -> Event:
        lo, hi = gate.ranges.get(ctl, (0.0, 1.0))
        v = lo + (hi - lo) * fraction
        if ctl == "gaze_yaw":
            self.gaze = (v, self.gaze[1])
            return Gaze(*self.gaze, source=source)
        if ctl == "gaze_pitch":
            self.gaze = (self.gaze[0], v)
            return Gaze(*self.gaze, source=source)
        return SetControl(ctl, v, False, source)
