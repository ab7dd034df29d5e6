"""Faults and bus rules of the emulated bus apply servo by servo (issue 17, point 9).

The unmodified dynamixel-sdk on the emulator's pseudo-terminal: a ``corrupt_crc`` fault on
any member of a Fast Sync Read chain spoils the chain's packet (not only on the first
member); servos that share an ID after a factory reset each answer at their own baud rate
(the recovery workflow: find the reset servo at 57600 and give it back its ID and baud);
servos sharing an ID *and* a baud rate all act on a packet and their replies collide; a
malformed Factory Reset is refused with an error status and resets nothing (ROBOTIS
e-Manual, Protocol 2.0: Factory Reset 0x06 takes one parameter, 0xFF / 0x01 / 0x02); a
broadcast refreshes the bus watchdog only of the servos that hear it. ``aer bus serve``
counts the host's output flushes (point 10) and runs the watchdog on the plant clock.
"""

from __future__ import annotations

import os
import subprocess
import sys
import termios
import time
import tty
from collections.abc import Iterator
from pathlib import Path

import dynamixel_sdk as sdk
import pytest

from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.control_table import Reg
from aer_robot.hardware.dynamixel.models import servo_model
from aer_robot.hardware.emulator import BusHandle, ControlClient, ServoConfig, emulated_bus
from aer_robot.hardware.emulator.faults import parse_fault
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S

BAUD = 1_000_000
XM = servo_model("XM430-W350")
GOAL = XM[Reg.GOAL_POSITION].address
PRESENT = XM[Reg.PRESENT_POSITION].address


def _open(port: str, baud: int = BAUD) -> tuple[sdk.PortHandler, sdk.PacketHandler]:
    """The SDK's port (through :class:`~aer_robot.hardware.client.Bus`, for its reply timeout: the
    tests' 2 s, where the SDK allows 34 ms, so no reply on its way is lost to a stall of a
    loaded machine; a reply that never comes costs that long) and packet handler."""
    bus = Bus(port, baud_bps=baud, reply_timeout_s=TEST_REPLY_TIMEOUT_S).open()
    assert isinstance(bus.port, sdk.PortHandler)
    return bus.port, sdk.PacketHandler(2.0)


@pytest.fixture
def chain() -> Iterator[BusHandle]:
    servos = [ServoConfig(k, "XM430-W350") for k in (1, 2, 3)]
    with emulated_bus(None, servos=servos, baud_bps=BAUD) as h:
        yield h


def _fast_read(port: sdk.PortHandler, pk: sdk.PacketHandler) -> tuple[int, list[int]]:
    r = sdk.GroupSyncRead(port, pk, PRESENT, 4)
    for sid in (1, 2, 3):
        assert r.addParam(sid)
    result = r.fastSyncRead()
    return result, [r.getData(sid, PRESENT, 4) for sid in (1, 2, 3)] if result == 0 else []


@pytest.mark.parametrize("faulty", [1, 2, 3])
def test_corrupt_crc_on_any_chain_member_spoils_the_fast_read(chain: BusHandle,
                                                               faulty: int) -> None:
    port, pk = _open(chain.port)
    try:
        assert _fast_read(port, pk)[0] == sdk.COMM_SUCCESS
        chain.request(cmd="fault", spec=f"corrupt_crc:servo={faulty}")
        result, _ = _fast_read(port, pk)
        assert result == sdk.COMM_RX_CORRUPT
        emu = chain.emulator
        assert emu is not None and emu.stats.corrupted_replies == 1
    finally:
        port.closePort()


