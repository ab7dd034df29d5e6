"""The firmware and plant model (aer_robot.hardware.dynamixel.firmware,
aer_robot.hardware.emulator.plant)
through the emulated servos: stiffness of the position loop against the model the mapping
uses, the DC-motor curve, AX compliance, the thermal model tripping shutdown, input voltage
errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aer_robot.hardware.dynamixel.control_table import (
    HW_INPUT_VOLTAGE,
    HW_OVERHEATING,
    MODE_CURRENT_BASED_POSITION,
    MODE_PWM,
    Reg,
)
from aer_robot.hardware.dynamixel.firmware import x_stiffness_nm_per_rad
from aer_robot.hardware.dynamixel.models import servo_model
from aer_robot.hardware.emulator import Emulator, ServoConfig
from aer_robot.hardware.emulator.faults import parse_fault
from aer_robot.hardware.emulator.plant import SimplePlant


def one(model: str, **plant_kw: float) -> Emulator:
    kw = {"gravity_nm": 0.0, "friction_nm": 0.0, "damping_nm_s_per_rad": 0.0,
          "inertia_kg_m2": 0.01, "dt_s": 1e-3, "lower_rad": -1e6, "upper_rad": 1e6}
    kw.update(plant_kw)
    return Emulator([ServoConfig(1, model)], plant=SimplePlant(1, **kw))  # type: ignore[arg-type]


def w(emu: Emulator, reg: str, value: int) -> None:
    s = emu.servos[0]
    r = s.model[reg]
    assert s.write(r.address, r.encode(value)) == 0, reg


@pytest.mark.parametrize("mode", [3, MODE_CURRENT_BASED_POSITION])
def test_position_loop_stiffness_matches_model(mode: int) -> None:
    emu = one("XM430-W350")
    w(emu, Reg.OPERATING_MODE, mode)
    w(emu, Reg.POSITION_P_GAIN, 800)
    w(emu, Reg.TORQUE_ENABLE, 1)
    emu.plant.push(0, 0.5)
    emu.advance(3.0)
    defl = float(emu.plant.angles_rad()[0])
    k = x_stiffness_nm_per_rad(800, servo_model("XM430-W350"), 12.0, mode=mode)
    assert defl > 0  # it gives way in the push's direction until the spring balances it
    assert 0.5 / defl == pytest.approx(k, rel=0.03)


def test_motor_curve_no_load_speed_and_stall_torque() -> None:
    emu = one("XM430-W350", inertia_kg_m2=0.002)
    m = servo_model("XM430-W350")
    w(emu, Reg.OPERATING_MODE, MODE_PWM)
    w(emu, Reg.TORQUE_ENABLE, 1)
    w(emu, Reg.GOAL_PWM, 885)
    emu.advance(1.0)
    assert float(emu.plant.velocities_rad_s()[0]) == pytest.approx(
        m.motor.no_load_speed_rad_s, rel=0.01)
    emu.plant.hold(0, 0.0)
    emu.advance(0.01)
    assert float(emu.bank.torque_nm[0]) == pytest.approx(m.motor.stall_torque_nm, rel=0.01)
    assert float(emu.bank.current_a[0]) == pytest.approx(m.motor.stall_current_a, rel=0.01)
    # half the supply voltage: half the stall torque (PWM drives voltage)
    emu.bank.voltage_override[0] = 6.0
    emu.advance(0.01)
    assert float(emu.bank.torque_nm[0]) == pytest.approx(m.motor.stall_torque_nm / 2, rel=0.01)


def test_sustained_overload_heats_and_trips_shutdown() -> None:
    emu = one("XM430-W350", dt_s=1e-2)  # the joint is held: a coarse step is enough
    w(emu, Reg.SHUTDOWN, HW_OVERHEATING)  # only overheating shuts it down here
    w(emu, Reg.OPERATING_MODE, MODE_PWM)
    w(emu, Reg.TORQUE_ENABLE, 1)
    w(emu, Reg.GOAL_PWM, 885)
    emu.plant.hold(0, 0.0)  # stalled: stall current, I^2 R heating
    temps, tripped_at = [], None
    for k in range(150):
        emu.advance(1.0)
        temps.append(float(emu.bank.present_temperature()[0]))
        if emu.bank.hw_error[0] & HW_OVERHEATING:
            tripped_at = k + 1.0
            break
    assert tripped_at is not None
    assert np.all(np.diff(temps[:-1]) > 0)
    assert not emu.bank.torque_on[0]
    _, data = emu.servos[0].read(64, 1)
    assert data == b"\x00"  # Torque Enable forced to 0
    # the first-order model: time to the limit = -tau ln(1 - rise_to_limit / steady_rise)
    m = servo_model("XM430-W350")
    steady = m.motor.stall_current_a ** 2 * m.motor.resistance_ohm * \
        m.thermal.thermal_resistance_k_per_w
    t_trip = -m.thermal.time_constant_s * math.log(1 - 55 / steady)
    assert tripped_at == pytest.approx(t_trip, abs=1.5)
    # it cools once torque is off, and only a reboot clears the error
    emu.plant.release(0)
    emu.advance(5.0)
    assert float(emu.bank.present_temperature()[0]) < temps[-1]
    assert emu.bank.hw_error[0] & HW_OVERHEATING


def test_stall_without_overheating_is_an_overload() -> None:
    emu = one("XL430-W250")
    w(emu, Reg.OPERATING_MODE, MODE_PWM)
    w(emu, Reg.TORQUE_ENABLE, 1)
    w(emu, Reg.GOAL_PWM, 885)
    emu.plant.hold(0, 0.0)
    emu.advance(2.5)
    assert emu.bank.hw_error[0] & 0x20 and not emu.bank.torque_on[0]


def test_ax_compliance_margin_slope_punch() -> None:
    def deflection(slope: int, push: float) -> float:
        emu = one("AX-12A", inertia_kg_m2=0.002, damping_nm_s_per_rad=0.05)
        w(emu, Reg.CW_COMPLIANCE_SLOPE, slope)
        w(emu, Reg.CCW_COMPLIANCE_SLOPE, slope)
        w(emu, Reg.PUNCH, 0)
        w(emu, Reg.TORQUE_ENABLE, 1)
        emu.plant.push(0, push)
        emu.advance(2.0)
        return float(emu.plant.angles_rad()[0])

    rpp = math.radians(300) / 1024
    # slope 40 behaves as its step 32; a larger slope is softer
    assert deflection(40, 0.5) == pytest.approx(deflection(32, 0.5), abs=1e-6)
    assert abs(deflection(64, 0.5)) > 1.8 * abs(deflection(16, 0.5))
    # deflection = margin + tau / tau_max x slope (punch 0)
    assert abs(deflection(32, 0.5)) == pytest.approx((1 + 0.5 / 1.5 * 32) * rpp, rel=0.05)
    # inside the margin: no torque at all
    emu = one("AX-12A")
    w(emu, Reg.CW_COMPLIANCE_MARGIN, 10)
    w(emu, Reg.TORQUE_ENABLE, 1)
    emu.plant.hold(0, 5 * rpp)
    emu.advance(0.05)
    assert float(emu.bank.torque_nm[0]) == 0.0


def test_input_voltage_error_sets_alert_but_no_shutdown() -> None:
    emu = one("XM430-W350")
    w(emu, Reg.TORQUE_ENABLE, 1)
    emu.add_fault(parse_fault("brownout:servo=1,at=0.01,for=0.1,value=9.0"))
    emu.advance(0.05)
    s = emu.servos[0]
    assert emu.bank.hw_error[0] & HW_INPUT_VOLTAGE
    assert emu.bank.torque_on[0]  # voltage is not in the default Shutdown mask (52)
    assert s.status_error(s.read(0, 1)[0]) & 0x80
    _, v = s.read(144, 2)
    assert int.from_bytes(v, "little") == 90


def test_mx1_and_x_track_a_goal() -> None:
    for model, goal in (("MX-28", 2300), ("XL430-W250", 2300), ("XL330-M288", 2300)):
        emu = one(model)
        w(emu, Reg.TORQUE_ENABLE, 1)
        w(emu, Reg.GOAL_POSITION, goal)
        emu.advance(2.0)
        want = (goal - 2048) * servo_model(model).rad_per_pulse
        assert float(emu.plant.angles_rad()[0]) == pytest.approx(want, abs=0.02), model


def test_profile_velocity_limits_speed() -> None:
    emu = one("XM430-W350")
    w(emu, Reg.PROFILE_VELOCITY, 50)  # 50 x 0.229 rpm = 1.2 rad/s
    w(emu, Reg.POSITION_P_GAIN, 1600)
    w(emu, Reg.TORQUE_ENABLE, 1)
    w(emu, Reg.GOAL_POSITION, 3000)
    emu.advance(0.5)
    v = abs(float(emu.plant.velocities_rad_s()[0]))
    assert v == pytest.approx(50 * 0.229 * 2 * math.pi / 60, rel=0.15)
