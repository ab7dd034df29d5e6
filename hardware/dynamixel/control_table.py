"""Dynamixel control tables as typed data: registers, indirect banks, motor figures, models.

A :class:`ServoModel` holds every register of a model (address, size, access, area, default,
static range, run-time limit registers, unit and SI scale) and the motor and thermal figures
the firmware model needs; the rows themselves are in :mod:`aer_robot.hardware.dynamixel.models`.
Sources and the per-model notes: docs/hardware.md, "Control tables".
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property
from typing import Final

from aer_robot.hardware.dynamixel.errors import ControlTableError, did_you_mean

TWO_PI: Final = 2.0 * math.pi
RPM_TO_RAD_S: Final = TWO_PI / 60.0


class Access(StrEnum):
    R = "R"
    RW = "RW"


class Area(StrEnum):
    EEPROM = "EEPROM"
    RAM = "RAM"


class Family(StrEnum):
    """Which firmware behaviour a model has (position loop, units, protocol)."""

    X = "X"  # Protocol 2 X series and MX(2.0): PID in PWM units, indirect addressing
    MX1 = "MX1"  # P/I/D gains, torque limit: MX series on Protocol 1 (bulk read), XL-320 (P2)
    AX = "AX"  # AX series: compliance margin / slope / punch


class Reg(StrEnum):
    """Canonical register names (snake case of the e-Manual's data names).

    A :class:`Reg` is a ``str``, so tables and the command line also accept plain names.
    Indirect registers are named ``indirect_address_N`` / ``indirect_data_N``.
    """

    MODEL_NUMBER = "model_number"
    MODEL_INFORMATION = "model_information"
    FIRMWARE_VERSION = "firmware_version"
    ID = "id"
    BAUD_RATE = "baud_rate"
    RETURN_DELAY_TIME = "return_delay_time"
    DRIVE_MODE = "drive_mode"
    OPERATING_MODE = "operating_mode"
    SECONDARY_ID = "secondary_id"
    PROTOCOL_TYPE = "protocol_type"
    HOMING_OFFSET = "homing_offset"
    MOVING_THRESHOLD = "moving_threshold"
    TEMPERATURE_LIMIT = "temperature_limit"
    MAX_VOLTAGE_LIMIT = "max_voltage_limit"
    MIN_VOLTAGE_LIMIT = "min_voltage_limit"
    PWM_LIMIT = "pwm_limit"
    CURRENT_LIMIT = "current_limit"
    VELOCITY_LIMIT = "velocity_limit"
    MAX_POSITION_LIMIT = "max_position_limit"
    MIN_POSITION_LIMIT = "min_position_limit"
    STARTUP_CONFIGURATION = "startup_configuration"
    PWM_SLOPE = "pwm_slope"
    SHUTDOWN = "shutdown"
    TORQUE_ENABLE = "torque_enable"
    LED = "led"
    STATUS_RETURN_LEVEL = "status_return_level"
    REGISTERED_INSTRUCTION = "registered_instruction"
    HARDWARE_ERROR_STATUS = "hardware_error_status"
    VELOCITY_I_GAIN = "velocity_i_gain"
    VELOCITY_P_GAIN = "velocity_p_gain"
    POSITION_D_GAIN = "position_d_gain"
    POSITION_I_GAIN = "position_i_gain"
    POSITION_P_GAIN = "position_p_gain"
    FEEDFORWARD_2ND_GAIN = "feedforward_2nd_gain"
    FEEDFORWARD_1ST_GAIN = "feedforward_1st_gain"
    BUS_WATCHDOG = "bus_watchdog"
    GOAL_PWM = "goal_pwm"
    GOAL_CURRENT = "goal_current"
    GOAL_VELOCITY = "goal_velocity"
    PROFILE_ACCELERATION = "profile_acceleration"
    PROFILE_VELOCITY = "profile_velocity"
    GOAL_POSITION = "goal_position"
    REALTIME_TICK = "realtime_tick"
    MOVING = "moving"
    MOVING_STATUS = "moving_status"
    PRESENT_PWM = "present_pwm"
    PRESENT_CURRENT = "present_current"
    PRESENT_LOAD = "present_load"
    PRESENT_VELOCITY = "present_velocity"
    PRESENT_POSITION = "present_position"
    VELOCITY_TRAJECTORY = "velocity_trajectory"
    POSITION_TRAJECTORY = "position_trajectory"
    PRESENT_INPUT_VOLTAGE = "present_input_voltage"
    PRESENT_TEMPERATURE = "present_temperature"
    BACKUP_READY = "backup_ready"
    # Protocol 1 (MX-28, AX-12A)
    CW_ANGLE_LIMIT = "cw_angle_limit"
    CCW_ANGLE_LIMIT = "ccw_angle_limit"
    MAX_TORQUE = "max_torque"
    ALARM_LED = "alarm_led"
    MULTI_TURN_OFFSET = "multi_turn_offset"
    RESOLUTION_DIVIDER = "resolution_divider"
    D_GAIN = "d_gain"
    I_GAIN = "i_gain"
    P_GAIN = "p_gain"
    CW_COMPLIANCE_MARGIN = "cw_compliance_margin"
    CCW_COMPLIANCE_MARGIN = "ccw_compliance_margin"
    CW_COMPLIANCE_SLOPE = "cw_compliance_slope"
    CCW_COMPLIANCE_SLOPE = "ccw_compliance_slope"
    MOVING_SPEED = "moving_speed"
    TORQUE_LIMIT = "torque_limit"
    PRESENT_SPEED = "present_speed"
    PRESENT_VOLTAGE = "present_voltage"
    REGISTERED = "registered"
    LOCK = "lock"
    PUNCH = "punch"
    GOAL_ACCELERATION = "goal_acceleration"
    # MX-64 / MX-106 on Protocol 1
    CURRENT = "current"
    TORQUE_CTRL_MODE_ENABLE = "torque_ctrl_mode_enable"
    GOAL_TORQUE = "goal_torque"
    # XL-320
    CONTROL_MODE = "control_mode"
    # X540, older X430 and MX(2.0) pages
    ACCELERATION_LIMIT = "acceleration_limit"
    EXTERNAL_PORT_MODE_1 = "external_port_mode_1"
    EXTERNAL_PORT_MODE_2 = "external_port_mode_2"
    EXTERNAL_PORT_MODE_3 = "external_port_mode_3"
    EXTERNAL_PORT_DATA_1 = "external_port_data_1"
    EXTERNAL_PORT_DATA_2 = "external_port_data_2"
    EXTERNAL_PORT_DATA_3 = "external_port_data_3"


@dataclass(frozen=True)
class Register:
    """One control-table item.

    ``lo``/``hi``: the static range (None: any value of the size). ``limit_lo``/``limit_hi``:
    names of registers whose *current* value bounds the item (a leading ``-`` negates it,
    ``"-pwm_limit"``); a write outside them is a Data Limit error (Protocol 2) or an Angle
    Limit / Range error (Protocol 1). ``scale``: SI units per raw unit (rad, rad/s, A, V,
    degC, s, or a fraction for PWM/load); 0 where the item has no physical unit.
    ``default`` None: set by the firmware at boot (present values, goals).
    """

    name: str
    address: int
    size: int
    access: Access
    area: Area
    default: int | None = 0
    lo: int | None = None
    hi: int | None = None
    unit: str = ""
    scale: float = 0.0
    signed: bool = False
    limit_lo: str | None = None
    limit_hi: str | None = None
    allowed: tuple[int, ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        if self.size not in (1, 2, 4):
            raise ControlTableError(f"register {self.name}: size {self.size} not 1, 2 or 4")
        if self.lo is not None and self.hi is not None and self.lo > self.hi:
            raise ControlTableError(f"register {self.name}: range {self.lo}..{self.hi}")

    @property
    def end(self) -> int:
        """One past the last byte."""
        return self.address + self.size

    @property
    def writable(self) -> bool:
        return self.access is Access.RW

    def raw_bounds(self) -> tuple[int, int]:
        """The values the register's bytes can hold (signed or unsigned)."""
        bits = 8 * self.size
        if self.signed:
            return -(1 << (bits - 1)), (1 << (bits - 1)) - 1
        return 0, (1 << bits) - 1

    def decode(self, data: bytes | bytearray, offset: int = 0) -> int:
        return int.from_bytes(data[offset:offset + self.size], "little", signed=self.signed)

    def encode(self, value: int) -> bytes:
        """Little-endian bytes; a negative value is written in two's complement."""
        return (int(value) & ((1 << (8 * self.size)) - 1)).to_bytes(self.size, "little")

    def check_static(self, value: int) -> bool:
        """True when ``value`` is inside the static range (and allowed set)."""
        if self.allowed and value not in self.allowed:
            return False
        if self.lo is not None and value < self.lo:
            return False
        return not (self.hi is not None and value > self.hi)


@dataclass(frozen=True)
class IndirectBank:
    """Indirect Address ``first..first+count-1`` at ``address_start`` (2 bytes each) and their
    Indirect Data at ``data_start`` (1 byte each). A target must lie in ``target_lo..target_hi``
    (RAM only); Protocol 1 cannot reach banks with ``protocol2_only``."""

    first: int
    count: int
    address_start: int
    data_start: int
    target_lo: int
    target_hi: int
    protocol2_only: bool = False

    def slot_of_data(self, address: int) -> int | None:
        k = address - self.data_start
        return k if 0 <= k < self.count else None


@dataclass(frozen=True)
class MotorSpec:
    """DC motor figures at the output shaft, at ``rated_voltage_v`` (e-Manual)."""

    stall_torque_nm: float
    stall_current_a: float
    no_load_speed_rad_s: float
    rated_voltage_v: float
    gear_ratio: float
    source: str = "ROBOTIS e-Manual via shared/reference/dynamixel.md"

    @property
    def resistance_ohm(self) -> float:
        """Winding resistance, rated voltage / stall current [derived]."""
        return self.rated_voltage_v / self.stall_current_a

    @property
    def torque_constant_nm_per_a(self) -> float:
        """Output torque per amp, stall torque / stall current [derived]."""
        return self.stall_torque_nm / self.stall_current_a

    @property
    def back_emf_damping_nm_s_per_rad(self) -> float:
        """Back-EMF as viscous damping, stall torque / no-load speed [derived]."""
        return self.stall_torque_nm / self.no_load_speed_rad_s


@dataclass(frozen=True)
class ThermalSpec:
    """First-order winding temperature model (a model: no figure is published).

    dT/dt = (P R_th - (T - T_ambient)) / tau with P = I^2 R; steady rise P R_th.
    """

    thermal_resistance_k_per_w: float
    time_constant_s: float
    ambient_c: float = 25.0


@dataclass(frozen=True)
class ServoModel:
    """A servo model: its control table and the figures the firmware model needs."""

    name: str
    model_number: int
    protocol: int
    family: Family
    registers: tuple[Register, ...]
    table_size: int
    firmware_version: int
    motor: MotorSpec
    thermal: ThermalSpec
    baud_table: Mapping[int, int]
    pulses_per_rev: float
    center_pulse: int
    velocity_unit_rpm: float
    current_unit_a: float | None
    operating_modes: tuple[int, ...]
    indirect: tuple[IndirectBank, ...] = ()
    fast_read_min_firmware: int | None = None
    eeprom_end: int = 64
    #: the supply voltage below which the electronics reset (brown-out) [model]
    reset_voltage_v: float = 6.0
    source: str = ""
    aliases: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        seen: set[int] = set()
        for r in self.registers:
            span = set(range(r.address, r.end))
            if span & seen:
                raise ControlTableError(f"{self.name}: register {r.name} overlaps another")
            seen |= span
            if r.end > self.table_size:
                raise ControlTableError(f"{self.name}: register {r.name} beyond the table")

    # ----- lookups -------------------------------------------------------------------
    @cached_property
    def by_name(self) -> dict[str, Register]:
        return {r.name: r for r in self.registers}

    @cached_property
    def by_address(self) -> dict[int, Register]:
        """Start address -> register."""
        return {r.address: r for r in self.registers}

    @cached_property
    def owner(self) -> tuple[Register | None, ...]:
        """Per byte address, the register it belongs to (None: reserved)."""
        out: list[Register | None] = [None] * self.table_size
        for r in self.registers:
            for a in range(r.address, r.end):
                out[a] = r
        return tuple(out)

    def __getitem__(self, name: str) -> Register:
        return self.register(name)

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and name in self.by_name

    def __iter__(self) -> Iterator[Register]:
        return iter(self.registers)

    def register(self, name: str) -> Register:
        """The register called ``name``; raises with a did-you-mean."""
        try:
            return self.by_name[str(name)]
        except KeyError:
            hint = did_you_mean(str(name), self.by_name)
            raise ControlTableError(
                f"{self.name} has no register {name!r}"
                + (f" (did you mean {hint!r}?)" if hint else "")
            ) from None

    def has(self, name: str) -> bool:
        return str(name) in self.by_name

    @property
    def supports_fast_read(self) -> bool:
        return self.fast_read_min_firmware is not None

    def fast_read_ok(self, firmware: int) -> bool:
        """Whether Fast Sync/Bulk Read works on this firmware version."""
        return (self.fast_read_min_firmware is not None
                and firmware >= self.fast_read_min_firmware)

    @property
    def rad_per_pulse(self) -> float:
        return TWO_PI / self.pulses_per_rev

    @property
    def rad_s_per_velocity_unit(self) -> float:
        return self.velocity_unit_rpm * RPM_TO_RAD_S

    @property
    def position_register_range(self) -> tuple[int, int]:
        """Goal Position range in joint (single-turn) mode, pulses."""
        if self.family is Family.X:
            return 0, 4095
        r = self.register(Reg.GOAL_POSITION)
        return int(r.lo or 0), int(r.hi or 0)

    def baud_bps(self, value: int) -> int:
        try:
            return self.baud_table[value]
        except KeyError:
            raise ControlTableError(f"{self.name}: baud rate value {value} not in "
                                    f"{sorted(self.baud_table)}") from None

    def baud_value(self, bps: int) -> int:
        for v, b in self.baud_table.items():
            if b == bps:
                return v
        raise ControlTableError(f"{self.name} cannot run at {bps} bps; it supports "
                                f"{sorted(set(self.baud_table.values()))}")

    def indirect_bank_of(self, address: int) -> IndirectBank | None:
        """The bank whose data area holds ``address``."""
        for b in self.indirect:
            if b.slot_of_data(address) is not None:
                return b
        return None


#: X-series operating modes (e-Manual "Operating Mode(11)")
MODE_CURRENT: Final = 0
MODE_VELOCITY: Final = 1
MODE_POSITION: Final = 3
MODE_EXTENDED_POSITION: Final = 4
MODE_CURRENT_BASED_POSITION: Final = 5
MODE_PWM: Final = 16

#: Hardware Error Status (70) / Shutdown (63) bits (X series)
HW_INPUT_VOLTAGE: Final = 0x01
HW_OVERHEATING: Final = 0x04
HW_ENCODER: Final = 0x08
HW_ELECTRICAL_SHOCK: Final = 0x10
HW_OVERLOAD: Final = 0x20

#: Protocol 1 status error bits (also the Shutdown (18) / Alarm LED (17) bits)
P1_INPUT_VOLTAGE: Final = 0x01
P1_ANGLE_LIMIT: Final = 0x02
P1_OVERHEATING: Final = 0x04
P1_RANGE: Final = 0x08
P1_CHECKSUM: Final = 0x10
P1_OVERLOAD: Final = 0x20
P1_INSTRUCTION: Final = 0x40

__all__ = [
    "HW_ELECTRICAL_SHOCK", "HW_ENCODER", "HW_INPUT_VOLTAGE", "HW_OVERHEATING", "HW_OVERLOAD",
    "MODE_CURRENT", "MODE_CURRENT_BASED_POSITION", "MODE_EXTENDED_POSITION", "MODE_POSITION",
    "MODE_PWM", "MODE_VELOCITY", "P1_ANGLE_LIMIT", "P1_CHECKSUM", "P1_INPUT_VOLTAGE",
    "P1_INSTRUCTION", "P1_OVERHEATING", "P1_OVERLOAD", "P1_RANGE", "RPM_TO_RAD_S", "TWO_PI",
    "Access", "Area", "Family", "IndirectBank", "MotorSpec", "Reg", "Register", "ServoModel",
    "ThermalSpec",
]
