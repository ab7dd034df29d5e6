"""Unit conversions as tested pairs (aer_robot.hardware.dynamixel.units): hand-computed values and
round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aer_robot.hardware.dynamixel import units as U
from aer_robot.hardware.dynamixel.errors import ControlTableError
from aer_robot.hardware.dynamixel.models import servo_model

XM = servo_model("XM430-W350")
AX = servo_model("AX-12A")
XL330 = servo_model("XL330-M288")


def test_angle_hand_values() -> None:
    assert U.rad_to_pulses(0.0, XM) == 2048
    assert U.rad_to_pulses(math.pi / 2, XM) == 3072
    assert U.rad_to_pulses(math.pi / 2, XM, direction=-1) == 1024
    # zero offset: the servo's own angle when the joint is at zero
    assert U.rad_to_pulses(0.0, XM, zero_offset_rad=math.pi / 4) == 2560
    assert U.rad_to_pulses(0.4, XM) == 2309  # 2048 + 0.4 x 4096 / 2pi = 2308.76
    assert U.pulses_to_rad(3072, XM) == pytest.approx(math.pi / 2)
    assert U.pulses_to_rad(1024, XM, direction=-1) == pytest.approx(math.pi / 2)
    # AX: 1024 pulses over 300 degrees, centre 512
    assert U.rad_to_pulses(math.radians(150), AX) == 1024
    assert U.pulses_to_rad(0, AX) == pytest.approx(math.radians(-150))


def test_velocity_and_current_hand_values() -> None:
    # 0.229 rpm per unit: 100 units = 22.9 rpm = 2.398 rad/s
    assert U.velocity_units_to_rad_s(100, XM) == pytest.approx(22.9 * 2 * math.pi / 60)
    assert U.rad_s_to_velocity_units(22.9 * 2 * math.pi / 60, XM) == 100
    assert U.rad_s_to_velocity_units(1.0, XM, direction=-1) == -42
    assert U.amps_to_current_units(1.0, XM) == 372  # 1 A / 2.69 mA = 371.7
    assert U.current_units_to_amps(372, XM) == pytest.approx(1.00068)
    assert U.amps_to_current_units(0.5, XL330) == 500
    with pytest.raises(ControlTableError):
        U.amps_to_current_units(1.0, servo_model("XL430-W250"))


def test_other_units() -> None:
    assert U.fraction_to_pwm_units(1.0) == 885
    assert U.pwm_units_to_fraction(442.5) == pytest.approx(0.5)
    assert U.volts_to_voltage_units(12.0) == 120
    assert U.voltage_units_to_volts(95) == pytest.approx(9.5)
    assert U.return_delay_us_to_units(500) == 250
    assert U.watchdog_s_to_units(0.1) == 5 and U.watchdog_units_to_s(5) == pytest.approx(0.1)
    assert U.watchdog_s_to_units(0.0) == 0
    assert list(U.p1_signed_to_int([0x400 | 100, 100])) == [-100, 100]
    assert list(U.int_to_p1_signed([-100, 100])) == [0x400 | 100, 100]
    with pytest.raises(ControlTableError):
        U.rad_to_pulses(0.0, XM, direction=2)


@settings(max_examples=200, deadline=None)
@given(angle=st.floats(-3.0, 3.0), direction=st.sampled_from([1, -1]),
       zero=st.floats(-0.5, 0.5))
def test_angle_roundtrip(angle: float, direction: int, zero: float) -> None:
    for m in (XM, AX, XL330):
        p = U.rad_to_pulses(angle, m, direction=direction, zero_offset_rad=zero)
        back = U.pulses_to_rad(p, m, direction=direction, zero_offset_rad=zero)
        assert abs(float(back) - angle) <= 0.5 * m.rad_per_pulse + 1e-12


@settings(max_examples=100, deadline=None)
@given(units=st.integers(-1023, 1023), direction=st.sampled_from([1, -1]))
def test_velocity_current_roundtrip(units: int, direction: int) -> None:
    v = U.velocity_units_to_rad_s(units, XM, direction=direction)
    assert U.rad_s_to_velocity_units(v, XM, direction=direction) == units
    a = U.current_units_to_amps(units, XM, direction=direction)
    assert U.amps_to_current_units(a, XM, direction=direction) == units
    assert U.p1_signed_to_int(U.int_to_p1_signed(units)) == units


def test_vectorised() -> None:
    q = np.array([-1.0, 0.0, 1.0])
    p = U.rad_to_pulses(q, XM, direction=np.array([1, -1, 1]))
    assert p.shape == (3,) and p[1] == 2048


def test_joint_pulses_convert_mixed_servos_at_once() -> None:
    """JointPulses (one row of joints: an X and an AX servo) gives each joint what its own
    model gives, with per-joint direction and zero offset, and round-trips."""
    units = U.JointPulses.of([XM, AX])
    q = np.array([[0.4, -0.3], [-1.0, 0.25]])
    direction = np.array([1.0, -1.0])
    zero = np.array([0.1, -0.05])
    pulses = U.rad_to_pulses(q, units, direction=direction, zero_offset_rad=zero)
    for j, m in enumerate((XM, AX)):
        assert pulses[:, j].tolist() == U.rad_to_pulses(
            q[:, j], m, direction=direction[j], zero_offset_rad=zero[j]).tolist()
    assert pulses[0].tolist() == [round(2048 + 0.5 * 4096 / (2 * math.pi)),
                                  round(512 + 0.25 / math.radians(300 / 1024))]
    back = U.pulses_to_rad(pulses, units, direction=direction, zero_offset_rad=zero)
    assert np.abs(back - q).max() <= 0.5 * math.radians(300 / 1024) + 1e-12
    with pytest.raises(ControlTableError):
        U.rad_to_pulses(q, units, direction=np.array([1.0, 0.5]))
