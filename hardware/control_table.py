"""Dynamixel control tables as typed data (ROBOTIS e-Manual), one :class:`ServoModel` per model.

Every register of every supported model: address, size, access (R/RW), area (EEPROM/RAM),
factory default, static range (a write outside it is a *Data Range* error), the registers
that bound it at run time (a write outside those is a *Data Limit* error, e.g. Goal Position
between Min/Max Position Limit), the raw unit and its SI scale, signedness, and the e-Manual
page it comes from. The emulator (:mod:`hardware.servo`) builds each servo's memory from this
table and the bus client (:mod:`hardware.client`) addresses registers by name through it, so
an address is written down exactly once.

Models (model number; protocol; source page in ROBOTIS-GIT/emanual):

- XM430-W350 (1020; 2; ``docs/en/dxl/x/xm430-w350.md``)
- XL430-W250 (1060; 2; ``docs/en/dxl/x/xl430-w250.md``): no Current Limit / Goal Current,
  126 is Present Load (0.1 %)
- XL330-M288 (1200; 2; ``docs/en/dxl/x/xl330-m288.md``) and XC330-M288 (1240;
  ``docs/en/dxl/x/xc330-m288.md``): current in mA, 20 indirect slots with Data 1 at 208
  (older X330 firmware documented Data 1 at 224; this table follows the current page)
- MX-28 (2.0) (30; 2; ``docs/en/dxl/mx/mx-28-2.md``): the X layout without current sensing
- MX-28 (29; 1; ``docs/en/dxl/mx/mx-28.md``) and AX-12A (12; 1; ``docs/en/dxl/ax/ax-12a.md``)

Motor and thermal figures per model live in :class:`MotorSpec` / :class:`ThermalSpec`: stall
torque, stall current and no-load speed at the rated voltage are the e-Manual's
(shared/reference/dynamixel.md); the thermal figures are a model (no figure is published),
chosen so that a sustained stall reaches the temperature limit after about 0.7 time
constants. :func:`servo_model` looks a model up by name (with a did-you-mean), and
:data:`MODELS_BY_NUMBER` by the model number a ping returns.

``sim/servos.py`` keeps a two-figure table (stall torque, no-load speed) for the rehearsal;
the test ``tests/test_hw_control_table.py`` checks that it agrees with this one.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from enum import StrEnum
from functools import cached_property
from typing import Final

from aer_robot.errors import did_you_mean
from hardware.errors import ControlTableError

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
    MX1 = "MX1"  # MX series on Protocol 1: P/I/D gains, torque limit, bulk read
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
) -> list[Register]:
    """The X-series (and MX(2.0)) control table of ``_includes/en/dxl/control_table_x.md``."""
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
    regs += [
        Register(Reg.VELOCITY_LIMIT, 44, 4, _RW, _EE, default=velocity_limit[0], lo=0,
                 hi=velocity_limit[1], unit="0.229 rpm", scale=rad_s, source=s),
        Register(Reg.MAX_POSITION_LIMIT, 48, 4, _RW, _EE, default=4095, lo=0, hi=4095,
                 unit="pulse", scale=_PULSE_RAD, source=s),
        Register(Reg.MIN_POSITION_LIMIT, 52, 4, _RW, _EE, default=0, lo=0, hi=4095,
                 unit="pulse", scale=_PULSE_RAD, source=s),
        Register(Reg.STARTUP_CONFIGURATION, 60, 1, _RW, _EE, default=0, lo=0, hi=3, source=s),
    ]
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
        Register(Reg.BACKUP_READY, 147, 1, _R, _RAM, default=0, source=s),
    ]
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
              ax: bool) -> list[Register]:
    """Protocol 1 tables of the MX-28 and AX-12A pages (EEPROM 0-23, RAM 24-)."""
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
        Register(Reg.TEMPERATURE_LIMIT, 11, 1, _RW, _EE, default=temperature_limit, lo=0,
                 hi=99, unit="degC", scale=1.0, source=s),
        Register(Reg.MIN_VOLTAGE_LIMIT, 12, 1, _RW, _EE, default=voltage[0], lo=voltage[2],
                 hi=voltage[3], unit="0.1 V", scale=0.1, source=s),
        Register(Reg.MAX_VOLTAGE_LIMIT, 13, 1, _RW, _EE, default=voltage[1], lo=voltage[2],
                 hi=voltage[3], unit="0.1 V", scale=0.1, source=s),
        Register(Reg.MAX_TORQUE, 14, 2, _RW, _EE, default=1023, lo=0, hi=1023,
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
    if not ax:
        regs.append(Register(Reg.GOAL_ACCELERATION, 73, 1, _RW, _RAM, default=0, lo=0, hi=254,
                             unit="8.583 deg/s^2", scale=math.radians(8.583), source=s))
    return regs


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
    return out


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
    "MODELS", "MODELS_BY_NUMBER", "MODE_CURRENT", "MODE_CURRENT_BASED_POSITION",
    "MODE_EXTENDED_POSITION", "MODE_POSITION", "MODE_PWM", "MODE_VELOCITY", "P1_ANGLE_LIMIT",
    "P1_CHECKSUM", "P1_INPUT_VOLTAGE", "P1_INSTRUCTION", "P1_OVERHEATING", "P1_OVERLOAD",
    "P1_RANGE", "Access", "Area", "Family", "IndirectBank", "MotorSpec", "Reg", "Register",
    "ServoModel", "ThermalSpec", "model_by_number", "servo_model",
]
