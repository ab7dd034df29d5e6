"""Where a live session's commands go (thesis 7.5, 10.2.6): the :class:`Output` protocol
(implemented by ``aer_robot.sim.live_output.SimOutput`` and the bus output of
``aer_robot.hardware.live_output``), its :class:`CommandBlock` and :class:`Measured`, an
output that records (:class:`RecordingOutput`) and the real-time :class:`WallClock` (the
lockstep clock is :mod:`aer_robot.clocks`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from aer_robot.arrays import FloatArray

# ---------------------------------------------------------------------------------------
# The output protocol (implemented by aer_robot.sim.live_output.SimOutput; the streamer later)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CommandBlock:
    """Commands for consecutive control steps: per step and DOF (n, n_dofs) the set point
    (rad), tension T = kL + kH (N.m/rad) and damping (N.m.s/rad); signals (n, n_signals)
    ride along for a balance controller. ``step0`` is the first step's index."""

    step0: int
    times_s: FloatArray
    q_rad: FloatArray
    tension: FloatArray
    damping: FloatArray
    signals: FloatArray

    @property
    def n(self) -> int:
        return int(self.times_s.size)


@dataclass(frozen=True)
class Measured:
    """What the plant reports: time (s), joint angles (rad) and speeds (rad/s)."""

    t_s: float
    q_rad: FloatArray
    qdot_rad_s: FloatArray


class Output(Protocol):
    """Where commands go. ``start`` gets the first command (the pose at t = 0) before any
    push; ``push`` gets every control step once, in order; ``measured`` is the latest state
    (None if the output cannot measure); ``stop`` ends the output safely (idempotent)."""

    def start(self, first: CommandBlock) -> None: ...

    def push(self, block: CommandBlock) -> None: ...

    def measured(self) -> Measured | None: ...

    def stop(self) -> None: ...


class RecordingOutput:
    """An output that keeps every pushed block (tests, benchmarks, dry runs)."""

    def __init__(self) -> None:
        self.blocks: list[CommandBlock] = []
        self.push_wall_s: list[float] = []
        self.started = False
        self.stopped = False

    def start(self, first: CommandBlock) -> None:
        self.started = True

    def push(self, block: CommandBlock) -> None:
        self.blocks.append(block)
        self.push_wall_s.append(time.perf_counter())

    def measured(self) -> Measured | None:
        return None

    def stop(self) -> None:
        self.stopped = True

    def q(self) -> FloatArray:
        return np.concatenate([b.q_rad for b in self.blocks]) if self.blocks else np.zeros(0)


# ---------------------------------------------------------------------------------------
# Clocks (Clock and LockstepClock: aer_robot.clocks, shared with aer_robot.hardware.perform)
# ---------------------------------------------------------------------------------------


class WallClock:
    """Seconds since construction on the monotonic clock; sleeps coarse, spins the end."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self.t0

    def sleep_until(self, t_s: float) -> None:
        while True:
            left = t_s - self.now()
            if left <= 0:
                return
            time.sleep(left - 0.001 if left > 0.0015 else 0)