def test_corrupt_crc_names_its_own_segment() -> None:
    """The reply's running CRCs: the faulty servo's segment fails, the ones before it
    check (what a host that checks every segment, like aer_robot.hardware.client, sees)."""
    from aer_robot.hardware.emulator import Emulator

    emu = Emulator([ServoConfig(k, "XM430-W350") for k in (1, 2, 3)],
                   faults=[parse_fault("corrupt_crc:servo=2")])
    emu.handle_bytes(P.encode_p2(P.BROADCAST_ID, P.FAST_SYNC_READ,
                                 bytes([PRESENT, 0, 4, 0, 1, 2, 3])), 1.0)
    (_, pkt), = emu.outbox
    with pytest.raises(P.CodecError, match="CRC of device 2 "):
        P.decode_fast_reply(pkt, [4, 4, 4])
    emu.close()


def test_drop_reply_later_in_the_chain_cuts_it_there(chain: BusHandle) -> None:
    port, pk = _open(chain.port)
    try:
        chain.request(cmd="fault", spec="drop_reply:servo=3")
        assert _fast_read(port, pk)[0] != sdk.COMM_SUCCESS
        r = sdk.GroupSyncRead(port, pk, PRESENT, 4)
        for sid in (1, 2):
            r.addParam(sid)
        assert r.fastSyncRead() == sdk.COMM_SUCCESS  # the healthy part of the bus reads
    finally:
        port.closePort()


def test_reset_servo_sharing_an_id_answers_at_its_own_baud() -> None:
    """ID 1 at 1 Mbps and ID 5, which a factory reset makes ID 1 at 57600: each answers
    only at its own rate, and the reset one can be given back its ID and baud."""
    xl = servo_model("XL430-W250")
    servos = [ServoConfig(1, "XM430-W350"), ServoConfig(5, "XL430-W250")]
    with emulated_bus(None, servos=servos, baud_bps=BAUD) as h:
        port, pk = _open(h.port)
        try:
            assert pk.factoryReset(port, 5, 0xFF) == (0, 0)
            deadline = time.monotonic() + 5.0
            while h.emulator is not None and time.monotonic() < deadline and \
                    time.monotonic() < h.emulator.servos[1].busy_until_s:
                time.sleep(0.01)
            assert pk.ping(port, 1)[:2] == (XM.model_number, sdk.COMM_SUCCESS)
            port.setBaudRate(57600)
            found, result = pk.broadcastPing(port)
            assert result == sdk.COMM_SUCCESS and list(found) == [1]
            assert found[1][0] == xl.model_number
            # the direct ping reaches the servo at this baud, not the first ID 1 in a table
            assert pk.ping(port, 1)[:2] == (xl.model_number, sdk.COMM_SUCCESS)
            # (the status of an ID write comes from the new ID, which the SDK skips)
            pk.write1ByteTxRx(port, 1, xl[Reg.ID].address, 5)
            assert pk.write1ByteTxRx(port, 5, xl[Reg.BAUD_RATE].address,
                                     xl.baud_value(BAUD)) == (0, 0)
            port.setBaudRate(BAUD)
            assert pk.ping(port, 1)[:2] == (XM.model_number, sdk.COMM_SUCCESS)
            assert pk.ping(port, 5)[:2] == (xl.model_number, sdk.COMM_SUCCESS)
        finally:
            port.closePort()


def test_servos_sharing_id_and_baud_all_act_and_collide() -> None:
    servos = [ServoConfig(1, "XM430-W350"), ServoConfig(2, "XM430-W350")]
    with emulated_bus(None, servos=servos, baud_bps=BAUD) as h:
        emu = h.emulator
        assert emu is not None
        port, pk = _open(h.port)
        try:
            rd = XM[Reg.RETURN_DELAY_TIME].address
            pk.write1ByteTxRx(port, 2, XM[Reg.ID].address, 1)  # its status: from ID 1
            assert [s.servo_id for s in emu.servos] == [1, 1]
            # both hear the write; both answer at once: the host gets a garbled status
            assert pk.write1ByteTxRx(port, 1, rd, 7)[0] != sdk.COMM_SUCCESS
            assert [s.get(Reg.RETURN_DELAY_TIME) for s in emu.servos] == [7, 7]
            assert pk.ping(port, 1)[1] != sdk.COMM_SUCCESS
            assert emu.stats.collisions >= 2
        finally:
            port.closePort()


