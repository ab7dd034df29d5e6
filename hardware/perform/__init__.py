"""Performing a plan on the servos: the streamer (issue 5; thesis 7.5's control step on a bus).

:mod:`.prepare` (registers for every cycle, gravity, the validation check), :mod:`.watch`
(telemetry findings and limits), :mod:`.packets` (Sync Write contents), :mod:`.performer`
(the fixed-rate loop), :mod:`.summary` (the result), :mod:`.run` (``perform``); its
clocks are :mod:`aer_robot.clocks`. docs/hardware.md, "The performance loop", describes the whole.
"""

from aer_robot.hardware.perform.packets import fill_commands, plan_packets
from aer_robot.hardware.perform.performer import Performer, PerformOptions
from aer_robot.hardware.perform.prepare import (
    GravityModel,
    Prepared,
    check_validation,
    has_mjcf,
    plan_without_solver,
    prepare,
)
from aer_robot.hardware.perform.run import perform
from aer_robot.hardware.perform.summary import PerformResult, summarize
from aer_robot.hardware.perform.watch import Finding, Watch, WatchLimits

__all__ = [
    "Finding",
    "GravityModel",
    "PerformOptions",
    "PerformResult",
    "Performer",
    "Prepared",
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
