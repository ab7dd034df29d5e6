"""One emulated servo: its control table as bytes and what it does with each instruction
(ROBOTIS e-Manual): reads and writes with their errors, indirect addressing, Reg Write and
Action, factory reset, reboot, clear, torque on holding the pose, the status error byte.
EEPROM persists across reboots, RAM does not. docs/hardware.md, "The emulated servo", has
the rules in full."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from typing import Final

from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.control_table import (
    HW_INPUT_VOLTAGE,
    HW_OVERHEATING,
    HW_OVERLOAD,
    MODE_POSITION,
    P1_ANGLE_LIMIT,
    P1_CHECKSUM,
    P1_INSTRUCTION,
    P1_RANGE,
    Area,
    Family,
    Reg,
    Register,
    ServoModel,
)
from aer_robot.hardware.dynamixel.firmware import (
    _FAST_P1,
    _FAST_X,
    PWM_FULL,
    FirmwareBank,
    Snapshot,
    xl320_error_bits,
)

_GOALS: Final = frozenset({Reg.GOAL_PWM, Reg.GOAL_CURRENT, Reg.GOAL_VELOCITY,
                           Reg.GOAL_POSITION})
#: registers a streamed command block writes; writing only these has no side effects
_STREAMED: Final = frozenset({
    Reg.GOAL_PWM, Reg.GOAL_CURRENT, Reg.GOAL_VELOCITY, Reg.GOAL_POSITION,
    Reg.POSITION_P_GAIN, Reg.POSITION_I_GAIN, Reg.POSITION_D_GAIN, Reg.P_GAIN, Reg.I_GAIN,
    Reg.D_GAIN, Reg.MOVING_SPEED, Reg.CW_COMPLIANCE_MARGIN, Reg.CCW_COMPLIANCE_MARGIN,
    Reg.CW_COMPLIANCE_SLOPE, Reg.CCW_COMPLIANCE_SLOPE, Reg.LED})
_RESET_ON_MODE: Final = (Reg.VELOCITY_I_GAIN, Reg.VELOCITY_P_GAIN, Reg.POSITION_D_GAIN,
                         Reg.POSITION_I_GAIN, Reg.POSITION_P_GAIN, Reg.FEEDFORWARD_1ST_GAIN,
                         Reg.FEEDFORWARD_2ND_GAIN, Reg.PROFILE_ACCELERATION,
                         Reg.PROFILE_VELOCITY)
CLEAR_MAGIC: Final = b"\x44\x58\x4c\x22"


class Fault(IntEnum):
    """What went wrong with an instruction, independent of the protocol's encoding."""

    OK = 0
    RESULT_FAIL = 1
    INSTRUCTION = 2
    CRC = 3
    RANGE = 4
    LENGTH = 5
    LIMIT = 6
    ACCESS = 7
    ANGLE_LIMIT = 8


_P1_BITS: Final = {
    Fault.OK: 0, Fault.RESULT_FAIL: P1_RANGE, Fault.INSTRUCTION: P1_INSTRUCTION,
    Fault.CRC: P1_CHECKSUM, Fault.RANGE: P1_RANGE, Fault.LENGTH: P1_RANGE,
    Fault.LIMIT: P1_RANGE, Fault.ACCESS: P1_RANGE, Fault.ANGLE_LIMIT: P1_ANGLE_LIMIT,
}


@dataclass(frozen=True)
class _StreamEntry:
    """One register of a streamed write (:meth:`EmulatedServo._stream_plan`)."""

    reg: Register
    k0: int  # its first byte in the data
    size: int
    signed: bool
    attr: str  # the FirmwareBank array that holds its value
    factor: float  # register units -> the bank's units
    goal: bool
    limited: bool


@dataclass(frozen=True)
class _WritePlan:
    """Static validation of a write: a fault, or the targets, the data bytes kept, and per
    register its (data index, byte offset) pairs."""

    fault: Fault
    targets: tuple[int, ...] = ()
    keep: tuple[int, ...] = ()
    regs: tuple[tuple[Register, tuple[tuple[int, int], ...]], ...] = ()
    eeprom: bool = False
    names: frozenset[str] = frozenset()


