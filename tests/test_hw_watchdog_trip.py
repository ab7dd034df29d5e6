"""A tripped bus watchdog is found and met (issue 17 point 1), and ``comm_lost`` names only
the servos that failed (point 11).

The trips are made deterministic, not by sleeping: :class:`PausingClock` is the lockstep
clock with one pause in it, and the Performer measures the host's silence on it too
(``wall_clock``). At the chosen cycle that clock jumps by the pause, and the emulator's
watchdogs are checked at "now + the pause" (:meth:`aer_robot.hardware.emulator.Emulator.
check_watchdogs`, the code its serve loop runs): what a host that really stalled that long
looks like to the servos. The emulator's watchdog runs on its lockstep time
(``watchdog_clock="plant"``) and replies may come 2 s late (``TEST_REPLY_TIMEOUT_S``), so
no stall of a loaded machine trips a servo, loses a reply or shows as a host gap: only the
pause the clock plays does.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aer_robot.clocks import LockstepClock
from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel.control_table import Reg
from aer_robot.hardware.emulator import Emulator, emulated_bus
from aer_robot.hardware.perform import (
    Performer,
    PerformOptions,
    PerformResult,
    WatchLimits,
    plan_without_solver,
    prepare,
)
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.stream_bus import StreamBus
from aer_robot.hardware.telemetry import PHASE_PLAN, PHASE_SOFT_STOP, TelemetryWriter, read_log
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S, TEST_WATCHDOG_S, write_rig

OPTS: dict[str, float] = {"soft_start_s": 0.5, "soft_stop_s": 0.3}
SEED = 3


class PausingClock(LockstepClock):
    """Lockstep time with one host pause of ``pause_s`` before the deadline ``at_s``; with
    ``trip`` the emulator's watchdogs see that pause too (else only the host does)."""

    def __init__(self, emulator: Emulator, at_s: float, pause_s: float, *,
                 host_gap: bool = True, trip: bool = True) -> None:
        super().__init__()
        self.emulator = emulator
        self.at_s = at_s
        self.pause_s = pause_s
        self.host_gap = host_gap
        self.trip = trip
        self.paused = False

    def wall(self) -> float:
        """The host's clock, what the Performer measures its silence on: the lockstep
        time too (the wall clock would show every stall of a loaded machine as a gap)."""
        return self.t

    def sleep_until(self, t_s: float) -> None:
        if not self.paused and t_s >= self.at_s:
            self.paused = True
            if self.host_gap:
                self.t += self.pause_s
            if self.trip:
                self.emulator.check_watchdogs(self.emulator.watchdog_now() + self.pause_s)
        super().sleep_until(t_s)


def run_rig(tmp_path: Path, *, at_s: float = 1.2, pause_s: float = 0.15,
            host_gap: bool = True, trip: bool = True, **opts: float
            ) -> tuple[PerformResult, list[str], Path, list[bool], list[int]]:
    robot, scene = write_rig(tmp_path, hold_s=1.0)
    hw = load_robot_hardware(robot)
    prepared = prepare(plan_without_solver(scene, robot), hw)
    log = tmp_path / "trip.tel"
    lines: list[str] = []
    with emulated_bus(robot, watchdog_clock="plant") as h:
        emu = h.emulator
        assert emu is not None
        clock = PausingClock(emu, at_s, pause_s, host_gap=host_gap, trip=trip)
        with Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
            stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids,
                               direction=hw.direction, zero_offset_rad=hw.zero_offset_rad)
            with TelemetryWriter(log, robot=hw.robot, joints=hw.skeleton.dof_names,
                                 ids=hw.ids, rate_hz=prepared.rate_hz) as writer:
                o = PerformOptions()
                for key, val in {**OPTS, **opts}.items():
                    setattr(o, key, val)
                performer = Performer(prepared, stream, options=o, clock=clock,
                                      writer=writer, out=lines.append, wall_clock=clock.wall)
                res = performer.run()
        torque = [bool(x) for x in emu.bank.torque_on]
        watchdog = [s.get(Reg.BUS_WATCHDOG) for s in emu.servos]
    return res, lines, log, torque, watchdog


