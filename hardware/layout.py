"""What is streamed each control cycle, where it sits in each servo, and what it costs on the wire.

Every cycle the streamer sends one command block per servo and reads one telemetry block
per servo (thesis 7.5's control step, on a Dynamixel bus):

- **command**: Goal Position, Position P and D Gain and an effort limit (Goal Current in
  current-based position mode, else Goal PWM; both bound the torque a tension may use);
  Protocol 1: MX-28 D/I/P gains, Goal Position, Moving Speed, Torque Limit (26-35) and
  AX-12A compliance margins/slopes, Goal Position, Moving Speed, Torque Limit (26-35);
- **telemetry**: Present Position, Velocity, Current (or Load), Input Voltage,
  Temperature, Hardware Error Status and Torque Enable (X430: 15 bytes). X330 servos have 20
  indirect slots, so their telemetry keeps position, the low half of velocity, current,
  temperature and hardware error (10 bytes); Protocol 1 reads Torque Enable .. Present
  Temperature (24-43).

On X servos both blocks are made contiguous with indirect addressing (e-Manual
"Indirect Address"), so each is one Sync Write / (Fast) Sync Read. A sync packet needs the
same address and length for all its servos, and X330 data sits at 208 where X430 data
sits at 224, so servos are grouped by layout (:class:`SyncGroup`): one Sync Write and one
Sync Read per group per cycle (one group on a single-layout robot). Fast Sync Read is used
when every servo of a group supports it at its firmware version (X430 >= 45, X330 >= 46;
not MX(2.0)). Protocol 1 uses Sync Write and, on MX, Bulk Read; AX-12A has no bulk read,
so it is read servo by servo.

:func:`budget` counts the bytes of a cycle (shared/reference/dynamixel.md "Bus timing",
[derived] byte counts; 10 bits a byte) and the loop rate the wire allows.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final

from hardware.dynamixel.control_table import (
    MODE_CURRENT_BASED_POSITION,
    MODE_POSITION,
    Family,
    Reg,
    ServoModel,
)
from hardware.errors import ControlTableError


@dataclass(frozen=True)
class Field:
    """``size`` bytes of ``register`` starting ``offset`` bytes into it."""

    name: str
    register: str
    size: int
    offset: int = 0
    signed: bool = True


@dataclass(frozen=True)
class Block:
    fields: tuple[Field, ...]

    @property
    def size(self) -> int:
        return sum(f.size for f in self.fields)

    def offset_of(self, name: str) -> int:
        k = 0
        for f in self.fields:
            if f.name == name:
                return k
            k += f.size
        raise ControlTableError(f"block has no field {name!r}")

    def has(self, name: str) -> bool:
        return any(f.name == name for f in self.fields)

    def field(self, name: str) -> Field:
        for f in self.fields:
            if f.name == name:
                return f
        raise ControlTableError(f"block has no field {name!r}")

    def targets(self, model: ServoModel) -> list[int]:
        """Per byte of the block, the control-table address it stands for."""
        out = []
        for f in self.fields:
            r = model[f.register]
            out += [r.address + f.offset + k for k in range(f.size)]
        return out


@dataclass(frozen=True)
class ServoLayout:
    """Where one servo's blocks sit: ``command_address`` / ``telemetry_address`` are the
    addresses the sync packets use (Indirect Data, or the registers themselves);
    ``indirect_slots`` are the (first) indirect slot numbers used, or () for direct."""

    model: ServoModel
    mode: int
    command: Block
    telemetry: Block
    command_address: int
    telemetry_address: int
    command_slot: int = 0
    telemetry_slot: int = 0
    effort_register: str | None = None

    @property
    def indirect(self) -> bool:
        return self.command_slot > 0

    @property
    def key(self) -> tuple[object, ...]:
        """Servos with equal keys can share one sync packet: same addresses, lengths and
        byte layout (what each byte *means*, e.g. Goal Current or Goal PWM, may differ)."""
        return (self.model.protocol, self.model.family is Family.X, self.command_address,
                tuple((f.name, f.size) for f in self.command.fields), self.telemetry_address,
                tuple((f.name, f.size, f.signed) for f in self.telemetry.fields))


# ---------------------------------------------------------------------------------------
# Layouts per family
# ---------------------------------------------------------------------------------------

def _x_command(model: ServoModel, mode: int) -> tuple[Block, str]:
    effort = Reg.GOAL_CURRENT if (mode == MODE_CURRENT_BASED_POSITION
                                  and model.has(Reg.GOAL_CURRENT)) else Reg.GOAL_PWM
    return Block((Field("goal_position", Reg.GOAL_POSITION, 4),
                  Field("p_gain", Reg.POSITION_P_GAIN, 2, signed=False),
                  Field("d_gain", Reg.POSITION_D_GAIN, 2, signed=False),
                  Field("effort", effort, 2))), effort


def _x_telemetry(model: ServoModel, slots_left: int) -> Block:
    load = Reg.PRESENT_CURRENT if model.has(Reg.PRESENT_CURRENT) else Reg.PRESENT_LOAD
    full = Block((Field("position", Reg.PRESENT_POSITION, 4),
                  Field("velocity", Reg.PRESENT_VELOCITY, 4),
                  Field("load", load, 2),
                  Field("voltage", Reg.PRESENT_INPUT_VOLTAGE, 2, signed=False),
                  Field("temperature", Reg.PRESENT_TEMPERATURE, 1, signed=False),
                  Field("hw_error", Reg.HARDWARE_ERROR_STATUS, 1, signed=False),
                  Field("torque_enable", Reg.TORQUE_ENABLE, 1, signed=False)))
    if full.size <= slots_left:
        return full
    return Block((Field("position", Reg.PRESENT_POSITION, 4),
                  Field("velocity", Reg.PRESENT_VELOCITY, 2),
                  Field("load", load, 2),
                  Field("temperature", Reg.PRESENT_TEMPERATURE, 1, signed=False),
                  Field("hw_error", Reg.HARDWARE_ERROR_STATUS, 1, signed=False)))


P1_COMMAND_ADDRESS: Final = 26
P1_TELEMETRY_ADDRESS: Final = 24


def _p1_blocks(model: ServoModel) -> tuple[Block, Block]:
    if model.family is Family.AX:
        head = (Field("cw_margin", Reg.CW_COMPLIANCE_MARGIN, 1, signed=False),
                Field("ccw_margin", Reg.CCW_COMPLIANCE_MARGIN, 1, signed=False),
                Field("cw_slope", Reg.CW_COMPLIANCE_SLOPE, 1, signed=False),
                Field("ccw_slope", Reg.CCW_COMPLIANCE_SLOPE, 1, signed=False))
    else:
        head = (Field("d_gain", Reg.D_GAIN, 1, signed=False),
                Field("i_gain", Reg.I_GAIN, 1, signed=False),
                Field("p_gain", Reg.P_GAIN, 1, signed=False),
                Field("reserved", Reg.P_GAIN, 1, offset=1, signed=False))
    command = Block((*head,
                     Field("goal_position", Reg.GOAL_POSITION, 2, signed=False),
                     Field("moving_speed", Reg.MOVING_SPEED, 2, signed=False),
                     Field("torque_limit", Reg.TORQUE_LIMIT, 2, signed=False)))
    telemetry = Block((Field("torque_enable", Reg.TORQUE_ENABLE, 1, signed=False),
                       Field("skip", Reg.LED, 11, signed=False),
                       Field("position", Reg.PRESENT_POSITION, 2, signed=False),
                       Field("speed_p1", Reg.PRESENT_SPEED, 2, signed=False),
                       Field("load_p1", Reg.PRESENT_LOAD, 2, signed=False),
                       Field("voltage", Reg.PRESENT_VOLTAGE, 1, signed=False),
                       Field("temperature", Reg.PRESENT_TEMPERATURE, 1, signed=False)))
    return command, telemetry


def default_mode(model: ServoModel) -> int:
    """Current-based position control where the model has current sensing (the effort
    limit is then a current: torque-limited, compliant), else position control."""
    if model.family is Family.X and MODE_CURRENT_BASED_POSITION in model.operating_modes \
            and model.has(Reg.GOAL_CURRENT):
        return MODE_CURRENT_BASED_POSITION
    return MODE_POSITION


def servo_layout(model: ServoModel, mode: int | None = None) -> ServoLayout:
    """The blocks of one servo and where they sit (see the module docstring)."""
    mode = default_mode(model) if mode is None else mode
    if model.family is Family.X:
        bank = model.indirect[0]
        command, effort = _x_command(model, mode)
        telemetry = _x_telemetry(model, bank.count - command.size)
        if command.size + telemetry.size > bank.count:
            raise ControlTableError(f"{model.name}: blocks of {command.size} + "
                                    f"{telemetry.size} bytes exceed {bank.count} slots")
        return ServoLayout(model=model, mode=mode, command=command, telemetry=telemetry,
                           command_address=bank.data_start,
                           telemetry_address=bank.data_start + command.size,
                           command_slot=bank.first, telemetry_slot=bank.first + command.size,
                           effort_register=effort)
    command, telemetry = _p1_blocks(model)
    return ServoLayout(model=model, mode=MODE_POSITION, command=command, telemetry=telemetry,
                       command_address=P1_COMMAND_ADDRESS,
                       telemetry_address=P1_TELEMETRY_ADDRESS)


# ---------------------------------------------------------------------------------------
# Groups and the budget
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class SyncGroup:
    """Servos (indices into the robot's joints) streamed by one Sync Write and one read.
    ``layouts`` are per member (same addresses and sizes, possibly different targets)."""

    protocol: int
    members: tuple[int, ...]
    ids: tuple[int, ...]
    layouts: tuple[ServoLayout, ...]
    read: str  # "fast_sync" | "sync" | "bulk" | "single"

    @property
    def layout(self) -> ServoLayout:
        """The first member's layout (addresses and sizes are the group's)."""
        return self.layouts[0]

    @property
    def command_length(self) -> int:
        return self.layout.command.size

    @property
    def telemetry_length(self) -> int:
        return self.layout.telemetry.size


def plan_groups(models: Sequence[ServoModel], ids: Sequence[int], *,
                firmware: Mapping[int, int] | None = None,
                modes: Sequence[int | None] | None = None,
                allow_fast: bool = True) -> tuple[SyncGroup, ...]:
    """Group servos by layout (see the module docstring), in order of first appearance."""
    layouts = [servo_layout(m, None if modes is None else modes[k])
               for k, m in enumerate(models)]
    order: list[tuple[object, ...]] = []
    members: dict[tuple[object, ...], list[int]] = {}
    for k, lay in enumerate(layouts):
        members.setdefault(lay.key, []).append(k)
        if lay.key not in order:
            order.append(lay.key)
    groups = []
    for key in order:
        ks = members[key]
        lay = layouts[ks[0]]
        m = lay.model
        if m.protocol == 2:
            fw = firmware or {}
            fast = allow_fast and all(
                models[k].fast_read_ok(fw.get(ids[k], models[k].firmware_version)) for k in ks)
            read = "fast_sync" if fast else "sync"
        else:
            read = "bulk" if m.family is Family.MX1 else "single"
        groups.append(SyncGroup(protocol=m.protocol, members=tuple(ks),
                                ids=tuple(ids[k] for k in ks),
                                layouts=tuple(layouts[k] for k in ks), read=read))
    return tuple(groups)


@dataclass(frozen=True)
class GroupBudget:
    ids: tuple[int, ...]
    read: str
    write_bytes: int
    read_request_bytes: int
    read_reply_bytes: int
    replies: int

    @property
    def total_bytes(self) -> int:
        return self.write_bytes + self.read_request_bytes + self.read_reply_bytes


@dataclass(frozen=True)
class Budget:
    """Bytes per cycle and the loop rate the wire allows at ``baud_bps``."""

    baud_bps: int
    return_delay_us: float
    groups: tuple[GroupBudget, ...]

    @property
    def bytes_per_cycle(self) -> int:
        return sum(g.total_bytes for g in self.groups)

    @property
    def replies_per_cycle(self) -> int:
        return sum(g.replies for g in self.groups)

    @property
    def wire_time_s(self) -> float:
        return (self.bytes_per_cycle * 10.0 / self.baud_bps
                + self.replies_per_cycle * self.return_delay_us * 1e-6)

    @property
    def max_rate_hz(self) -> float:
        return 1.0 / self.wire_time_s

    def to_json(self) -> dict[str, object]:
        return {"baud_bps": self.baud_bps, "return_delay_us": self.return_delay_us,
                "bytes_per_cycle": self.bytes_per_cycle, "wire_time_ms": self.wire_time_s * 1e3,
                "max_rate_hz": self.max_rate_hz,
                "groups": [{"ids": list(g.ids), "read": g.read, "write_bytes": g.write_bytes,
                            "read_request_bytes": g.read_request_bytes,
                            "read_reply_bytes": g.read_reply_bytes} for g in self.groups]}


def group_budget(g: SyncGroup) -> GroupBudget:
    n, lw, lr = len(g.ids), g.command_length, g.telemetry_length
    if g.protocol == 2:
        write = 14 + n * (1 + lw)
        if g.read == "fast_sync":
            return GroupBudget(g.ids, g.read, write, 14 + n, 8 + n * (lr + 4), 1)
        return GroupBudget(g.ids, g.read, write, 14 + n, n * (11 + lr), n)
    write = 8 + n * (1 + lw)
    if g.read == "bulk":
        return GroupBudget(g.ids, g.read, write, 7 + 3 * n, n * (6 + lr), n)
    return GroupBudget(g.ids, g.read, write, 8 * n, n * (6 + lr), n)


def budget(groups: Sequence[SyncGroup], baud_bps: int, return_delay_us: float = 0.0) -> Budget:
    """The wire cost of one cycle of ``groups`` at ``baud_bps`` (stuffing ignored)."""
    return Budget(baud_bps, return_delay_us, tuple(group_budget(g) for g in groups))


__all__ = [
    "P1_COMMAND_ADDRESS", "P1_TELEMETRY_ADDRESS", "Block", "Budget", "Field", "GroupBudget",
    "ServoLayout", "SyncGroup", "budget", "default_mode", "group_budget", "plan_groups",
    "servo_layout",
]
