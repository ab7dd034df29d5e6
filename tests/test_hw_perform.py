"""The streamer against the emulated bus (issue 5): a demo scene from soft start to soft
stop whose log tracks the plan; stiff vs loose compliance; seek and loop; limits; the
validation gate; controlled stop on request; torque off on an exception path; the bus
watchdog; scan; the telemetry log and its plot."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from aer_robot.clocks import LockstepClock
from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel.control_table import Reg
from aer_robot.hardware.emulator import BusHandle, emulated_bus
from aer_robot.hardware.errors import ValidationRequired
from aer_robot.hardware.perform import Performer, check_validation, perform, plan_without_solver
from aer_robot.hardware.pytest_plugin import dxl_bus  # noqa: F401  (the fixture)
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.stream_bus import StreamBus
from aer_robot.hardware.telemetry import (
    PHASE_PLAN,
    PHASE_SOFT_START,
    PHASE_SOFT_STOP,
    TelemetryWriter,
    plot_log,
    read_log,
)
from aer_robot.hardware.testing import (
    TEST_REPLY_TIMEOUT_S,
    emulated_bus_options,
    write_rig,
)
from aer_robot.planning import plan_scene

# the reply timeout and the watchdog far above any pause of a loaded host
FAST = emulated_bus_options(soft_start_s=0.5, soft_stop_s=0.3)


def quiet(_: str) -> None:
    pass


@pytest.fixture(scope="module")
def greeting_torso() -> object:
    return plan_scene("greeting", [], [], "aer_torso")


def test_demo_scene_soft_start_to_soft_stop_tracks_plan(tmp_path: Path,
                                                        greeting_torso: object) -> None:
    hw = load_robot_hardware("aer_torso")
    log = tmp_path / "run.tel"
    lines: list[str] = []
    # the MuJoCo plant: the same robot model whose gravity the streamer compensates
    with emulated_bus("aer_torso", plant="mujoco") as h:
        res = perform(greeting_torso, hw, h.port, force=True, clock=LockstepClock(),  # type: ignore[arg-type]
                      telemetry=log, options=emulated_bus_options(end_s=5.0),
                      out=lines.append)
        emu = h.emulator
        assert emu is not None
        assert not emu.bank.torque_on.any()  # soft stop ends with torque off
        assert emu.stats.watchdog_trips == 0
    assert res.ok and res.plan_cycles == 501
    t = read_log(log)
    phases = t.records["phase"]
    assert phases[0] == PHASE_SOFT_START and phases[-1] == PHASE_SOFT_STOP
    assert np.sum(phases == PHASE_PLAN) == 501
    # the measured angles track the planned ones (after the first half second of the plan)
    # (the greeting's default tension is 4 N.m/rad: a loose arm lags its fast waves a little,
    # as much as in the dynamic rehearsal, whose damping the servos reproduce: the plan's kd
    # plus the back-EMF, issue 13.1)
    rms = t.tracking_error_rad(skip_s=0.5)
    assert np.nanmax(rms) < 0.2, dict(zip(t.joints, rms, strict=True))
    plan = t.records["phase"] == PHASE_PLAN
    for j, name in enumerate(t.joints):
        p = t.records["plan_rad"][plan, j]
        m = t.records["meas_rad"][plan, j]
        if np.ptp(p) > 0.3:
            # it follows the plan, allowing the servo's lag (up to 150 ms)
            best = max(np.corrcoef(p[:len(p) - k], m[k:])[0, 1] for k in range(16))
            assert best > 0.95, name
    moving = t.column("plan_rad", "r_shoulder_roll")
    assert np.ptp(moving) > 1.0 and np.ptp(t.column("meas_rad", "r_shoulder_roll")) > 1.0
    assert t.summary()["missing_telemetry"] == 0
    assert any("latency timer" in s for s in lines)
    png = plot_log(t, tmp_path / "run.png", ["r_shoulder_roll", "r_elbow_pitch"])
    assert png.stat().st_size > 1000


def test_stiff_and_loose_give_different_compliance(tmp_path: Path) -> None:
    """The same move at 10 and at 1.5 N.m/rad; a steady push of 0.25 N.m on joint j0
    while it holds: the loose version gives way several times more."""
    deflection = {}
    for label, tension in (("stiff", 10.0), ("loose", 1.5)):
        robot, scene = write_rig(tmp_path / label, ("XM430-W350",), tension_nm=tension,
                                 hold_s=3.0)  # loose: K 1.5, kd + back-EMF 1.0: 0.67 s
        brep = plan_without_solver(scene, robot)
        hw = load_robot_hardware(robot)
        log = tmp_path / f"{label}.tel"
        with emulated_bus(robot) as h:
            h.request(cmd="push", id=1, torque_nm=0.25)
            res = perform(brep, hw, h.port, force=True, clock=LockstepClock(), telemetry=log,
                          options=FAST, out=quiet)
        assert res.ok
        t = read_log(log)
        r = t.records
        # the last hold (the final pose at 0 rad, where the rig's load has no gravity)
        sel = (r["phase"] == PHASE_PLAN) & (r["plan_t_s"] > brep.duration_s - 0.5)
        deflection[label] = float(np.mean(r["meas_rad"][sel, 0] - r["plan_rad"][sel, 0]))
    assert deflection["stiff"] > 0 and deflection["loose"] > 0
    assert deflection["loose"] > 3.0 * deflection["stiff"]
    assert deflection["loose"] == pytest.approx(0.25 / 1.5, rel=0.35)


def test_seek_loop_and_step_limit(tmp_path: Path) -> None:
    robot, scene = write_rig(tmp_path, ("XM430-W350", "XL430-W250"))
    brep = plan_without_solver(scene, robot)
    hw = load_robot_hardware(robot)
    log = tmp_path / "loop.tel"
    opts = emulated_bus_options(start_s=0.5, end_s=1.0, loops=2, soft_start_s=0.3,
                                soft_stop_s=0.2)
    with emulated_bus(robot) as h:
        res = perform(brep, hw, h.port, force=True, clock=LockstepClock(), telemetry=log,
                      options=opts, out=quiet)
    assert res.ok and res.plan_cycles == 2 * 51
    r = read_log(log).records
    plan_t = r["plan_t_s"][r["phase"] == PHASE_PLAN]
    assert plan_t.min() == pytest.approx(0.5) and plan_t.max() == pytest.approx(1.0)
    assert np.sum(np.isclose(plan_t, 0.5)) == 2  # looped back to the start time code
    # no command ever steps further than the speed limit allows in one cycle
    step = np.abs(np.diff(r["cmd_rad"], axis=0))
    limit = np.array([j.model.motor.no_load_speed_rad_s for j in hw.joints]) * 1.5 / 100
    assert np.all(step <= limit + 1e-4)
    # set points stay inside the antagonistic set points thL..thH
    assert np.all(r["cmd_rad"] >= hw.skeleton.theta_low_rad - 1e-6)
    assert np.all(r["cmd_rad"] <= hw.skeleton.theta_high_rad + 1e-6)


def test_validation_gate(tmp_path: Path, greeting_torso: object) -> None:
    from aer_robot.sim.validation_store import record_verdict, robot_config_hash

    hw = load_robot_hardware("aer_torso")
    with pytest.raises(ValidationRequired, match="rehearse it first"):
        check_validation(greeting_torso, hw, directory=tmp_path)  # type: ignore[arg-type]
    assert "--force" in check_validation(greeting_torso, hw, force=True,  # type: ignore[arg-type]
                                         directory=tmp_path)
    from aer_robot.sim.models import load_robot_model

    rm = load_robot_model("aer_torso")
    rh = robot_config_hash(rm.config_path, rm.mjcf_path)
    plan_hash = greeting_torso.plan_hash()  # type: ignore[attr-defined]
    record_verdict(plan_hash, rh, {"mode": "dynamic", "validated": False, "ground": "floor"},
                   directory=tmp_path)
    with pytest.raises(ValidationRequired, match="failed"):
        check_validation(greeting_torso, hw, directory=tmp_path)  # type: ignore[arg-type]
    # a passing dynamic rehearsal on sticky ground is no verdict (issue 13)
    record_verdict(plan_hash, rh, {"mode": "dynamic", "validated": True, "ground": "sticky"},
                   directory=tmp_path)
    with pytest.raises(ValidationRequired, match="failed"):
        check_validation(greeting_torso, hw, directory=tmp_path)  # type: ignore[arg-type]
    record_verdict(plan_hash, rh, {"mode": "dynamic", "validated": True, "ground": "floor"},
                   directory=tmp_path)
    assert "passed" in check_validation(greeting_torso, hw, directory=tmp_path)  # type: ignore[arg-type]
    # a failing servo-mode verdict stops it, a passing one joins the dynamic one
    record_verdict(plan_hash, rh, {"mode": "servo", "validated": False}, directory=tmp_path)
    with pytest.raises(ValidationRequired, match=r"failed \(servo rehearsal"):
        check_validation(greeting_torso, hw, directory=tmp_path)  # type: ignore[arg-type]
    record_verdict(plan_hash, rh, {"mode": "servo", "validated": True}, directory=tmp_path)
    assert "(dynamic+servo)" in check_validation(greeting_torso, hw, directory=tmp_path)  # type: ignore[arg-type]
    # a rig without a MuJoCo model can never be validated
    robot, scene = write_rig(tmp_path / "rig")
    brep = plan_without_solver(scene, robot)
    with pytest.raises(ValidationRequired, match="no MuJoCo model"):
        check_validation(brep, load_robot_hardware(robot), directory=tmp_path)


def test_stop_request_is_a_controlled_stop(tmp_path: Path) -> None:
    robot, scene = write_rig(tmp_path, hold_s=2.0)
    brep = plan_without_solver(scene, robot)
    hw = load_robot_hardware(robot)
    log = tmp_path / "stop.tel"

    def hook(p: Performer) -> None:
        original = p._step
        calls = {"n": 0}

        def step(*a: object, **k: object) -> object:
            calls["n"] += 1
            if calls["n"] == 120:
                p.request_stop("interrupted")  # what SIGINT / SIGTERM do
            return original(*a, **k)  # type: ignore[arg-type]

        p._step = step  # type: ignore[method-assign]

    with emulated_bus(robot) as h:
        res = perform(brep, hw, h.port, force=True, clock=LockstepClock(), telemetry=log,
                      options=FAST, out=quiet, on_performer=hook)
        assert h.emulator is not None and not h.emulator.bank.torque_on.any()
    assert res.stopped == "interrupted"
    phases = read_log(log).records["phase"]
    assert phases[-1] == PHASE_SOFT_STOP and np.sum(phases == PHASE_PLAN) < 100


def test_torque_off_on_an_exception_path(tmp_path: Path) -> None:
    robot, scene = write_rig(tmp_path)
    brep = plan_without_solver(scene, robot)
    hw = load_robot_hardware(robot)

    class Boom(TelemetryWriter):
        def write(self, row: object) -> None:  # type: ignore[override]
            if self.records > 80:
                raise RuntimeError("disk full")
            super().write(row)  # type: ignore[arg-type]

    from aer_robot.hardware.perform import prepare

    prepared = prepare(brep, hw)
    with emulated_bus(robot) as h:
        bus = Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S).open()
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids, direction=hw.direction,
                           zero_offset_rad=hw.zero_offset_rad)
        writer = Boom(tmp_path / "boom.tel", robot=hw.robot, joints=hw.skeleton.dof_names,
                      ids=hw.ids, rate_hz=100.0)
        performer = Performer(prepared, stream, options=FAST, clock=LockstepClock(),
                              writer=writer, out=quiet)
        with pytest.raises(RuntimeError, match="disk full"):
            performer.run()
        writer.close()
        emu = h.emulator
        assert emu is not None
        assert not emu.bank.torque_on.any()
        assert all(s.get(Reg.BUS_WATCHDOG) == 0 for s in emu.servos)  # disarmed
        bus.close()
    # the log written before the failure is readable
    assert len(read_log(tmp_path / "boom.tel").records) > 0


def test_bus_watchdog_stops_servos_when_the_host_falls_silent(tmp_path: Path) -> None:
    robot, _ = write_rig(tmp_path)
    hw = load_robot_hardware(robot)
    with emulated_bus(robot) as h:
        bus = Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S).open()
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids)
        stream.setup()
        stream.torque(True)
        # armed (the longest watchdog, so that no pause of this process trips it before
        # the read), then 60 ms, and the host "crashes": nothing is sent
        stream.arm_watchdog(2.54)
        assert bus.read(1, Reg.BUS_WATCHDOG) == 127
        stream.arm_watchdog(0.06)
        emu = h.emulator
        assert emu is not None
        # wait for the trips (the emulator checks its watchdogs on the wall clock), up to
        # far longer than any pause; no bound on how soon: that is no test's business
        import time

        deadline = time.monotonic() + 20.0
        while emu.stats.watchdog_trips < len(hw.ids) and time.monotonic() < deadline:
            time.sleep(0.01)
        assert emu.stats.watchdog_trips == len(hw.ids)
        assert bus.read(1, Reg.BUS_WATCHDOG) == -1
        stream.disarm_watchdog()
        assert bus.read(1, Reg.BUS_WATCHDOG) == 0
        bus.close()


def test_scan_finds_the_servos(dxl_bus: Callable[..., BusHandle]) -> None:  # noqa: F811
    h = dxl_bus("aer_torso")
    hw = load_robot_hardware("aer_torso")
    with Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        found = bus.scan()
        assert [s.servo_id for s in found] == sorted(hw.ids)
        assert {s.servo_id: s.model_name for s in found} == {
            j.servo_id: j.model.name for j in hw.joints}
        assert bus.check_latency().latency_ms is None
        # read and write by register name
        assert bus.read(1, Reg.MODEL_NUMBER) == 1020
        bus.write(1, Reg.LED, 1)
        assert bus.read(1, "led") == 1


def test_setup_reports_and_verifies(tmp_path: Path) -> None:
    robot, _ = write_rig(tmp_path, ("XM430-W350", "XL330-M288"))
    hw = load_robot_hardware(robot)
    with emulated_bus(robot) as h, Bus(h.port, baud_bps=hw.bus.baud_bps,
                                       reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids)
        changes = stream.setup()
        assert any("return delay 0" in c for c in changes)
        assert stream.setup() == []  # EEPROM is written only when it differs
        assert [g.layout.command_address for g in stream.groups] == [224, 208]
        stream.verify_command(0, {Reg.RETURN_DELAY_TIME: 0, Reg.OPERATING_MODE: 5})
        from aer_robot.hardware.errors import SetupError

        with pytest.raises(SetupError, match="reads"):
            stream.verify_command(0, {Reg.POSITION_P_GAIN: 1})
    with emulated_bus(None, servos=[], baud_bps=1) if False else emulated_bus(
            robot, servos=[__import__("aer_robot.hardware.emulator", fromlist=["ServoConfig"])
                           .ServoConfig(1, "XM430-W350")], baud_bps=1_000_000) as h2, \
            Bus(h2.port, reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus2:
        from aer_robot.hardware.errors import SetupError

        stream2 = StreamBus(bus2, [j.model for j in hw.joints], hw.ids)
        with pytest.raises(SetupError, match=r"no answer from IDs \[2\]"):
            stream2.check_servos()


def test_protocol1_rig_streams(tmp_path: Path) -> None:
    """Protocol 1: Sync Write of the MX/AX command blocks, Bulk Read on the MX-28s
    (dynamixel-sdk 4.1.0's own bulkReadTx + rxPacket), per-servo reads on the AX-12A."""
    robot, scene = write_rig(tmp_path, ("MX-28", "MX-28", "AX-12A"), protocol=1,
                             tension_nm=6.0)
    brep = plan_without_solver(scene, robot)
    hw = load_robot_hardware(robot)
    log = tmp_path / "p1.tel"
    with emulated_bus(robot) as h:
        res = perform(brep, hw, h.port, force=True, clock=LockstepClock(), telemetry=log,
                      options=FAST, out=quiet)
        assert h.emulator is not None and not h.emulator.bank.torque_on.any()
    assert res.ok, res.findings
    t = read_log(log)
    assert t.summary()["missing_telemetry"] == 0
    assert np.all(t.tracking_error_rad(skip_s=0.3) < 0.15)
    assert np.all(t.records["voltage_v"][-1] == pytest.approx(12.0, abs=0.05))
