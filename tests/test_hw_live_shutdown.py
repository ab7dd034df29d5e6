"""The bus output's shutdown when the device goes away (issue 14.9): every step (watchdog
check, soft stop, torque off, watchdog disarm) is tried and its failure reported, none
raises out of ``stop``; an emulated bus whose pty is closed mid-stream answers EIO, as an
unplugged USB adapter does. Real dynamixel-sdk, lockstep clock."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aer_robot.hardware.emulator import emulated_bus
from aer_robot.hardware.live_output import BusOutput
from aer_robot.hardware.perform import SteppedClock
from aer_robot.hardware.testing import emulated_bus_options, write_rig
from aer_robot.live.session import CommandBlock

RATE_HZ = 100.0
FAST = emulated_bus_options(soft_start_s=0.3, soft_stop_s=0.2)


def _block(step0: int, n_joints: int) -> CommandBlock:
    q = np.zeros((1, n_joints))
    return CommandBlock(step0, np.array([step0 / RATE_HZ]), q, np.full(q.shape, 6.0),
                        np.full(q.shape, 0.5), np.zeros((1, 0)))


def test_stop_on_a_vanished_bus_tries_every_step_and_reports_each(tmp_path: Path) -> None:
    robot, _ = write_rig(tmp_path, ("XM430-W350", "XL430-W250"))
    lines: list[str] = []
    with emulated_bus(robot) as h:
        out = BusOutput(robot, h.port, rate_hz=RATE_HZ, clock=SteppedClock(), options=FAST,
                        out=lines.append)
        out.start(_block(0, 2))
        out.push(_block(1, 2))
        perf = out.performer
        assert perf is not None and perf.torque_on
        assert h.emulator is not None
        h.emulator.close()  # the device is gone: the port's calls fail with EIO
        out.stop()  # must not raise
        assert out.stopped
        text = "\n".join(out.errors)
        assert "watchdog check failed" in text
        assert "soft stop failed" in text
        assert "torque off not confirmed by IDs [1, 2]" in text  # it was tried
        assert "watchdog not disarmed" in text
        assert not perf.torque_on
        assert any(line.startswith("error: soft stop failed") for line in lines)
        out.stop()  # idempotent
