"""The streaming bus: set-up for streaming and the per-cycle I/O on the dynamixel-sdk (thesis 7.5).

:class:`StreamBus` sets a robot's servos up (torque off, Return Delay 0, modes, position
limits, the indirect tables of :mod:`aer_robot.hardware.dynamixel.layout`, watchdog cleared, RAM
gains
written and read back), then each cycle sends one Sync Write and one (Fast) Sync Read per
layout group: on Protocol 2 on the direct wire path (the layout's
:class:`~aer_robot.hardware.dynamixel.layout.GroupPackets` on the SDK's ``PortHandler``, replies
awaited in ``select``), else through the SDK's groups. docs/hardware.md, "Streaming" and
"The cycle's wire path", says how and why.
"""

from __future__ import annotations

import contextlib
import os
import select
import termios
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import dynamixel_sdk as sdk
import numpy as np
from numpy.typing import ArrayLike, NDArray

from aer_robot.arrays import FloatArray
from aer_robot.hardware.client import COMM_SUCCESS, Bus
from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.control_table import Family, Reg, ServoModel
from aer_robot.hardware.dynamixel.layout import (
    GroupPackets,
    PacketTable,
    ServoLayout,
    SyncGroup,
    command_dtype,
    plan_groups,
    telemetry_dtype,
)
from aer_robot.hardware.errors import CommError, ControlTableError, ServoError, SetupError
from aer_robot.hardware.telemetry_decode import Telemetry, decode_records

PTY_SPIN_S: Final = 3e-4  # StreamBus's default polling window on a pseudo-terminal
#: while a bus watchdog is armed, no wait for one reply may be longer than this share of the
#: watchdog time, and a diagnosis re-sends the goals between its pings: a lost reply never
#: starves the other servos into a trip (issue 17)
WATCHDOG_WAIT_SHARE: Final = 0.4


@dataclass
class _GroupIO:
    group: SyncGroup
    writer: Any
    reader: Any
    direction: FloatArray
    zero: FloatArray
    dtype: np.dtype[Any]
    tel_dtype: np.dtype[Any]
    ids: list[int] = field(default_factory=list)
    load_scale: FloatArray = field(default_factory=lambda: np.zeros(0))
    members: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    # the direct wire path (see StreamBus's docstring); None: through the SDK's groups
    wire: GroupPackets | None = None