def factory_image(model: ServoModel) -> bytearray:
    """The control table with every register at its factory default (None -> 0)."""
    mem = bytearray(model.table_size)
    for r in model.registers:
        if r.default is not None:
            mem[r.address:r.end] = r.encode(r.default)
    return mem


class EmulatedServo:
    """One servo on the emulated bus; ``index`` is its row in ``bank``."""

    def __init__(self, model: ServoModel, bank: FirmwareBank, index: int, *,
                 servo_id: int = 1, firmware_version: int | None = None,
                 baud_value: int | None = None, return_delay_units: int | None = None,
                 eeprom: bytes | None = None) -> None:
        self.model = model
        self.bank = bank
        self.index = index
        self.firmware_version = model.firmware_version if firmware_version is None \
            else firmware_version
        self.protocol = model.protocol
        if eeprom is not None:
            if len(eeprom) != model.eeprom_end:
                raise ValueError(f"EEPROM image of {len(eeprom)} bytes for {model.name}")
            self.eeprom = bytearray(eeprom)
        else:
            self.eeprom = factory_image(model)[:model.eeprom_end]
            self._set_eeprom(Reg.ID, servo_id)
            if baud_value is not None:
                self._set_eeprom(Reg.BAUD_RATE, baud_value)
            if return_delay_units is not None:
                self._set_eeprom(Reg.RETURN_DELAY_TIME, return_delay_units)
        self.mem = bytearray(model.table_size)
        self._read_cache: dict[tuple[int, int],
                               tuple[tuple[tuple[int, int], ...], frozenset[str]]] = {}
        self._write_cache: dict[tuple[int, int], _WritePlan] = {}
        self._stream_cache: dict[tuple[int, int], tuple[_StreamEntry, ...] | None] = {}
        self._bounds: dict[str, int] = {}
        self._limit_cache: dict[str, tuple[int | None, int | None, Fault]] = {}
        self.on_identity_change: Callable[[], None] | None = None
        self.registered: tuple[int, bytes] | None = None
        self.busy_until_s = 0.0  # rebooting: deaf until then (bus time)
        self.gen = 0  # bumped when the plans cached on this servo may be stale (groups.py)
        self.power_on()

    # ----- identity and bus settings -------------------------------------------------
    def _set_eeprom(self, name: str, value: int) -> None:
        r = self.model[name]
        self.eeprom[r.address:r.end] = r.encode(value)

    def get(self, name: str) -> int:
        r = self.model[name]
        return r.decode(self.mem, r.address)

    def set_raw(self, name: str, value: int) -> None:
        """Write a register bypassing the checks (the firmware's own writes)."""
        r = self.model[name]
        self.mem[r.address:r.end] = r.encode(value)
        self._bounds.pop(r.name, None)
        self._limit_cache.clear()
        self.gen += 1
        if r.area is Area.EEPROM:
            self.eeprom[r.address:r.end] = self.mem[r.address:r.end]

    @property
    def servo_id(self) -> int:
        return self.mem[self.model[Reg.ID].address]

    @property
    def baud_bps(self) -> int:
        return self.model.baud_bps(self.get(Reg.BAUD_RATE))

    @property
    def return_delay_s(self) -> float:
        return 2e-6 * self.get(Reg.RETURN_DELAY_TIME)

    @property
    def status_return_level(self) -> int:
        return self.get(Reg.STATUS_RETURN_LEVEL)

    @property
    def torque_enabled(self) -> bool:
        return self.get(Reg.TORQUE_ENABLE) == 1

    # ----- power ---------------------------------------------------------------------
    def power_on(self) -> None:
        """Boot: EEPROM from its image, RAM to defaults, firmware state reset."""
        m = self.model
        self.mem[:] = factory_image(m)
        self.mem[:m.eeprom_end] = self.eeprom
        fw = m.register(Reg.FIRMWARE_VERSION)
        self.mem[fw.address] = self.firmware_version & 0xFF
        self.registered = None
        self._read_cache.clear()
        self._write_cache.clear()
        self._stream_cache.clear()
        self._bounds.clear()
        self._limit_cache.clear()
        self.gen += 1
        if self.on_identity_change is not None:
            self.on_identity_change()
        b, i = self.bank, self.index
        b.boot(i)
        pos = round(b.present_position_pulses()[i])
        if m.family is Family.X:
            self.set_raw(Reg.GOAL_POSITION, pos)
            self.set_raw(Reg.GOAL_PWM, self.get(Reg.PWM_LIMIT))
            if m.has(Reg.GOAL_CURRENT):
                self.set_raw(Reg.GOAL_CURRENT, self.get(Reg.CURRENT_LIMIT))
        else:
            lo, hi = m.position_register_range
            self.set_raw(Reg.GOAL_POSITION, min(max(pos, lo), hi))
            self.set_raw(Reg.TORQUE_LIMIT, self.get(Reg.MAX_TORQUE))
        b.refresh(i, self.mem)
        self.sync_present()

    def reboot(self, now_s: float, boot_time_s: float = 0.1) -> None:
        self.power_on()
        self.busy_until_s = now_s + boot_time_s

    def factory_reset(self, option: int, now_s: float) -> Fault:
        if self.protocol == 2 and option not in (0xFF, 0x01, 0x02):
            return Fault.RANGE
        keep_id = self.servo_id
        keep_baud = self.get(Reg.BAUD_RATE)
        self.eeprom = factory_image(self.model)[:self.model.eeprom_end]
        if self.protocol == 2 and option in (0x01, 0x02):
            self._set_eeprom(Reg.ID, keep_id)
        if self.protocol == 2 and option == 0x02:
            self._set_eeprom(Reg.BAUD_RATE, keep_baud)
        self.reboot(now_s)
        return Fault.OK

    # ----- present values ------------------------------------------------------------
    def sync_present(self, needed: frozenset[str] | None = None) -> None:
        """Copy the bank's present state into the read-only registers (only ``needed``
        ones, by name, when given)."""
        snap = self.bank.snapshot_rows()
        i, mem = self.index, self.mem
        for a, end, size, mask, fn in _present_plan(self.model, needed):
            mem[a:end] = (int(fn(snap, i, self)) & mask).to_bytes(size, "little")

    # ----- instructions --------------------------------------------------------------
    def ping_params(self) -> bytes:
        """Protocol 2 ping reply: model number L, H and firmware version."""
        n = self.model.model_number
        return bytes([n & 0xFF, n >> 8, self.firmware_version & 0xFF])

    def read(self, address: int, length: int) -> tuple[Fault, bytes]:
        key = (address, length)
        plan = self._read_cache.get(key)
        if plan is None:
            if length < 0 or address < 0 or address + length > self.model.table_size:
                return Fault.ACCESS, b""
            targets = self._targets(address, length)
            if isinstance(targets, Fault):
                return targets, b""
            owner = self.model.owner
            present = _present_names(self.model)
            names = frozenset(r.name for t in targets if (r := owner[t]) is not None
                              and r.name in present)
            # the targets as runs of consecutive addresses (one slice each)
            runs: list[tuple[int, int]] = []
            for t in targets:
                if runs and runs[-1][1] == t:
                    runs[-1] = (runs[-1][0], t + 1)
                else:
                    runs.append((t, t + 1))
            plan = (tuple(runs), names)
            self._read_cache[key] = plan
        runs_t, names = plan
        if names:
            self.sync_present(names)
        mem = self.mem
        if len(runs_t) == 1:
            a, b = runs_t[0]
            return Fault.OK, bytes(mem[a:b])
        return Fault.OK, b"".join([mem[a:b] for a, b in runs_t])

    def _targets(self, address: int, length: int) -> list[int] | Fault:
        """Per byte of ``address..+length`` the control-table byte it reaches (indirect
        data resolved to its target)."""
        m = self.model
        out = []
        for a in range(address, address + length):
            bank = m.indirect_bank_of(a) if m.indirect else None
            if bank is None:
                out.append(a)
                continue
            if bank.protocol2_only and self.protocol != 2:
                return Fault.ACCESS
            slot = a - bank.data_start
            ia = bank.address_start + 2 * slot
            target = self.mem[ia] | (self.mem[ia + 1] << 8)
            if not bank.target_lo <= target <= bank.target_hi or target >= m.table_size:
                return Fault.ACCESS
            out.append(target)
        return out

    def _write_plan(self, address: int, length: int) -> _WritePlan:
        """The static part of validating a write of ``length`` bytes at ``address``
        (cached: the streamer writes the same block every cycle)."""
        m = self.model
        if address < 0 or address + length > m.table_size or length <= 0:
            return _WritePlan(Fault.ACCESS if length > 0 else Fault.LENGTH)
        targets = self._targets(address, length)
        if isinstance(targets, Fault):
            return _WritePlan(targets)
        owner = m.owner
        keep: list[int] = []
        by_reg: dict[str, list[tuple[int, int]]] = {}
        regs: dict[str, Register] = {}
        eeprom = False
        for k, a in enumerate(targets):
            r = owner[a]
            if r is None and self.protocol == 1:
                continue  # Protocol 1 firmware ignores reserved bytes in a write
            if r is None or not r.writable:
                return _WritePlan(Fault.ACCESS)
            keep.append(k)
            eeprom |= r.area is Area.EEPROM
            regs[r.name] = r
            by_reg.setdefault(r.name, []).append((k, a - r.address))
        for name, r in regs.items():
            if len(by_reg[name]) != r.size and self.protocol == 2:
                return _WritePlan(Fault.LENGTH)
        return _WritePlan(Fault.OK, tuple(targets), tuple(keep),
                          tuple((regs[n], tuple(v)) for n, v in by_reg.items()), eeprom,
                          frozenset(regs))

    def check_write(self, address: int, data: bytes) -> tuple[Fault, dict[int, int]]:
        """Validate a write; returns the fault and, when OK, the bytes to commit by
        control-table address."""
        m = self.model
        key = (address, len(data))
        plan = self._write_cache.get(key)
        if plan is None:
            plan = self._write_cache[key] = self._write_plan(address, len(data))
        if plan.fault is not Fault.OK:
            return plan.fault, {}
        if plan.eeprom:
            if m.family is Family.X and self.torque_enabled:
                return Fault.ACCESS, {}
            if m.family is not Family.X:
                # Lock (47) guards the EEPROM of Protocol 1 models; the XL-320 has none and,
                # like the other Protocol 2 firmware, refuses EEPROM writes with torque on
                if m.has(Reg.LOCK) and self.get(Reg.LOCK) == 1:
                    return Fault.ACCESS, {}
                if not m.has(Reg.LOCK) and self.torque_enabled:
                    return Fault.ACCESS, {}
        staged = {plan.targets[k]: data[k] for k in plan.keep}
        b, i = self.bank, self.index
        mem = self.mem
        for r, parts in plan.regs:
            raw = bytearray(mem[r.address:r.end])
            for k, off in parts:
                raw[off] = data[k]
            value = r.decode(raw)
            name = r.name
            if name in _GOALS and b.watchdog_tripped[i]:
                return Fault.RANGE, {}
            if name == Reg.OPERATING_MODE and value not in m.operating_modes:
                return Fault.RANGE, {}
            if name == Reg.BUS_WATCHDOG and value < 0:
                return Fault.RANGE, {}
            if not r.check_static(value):
                return Fault.RANGE, {}
            if r.limit_lo is not None or r.limit_hi is not None:
                fault = self._check_limit(r, value, staged)
                if fault is not Fault.OK:
                    return fault, {}
        return Fault.OK, staged

    def _value_after(self, name: str, staged: dict[int, int]) -> int:
        r = self.model.by_name[name]
        if not any(a in staged for a in range(r.address, r.end)):
            # limit registers change rarely (the slow commit path clears this cache)
            got = self._bounds.get(name)
            if got is None:
                got = self._bounds[name] = r.decode(self.mem, r.address)
            return got
        raw = bytearray(self.mem[r.address:r.end])
        for k, a in enumerate(range(r.address, r.end)):
            if a in staged:
                raw[k] = staged[a]
        return r.decode(raw)

    def _limits_now(self, r: Register) -> tuple[int | None, int | None, Fault]:
        """The bounds :meth:`_check_limit` applies to ``r`` while no limit register is being
        written, and the fault outside them (cached until a limit or the mode changes)."""
        m = self.model
        if r.name == Reg.GOAL_POSITION:
            if m.family is Family.X:
                if self._value_after(Reg.OPERATING_MODE, {}) != MODE_POSITION:
                    return None, None, Fault.OK
            else:
                cw = self._value_after(Reg.CW_ANGLE_LIMIT, {})
                ccw = self._value_after(Reg.CCW_ANGLE_LIMIT, {})
                if cw == 0 and ccw == 0:
                    return None, None, Fault.OK
                return cw, ccw, Fault.ANGLE_LIMIT
        out: list[int | None] = []
        for spec in (r.limit_lo, r.limit_hi):
            name = spec.lstrip("-") if spec else ""
            if not spec or not m.has(name):
                out.append(None)
                continue
            v = self._value_after(name, {})
            out.append(-v if spec.startswith("-") else v)
        return out[0], out[1], Fault.LIMIT

    def _check_limit(self, r: Register, value: int, staged: dict[int, int]) -> Fault:
        if r.limit_lo is None and r.limit_hi is None:
            return Fault.OK
        m = self.model
        if r.name == Reg.GOAL_POSITION:
            if m.family is Family.X:
                if self._value_after(Reg.OPERATING_MODE, staged) != MODE_POSITION:
                    return Fault.OK  # multi-turn / other modes: the static range only
            else:
                cw = self._value_after(Reg.CW_ANGLE_LIMIT, staged)
                ccw = self._value_after(Reg.CCW_ANGLE_LIMIT, staged)
                if cw == 0 and ccw == 0:
                    return Fault.OK  # wheel mode
                return Fault.OK if cw <= value <= ccw else Fault.ANGLE_LIMIT

        def bound(spec: str | None) -> int | None:
            if spec is None:
                return None
            neg = spec.startswith("-")
            name = spec.lstrip("-")
            if not m.has(name):
                return None
            v = self._value_after(name, staged)
            return -v if neg else v

        lo, hi = bound(r.limit_lo), bound(r.limit_hi)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            return Fault.LIMIT
        return Fault.OK

    def commit(self, staged: dict[int, int], names: frozenset[str] | None = None) -> None:
        """Apply a checked write and its side effects (``names``: the registers it
        touches, when the caller knows them)."""
        m, b, i = self.model, self.bank, self.index
        if names is None:
            owner = m.owner
            names = frozenset(r.name for a in staged if (r := owner[a]) is not None)
        mem = self.mem
        if names <= _STREAMED:
            # the per-cycle command block: goals and gains, no side effects to check
            for a, v in staged.items():
                mem[a] = v
            b.refresh(i, mem, names)
            return
        self._bounds.clear()
        self._limit_cache.clear()
        self.gen += 1
        te = m[Reg.TORQUE_ENABLE].address
        was_on = self.mem[te] == 1
        old_mode = self.get(Reg.OPERATING_MODE) if m.has(Reg.OPERATING_MODE) else None
        for a, v in staged.items():
            self.mem[a] = v
            if a < m.eeprom_end:
                self.eeprom[a] = v
        if any(n.startswith("indirect_address") for n in names):
            self._read_cache.clear()
            self._write_cache.clear()
            self._stream_cache.clear()
        if (Reg.ID in names or Reg.BAUD_RATE in names) and self.on_identity_change is not None:
            self.on_identity_change()
        if Reg.OPERATING_MODE in names and self.get(Reg.OPERATING_MODE) != old_mode:
            for name in _RESET_ON_MODE:
                reg = m[name]
                if reg.default is not None:
                    self.mem[reg.address:reg.end] = reg.encode(reg.default)
        if self.mem[te] == 1 and b.shutdown[i]:
            self.mem[te] = 0  # a shut-down servo keeps its torque off until a reboot
        if self.mem[te] == 1 and not was_on and Reg.GOAL_POSITION not in names:
            pos = round(float(b.present_position_pulses()[i]))
            if m.family is not Family.X:
                lo, hi = m.position_register_range
                pos = min(max(pos, lo), hi)
            self.set_raw(Reg.GOAL_POSITION, pos)
        if Reg.BUS_WATCHDOG in names and self.get(Reg.BUS_WATCHDOG) == 0:
            b.watchdog_tripped[i] = False
        b.refresh(i, self.mem, names)

    def _stream_plan(self, address: int, length: int) -> tuple[_StreamEntry, ...] | None:
        """For a write of only streamed registers (goals and gains, no side effects), each
        whole and in order in the data: per register what :meth:`write` needs to check
        and apply it without staging byte by byte. None: use the general path."""
        key = (address, length)
        plan = self._write_cache.get(key)
        if plan is None:
            plan = self._write_cache[key] = self._write_plan(address, length)
        if plan.fault is not Fault.OK or plan.eeprom or not plan.names <= _STREAMED:
            return None
        fast = _FAST_X if self.model.family is Family.X else _FAST_P1
        out = []
        for r, parts in plan.regs:
            if r.name not in fast or r.allowed:
                return None
            k0 = parts[0][0]
            if [p for p in parts] != [(k0 + j, j) for j in range(r.size)]:
                return None
            sources = {spec.lstrip("-") for spec in (r.limit_lo, r.limit_hi) if spec}
            if sources & plan.names:
                return None  # a limit written by the same packet: stage it
            attr, scale = fast[r.name]
            factor = (self.model.current_unit_a or 0.0) if scale == "current" else \
                (1 / 1023.0 if scale == "p1frac" else 1.0)
            out.append(_StreamEntry(r, k0, r.end - r.address, r.signed, attr, factor,
                                    r.name in _GOALS,
                                    r.limit_lo is not None or r.limit_hi is not None))
        return tuple(out)

    def write(self, address: int, data: bytes) -> Fault:
        key = (address, len(data))
        if key in self._stream_cache:
            stream = self._stream_cache[key]
        else:
            stream = self._stream_cache[key] = self._stream_plan(address, len(data))
        if stream is not None:
            return self._write_streamed(stream, data)
        fault, staged = self.check_write(address, data)
        if fault is Fault.OK:
            plan = self._write_cache.get((address, len(data)))
            self.commit(staged, plan.names if plan is not None else None)
        return fault

    def _write_streamed(self, entries: tuple[_StreamEntry, ...], data: bytes) -> Fault:
        """:meth:`write` for a block of streamed registers: the same checks as
        :meth:`check_write` (goal after a watchdog trip, static range, limits), then the
        bytes and the bank's copies of the values, all or nothing."""
        b, i = self.bank, self.index
        values = []
        for e in entries:
            r = e.reg
            v = int.from_bytes(data[e.k0:e.k0 + e.size], "little", signed=e.signed)
            if e.goal and b.watchdog_tripped[i]:
                return Fault.RANGE
            if (r.lo is not None and v < r.lo) or (r.hi is not None and v > r.hi):
                return Fault.RANGE
            if e.limited:
                got = self._limit_cache.get(r.name)
                if got is None:
                    got = self._limit_cache[r.name] = self._limits_now(r)
                lo, hi, fault = got
                if (lo is not None and v < lo) or (hi is not None and v > hi):
                    return fault
            values.append(v)
        mem = self.mem
        for e, v in zip(entries, values, strict=True):
            a = e.reg.address
            mem[a:a + e.size] = data[e.k0:e.k0 + e.size]
            getattr(b, e.attr)[i] = v * e.factor if e.factor != 1.0 else v
        b.version += 1
        return Fault.OK

    def reg_write(self, address: int, data: bytes) -> Fault:
        fault, _ = self.check_write(address, data)
        if fault is Fault.OK:
            self.registered = (address, bytes(data))
        return fault

    def action(self) -> Fault:
        if self.registered is None:
            return Fault.INSTRUCTION
        address, data = self.registered
        self.registered = None
        return self.write(address, data)

    def clear(self, params: bytes) -> Fault:
        if len(params) != 5 or params[0] != 0x01 or params[1:] != CLEAR_MAGIC:
            return Fault.RANGE if params[:1] != b"\x01" else Fault.LENGTH
        b, i = self.bank, self.index
        if abs(float(b.present_velocity_units()[i])) > 1.0:
            return Fault.RESULT_FAIL
        pos = float(b.present_position_pulses()[i])
        b.turn_offset[i] += math.floor(pos / 4096.0) * 4096.0
        b.refresh(i, self.mem)
        return Fault.OK

    # ----- status --------------------------------------------------------------------
    def status_error(self, fault: Fault) -> int:
        """The error byte of this servo's status packet for ``fault``."""
        hw = int(self.bank.hw_error[self.index])
        if self.protocol == 2:
            num = P.ERR_DATA_LIMIT if fault is Fault.ANGLE_LIMIT else int(fault)
            return num | (P.ERR_ALERT if hw else 0)
        alarms = hw & (HW_INPUT_VOLTAGE | HW_OVERHEATING | HW_OVERLOAD)
        return _P1_BITS[fault] | alarms


