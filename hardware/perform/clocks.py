"""Clocks of the streaming loop (thesis 7.5's control step paced on a bus): wall time, or
virtual time in lockstep with an emulated bus."""

from __future__ import annotations

import time

from aer_robot.clocks import Clock, LockstepClock


class MonotonicClock:
    """Wall time: ``time.monotonic``; sleeps coarse, then spins the last half millisecond."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        while True:
            left = t_s - time.monotonic()
            if left <= 0:
                return
            if left > 0.0015:
                time.sleep(left - 0.001)
            elif left > 0.0002:
                time.sleep(0)


#: virtual time that jumps to each deadline (lockstep with an emulated bus: the loop runs
#: as fast as the bus answers; lateness is then meaningless and reads 0)
SteppedClock = LockstepClock


__all__ = ["Clock", "MonotonicClock", "SteppedClock"]
