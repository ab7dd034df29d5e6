"""Tension as compliance (aer_robot.hardware.mapping): the PD equivalence (eqs 6.26-6.28), the
gravity-compensated set point (6.2.2), and registers against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aer_robot.actuator import equilibrium_setpoint, pd_equivalent
from aer_robot.hardware.dynamixel.control_table import MODE_CURRENT_BASED_POSITION, MODE_POSITION
from aer_robot.hardware.dynamixel.firmware import (
    AX_SLOPE_STEPS,
    ax_slope_step,
    ax_stiffness_nm_per_rad,
    x_stiffness_nm_per_rad,
)
from aer_robot.hardware.dynamixel.layout import servo_layout
from aer_robot.hardware.dynamixel.models import servo_model
from aer_robot.hardware.mapping import (
    CLAMP_EFFORT,
    CLAMP_P_HIGH,
    CLAMP_SLOPE,
    JointDrive,
    map_to_registers,
)

XM = servo_model("XM430-W350")
PULSES_PER_RAD = 4096 / (2 * math.pi)


def drive(name: str, mode: int | None = None, **kw: float) -> JointDrive:
    m = servo_model(name)
    return JointDrive(model=m, layout=servo_layout(m, mode), **kw)  # type: ignore[arg-type]


def test_pd_equivalent_hand_values() -> None:
    k, sp = pd_equivalent(1.2, 2.8, -1.0, 1.0)
    assert k == pytest.approx(4.0)  # eq 6.26
    assert sp == pytest.approx(0.4)  # eq 6.28: (1.2 x -1 + 2.8 x 1) / 4


def test_gravity_compensated_setpoint() -> None:
    # v = 0.5, T = 4, gravity 0.4 N.m: kH = (4 x 1.5 - 0.4) / 2 = 2.8, set point v - tau/K
    kl, kh, k, sp = equilibrium_setpoint(0.5, 4.0, -1.0, 1.0, 0.4)
    assert (kl, kh, k) == pytest.approx((1.2, 2.8, 4.0))
    assert sp == pytest.approx(0.5 - 0.4 / 4.0)
    # at the set point the spring balances gravity exactly at v
    assert k * (sp - 0.5) + 0.4 == pytest.approx(0.0)


def test_x_p_gain_model_hand_values() -> None:
    # 4.1 N.m x (P/128) / 885 per pulse, 651.9 pulses/rad: 0.02359 N.m/rad per unit of P
    per = 4.1 / 128 / 885 * PULSES_PER_RAD
    assert x_stiffness_nm_per_rad(800, XM, 12.0) == pytest.approx(800 * per)
    assert x_stiffness_nm_per_rad(800, XM, 12.0) == pytest.approx(18.87, abs=0.01)
    # PWM mode scales with the supply; current-based position mode does not
    assert x_stiffness_nm_per_rad(800, XM, 11.1) == pytest.approx(800 * per * 11.1 / 12)
    assert x_stiffness_nm_per_rad(800, XM, 11.1, mode=MODE_CURRENT_BASED_POSITION) == \
        pytest.approx(800 * per)


def test_x_registers_hand_values() -> None:
    d3 = drive("XM430-W350", MODE_POSITION)
    d5 = drive("XM430-W350", MODE_CURRENT_BASED_POSITION)
    regs = map_to_registers([[0.5, 0.5]], [[18.875, 4.0]], [[0.4, 0.4]], [d3, d5],
                            [-1.0, -1.0], [1.0, 1.0], external_torque_nm=[[0.0, 0.4]])
    per = 4.1 / 128 / 885 * PULSES_PER_RAD
    assert regs.p_gain[0, 0] == round(18.875 / per) == 800
    assert regs.p_gain[0, 1] == round(4.0 / per) == 170
    assert regs.goal[0, 0] == round(2048 + 0.5 * PULSES_PER_RAD) == 2374
    assert regs.goal[0, 1] == round(2048 + (0.5 - 0.4 / 4.0) * PULSES_PER_RAD) == 2309
    # kd 0.4: below the back-EMF damping of PWM mode (4.1 / 4.817 = 0.851): D = 0;
    # current mode compensates back-EMF: D = 0.4 / (4.1/16/885 x 1e-3 x 651.9)
    assert regs.d_gain[0, 0] == 0
    assert regs.d_gain[0, 1] == round(0.4 / (4.1 / 16 / 885 * 1e-3 * PULSES_PER_RAD)) == 2119
    # effort: |tau| + K x 0.35 rad -> Goal Current units of 2.69 mA (k_t = 4.1/2.3 N.m/A)
    amps = (0.4 + 4.0 * 0.35) / (4.1 / 2.3)
    assert regs.effort[0, 1] == round(amps / 2.69e-3)
    assert regs.effort_nm[0, 1] == pytest.approx(1.8)
    assert regs.achieved_nm_per_rad[0, 0] == pytest.approx(800 * per)


def test_direction_and_zero_offset() -> None:
    d = JointDrive(model=XM, layout=servo_layout(XM), direction=-1, zero_offset_rad=0.1)
    regs = map_to_registers([[0.4]], [[4.0]], [[0.1]], [d], [-1.0], [1.0])
    assert regs.goal[0, 0] == round(2048 + (-0.4 + 0.1) * PULSES_PER_RAD)


def test_clamps_reported() -> None:
    d = drive("XL330-M288")
    regs = map_to_registers([[0.0, 0.0]], [[1000.0, 0.5]], [[0.0, 0.0]], [d, d],
                            [-1.0, -1.0], [1.0, 1.0])
    assert regs.clamps[0, 0] & CLAMP_P_HIGH and regs.p_gain[0, 0] == 16383
    assert regs.clamps[0, 0] & CLAMP_EFFORT
    assert regs.clamps[0, 1] == 0


def test_calibration_scale() -> None:
    plain = map_to_registers([[0.0]], [[10.0]], [[0.0]], [drive("XM430-W350")], [-1.0], [1.0])
    scaled = map_to_registers([[0.0]], [[10.0]], [[0.0]],
                              [drive("XM430-W350", stiffness_scale=0.5)], [-1.0], [1.0])
    assert scaled.p_gain[0, 0] == pytest.approx(2 * plain.p_gain[0, 0], abs=1)


def test_ax_slope_steps_round_down() -> None:
    assert [ax_slope_step(v) for v in (0, 1, 3, 4, 7, 8, 31, 32, 63, 64, 127, 128, 254)] == \
        [2, 2, 2, 4, 4, 8, 16, 32, 32, 64, 64, 128, 128]
    assert all(ax_slope_step(s) == s for s in AX_SLOPE_STEPS)


def test_ax_registers_hand_values() -> None:
    ax = servo_model("AX-12A")
    d = drive("AX-12A")
    rpp = math.radians(300) / 1024
    # K = 9 N.m/rad: effort |0| + 9 x 0.35 > 1.5 N.m, so Torque Limit 1023 and
    # span = (1 - 32/1023) x 1.5 / (9 x rpp) = 31.6 pulses -> the step 32
    regs = map_to_registers([[0.0]], [[9.0]], [[0.0]], [d], [-1.0], [1.0])
    assert regs.p_gain[0, 0] == 32 and regs.effort[0, 0] == 1023
    assert regs.achieved_nm_per_rad[0, 0] == pytest.approx((1 - 32 / 1023) * 1.5 / (32 * rpp))
    assert regs.achieved_nm_per_rad[0, 0] == pytest.approx(ax_stiffness_nm_per_rad(
        32, ax, 12.0, 1.0, 32 / 1023))
    # K = 3: effort 1.05 N.m -> Torque Limit 716; span 65.4 -> the step 64
    regs = map_to_registers([[0.0]], [[3.0]], [[0.0]], [d], [-1.0], [1.0])
    assert regs.effort[0, 0] == round(1.05 / 1.5 * 1023) == 716
    assert regs.p_gain[0, 0] == 64
    # K = 4.2: span 0.7 x 1.5 / ... lands between steps: flagged when > 25 % off
    ks = np.linspace(1, 20, 40)
    regs = map_to_registers(np.zeros((40, 1)), ks[:, None], np.zeros((40, 1)), [d], [-1.0],
                            [1.0])
    assert set(regs.p_gain[:, 0]) <= set(AX_SLOPE_STEPS)
    off = np.abs(regs.achieved_nm_per_rad[:, 0] / ks - 1)
    assert np.all((off > 0.25) == ((regs.clamps[:, 0] & CLAMP_SLOPE) > 0))


def test_mx_p1_registers() -> None:
    mx = servo_model("MX-28")
    d = drive("MX-28")
    regs = map_to_registers([[0.0]], [[15.0]], [[0.0]], [d], [-1.0], [1.0])
    per = 2.5 / 8 / 426.7 / mx.rad_per_pulse  # N.m/rad per unit of P at 12 V
    assert regs.p_gain[0, 0] == round(15.0 / per)
    # ROBOTIS's equivalence: MX P 32 ~ AX slope 32 (same output span in angle)
    assert 32 * per / 2.5 == pytest.approx(1 / (1024 / 32 * math.radians(300) / 1024), rel=0.02)
