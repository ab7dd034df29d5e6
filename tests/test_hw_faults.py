"""Each fault the emulated bus plays is met by the streamer's documented reaction
(docs/hardware.md, "Faults and reactions")."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pytest

from aer_robot.clocks import LockstepClock
from aer_robot.errors import InputError
from aer_robot.hardware.emulator import emulated_bus
from aer_robot.hardware.emulator.faults import FaultKind, FaultSpec, load_faults, parse_fault
from aer_robot.hardware.perform import (
    PerformOptions,
    PerformResult,
    Watch,
    WatchLimits,
    perform,
    plan_without_solver,
)
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.telemetry import PHASE_HOLD, read_log
from aer_robot.hardware.telemetry_decode import Telemetry
from aer_robot.hardware.testing import emulated_bus_options, write_rig

# soft start 0.5 s: the plan runs from plant time 0.5 s to 3.5 s (lockstep, 100 Hz); the
# reply timeout and the watchdog far above any pause of a loaded host
OPTS = emulated_bus_options(soft_start_s=0.5, soft_stop_s=0.3)
# where replies are lost on purpose each loss costs the reply timeout: the SDK's 34 ms; a
# pause of the host can then lose a reply more, and these tests assert nothing that an
# extra lost reply changes
LOSSY = dataclasses.replace(OPTS, reply_timeout_s=None)


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    robot, scene = write_rig(tmp_path_factory.mktemp("rig"), hold_s=0.5)
    return robot, plan_without_solver(scene, robot)


def run(rig: tuple[Path, object], faults: list[str], tmp_path: Path,
        stats: dict[str, object] | None = None, options: PerformOptions = OPTS,
        **kw: object) -> tuple[PerformResult, Path, np.ndarray]:
    robot, brep = rig
    hw = load_robot_hardware(robot)
    log = tmp_path / "fault.tel"
    with emulated_bus(robot, faults=faults, **kw) as h:  # type: ignore[arg-type]
        res = perform(brep, hw, h.port, force=True, clock=LockstepClock(), telemetry=log,  # type: ignore[arg-type]
                      options=options, out=lambda s: None)
        emu = h.emulator
        assert emu is not None
        # every servo that can still hear the host has its torque off
        assert not (emu.bank.torque_on & ~emu.deaf).any(), "torque left on"
        # a servo that cannot hear the host stops by its bus watchdog (wall clock): wait
        # for it, up to far longer than the longest watchdog (2.54 s) and any pause
        deadline = time.monotonic() + 20.0
        while (emu.bank.torque_on & emu.deaf & ~emu.bank.watchdog_tripped).any() and \
                time.monotonic() < deadline:
            time.sleep(0.02)
        tripped = emu.bank.watchdog_tripped.copy()
        if stats is not None:
            stats.update(emu.stats.to_json())
    return res, log, tripped


def kinds(res: PerformResult) -> set[str]:
    return {f.kind for f in res.findings}


def test_dropped_replies_warn_and_continue(rig: tuple[Path, object], tmp_path: Path) -> None:
    res, log, _ = run(rig, ["drop_reply:servo=2,at=1.0,for=0.6,p=0.3"], tmp_path,
                      options=LOSSY)
    assert res.ok and "telemetry_missing" in kinds(res)
    r = read_log(log).records
    assert 0 < np.sum(r["ok"].min(axis=1) == 0) < 0.5 * len(r)


def test_corrupted_crc_warn_and_continue(rig: tuple[Path, object], tmp_path: Path) -> None:
    res, _, _ = run(rig, ["corrupt_crc:servo=1,at=1.0,for=0.5,p=0.3"], tmp_path)
    assert res.ok and "telemetry_missing" in kinds(res)


def test_delayed_replies_arrive_late_but_arrive(rig: tuple[Path, object],
                                                tmp_path: Path) -> None:
    stats: dict[str, object] = {}
    res, _log, _ = run(rig, ["delay_reply:servo=3,at=1.0,for=0.2,delay=0.004"], tmp_path,
                       stats=stats)
    # the emulator did hold servo 3's replies back, and every cycle still got its telemetry
    # (no wall-clock assertion: timing goals live in the benchmarks)
    assert int(stats["delayed_replies"]) > 5  # type: ignore[call-overload]
    assert res.ok and "telemetry_missing" not in kinds(res)


def test_a_servo_that_stops_answering_stops_the_performance(rig: tuple[Path, object],
                                                           tmp_path: Path) -> None:
    # the watchdog stays far above any pause (a healthy servo tripped by one would stop
    # the performance for another reason): the deaf servo trips it 2.54 s after it last
    # heard the host, which run() waits for
    res, _, tripped = run(rig, ["no_answer:servo=3,at=1.0"], tmp_path, options=LOSSY)
    assert res.stopped and res.stopped.startswith("comm_lost")
    assert bool(tripped[2])  # servo 3's bus watchdog stopped it (the others got torque off)
    lost = [f for f in res.findings if f.kind == "comm_lost"]
    assert lost and lost[0].servo_ids == (3,)  # named by a diagnostic ping


def test_overload_stops(rig: tuple[Path, object], tmp_path: Path) -> None:
    res, _, _ = run(rig, ["overload:servo=1,at=1.0"], tmp_path)
    assert res.stopped and res.stopped.startswith("hardware_error")
    assert next(f.servo_ids for f in res.findings if f.kind == "hardware_error") == (1,)


def test_overheat_stops(rig: tuple[Path, object], tmp_path: Path) -> None:
    res, _, _ = run(rig, ["overheat:servo=2,at=1.0"], tmp_path)
    assert res.stopped
    assert {"hardware_error", "overheat_stop"} <= kinds(res)


def test_warm_servo_holds_then_resumes(rig: tuple[Path, object], tmp_path: Path) -> None:
    # 4 degC under the XM430's 80 degC limit: inside the hold margin, outside the stop one
    res, log, _ = run(rig, ["overheat:servo=1,at=1.0,for=0.3,value=76"], tmp_path)
    assert res.ok and "overheat_hold" in kinds(res)
    r = read_log(log).records
    held = r["phase"] == PHASE_HOLD
    assert 20 <= np.sum(held) <= 40
    assert np.ptp(r["plan_t_s"][held]) == 0.0  # the plan's time froze


def test_brownout_above_reset_is_undervoltage(rig: tuple[Path, object], tmp_path: Path) -> None:
    res, _, _ = run(rig, ["brownout:at=1.0,for=0.5,value=9.0"], tmp_path)
    assert res.stopped and res.stopped.startswith("undervoltage")


def test_brownout_below_reset_reboots_the_servo(rig: tuple[Path, object],
                                               tmp_path: Path) -> None:
    # the servo is deaf for 5 cycles, then reboots (0.1 s of wall clock): comm_lost, 10
    # failed cycles in a row, must not come first when a pause loses a reply more
    res, _, _ = run(rig, ["brownout:servo=2,at=1.0,for=0.05,value=3.0"], tmp_path,
                    options=dataclasses.replace(
                        LOSSY, limits=dataclasses.replace(LOSSY.limits,
                                                          max_comm_failures=50)))
    assert res.stopped and "torque_lost" in kinds(res)


def test_reboot_loses_torque(rig: tuple[Path, object], tmp_path: Path) -> None:
    res, _, _ = run(rig, ["reboot:servo=1,at=1.0"], tmp_path, options=LOSSY)
    assert res.stopped and res.stopped.startswith(("torque_lost", "comm_lost"))
    assert "torque_lost" in kinds(res) or "comm_lost" in kinds(res)


class _NoStream:
    def unresponsive(self) -> list[int]:
        return []


def _tel(n: int, *, temp: float, amps: float, volts: float = 12.0) -> Telemetry:
    t = Telemetry.empty(n)
    t.position_rad[:] = 0.0
    t.velocity_rad_s[:] = 0.0
    t.load[:] = amps
    t.voltage_v[:] = volts
    t.temperature_c[:] = temp
    t.hw_error[:] = 0
    t.torque_enabled[:] = 1
    t.ok[:] = True
    return t


def test_predictive_temperature_warns_before_the_sensor_does(rig: tuple[Path, object]) -> None:
    robot, _ = rig
    hw = load_robot_hardware(robot)
    n = hw.n
    w = Watch(hw, _NoStream(), WatchLimits(), 100.0, [80.0] * n, [(9.5, 16.0)] * n)  # type: ignore[arg-type]
    assert not w.check(_tel(n, temp=50, amps=0.3))  # cool and lightly loaded
    found = w.check(_tel(n, temp=50, amps=2.0))  # 2 A on an XM430: heading past 80 degC
    pred = [f for f in found if f.kind == "overheat_predicted"]
    assert pred and pred[0].action == "warn" and "reaches its temperature limit" in \
        pred[0].message
    assert {f.kind for f in w.check(_tel(n, temp=79, amps=0.0))} >= {"overheat_stop"}
    assert {f.kind for f in w.check(_tel(n, temp=40, amps=0.0, volts=9.6))} == {"voltage_low"}


def test_fault_specs_parse_and_load(tmp_path: Path) -> None:
    f = parse_fault("drop_reply:servo=3,at=1.5,for=2,p=0.5")
    assert f == FaultSpec(FaultKind.DROP_REPLY, 3, 1.5, 2.0, 0.5)
    assert parse_fault(f.to_text()) == f
    toml = tmp_path / "f.toml"
    toml.write_text('[[fault]]\nkind = "brownout"\nservo = 2\nat = 1\nvalue = 5.5\n'
                    '[[fault]]\nkind = "reboot"\nat = 3\n')
    loaded = load_faults(toml)
    assert [x.kind for x in loaded] == [FaultKind.BROWNOUT, FaultKind.REBOOT]
    assert loaded[0].value == 5.5 and loaded[1].servo_id is None
    with pytest.raises(InputError, match="did you mean 'overheat'"):
        parse_fault("overheet:servo=1")
    with pytest.raises(InputError):
        parse_fault("brownout:servo=1")  # needs a value
