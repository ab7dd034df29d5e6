"""The control-table rows of every supported Dynamixel model (ROBOTIS e-Manual pages).

One :class:`~aer_robot.hardware.dynamixel.control_table.ServoModel` per model, built from the
e-Manual's tables; :data:`MODELS` by name, :data:`MODELS_BY_NUMBER` by the model number a
ping returns, :func:`servo_model` (aliases, did-you-mean) and :func:`model_by_number`.
The models, their pages and the source of the motor and thermal figures: docs/hardware.md.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Final

from aer_robot.hardware.dynamixel.control_table import (
    RPM_TO_RAD_S,
    TWO_PI,
    Access,
    Area,
    Family,
    IndirectBank,
    MotorSpec,
    Reg,
    Register,
    ServoModel,
    ThermalSpec,
)
from aer_robot.hardware.dynamixel.errors import ControlTableError, did_you_mean

# ---------------------------------------------------------------------------------------
# Table builders
# ---------------------------------------------------------------------------------------

_R, _RW = Access.R, Access.RW
_EE, _RAM = Area.EEPROM, Area.RAM
_PULSE_RAD: Final = TWO_PI / 4096.0
_X_BAUD: Final[Mapping[int, int]] = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000,
                                     4: 2_000_000, 5: 3_000_000, 6: 4_000_000, 7: 4_500_000}
_X330_BAUD: Final[Mapping[int, int]] = {k: v for k, v in _X_BAUD.items() if k <= 6}


def _p1_baud(extra: Mapping[int, int]) -> dict[int, int]:
    """Protocol 1 baud values: bps = 2,000,000 / (value + 1) (e-Manual), plus extras."""
    table = {v: round(2_000_000 / (v + 1)) for v in range(0, 250)}
    table.update(extra)
    return table


def _indirect_registers(bank: IndirectBank, source: str) -> list[Register]:
    regs = []
    for k in range(bank.count):
        n = bank.first + k
        regs.append(Register(f"indirect_address_{n}", bank.address_start + 2 * k, 2, _RW, _RAM,
                             default=bank.data_start + k, lo=bank.target_lo,
                             hi=bank.target_hi, source=source))
    for k in range(bank.count):
        n = bank.first + k
        regs.append(Register(f"indirect_data_{n}", bank.data_start + k, 1, _RW, _RAM,
                             default=0, source=source))
    return regs


def _x_table(
    *, source: str, model_number: int, baud_max: int, drive_mode_max: int,
    temperature_limit: int, max_voltage: tuple[int, int, int], min_voltage: tuple[int, int, int],
    current_limit: int | None, current_unit: str, current_scale: float,
    velocity_limit: tuple[int, int], velocity_i: int, velocity_p: int, position_d: int,
    position_i: int, position_p: int, shutdown: int, pwm_slope: bool, protocol_hi: int,
    indirect: tuple[IndirectBank, ...], load_instead_of_current: bool,
    startup_config: bool = True, backup_ready: bool = True,
    acceleration_limit: int | None = None, external_ports: bool = False,
) -> list[Register]:
    """The X-series (and MX(2.0)) control table of ``_includes/en/dxl/control_table_x.md``.

    The pages differ in a few rows: Startup Configuration (60) and Backup Ready (147) are on
    the newer pages only, Acceleration Limit (40) on the MX(2.0) and older X430 pages, the
    External Ports (56-58, 152-156) on the X540 pages."""
    rad_s = 0.229 * RPM_TO_RAD_S
    s = source
    regs = [
        Register(Reg.MODEL_NUMBER, 0, 2, _R, _EE, default=model_number, source=s),
        Register(Reg.MODEL_INFORMATION, 2, 4, _R, _EE, default=0, source=s),
        Register(Reg.FIRMWARE_VERSION, 6, 1, _R, _EE, default=None, source=s),
        Register(Reg.ID, 7, 1, _RW, _EE, default=1, lo=0, hi=252, source=s),
        Register(Reg.BAUD_RATE, 8, 1, _RW, _EE, default=1, lo=0, hi=baud_max, source=s),
        Register(Reg.RETURN_DELAY_TIME, 9, 1, _RW, _EE, default=250, lo=0, hi=254,
                 unit="2 us", scale=2e-6, source=s),
        Register(Reg.DRIVE_MODE, 10, 1, _RW, _EE, default=0, lo=0, hi=drive_mode_max, source=s),
        Register(Reg.OPERATING_MODE, 11, 1, _RW, _EE, default=3, lo=0, hi=16, source=s),
        Register(Reg.SECONDARY_ID, 12, 1, _RW, _EE, default=255, lo=0, hi=255, source=s),
        Register(Reg.PROTOCOL_TYPE, 13, 1, _RW, _EE, default=2, lo=1, hi=protocol_hi, source=s),
        Register(Reg.HOMING_OFFSET, 20, 4, _RW, _EE, default=0, lo=-1_044_479, hi=1_044_479,
                 unit="pulse", scale=_PULSE_RAD, signed=True, source=s),
        Register(Reg.MOVING_THRESHOLD, 24, 4, _RW, _EE, default=10, lo=0, hi=1023,
                 unit="0.229 rpm", scale=rad_s, source=s),
        Register(Reg.TEMPERATURE_LIMIT, 31, 1, _RW, _EE, default=temperature_limit, lo=0,
                 hi=100, unit="degC", scale=1.0, source=s),
        Register(Reg.MAX_VOLTAGE_LIMIT, 32, 2, _RW, _EE, default=max_voltage[0],
                 lo=max_voltage[1], hi=max_voltage[2], unit="0.1 V", scale=0.1, source=s),
        Register(Reg.MIN_VOLTAGE_LIMIT, 34, 2, _RW, _EE, default=min_voltage[0],
                 lo=min_voltage[1], hi=min_voltage[2], unit="0.1 V", scale=0.1, source=s),
        Register(Reg.PWM_LIMIT, 36, 2, _RW, _EE, default=885, lo=0, hi=885, unit="0.113 %",
                 scale=1 / 885, source=s),
    ]
    if current_limit is not None:
        regs.append(Register(Reg.CURRENT_LIMIT, 38, 2, _RW, _EE, default=current_limit, lo=0,
                             hi=current_limit, unit=current_unit, scale=current_scale,
                             source=s))
    if acceleration_limit is not None:
        regs.append(Register(Reg.ACCELERATION_LIMIT, 40, 4, _RW, _EE,
                             default=acceleration_limit, lo=0, hi=acceleration_limit,
                             unit="214.577 rev/min^2", scale=214.577 * TWO_PI / 3600.0,
                             source=s))
    regs += [
        Register(Reg.VELOCITY_LIMIT, 44, 4, _RW, _EE, default=velocity_limit[0], lo=0,
                 hi=velocity_limit[1], unit="0.229 rpm", scale=rad_s, source=s),
        Register(Reg.MAX_POSITION_LIMIT, 48, 4, _RW, _EE, default=4095, lo=0, hi=4095,
                 unit="pulse", scale=_PULSE_RAD, source=s),
        Register(Reg.MIN_POSITION_LIMIT, 52, 4, _RW, _EE, default=0, lo=0, hi=4095,
                 unit="pulse", scale=_PULSE_RAD, source=s),
    ]
    if external_ports:
        regs += [Register(f"external_port_mode_{k + 1}", 56 + k, 1, _RW, _EE, default=3,
                          lo=0, hi=3, source=s) for k in range(3)]
    if startup_config:
        regs.append(Register(Reg.STARTUP_CONFIGURATION, 60, 1, _RW, _EE, default=0, lo=0,
                             hi=3, source=s))
    if pwm_slope:
        regs.append(Register(Reg.PWM_SLOPE, 62, 1, _RW, _EE, default=140, lo=1, hi=255,
                             unit="1.977 mV/ms", source=s))
    regs += [
        Register(Reg.SHUTDOWN, 63, 1, _RW, _EE, default=shutdown, lo=0, hi=255, source=s),
        Register(Reg.TORQUE_ENABLE, 64, 1, _RW, _RAM, default=0, lo=0, hi=1, source=s),
        Register(Reg.LED, 65, 1, _RW, _RAM, default=0, lo=0, hi=1, source=s),
        Register(Reg.STATUS_RETURN_LEVEL, 68, 1, _RW, _RAM, default=2, lo=0, hi=2, source=s),
        Register(Reg.REGISTERED_INSTRUCTION, 69, 1, _R, _RAM, default=0, source=s),
        Register(Reg.HARDWARE_ERROR_STATUS, 70, 1, _R, _RAM, default=0, source=s),
        Register(Reg.VELOCITY_I_GAIN, 76, 2, _RW, _RAM, default=velocity_i, lo=0, hi=16383,
                 source=s),
        Register(Reg.VELOCITY_P_GAIN, 78, 2, _RW, _RAM, default=velocity_p, lo=0, hi=16383,
                 source=s),
        Register(Reg.POSITION_D_GAIN, 80, 2, _RW, _RAM, default=position_d, lo=0, hi=16383,
                 source=s),
        Register(Reg.POSITION_I_GAIN, 82, 2, _RW, _RAM, default=position_i, lo=0, hi=16383,
                 source=s),
        Register(Reg.POSITION_P_GAIN, 84, 2, _RW, _RAM, default=position_p, lo=0, hi=16383,
                 source=s),
        Register(Reg.FEEDFORWARD_2ND_GAIN, 88, 2, _RW, _RAM, default=0, lo=0, hi=16383,
                 source=s),
        Register(Reg.FEEDFORWARD_1ST_GAIN, 90, 2, _RW, _RAM, default=0, lo=0, hi=16383,
                 source=s),
        Register(Reg.BUS_WATCHDOG, 98, 1, _RW, _RAM, default=0, lo=-1, hi=127, unit="20 ms",
                 scale=0.02, signed=True, source=s),
        Register(Reg.GOAL_PWM, 100, 2, _RW, _RAM, default=None, lo=-885, hi=885,
                 unit="0.113 %", scale=1 / 885, signed=True, limit_lo="-pwm_limit",
                 limit_hi="pwm_limit", source=s),
    ]
    if current_limit is not None:
        regs.append(Register(Reg.GOAL_CURRENT, 102, 2, _RW, _RAM, default=None,
                             lo=-current_limit, hi=current_limit, unit=current_unit,
                             scale=current_scale, signed=True, limit_lo="-current_limit",
                             limit_hi="current_limit", source=s))
    regs += [
        Register(Reg.GOAL_VELOCITY, 104, 4, _RW, _RAM, default=0, lo=-velocity_limit[1],
                 hi=velocity_limit[1], unit="0.229 rpm", scale=rad_s, signed=True,
                 limit_lo="-velocity_limit", limit_hi="velocity_limit", source=s),
        Register(Reg.PROFILE_ACCELERATION, 108, 4, _RW, _RAM, default=0, lo=0, hi=32767,
                 unit="214.577 rev/min^2", scale=214.577 * TWO_PI / 3600.0, source=s),
        Register(Reg.PROFILE_VELOCITY, 112, 4, _RW, _RAM, default=0, lo=0, hi=32767,
                 unit="0.229 rpm", scale=rad_s, source=s),
        Register(Reg.GOAL_POSITION, 116, 4, _RW, _RAM, default=None, lo=-1_048_575,
                 hi=1_048_575, unit="pulse", scale=_PULSE_RAD, signed=True,
                 limit_lo="min_position_limit", limit_hi="max_position_limit", source=s),
        Register(Reg.REALTIME_TICK, 120, 2, _R, _RAM, default=None, unit="ms", scale=1e-3,
                 source=s),
        Register(Reg.MOVING, 122, 1, _R, _RAM, default=0, source=s),
        Register(Reg.MOVING_STATUS, 123, 1, _R, _RAM, default=0, source=s),
        Register(Reg.PRESENT_PWM, 124, 2, _R, _RAM, default=None, unit="0.113 %",
                 scale=1 / 885, signed=True, source=s),
    ]
    if load_instead_of_current:
        regs.append(Register(Reg.PRESENT_LOAD, 126, 2, _R, _RAM, default=None, lo=-1000,
                             hi=1000, unit="0.1 %", scale=0.001, signed=True, source=s))
    else:
        regs.append(Register(Reg.PRESENT_CURRENT, 126, 2, _R, _RAM, default=None,
                             unit=current_unit, scale=current_scale, signed=True, source=s))
    regs += [
        Register(Reg.PRESENT_VELOCITY, 128, 4, _R, _RAM, default=None, unit="0.229 rpm",
                 scale=rad_s, signed=True, source=s),
        Register(Reg.PRESENT_POSITION, 132, 4, _R, _RAM, default=None, unit="pulse",
                 scale=_PULSE_RAD, signed=True, source=s),
        Register(Reg.VELOCITY_TRAJECTORY, 136, 4, _R, _RAM, default=None, unit="0.229 rpm",
                 scale=rad_s, signed=True, source=s),
        Register(Reg.POSITION_TRAJECTORY, 140, 4, _R, _RAM, default=None, unit="pulse",
                 scale=_PULSE_RAD, signed=True, source=s),
        Register(Reg.PRESENT_INPUT_VOLTAGE, 144, 2, _R, _RAM, default=None, unit="0.1 V",
                 scale=0.1, source=s),
        Register(Reg.PRESENT_TEMPERATURE, 146, 1, _R, _RAM, default=None, unit="degC",
                 scale=1.0, source=s),
    ]
    if backup_ready:
        regs.append(Register(Reg.BACKUP_READY, 147, 1, _R, _RAM, default=0, source=s))
    if external_ports:
        regs += [Register(f"external_port_data_{k + 1}", 152 + 2 * k, 2, _RW, _RAM,
                          default=0, source=s) for k in range(3)]
    for bank in indirect:
        regs += _indirect_registers(bank, s)
    return regs


def _x430_indirect() -> tuple[IndirectBank, ...]:
    return (IndirectBank(1, 28, 168, 224, 64, 661),
            IndirectBank(29, 28, 578, 634, 64, 661, protocol2_only=True))


def _x330_indirect() -> tuple[IndirectBank, ...]:
    return (IndirectBank(1, 20, 168, 208, 64, 227),)


def _p1_table(*, source: str, model_number: int, position_hi: int, baud_default: int,
              temperature_limit: int, voltage: tuple[int, int, int, int],
              ax: bool, max_torque: int = 1023, dual_drive_mode: bool = False,
              current_sensing: bool = False) -> list[Register]:
    """Protocol 1 tables of the MX-28 and AX-12A pages (EEPROM 0-23, RAM 24-).

    ``dual_drive_mode``: Drive Mode (10) of the MX-106 page; ``current_sensing``: the
    MX-64 / MX-106 rows Realtime Tick (50), Current (68, 4.5 mA from 2048), Torque Ctrl
    Mode Enable (70) and Goal Torque (71, 4.5 mA, bit 10 = CW)."""
    s = source
    pos_scale = (TWO_PI / 4096.0) if not ax else math.radians(300.0) / 1024.0
    speed_rpm = 0.111 if ax else 0.114
    regs = [
        Register(Reg.MODEL_NUMBER, 0, 2, _R, _EE, default=model_number, source=s),
        Register(Reg.FIRMWARE_VERSION, 2, 1, _R, _EE, default=None, source=s),
        Register(Reg.ID, 3, 1, _RW, _EE, default=1, lo=0, hi=253, source=s),
        Register(Reg.BAUD_RATE, 4, 1, _RW, _EE, default=baud_default, lo=0, hi=254, source=s),
        Register(Reg.RETURN_DELAY_TIME, 5, 1, _RW, _EE, default=250, lo=0, hi=254,
                 unit="2 us", scale=2e-6, source=s),
        Register(Reg.CW_ANGLE_LIMIT, 6, 2, _RW, _EE, default=0, lo=0, hi=position_hi,
                 unit="pulse", scale=pos_scale, source=s),
        Register(Reg.CCW_ANGLE_LIMIT, 8, 2, _RW, _EE, default=position_hi, lo=0,
                 hi=position_hi, unit="pulse", scale=pos_scale, source=s),
    ]
    if dual_drive_mode:
        regs.append(Register(Reg.DRIVE_MODE, 10, 1, _RW, _EE, default=0, lo=0, hi=3,
                             source=s))
    regs += [
        Register(Reg.TEMPERATURE_LIMIT, 11, 1, _RW, _EE, default=temperature_limit, lo=0,
                 hi=99, unit="degC", scale=1.0, source=s),
        Register(Reg.MIN_VOLTAGE_LIMIT, 12, 1, _RW, _EE, default=voltage[0], lo=voltage[2],
                 hi=voltage[3], unit="0.1 V", scale=0.1, source=s),
        Register(Reg.MAX_VOLTAGE_LIMIT, 13, 1, _RW, _EE, default=voltage[1], lo=voltage[2],
                 hi=voltage[3], unit="0.1 V", scale=0.1, source=s),
        Register(Reg.MAX_TORQUE, 14, 2, _RW, _EE, default=max_torque, lo=0, hi=1023,
                 unit="0.1 %", scale=1 / 1023, source=s),
        Register(Reg.STATUS_RETURN_LEVEL, 16, 1, _RW, _EE, default=2, lo=0, hi=2, source=s),
        Register(Reg.ALARM_LED, 17, 1, _RW, _EE, default=36, lo=0, hi=127, source=s),
        Register(Reg.SHUTDOWN, 18, 1, _RW, _EE, default=36, lo=0, hi=127, source=s),
    ]
    if not ax:
        regs += [
            Register(Reg.MULTI_TURN_OFFSET, 20, 2, _RW, _EE, default=0, lo=-24576, hi=24576,
                     unit="pulse", scale=pos_scale, signed=True, source=s),
            Register(Reg.RESOLUTION_DIVIDER, 22, 1, _RW, _EE, default=1, lo=1, hi=4, source=s),
        ]
    regs += [
        Register(Reg.TORQUE_ENABLE, 24, 1, _RW, _RAM, default=0, lo=0, hi=1, source=s),
        Register(Reg.LED, 25, 1, _RW, _RAM, default=0, lo=0, hi=1, source=s),
    ]
    if ax:
        regs += [
            Register(Reg.CW_COMPLIANCE_MARGIN, 26, 1, _RW, _RAM, default=1, lo=0, hi=255,
                     unit="pulse", scale=pos_scale, source=s),
            Register(Reg.CCW_COMPLIANCE_MARGIN, 27, 1, _RW, _RAM, default=1, lo=0, hi=255,
                     unit="pulse", scale=pos_scale, source=s),
            Register(Reg.CW_COMPLIANCE_SLOPE, 28, 1, _RW, _RAM, default=32, lo=0, hi=254,
                     unit="pulse", scale=pos_scale, source=s),
            Register(Reg.CCW_COMPLIANCE_SLOPE, 29, 1, _RW, _RAM, default=32, lo=0, hi=254,
                     unit="pulse", scale=pos_scale, source=s),
        ]
    else:
        regs += [
            Register(Reg.D_GAIN, 26, 1, _RW, _RAM, default=0, lo=0, hi=254, source=s),
            Register(Reg.I_GAIN, 27, 1, _RW, _RAM, default=0, lo=0, hi=254, source=s),
            Register(Reg.P_GAIN, 28, 1, _RW, _RAM, default=32, lo=0, hi=254, source=s),
        ]
    regs += [
        Register(Reg.GOAL_POSITION, 30, 2, _RW, _RAM, default=None, lo=0, hi=position_hi,
                 unit="pulse", scale=pos_scale, limit_lo="cw_angle_limit",
                 limit_hi="ccw_angle_limit", source=s),
        Register(Reg.MOVING_SPEED, 32, 2, _RW, _RAM, default=0, lo=0, hi=2047,
                 unit=f"{speed_rpm} rpm", scale=speed_rpm * RPM_TO_RAD_S, source=s),
        Register(Reg.TORQUE_LIMIT, 34, 2, _RW, _RAM, default=None, lo=0, hi=1023,
                 unit="0.1 %", scale=1 / 1023, source=s),
        Register(Reg.PRESENT_POSITION, 36, 2, _R, _RAM, default=None, unit="pulse",
                 scale=pos_scale, source=s),
        Register(Reg.PRESENT_SPEED, 38, 2, _R, _RAM, default=None,
                 unit=f"{speed_rpm} rpm, bit 10 = CW", scale=speed_rpm * RPM_TO_RAD_S,
                 source=s),
        Register(Reg.PRESENT_LOAD, 40, 2, _R, _RAM, default=None, unit="0.1 %, bit 10 = CW",
                 scale=0.001, source=s),
        Register(Reg.PRESENT_VOLTAGE, 42, 1, _R, _RAM, default=None, unit="0.1 V", scale=0.1,
                 source=s),
        Register(Reg.PRESENT_TEMPERATURE, 43, 1, _R, _RAM, default=None, unit="degC",
                 scale=1.0, source=s),
        Register(Reg.REGISTERED, 44, 1, _R, _RAM, default=0, source=s),
        Register(Reg.MOVING, 46, 1, _R, _RAM, default=0, source=s),
        Register(Reg.LOCK, 47, 1, _RW, _RAM, default=0, lo=0, hi=1, source=s),
        Register(Reg.PUNCH, 48, 2, _RW, _RAM, default=32 if ax else 0, lo=0, hi=1023,
                 unit="0.1 %", scale=1 / 1023, source=s),
    ]
    if current_sensing:
        regs += [
            Register(Reg.REALTIME_TICK, 50, 2, _R, _RAM, default=0, unit="ms", scale=1e-3,
                     source=s),
            Register(Reg.CURRENT, 68, 2, _RW, _RAM, default=0, unit="4.5 mA from 2048",
                     scale=4.5e-3, source=s),
            Register(Reg.TORQUE_CTRL_MODE_ENABLE, 70, 1, _RW, _RAM, default=0, lo=0, hi=1,
                     source=s),
            Register(Reg.GOAL_TORQUE, 71, 2, _RW, _RAM, default=0, lo=0, hi=2047,
                     unit="4.5 mA, bit 10 = CW", scale=4.5e-3, source=s),
        ]
    if not ax:
        regs.append(Register(Reg.GOAL_ACCELERATION, 73, 1, _RW, _RAM, default=0, lo=0, hi=254,
                             unit="8.583 deg/s^2", scale=math.radians(8.583), source=s))
    return regs


def _xl320_table(source: str) -> list[Register]:
    """The XL-320 table (Protocol 2 firmware, its own small layout: EEPROM 0-18, RAM 24-52;
    PID gains like MX on Protocol 1, Control Mode instead of the wheel-mode angle limits, no
    Bus Watchdog, no Lock, no indirect addressing)."""
    s = source
    pos_scale = math.radians(300.0) / 1024.0
    speed = 0.111 * RPM_TO_RAD_S
    return [
        Register(Reg.MODEL_NUMBER, 0, 2, _R, _EE, default=350, source=s),
        Register(Reg.FIRMWARE_VERSION, 2, 1, _R, _EE, default=None, source=s),
        Register(Reg.ID, 3, 1, _RW, _EE, default=1, lo=0, hi=252, source=s),
        Register(Reg.BAUD_RATE, 4, 1, _RW, _EE, default=3, lo=0, hi=3, source=s),
        Register(Reg.RETURN_DELAY_TIME, 5, 1, _RW, _EE, default=250, lo=0, hi=254,
                 unit="2 us", scale=2e-6, source=s),
        Register(Reg.CW_ANGLE_LIMIT, 6, 2, _RW, _EE, default=0, lo=0, hi=1023, unit="pulse",
                 scale=pos_scale, source=s),
        Register(Reg.CCW_ANGLE_LIMIT, 8, 2, _RW, _EE, default=1023, lo=0, hi=1023,
                 unit="pulse", scale=pos_scale, source=s),
        Register(Reg.CONTROL_MODE, 11, 1, _RW, _EE, default=2, lo=1, hi=2, source=s),
        Register(Reg.TEMPERATURE_LIMIT, 12, 1, _RW, _EE, default=65, lo=0, hi=150,
                 unit="degC", scale=1.0, source=s),
        Register(Reg.MIN_VOLTAGE_LIMIT, 13, 1, _RW, _EE, default=60, lo=50, hi=250,
                 unit="0.1 V", scale=0.1, source=s),
        Register(Reg.MAX_VOLTAGE_LIMIT, 14, 1, _RW, _EE, default=90, lo=50, hi=250,
                 unit="0.1 V", scale=0.1, source=s),
        Register(Reg.MAX_TORQUE, 15, 2, _RW, _EE, default=1023, lo=0, hi=1023,
                 unit="0.1 %", scale=1 / 1023, source=s),
        Register(Reg.STATUS_RETURN_LEVEL, 17, 1, _RW, _EE, default=2, lo=0, hi=2, source=s),
        Register(Reg.SHUTDOWN, 18, 1, _RW, _EE, default=3, lo=0, hi=7, source=s),
        Register(Reg.TORQUE_ENABLE, 24, 1, _RW, _RAM, default=0, lo=0, hi=1, source=s),
        Register(Reg.LED, 25, 1, _RW, _RAM, default=0, lo=0, hi=7, source=s),
        Register(Reg.D_GAIN, 27, 1, _RW, _RAM, default=0, lo=0, hi=254, source=s),
        Register(Reg.I_GAIN, 28, 1, _RW, _RAM, default=0, lo=0, hi=254, source=s),
        Register(Reg.P_GAIN, 29, 1, _RW, _RAM, default=32, lo=0, hi=254, source=s),
        Register(Reg.GOAL_POSITION, 30, 2, _RW, _RAM, default=None, lo=0, hi=1023,
                 unit="pulse", scale=pos_scale, limit_lo="cw_angle_limit",
                 limit_hi="ccw_angle_limit", source=s),
        Register(Reg.MOVING_SPEED, 32, 2, _RW, _RAM, default=None, lo=0, hi=2047,
                 unit="0.111 rpm", scale=speed, source=s),
        Register(Reg.TORQUE_LIMIT, 35, 2, _RW, _RAM, default=None, lo=0, hi=1023,
                 unit="0.1 %", scale=1 / 1023, source=s),
        Register(Reg.PRESENT_POSITION, 37, 2, _R, _RAM, default=None, unit="pulse",
                 scale=pos_scale, source=s),
        Register(Reg.PRESENT_SPEED, 39, 2, _R, _RAM, default=None,
                 unit="0.111 rpm, bit 10 = CW", scale=speed, source=s),
        Register(Reg.PRESENT_LOAD, 41, 2, _R, _RAM, default=None, unit="0.1 %, bit 10 = CW",
                 scale=0.001, source=s),
        Register(Reg.PRESENT_VOLTAGE, 45, 1, _R, _RAM, default=None, unit="0.1 V", scale=0.1,
                 source=s),
        Register(Reg.PRESENT_TEMPERATURE, 46, 1, _R, _RAM, default=None, unit="degC",
                 scale=1.0, source=s),
        Register(Reg.REGISTERED_INSTRUCTION, 47, 1, _R, _RAM, default=0, source=s),
        Register(Reg.MOVING, 49, 1, _R, _RAM, default=0, source=s),
        Register(Reg.HARDWARE_ERROR_STATUS, 50, 1, _R, _RAM, default=0, source=s),
        Register(Reg.PUNCH, 51, 2, _RW, _RAM, default=32, lo=0, hi=1023, unit="0.1 %",
                 scale=1 / 1023, source=s),
    ]


def _thermal_for(motor: MotorSpec, limit_c: float, tau_s: float) -> ThermalSpec:
    """R_th such that a sustained stall settles at twice the rise to the limit [model]."""
    stall_power_w = motor.stall_current_a ** 2 * motor.resistance_ohm
    return ThermalSpec(2.0 * (limit_c - 25.0) / stall_power_w, tau_s)


_EM = "ROBOTIS-GIT/emanual "


def _build_models() -> dict[str, ServoModel]:
    out: dict[str, ServoModel] = {}

    xm_motor = MotorSpec(4.1, 2.3, 46.0 * RPM_TO_RAD_S, 12.0, 353.5)
    src = _EM + "docs/en/dxl/x/xm430-w350.md"
    out["XM430-W350"] = ServoModel(
        name="XM430-W350", model_number=1020, protocol=2, family=Family.X,
        registers=tuple(_x_table(
            source=src, model_number=1020, baud_max=7, drive_mode_max=5, temperature_limit=80,
            max_voltage=(160, 95, 160), min_voltage=(95, 95, 160), current_limit=1193,
            current_unit="2.69 mA", current_scale=2.69e-3, velocity_limit=(200, 1023),
            velocity_i=1920, velocity_p=100, position_d=0, position_i=0, position_p=800,
            shutdown=52, pwm_slope=False, protocol_hi=2, indirect=_x430_indirect(),
            load_instead_of_current=False)),
        table_size=662, firmware_version=48, motor=xm_motor,
        thermal=_thermal_for(xm_motor, 80, 120.0), baud_table=_X_BAUD, pulses_per_rev=4096,
        center_pulse=2048, velocity_unit_rpm=0.229, current_unit_a=2.69e-3,
        operating_modes=(0, 1, 3, 4, 5, 16), indirect=_x430_indirect(),
        fast_read_min_firmware=45, reset_voltage_v=6.0, source=src)

    xl_motor = MotorSpec(1.5, 1.4, 61.0 * RPM_TO_RAD_S, 12.0, 258.5)
    src = _EM + "docs/en/dxl/x/xl430-w250.md"
    out["XL430-W250"] = ServoModel(
        name="XL430-W250", model_number=1060, protocol=2, family=Family.X,
        registers=tuple(_x_table(
            source=src, model_number=1060, baud_max=7, drive_mode_max=13, temperature_limit=72,
            max_voltage=(140, 60, 140), min_voltage=(60, 60, 140), current_limit=None,
            current_unit="", current_scale=0.0, velocity_limit=(265, 1023), velocity_i=1000,
            velocity_p=100, position_d=4000, position_i=0, position_p=640, shutdown=52,
            pwm_slope=False, protocol_hi=2, indirect=_x430_indirect(),
            load_instead_of_current=True)),
        table_size=662, firmware_version=48, motor=xl_motor,
        thermal=_thermal_for(xl_motor, 72, 120.0), baud_table=_X_BAUD, pulses_per_rev=4096,
        center_pulse=2048, velocity_unit_rpm=0.229, current_unit_a=None,
        operating_modes=(1, 3, 4, 16), indirect=_x430_indirect(), fast_read_min_firmware=45,
        reset_voltage_v=5.0, source=src)

    for name, number, cur_lim, vel_lim, gains, shutdown, motor, page in (
        ("XL330-M288", 1200, 1750, 445, (1600, 180, 0, 0, 400), 53,
         MotorSpec(0.52, 1.47, 103.0 * RPM_TO_RAD_S, 5.0, 288.4,
                   source="ROBOTIS e-Manual docs/en/dxl/x/xl330-m288 (docs/robots.md)"),
         "xl330-m288"),
        ("XC330-M288", 1240, 2352, 350, (1600, 50, 500, 0, 1100), 52,
         MotorSpec(0.93, 1.8, 81.0 * RPM_TO_RAD_S, 5.0, 288.4,
                   source="[unverified: figures of the XC330-M288 spec sheet as recalled]"),
         "xc330-m288"),
    ):
        src = _EM + f"docs/en/dxl/x/{page}.md"
        out[name] = ServoModel(
            name=name, model_number=number, protocol=2, family=Family.X,
            registers=tuple(_x_table(
                source=src, model_number=number, baud_max=6, drive_mode_max=5,
                temperature_limit=70, max_voltage=(70, 31, 70), min_voltage=(35, 31, 70),
                current_limit=cur_lim, current_unit="1 mA", current_scale=1e-3,
                velocity_limit=(vel_lim, 2047), velocity_i=gains[0], velocity_p=gains[1],
                position_d=gains[2], position_i=gains[3], position_p=gains[4],
                shutdown=shutdown, pwm_slope=True, protocol_hi=22, indirect=_x330_indirect(),
                load_instead_of_current=False)),
            table_size=228, firmware_version=50, motor=motor,
            thermal=_thermal_for(motor, 70, 60.0), baud_table=_X330_BAUD,
            pulses_per_rev=4096, center_pulse=2048, velocity_unit_rpm=0.229,
            current_unit_a=1e-3, operating_modes=(0, 1, 3, 4, 5, 16),
            indirect=_x330_indirect(), fast_read_min_firmware=46, reset_voltage_v=3.0,
            source=src)

    mx_motor = MotorSpec(2.5, 1.4, 55.0 * RPM_TO_RAD_S, 12.0, 193.0)
    src = _EM + "docs/en/dxl/mx/mx-28-2.md"
    out["MX-28(2.0)"] = ServoModel(
        name="MX-28(2.0)", model_number=30, protocol=2, family=Family.X,
        registers=tuple(_x_table(
            source=src, model_number=30, baud_max=7, drive_mode_max=5, temperature_limit=80,
            max_voltage=(160, 95, 160), min_voltage=(95, 95, 160), current_limit=None,
            current_unit="", current_scale=0.0, velocity_limit=(230, 1023), velocity_i=1920,
            velocity_p=100, position_d=0, position_i=0, position_p=850, shutdown=52,
            pwm_slope=False, protocol_hi=2, indirect=_x430_indirect(),
            load_instead_of_current=True)),
        table_size=662, firmware_version=46, motor=mx_motor,
        thermal=_thermal_for(mx_motor, 80, 120.0), baud_table=_X_BAUD, pulses_per_rev=4096,
        center_pulse=2048, velocity_unit_rpm=0.229, current_unit_a=None,
        operating_modes=(1, 3, 4, 16), indirect=_x430_indirect(), fast_read_min_firmware=None,
        reset_voltage_v=6.0, source=src, aliases=("MX-28-2", "MX-28(2)", "MX-28-P2"))

    src = _EM + "docs/en/dxl/mx/mx-28.md"
    out["MX-28"] = ServoModel(
        name="MX-28", model_number=29, protocol=1, family=Family.MX1,
        registers=tuple(_p1_table(source=src, model_number=29, position_hi=4095,
                                  baud_default=34, temperature_limit=80,
                                  voltage=(60, 160, 50, 160), ax=False)),
        table_size=74, firmware_version=41, motor=mx_motor,
        thermal=_thermal_for(mx_motor, 80, 120.0),
        baud_table=_p1_baud({250: 2_250_000, 251: 2_500_000, 252: 3_000_000}),
        pulses_per_rev=4096, center_pulse=2048, velocity_unit_rpm=0.114, current_unit_a=None,
        operating_modes=(), eeprom_end=24, reset_voltage_v=6.0, source=src,
        aliases=("MX-28T", "MX-28AR", "MX-28-P1"))

    ax_motor = MotorSpec(1.5, 1.5, 59.0 * RPM_TO_RAD_S, 12.0, 254.0)
    src = _EM + "docs/en/dxl/ax/ax-12a.md"
    out["AX-12A"] = ServoModel(
        name="AX-12A", model_number=12, protocol=1, family=Family.AX,
        registers=tuple(_p1_table(source=src, model_number=12, position_hi=1023,
                                  baud_default=1, temperature_limit=70,
                                  voltage=(60, 140, 50, 250), ax=True)),
        table_size=50, firmware_version=24, motor=ax_motor,
        thermal=_thermal_for(ax_motor, 70, 120.0), baud_table=_p1_baud({}),
        pulses_per_rev=1024 * 360.0 / 300.0, center_pulse=512, velocity_unit_rpm=0.111,
        current_unit_a=None, operating_modes=(), eeprom_end=24, reset_voltage_v=6.0,
        source=src, aliases=("AX-12", "AX-12+", "AX-12W"))

    _add_issue12_models(out)
    return out


def _add_issue12_models(out: dict[str, ServoModel]) -> None:
    """The servos of the humanoids people bring (issue 12): X540, XH430, MX-64 / MX-106 on
    both firmwares, AX-18A and XL-320. Figures at the page's rated (bold) voltage."""
    # X series (Protocol 2): (name, number, current limit, velocity limit, P gain, motor,
    # page flags: startup configuration + backup ready, acceleration limit, external ports,
    # drive mode max)
    x_rows: tuple[tuple[str, int, int, int, int, MotorSpec, bool, int | None, bool, int],
                  ...] = (
        ("XM540-W270", 1120, 2047, 128, 800,
         MotorSpec(10.6, 4.4, 30.0 * RPM_TO_RAD_S, 12.0, 272.5), True, None, True, 5),
        ("XM540-W150", 1130, 2047, 230, 800,
         MotorSpec(7.3, 4.4, 53.0 * RPM_TO_RAD_S, 12.0, 152.3), False, None, True, 2),
        ("XH430-W350", 1000, 648, 130, 900,
         MotorSpec(3.4, 1.3, 30.0 * RPM_TO_RAD_S, 12.0, 353.5), True, None, False, 5),
        ("XH430-W210", 1010, 648, 360, 900,
         MotorSpec(2.5, 1.3, 50.0 * RPM_TO_RAD_S, 12.0, 212.6), False, 32767, False, 5),
        ("XH540-W270", 1100, 2047, 167, 800,
         MotorSpec(9.9, 4.9, 39.0 * RPM_TO_RAD_S, 12.0, 272.5), True, None, True, 5),
    )
    for name, number, cur_lim, vel_lim, p_gain, motor, newer, acc, ports, dm in x_rows:
        src = _EM + f"docs/en/dxl/x/{name.lower()}.md"
        motor = MotorSpec(motor.stall_torque_nm, motor.stall_current_a,
                          motor.no_load_speed_rad_s, motor.rated_voltage_v, motor.gear_ratio,
                          source=_EM + "_data/dxl_x_info.yml " + name.lower())
        out[name] = ServoModel(
            name=name, model_number=number, protocol=2, family=Family.X,
            registers=tuple(_x_table(
                source=src, model_number=number, baud_max=7, drive_mode_max=dm,
                temperature_limit=80, max_voltage=(160, 95, 160), min_voltage=(95, 95, 160),
                current_limit=cur_lim, current_unit="2.69 mA", current_scale=2.69e-3,
                velocity_limit=(vel_lim, 1023), velocity_i=1920, velocity_p=100,
                position_d=0, position_i=0, position_p=p_gain, shutdown=52, pwm_slope=False,
                protocol_hi=2, indirect=_x430_indirect(), load_instead_of_current=False,
                startup_config=newer, backup_ready=newer, acceleration_limit=acc,
                external_ports=ports)),
            table_size=662, firmware_version=48, motor=motor,
            thermal=_thermal_for(motor, 80, 120.0), baud_table=_X_BAUD, pulses_per_rev=4096,
            center_pulse=2048, velocity_unit_rpm=0.229, current_unit_a=2.69e-3,
            operating_modes=(0, 1, 3, 4, 5, 16), indirect=_x430_indirect(),
            fast_read_min_firmware=45, reset_voltage_v=6.0, source=src,
            aliases=(name + "-T", name + "-R"))

    # MX-64 / MX-106: Protocol 2 firmware ("(2.0)" pages) and Protocol 1 firmware
    mx_rows = (("MX-64", 310, 311, 1941, 435, (60, 240, 50, 250), False,
                MotorSpec(6.0, 4.1, 63.0 * RPM_TO_RAD_S, 12.0, 200.0,
                          source=_EM + "_data/dxl_mx_info.yml mx-64")),
               ("MX-106", 320, 321, 2047, 360, (60, 160, 50, 250), True,
                MotorSpec(8.4, 5.2, 45.0 * RPM_TO_RAD_S, 12.0, 225.0,
                          source=_EM + "_data/dxl_mx_info.yml mx-106")))
    for name, p1_number, p2_number, cur_lim, vel_lim, volt, dual, motor in mx_rows:
        page = name.lower()
        src = _EM + f"docs/en/dxl/mx/{page}-2.md"
        p2_name = f"{name}(2.0)"
        out[p2_name] = ServoModel(
            name=p2_name, model_number=p2_number, protocol=2, family=Family.X,
            registers=tuple(_x_table(
                source=src, model_number=p2_number, baud_max=7, drive_mode_max=5,
                temperature_limit=80, max_voltage=(160, 95, 160), min_voltage=(95, 95, 160),
                current_limit=cur_lim, current_unit="3.36 mA", current_scale=3.36e-3,
                velocity_limit=(vel_lim, 1023), velocity_i=1920, velocity_p=100,
                position_d=0, position_i=0, position_p=850, shutdown=52, pwm_slope=False,
                protocol_hi=2, indirect=_x430_indirect(), load_instead_of_current=False,
                startup_config=False, backup_ready=False, acceleration_limit=32767)),
            table_size=662, firmware_version=46, motor=motor,
            thermal=_thermal_for(motor, 80, 120.0), baud_table=_X_BAUD, pulses_per_rev=4096,
            center_pulse=2048, velocity_unit_rpm=0.229, current_unit_a=3.36e-3,
            operating_modes=(0, 1, 3, 4, 5, 16), indirect=_x430_indirect(),
            fast_read_min_firmware=None, reset_voltage_v=6.0, source=src,
            aliases=(f"{name}-2", f"{name}(2)", f"{name}-P2"))
        src = _EM + f"docs/en/dxl/mx/{page}.md"
        out[name] = ServoModel(
            name=name, model_number=p1_number, protocol=1, family=Family.MX1,
            registers=tuple(_p1_table(source=src, model_number=p1_number, position_hi=4095,
                                      baud_default=34, temperature_limit=80, voltage=volt,
                                      ax=False, dual_drive_mode=dual, current_sensing=True)),
            table_size=74, firmware_version=41, motor=motor,
            thermal=_thermal_for(motor, 80, 120.0),
            baud_table=_p1_baud({250: 2_250_000, 251: 2_500_000, 252: 3_000_000}),
            pulses_per_rev=4096, center_pulse=2048, velocity_unit_rpm=0.114,
            current_unit_a=None, operating_modes=(), eeprom_end=24, reset_voltage_v=6.0,
            source=src, aliases=(f"{name}T", f"{name}R", f"{name}AT", f"{name}AR",
                                 f"{name}-P1"))

    ax18_motor = MotorSpec(1.8, 2.2, 97.0 * RPM_TO_RAD_S, 12.0, 254.0,
                           source=_EM + "docs/en/dxl/ax/ax-18a.md")
    src = _EM + "docs/en/dxl/ax/ax-18a.md"
    out["AX-18A"] = ServoModel(
        name="AX-18A", model_number=18, protocol=1, family=Family.AX,
        registers=tuple(_p1_table(source=src, model_number=18, position_hi=1023,
                                  baud_default=1, temperature_limit=75,
                                  voltage=(60, 140, 50, 250), ax=True, max_torque=983)),
        table_size=50, firmware_version=24, motor=ax18_motor,
        thermal=_thermal_for(ax18_motor, 75, 120.0), baud_table=_p1_baud({}),
        pulses_per_rev=1024 * 360.0 / 300.0, center_pulse=512, velocity_unit_rpm=0.111,
        current_unit_a=None, operating_modes=(), eeprom_end=24, reset_voltage_v=6.0,
        source=src, aliases=("AX-18", "AX-18F"))

    xl320_motor = MotorSpec(0.39, 1.1, 114.0 * RPM_TO_RAD_S, 7.4, 238.0,
                            source=_EM + "docs/en/dxl/x/xl320.md")
    src = _EM + "docs/en/dxl/x/xl320.md"
    out["XL-320"] = ServoModel(
        name="XL-320", model_number=350, protocol=2, family=Family.MX1,
        registers=tuple(_xl320_table(src)), table_size=53, firmware_version=22,
        motor=xl320_motor, thermal=_thermal_for(xl320_motor, 65, 60.0),
        baud_table={0: 9600, 1: 57600, 2: 115200, 3: 1_000_000},
        pulses_per_rev=1024 * 360.0 / 300.0, center_pulse=512, velocity_unit_rpm=0.111,
        current_unit_a=None, operating_modes=(), eeprom_end=24, reset_voltage_v=5.0,
        source=src, aliases=("XL320",))


#: every supported model by its e-Manual name
MODELS: Final[Mapping[str, ServoModel]] = _build_models()
#: model number (as a ping reports it) -> model
MODELS_BY_NUMBER: Final[Mapping[int, ServoModel]] = {m.model_number: m for m in MODELS.values()}
_ALIASES: Final = {a.lower(): m.name for m in MODELS.values() for a in (m.name, *m.aliases)}


def servo_model(name: str) -> ServoModel:
    """The model called ``name`` (case-insensitive, aliases allowed); raises with a
    did-you-mean over the known names."""
    key = _ALIASES.get(str(name).lower())
    if key is None:
        hint = did_you_mean(str(name), MODELS)
        raise ControlTableError(
            f"unknown servo model {name!r}; known: {sorted(MODELS)}"
            + (f" (did you mean {hint!r}?)" if hint else ""))
    return MODELS[key]


def model_by_number(number: int) -> ServoModel:
    try:
        return MODELS_BY_NUMBER[number]
    except KeyError:
        raise ControlTableError(f"unknown model number {number}; known: "
                                f"{sorted(MODELS_BY_NUMBER)}") from None


__all__ = ["MODELS", "MODELS_BY_NUMBER", "model_by_number", "servo_model"]
