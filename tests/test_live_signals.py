"""``aer live --port`` ends cleanly on every signal that can be caught (issue 17 point 3):
a real ``aer live`` process streams to a real ``aer bus serve`` (the emulated bus on a
pseudo-terminal, in lockstep), gets SIGINT, SIGTERM, SIGHUP or SIGQUIT, and must leave
through the soft stop with torque off on every servo and the take written, exit 128 + the
signal's number (as ``aer perform``: aer_robot.stop_signals) and say which signal ended
it. A host pause (SIGSTOP, then SIGCONT) far longer than the bus watchdog trips the servos'
watchdogs: the session must report the trip and exit 1, not 0.

Nothing here is timed: the session is known to stream when it prints its first status
line; the waits are timeouts far above any scheduling delay. The bus watchdog is 2.5 s
(the servos' longest, far above any pause of a loaded machine), in the trip test too: an
8 s stop of the process trips it for sure (the bus process, whose watchdog runs on the
wall clock, need only run once in the 5.5 s after the trip is due), where a 0.1 s
watchdog also tripped on any stall of the loaded machine before the stop.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from aer_robot.hardware.emulator import ControlClient
from aer_robot.hardware.testing import write_rig


@dataclass
class Served:
    link: Path
    robot: Path
    scene: Path
    proc: subprocess.Popen[str]

    def servos(self) -> list[dict[str, Any]]:
        ctl = ControlClient(str(self.link) + ".ctl")
        try:
            return list(ctl.request(cmd="state")["servos"])
        finally:
            ctl.close()

    def trips(self) -> int:
        ctl = ControlClient(str(self.link) + ".ctl")
        try:
            return int(ctl.request(cmd="stats")["stats"]["watchdog_trips"])
        finally:
            ctl.close()


def _aer(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from aer_robot.cli import main; "
            "sys.exit(main(sys.argv[1:]))", *args]


@pytest.fixture
def served(tmp_path: Path) -> Iterator[Served]:
    """``aer bus serve`` of a three-servo rig (lockstep, simple plant) behind a link."""
    robot, scene = write_rig(tmp_path / "rig")
    link = tmp_path / "dxl"
    proc = subprocess.Popen(_aer("bus", "serve", "--robot", str(robot), "--link", str(link)),
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("READY"):
            break
    try:
        yield Served(link, robot, scene, proc)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=30)


class Live:
    """An ``aer live --port`` process; its stdout read on a thread (every line kept)."""

    def __init__(self, served: Served, record: Path, *extra: str) -> None:
        self.record = record
        self.proc = subprocess.Popen(
            _aer("live", str(served.scene), "--robot", str(served.robot), "--port",
                 str(served.link), "--lockstep", "--reply-timeout", "2.0", "--no-keyboard",
                 "--no-gamepad", "--no-shape-solver", "--osc", "0", "--record", str(record),
                 "--json", "--duration", "600", *extra),
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            stdin=subprocess.DEVNULL)
        self.lines: list[str] = []
        self.streaming = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            if line.startswith("status: "):  # the first status: a second of streaming
                self.streaming.set()
        self.streaming.set()

    def wait_streaming(self) -> None:
        assert self.streaming.wait(120), self.lines
        assert self.proc.poll() is None, (self.lines, self._stderr())

    def _stderr(self) -> str:
        return self.proc.stderr.read() if self.proc.stderr and self.proc.poll() is not None \
            else ""

    def finish(self) -> tuple[int, dict[str, Any], str]:
        code = self.proc.wait(timeout=120)
        self._reader.join(30)
        err = self._stderr()
        summary = json.loads(self.lines[-1])
        return code, summary, err


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGHUP,
                                 signal.SIGQUIT])
def test_a_signal_ends_the_session_through_the_soft_stop(served: Served, tmp_path: Path,
                                                         sig: signal.Signals) -> None:
    live = Live(served, tmp_path / "take", "--watchdog", "2.5")
    live.wait_streaming()
    assert any(s["torque_on"] for s in served.servos())  # it is streaming with torque on
    live.proc.send_signal(sig)
    code, summary, err = live.finish()
    assert code == 128 + sig, (live.lines, err)  # 130 SIGINT, 143 SIGTERM, 129, 131
    assert summary["exit_code"] == code
    assert summary["signal"] == sig.name and summary["stop_reason"] == sig.name
    assert summary["problems"] == [] and summary["steps"] > 100
    assert f"{sig.name}: soft stop, torque off, writing the take" in live.lines
    assert "Traceback" not in err
    # the emulated servos: torque off, watchdog disarmed, none tripped
    state = served.servos()
    assert [s["torque_on"] for s in state] == [False] * 3
    assert not any(s["watchdog_tripped"] for s in state) and served.trips() == 0
    # the take is written: the rig's robot, as long as the session streamed
    scene = (tmp_path / "take" / "take.scene").read_text()
    assert "\nrobot rig\n" in scene and (tmp_path / "take" / "take.edits").is_file()
    assert f"({summary['steps'] / 100:.2f} s)" in scene


@pytest.mark.parametrize("when", ["OSC listening", "latency timer"])
def test_a_signal_while_starting_still_ends_with_torque_off(served: Served, tmp_path: Path,
                                                            when: str) -> None:
    """Sent as soon as OSC listens (the planner is being built: nothing is switched on) or
    as soon as the bus output reports the latency timer (just before its soft start: the
    request cuts the soft start short): wherever it lands, the same clean end."""
    live = Live(served, tmp_path / "take", "--watchdog", "2.5")
    for _ in range(2400):
        if any(when in x for x in live.lines) or live.proc.poll() is not None:
            break
        live.streaming.wait(0.05)
    live.proc.send_signal(signal.SIGTERM)
    code, summary, err = live.finish()
    assert code == 128 + signal.SIGTERM, (live.lines, err)
    assert summary["signal"] == "SIGTERM" and summary["problems"] == []
    assert [s["torque_on"] for s in served.servos()] == [False] * 3
    assert (tmp_path / "take" / "take.scene").is_file()


def test_a_tripped_watchdog_is_reported_and_the_exit_is_not_zero(served: Served,
                                                                 tmp_path: Path) -> None:
    live = Live(served, tmp_path / "take", "--watchdog", "2.5")
    live.wait_streaming()
    os.kill(live.proc.pid, signal.SIGSTOP)  # the host falls silent 3 x the watchdog
    try:
        threading.Event().wait(8.0)
    finally:
        os.kill(live.proc.pid, signal.SIGCONT)
    # the streamer finds the trip and stops; a SIGTERM after that changes nothing
    code, summary, err = live.finish()
    assert code == 1, (live.lines, err)
    assert summary["watchdog_tripped"] == [1, 2, 3], summary
    assert any("watchdog" in p for p in summary["problems"]), summary
    assert "error: bus watchdog tripped" in err
    assert served.trips() >= 3
    assert [s["torque_on"] for s in served.servos()] == [False] * 3
    assert (tmp_path / "take" / "take.scene").is_file()


class _Target:
    def __init__(self) -> None:
        self.reasons: list[str] = []

    def request_stop(self, reason: str) -> None:
        self.reasons.append(reason)


def test_stop_signals_is_one_rule_for_every_command() -> None:
    """aer_robot.stop_signals, shared by ``aer live`` and ``aer perform``: the first real
    signal acts (a controlled stop, or Interrupted where the command was), later ones are
    only recorded, the exit code is 128 + N, and the old handlers come back."""
    from aer_robot.stop_signals import Interrupted, StopSignals

    before = signal.getsignal(signal.SIGUSR1)
    target = _Target()
    with StopSignals(defer=True) as stop:  # aer live: a signal before the session stops it
        os.kill(os.getpid(), signal.SIGUSR1)
        stop.attach(target)
        os.kill(os.getpid(), signal.SIGTERM)
    assert target.reasons == ["SIGUSR1"] and stop.received == ["SIGUSR1", "SIGTERM"]
    assert stop.reason == "SIGUSR1" and stop.exit_code == 128 + signal.SIGUSR1
    assert signal.getsignal(signal.SIGUSR1) == before
    with pytest.raises(Interrupted) as caught, StopSignals():  # aer servo, calibrate, capture
        os.kill(os.getpid(), signal.SIGHUP)
    assert caught.value.exit_code == 129
    asked: list[int] = []
    with StopSignals(lambda signum: asked.append(signum) is None) as stop:  # aer perform
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)
    assert asked == [signal.SIGINT] and stop.exit_code == 130
