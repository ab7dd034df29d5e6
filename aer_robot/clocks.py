"""Clocks of a control loop (thesis 7.5's control step): the protocol the live session and
the servo streamer both run on, the one wall clock, and the lockstep clock whose virtual time
jumps to each deadline (the loop then runs as fast as the simulator or emulated bus answers;
lateness reads 0)."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float: ...

    def sleep_until(self, t_s: float) -> None: ...


class WallClock:
    """Seconds on the monotonic clock since ``origin_s`` (default 0: ``time.monotonic()``
    itself; :meth:`started` counts from now). Sleeps coarse, then yields, then spins the last
    0.2 ms, so a deadline is met to a few tens of microseconds on an idle core."""

    def __init__(self, origin_s: float = 0.0) -> None:
        self.origin_s = origin_s

    @classmethod
    def started(cls) -> WallClock:
        """A clock that reads 0 now (a session's own time)."""
        return cls(time.monotonic())

    def now(self) -> float:
        return time.monotonic() - self.origin_s

    def sleep_until(self, t_s: float) -> None:
        while True:
            left = t_s - self.now()
            if left <= 0:
                return
            if left > 0.0015:
                time.sleep(left - 0.001)
            elif left > 0.0002:
                time.sleep(0)


class LockstepClock:
    """Virtual time that jumps to each deadline: the loop runs as fast as it can."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t_s: float) -> None:
        self.t = max(self.t, t_s)


__all__ = ["Clock", "LockstepClock", "WallClock"]
