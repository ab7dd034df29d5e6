"""The UNMODIFIED dynamixel-sdk against the emulated bus on a real pseudo-terminal.

Every model on Protocol 2 and 1: ping, scan (broadcast ping), read, write, sync write,
sync read and fast sync read, bulk read/write and fast bulk read, reg write + action,
factory reset options, reboot, clear, status return level, broadcast rules, the error
answers real servos give, indirect addressing, hardware-error alert and shutdown, bus
watchdog, several models on one bus, EEPROM that persists, return delay under pacing.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import dynamixel_sdk as sdk
import pytest

from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel.control_table import HW_OVERHEATING, Family, Reg
from aer_robot.hardware.dynamixel.models import MODELS, servo_model
from aer_robot.hardware.emulator import BusHandle, ServoConfig, emulated_bus
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S

# the X-layout models (the XL-320, Protocol 2 with its own table: tests/test_servo_specs.py)
P2_MODELS = [m for m in MODELS.values() if m.protocol == 2 and m.family is Family.X]
P1_MODELS = [m for m in MODELS.values() if m.protocol == 1]
BAUD = 1_000_000


def _servos(models: list[str], first_id: int = 1) -> list[ServoConfig]:
    return [ServoConfig(servo_id=first_id + k, model=m) for k, m in enumerate(models)]


@pytest.fixture(scope="module")
def p2_bus() -> Iterator[BusHandle]:
    """One servo of every Protocol 2 model (IDs 1..), at 1 Mbps."""
    with emulated_bus(None, servos=_servos([m.name for m in P2_MODELS]), baud_bps=BAUD) as h:
        yield h


@pytest.fixture(scope="module")
def p1_bus() -> Iterator[BusHandle]:
    with emulated_bus(None, servos=_servos([m.name for m in P1_MODELS]), baud_bps=BAUD) as h:
        yield h


def _open(port: str, protocol: float) -> tuple[sdk.PortHandler, sdk.PacketHandler]:
    """The SDK's port and packet handler at :data:`BAUD`; the port is the SDK's own with a
    reply timeout far above any pause of a loaded machine (``Bus(reply_timeout_s=...)``;
    the SDK allows 34 ms). Each reply a test expects *not* to come costs that long."""
    bus = Bus(port, protocol=int(protocol), baud_bps=BAUD,
              reply_timeout_s=TEST_REPLY_TIMEOUT_S).open()
    assert isinstance(bus.port, sdk.PortHandler)
    return bus.port, sdk.PacketHandler(protocol)


@pytest.fixture
def p2(p2_bus: BusHandle) -> Iterator[tuple[sdk.PortHandler, sdk.PacketHandler]]:
    port, pk = _open(p2_bus.port, 2.0)
    yield port, pk
    port.closePort()


@pytest.fixture
def p1(p1_bus: BusHandle) -> Iterator[tuple[sdk.PortHandler, sdk.PacketHandler]]:
    port, pk = _open(p1_bus.port, 1.0)
    yield port, pk
    port.closePort()


# ----- Protocol 2 ------------------------------------------------------------------------

def test_p2_ping_every_model(p2: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    port, pk = p2
    for k, m in enumerate(P2_MODELS, start=1):
        number, result, error = pk.ping(port, k)
        assert (result, error) == (sdk.COMM_SUCCESS, 0)
        assert number == m.model_number
    number, result, _ = pk.ping(port, 99)
    assert result == sdk.COMM_RX_TIMEOUT


def test_p2_broadcast_ping_scan(p2: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    port, pk = p2
    found, result = pk.broadcastPing(port)
    assert result == sdk.COMM_SUCCESS
    assert {k: v[0] for k, v in found.items()} == {
        k: m.model_number for k, m in enumerate(P2_MODELS, start=1)}
    assert all(v[1] == m.firmware_version for v, m in zip(found.values(), P2_MODELS,
                                                          strict=True))


def test_p2_read_write_every_model(p2: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    port, pk = p2
    for k, m in enumerate(P2_MODELS, start=1):
        model, result, err = pk.read2ByteTxRx(port, k, 0)
        assert (model, result, err) == (m.model_number, 0, 0)
        p_gain = m[Reg.POSITION_P_GAIN]
        assert pk.read2ByteTxRx(port, k, p_gain.address)[0] == p_gain.default
        assert pk.write2ByteTxRx(port, k, p_gain.address, 321) == (0, 0)
        assert pk.read2ByteTxRx(port, k, p_gain.address)[0] == 321
        # 4-byte signed: Homing Offset (EEPROM, torque is off)
        ho = m[Reg.HOMING_OFFSET].address
        assert pk.write4ByteTxRx(port, k, ho, (-1234) & 0xFFFFFFFF) == (0, 0)
        assert pk.read4ByteTxRx(port, k, ho)[0] == (-1234) & 0xFFFFFFFF
        assert pk.write4ByteTxRx(port, k, ho, 0) == (0, 0)


def test_p2_sync_write_and_sync_reads(p2: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    port, pk = p2
    ids = list(range(1, len(P2_MODELS) + 1))
    gp = P2_MODELS[0][Reg.GOAL_POSITION].address
    w = sdk.GroupSyncWrite(port, pk, gp, 4)
    for sid in ids:
        assert w.addParam(sid, list((2000 + sid).to_bytes(4, "little")))
    assert w.txPacket() == sdk.COMM_SUCCESS
    for fast in (False, True):
        r = sdk.GroupSyncRead(port, pk, gp, 4)
        for sid in ids:
            r.addParam(sid)
        fast_ok = all(m.fast_read_ok(m.firmware_version) for m in P2_MODELS)
        result = r.fastSyncRead() if fast else r.txRxPacket()
        if fast and not fast_ok:
            # MX(2.0) has no Fast Sync Read: the chain breaks there, the group fails
            assert result != sdk.COMM_SUCCESS
            fast_ids = [sid for sid, m in zip(ids, P2_MODELS, strict=True)
                        if m.fast_read_ok(m.firmware_version)]
            r = sdk.GroupSyncRead(port, pk, gp, 4)
            for sid in fast_ids:
                r.addParam(sid)
            assert r.fastSyncRead() == sdk.COMM_SUCCESS
            assert [r.getData(sid, gp, 4) for sid in fast_ids] == [2000 + s for s in fast_ids]
            continue
        assert result == sdk.COMM_SUCCESS
        assert [r.getData(sid, gp, 4) for sid in ids] == [2000 + sid for sid in ids]


def test_p2_bulk_read_write_and_fast_bulk(p2: tuple[sdk.PortHandler, sdk.PacketHandler]
                                         ) -> None:
    port, pk = p2
    m = P2_MODELS[0]
    led, temp = m[Reg.LED].address, m[Reg.PRESENT_TEMPERATURE].address
    bw = sdk.GroupBulkWrite(port, pk)
    assert bw.addParam(1, led, 1, [1])
    assert bw.addParam(2, m[Reg.POSITION_D_GAIN].address, 2, [0x10, 0x01])
    assert bw.txPacket() == sdk.COMM_SUCCESS
    assert pk.read1ByteTxRx(port, 1, led)[0] == 1
    assert pk.read2ByteTxRx(port, 2, m[Reg.POSITION_D_GAIN].address)[0] == 0x110
    for fast in (False, True):
        br = sdk.GroupBulkRead(port, pk)
        assert br.addParam(1, led, 1)
        assert br.addParam(3, temp, 1)
        assert (br.fastBulkRead() if fast else br.txRxPacket()) == sdk.COMM_SUCCESS
        assert br.getData(1, led, 1) == 1
        assert br.getData(3, temp, 1) == 25


def test_p2_errors(p2: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    port, pk = p2
    m = P2_MODELS[0]  # XM430-W350 at ID 1
    te, mode = m[Reg.TORQUE_ENABLE].address, m[Reg.OPERATING_MODE].address
    # read-only register: Access Error (7)
    assert pk.write2ByteTxRx(port, 1, 0, 5) == (0, 7)
    # beyond the table / undefined address: Access Error
    assert pk.read1ByteTxRx(port, 1, 700)[1:] == (0, 7)
    assert pk.write1ByteTxRx(port, 1, 14, 1) == (0, 7)  # reserved byte
    # half of a 4-byte register: Data Length Error (5)
    assert pk.write2ByteTxRx(port, 1, m[Reg.GOAL_POSITION].address, 100) == (0, 5)
    # outside the range: Data Range Error (4); an operating mode that does not exist
    assert pk.write1ByteTxRx(port, 1, mode, 2) == (0, 4)
    assert pk.write1ByteTxRx(port, 1, m[Reg.STATUS_RETURN_LEVEL].address, 3) == (0, 4)
    # EEPROM with torque on: Access Error; goal beyond the position limit: Data Limit (6)
    assert pk.write1ByteTxRx(port, 1, te, 1) == (0, 0)
    assert pk.write1ByteTxRx(port, 1, mode, 3) == (0, 7)
    assert pk.write4ByteTxRx(port, 1, m[Reg.GOAL_POSITION].address, 5000) == (0, 6)
    assert pk.write1ByteTxRx(port, 1, te, 0) == (0, 0)
    # an unknown instruction: Instruction Error (2); Action without Reg Write too
    tx = [0xFF, 0xFF, 0xFD, 0x00, 1, 3, 0, 0x77, 0, 0]
    rx, result, err = pk.txRxPacket(port, tx)
    assert (result, err) == (0, 2)
    # the SDK sends Action without reading its status; a real servo (and the emulator)
    # still answers a unicast Action, so read it here rather than leave it for the next
    assert pk.action(port, 1) == sdk.COMM_SUCCESS
    port.setPacketTimeout(11)
    rx, result = pk.rxPacket(port, False)
    assert result == sdk.COMM_SUCCESS and rx[8] == 2  # Action without Reg Write


def test_p2_crc_error_answer(p2_bus: BusHandle,
                             p2: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    from aer_robot.hardware.dynamixel import protocol as P

    port, pk = p2
    bad = bytearray(P.encode_p2(1, P.READ, bytes([0, 0, 2, 0])))
    bad[-1] ^= 0xFF
    port.clearPort()
    port.writePort(bytes(bad))
    port.setPacketTimeout(11)
    rx, result = pk.rxPacket(port, False)
    assert result == sdk.COMM_SUCCESS and rx[8] == P.ERR_CRC


def test_p2_reg_write_action(p2: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    port, pk = p2
    m = P2_MODELS[0]
    led = m[Reg.LED].address
    pk.write1ByteTxRx(port, 1, led, 0)
    assert pk.regWriteTxRx(port, 1, led, 1, [1]) == (0, 0)
    assert pk.read1ByteTxRx(port, 1, m[Reg.REGISTERED_INSTRUCTION].address)[0] == 1
    assert pk.read1ByteTxRx(port, 1, led)[0] == 0
    pk.action(port, sdk.BROADCAST_ID)
    time.sleep(0.02)
    assert pk.read1ByteTxRx(port, 1, led)[0] == 1
    assert pk.read1ByteTxRx(port, 1, m[Reg.REGISTERED_INSTRUCTION].address)[0] == 0


def test_p2_status_return_level_and_broadcast(p2: tuple[sdk.PortHandler, sdk.PacketHandler]
                                             ) -> None:
    port, pk = p2
    m = P2_MODELS[0]
    srl, led = m[Reg.STATUS_RETURN_LEVEL].address, m[Reg.LED].address
    # a broadcast write applies everywhere and answers nothing
    assert pk.write1ByteTxRx(port, sdk.BROADCAST_ID, led, 1) == (0, 0)
    assert all(pk.read1ByteTxRx(port, k, led)[0] == 1 for k in range(1, 4))
    assert pk.write1ByteTxRx(port, 2, srl, 1) == (0, 0)  # ping and reads only
    assert pk.write1ByteTxRx(port, 2, led, 0)[0] == sdk.COMM_RX_TIMEOUT
    assert pk.read1ByteTxRx(port, 2, led)[:2] == (0, 0)  # the write did apply
    assert pk.write1ByteTxOnly(port, 2, srl, 0) == sdk.COMM_SUCCESS
    time.sleep(0.02)
    assert pk.read1ByteTxRx(port, 2, led)[1] == sdk.COMM_RX_TIMEOUT  # ping only
    assert pk.ping(port, 2)[1] == sdk.COMM_SUCCESS
    pk.write1ByteTxOnly(port, 2, srl, 2)
    time.sleep(0.02)
    assert pk.read1ByteTxRx(port, 2, srl)[:2] == (2, 0)


def test_p2_indirect_addressing(p2: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    port, pk = p2
    for sid, m in ((1, P2_MODELS[0]), (3, servo_model("XL330-M288"))):
        if P2_MODELS[sid - 1].name != m.name:
            continue
        ia = m["indirect_address_1"].address
        data_at = m.indirect[0].data_start
        gp = m[Reg.GOAL_POSITION].address
        led = m[Reg.LED].address
        # LED and Goal Position (4 bytes) through Indirect Data 1..5
        addrs = [led, gp, gp + 1, gp + 2, gp + 3]
        payload = b"".join(a.to_bytes(2, "little") for a in addrs)
        assert pk.writeTxRx(port, sid, ia, len(payload), list(payload)) == (0, 0)
        assert pk.writeTxRx(port, sid, data_at, 5, [1, *list((2222).to_bytes(4, "little"))]) \
            == (0, 0)
        assert pk.read4ByteTxRx(port, sid, gp)[0] == 2222
        assert pk.read1ByteTxRx(port, sid, led)[0] == 1
        assert pk.readTxRx(port, sid, data_at + 1, 4)[0] == list((2222).to_bytes(4, "little"))
        # an EEPROM target is refused (RAM only): Data Range Error on the address itself
        assert pk.write2ByteTxRx(port, sid, ia, 11) == (0, 4)


def test_p2_clear_and_reboot(p2_bus: BusHandle,
                             p2: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    port, pk = p2
    m = P2_MODELS[0]
    assert pk.clearMultiTurn(port, 1) == (0, 0)
    pg = m[Reg.POSITION_P_GAIN].address
    pk.write2ByteTxRx(port, 1, pg, 99)
    assert pk.reboot(port, 1) == (0, 0)
    time.sleep(0.15)
    assert pk.read2ByteTxRx(port, 1, pg)[0] == m[Reg.POSITION_P_GAIN].default  # RAM reset


def test_p2_factory_reset_options(p2: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    port, pk = p2
    m = P2_MODELS[1]  # ID 2
    rd = m[Reg.RETURN_DELAY_TIME].address
    assert pk.write1ByteTxRx(port, 2, rd, 7) == (0, 0)
    assert pk.factoryReset(port, 2, 0x02) == (0, 0)  # all but ID and baud
    time.sleep(0.15)
    assert pk.read1ByteTxRx(port, 2, rd)[:2] == (250, 0)
    pk.write1ByteTxRx(port, 2, rd, 7)
    assert pk.factoryReset(port, 2, 0x01) == (0, 0)  # all but the ID: back to 57600
    time.sleep(0.15)
    assert pk.read1ByteTxRx(port, 2, rd)[1] == sdk.COMM_RX_TIMEOUT
    port.setBaudRate(57600)
    assert pk.read1ByteTxRx(port, 2, rd)[:2] == (250, 0)
    assert pk.write1ByteTxRx(port, 2, m[Reg.BAUD_RATE].address, m.baud_value(BAUD)) == (0, 0)
    port.setBaudRate(BAUD)
    # broadcast + reset all is ignored (firmware 42+)
    pk.write1ByteTxRx(port, 2, rd, 9)
    pk.factoryReset(port, sdk.BROADCAST_ID, 0xFF)
    time.sleep(0.05)
    assert pk.read1ByteTxRx(port, 2, rd)[0] == 9
    pk.write1ByteTxRx(port, 2, rd, 250)


def test_p2_factory_reset_all_resets_id_and_baud() -> None:
    with emulated_bus(None, servos=[ServoConfig(7, "XL430-W250")], baud_bps=BAUD) as h:
        port, pk = _open(h.port, 2.0)
        assert pk.factoryReset(port, 7, 0xFF) == (0, 0)
        time.sleep(0.15)
        assert pk.ping(port, 7)[1] == sdk.COMM_RX_TIMEOUT
        port.setBaudRate(57600)  # factory baud value 1
        assert pk.ping(port, 1)[:2] == (1060, 0)
        port.closePort()


def test_p2_hardware_error_alert_and_shutdown(p2_bus: BusHandle,
                                              p2: tuple[sdk.PortHandler, sdk.PacketHandler]
                                              ) -> None:
    port, pk = p2
    emu = p2_bus.emulator
    assert emu is not None
    m = P2_MODELS[2]  # ID 3
    te = m[Reg.TORQUE_ENABLE].address
    assert pk.write1ByteTxRx(port, 3, te, 1) == (0, 0)
    p2_bus.request(cmd="fault", spec="overheat:servo=3,for=0.05")
    emu.advance(0.02)
    # alert bit on every reply, torque forced off, error status readable
    val, result, err = pk.read1ByteTxRx(port, 3, m[Reg.HARDWARE_ERROR_STATUS].address)
    assert result == 0 and err & 0x80 and val & HW_OVERHEATING
    assert pk.read1ByteTxRx(port, 3, te)[0] == 0
    assert pk.write1ByteTxRx(port, 3, te, 1)[1] & 0x80
    assert pk.read1ByteTxRx(port, 3, te)[0] == 0  # stays off until a reboot
    emu.advance(0.1)  # the overheat window ends
    assert pk.reboot(port, 3)[0] == 0
    time.sleep(0.15)
    val, result, err = pk.read1ByteTxRx(port, 3, m[Reg.HARDWARE_ERROR_STATUS].address)
    assert (val, result, err) == (0, 0, 0)


def test_p2_bus_watchdog(p2_bus: BusHandle, p2: tuple[sdk.PortHandler, sdk.PacketHandler]
                         ) -> None:
    port, pk = p2
    m = P2_MODELS[0]
    wd, te, gp = m[Reg.BUS_WATCHDOG].address, m[Reg.TORQUE_ENABLE].address, \
        m[Reg.GOAL_POSITION].address
    assert pk.write1ByteTxRx(port, 1, te, 1) == (0, 0)
    assert pk.write1ByteTxRx(port, 1, wd, 2) == (0, 0)  # 40 ms
    # the host falls silent: wait for the trip (the emulator checks on the wall clock; a
    # packet would feed the watchdog, so watch the emulator itself), up to far longer than
    # any pause of a loaded machine; how soon it trips is no test's business
    emu = p2_bus.emulator
    assert emu is not None
    deadline = time.monotonic() + 20.0
    while not emu.bank.watchdog_tripped[0] and time.monotonic() < deadline:
        time.sleep(0.01)
    assert pk.read1ByteTxRx(port, 1, wd)[0] == 0xFF  # -1: tripped
    assert pk.write4ByteTxRx(port, 1, gp, 2048)[1] == 4  # goals refused: Data Range
    assert pk.write1ByteTxRx(port, 1, wd, 0) == (0, 0)  # clears the error
    assert pk.write4ByteTxRx(port, 1, gp, 2048) == (0, 0)
    pk.write1ByteTxRx(port, 1, te, 0)


def test_state_persists(tmp_path: Path) -> None:
    state = tmp_path / "bus.json"
    servos = [ServoConfig(1, "XM430-W350"), ServoConfig(2, "AX-12A")]
    for _ in range(2):
        with emulated_bus(None, servos=servos[:1], baud_bps=BAUD, state_path=state) as h:
            port, pk = _open(h.port, 2.0)
            rd = servo_model("XM430-W350")[Reg.RETURN_DELAY_TIME].address
            seen = pk.read1ByteTxRx(port, 1, rd)[0]
            pk.write1ByteTxRx(port, 1, rd, 3)
            port.closePort()
    assert seen == 3  # the second run found the first run's EEPROM


def test_return_delay_and_wire_time_when_paced() -> None:
    """With pacing, a reply leaves when its last byte would have arrived: the request's
    and the reply's bytes at 10 bits each, plus the Return Delay Time (checked on the
    emulator's schedule, not with a wall clock)."""
    from aer_robot.hardware.dynamixel import protocol as P
    from aer_robot.hardware.emulator import Emulator

    emu = Emulator([ServoConfig(1, "XM430-W350"), ServoConfig(2, "XM430-W350")],
                   pace_baud=BAUD)
    tb = 10 / BAUD
    ping = P.encode_p2(1, P.PING)
    emu.handle_bytes(ping, 100.0)  # factory Return Delay Time 250 = 500 us
    (release, reply), = emu.outbox
    assert release == pytest.approx(100.0 + len(ping) * tb + 500e-6 + len(reply) * tb)
    emu.outbox.clear()
    emu.servos[0].write(9, b"\x00")
    emu.servos[1].write(9, b"\x00")
    read = P.encode_p2(0xFE, P.SYNC_READ, bytes([132, 0, 4, 0, 1, 2]))
    emu.handle_bytes(read, 200.0)
    (r1, a), (r2, b) = emu.outbox
    assert r1 == pytest.approx(200.0 + (len(read) + len(a)) * tb)
    assert r2 == pytest.approx(r1 + len(b) * tb)  # the second reply follows the first


