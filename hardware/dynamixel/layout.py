"""The wire layout: what is streamed each control cycle, where it sits, its packets and their cost.

Per servo one command block (Goal Position, gains, an effort limit) and one telemetry block
(present values, errors), made contiguous with indirect addressing on X servos; servos are
grouped by layout (:class:`SyncGroup`: one Sync Write and one (Fast) Sync Read per group
per cycle). :class:`GroupPackets` and :class:`PacketTable` build and parse a group's cycle
packets with numpy (byte for byte the SDK's); :func:`budget` counts a cycle's bytes and the
loop rate the wire allows (thesis 7.5's control step on a Dynamixel bus). The blocks per
model, the grouping and the byte counts: docs/hardware.md, "The device layer".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.control_table import (
    MODE_CURRENT_BASED_POSITION,
    MODE_POSITION,
    Family,
    Reg,
    ServoModel,
)
from aer_robot.hardware.dynamixel.errors import ControlTableError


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


XL320_COMMAND_ADDRESS: Final = 27


def _xl320_blocks() -> tuple[Block, Block]:
    """XL-320 (Protocol 2, its own table): D/I/P (27-29), Goal Position, Moving Speed; no
    Torque Limit, which sits past the reserved byte 34 that a Protocol 2 write may not span.
    Telemetry from Torque Enable (24) to Present Temperature (46), reserved 43-44 read."""
    command = Block((Field("d_gain", Reg.D_GAIN, 1, signed=False),
                     Field("i_gain", Reg.I_GAIN, 1, signed=False),
                     Field("p_gain", Reg.P_GAIN, 1, signed=False),
                     Field("goal_position", Reg.GOAL_POSITION, 2, signed=False),
                     Field("moving_speed", Reg.MOVING_SPEED, 2, signed=False)))
    telemetry = Block((Field("torque_enable", Reg.TORQUE_ENABLE, 1, signed=False),
                       Field("skip", Reg.LED, 12, signed=False),
                       Field("position", Reg.PRESENT_POSITION, 2, signed=False),
                       Field("speed_p1", Reg.PRESENT_SPEED, 2, signed=False),
                       Field("load_p1", Reg.PRESENT_LOAD, 2, signed=False),
                       Field("skip2", Reg.PRESENT_LOAD, 2, offset=2, signed=False),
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
    if model.family is Family.MX1 and model.protocol == 2:
        command, telemetry = _xl320_blocks()
        return ServoLayout(model=model, mode=MODE_POSITION, command=command,
                           telemetry=telemetry, command_address=XL320_COMMAND_ADDRESS,
                           telemetry_address=P1_TELEMETRY_ADDRESS)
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



# ---------------------------------------------------------------------------------------
# The cycle's packets
# ---------------------------------------------------------------------------------------

class GroupPackets:
    """One Protocol 2 group's cycle packets, built and parsed with numpy.

    The Sync Write's header (through the block length) is fixed, so a cycle's packet is that
    header, the entries' bytes and the CRC (:func:`~aer_robot.hardware.dynamixel.protocol.crc16`,
    vectorised); an entry that needs byte stuffing goes through
    :func:`~aer_robot.hardware.dynamixel.protocol.encode_p2`. The
    Fast Sync Read request is fixed; its reply has a fixed length (8 + N (L + 4)) and is one
    numpy record array: per device ERR, ID, the telemetry block and the running CRC.
    """

    def __init__(self, group: SyncGroup, tel_dtype: np.dtype[Any]) -> None:
        lay = group.layout
        n = len(group.ids)
        self.ids = np.array(group.ids, dtype=np.uint8)
        self.id_bytes = bytes(group.ids)
        self.sw_params = (lay.command_address.to_bytes(2, "little")
                          + lay.command.size.to_bytes(2, "little"))
        length = 1 + len(self.sw_params) + n * (1 + lay.command.size) + 2
        self.sw_head = (P.HEADER2 + bytes([P.BROADCAST_ID, length & 0xFF, length >> 8,
                                           P.SYNC_WRITE]) + self.sw_params)
        self.read_request = P.encode_p2(
            P.BROADCAST_ID, P.FAST_SYNC_READ,
            lay.telemetry_address.to_bytes(2, "little")
            + lay.telemetry.size.to_bytes(2, "little") + bytes(group.ids))
        self.reply_len = 8 + n * (lay.telemetry.size + 4)
        self.reply_head = P.HEADER2 + bytes([P.BROADCAST_ID, (self.reply_len - 7) & 0xFF,
                                             (self.reply_len - 7) >> 8, P.STATUS])
        self.row_dtype = np.dtype([("err", "u1"), ("id", "u1"), ("tel", tel_dtype),
                                   ("crc", "<u2")])
        assert self.row_dtype.itemsize == lay.telemetry.size + 4

    def sync_write(self, entries: NDArray[Any]) -> bytes:
        body = self.sw_head + entries.tobytes()
        if b"\xff\xff\xfd" in body[7:]:
            return P.encode_p2(P.BROADCAST_ID, P.SYNC_WRITE, self.sw_params + body[12:])
        crc = P.crc16(body)
        return body + bytes((crc & 0xFF, crc >> 8))

    def parse(self, buf: bytes | bytearray) -> NDArray[Any] | None:
        """The telemetry records of a complete reply; None when it is damaged (length,
        header, CRC or the servos' IDs)."""
        if len(buf) != self.reply_len or not buf.startswith(self.reply_head):
            return None
        if P.crc16(memoryview(buf)[:-2]) != (buf[-2] | (buf[-1] << 8)):
            return None
        if buf[9::self.row_dtype.itemsize] != self.id_bytes:
            return None
        rows = np.frombuffer(buf, dtype=self.row_dtype, offset=8)
        return rows["tel"]


class PacketTable:
    """Every cycle's Sync Write packets of a performance
    (:meth:`aer_robot.hardware.stream_bus.StreamBus.build_packets`), kept as one uint8 array per
    group
    (about the packets' size in memory) with the CRCs computed vectorised, in blocks of
    cycles; ``table[k]`` is cycle k's bytes. A cycle whose entries need byte stuffing is
    built by :meth:`GroupPackets.sync_write`."""

    BLOCK: Final = 4096  # cycles per vectorised CRC pass (bounds its temporary memory)

    def __init__(self, paths: Sequence[GroupPackets], entries: Sequence[NDArray[Any]]) -> None:
        self.paths = list(paths)
        self.entries = list(entries)
        self.n = int(entries[0].shape[0]) if entries else 0
        self.bodies: list[NDArray[np.uint8]] = []
        self.stuff: list[NDArray[np.bool_]] = []
        for w, e in zip(self.paths, self.entries, strict=True):
            head = len(w.sw_head)
            body = np.empty((self.n, head + e.dtype.itemsize * e.shape[1] + 2), dtype=np.uint8)
            body[:, :head] = np.frombuffer(w.sw_head, dtype=np.uint8)
            body[:, head:-2] = e.view(np.uint8).reshape(self.n, -1)
            for k0 in range(0, self.n, self.BLOCK):
                blk = body[k0:k0 + self.BLOCK]
                crc = P.crc16_rows(blk[:, :-2])
                blk[:, -2] = crc & 0xFF
                blk[:, -1] = crc >> 8
            x = body[:, 7:-2]  # instruction to the last parameter
            self.stuff.append(((x[:, :-2] == 0xFF) & (x[:, 1:-1] == 0xFF)
                               & (x[:, 2:] == 0xFD)).any(axis=1))
            self.bodies.append(body)

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, k: int) -> bytes:
        return b"".join(w.sync_write(e[k]) if stuff[k] else body[k].tobytes()
                        for w, e, body, stuff in zip(self.paths, self.entries, self.bodies,
                                                     self.stuff, strict=True))


