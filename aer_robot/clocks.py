"""Clocks of a control loop: the protocol the live session (aer_robot.live.session) and the
servo streamer (aer_robot.hardware.perform) both run on, and the lockstep clock whose virtual time
jumps to each deadline (the loop then runs as fast as the simulator or emulated bus
answers; lateness reads 0)."""

from __future__ import annotations

from typing import Protocol


class Clock(Protocol):
    def now(self) -> float: ...

    def sleep_until(self, t_s: float) -> None: ...


class LockstepClock:
    """Virtual time that jumps to each deadline: the loop runs as fast as it can."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t_s: float) -> None:
        self.t = max(self.t, t_s)


__all__ = ["Clock", "LockstepClock"]
