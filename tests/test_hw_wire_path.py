"""The streamer's direct wire path (aer_robot.hardware.dynamixel.layout.GroupPackets, driven by
aer_robot.hardware.stream_bus.StreamBus) against the unmodified
dynamixel-sdk: the vectorised CRC agrees with the byte loop and the SDK's updateCRC, the
cycle packets are byte-for-byte what the SDK's GroupSyncWrite / GroupSyncRead send (except
where the entries need byte stuffing, which the SDK 4.1.0 leaves out), and replies parse as
the SDK parses them."""

from __future__ import annotations

import os
import pty
import tty
from pathlib import Path

import dynamixel_sdk as sdk
import numpy as np
import pytest
from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler
from hypothesis import given, settings
from hypothesis import strategies as st

from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.errors import ControlTableError
from aer_robot.hardware.dynamixel.layout import PacketTable
from aer_robot.hardware.emulator import emulated_bus
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.stream_bus import StreamBus
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S, emulated_bus_options


@settings(max_examples=200, deadline=None)
@given(st.binary(min_size=0, max_size=1100), st.integers(0, 0xFFFF))
def test_vectorised_crc_is_the_byte_loop(data: bytes, start: int) -> None:
    assert P.crc16(data, start) == P.crc16_loop(data, start)
    if not start:
        assert P.crc16(data) == Protocol2PacketHandler().updateCRC(0, list(data), len(data))


def test_crc_rows() -> None:
    rng = np.random.default_rng(3)
    rows = rng.integers(0, 256, (17, 60), dtype=np.uint8)
    assert [int(c) for c in P.crc16_rows(rows)] == [P.crc16_loop(bytes(r)) for r in rows]
    assert P.crc16(b"123456789" * 8) == P.crc16_loop(b"123456789" * 8)


@pytest.fixture()
def raw_port() -> tuple[Bus, int]:
    """A Bus on one end of a pty whose other end the test reads: what the host sends."""
    master, slave = pty.openpty()
    tty.setraw(master)
    bus = Bus(os.ttyname(slave), baud_bps=1_000_000).open()
    yield bus, master
    bus.close()
    os.close(master)
    os.close(slave)


def _drain(fd: int) -> bytes:
    import select

    out = b""
    while select.select([fd], [], [], 0.05)[0]:
        out += os.read(fd, 65536)
    return out


def _stream(bus: Bus) -> StreamBus:
    hw = load_robot_hardware("aer_humanoid")
    return StreamBus(bus, [j.model for j in hw.joints], hw.ids, direction=hw.direction,
                     zero_offset_rad=hw.zero_offset_rad)


@pytest.mark.parametrize("stuffed", [False, True])
def test_cycle_packets_are_the_sdks(raw_port: tuple[Bus, int], stuffed: bool) -> None:
    bus, master = raw_port
    stream = _stream(bus)
    assert all(io.wire is not None for io in stream._io)  # the humanoid is all Protocol 2
    arrays = stream.command_arrays()
    rng = np.random.default_rng(7)
    for a in arrays:
        for name in a.dtype.names or ():
            if name != "id":
                info = np.iinfo(a.dtype[name])
                a[name] = rng.integers(max(info.min, -30000), min(info.max, 30000) + 1,
                                       len(a))
    if stuffed:  # FF FF FD inside the entries: the packet must be stuffed
        raw = bytearray(arrays[0].tobytes())
        raw[3:6] = b"\xff\xff\xfd"
        arrays[0] = np.frombuffer(bytes(raw), dtype=arrays[0].dtype).copy()
    stream.send(arrays)
    ours = _drain(master)
    for io, a in zip(stream._io, arrays, strict=True):
        g = io.group
        w = sdk.GroupSyncWrite(bus.port, bus.ph, g.layout.command_address,
                               g.layout.command.size)
        for row in a:
            w.addParam(int(row["id"]), list(row.tobytes()[1:]))
        assert w.txPacket() == sdk.COMM_SUCCESS
    theirs = _drain(master)
    if not stuffed:
        assert ours.hex() == theirs.hex()
        assert b"\xff\xff\xfd\xfd" not in ours
    else:
        # dynamixel-sdk 4.1.0's txPacket drops addStuffing's result, so it sends such a
        # packet unstuffed (LEN unchanged); ours is stuffed as the e-Manual says and
        # carries the same parameters
        assert len(ours) == len(theirs) + 1 and b"\xff\xff\xfd\xfd" in ours
        mine = P.split_packets(2, ours)
        assert [f.ok for f in mine] == [True, True]
        assert mine[0].raw == P.encode_p2(P.BROADCAST_ID, P.SYNC_WRITE,
                                          mine[0].params)
        sdk_params = theirs[8:8 + len(mine[0].params)]
        assert sdk_params == mine[0].params
        assert ours[len(mine[0].raw):] == theirs[len(mine[0].raw) - 1:]
    # the read requests: ours, then the SDK's fastSyncReadTxPacket
    for io in stream._io:
        assert stream._request(io) == sdk.COMM_SUCCESS
        mine = _drain(master)
        assert io.reader.fastSyncReadTxPacket() == sdk.COMM_SUCCESS
        bus.port.is_using = False  # the SDK's transaction stays open until its rx
        assert mine == _drain(master)


