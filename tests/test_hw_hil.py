"""Hardware in the loop, end to end through the command line (issue 6): ``aer bus serve
--plant mujoco`` (lockstep, so deterministic) serves aer_torso on a pty; ``aer rehearse``
stores the greeting's verdicts in a temporary validation store; ``aer perform`` streams the
greeting to the bus *without* ``--force`` (the validation gate lets it through), logging
telemetry; the log's measured angles agree with ``rehearse_servo`` of the same plan.

The bound on the agreement: both sides are the same firmware model
(``aer_robot.hardware.dynamixel.firmware``)
on the same MuJoCo model driven by the same registers, so they differ only by (a) the state
at the plan's start (the performance soft-starts from the emulator's rest pose, the
rehearsal starts settled at the plan's first pose), which the nonlinear parts of the plant
(joint limits, effort limits, contacts) carry into the fast moves, and (b) Present Position's
pulse resolution (0.0015 rad, 0.0005 rad RMS). Measured: worst joint r_elbow_pitch 0.0024 rad
RMS, median 0.0005 rad; two performances on the same bus from different start states differ
by 0.0018 rad. The test allows 0.01 rad (four times the measured worst, a tenth of the
tracking threshold): a real divergence (one cycle of offset is 0.06 rad on the beckon, a
missed gravity term or gain several hundredths) is far above it.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S, TEST_WATCHDOG_S

ROBOT = "aer_torso"
AER = [sys.executable, "-m", "aer_robot.cli"]
#: the log's measured angles may differ from the servo rehearsal's by this much RMS per joint
MAX_AGREEMENT_RMS_RAD = 0.01
#: lockstep on the host (no sleeping between cycles); the reply timeout and the bus watchdog,
#: which run on the wall clock, far above any pause of the two processes on a loaded machine
#: (aer_robot.hardware.testing)
LOCKSTEP = ["--lockstep", "--reply-timeout", str(TEST_REPLY_TIMEOUT_S),
            "--watchdog", str(TEST_WATCHDOG_S)]


def _env(store: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["AER_VALIDATION_DIR"] = str(store)  # never the user's ~/.cache
    env.setdefault("MUJOCO_GL", "egl")
    env["OMP_NUM_THREADS"] = env["OPENBLAS_NUM_THREADS"] = "1"
    return env


def _run(args: list[str], env: dict[str, str], timeout_s: float = 900.0
         ) -> subprocess.CompletedProcess[str]:
    """Run ``aer ARGS``; ``timeout_s`` only bounds a hung command (a performance of
    greeting on the MuJoCo bus took over 120 s beside three CPU-bound processes)."""
    return subprocess.run(AER + args, env=env, capture_output=True, text=True,
                          timeout=timeout_s, check=False)


@pytest.fixture
def served_torso(tmp_path: Path) -> Iterator[tuple[Path, dict[str, str]]]:
    """``aer bus serve --robot aer_torso --plant mujoco --link PATH`` (lockstep)."""
    env = _env(tmp_path / "validations")
    link = tmp_path / "dxl"
    proc = subprocess.Popen([*AER, "bus", "serve", "--robot", ROBOT, "--plant", "mujoco",
                             "--link", str(link)],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)
    lines: queue.Queue[str | None] = queue.Queue()

    def pump() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.put(line.rstrip("\n"))
        lines.put(None)

    threading.Thread(target=pump, daemon=True).start()
    seen: list[str] = []
    try:
        while True:
            line = lines.get(timeout=300)
            assert line is not None, f"aer bus serve ended early: {seen}"
            seen.append(line)
            if line.startswith("READY"):
                break
        assert "MODE plant=mujoco lockstep 0.01 s/cycle" in seen, seen
        assert link.is_symlink()
        yield link, env
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            assert proc.wait(timeout=120) == 0
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()


def test_perform_greeting_on_the_mujoco_bus_agrees_with_servo_rehearsal(
        served_torso: tuple[Path, dict[str, str]], tmp_path: Path) -> None:
    from aer_robot.hardware.perform import check_validation
    from aer_robot.hardware.rehearse_servo import rehearse_servo
    from aer_robot.hardware.robot import load_robot_hardware
    from aer_robot.hardware.telemetry import PHASE_PLAN, compare_with_rehearsal, read_log
    from aer_robot.planning import plan_scene

    link, env = served_torso
    store = Path(env["AER_VALIDATION_DIR"])
    brep = plan_scene("greeting", [], [], ROBOT)
    hw = load_robot_hardware(ROBOT)

    # no verdict yet: the gate refuses
    res = _run(["perform", "greeting", "--robot", ROBOT, "--port", str(link), *LOCKSTEP], env)
    assert res.returncode == 1 and "refused" in res.stdout, res.stdout + res.stderr

    # rehearse: the dynamic verdict (torques, balance) and the servo-mode one
    res = _run(["rehearse", "greeting", "--robot", ROBOT, "--no-progress"], env)
    assert res.returncode == 0, res.stdout + res.stderr
    res = _run(["rehearse", "greeting", "--robot", ROBOT, "--mode", "servo", "--json"], env)
    assert res.returncode == 0, res.stdout + res.stderr
    servo_report = json.loads(res.stdout)
    assert servo_report["validated"], servo_report["problems"]
    # the arm's lag is the plan's (kd/K), reported as a warning, not a servo failure
    assert servo_report["lag_s"]["r_elbow_pitch"] == pytest.approx(0.1, abs=0.01)
    assert max(servo_report["response_rms_rad"].values()) < servo_report["max_rms_rad"]
    records = list(store.glob("*.json"))
    assert len(records) == 1
    record = json.loads(records[0].read_text())
    assert set(record["reports"]) == {"dynamic", "servo"}
    assert all(r["validated"] for r in record["reports"].values())
    assert "passed" in check_validation(brep, hw, directory=store)

    # perform without --force: the gate lets it through
    log = tmp_path / "greeting.tel"
    res = _run(["perform", "greeting", "--robot", ROBOT, "--port", str(link), *LOCKSTEP,
                "--telemetry", str(log)], env)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "validation record found" in res.stdout
    n_plan = round(brep.duration_s * hw.bus.control_rate_hz) + 1
    assert f"performed {n_plan} plan cycles" in res.stdout, res.stdout

    tel = read_log(log)
    assert tel.header["plan_hash"] == brep.plan_hash()
    assert not [e for e in tel.events if e.get("action") == "stop"], tel.events
    plan = tel.records[tel.records["phase"] == PHASE_PLAN]
    assert len(plan) == n_plan
    # lockstep, and a reply timeout far above any pause of either process: every cycle
    # has its telemetry (with the SDK's 34 ms, 2-6 of 1221 went missing with two busy
    # loops on the two cores)
    missing = int(np.sum(~np.all(plan["ok"] == 1, axis=1)))
    assert missing == 0, f"plan cycles without complete telemetry: {missing}"
    # it tracks the plan: every joint the plan moves follows most of its range (with the
    # lag of the rehearsal it reproduces: the plan's kd plus the back-EMF, issue 13.1)
    moving = np.ptp(plan["plan_rad"], axis=0) > 0.3
    assert moving.sum() >= 5
    span = np.ptp(plan["meas_rad"], axis=0) / np.maximum(np.ptp(plan["plan_rad"], axis=0),
                                                          1e-9)
    assert np.all(span[moving] > 0.75), dict(zip(tel.joints, span.round(2), strict=True))
    tracking = tel.tracking_error_rad()
    assert np.all(tracking < 0.15), dict(zip(tel.joints, tracking.round(3), strict=True))

    # and it agrees with the servo-mode rehearsal of the same plan
    reh = rehearse_servo(brep, ROBOT)
    agree = compare_with_rehearsal(tel, reh.q_rad, joints=reh.dof_names,
                                   rate_hz=reh.rate_hz, q_plan_rad=reh.q_plan_rad)
    print(agree.summary())
    name, worst = agree.worst
    print(f"worst {name} {worst:.4f} rad RMS, max {float(np.max(agree.max_rad)):.4f} rad")
    assert agree.cycles == n_plan
    assert worst < MAX_AGREEMENT_RMS_RAD, agree.summary()
    # the performance tracks the plan as the rehearsal said it would
    np.testing.assert_allclose(agree.tracking_rms_rad, agree.rehearsal_tracking_rms_rad,
                               atol=MAX_AGREEMENT_RMS_RAD)
    reported = np.array([servo_report["tracking_rms_rad"][n] for n in reh.dof_names])
    np.testing.assert_allclose(reh.tracking_rms_rad, reported, atol=1e-9)
    # the same comparison from the command line
    res = _run(["telemetry", str(log), "--compare-servo-rehearsal", "greeting", "--json"], env)
    assert res.returncode == 0, res.stdout + res.stderr
    cli = json.loads(res.stdout)["servo_rehearsal"]
    assert cli["cycles"] == n_plan and cli["worst_joint"] == name
    assert cli["worst_rms_rad"] == pytest.approx(worst, abs=1e-9)


def test_compliant_response_and_the_servo_verdict() -> None:
    """The servo-mode verdict judges the servo against the plan's compliant response (its
    own kd/K lag), not against the planned angles: a joint that lags exactly as designed
    only warns; one that strays from the designed response fails."""
    from aer_robot.hardware.rehearse_servo import ServoRehearsal, compliant_response

    rate = 100.0
    t = np.arange(301) / rate
    plan = np.where(t >= 0.5, 1.0, 0.0)[:, None]  # a 1 rad step at 0.5 s
    k, kd = np.full_like(plan, 10.0), np.full_like(plan, 1.0)  # kd/K = 0.1 s
    resp = compliant_response(plan, k, kd, rate)
    after = t >= 0.5
    np.testing.assert_allclose(resp[after, 0], 1 - np.exp(-(t[after] - 0.49) / 0.1),
                               atol=1e-12)
    assert np.all(resp[~after] == 0.0)
    np.testing.assert_array_equal(compliant_response(plan, k, 0 * kd, rate), plan)

    def rehearsal(q: np.ndarray) -> ServoRehearsal:
        z = np.zeros_like(plan)
        return ServoRehearsal(
            robot="rig", dof_names=("elbow",), rate_hz=rate, t_s=t, q_plan_rad=plan,
            q_rad=q, setpoint_rad=plan, stiffness_nm_per_rad=k, torque_nm=z,
            current_a=z, temperature_c=z + 25.0, hw_error=np.zeros(plan.shape, np.int64),
            clamps=np.zeros(plan.shape, np.uint8), stall_torque_nm=np.array([1.5]),
            plan_hash="0" * 64, robot_hash="0" * 64, wall_time_s=0.0,
            tension_nm_per_rad=k, damping_nm_s_per_rad=kd)

    lagging = rehearsal(resp)
    assert lagging.tracking_rms_rad[0] > 0.1  # the plan's own lag
    rep = lagging.report()
    assert rep["validated"] and rep["response_rms_rad"]["elbow"] < 1e-12
    assert rep["lag_s"]["elbow"] == pytest.approx(0.1)
    assert any("lags by design (kd/K = 0.10 s)" in w for w in rep["warnings"])
    stuck = rehearsal(np.zeros_like(plan))  # never moves: the servo's fault
    rep = stuck.report()
    assert not rep["validated"]
    assert "strays from the plan's compliant response" in rep["problems"][0]
