"""The live session's bus output (aer_robot.hardware.live_output) on the real dynamixel-sdk against
the emulated bus (a bench rig, the simple plant, lockstep clocks): the servos follow the
commands after the soft start, commands beyond a joint limit and faster than the step
limit are clamped, stop (and an exception) leaves torque off and the watchdog disarmed,
and a live session drives it end to end."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aer_robot.clocks import LockstepClock
from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel.control_table import Reg
from aer_robot.hardware.emulator import BusHandle, emulated_bus
from aer_robot.hardware.errors import HardwareError
from aer_robot.hardware.live_output import BusOutput, StreamStopped
from aer_robot.hardware.robot import RobotHardware, load_robot_hardware
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S, emulated_bus_options, write_rig
from aer_robot.live.events import Trigger
from aer_robot.live.session import CommandBlock, LiveSession, build_planner

# the reply timeout and the watchdog far above any pause of a loaded host
FAST = emulated_bus_options(soft_start_s=0.3, soft_stop_s=0.2)
RATE = 100.0


def block(step0: int, q: np.ndarray, tension: float = 6.0, damping: float = 0.5
          ) -> CommandBlock:
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    n = q.shape[0]
    return CommandBlock(step0, (step0 + np.arange(n)) / RATE, q, np.full(q.shape, tension),
                        np.full(q.shape, damping), np.zeros((n, 0)))


def torque_and_watchdog(h: BusHandle, hw: RobotHardware) -> list[tuple[int, int]]:
    """Torque Enable and Bus Watchdog of every servo, read back through the SDK."""
    with Bus(h.port, protocol=hw.bus.protocol, baud_bps=hw.bus.baud_bps,
             reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        return [(bus.read(sid, Reg.TORQUE_ENABLE), bus.read(sid, Reg.BUS_WATCHDOG))
                for sid in hw.ids]


def test_follows_clamps_and_stops_with_torque_off(tmp_path: Path) -> None:
    robot, _ = write_rig(tmp_path, ("XM430-W350", "XL430-W250"))
    hw = load_robot_hardware(robot)
    lines: list[str] = []
    with emulated_bus(robot) as h:
        out = BusOutput(robot, h.port, rate_hz=RATE, clock=LockstepClock(), options=FAST,
                        out=lines.append)
        assert out.measured() is None
        q_first = np.array([0.3, -0.2])
        out.start(block(0, q_first[None, :]))
        perf = out.performer
        assert perf is not None and perf.torque_on
        assert h.emulator is not None and h.emulator.bank.torque_on.all()
        assert all(wd > 0 for _, wd in torque_and_watchdog(h, hw))  # armed while streaming
        m = out.measured()
        assert m is not None
        np.testing.assert_allclose(m.q_rad, q_first, atol=0.1)  # soft start reached it
        # a minimum-jerk move over 0.5 s, then a 0.5 s hold, in blocks of 5 steps
        q_to = np.array([0.7, -0.6])
        s = np.clip(np.arange(1, 101) / 50.0, 0, 1)[:, None]
        rows = q_first + (q_to - q_first) * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)
        meas = []
        for k in range(0, 100, 5):
            out.push(block(1 + k, rows[k:k + 5]))
            m = out.measured()
            assert m is not None
            meas.append(m.q_rad)
        got = np.array(meas)
        np.testing.assert_allclose(got[-1], q_to, atol=0.05)
        # it followed: measured and commanded move together (allowing a lag of 0-150 ms)
        cmd = rows[4::5]
        for j in range(2):
            best = max(np.corrcoef(cmd[:len(cmd) - k, j], got[k:, j])[0, 1] for k in range(4))
            assert best > 0.95
        # a command beyond j0's limit (1.5 rad): clipped, and stepped at the speed limit
        max_step = perf.max_step
        cmds = []
        for k in range(101, 181):
            out.push(block(k, np.array([[2.5, -0.6]])))
            cmds.append(perf.last_cmd.copy())
        c = np.array(cmds)
        assert np.all(c[:, 0] <= hw.skeleton.upper_rad[0] + 1e-9)
        assert c[-1, 0] == pytest.approx(hw.skeleton.upper_rad[0])
        assert np.all(np.abs(np.diff(c, axis=0)) <= max_step + 1e-9)
        assert np.abs(c[0, 0] - q_to[0]) <= max_step[0] + 1e-9
        m = out.measured()
        assert m is not None and m.q_rad[0] <= hw.skeleton.upper_rad[0] + 0.05
        assert any("clipped" in s and "j0" in s for s in lines)
        out.stop()
        out.stop()  # idempotent
        out.push(block(181, np.array([[0.0, 0.0]])))  # ignored once stopped
        assert not h.emulator.bank.torque_on.any()
        assert torque_and_watchdog(h, hw) == [(0, 0)] * hw.n
        assert h.emulator.stats.watchdog_trips == 0


def test_exception_in_push_leaves_torque_off(tmp_path: Path) -> None:
    robot, _ = write_rig(tmp_path, ("XM430-W350", "XL430-W250"))
    hw = load_robot_hardware(robot)
    with emulated_bus(robot) as h:
        out = BusOutput(robot, h.port, rate_hz=RATE, clock=LockstepClock(), options=FAST,
                        out=lambda s: None)
        out.start(block(0, np.zeros((1, 2))))
        assert h.emulator is not None and h.emulator.bank.torque_on.all()
        with pytest.raises(HardwareError, match="commands for 1 joints"):
            out.push(block(1, np.zeros((1, 1))))
        assert out.stopped and out.stop_reason is not None
        out.stop()
        assert not h.emulator.bank.torque_on.any()
        assert torque_and_watchdog(h, hw) == [(0, 0)] * hw.n


def test_overheat_stops_through_the_soft_stop(tmp_path: Path) -> None:
    robot, _ = write_rig(tmp_path, ("XM430-W350", "XL430-W250"))
    hw = load_robot_hardware(robot)
    with emulated_bus(robot, faults=["overheat:servo=2,at=0.8"]) as h:
        out = BusOutput(robot, h.port, rate_hz=RATE, clock=LockstepClock(), options=FAST,
                        out=lambda s: None)
        out.start(block(0, np.zeros((1, 2))))
        with pytest.raises(StreamStopped, match="overheat_stop"):
            for k in range(1, 300):
                out.push(block(k, np.zeros((1, 2))))
        assert out.stopped and out.stop_reason is not None and 1 < out.steps < 100
        assert h.emulator is not None and not h.emulator.bank.torque_on.any()
        assert torque_and_watchdog(h, hw) == [(0, 0)] * hw.n


def test_live_session_streams_to_the_bus(tmp_path: Path) -> None:
    robot, scene = write_rig(tmp_path, ("XM430-W350", "XL430-W250"), swing_rad=0.4)
    hw = load_robot_hardware(robot)
    setup = build_planner(str(scene))
    with emulated_bus(robot) as h:
        out = BusOutput(robot, h.port, rate_hz=RATE, clock=LockstepClock(), options=FAST,
                        out=lambda s: None)
        session = LiveSession(setup.planner, out, rate_hz=RATE, clock=out.clock,
                              lookahead_steps=setup.lookahead_steps)
        cmd: list[np.ndarray] = []
        meas: list[np.ndarray] = []
        try:
            session.submit(Trigger("swing"))
            while session.pushed < 200 and session.step():
                session.clock.sleep_until((session.pushed + 1 - session.lookahead)
                                          * session.dt)
                m = out.measured()
                assert m is not None
                perf = out.performer
                assert perf is not None
                cmd.append(perf.last_cmd.copy())
                meas.append(m.q_rad.copy())
        finally:
            session.close()
        assert out.stopped and out.stop_reason is None and out.skipped == 0
        assert h.emulator is not None and not h.emulator.bank.torque_on.any()
        assert torque_and_watchdog(h, hw) == [(0, 0)] * hw.n
    c, got = np.array(cmd), np.array(meas)
    assert np.ptp(c[:, 0]) > 0.3  # the swing was streamed
    for j in range(hw.n):
        best = max(np.corrcoef(c[:len(c) - k, j], got[k:, j])[0, 1] for k in range(16))
        assert best > 0.9
