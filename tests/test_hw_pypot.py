"""pypot (5.0.2, unmodified) drives an AX-12A and MX-28 chain (Protocol 1) on the emulated bus
(issue 17, point 10).

pypot's ``DxlIO`` flushes the serial port (``tcflush`` of input and output) before every
transaction. On a pseudo-terminal the output flush discards the bytes the kernel has not yet
moved from the pty's flip buffer to the emulator's side: that move is kernel work
(``flush_to_ldisc`` on a workqueue), so it is a race between the kernel worker and the
client, not something the emulator's reading can win (bytes that reached the emulator's
side survive any flush, read or not). A status-less Sync Write followed at once by the next
transaction is what it hits; on a loaded 2-core machine unmodified pypot lost 28-30 % of
its goal writes (docs/hardware.md, "The emulated bus", pypot). A real USB adapter has
submitted the bytes by the time ``write()`` returns.

No reading of the master closes that window (measured: benchmarks/bench_pty_flush.py,
bench_pypot.py); the emulator only detects it (packet mode: it counts the host's output
flushes, ``stats.host_output_flushes``, tested in test_hw_emulator_faults.py). So these
tests wait after each Sync Write until the emulator has taken it off the wire (an event,
with a timeout far above any scheduling delay) before pypot's next call, exactly as a real
bus would have them, and then assert that every one of 120 goal writes landed in the
servos' registers, that pypot reads back what it wrote, and that its present-position reads
agree with the emulator's.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Iterator

import pytest

pypot_io = pytest.importorskip("pypot.dynamixel.io")
from pypot.dynamixel.conversion import degree_to_dxl  # noqa: E402

from aer_robot.hardware.dynamixel.control_table import Reg  # noqa: E402
from aer_robot.hardware.emulator import BusHandle, Emulator, ServoConfig, emulated_bus  # noqa: E402

BAUD = 1_000_000
IDS = (1, 2)
EVENT_TIMEOUT_S = 10.0  # waits for an event; never a measured duration


@pytest.fixture(scope="module")
def chain() -> Iterator[BusHandle]:
    servos = [ServoConfig(1, "AX-12A"), ServoConfig(2, "MX-28")]
    with emulated_bus(None, servos=servos, baud_bps=BAUD) as h:
        yield h


@pytest.fixture
def dxl(chain: BusHandle) -> Iterator[pypot_io.DxlIO]:
    logging.getLogger("pypot").setLevel(logging.ERROR)
    io = pypot_io.DxlIO(chain.port, baudrate=BAUD, timeout=1.0)
    try:
        yield io
    finally:
        io.close()


def _emulator(chain: BusHandle) -> Emulator:
    assert chain.emulator is not None
    return chain.emulator


def _received(emu: Emulator, name: str) -> int:
    with emu._lock:
        return emu.stats.by_instruction.get(name, 0)


def _wait_received(emu: Emulator, name: str, count: int) -> None:
    """Until the emulator has decoded ``count`` packets of ``name`` (then the bytes are out
    of the kernel's pty buffer, where a client's flush could discard them)."""
    deadline = time.monotonic() + EVENT_TIMEOUT_S
    while _received(emu, name) < count:
        assert time.monotonic() < deadline, f"the emulator never received {name} #{count}"
        time.sleep(0.0005)


def test_pypot_finds_and_identifies_the_chain(dxl: pypot_io.DxlIO) -> None:
    assert dxl.scan([1, 2, 3, 4]) == [1, 2]
    assert dxl.get_model(IDS) == ("AX-12", "MX-28")
    assert dxl.get_angle_limit(IDS) == ((-150.0, 150.0), (-180.0, 180.0))
    assert dxl.get_status_return_level(IDS) == ("always", "always")
    assert dxl.get_present_voltage(IDS) == (12.0, 12.0)


def test_every_goal_write_lands_and_reads_agree(chain: BusHandle,
                                                dxl: pypot_io.DxlIO) -> None:
    emu = _emulator(chain)
    sent = _received(emu, "sync_write")
    dxl.enable_torque(IDS)  # a Sync Write too
    _wait_received(emu, "sync_write", sent + 1)
    assert dxl.is_torque_enabled(IDS) == (True, True)
    models = dxl.get_model(IDS)
    n_writes = 120
    for k in range(n_writes):
        goal_deg = {1: -120.0 + 2.0 * k, 2: 150.0 - 2.5 * k}
        sent = _received(emu, "sync_write")
        dxl.set_goal_position(goal_deg)  # one Sync Write, no status packet
        _wait_received(emu, "sync_write", sent + 1)
        # it landed: each servo's Goal Position register holds pypot's value
        with emu._lock:
            regs = [s.get(Reg.GOAL_POSITION) for s in emu.servos]
        assert regs == [degree_to_dxl(goal_deg[sid], m) for sid, m in
                        zip(IDS, models, strict=True)], f"goal write {k} was lost"
        # and pypot reads back what it wrote (to its own rounding: 0.29 / 0.088 deg)
        back = dxl.get_goal_position(IDS)
        assert back == pytest.approx([goal_deg[1], goal_deg[2]], abs=0.3)
    # the plant follows the last goals; pypot's present position is the emulator's
    emu.advance(3.0)
    present = dxl.get_present_position(IDS)
    with emu._lock:
        for s in emu.servos:
            s.sync_present()
        regs = [s.get(Reg.PRESENT_POSITION) for s in emu.servos]
    assert list(present) == [round(300 * regs[0] / 1023 - 150, 2),
                             round(360 * regs[1] / 4095 - 180, 2)]
    assert present == pytest.approx([-120.0 + 2.0 * (n_writes - 1),
                                     150.0 - 2.5 * (n_writes - 1)], abs=3.0)
    dxl.disable_torque(IDS)
    with emu._lock:  # the emulator saw pypot's flushes (one or more per status read)
        assert emu.stats.host_output_flushes > 0