_Writer = Callable[[Snapshot, int, "EmulatedServo"], int]


def _p1_signed(value: float) -> int:
    mag = min(round(abs(value)), 1023)
    return mag | (0x400 if value < 0 else 0)


_WRITERS: dict[str, tuple[tuple[str, _Writer], ...]] = {}
_NAMES: dict[str, frozenset[str]] = {}


def _present_writers(m: ServoModel) -> tuple[tuple[str, _Writer], ...]:
    """Per model, the firmware-maintained registers and how to compute each from a
    :class:`~aer_robot.hardware.dynamixel.firmware.Snapshot` (cached by model name)."""
    got = _WRITERS.get(m.name)
    if got is None:
        got = _WRITERS[m.name] = _build_writers(m)
    return got


_PLANS: dict[tuple[str, frozenset[str] | None],
             tuple[tuple[int, int, int, int, _Writer], ...]] = {}


def _present_plan(m: ServoModel, needed: frozenset[str] | None
                  ) -> tuple[tuple[int, int, int, int, _Writer], ...]:
    """The present-value writers of ``needed`` (None: all) with where each goes:
    (address, end, size, mask, writer), :meth:`Register.encode` inlined (cached per model
    and set of names)."""
    got = _PLANS.get((m.name, needed))
    if got is None:
        got = _PLANS[(m.name, needed)] = tuple(
            (r.address, r.end, r.size, (1 << (8 * r.size)) - 1, fn)
            for name, fn in _present_writers(m) if needed is None or name in needed
            for r in (m.by_name[name],))
    return got