def test_servo_hears_only_its_baud() -> None:
    servos = [ServoConfig(1, "XM430-W350", baud_bps=57600), ServoConfig(2, "XM430-W350")]
    with emulated_bus(None, servos=servos, baud_bps=BAUD) as h:
        port, pk = _open(h.port, 2.0)
        assert pk.ping(port, 1)[1] == sdk.COMM_RX_TIMEOUT
        assert pk.ping(port, 2)[1] == sdk.COMM_SUCCESS
        port.setBaudRate(57600)
        assert pk.ping(port, 1)[1] == sdk.COMM_SUCCESS
        port.closePort()


# ----- Protocol 1 ------------------------------------------------------------------------

def test_p1_ping_read_write_every_model(p1: tuple[sdk.PortHandler, sdk.PacketHandler]
                                        ) -> None:
    port, pk = p1
    for k, m in enumerate(P1_MODELS, start=1):
        number, result, error = pk.ping(port, k)  # ping + a 2-byte read of address 0
        assert (number, result, error) == (m.model_number, 0, 0)
        gp = m[Reg.GOAL_POSITION].address
        assert pk.write2ByteTxRx(port, k, gp, 300) == (0, 0)
        assert pk.read2ByteTxRx(port, k, gp)[:2] == (300, 0)
        # out of the CW/CCW angle limits: the Angle Limit bit
        pk.write2ByteTxRx(port, k, m[Reg.CCW_ANGLE_LIMIT].address, 600)
        assert pk.write2ByteTxRx(port, k, gp, 700)[1] & 0x02
        pk.write2ByteTxRx(port, k, m[Reg.CCW_ANGLE_LIMIT].address,
                          m[Reg.CCW_ANGLE_LIMIT].default or 0)
        # a read-only register or a value out of range: the Range bit
        assert pk.write1ByteTxRx(port, k, m[Reg.PRESENT_TEMPERATURE].address, 1)[1] & 0x08
        assert pk.write1ByteTxRx(port, k, m[Reg.TORQUE_ENABLE].address, 2)[1] & 0x08
    assert pk.ping(port, 50)[1] == sdk.COMM_RX_TIMEOUT


