"""The streamer's Sync Write contents (thesis 6.2.2's registers on the wire): one cycle's
commands filled into the sync-write arrays, and every plan cycle's packets built at once."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray
from aer_robot.hardware.dynamixel.control_table import Family
from aer_robot.hardware.dynamixel.layout import PacketTable
from aer_robot.hardware.dynamixel.units import JointPulses, rad_to_pulses
from aer_robot.hardware.mapping import RegisterPlan
from aer_robot.hardware.perform.prepare import Prepared
from aer_robot.hardware.stream_bus import StreamBus


def fill_commands(arrays: Sequence[NDArray[Any]], groups: Sequence[Any],
                  members: Sequence[NDArray[np.intp]], pulses: NDArray[np.int64],
                  regs: RegisterPlan, k: int | slice) -> None:
    """Write row ``k`` of ``regs`` (goal ``pulses`` per joint) into the per-group sync-write
    arrays (:meth:`aer_robot.hardware.stream_bus.StreamBus.command_arrays`); with ``k`` a slice,
    rows
    ``k`` into arrays of shape (rows, members) (``pulses`` then (rows, joints))."""
    for a, mem, g in zip(arrays, members, groups, strict=True):
        names = a.dtype.names or ()
        a["goal_position"] = pulses[..., mem]
        if g.layout.model.family is Family.AX:
            slope = regs.p_gain[k, mem]
            a["cw_slope"] = slope
            a["ccw_slope"] = slope
            a["cw_margin"] = regs.margin[k, mem]
            a["ccw_margin"] = regs.margin[k, mem]
            a["torque_limit"] = regs.effort[k, mem]
            a["moving_speed"] = 0
            continue
        a["p_gain"] = regs.p_gain[k, mem]
        a["d_gain"] = regs.d_gain[k, mem]
        if "effort" in names:
            a["effort"] = regs.effort[k, mem]
        if "torque_limit" in names:
            a["torque_limit"] = regs.effort[k, mem]
            a["i_gain"] = 0
            a["moving_speed"] = 0


def plan_packets(prepared: Prepared, stream: StreamBus
                 ) -> tuple[FloatArray | None, PacketTable | None]:
    """Every plan cycle's Sync Write bytes, built at once (the cycle then only sends them,
    unless the per-cycle step limit changes its set points): the set points clipped to the
    joint limits and the packets, or (None, None) off the wire path."""
    if any(io.wire is None for io in stream._io):
        return None, None
    hw = prepared.hw
    regs = prepared.registers
    sp = np.clip(regs.setpoint_rad, hw.skeleton.theta_low_rad, hw.skeleton.theta_high_rad)
    pulses = rad_to_pulses(sp, JointPulses.of([j.model for j in hw.joints]),
                           direction=hw.direction, zero_offset_rad=hw.zero_offset_rad)
    entries = [np.repeat(a[None, :], sp.shape[0], axis=0) for a in stream.command_arrays()]
    fill_commands(entries, stream.groups, [np.array(g.members) for g in stream.groups],
                  pulses, regs, slice(None))
    return sp, stream.build_packets(entries)


__all__ = ["fill_commands", "plan_packets"]