def _raw_status(port: sdk.PortHandler, pk: sdk.PacketHandler, packet: bytes
                ) -> tuple[list[int], int]:
    port.clearPort()
    port.writePort(packet)
    port.setPacketTimeout(11)
    rx, result = pk.rxPacket(port, False)
    return list(rx), result


@pytest.mark.parametrize(("params", "error"), [(b"", P.ERR_DATA_LENGTH),
                                               (b"\x01\x02", P.ERR_DATA_LENGTH),
                                               (b"\x07", P.ERR_DATA_RANGE)])
def test_malformed_factory_reset_is_refused(params: bytes, error: int) -> None:
    with emulated_bus(None, servos=[ServoConfig(7, "XM430-W350")], baud_bps=BAUD) as h:
        port, pk = _open(h.port)
        try:
            rd = XM[Reg.RETURN_DELAY_TIME].address
            assert pk.write1ByteTxRx(port, 7, rd, 9) == (0, 0)
            rx, result = _raw_status(port, pk, P.encode_p2(7, P.FACTORY_RESET, params))
            assert result == sdk.COMM_SUCCESS and rx[8] == error
            # nothing was reset: same ID, same baud, same EEPROM
            assert pk.read1ByteTxRx(port, 7, rd)[:2] == (9, sdk.COMM_SUCCESS)
        finally:
            port.closePort()


def test_reboot_with_parameters_is_refused() -> None:
    with emulated_bus(None, servos=[ServoConfig(7, "XM430-W350")], baud_bps=BAUD) as h:
        port, pk = _open(h.port)
        try:
            pg = XM[Reg.POSITION_P_GAIN].address
            assert pk.write2ByteTxRx(port, 7, pg, 99) == (0, 0)
            rx, result = _raw_status(port, pk, P.encode_p2(7, P.REBOOT, b"\x01"))
            assert result == sdk.COMM_SUCCESS and rx[8] == P.ERR_DATA_LENGTH
            assert pk.read2ByteTxRx(port, 7, pg)[:2] == (99, sdk.COMM_SUCCESS)  # RAM kept
        finally:
            port.closePort()


def test_broadcast_at_another_baud_does_not_feed_the_watchdog() -> None:
    """Servo 1 at 57600 arms its watchdog (200 ms); the host then streams broadcast Sync
    Writes at 1 Mbps to servo 2. Servo 1 hears none of them: its watchdog trips."""
    servos = [ServoConfig(1, "XM430-W350", baud_bps=57600), ServoConfig(2, "XM430-W350")]
    with emulated_bus(None, servos=servos, baud_bps=BAUD) as h:
        emu = h.emulator
        assert emu is not None
        port, pk = _open(h.port, 57600)
        try:
            assert pk.write1ByteTxRx(port, 1, XM[Reg.TORQUE_ENABLE].address, 1) == (0, 0)
            assert pk.write1ByteTxRx(port, 1, XM[Reg.BUS_WATCHDOG].address, 10) == (0, 0)
            port.setBaudRate(BAUD)
            w = sdk.GroupSyncWrite(port, pk, XM[Reg.LED].address, 1)
            w.addParam(2, [1])
            deadline = time.monotonic() + 10.0
            while not emu.bank.watchdog_tripped[0] and time.monotonic() < deadline:
                assert w.txPacket() == sdk.COMM_SUCCESS
                time.sleep(0.005)
            assert emu.bank.watchdog_tripped[0]
            assert not emu.bank.watchdog_tripped[1]
        finally:
            port.closePort()


# ----- `aer bus serve` at its boundary (issue 17, points 6 and 7) --------------------------

