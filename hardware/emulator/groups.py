"""Sync Write and Fast Sync Read group-wise on the emulated bus (issue 16.3): a packet to
many servos is parsed once and applied with numpy, with the same result, byte for byte, as
servo by servo (:meth:`.servo.EmulatedServo.write` and ``read``, the fast reply's chain of
CRCs); the plan of a packet is cached and checked against the servos' ``gen``, the ID table
and who hears. Anything else (a reply fault, a servo booting, a shared ID, an error, a
register without a vectorised writer) returns None: the caller goes servo by servo."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.control_table import Family, Reg
from aer_robot.hardware.dynamixel.firmware import Snapshot
from aer_robot.hardware.emulator.faults import FaultKind
from aer_robot.hardware.emulator.servo import EmulatedServo, Fault, _present_names

if TYPE_CHECKING:
    from aer_robot.hardware.emulator.core import BusCore

I64 = NDArray[np.int64]
_REPLY_FAULTS: Final = frozenset({FaultKind.DROP_REPLY, FaultKind.CORRUPT_CRC,
                                  FaultKind.DELAY_REPLY})
MAX_PLANS: Final = 256  # cached packet plans per bus
_LOW: Final = -(1 << 62)
_HIGH: Final = 1 << 62


@dataclass
class _WriteField:
    """One register of a group's command block: where it is in a row, its bounds per
    servo (static range and run-time limits together), where it goes."""

    offset: int  # in the row, after the ID byte
    size: int
    dtype: str
    attrs: tuple[tuple[str, NDArray[np.intp] | None], ...]  # bank array, its rows (None: all)
    factor: NDArray[np.float64]
    lo: I64
    hi: I64


@dataclass
class _WritePlan:
    table: object
    gen: int
    rows: NDArray[np.intp]  # the packet rows of servos on the bus
    idx: NDArray[np.intp]  # their servo indices
    servos: tuple[EmulatedServo, ...]
    fields: tuple[_WriteField, ...]
    goal: bool
    dtype: np.dtype[Any]
    lo: int  # the span of memory the block's registers lie in
    hi: int
    scatter: NDArray[np.intp]  # (k, bytes): each data byte's place in the spans end to end
    columns: NDArray[np.intp]  # the data bytes (after the ID) in that order


@dataclass
class _ReadPlan:
    table: object
    gen: int
    idx: NDArray[np.intp]
    first: int
    ids: NDArray[np.uint8]
    servos: tuple[EmulatedServo, ...]
    lo: int  # the span of memory each servo's registers are gathered from, as one record
    hi: int
    gather: NDArray[np.intp]  # (k, n): each reply byte in the records' bytes
    records: np.dtype[Any]
    # per register: writer, record field, the rows that have it (None: all), servos, arg
    writes: tuple[tuple[str, str, NDArray[np.intp] | None, NDArray[np.intp], Any], ...]
    header: bytes
    first_crc: int


def _gen(servos: Sequence[EmulatedServo]) -> int:
    return sum([s.gen for s in servos])  # each only grows: the sum changes with any


def _members(bus: BusCore, ids: bytes | NDArray[np.uint8]) -> list[int] | None:
    """Per ID the one servo with it (-1: none); None when an ID repeats or is shared."""
    table = bus._by_id if bus._by_id is not None else bus._servo_table()
    ids_l = list(ids)
    if len(set(ids_l)) != len(ids_l):
        return None
    out = []
    for sid in ids_l:
        got = table.get((sid, 2), ())
        if len(got) > 1:
            return None
        out.append(got[0] if got else -1)
    return out


@dataclass
class _Refused:
    """A packet shape that goes servo by servo while nothing changes (not planned again)."""

    table: object
    gen: int
    servos: tuple[EmulatedServo, ...]


def _cached(bus: BusCore, key: tuple[object, ...]) -> _WritePlan | _ReadPlan | _Refused | None:
    """The plan cached for ``key`` while still valid (the ID table and the servos' gen as
    when it was made), else None."""
    plan = bus._group_plans.get(key)
    if not isinstance(plan, (_WritePlan, _ReadPlan, _Refused)) \
            or plan.table is not bus._by_id or plan.gen != _gen(plan.servos):
        return None
    return plan


def _plan(bus: BusCore, key: tuple[object, ...],
          build: Callable[[], _WritePlan | _ReadPlan | None]
          ) -> _WritePlan | _ReadPlan | _Refused:
    """The valid plan cached for ``key``, else ``build()``'s, kept (a shape that must go
    servo by servo is kept as refused, so it is not planned again on every packet)."""
    plan = _cached(bus, key)
    if plan is not None:
        return plan
    if len(bus._group_plans) >= MAX_PLANS:  # a host trying many shapes: start again
        bus._group_plans.clear()
    made = build()
    if made is None:
        if bus._by_id is None:
            bus._servo_table()
        servos = tuple(bus.servos)
        bus._group_plans[key] = refused = _Refused(bus._by_id, _gen(servos), servos)
        return refused
    bus._group_plans[key] = made
    return made


def _reply_faults(bus: BusCore) -> bool:
    return any(f.kind in _REPLY_FAULTS for f in bus.faults)


# ----- Sync Write --------------------------------------------------------------------------

def sync_write(bus: BusCore, addr: int, n: int, body: bytes, now_s: float) -> bool:
    """Apply a Protocol 2 Sync Write's ``body`` (ID + ``n`` bytes per servo) at ``addr``;
    False when it must go servo by servo."""
    if n == 0 or len(body) % (n + 1):
        return False
    ids = body[::n + 1]
    key = ("w", addr, n, ids, bus.host_baud)
    plan = _plan(bus, key, lambda: _write_plan(bus, addr, n, ids))
    if not isinstance(plan, _WritePlan):
        return False
    if not bus._hear_mask(2, now_s)[plan.idx].all():
        return False
    rows = np.frombuffer(body, dtype=plan.dtype)[plan.rows]
    ok = np.ones(len(plan.idx), dtype=bool)
    values = []
    for f in plan.fields:
        v = rows[f"f{f.offset}"].astype(np.int64)
        ok &= (v >= f.lo) & (v <= f.hi)
        values.append(v)
    b = bus.bank
    if plan.goal:
        ok &= ~b.watchdog_tripped[plan.idx]
    okl = ok.tolist()
    all_ok = all(okl)
    # the accepted rows' bytes into each servo's memory lo..hi, scattered with numpy
    lo, hi = plan.lo, plan.hi
    span = np.frombuffer(bytearray(b"".join([s.mem[lo:hi] for s in plan.servos])),
                         dtype=np.uint8)
    data = np.frombuffer(body, dtype=np.uint8).reshape(-1, n + 1)[plan.rows, 1:]
    if all_ok:
        span[plan.scatter] = data[:, plan.columns]
    else:
        span[plan.scatter[ok]] = data[ok][:, plan.columns]
    view, width = span.data, hi - lo
    for j, (s, good) in enumerate(zip(plan.servos, okl, strict=True)):
        if good:
            s.mem[lo:hi] = view[j * width:(j + 1) * width]
    for f, v in zip(plan.fields, values, strict=True):
        scaled = v * f.factor
        for attr, sub in f.attrs:
            arr = getattr(b, attr)
            if sub is None and all_ok:
                arr[plan.idx] = scaled
            elif sub is None:
                arr[plan.idx[ok]] = scaled[ok]
            else:
                keep = sub[ok[sub]]
                arr[plan.idx[keep]] = scaled[keep]
    b.version += sum(okl)
    return True


def _write_plan(bus: BusCore, addr: int, n: int, ids: bytes) -> _WritePlan | None:
    members = _members(bus, ids)
    if members is None:
        return None
    rows = [r for r, i in enumerate(members) if i >= 0]
    idx = [members[r] for r in rows]
    if not idx:
        return None
    servos = tuple(bus.servos[i] for i in idx)
    plans = []
    for s in servos:
        key = (addr, n)
        if key not in s._stream_cache:
            s._stream_cache[key] = s._stream_plan(addr, n)
        entries = s._stream_cache[key]
        if entries is None:
            return None
        plans.append(entries)
    shape = [(e.k0, e.size, e.signed, e.goal) for e in plans[0]]
    if any([(e.k0, e.size, e.signed, e.goal) for e in p] != shape for p in plans):
        return None
    fields = []
    for j, (k0, size, signed, _goal) in enumerate(shape):
        if size not in (1, 2, 4):
            return None
        lo, hi = [], []
        for s, p in zip(servos, plans, strict=True):
            e = p[j]
            r = e.reg
            low = r.lo if r.lo is not None else _LOW
            high = r.hi if r.hi is not None else _HIGH
            if e.limited:
                got = s._limit_cache.get(r.name)
                if got is None:
                    got = s._limit_cache[r.name] = s._limits_now(r)
                if got[0] is not None:
                    low = max(low, got[0])
                if got[1] is not None:
                    high = min(high, got[1])
            lo.append(low)
            hi.append(high)
        by_attr: dict[str, list[int]] = {}
        for row, p in enumerate(plans):
            by_attr.setdefault(p[j].attr, []).append(row)
        attrs = tuple((a, None if len(rows_a) == len(plans) else np.array(rows_a, dtype=np.intp))
                      for a, rows_a in by_attr.items())
        fields.append(_WriteField(
            k0, size, f"<{'i' if signed else 'u'}{size}", attrs,
            np.array([p[j].factor for p in plans]), np.array(lo, dtype=np.int64),
            np.array(hi, dtype=np.int64)))
    dtype = np.dtype({"names": [f"f{f.offset}" for f in fields],
                      "formats": [f.dtype for f in fields],
                      "offsets": [1 + f.offset for f in fields], "itemsize": n + 1})
    # per servo, each data byte's place in its memory lo..hi (all servos' spans end to end)
    places = [[(e.k0 + j, e.reg.address + j) for e in p for j in range(e.size)] for p in plans]
    columns = [c for c, _a in places[0]]
    if any([c for c, _a in pl] != columns for pl in places):
        return None
    first = min(a for pl in places for _c, a in pl)
    end = max(a for pl in places for _c, a in pl) + 1
    scatter = np.array([[j * (end - first) + a - first for _c, a in pl]
                        for j, pl in enumerate(places)], dtype=np.intp)
    return _WritePlan(bus._by_id, _gen(servos), np.array(rows, dtype=np.intp),
                      np.array(idx, dtype=np.intp), servos, tuple(fields),
                      any(e.goal for e in plans[0]), dtype, first, end, scatter,
                      np.array(columns, dtype=np.intp))


# ----- Fast Sync Read ----------------------------------------------------------------------

def _x_writers() -> dict[str, Callable[[Snapshot, NDArray[np.intp], Any, Any], I64]]:
    """Vectorised present values of an X servo (servo.py's ``_build_writers``, the same
    integers): (snapshot, servo indices, argument, the register's bytes now) -> values."""
    def field(name: str) -> Callable[[Snapshot, NDArray[np.intp], Any, Any], I64]:
        return lambda s, i, _a, _m: getattr(s, name)[i]
    return {
        Reg.PRESENT_POSITION: field("position"), Reg.PRESENT_VELOCITY: field("velocity"),
        Reg.PRESENT_PWM: field("pwm"), Reg.PRESENT_INPUT_VOLTAGE: field("voltage"),
        Reg.PRESENT_TEMPERATURE: field("temperature"), Reg.MOVING: field("moving"),
        Reg.HARDWARE_ERROR_STATUS: lambda s, i, _a, _m: s.hw_error[i] & 0xFF,
        Reg.REALTIME_TICK: lambda s, i, _a, _m: np.full(len(i), s.tick_ms, dtype=np.int64),
        Reg.MOVING_STATUS: lambda s, i, _a, _m: s.in_position[i] | 2 * s.moving[i],
        Reg.POSITION_TRAJECTORY: field("traj_pos"), Reg.VELOCITY_TRAJECTORY: field("traj_vel"),
        Reg.PRESENT_CURRENT: lambda s, i, unit, _m: np.rint(s.current_a[i] / unit).astype(
            np.int64),
        Reg.PRESENT_LOAD: lambda s, i, stall, _m: np.minimum(np.maximum(np.rint(
            s.current_a[i] / stall * 1000), -1000.0), 1000.0).astype(np.int64),
        # the registers' own values unless the firmware overrides them
        Reg.TORQUE_ENABLE: lambda s, i, _a, m: np.where(s.torque_off[i], 0, m),
        Reg.BUS_WATCHDOG: lambda s, i, _a, m: np.where(s.watchdog_tripped[i], -1, m),
    }


_X_WRITERS: Final = _x_writers()


def _arg(name: str, s: EmulatedServo) -> float | None:
    m = s.model
    if name == Reg.PRESENT_CURRENT:
        return m.current_unit_a or 1.0
    if name == Reg.PRESENT_LOAD:
        return m.motor.stall_current_a
    return None


def fast_sync_read(bus: BusCore, addr: int, n: int, ids: bytes, now_s: float
                   ) -> list[tuple[int, bytes]] | None:
    """The reply of a Fast Sync Read of ``n`` bytes at ``addr`` from ``ids``, when every
    servo answers without an error and no fault acts on replies; else None."""
    if not ids or _reply_faults(bus):
        return None
    key = ("r", addr, n, ids, bus.host_baud)
    plan = _plan(bus, key, lambda: _read_plan(bus, addr, n, ids))
    if not isinstance(plan, _ReadPlan):
        return None
    if not bus._hear_mask(2, now_s)[plan.idx].all():
        return None
    lo, hi, k = plan.lo, plan.hi, len(plan.idx)
    # each servo's memory lo..hi as one record, its registers as fields
    rec = np.frombuffer(bytearray(b"".join([s.mem[lo:hi] for s in plan.servos])),
                        dtype=plan.records)
    flat: bytes | bytearray
    if plan.writes:
        snap = bus.bank.snapshot()
        for name, field, rows, idx, arg in plan.writes:
            col = rec[field]
            if rows is None:
                col[:] = _X_WRITERS[name](snap, idx, arg, col)
            else:
                col[rows] = _X_WRITERS[name](snap, idx, arg, col[rows])
        flat = rec.tobytes()
        view, width = memoryview(flat), hi - lo
        for j, s in enumerate(plan.servos):
            s.mem[lo:hi] = view[j * width:(j + 1) * width]
    seg = np.empty((k, n + 4), dtype=np.uint8)
    seg[:, 0] = np.where(bus.bank.hw_error[plan.idx] != 0, P.ERR_ALERT, 0)
    seg[:, 1] = plan.ids
    seg[:, 2:n + 2] = rec.view(np.uint8)[plan.gather]
    step = _chain_table(n + 2)
    crcs = []
    c = plan.first_crc
    for h in P.crc16_rows(seg[:, :n + 2]).tolist():
        c = step[c] ^ h
        crcs.append(c)
        c = _AFTER[c]
    e = np.array(crcs, dtype=np.uint16)
    seg[:, n + 2] = e & 0xFF
    seg[:, n + 3] = e >> 8
    return [(plan.first, plan.header + seg.tobytes())]


def _read_plan(bus: BusCore, addr: int, n: int, ids: bytes) -> _ReadPlan | None:
    members = _members(bus, ids)
    if members is None or min(members) < 0:
        return None
    servos = tuple(bus.servos[i] for i in members)
    targets_of, names_of = [], []
    for s in servos:
        m = s.model
        if m.family is not Family.X or not m.fast_read_ok(s.firmware_version) \
                or s.status_return_level < 1:
            return None
        if n <= 0 or addr < 0 or addr + n > m.table_size:
            return None
        t = s._targets(addr, n)
        if isinstance(t, Fault):
            return None
        present = _present_names(m)
        names = {r.name for a in t if (r := m.owner[a]) is not None and r.name in present}
        if not names <= _X_WRITERS.keys():
            return None
        targets_of.append(t)
        names_of.append(names)
    addrs = [a for t in targets_of for a in t]
    regs = [(s.model.by_name[name], j) for j, (s, names) in enumerate(zip(
        servos, names_of, strict=True)) for name in names]
    lo = min(addrs + [r.address for r, _ in regs])
    hi = max([a + 1 for a in addrs] + [r.end for r, _ in regs])
    width = hi - lo
    gather = np.array([[j * width + a - lo for a in t] for j, t in enumerate(targets_of)],
                      dtype=np.intp)
    # one field per register (name, offset, size, signedness), the servos that have it
    groups: dict[tuple[str, int, int, bool], list[int]] = {}
    for r, j in regs:
        if r.size not in (1, 2, 4):
            return None
        groups.setdefault((r.name, r.address - lo, r.size, r.signed), []).append(j)
    spans = sorted({(col, size, signed) for _n, col, size, signed in groups})
    if any(a[0] + a[1] > b[0] for a, b in pairwise(spans)) or \
            len({col for col, _s, _g in spans}) != len(spans):
        return None  # registers overlapping each other
    records = np.dtype({"names": [f"c{col}" for col, _s, _g in spans],
                        "formats": [f"<{'i' if g else 'u'}{size}" for _c, size, g in spans],
                        "offsets": [col for col, _s, _g in spans], "itemsize": width})
    writes = []
    idx = np.array(members, dtype=np.intp)
    for (name, col, _size, _signed), rows in groups.items():
        arg = None
        if name in (Reg.PRESENT_CURRENT, Reg.PRESENT_LOAD):
            arg = np.array([_arg(name, servos[j]) for j in rows])
        rows_a = None if len(rows) == len(servos) else np.array(rows, dtype=np.intp)
        writes.append((name, f"c{col}", rows_a, idx if rows_a is None else idx[rows_a], arg))
    # servo.py's order of the writers (none of them reads what another writes)
    order = {name: k for k, name in enumerate(_X_WRITERS)}
    writes.sort(key=lambda w: order[w[0]])
    length = 1 + len(servos) * (n + 4)
    header = P.HEADER2 + bytes([P.BROADCAST_ID, length & 0xFF, length >> 8, P.STATUS])
    return _ReadPlan(bus._by_id, _gen(servos), idx, members[0],
                     np.frombuffer(bytes(ids), dtype=np.uint8).copy(), servos, lo, hi, gather,
                     records, tuple(writes), header, P.crc16(header))


# ----- the fast reply's chain of CRCs --------------------------------------------------------
# The CRC is linear (init 0, no final XOR): continuing from c over a segment s of L bytes
# gives Z_L(c) ^ crc(s), with Z_L(c) the CRC continued from c over L zero bytes; after a
# segment's CRC e is appended, the running CRC is crc16(e's two bytes, e) = A(e). So each
# segment's CRC is Z_L(A(previous)) ^ crc(segment), crc(segment) for all rows at once.

def _zeros_table(length: int, start: NDArray[np.uint32]) -> NDArray[np.uint32]:
    t = np.array(P._CRC_TABLE, dtype=np.uint32)
    c = start.copy()
    for _ in range(length):
        c = ((c << 8) & 0xFFFF) ^ t[(c >> 8) & 0xFF]
    return c


def _after_table() -> list[int]:
    t = np.array(P._CRC_TABLE, dtype=np.uint32)
    c = np.arange(65536, dtype=np.uint32)
    out = c.copy()
    for b in (c & 0xFF, c >> 8):
        out = ((out << 8) & 0xFFFF) ^ t[((out >> 8) ^ b) & 0xFF]
    return [int(x) for x in out.tolist()]


_AFTER: Final = _after_table()
_CHAIN: dict[int, list[int]] = {}


def _chain_table(length: int) -> list[int]:
    got = _CHAIN.get(length)
    if got is None:
        got = _CHAIN[length] = _zeros_table(length, np.arange(65536, dtype=np.uint32)).tolist()
    return got


__all__ = ["fast_sync_read", "sync_write"]
