"""Protocol 1 set-up writes a register that every servo gets the same value of in one Sync
Write (0x83) to all of them (issue 17: Protocol 1 has no bus watchdog; the servos change
together, and fewer packets go out): torque off, Return Delay Time, Status Return Level,
and torque on and off, through the real dynamixel-sdk on the emulated bus."""

from __future__ import annotations

from pathlib import Path

from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel.control_table import Reg
from aer_robot.hardware.emulator import Emulator, emulated_bus
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.stream_bus import StreamBus
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S, write_rig


def _counts(emu: Emulator) -> tuple[int, int]:
    with emu._lock:
        st = emu.stats.by_instruction
        return st.get("sync_write", 0), st.get("write", 0)


def test_protocol1_setup_and_torque_are_one_sync_write_each(tmp_path: Path) -> None:
    robot, _scene = write_rig(tmp_path, ("MX-28", "MX-28", "AX-12A"), protocol=1)
    hw = load_robot_hardware(robot)
    with emulated_bus(robot) as h, Bus(h.port, protocol=1, baud_bps=hw.bus.baud_bps,
                                       reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        emu = h.emulator
        assert emu is not None
        with emu._lock:  # the factory's Return Delay (250: 500 us) on every servo
            assert [s.get(Reg.RETURN_DELAY_TIME) for s in emu.servos] == [250] * 3
            for s in emu.servos:  # answering reads only (a write would get no status)
                s.set_raw(Reg.STATUS_RETURN_LEVEL, 1)
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids)
        syncs, writes = _counts(emu)
        changes = stream.setup()
        assert _counts(emu) == (syncs + 3, writes)  # torque off, delay, level: no write
        assert changes == [f"ID {i}: return delay 0" for i in (1, 2, 3)] + [
            f"ID {i}: status return level 2" for i in (1, 2, 3)]
        with emu._lock:
            assert [s.get(Reg.RETURN_DELAY_TIME) for s in emu.servos] == [0] * 3
            assert [s.get(Reg.STATUS_RETURN_LEVEL) for s in emu.servos] == [2] * 3
        assert stream.setup() == []  # nothing differs now: only torque off is sent
        assert _counts(emu) == (syncs + 4, writes)
        stream.torque(True)
        assert _counts(emu) == (syncs + 5, writes)
        assert emu.bank.torque_on.all()
        stream.torque(False)
        assert _counts(emu) == (syncs + 6, writes)
        assert not emu.bank.torque_on.any()

