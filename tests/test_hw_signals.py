"""How a hardware command ends (issue 17 points 3, 4, 7): real signals sent to a real
``aer perform`` against a real emulated bus (``python -m aer_robot.hardware.emulator``, its own
process), then the emulated servos' torque read through its control channel; ``kill -9``
of a performance on a Protocol 1 rig (no bus watchdog: the guardian switches torque off);
options checked at the command line's boundary.

Nothing here waits for a time: each step waits (with a generous timeout) for the state it
needs, torque on before the signal, the process's exit, the servos' torque off."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from aer_robot.cli import main as hw_main
from aer_robot.hardware.emulator import BusHandle, emulated_bus
from aer_robot.hardware.telemetry import PHASE_SOFT_STOP, read_log
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S, TEST_WATCHDOG_S, write_rig

AER = [sys.executable, "-m", "aer_robot.cli"]
TIMEOUT_S = 120.0


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["OMP_NUM_THREADS"] = env["OPENBLAS_NUM_THREADS"] = "1"
    return env


def wait_for(cond: Callable[[], bool], what: str, timeout_s: float = TIMEOUT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.02)


def torque(h: BusHandle) -> list[bool]:
    return [bool(s["torque_on"]) for s in h.request(cmd="state")["servos"]]


def start_perform(robot: Path, scene: Path, port: str, log: Path) -> subprocess.Popen[str]:
    """``aer perform`` with the bus watchdog and reply timeout of tests
    (aer_robot.hardware.testing):
    the 0.1 s default trips whenever this loaded machine stalls the process that long."""
    return subprocess.Popen([*AER, "perform", str(scene), "--robot", str(robot), "--port",
                             port, "--force", "--telemetry", str(log),
                             "--watchdog", str(TEST_WATCHDOG_S),
                             "--reply-timeout", str(TEST_REPLY_TIMEOUT_S)],
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True)


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGTERM, signal.SIGINT,
                                 signal.SIGQUIT])
def test_a_signal_ends_perform_with_the_soft_stop_and_torque_off(tmp_path: Path,
                                                                 sig: signal.Signals) -> None:
    robot, scene = write_rig(tmp_path, hold_s=20.0)  # a minute of plan: ends by the signal
    log = tmp_path / "run.tel"
    with emulated_bus(robot, in_process=False) as h:
        proc = start_perform(robot, scene, h.port, log)
        try:
            wait_for(lambda: all(torque(h)) or proc.poll() is not None, "torque on")
            assert proc.poll() is None, proc.communicate()[0]
            proc.send_signal(sig)
            out, _ = proc.communicate(timeout=TIMEOUT_S)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert proc.returncode == 128 + sig, out
        assert f"stop requested ({sig.name}): soft stop" in out
        assert "Traceback" not in out
        assert not any(torque(h))  # torque off on every servo
    t = read_log(log)
    assert len(t.records) > 0 and t.records["phase"][-1] == PHASE_SOFT_STOP


def test_kill_9_on_protocol1_the_guardian_switches_torque_off(tmp_path: Path) -> None:
    """Protocol 1 servos have no bus watchdog: after ``kill -9`` of the host only the
    guardian's broadcast turns their torque off."""
    robot, scene = write_rig(tmp_path, ("MX-28", "MX-28", "AX-12A"), protocol=1,
                             tension_nm=6.0, hold_s=20.0)
    with emulated_bus(robot, in_process=False) as h:
        proc = start_perform(robot, scene, h.port, tmp_path / "p1.tel")
        try:
            wait_for(lambda: all(torque(h)) or proc.poll() is not None, "torque on")
            assert proc.poll() is None, proc.communicate()[0]
            proc.kill()  # SIGKILL: nothing of the process runs any more
            proc.wait(timeout=TIMEOUT_S)
        finally:
            if proc.poll() is None:
                proc.kill()
        wait_for(lambda: not any(torque(h)), "the guardian's torque off")
        assert proc.returncode == -signal.SIGKILL


@pytest.mark.parametrize(("option", "value", "expected"), [
    ("--watchdog", "0", "cannot be switched off"),
    ("--watchdog", "-1", "--watchdog -1.0: expected 0.03..2.54 s"),
    ("--watchdog", "0.01", "at least 3 control periods"),
    ("--rate", "-5", "--rate -5.0: expected a number > 0"),
    ("--telemetry", "/nonexistent-folder/run.tel", "existing folder"),
    ("--loops", "0", "--loops 0: expected an integer >= 1"),
    ("--end", "-1", "--end -1.0: expected a number > 0"),
])
def test_perform_options_are_checked_at_the_boundary(tmp_path: Path, option: str, value: str,
                                                     expected: str,
                                                     capsys: pytest.CaptureFixture[str]
                                                     ) -> None:
    robot, scene = write_rig(tmp_path)
    code = hw_main(["perform", str(scene), "--robot", str(robot), "--port", "/dev/null",
                    "--force", option, value])
    out = capsys.readouterr().out
    assert code == 2, out
    assert expected in out and out.startswith("error: "), out


@pytest.mark.parametrize(("argv", "expected"), [
    (["calibrate", "--gains", "200,abc"], "--gains 200,abc: expected"),
    (["calibrate", "-o", "/nonexistent-folder/c.toml"], "existing folder"),
    (["capture", "-o", "x.act", "--rate", "-1"], "--rate -1.0: expected a number > 0"),
    (["capture", "-o", "/nonexistent-folder/x.act"], "existing folder"),
])
def test_calibrate_and_capture_options_are_checked(tmp_path: Path, argv: list[str],
                                                   expected: str,
                                                   capsys: pytest.CaptureFixture[str]
                                                   ) -> None:
    robot, _scene = write_rig(tmp_path)
    code = hw_main([*argv, "--robot", str(robot), "--port", "/dev/null"])
    out = capsys.readouterr().out
    assert code == 2, out
    assert expected in out, out


def test_servo_value_is_checked(capsys: pytest.CaptureFixture[str]) -> None:
    code = hw_main(["servo", "set", "led", "on", "--port", "/dev/null", "--id", "1"])
    assert code == 2
    assert "VALUE on: expected an integer" in capsys.readouterr().out
