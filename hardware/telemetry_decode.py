"""Telemetry decode: one cycle's servo readings in joint units (thesis 7.5's sensing step).

:class:`Telemetry` holds a cycle's measurements in joint order; :func:`decode_records` turns
a sync group's telemetry records (the layout's block, per servo) into it, vectorised.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import dynamixel_sdk as sdk
import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray
from aer_robot.hardware.dynamixel.control_table import Family
from aer_robot.hardware.dynamixel.layout import ServoLayout
from aer_robot.hardware.dynamixel.units import (
    p1_signed_to_int,
    pulses_to_rad,
    velocity_units_to_rad_s,
)

COMM_SUCCESS: int = sdk.COMM_SUCCESS


@dataclass
class Telemetry:
    """One cycle's measurements in joint units, arrays (n,) in joint order. ``ok[i]`` is
    False where servo i's data did not arrive this cycle (then its values are NaN / -1)."""

    position_rad: FloatArray
    velocity_rad_s: FloatArray
    load: FloatArray  # A for current-sensing servos, else fraction of max torque
    voltage_v: FloatArray
    temperature_c: FloatArray
    hw_error: NDArray[np.int64]
    torque_enabled: NDArray[np.int64]
    ok: NDArray[np.bool_]
    result: int = COMM_SUCCESS
    failed_groups: tuple[int, ...] = ()

    @staticmethod
    def empty(n: int) -> Telemetry:
        nan = np.full(n, np.nan)
        return Telemetry(nan.copy(), nan.copy(), nan.copy(), nan.copy(), nan.copy(),
                         np.full(n, -1, dtype=np.int64), np.full(n, -1, dtype=np.int64),
                         np.zeros(n, dtype=bool))



def decode_records(tel: Telemetry, lay: ServoLayout, rec: NDArray[Any],
                   members: NDArray[np.intp], direction: FloatArray, zero_offset_rad: FloatArray,
                   load_scale: FloatArray) -> None:
    """Write one sync group's telemetry records ``rec`` (of
    :func:`~aer_robot.hardware.dynamixel.layout.telemetry_dtype`) into ``tel`` at the joints
    ``members``, in joint units; ``direction`` (+1/-1, checked by the caller),
    ``zero_offset_rad`` and ``load_scale`` (A or 1/1000 per load unit) per member."""
    m = lay.model
    idx = members
    # units.velocity_units_to_rad_s inlined below (direction checked at init)
    tel.position_rad[idx] = pulses_to_rad(rec["position"], m, direction=direction,
                                          zero_offset_rad=zero_offset_rad)
    if m.family is Family.X:
        tel.velocity_rad_s[idx] = direction * rec["velocity"] * \
            m.rad_s_per_velocity_unit
        tel.load[idx] = direction * rec["load"].astype(np.float64) * load_scale
        if lay.telemetry.has("voltage"):
            tel.voltage_v[idx] = rec["voltage"] * 0.1
        tel.temperature_c[idx] = rec["temperature"]
        tel.hw_error[idx] = rec["hw_error"]
        if lay.telemetry.has("torque_enable"):
            tel.torque_enabled[idx] = rec["torque_enable"]
        else:
            # X330 block: a servo that rebooted has its indirect table reset, so its
            # block reads zeros; a real temperature is never 0 degC here
            tel.torque_enabled[idx] = np.where(rec["temperature"] == 0, 0, 1)
    else:
        speed = p1_signed_to_int(rec["speed_p1"]).astype(np.float64)
        tel.velocity_rad_s[idx] = velocity_units_to_rad_s(speed, m, direction=direction)
        tel.load[idx] = direction * p1_signed_to_int(rec["load_p1"]) / 1023.0
        tel.voltage_v[idx] = rec["voltage"] * 0.1
        tel.temperature_c[idx] = rec["temperature"]
        tel.hw_error[idx] = 0
        tel.torque_enabled[idx] = rec["torque_enable"]
    tel.ok[idx] = True


__all__ = ["Telemetry", "decode_records"]