def test_a_host_pause_trips_the_watchdog_and_the_performer_stops(tmp_path: Path) -> None:
    res, lines, log, torque, watchdog = run_rig(tmp_path)
    assert res.stopped is not None and res.stopped.startswith("watchdog_tripped"), res.stopped
    trip = [f for f in res.findings if f.kind == "watchdog_tripped"]
    assert trip and trip[0].servo_ids == (1, 2, 3)
    assert "the host sent nothing for" in trip[0].message  # its own silence, reported
    assert any("watchdog: cleared" in s for s in lines)
    assert not any(torque) and watchdog == [0, 0, 0]  # torque off, watchdog disarmed
    t = read_log(log)
    phases = t.records["phase"]
    # stopped within a cycle of the pause (the plan is 1.0 s of soft start... 4.5 s long)
    t_plan = t.records["t_s"][phases == PHASE_PLAN]
    assert t_plan.max() < 1.2 + 0.15 + 0.03
    assert phases[-1] == PHASE_SOFT_STOP
    kinds = [e["kind"] for e in t.events]
    assert "watchdog_tripped" in kinds and "watchdog_cleared" in kinds
    # the soft stop starts from where the servos stood, not from the last command: no jump
    soft = phases == PHASE_SOFT_STOP
    cmd, meas = t.records["cmd_rad"][soft], t.records["meas_rad"][soft]
    assert np.max(np.abs(cmd[0] - meas[0])) < 0.05
    assert np.max(np.abs(np.diff(meas, axis=0))) < 0.02


def test_a_trip_the_host_did_not_notice_is_found_by_the_periodic_check(tmp_path: Path
                                                                       ) -> None:
    # the servos trip (say a bus stall the host's clock did not see): the register check
    res, _lines, log, torque, _wd = run_rig(tmp_path, host_gap=False, trip=True,
                                            trip_gap_rad=10.0)
    assert res.stopped is not None and res.stopped.startswith("watchdog_tripped")
    assert not any(torque)
    t = read_log(log)
    t_plan = t.records["t_s"][t.records["phase"] == PHASE_PLAN]
    assert t_plan.max() < 1.2 + 0.25 + 0.03  # within one watchdog_check_s


def test_the_tracking_gap_asks_for_a_check_at_once(tmp_path: Path) -> None:
    # periodic check off (100 s), no host gap: only the commanded-vs-measured gap of the
    # frozen servos can find the trip, while the plan moves them away (the swing)
    res, _lines, _log, torque, _wd = run_rig(tmp_path, at_s=0.55, host_gap=False,
                                             trip=True, watchdog_check_s=100.0)
    assert res.stopped is not None and res.stopped.startswith("watchdog_tripped")
    assert not any(torque)


def test_a_host_gap_the_servos_survived_is_a_warning(tmp_path: Path) -> None:
    res, lines, _log, torque, _wd = run_rig(tmp_path, host_gap=True, trip=False)
    assert res.ok, res.stopped
    assert [f.kind for f in res.findings if f.kind == "deadline_gap"] == ["deadline_gap"]
    assert any("no servo tripped" in s for s in lines)
    assert not any(torque)


def test_comm_lost_names_only_the_servo_that_failed(tmp_path: Path) -> None:
    """Servo 2 stops answering (every reply damaged); servo 1 loses half its replies to
    single reads (what a busy bus process on a loaded machine looks like to a ping) but
    answers: only 2 is named. The losses come from the emulator's seeded generator, so in
    lockstep they are the same every run; with one ping per servo (the old diagnosis) this
    seed names 1 too. Damaged replies fail at once, so every reply may take the tests' 2 s
    (a dropped one would cost that long): no reply is lost to a stall of the machine, which
    would shift the generator's sequence (and trip the SDK's 34 ms window)."""
    robot, scene = write_rig(tmp_path, hold_s=1.0)
    hw = load_robot_hardware(robot)
    prepared = prepare(plan_without_solver(scene, robot), hw)
    faults = ["corrupt_crc:servo=2,at=1.0", "corrupt_crc:servo=1,at=1.0,p=0.5"]
    with emulated_bus(robot, faults=faults, seed=SEED, watchdog_clock="plant") as h, \
            Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids,
                           direction=hw.direction, zero_offset_rad=hw.zero_offset_rad)
        res = Performer(prepared, stream, options=PerformOptions(
                            soft_start_s=0.5, soft_stop_s=0.3, watchdog_s=TEST_WATCHDOG_S),
                        clock=LockstepClock(), out=lambda _s: None).run()
    lost = [f for f in res.findings if f.kind == "comm_lost"]
    assert lost, res.findings
    assert all(f.servo_ids == (2,) for f in lost), lost


