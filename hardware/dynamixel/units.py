"""Unit conversions between SI and Dynamixel register units, as tested pairs (pypot style).

Each conversion has its inverse next to it (``rad_to_pulses`` / ``pulses_to_rad``, ...),
vectorised, also for scalars; :class:`JointPulses` converts all joints of a robot at once.
Angles: ``pulses = center_pulse + (direction * joint_angle + zero_offset_rad) / rad_per_pulse``
(docs/hardware.md, "Conventions", has the unit sizes and their e-Manual sources).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aer_robot.hardware.dynamixel.control_table import RPM_TO_RAD_S, ServoModel
from aer_robot.hardware.dynamixel.errors import ControlTableError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def _f(x: ArrayLike) -> FloatArray:
    return np.asarray(x, dtype=np.float64)


def _check_direction(direction: ArrayLike) -> FloatArray:
    d = _f(direction)
    if not (d * d == 1.0).all():  # +1 or -1 (cheap: the streamer converts every cycle)
        raise ControlTableError(f"direction must be +1 or -1, got {direction!r}")
    return d


# ----- angle ---------------------------------------------------------------------------
@dataclass(frozen=True)
class JointPulses:
    """Centre pulse and pulse size of each joint's servo (arrays in joint order), so that
    :func:`rad_to_pulses` / :func:`pulses_to_rad` convert all joints of a robot at once."""

    center_pulse: FloatArray
    rad_per_pulse: FloatArray

    @staticmethod
    def of(models: Sequence[ServoModel]) -> JointPulses:
        return JointPulses(np.array([float(m.center_pulse) for m in models]),
                           np.array([m.rad_per_pulse for m in models]))


def rad_to_pulses(angle_rad: ArrayLike, model: ServoModel | JointPulses, *,
                  direction: ArrayLike = 1, zero_offset_rad: ArrayLike = 0.0) -> IntArray:
    """Joint angle (rad) -> servo position (pulses, rounded to the nearest); one servo
    model, or :class:`JointPulses` for per-joint arrays (last axis = joints)."""
    servo = _check_direction(direction) * _f(angle_rad) + _f(zero_offset_rad)
    return np.rint(model.center_pulse + servo / model.rad_per_pulse).astype(np.int64)


def pulses_to_rad(pulses: ArrayLike, model: ServoModel | JointPulses, *,
                  direction: ArrayLike = 1, zero_offset_rad: ArrayLike = 0.0) -> FloatArray:
    """Servo position (pulses) -> joint angle (rad); one model or :class:`JointPulses`."""
    servo = (_f(pulses) - model.center_pulse) * model.rad_per_pulse
    return _check_direction(direction) * (servo - _f(zero_offset_rad))


# ----- velocity ------------------------------------------------------------------------
def rad_s_to_velocity_units(speed_rad_s: ArrayLike, model: ServoModel, *,
                            direction: ArrayLike = 1) -> IntArray:
    """Joint speed (rad/s) -> velocity register units (0.229 rpm on X), signed."""
    units = _check_direction(direction) * _f(speed_rad_s) / model.rad_s_per_velocity_unit
    return np.rint(units).astype(np.int64)


def velocity_units_to_rad_s(units: ArrayLike, model: ServoModel, *,
                            direction: ArrayLike = 1) -> FloatArray:
    """Velocity register units (signed) -> joint speed (rad/s)."""
    return _check_direction(direction) * _f(units) * model.rad_s_per_velocity_unit


def rpm_to_rad_s(rpm: ArrayLike) -> FloatArray:
    return _f(rpm) * RPM_TO_RAD_S


def rad_s_to_rpm(speed_rad_s: ArrayLike) -> FloatArray:
    return _f(speed_rad_s) / RPM_TO_RAD_S


# ----- current -------------------------------------------------------------------------
def _current_unit(model: ServoModel) -> float:
    if model.current_unit_a is None:
        raise ControlTableError(f"{model.name} has no current sensing (no current unit)")
    return model.current_unit_a


def amps_to_current_units(current_a: ArrayLike, model: ServoModel, *,
                          direction: ArrayLike = 1) -> IntArray:
    """Current (A) -> current register units (2.69 mA on XM430, 1 mA on X330)."""
    units = _check_direction(direction) * _f(current_a) / _current_unit(model)
    return np.rint(units).astype(np.int64)


def current_units_to_amps(units: ArrayLike, model: ServoModel, *,
                          direction: ArrayLike = 1) -> FloatArray:
    return _check_direction(direction) * _f(units) * _current_unit(model)


# ----- PWM, load, voltage, temperature, time -------------------------------------------
PWM_FULL_SCALE = 885


def fraction_to_pwm_units(fraction: ArrayLike) -> IntArray:
    """Duty-cycle fraction (1.0 = 100 %) -> PWM units (885 = 100 %)."""
    return np.rint(_f(fraction) * PWM_FULL_SCALE).astype(np.int64)


def pwm_units_to_fraction(units: ArrayLike) -> FloatArray:
    return _f(units) / PWM_FULL_SCALE


def load_units_to_fraction(units: ArrayLike) -> FloatArray:
    """Present Load (0.1 % units, signed on X) -> fraction of the maximum torque."""
    return _f(units) * 1e-3


def fraction_to_load_units(fraction: ArrayLike) -> IntArray:
    return np.rint(_f(fraction) * 1e3).astype(np.int64)


def volts_to_voltage_units(volts: ArrayLike) -> IntArray:
    """Volts -> 0.1 V units (Present Input Voltage, voltage limits)."""
    return np.rint(_f(volts) * 10.0).astype(np.int64)


def voltage_units_to_volts(units: ArrayLike) -> FloatArray:
    return _f(units) * 0.1


def return_delay_us_to_units(delay_us: float) -> int:
    """Return Delay Time: 2 us per unit, 0..254."""
    v = round(delay_us / 2.0)
    if not 0 <= v <= 254:
        raise ControlTableError(f"return delay {delay_us} us is outside 0..508 us")
    return v


def return_delay_units_to_us(units: int) -> float:
    return 2.0 * units


def watchdog_s_to_units(timeout_s: float) -> int:
    """Bus Watchdog: 20 ms per unit, 1..127 (0 disables)."""
    if timeout_s <= 0:
        return 0
    v = math.ceil(timeout_s / 0.02 - 1e-9)
    if not 1 <= v <= 127:
        raise ControlTableError(f"watchdog {timeout_s} s is outside 0.02..2.54 s")
    return v


def watchdog_units_to_s(units: int) -> float:
    return 0.02 * units


# ----- Protocol 1 sign-magnitude (speed, load) -----------------------------------------
def p1_signed_to_int(raw: ArrayLike) -> IntArray:
    """Protocol 1 Present Speed / Load: bits 0-9 magnitude, bit 10 set = CW (negative)."""
    r = np.asarray(raw, dtype=np.int64)
    mag = r & 0x3FF
    return np.where(r & 0x400, -mag, mag)


def int_to_p1_signed(value: ArrayLike) -> IntArray:
    v = np.asarray(value, dtype=np.int64)
    mag = np.minimum(np.abs(v), 1023)
    return np.where(v < 0, mag | 0x400, mag)


__all__ = [
    "PWM_FULL_SCALE", "JointPulses", "amps_to_current_units", "current_units_to_amps",
    "fraction_to_load_units", "fraction_to_pwm_units", "int_to_p1_signed",
    "load_units_to_fraction", "p1_signed_to_int", "pulses_to_rad", "pwm_units_to_fraction",
    "rad_s_to_rpm", "rad_s_to_velocity_units", "rad_to_pulses", "return_delay_units_to_us",
    "return_delay_us_to_units", "rpm_to_rad_s", "velocity_units_to_rad_s",
    "voltage_units_to_volts", "volts_to_voltage_units", "watchdog_s_to_units",
    "watchdog_units_to_s",
]