def _present_names(m: ServoModel) -> frozenset[str]:
    got = _NAMES.get(m.name)
    if got is None:
        got = _NAMES[m.name] = frozenset(name for name, _ in _present_writers(m))
    return got


def _build_writers(m: ServoModel) -> tuple[tuple[str, _Writer], ...]:
    w: list[tuple[str, _Writer]] = []
    if m.family is Family.X:
        w += [
            (Reg.PRESENT_POSITION, lambda s, i, _: int(s.position[i])),
            (Reg.PRESENT_VELOCITY, lambda s, i, _: int(s.velocity[i])),
            (Reg.PRESENT_PWM, lambda s, i, _: int(s.pwm[i])),
            (Reg.PRESENT_INPUT_VOLTAGE, lambda s, i, _: int(s.voltage[i])),
            (Reg.PRESENT_TEMPERATURE, lambda s, i, _: int(s.temperature[i])),
            (Reg.HARDWARE_ERROR_STATUS, lambda s, i, _: int(s.hw_error[i]) & 0xFF),
            (Reg.REALTIME_TICK, lambda s, i, _: s.tick_ms),
            (Reg.MOVING, lambda s, i, _: int(s.moving[i])),
            (Reg.MOVING_STATUS, lambda s, i, _: int(s.in_position[i]) | 2 * int(s.moving[i])),
            (Reg.POSITION_TRAJECTORY, lambda s, i, _: int(s.traj_pos[i])),
            (Reg.VELOCITY_TRAJECTORY, lambda s, i, _: int(s.traj_vel[i])),
            (Reg.REGISTERED_INSTRUCTION, lambda s, i, sv: 1 if sv.registered else 0),
            (Reg.BUS_WATCHDOG, lambda s, i, sv: -1 if s.watchdog_tripped[i]
             else sv.get(Reg.BUS_WATCHDOG)),
            (Reg.TORQUE_ENABLE, lambda s, i, sv: 0 if s.torque_off[i]
             else sv.get(Reg.TORQUE_ENABLE)),
        ]
        if m.has(Reg.PRESENT_CURRENT):
            unit = m.current_unit_a or 1.0
            w.append((Reg.PRESENT_CURRENT, lambda s, i, _: round(s.current_a[i] / unit)))
        else:
            stall = m.motor.stall_current_a
            w.append((Reg.PRESENT_LOAD, lambda s, i, _: max(-1000, min(1000, round(
                s.current_a[i] / stall * 1000)))))
    else:
        lo, hi = m.position_register_range
        w += [
            (Reg.PRESENT_POSITION, lambda s, i, _: min(max(int(s.position[i]), lo), hi)),
            (Reg.PRESENT_SPEED, lambda s, i, _: _p1_signed(float(s.velocity[i]))),
            (Reg.PRESENT_LOAD, lambda s, i, _: _p1_signed(float(s.pwm[i]) / PWM_FULL * 1023)),
            (Reg.PRESENT_VOLTAGE, lambda s, i, _: max(0, min(255, int(s.voltage[i])))),
            (Reg.PRESENT_TEMPERATURE, lambda s, i, _: int(s.temperature[i])),
            (Reg.MOVING, lambda s, i, _: int(s.moving[i])),
            (Reg.REGISTERED, lambda s, i, sv: 1 if sv.registered else 0),
            (Reg.REGISTERED_INSTRUCTION, lambda s, i, sv: 1 if sv.registered else 0),
            (Reg.TORQUE_ENABLE, lambda s, i, sv: 0 if s.torque_off[i]
             else sv.get(Reg.TORQUE_ENABLE)),
            # XL-320: its own bit order (bit 0 overload, 1 overheating, 2 input voltage)
            (Reg.HARDWARE_ERROR_STATUS, lambda s, i, _: xl320_error_bits(int(s.hw_error[i]))),
            # MX-64 / MX-106 Current (68): 2048 + I / 4.5 mA
            (Reg.CURRENT, lambda s, i, _: max(0, min(4095, 2048 + round(
                float(s.current_a[i]) / 4.5e-3)))),
            (Reg.REALTIME_TICK, lambda s, i, _: s.tick_ms),
        ]
        # the rows a model lacks (XL-320: no Registered; AX / MX-28: no Current)
        w = [(name, fn) for name, fn in w if m.has(name)]
    return tuple(w)


__all__ = ["CLEAR_MAGIC", "EmulatedServo", "Fault", "factory_image"]
