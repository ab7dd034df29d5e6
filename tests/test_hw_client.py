"""The register-level client's edges and the split-out latency check (aer_robot.hardware.client,
aer_robot.hardware.latency), on the real SDK and pyserial: nothing of ours is mocked."""

from __future__ import annotations

from pathlib import Path

import pytest

from aer_robot.hardware.client import Bus
from aer_robot.hardware.errors import CommError
from aer_robot.hardware.latency import check_latency_timer


def test_a_port_that_cannot_be_opened_is_a_comm_error(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-tty"
    with pytest.raises(CommError, match="cannot open"):
        Bus(str(missing)).open()


def test_torque_off_best_effort_on_a_never_opened_port_reports_every_id() -> None:
    """The safety path may run after the port failed to open: it reports, never raises."""
    bus = Bus("/nonexistent/tty")
    assert bus.torque_off_best_effort([1, 2, 3]) == [1, 2, 3]


def test_latency_timer_read_from_sysfs(tmp_path: Path) -> None:
    dev = tmp_path / "dev" / "ttyUSB7"
    dev.parent.mkdir()
    dev.write_text("")
    sysfs = tmp_path / "sys"
    (sysfs / "ttyUSB7").mkdir(parents=True)
    (sysfs / "ttyUSB7" / "latency_timer").write_text("16\n")
    rep = check_latency_timer(str(dev), sysfs)
    assert rep.latency_ms == 16 and not rep.ok and "echo 1 | sudo tee" in rep.advice()
    (sysfs / "ttyUSB7" / "latency_timer").write_text("1\n")
    assert check_latency_timer(str(dev), sysfs).ok
    none = check_latency_timer(str(tmp_path / "dev" / "pts9"), sysfs)
    assert none.sysfs_path is None and none.ok and "nothing to set" in none.advice()



def test_a_late_reply_of_another_length_is_not_taken_for_the_read() -> None:
    """A reply that comes after its transaction timed out lands in the next one's window:
    here a 2-byte read's late status arrives just before the answer to a 20-byte read. The
    SDK takes the first status from the right ID; the client checks its length, drops it
    and reads again. The servo is this test's thread on a pseudo-terminal, answering the
    real SDK with protocol bytes (the late status is sent at once: nothing is timed)."""
    import os
    import pty
    import select
    import threading
    import tty

    from aer_robot.hardware.dynamixel import protocol as P

    master, slave = pty.openpty()
    tty.setraw(slave)
    regs = bytes(range(100, 200))  # the servo's control table, from address 0
    requests: list[bytes] = []
    stop = threading.Event()

    def servo() -> None:
        dec = P.Decoder(2)
        while not stop.is_set():
            if not select.select([master], [], [], 0.05)[0]:
                continue
            for frame in dec.feed(os.read(master, 4096)):
                if frame.code != P.READ:
                    continue
                requests.append(frame.params)
                addr, n = frame.params[0] | frame.params[1] << 8, \
                    frame.params[2] | frame.params[3] << 8
                late = P.encode_status(2, 1, 0, regs[10:12]) if len(requests) == 1 else b""
                os.write(master, late + P.encode_status(2, 1, 0, regs[addr:addr + n]))

    t = threading.Thread(target=servo, daemon=True)
    t.start()
    try:
        with Bus(os.ttyname(slave), reply_timeout_s=2.0) as bus:
            assert bus.read_raw(1, 40, 20) == regs[40:60]
        assert len(requests) == 2  # the read was sent again
    finally:
        stop.set()
        t.join(5)
        os.close(master)
        os.close(slave)
