"""Performing a plan on the servos: the streamer (issue 5; thesis 7.5's control step on a bus).

:mod:`.prepare` (registers for every cycle, gravity, the validation check), :mod:`.watch`
(telemetry findings and limits), :mod:`.packets` (Sync Write contents), :mod:`.performer`
(the fixed-rate loop), :mod:`.summary` (the result), :mod:`.run` (``perform``),
:mod:`.clocks`. docs/hardware.md, "The performance loop", describes the whole.
"""

from hardware.perform.clocks import Clock, MonotonicClock, SteppedClock
from hardware.perform.packets import fill_commands, plan_packets
from hardware.perform.performer import Performer, PerformOptions
from hardware.perform.prepare import (
    GravityModel,
    Prepared,
    check_validation,
    has_mjcf,
    plan_without_solver,
    prepare,
)
from hardware.perform.run import perform
from hardware.perform.summary import PerformResult, summarize
from hardware.perform.watch import Finding, Watch, WatchLimits

__all__ = [
    "Clock",
    "Finding",
    "GravityModel",
    "MonotonicClock",
    "PerformOptions",
    "PerformResult",
    "Performer",
    "Prepared",
    "SteppedClock",
    "Watch",
    "WatchLimits",
    "check_validation",
    "fill_commands",
    "has_mjcf",
    "perform",
    "plan_packets",
    "plan_without_solver",
    "prepare",
    "summarize",
]