def command_dtype(layout: ServoLayout) -> np.dtype[Any]:
    """numpy structured dtype of one sync-write entry: ID then the command block."""
    fields: list[tuple[str, str]] = [("id", "u1")]
    for f in layout.command.fields:
        code = {1: "i1", 2: "<i2", 4: "<i4"}[f.size] if f.signed else \
            {1: "u1", 2: "<u2", 4: "<u4"}[f.size]
        fields.append((f.name, code))
    return np.dtype(fields)


def telemetry_dtype(layout: ServoLayout) -> np.dtype[Any]:
    """numpy structured dtype of one servo's telemetry block (a field of another size than
    1, 2 or 4 bytes is kept as raw bytes)."""
    fields: list[tuple[str, Any]] = []
    for f in layout.telemetry.fields:
        if f.size in (1, 2, 4):
            code = {1: "i1", 2: "<i2", 4: "<i4"}[f.size] if f.signed else \
                {1: "u1", 2: "<u2", 4: "<u4"}[f.size]
            fields.append((f.name, code))
        else:
            fields.append((f.name, ("u1", f.size)))
    return np.dtype(fields)


__all__ = [
    "P1_COMMAND_ADDRESS", "P1_TELEMETRY_ADDRESS", "Block", "Budget", "Field", "GroupBudget",
    "GroupPackets", "PacketTable", "ServoLayout", "SyncGroup", "budget", "command_dtype",
    "default_mode", "group_budget", "plan_groups", "servo_layout", "telemetry_dtype",
]