def test_replies_decode_as_the_sdk_decodes() -> None:
    """Through the emulator: the same cycle read by the wire path and by the SDK's groups
    gives identical telemetry."""
    hw = load_robot_hardware("aer_humanoid")
    with emulated_bus("aer_humanoid") as h:
        bus = Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S).open()
        models = [j.model for j in hw.joints]
        fast = StreamBus(bus, models, hw.ids, direction=hw.direction,
                         zero_offset_rad=hw.zero_offset_rad)
        slow = StreamBus(bus, models, hw.ids, direction=hw.direction,
                         zero_offset_rad=hw.zero_offset_rad, wire=False)
        fast.setup()
        assert h.emulator is not None
        h.emulator.servos[3].bank.hw_error[3] = 4  # something non-trivial to decode
        a, b = fast.read(), slow.read()
        bus.close()
    assert a.ok.all() and b.ok.all()
    for name in ("position_rad", "velocity_rad_s", "load", "voltage_v", "temperature_c",
                 "hw_error", "torque_enabled"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.hw_error[3] == 4


def test_a_late_reply_of_another_group_is_skipped() -> None:
    """A stale reply of group 0 in the buffer ahead of group 1's reply is passed over."""
    hw = load_robot_hardware("aer_humanoid")
    with emulated_bus("aer_humanoid") as h:
        bus = Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S).open()
        stream = _stream(bus)
        stream.setup()
        io0, io1 = stream._io
        assert io0.wire is not None and io1.wire is not None
        # request group 0's reply and leave it unread, then ask for group 1 without the
        # input flush the request does (as if group 0's reply came late)
        bus.port.writePort(io0.wire.read_request)
        import time

        time.sleep(0.05)
        bus.port.writePort(io1.wire.read_request)
        # the emulator answers in order, so group 0's reply is always ahead of group 1's
        # (the sleep only makes it likely that it is already there): a deadline far above
        # any pause, reached only if the skip is broken
        stream._deadline_s = time.monotonic() + TEST_REPLY_TIMEOUT_S
        rec, result = stream._receive(io1)
        bus.close()
    assert result == sdk.COMM_SUCCESS and rec is not None
    assert len(rec) == len(io1.ids)


def test_precomputed_packet_table_is_each_cycles_packet(raw_port: tuple[Bus, int]) -> None:
    """A performance's packets built at once (vectorised CRCs in blocks, stuffing where a
    cycle needs it) equal the packets built cycle by cycle."""
    bus, _master = raw_port
    stream = _stream(bus)
    n = PacketTable.BLOCK + 37  # more than one CRC block
    rng = np.random.default_rng(11)
    entries = []
    for a in stream.command_arrays():
        e = np.repeat(a[None, :], n, axis=0)
        for name in e.dtype.names or ():
            if name != "id":
                e[name] = rng.integers(-3000, 3000, e.shape)
        entries.append(e)
    raw = bytearray(entries[1][5].tobytes())
    raw[2:5] = b"\xff\xff\xfd"  # cycle 5 of group 1 needs stuffing
    entries[1][5] = np.frombuffer(bytes(raw), dtype=entries[1].dtype)
    table = stream.build_packets(entries)
    assert table is not None and len(table) == n
    for k in (0, 5, PacketTable.BLOCK - 1, PacketTable.BLOCK, n - 1):
        want = b"".join(io.wire.sync_write(e[k]) for io, e in zip(stream._io, entries,
                                                                   strict=True)
                        if io.wire is not None)
        assert table[k] == want, k
    assert b"\xff\xff\xfd\xfd" in table[5] and b"\xff\xff\xfd\xfd" not in table[4]