def test_every_servo_is_armed_by_the_same_packets(tmp_path: Path) -> None:
    """The bus watchdog goes on for every servo at once (one Sync Write of 0, one of the
    timeout, then one Sync Read that checks them): armed servo by servo, each write and
    its status in turn, the first servos' watchdogs ran while the others were written,
    and on a loaded machine a rig of many servos (aer_torso) tripped them before the
    stream's first packet, even with a 2.54 s watchdog (issue 17)."""
    robot, _scene = write_rig(tmp_path, ("XM430-W350",) * 3 + ("XL430-W250",) * 3)
    hw = load_robot_hardware(robot)
    with emulated_bus(robot) as h, \
            Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        emu = h.emulator
        assert emu is not None
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids,
                           direction=hw.direction, zero_offset_rad=hw.zero_offset_rad)
        stream.torque(True)
        writes = emu.stats.by_instruction.get("write", 0)
        stream.arm_watchdog(0.1)
        assert emu.stats.by_instruction.get("write", 0) == writes  # no servo armed alone
        assert [s.get(Reg.BUS_WATCHDOG) for s in emu.servos] == [5] * 6
        assert len(set(emu.last_heard_s.tolist())) == 1  # the same packet, last
        assert stream.watchdog_state() == dict.fromkeys(hw.ids, 5)
        stream.torque(False)


def test_a_lost_reply_never_starves_the_other_servos(tmp_path: Path) -> None:
    """Servo 2 stops answering (every reply dropped from plant time 1 s), with the tests'
    2 s reply timeout and a 0.25 s bus watchdog. The diagnosis used to ping servo 2 three
    times, each ping waiting the full reply timeout, and a ping feeds only its own servo's
    watchdog: servos 1 and 3 went 6 s without a packet (with the 2.54 s watchdog too). Now,
    with the watchdog armed, every reply wait is at most 0.4 of the watchdog time and the
    last goals go out again before each ping: in the packet log (an order of packets, not
    a time) every unanswered ping follows a Sync Write that every servo hears, and the run
    stops cleanly (comm_lost naming servo 2, the soft stop, no trip). The emulator's
    watchdog runs on lockstep time, so no stall of a loaded machine trips a servo, and a
    short one costs the test little time (each truncated read waits the bounded 0.1 s)."""
    robot, scene = write_rig(tmp_path, hold_s=1.0)
    hw = load_robot_hardware(robot)
    prepared = prepare(plan_without_solver(scene, robot), hw)
    packets = tmp_path / "packets.log"
    waits: list[float] = []
    wd_s = 0.25
    with emulated_bus(robot, faults=["drop_reply:servo=2,at=1.0"], log=packets,
                      watchdog_clock="plant") as h, \
            Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids,
                           direction=hw.direction, zero_offset_rad=hw.zero_offset_rad)
        arm = stream.arm_watchdog

        def arm_and_note(timeout_s: float) -> None:
            arm(timeout_s)
            waits.extend((stream.reply_timeout_s, 1e-3 * bus.port.reply_timeout_ms))

        stream.arm_watchdog = arm_and_note  # type: ignore[method-assign]
        res = Performer(prepared, stream, options=PerformOptions(
                            soft_start_s=0.5, soft_stop_s=0.1, watchdog_s=wd_s,
                            limits=WatchLimits(max_comm_failures=3)),
                        clock=LockstepClock(), out=lambda _s: None).run()
        emu = h.emulator
        assert emu is not None
        tripped = emu.bank.watchdog_tripped.tolist()
        assert stream.reply_timeout_s == TEST_REPLY_TIMEOUT_S  # disarmed: the full wait
    assert waits and all(w == pytest.approx(0.4 * wd_s) for w in waits), waits
    assert res.stopped is not None and res.stopped.startswith("comm_lost"), res.stopped
    lost = [f for f in res.findings if f.kind == "comm_lost"]
    assert lost and all(f.servo_ids == (2,) for f in lost), lost
    assert "watchdog_tripped" not in {f.kind for f in res.findings}
    assert not any(tripped)
    assert stream.keepalives >= 4  # before each of the 3 pings of servo 2, and after
    # the packet order: a request servo 2 leaves unanswered is preceded by a packet every
    # servo hears (a broadcast), never by another unanswered one
    lines = [ln.split() for ln in packets.read_text(encoding="utf-8").splitlines()]
    unanswered = 0
    for k, ln in enumerate(lines):
        pid, name = ("".join(ln[3:5]), ln[5]) if ln[3] == "id=" else (ln[3], ln[4])
        if ln[1] == ">" and pid == "id=2" and name == "ping" and \
                not (k + 1 < len(lines) and lines[k + 1][1] == "<"):
            unanswered += 1
            prev = lines[k - 1]
            assert prev[1] == ">" and "id=254" in "".join(prev[3:5]) and \
                "sync_write" in prev, (k, prev, ln)
    assert unanswered >= 3