def _serve(args: list[str], cwd: Path) -> tuple[int | None, str, str]:
    """Run ``python -m aer_robot.hardware.emulator`` (what ``aer bus serve`` runs); returns (exit
    code, stdout, stderr), exit code None when it started serving (bad input accepted)."""
    proc = subprocess.Popen([sys.executable, "-m", "aer_robot.hardware.emulator", *args], cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    out = []
    for line in proc.stdout:
        out.append(line)
        if line.startswith("READY"):
            proc.terminate()
            _, err = proc.communicate(timeout=60)
            return None, "".join(out), err
    _, err = proc.communicate(timeout=60)
    return proc.returncode, "".join(out), err


def _write(path: Path, text: str) -> str:
    path.write_text(text, encoding="utf-8")
    return str(path)


BAD_SERVE: list[tuple[list[str], str]] = [
    (["--servos", "1:AX-12A", "--faults", "nosuch.toml"], "nosuch.toml: found no such file"),
    (["--servos", "garbage"], "--servos: found 'garbage', expected ID:MODEL"),
    (["--servos", "300:XM430-W350"], "--servos: found servo ID '300'"),
    (["--servos", "253:XM430-W350"], "expected an ID 0-252 (Protocol 2)"),
    (["--servos", "254:AX-12A"], "expected an ID 0-253 (Protocol 1)"),
    (["--servos", "1:XM430W350"], "did you mean 'XM430-W350'"),
    (["--servos", "1:AX-12A,1:MX-28"], "--servos: found servo ID 1 twice"),
    (["--servos", ","], "--servos: found ',', expected at least one ID:MODEL"),
    (["--servos", "1:AX-12A", "--fault", "drop_reply:at=nan"],
     "--fault: found fault drop_reply: at = nan, expected a finite time"),
    (["--servos", "1:AX-12A", "--fault", "delay_reply:delay=inf"], "--fault: found"),
    (["--servos", "1:AX-12A", "--fault", "drop_reply:p=nan"], "expected 0..1"),
    (["--servos", "1:AX-12A", "--fault", "drop_reply:servo=9"],
     "servo 9, which is not on the bus"),
    (["--servos", "1:AX-12A", "--link", "no/such/folder/dxl"],
     "--link: found 'no/such/folder/dxl', whose folder 'no/such/folder' does not exist"),
    (["--servos", "1:AX-12A", "--control", "no/such/folder/c.sock"], "--control: found"),
    (["--servos", "1:AX-12A", "--link", "x", "--control", "x"], "the same path as --link"),
    (["--servos", "1:AX-12A", "--link", "dxl", "--control", "c" * 120], "path too long"),
    (["--servos", "1:AX-12A", "--log", "no/such/folder/x.log"], "--log: found"),
    (["--servos", "1:AX-12A", "--state", "no/such/folder/s.json"], "--state: found"),
    (["--servos", "1:XM430-W350", "--baud", "12345"], "--baud: found 12345 bit/s"),
    (["--servos", "1:AX-12A", "--baud", "0"], "--baud: found 0 bit/s"),
    (["--servos", "1:AX-12A", "--pace-baud", "-5"], "--pace-baud: found -5"),
    (["--servos", "1:AX-12A", "--lockstep-step", "nan"], "--lockstep-step: found nan"),
    (["--servos", "1:AX-12A", "--lockstep-step", "0"], "--lockstep-step: found 0"),
    (["--servos", "1:AX-12A", "--plant", "mujoco"], "--plant: found mujoco without --robot"),
    ([], "neither --robot nor --servos"),
]


@pytest.mark.parametrize(("args", "message"), BAD_SERVE,
                         ids=[" ".join(c[0]) or "no-args" for c in BAD_SERVE])
def test_serve_rejects_bad_arguments(args: list[str], message: str, tmp_path: Path) -> None:
    code, out, err = _serve(args, tmp_path)
    assert code == 2, f"exit {code}; stdout {out!r}; stderr {err!r}"
    assert "Traceback" not in err
    assert err.startswith("error: ") and message in err
    assert list(tmp_path.iterdir()) == []  # nothing created


def test_serve_rejects_bad_files_with_their_line(tmp_path: Path) -> None:
    toml = _write(tmp_path / "f.toml", '[[fault]]\nkind = "drop_reply"\nservo = 1\n\n'
                  '[[fault]]\nkind = "delay_reply"\ndelay = "soon"\n')
    text = _write(tmp_path / "f.txt", "drop_reply:servo=1\n# a comment\n"
                  "corrupt_crc:at=nan\n")
    broken = _write(tmp_path / "b.toml", "[[fault]\nkind = 1\n")
    state = _write(tmp_path / "s.json", "{\n  \"eeprom\": \n")
    for args, message in [
        (["--faults", toml], f"{toml}:5: found delay = 'soon', expected a number"),
        (["--faults", text], f"{text}:3: found fault corrupt_crc: at = nan"),
        (["--faults", broken], f"{broken}:1:"),
        (["--faults", str(tmp_path)], "unreadable file"),
        (["--state", state], f"{state}:3:1: found"),
    ]:
        code, _, err = _serve(["--servos", "1:AX-12A", *args], tmp_path)
        assert code == 2 and "Traceback" not in err, err
        assert message in err, err


def test_serve_never_replaces_a_file_that_is_not_its_own(tmp_path: Path) -> None:
    keep = tmp_path / "notes.txt"
    keep.write_text("mine", encoding="utf-8")
    for option in ("--link", "--control"):
        code, _, err = _serve(["--servos", "1:AX-12A", option, str(keep)], tmp_path)
        assert code == 2 and f"{option}: found" in err and "not a" in err, err
        assert keep.read_text(encoding="utf-8") == "mine" and not keep.is_symlink()


def test_serve_accepts_good_arguments(tmp_path: Path) -> None:
    """The checks refuse only bad input: a P1 servo list with a trailing comma, a rate
    Protocol 1 reaches within 3 % (57600 is 2 Mbit/s / 35, and the servos answer the SDK
    there), a faults file, a link."""
    faults = _write(tmp_path / "f.toml", '[[fault]]\nkind = "drop_reply"\nservo = 2\n'
                    'p = 0.5\n')
    link = tmp_path / "dxl"
    proc = subprocess.Popen([sys.executable, "-m", "aer_robot.hardware.emulator", "--servos",
                             "1:AX-12A,2:MX-28,", "--baud", "57600", "--faults", faults,
                             "--link", str(link)], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if line.startswith("READY"):
                break
        assert "SERVOS 1:AX-12A, 2:MX-28\n" in lines, lines
        port = Bus(str(link), protocol=1, baud_bps=57600,
                   reply_timeout_s=TEST_REPLY_TIMEOUT_S).open().port
        pk = sdk.PacketHandler(1.0)
        try:
            assert pk.ping(port, 1)[:2] == (servo_model("AX-12A").model_number, 0)
        finally:
            port.closePort()
    finally:
        proc.terminate()
        proc.communicate(timeout=60)


# ----- the host's output flushes (issue 17, point 10) and the watchdog clock (issue 17) ---

def _stats(ctl: ControlClient) -> dict[str, int]:
    st: dict[str, int] = ctl.request(cmd="stats")["stats"]
    return st


def _wait_flushes(ctl: ControlClient, count: int) -> dict[str, int]:
    """Until the emulator has read the host's ``count``-th output flush (an event; the
    timeout only bounds a hang)."""
    deadline = time.monotonic() + 30.0
    while (st := _stats(ctl))["host_output_flushes"] < count:
        assert time.monotonic() < deadline, f"flush {count} never reached the emulator: {st}"
        time.sleep(0.005)
    return st


def test_serve_counts_the_hosts_flushes_and_reports_those_after_silence(tmp_path: Path
                                                                        ) -> None:
    """A host's TCOFLUSH reaches the emulator (the pty master is in packet mode): a flush
    after a packet is counted as a flush; a second one with nothing between (where a
    discarded packet would have been) as one after silence; ``aer bus serve`` prints both
    when it ends. Each flush waits until the emulator has read the one before."""
    control = tmp_path / "c.sock"
    proc = subprocess.Popen([sys.executable, "-m", "aer_robot.hardware.emulator", "--servos",
                             "1:XM430-W350", "--control", str(control)], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        port = ""
        for line in proc.stdout:
            port = line.split()[1] if line.startswith("PORT ") else port
            if line.startswith("READY"):
                break
        ctl = ControlClient(control)
        fd = os.open(port, os.O_RDWR | os.O_NOCTTY)
        try:
            tty.setraw(fd)
            termios.tcflush(fd, termios.TCOFLUSH)
            assert _wait_flushes(ctl, 1)["flushes_after_silence"] == 0
            os.write(fd, P.encode_p2(1, P.PING))  # a packet between two flushes
            deadline = time.monotonic() + 30.0
            while _stats(ctl)["by_instruction"].get("ping", 0) < 1:
                assert time.monotonic() < deadline
                time.sleep(0.005)
            termios.tcflush(fd, termios.TCOFLUSH)
            assert _wait_flushes(ctl, 2)["flushes_after_silence"] == 0
            termios.tcflush(fd, termios.TCOFLUSH)  # nothing since the last one
            assert _wait_flushes(ctl, 3)["flushes_after_silence"] == 1
            termios.tcflush(fd, termios.TCIFLUSH)  # its input: nothing of the host's lost
            assert _stats(ctl)["host_output_flushes"] == 3
        finally:
            os.close(fd)
            ctl.close()
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "FLUSHES the host flushed its output 3 times; 1 of them with nothing received " \
           "since the one before" in out, out


def test_serve_watchdog_on_the_plant_clock(tmp_path: Path) -> None:
    """``--watchdog-clock plant``: the bus watchdog runs on lockstep time, which only the
    host's cycles (or ``advance``) move: a silent host trips no servo however long the wall
    clock runs, and one plant second past the watchdog time trips it."""
    control = tmp_path / "c.sock"
    proc = subprocess.Popen([sys.executable, "-m", "aer_robot.hardware.emulator", "--servos",
                             "1:XM430-W350", "--control", str(control), "--watchdog-clock",
                             "plant"], cwd=tmp_path, stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        lines: list[str] = []
        for line in proc.stdout:
            lines.append(line.strip())
            if line.startswith("READY"):
                break
        assert "WATCHDOG on the plant clock" in lines, lines
        port_path = next(x.split()[1] for x in lines if x.startswith("PORT "))
        port, pk = _open(port_path)
        ctl = ControlClient(control)
        try:
            assert pk.write1ByteTxRx(port, 1, XM[Reg.TORQUE_ENABLE].address, 1) == (0, 0)
            assert pk.write1ByteTxRx(port, 1, XM[Reg.BUS_WATCHDOG].address, 2) == (0, 0)
            time.sleep(0.3)  # 7 x the 40 ms watchdog of wall time, none of plant time
            assert not ctl.request(cmd="state")["servos"][0]["watchdog_tripped"]
            ctl.request(cmd="advance", seconds=1.0)
            deadline = time.monotonic() + 30.0  # the serve loop checks every 2 ms
            while not ctl.request(cmd="state")["servos"][0]["watchdog_tripped"]:
                assert time.monotonic() < deadline, "1 plant second did not trip it"
                time.sleep(0.005)
            assert pk.read1ByteTxRx(port, 1, XM[Reg.BUS_WATCHDOG].address)[0] == 0xFF
        finally:
            port.closePort()
            ctl.close()
    finally:
        proc.terminate()
        proc.communicate(timeout=60)
    assert proc.returncode == 0