class StreamBus:
    """The streaming side of a :class:`Bus` for a robot's servos (see the module doc).

    ``models``, ``ids``, ``direction``, ``zero_offset_rad``: per joint (joint order).
    ``wire``: the cycle's packets on the direct wire path (docs/hardware.md) rather than
    the SDK's groups. ``spin_s``: poll for a reply from this long before its wire time is
    over to twice this long after (0: always sleep in ``select``): a sleeping process
    wakes 50-100 us after the bytes arrive, a few percent of a 4 Mbps cycle. Default:
    :data:`PTY_SPIN_S` on a pseudo-terminal (the emulated bus), 0 on a USB adapter, whose
    latency timer delays every reply by a millisecond or more anyway.
    """

    def __init__(self, bus: Bus, models: Sequence[ServoModel], ids: Sequence[int], *,
                 direction: ArrayLike | None = None,
                 zero_offset_rad: ArrayLike | None = None,
                 modes: Sequence[int | None] | None = None, allow_fast: bool = True,
                 wire: bool = True, spin_s: float | None = None) -> None:
        self.bus = bus
        self.models = tuple(models)
        self.ids = tuple(ids)
        self.n = len(self.ids)
        self.direction = np.ones(self.n) if direction is None else np.asarray(direction, float)
        if not np.all(np.isin(self.direction, (-1.0, 1.0))):
            raise ControlTableError(f"directions must be +1 or -1: {self.direction}")
        self.zero = np.zeros(self.n) if zero_offset_rad is None else \
            np.asarray(zero_offset_rad, float)
        fw = {sid: bus.firmware.get(sid, m.firmware_version)
              for sid, m in zip(self.ids, self.models, strict=True)}
        self.groups = plan_groups(self.models, self.ids, firmware=fw, modes=modes,
                                  allow_fast=allow_fast)
        self._io: list[_GroupIO] = []
        for g in self.groups:
            lay = g.layout
            writer = sdk.GroupSyncWrite(bus.port, bus.ph, lay.command_address,
                                        lay.command.size)
            reader: Any = None
            if g.read in ("fast_sync", "sync"):
                reader = sdk.GroupSyncRead(bus.port, bus.ph, lay.telemetry_address,
                                           lay.telemetry.size)
                for sid in g.ids:
                    reader.addParam(sid)
            elif g.read == "bulk":
                reader = sdk.GroupBulkRead(bus.port, bus.ph)
                for sid in g.ids:
                    reader.addParam(sid, lay.telemetry_address, lay.telemetry.size)
            members = np.array(g.members)
            load_scale = np.array([
                (m.current_unit_a if (m.current_unit_a is not None
                                      and gl.telemetry.has("load")
                                      and gl.telemetry.field("load").register
                                      == Reg.PRESENT_CURRENT) else 1e-3)
                for m, gl in ((self.models[k], g.layouts[j]) for j, k in enumerate(g.members))])
            tel_dtype = telemetry_dtype(lay)
            direct = (GroupPackets(g, tel_dtype) if wire and bus.protocol == 2
                      and g.read == "fast_sync" else None)
            self._io.append(_GroupIO(g, writer, reader, self.direction[members],
                                     self.zero[members], command_dtype(lay),
                                     tel_dtype, list(g.ids), load_scale,
                                     members.astype(np.intp), direct))
        self._pending_tx: tuple[int, int] | None = None
        self._watchdog_reader: Any = None
        #: the armed bus watchdog (0: none) and the reply wait it allows (see
        #: :data:`WATCHDOG_WAIT_SHARE`); the last cycle's Sync Writes, to re-send
        self.watchdog_s = 0.0
        self.reply_timeout_s = bus.reply_timeout_s
        self.keepalives = 0
        self._last_wire_writes = b""
        self._last_sdk_writes: list[tuple[int, int, bytes]] = []
        self._deadline_s = 0.0
        self._expected_s = 0.0
        if spin_s is None:
            # a pseudo-terminal (the emulated bus) delivers bytes the moment they are
            # written; through a USB adapter they come a latency-timer tick (>= 1 ms) later,
            # so polling near the wire time would only burn the core
            pty = os.path.realpath(bus.port_name).startswith("/dev/pts/")
            spin_s = PTY_SPIN_S if pty else 0.0
        self.spin_s = float(spin_s)
        if any(io.wire is not None for io in self._io):
            P.warm_up()

    @property
    def layouts(self) -> list[ServoLayout]:
        """Per joint, its layout."""
        return [self.layout_of(k) for k in range(self.n)]

    def layout_of(self, k: int) -> ServoLayout:
        for g in self.groups:
            if k in g.members:
                return g.layouts[g.members.index(k)]
        raise ControlTableError(f"joint {k} is in no group")

    # ----- setup ---------------------------------------------------------------------
    def check_servos(self) -> None:
        """Ping every servo and compare with the config; raises :class:`SetupError` that
        lists the missing IDs and wrong models."""
        missing, wrong = [], []
        for sid, m in zip(self.ids, self.models, strict=True):
            try:
                info = self.bus.ping(sid)
            except CommError:
                missing.append(sid)
                continue
            if info.model is None or info.model.model_number != m.model_number:
                wrong.append((sid, m.name, info.model_name))
        if missing or wrong:
            parts = []
            if missing:
                parts.append(f"no answer from IDs {missing}")
            if wrong:
                parts.append("wrong models " + ", ".join(f"ID {s}: expected {e}, found {f}"
                                                         for s, e, f in wrong))
            raise SetupError("the bus does not match the robot config: " + "; ".join(parts),
                             missing=missing, wrong_model=wrong)

    def setup(self, *, position_limits_rad: Sequence[tuple[float, float]] | None = None,
              status_return_level: int = 2) -> list[str]:
        """Prepare every servo for streaming (torque left off); returns what was changed.

        Torque off; Return Delay Time 0; Status Return Level (on Protocol 1 each of these
        three in one Sync Write to all servos, :meth:`Bus.write_all`); Operating Mode (X);
        Min/Max Position Limit from the joint limits (X position mode); Bus Watchdog 0;
        the indirect address table; profile velocity/acceleration 0 (the host plans the
        motion). EEPROM items are written only when they differ.
        """
        from aer_robot.hardware.dynamixel.units import rad_to_pulses

        b = self.bus
        changes: list[str] = []
        p1 = b.protocol == 1
        if p1:
            # the registers every servo gets the same value of: one Sync Write each
            b.write_all(self.ids, Reg.TORQUE_ENABLE, 0)
            for reg, value, text in ((Reg.RETURN_DELAY_TIME, 0, "return delay 0"),
                                     (Reg.STATUS_RETURN_LEVEL, status_return_level,
                                      f"status return level {status_return_level}")):
                differ = [sid for sid in self.ids if b.read(sid, reg) != value]
                b.write_all(differ, reg, value)
                changes += [f"ID {sid}: {text}" for sid in differ]
        for k, (sid, m) in enumerate(zip(self.ids, self.models, strict=True)):
            lay = self.layout_of(k)
            if not p1:
                b.write(sid, Reg.TORQUE_ENABLE, 0)
                if b.write_if_different(sid, Reg.RETURN_DELAY_TIME, 0):
                    changes.append(f"ID {sid}: return delay 0")
                if b.write_if_different(sid, Reg.STATUS_RETURN_LEVEL, status_return_level):
                    changes.append(f"ID {sid}: status return level {status_return_level}")
            if m.family is Family.X:
                if b.write_if_different(sid, Reg.OPERATING_MODE, lay.mode):
                    changes.append(f"ID {sid}: operating mode {lay.mode}")
                if position_limits_rad is not None:
                    lo, hi = position_limits_rad[k]
                    p = rad_to_pulses([lo, hi], m, direction=self.direction[k],
                                      zero_offset_rad=self.zero[k])
                    plo, phi = int(min(p)) - 8, int(max(p)) + 8
                    plo, phi = max(plo, 0), min(phi, 4095)
                    if b.write_if_different(sid, Reg.MIN_POSITION_LIMIT, plo):
                        changes.append(f"ID {sid}: min position limit {plo}")
                    if b.write_if_different(sid, Reg.MAX_POSITION_LIMIT, phi):
                        changes.append(f"ID {sid}: max position limit {phi}")
                b.write(sid, Reg.BUS_WATCHDOG, 0)
                b.write(sid, Reg.PROFILE_VELOCITY, 0)
                b.write(sid, Reg.PROFILE_ACCELERATION, 0)
                self._write_indirect(sid, m, lay)
        return changes

    def _write_indirect(self, sid: int, model: ServoModel, lay: ServoLayout) -> None:
        """Indirect Address n.. := the command block's targets, then the telemetry's;
        one write per block (the addresses are contiguous 2-byte items)."""
        b = self.bus
        for slot, block in ((lay.command_slot, lay.command), (lay.telemetry_slot,
                                                              lay.telemetry)):
            targets = block.targets(model)
            start = model[f"indirect_address_{slot}"].address
            data = b"".join(t.to_bytes(2, "little") for t in targets)
            b.write_raw(sid, start, data)
            back = b.read_raw(sid, start, len(data))
            if back != data:
                raise SetupError(f"ID {sid}: indirect address table did not stick "
                                 f"(wrote {data.hex()}, read {back.hex()})")

    def verify_command(self, k: int, expected: Mapping[str, int]) -> None:
        """Read back command registers of joint ``k`` (by register name) and raise if any
        differs: gains silently not applied (dynamixel_hardware #57) fail loudly here."""
        sid = self.ids[k]
        for reg, val in expected.items():
            got = self.bus.read(sid, reg)
            if got != int(val):
                raise SetupError(f"ID {sid}: {reg} reads {got} after writing {val}")

    def arm_watchdog(self, timeout_s: float) -> None:
        """Bus Watchdog on every X servo (they stop if the host falls silent), all by the
        same packets on Protocol 2: a Sync Write of 0 (clears a trip), one of the timeout,
        then :meth:`watchdog_state` checks them; a servo that does not read armed is
        written alone. Armed one write and status at a time, the first servos' watchdogs
        ran while the others were written, and a loaded host took longer over a rig of
        many servos than the watchdog allows (issue 17)."""
        from aer_robot.hardware.dynamixel.units import watchdog_s_to_units

        units = watchdog_s_to_units(timeout_s)
        ids = self.watchdog_ids
        if ids and self.bus.protocol == 2:
            addr = 98  # Bus Watchdog, the same address on every X-series table
            for value in (0, units) if units else (0,):
                w = sdk.GroupSyncWrite(self.bus.port, self.bus.ph, addr, 1)
                for sid in ids:
                    w.addParam(sid, [value])
                w.txPacket()
            state = self.watchdog_state()
            ids = [sid for sid in ids if state.get(sid) != units]
        for sid in ids:
            self.bus.write(sid, Reg.BUS_WATCHDOG, 0)
            if units:
                self.bus.write(sid, Reg.BUS_WATCHDOG, units)
        self._bound_waits(timeout_s if units and self.watchdog_ids else 0.0)

    def disarm_watchdog(self) -> None:
        for sid, m in zip(self.ids, self.models, strict=True):
            if m.family is Family.X:
                with contextlib.suppress(CommError, ServoError):
                    self.bus.write(sid, Reg.BUS_WATCHDOG, 0)
        self._bound_waits(0.0)

    def _bound_waits(self, watchdog_s: float) -> None:
        """With a bus watchdog of ``watchdog_s`` armed (0: none), every wait for a reply,
        the wire path's and the SDK's, is at most :data:`WATCHDOG_WAIT_SHARE` of it."""
        self.watchdog_s = watchdog_s
        full_s = self.bus.reply_timeout_s
        self.reply_timeout_s = min(full_s, WATCHDOG_WAIT_SHARE * watchdog_s) \
            if watchdog_s > 0 else full_s
        self.bus.port.reply_timeout_ms = 1e3 * self.reply_timeout_s

    def resend_commands(self) -> None:
        """The last cycle's Sync Writes again (the same goals, no reply): what feeds the
        other servos' bus watchdogs while the streamer waits on a lost one."""
        if self._last_wire_writes:
            self._write(self._last_wire_writes, self.ids)
        ph, port = self.bus.ph, self.bus.port
        for addr, size, raw in self._last_sdk_writes:
            ph.syncWriteTxOnly(port, addr, size, raw, len(raw))
        self.keepalives += 1

    @property
    def watchdog_ids(self) -> list[int]:
        """The servos that have a Bus Watchdog (X series, Protocol 2); Protocol 1 has none."""
        return [sid for sid, m in zip(self.ids, self.models, strict=True)
                if m.family is Family.X]

    def watchdog_state(self) -> dict[int, int | None]:
        """Bus Watchdog (address 98) of every servo that has one, in one Sync Read: -1 after
        a trip (the servo has stopped where it was and refuses goal writes until 0 is
        written), else the armed value (20 ms units, 0 off); None where no reply came
        (read again one by one). Call between cycles, when no read is in flight."""
        ids = self.watchdog_ids
        if not ids or self.bus.protocol != 2:
            return {}
        addr = 98  # Bus Watchdog, the same address on every X-series table
        if self._watchdog_reader is None:
            self._watchdog_reader = sdk.GroupSyncRead(self.bus.port, self.bus.ph, addr, 1)
            for sid in ids:
                self._watchdog_reader.addParam(sid)
        reader = self._watchdog_reader
        result = reader.txRxPacket()
        out: dict[int, int | None] = {}
        for sid in ids:
            raw: int | None = None
            if result == COMM_SUCCESS and reader.isAvailable(sid, addr, 1):
                raw = int(reader.getData(sid, addr, 1))
            else:
                value, r1, _err = self.bus.ph.read1ByteTxRx(self.bus.port, sid, addr)
                raw = int(value) if r1 == COMM_SUCCESS else None
            out[sid] = None if raw is None else (raw - 256 if raw >= 128 else raw)
        return out

    def torque(self, on: bool) -> None:
        self.bus.torque(self.ids, on)

    # ----- per cycle -----------------------------------------------------------------
    def command_arrays(self) -> list[NDArray[Any]]:
        """One zeroed structured array per group (IDs filled in): fill and :meth:`send`."""
        out = []
        for io in self._io:
            a = np.zeros(len(io.ids), dtype=io.dtype)
            a["id"] = io.ids
            out.append(a)
        return out

    def send(self, arrays: Sequence[NDArray[Any]], *, begin_read: bool = False) -> None:
        """One Sync Write per group with the given entries; with ``begin_read``, then
        :meth:`begin_read` (on the wire path in the same write as the Sync Writes).

        The entries are already laid out as the packet's parameters (ID then the block,
        per servo). On the direct wire path every group's packet is built here and all go
        out in one write; otherwise they go to the SDK's ``syncWriteTxOnly`` in one piece,
        which is what ``GroupSyncWrite.txPacket`` calls after assembling the same bytes
        servo by servo.
        """
        ph, port = self.bus.ph, self.bus.port
        out: list[bytes] = []
        sdk_writes = self._last_sdk_writes
        sdk_writes.clear()
        for io, a in zip(self._io, arrays, strict=True):
            if io.wire is not None:
                out.append(io.wire.sync_write(a))
                continue
            g = io.group
            raw = a.tobytes()
            sdk_writes.append((g.layout.command_address, g.layout.command.size, raw))
            result = ph.syncWriteTxOnly(port, g.layout.command_address, g.layout.command.size,
                                        raw, len(raw))
            if result != COMM_SUCCESS:
                raise CommError(f"sync write: {ph.getTxRxResult(result)}", ids=io.ids,
                                result=result)
        writes = self._last_wire_writes = b"".join(out)
        if not begin_read:
            if out:
                self._write(writes, io.ids)
            return
        first = self._io[0] if self._io else None
        if first is not None and first.wire is not None and len(out) == len(self._io):
            # the Sync Writes and the first read request in one write: they reach the
            # bus back to back, as one burst
            result = self._request(first, writes)
            if result != COMM_SUCCESS:
                raise CommError(f"sync write to {self.bus.port_name} failed", ids=first.ids,
                                result=result)
            self._pending_tx = (0, result)
            return
        if out:
            self._write(writes, io.ids)
        self.begin_read()

    def build_packets(self, entries: Sequence[NDArray[Any]]) -> PacketTable | None:
        """The Sync Writes of many cycles at once: ``entries[g]`` is group g's entries for
        every cycle, shape (n_cycles, n_members) of :func:`command_dtype`; returns a
        :class:`PacketTable` (per cycle the bytes of every group's packet). None unless
        every group is on the wire path. Send one with :meth:`send_packet`."""
        if not self._io or any(io.wire is None for io in self._io):
            return None
        paths = [io.wire for io in self._io if io.wire is not None]
        return PacketTable(paths, [np.ascontiguousarray(e, dtype=io.dtype)
                                   for io, e in zip(self._io, entries, strict=True)])

    def send_packet(self, data: bytes) -> None:
        """Send one cycle of :meth:`build_packets` and the first read request, in one write
        (what ``send(arrays, begin_read=True)`` does with entries built there)."""
        first = self._io[0]
        self._last_wire_writes = data
        result = self._request(first, data)
        if result != COMM_SUCCESS:
            raise CommError(f"sync write to {self.bus.port_name} failed", ids=first.ids,
                            result=result)
        self._pending_tx = (0, result)

    def _write(self, data: bytes, ids: Sequence[int]) -> None:
        try:
            written = self.bus.port.writePort(data)
        except OSError as exc:
            raise CommError(f"write to {self.bus.port_name}: {exc}", ids=list(ids),
                            result=sdk.COMM_TX_FAIL) from None
        if written != len(data):
            raise CommError(f"write to {self.bus.port_name}: {written} of {len(data)} bytes",
                            ids=list(ids), result=sdk.COMM_TX_FAIL)

    def read(self) -> Telemetry:
        """One (fast) sync read / bulk read per group, decoded to joint units."""
        self.begin_read()
        return self.finish_read()

    def begin_read(self) -> None:
        """Send the first group's read request and return without waiting for the reply:
        the host can do other work while the request and the replies are on the wire
        (the streamer logs the previous cycle then). :meth:`finish_read` completes it."""
        self._pending_tx = None
        if not self._io:
            return
        io = self._io[0]
        if io.wire is not None:
            self._pending_tx = (0, self._request(io))
        elif io.group.read == "fast_sync":
            self._pending_tx = (0, io.reader.fastSyncReadTxPacket())
        elif io.group.read == "sync":
            self._pending_tx = (0, io.reader.txPacket())

    def finish_read(self) -> Telemetry:
        """Complete the read :meth:`begin_read` started (or do it all) and decode it."""
        return self.decode(self.finish_read_raw())

    def finish_read_raw(self) -> list[tuple[NDArray[Any] | None, int]]:
        """:meth:`finish_read` without the decoding: per group its telemetry records (or
        None) and the SDK result code. :meth:`decode` makes the :class:`Telemetry`; the
        streamer decodes while the next cycle is on the wire."""
        out: list[tuple[NDArray[Any] | None, int]] = []
        pending = self._pending_tx
        self._pending_tx = None
        for gi, io in enumerate(self._io):
            rec: NDArray[Any] | None
            if io.wire is not None:
                sent = pending[1] if pending is not None and pending[0] == gi \
                    else self._request(io)
                got, result = self._receive_raw(io) if sent == COMM_SUCCESS else (None, sent)
                # the next group's request goes out before this reply is checked and
                # parsed: the bus is busy with it meanwhile
                nxt = self._io[gi + 1] if gi + 1 < len(self._io) else None
                pending = (gi + 1, self._request(nxt)) if nxt is not None \
                    and nxt.wire is not None else None
                rec = None
                if got is not None:
                    rec, result = _parsed(io.wire, got)
            else:
                if pending is not None and pending[0] == gi:
                    raw, result = self._finish_group(io, pending[1])
                else:
                    raw, result = self._read_group(io)
                pending = None
                rec = None if raw is None else np.frombuffer(raw, dtype=io.tel_dtype)
            out.append((rec, result))
        return out

    def decode(self, raw: Sequence[tuple[NDArray[Any] | None, int]]) -> Telemetry:
        """The :class:`Telemetry` of :meth:`finish_read_raw`'s records."""
        tel = Telemetry.empty(self.n)
        failed = []
        worst = COMM_SUCCESS
        for gi, (io, (rec, result)) in enumerate(zip(self._io, raw, strict=True)):
            if result != COMM_SUCCESS or rec is None:
                failed.append(gi)
                worst = result
                continue
            decode_records(tel, io.group.layout, rec, io.members, io.direction, io.zero,
                           io.load_scale)
        tel.result = worst
        tel.failed_groups = tuple(failed)
        return tel

    # ----- the direct wire path ------------------------------------------------------
    def _request(self, io: _GroupIO, before: bytes = b"") -> int:
        """Send ``io``'s read request, after ``before`` (the cycle's Sync Writes) in the same
        write; input flushed first, as the SDK's txPacket does."""
        assert io.wire is not None
        port = self.bus.port
        data = before + io.wire.read_request
        fd = port.ser.fd
        try:
            # what the SDK's clearPort and writePort do, without pyserial's extra select
            # per write
            termios.tcflush(fd, termios.TCIFLUSH)
            view = memoryview(data)
            while view:
                try:
                    view = view[os.write(fd, view):]
                except BlockingIOError:
                    if not select.select([], [fd], [], 0.1)[1]:
                        return int(sdk.COMM_TX_FAIL)
        except (OSError, termios.error):
            return int(sdk.COMM_TX_FAIL)
        # the Bus's reply timeout past the wire time (the SDK's: 2 latency timers + 2 ms)
        now = time.monotonic()
        wire_s = 1e-3 * port.tx_time_per_byte * (len(data) + io.wire.reply_len)
        self._expected_s = now + wire_s
        self._deadline_s = now + wire_s + self.reply_timeout_s
        return int(COMM_SUCCESS)

    def _receive_raw(self, io: _GroupIO) -> tuple[bytes | None, int]:
        """Wait for ``io``'s reply (in ``select``, polling only within :attr:`spin_s` of
        its expected arrival): its bytes (not yet checked), or None and the result code."""
        assert io.wire is not None
        w = io.wire
        ser = self.bus.port.ser
        fd = ser.fileno()
        buf = bytearray()
        want = w.reply_len
        while True:
            if len(buf) >= 7:
                start = buf.find(w.reply_head[:5])
                if start > 0:
                    del buf[:start]  # stale bytes before the reply's header
                elif start < 0:
                    del buf[:-4]
                if len(buf) >= 10 and buf.startswith(w.reply_head[:5]):
                    n_bytes = (buf[5] | (buf[6] << 8)) + 7
                    if buf[9] != w.ids[0]:
                        # another group's late reply (its request timed out): skip it
                        if len(buf) < n_bytes:
                            want = n_bytes + w.reply_len
                        else:
                            del buf[:n_bytes]
                            want = w.reply_len
                            continue
                    else:
                        # a chain that broke early is shorter: its LEN says so
                        want = min(w.reply_len, n_bytes)
            if len(buf) >= want:
                break
            now = time.monotonic()
            left = self._deadline_s - now
            if left <= 0:
                return None, int(sdk.COMM_RX_TIMEOUT if not buf else sdk.COMM_RX_CORRUPT)
            # sleep in select until shortly before the reply's wire time is over, then
            # poll for a short window around it (a sleeping process wakes 50-100 us after
            # the bytes arrive), then sleep again up to the timeout
            spin_from = self._expected_s - self.spin_s
            if self.spin_s > 0 and spin_from <= now <= self._expected_s + 2 * self.spin_s:
                if not select.select([fd], [], [], 0)[0]:
                    continue
            elif now < spin_from:
                if not select.select([fd], [], [], spin_from - now)[0]:
                    continue
            elif not select.select([fd], [], [], left)[0]:
                continue
            try:
                chunk = os.read(fd, max(want - len(buf), 1))
            except OSError:
                return None, int(sdk.COMM_RX_FAIL)
            buf += chunk
        if len(buf) > want:
            del buf[want:]
        return bytes(buf), int(COMM_SUCCESS)

    def _receive(self, io: _GroupIO) -> tuple[NDArray[Any] | None, int]:
        """:meth:`_receive_raw`, parsed: the telemetry records or None, the result code."""
        assert io.wire is not None
        got, result = self._receive_raw(io)
        return (None, result) if got is None else _parsed(io.wire, got)

    def _finish_group(self, io: _GroupIO, tx_result: int) -> tuple[bytes | None, int]:
        if tx_result != COMM_SUCCESS:
            return None, tx_result
        r = io.reader
        result = r.fastSyncReadRxPacket() if io.group.read == "fast_sync" else r.rxPacket()
        if result != COMM_SUCCESS:
            return None, result
        return self._gather(io)

    def _gather(self, io: _GroupIO) -> tuple[bytes | None, int]:
        r = io.reader
        L = io.group.layout.telemetry.size
        if io.group.read == "bulk":
            parts = [bytes(r.data_dict[sid][sdk.PARAM_NUM_DATA]) for sid in io.ids]
        else:
            parts = [bytes(r.data_dict[sid]) for sid in io.ids]
        if any(len(p) != L for p in parts):
            return None, sdk.COMM_RX_CORRUPT
        return b"".join(parts), COMM_SUCCESS

    def _read_group(self, io: _GroupIO) -> tuple[bytes | None, int]:
        g, r = io.group, io.reader
        L = g.layout.telemetry.size
        if g.read == "fast_sync":
            result = r.fastSyncRead()
        elif g.read == "sync":
            result = r.txRxPacket()
        elif g.read == "bulk":
            # dynamixel-sdk 4.1.0: GroupBulkRead.txPacket passes one argument too many to
            # Protocol 1's bulkReadTx (TypeError); call that SDK function directly instead
            r.makeParam()
            result = self.bus.ph.bulkReadTx(self.bus.port, r.param, len(r.data_dict) * 3)
            if result == COMM_SUCCESS:
                result = r.rxPacket()
        else:
            chunks = []
            for sid in io.ids:
                data, result, _err = self.bus.ph.readTxRx(self.bus.port, sid,
                                                          g.layout.telemetry_address, L)
                if result != COMM_SUCCESS:
                    return None, result
                chunks.append(bytes(data))
            return b"".join(chunks), COMM_SUCCESS
        if result != COMM_SUCCESS:
            return None, result
        return self._gather(io)

    # ----- diagnosis -----------------------------------------------------------------
    def unresponsive(self, ids: Iterable[int] | None = None, *, tries: int = 3) -> list[int]:
        """Ping ``ids`` (default every servo); the IDs that do not answer ``tries`` pings in
        a row (after a failed group read). A late reply still on its way is drained first,
        and a servo is named only if every try failed: one ping lost to a busy host or a
        descheduled bus process must not name a healthy servo. With a bus watchdog armed
        the last goals go out again before each ping and at the end (a ping feeds only
        its own servo's watchdog) and each ping waits at most the bounded reply timeout,
        so the other servos never go a watchdog time without a packet (issue 17)."""
        port = self.bus.port
        port.is_using = False
        with contextlib.suppress(OSError, ValueError):
            port.clearPort()
        keepalive = self.watchdog_s > 0
        out = []
        for sid in (self.ids if ids is None else tuple(ids)):
            for k in range(max(tries, 1)):
                if keepalive:
                    self.resend_commands()
                _number, result, _ = self.bus.ph.ping(port, sid)
                if result == COMM_SUCCESS:
                    break
                if k + 1 < tries:
                    # drop whatever came late (another servo's reply, a fast read's tail)
                    time.sleep(0.002 * (k + 1))
                    with contextlib.suppress(OSError, ValueError):
                        port.clearPort()
            else:
                out.append(sid)
        if keepalive:
            self.resend_commands()
        return out


def _parsed(wire: GroupPackets, got: bytes) -> tuple[NDArray[Any] | None, int]:
    """A reply's telemetry records and the SDK result code (corrupt when it is damaged)."""
    rec = wire.parse(got)
    return (rec, COMM_SUCCESS) if rec is not None else (None, int(sdk.COMM_RX_CORRUPT))


__all__ = ["PTY_SPIN_S", "StreamBus"]