def test_precomputed_plan_cycles_command_what_the_cycle_by_cycle_path_does(
        tmp_path: Path) -> None:
    """The same plan streamed twice in lockstep, through the wire path (packets built before
    the performance, the clips skipped where the whole plan's steps are within the limit)
    and through the SDK's groups (every cycle filled and clipped): the same commands,
    bit for bit, and the same measured angles."""
    from aer_robot.clocks import LockstepClock
    from aer_robot.hardware.perform import Performer, prepare
    from aer_robot.hardware.telemetry import TelemetryWriter, read_log
    from aer_robot.planning import plan_scene

    hw = load_robot_hardware("aer_torso")
    prepared = prepare(plan_scene("greeting", [], [], "aer_torso"), hw)
    logs = []
    for wire in (True, False):
        log = tmp_path / f"wire_{wire}.tel"
        with emulated_bus("aer_torso") as h:
            bus = Bus(h.port, baud_bps=hw.bus.baud_bps,
                      reply_timeout_s=TEST_REPLY_TIMEOUT_S).open()
            stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids,
                               direction=hw.direction, zero_offset_rad=hw.zero_offset_rad,
                               wire=wire)
            writer = TelemetryWriter(log, robot=hw.robot, joints=hw.skeleton.dof_names,
                                     ids=hw.ids, rate_hz=prepared.rate_hz)
            perf = Performer(prepared, stream, clock=LockstepClock(), writer=writer,
                             options=emulated_bus_options(end_s=3.0), out=lambda s: None)
            assert (perf._plan_packets is not None) == wire
            res = perf.run()
            writer.close()
            bus.close()
        assert res.ok
        logs.append(read_log(log))
    a, b = (t.records for t in logs)
    assert len(a) == len(b) and len(a) > 300
    np.testing.assert_array_equal(a["cmd_rad"], b["cmd_rad"])
    np.testing.assert_array_equal(a["phase"], b["phase"])
    np.testing.assert_allclose(a["meas_rad"], b["meas_rad"], atol=1e-6)


def test_the_reply_timeout_is_the_buss() -> None:
    """``Bus(reply_timeout_s=...)``: the SDK's transactions and the wire path both wait that
    long past a reply's wire time (by default the SDK's 34 ms), so a reply the emulated bus
    holds back 0.2 s arrives, and reads the same as one that came at once."""
    port = sdk.PortHandler("/dev/null")  # never opened: the timeout arithmetic only
    port.tx_time_per_byte = 0.01
    port.setPacketTimeout(20)
    default = Bus("/dev/null")
    default.port.tx_time_per_byte = 0.01
    default.port.setPacketTimeout(20)
    assert default.port.packet_timeout == pytest.approx(port.packet_timeout)  # the SDK's
    assert default.reply_timeout_s == pytest.approx(0.034)
    patient = Bus("/dev/null", reply_timeout_s=TEST_REPLY_TIMEOUT_S)
    patient.port.tx_time_per_byte = 0.01
    patient.port.setPacketTimeout(20)
    assert patient.port.packet_timeout == pytest.approx(0.2 + 1e3 * TEST_REPLY_TIMEOUT_S)
    with pytest.raises(ControlTableError):
        Bus("/dev/null", reply_timeout_s=0.0)

    hw = load_robot_hardware("aer_torso")
    with emulated_bus("aer_torso", faults=["delay_reply:servo=1,at=0,delay=0.2"]) as h:
        bus = Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S)
        with bus:
            assert bus.read(1, "model_number") == 1020  # the SDK's readTxRx
            for wire in (True, False):
                stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids,
                                   direction=hw.direction,
                                   zero_offset_rad=hw.zero_offset_rad, wire=wire)
                tel = stream.read()
                assert tel.ok.all(), (wire, tel.failed_groups)
        assert h.emulator is not None and h.emulator.stats.delayed_replies >= 3