def test_p1_sync_write_bulk_read(p1: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    port, pk = p1
    ax, mx = servo_model("AX-12A"), servo_model("MX-28")
    ids = {m.name: k for k, m in enumerate(P1_MODELS, start=1)}
    w = sdk.GroupSyncWrite(port, pk, ax[Reg.GOAL_POSITION].address, 2)
    w.addParam(ids["AX-12A"], [0x00, 0x02])
    w.addParam(ids["MX-28"], [0x00, 0x08])
    assert w.txPacket() == sdk.COMM_SUCCESS
    assert pk.read2ByteTxRx(port, ids["AX-12A"], 30)[0] == 512
    assert pk.read2ByteTxRx(port, ids["MX-28"], 30)[0] == 2048
    br = sdk.GroupBulkRead(port, pk)
    assert br.addParam(ids["MX-28"], mx[Reg.GOAL_POSITION].address, 2)
    # dynamixel-sdk 4.1.0's GroupBulkRead.txPacket passes an extra argument to the
    # Protocol 1 handler (TypeError); its own bulkReadTx + rxPacket work
    with pytest.raises(TypeError):
        br.txPacket()
    br.makeParam()
    assert pk.bulkReadTx(port, br.param, len(br.data_dict) * 3) == sdk.COMM_SUCCESS
    assert br.rxPacket() == sdk.COMM_SUCCESS
    assert br.getData(ids["MX-28"], 30, 2) == 2048
    # Protocol 1 has no sync read in the SDK
    assert sdk.GroupSyncRead(port, pk, 36, 2).txRxPacket() == sdk.COMM_NOT_AVAILABLE


def test_p1_reg_write_action_and_errors(p1: tuple[sdk.PortHandler, sdk.PacketHandler]
                                        ) -> None:
    port, pk = p1
    led = servo_model("AX-12A")[Reg.LED].address
    assert pk.regWriteTxRx(port, 1, led, 1, [1]) == (0, 0)
    assert pk.read1ByteTxRx(port, 1, led)[0] == 0
    pk.action(port, sdk.BROADCAST_ID)
    time.sleep(0.02)
    assert pk.read1ByteTxRx(port, 1, led)[0] == 1
    # Action with nothing registered: the Instruction bit
    _rx, result, err = pk.txRxPacket(port, [0xFF, 0xFF, 1, 2, 0x05, 0])
    assert result == 0 and err & 0x40


def test_p1_checksum_error_answer(p1: tuple[sdk.PortHandler, sdk.PacketHandler]) -> None:
    from aer_robot.hardware.dynamixel import protocol as P

    port, pk = p1
    bad = bytearray(P.encode_p1(1, P.READ, bytes([43, 1])))
    bad[-1] ^= 0xFF
    port.clearPort()
    port.writePort(bytes(bad))
    port.setPacketTimeout(6)
    rx, result = pk.rxPacket(port)
    assert result == 0 and rx[4] & 0x10


def test_mixed_models_on_one_bus() -> None:
    servos = _servos(["XM430-W350", "XL430-W250", "XL330-M288", "XC330-M288", "MX-28(2.0)"])
    with emulated_bus(None, servos=servos, baud_bps=BAUD) as h:
        port, pk = _open(h.port, 2.0)
        numbers = [pk.ping(port, s.servo_id)[0] for s in servos]
        assert numbers == [servo_model(s.model).model_number for s in servos]
        port.closePort()
