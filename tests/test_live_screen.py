"""``aer live``'s screen (issue 15.1): banner, key map, state, counters and the event feed.

The command runs in a real terminal, a tmux pane (Debian's tmux; the test skips where it is
missing), with the MuJoCo output (``--sim``, no viewer) on the wall clock; the screen is
read with ``tmux capture-pane``. Every wait is for text, with timeouts far above any
start-up or scheduling delay; nothing is timed. Without a terminal the command falls back
to the status lines, and ``--quiet`` prints neither.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from pythonosc.udp_client import SimpleUDPClient

from aer_robot.live.events import SetControl, Trigger
from aer_robot.live.input_map import load_mapping
from aer_robot.live.inputs import Gate, KeyboardInput, gate_for
from aer_robot.live.screen import render
from aer_robot.live.session import LiveSession, LockstepClock, RecordingOutput, build_planner

REPO = Path(__file__).resolve().parents[1]
WAIT_S = 240.0  # start-up on a loaded 2-core machine takes seconds; this is far above it


class Pane:
    """A tmux pane running one command, on a tmux server of its own."""

    def __init__(self, socket: Path, command: str) -> None:
        self.base = ["tmux", "-S", str(socket)]
        env = {k: v for k, v in os.environ.items() if k != "TMUX"}
        env["MUJOCO_GL"] = "egl"
        subprocess.run([*self.base, "new-session", "-d", "-s", "live", "-x", "160", "-y", "60",
                        command], check=True, env=env, cwd=REPO)

    def text(self) -> str:
        p = subprocess.run([*self.base, "capture-pane", "-p", "-J", "-t", "live", "-S", "-200"],
                           capture_output=True, text=True, check=False)
        return p.stdout

    def wait(self, what: Callable[[str], bool] | str, timeout_s: float = WAIT_S) -> str:
        test = what if callable(what) else (lambda s: what in s)
        end = time.monotonic() + timeout_s
        while True:
            s = self.text()
            if test(s):
                return s
            if time.monotonic() > end:
                raise AssertionError(f"waited for {what!r}; the screen:\n{s}")
            time.sleep(0.2)

    def keys(self, *keys: str) -> None:
        subprocess.run([*self.base, "send-keys", "-t", "live", *keys], check=True)

    def kill(self) -> None:
        subprocess.run([*self.base, "kill-server"], capture_output=True, check=False)


@pytest.fixture
def pane_factory(tmp_path: Path) -> Iterator[Callable[[str], Pane]]:
    if shutil.which("tmux") is None:
        pytest.skip("no tmux here (Debian's tmux; .ci/run installs it)")
    panes: list[Pane] = []

    def make(command: str) -> Pane:
        pane = Pane(tmp_path / "tmux.sock", command)
        panes.append(pane)
        return pane

    yield make
    for p in panes:
        p.kill()


def _counters(screen: str, name: str) -> list[int]:
    """The counters row of input ``name`` on the screen (the last one drawn)."""
    rows = [line.split() for line in screen.splitlines()
            if re.match(rf"^{name}\s+\d+(\s+\d+){{7}}\s*$", line)]
    assert rows, f"no counters row for {name}:\n{screen}"
    return [int(x) for x in rows[-1][1:]]


def test_the_live_screen_in_a_terminal(pane_factory: Callable[[str], Pane],
                                       tmp_path: Path) -> None:
    take = tmp_path / "take"
    cmd = " ".join(shlex.quote(a) for a in [
        sys.executable, "-m", "aer_robot.cli", "live", "greeting", "--robot", "aer_torso",
        "--sim", "--no-gamepad", "--no-shape-solver", "--osc", "0", "-o", str(take)])
    pane = pane_factory(f"{cmd}; echo EXIT=$?; sleep 600")
    # the banner and the key map, then the state once the session runs
    screen = pane.wait("running:")
    assert "aer live  greeting on aer_torso -> MuJoCo" in screen
    assert "keys: w trigger wave  b trigger beckon" in screen and "q stop" in screen
    assert "(none yet)" in screen
    port = int(re.search(r"OSC listening on 127\.0\.0\.1:(\d+)", screen).group(1))  # type: ignore[union-attr]
    assert _counters(screen, "keyboard")[:2] == [0, 0]
    # a key press shows up as a trigger, and the keyboard's counters move
    pane.keys("w")
    screen = pane.wait(lambda s: re.search(r"key 'w'\s+trigger wave\s+ok", s) is not None)
    assert _counters(pane.wait(lambda s: _counters(s, "keyboard")[1] == 1), "keyboard")[:2] \
        == [1, 1]
    # OSC: an unknown action, a value out of range and a good one, each shown as it arrived
    osc = SimpleUDPClient("127.0.0.1", port)
    osc.send_message("/aer/trigger", "moonwalk")
    osc.send_message("/aer/control/tension", 7.0)
    osc.send_message("/aer/control/tempo", 1.5)
    screen = pane.wait(lambda s: "tempo = 1.5" in s and "tension = 7" in s
                       and "trigger moonwalk" in s)
    assert re.search(r"osc:/aer/trigger\s+trigger moonwalk\s+unknown action", screen), screen
    assert re.search(r"osc:/aer/control/tension\s+tension = 7\s+out of range", screen), screen
    assert re.search(r"osc:/aer/control/tempo\s+tempo = 1\.5\s+ok", screen), screen
    # counters: received, accepted, unknown, out of range, rate-limited, unauthorised, ...
    screen = pane.wait(lambda s: _counters(s, "osc")[0] == 3)
    assert _counters(screen, "osc") == [3, 1, 1, 1, 0, 0, 0, 0]
    screen = pane.wait(lambda s: re.search(r"tempo 1\.50\s", s) is not None)
    # q ends it cleanly: the soft stop, the summary after the screen, the take written
    pane.keys("q")
    screen = pane.wait("EXIT=")
    assert "EXIT=0" in screen, screen
    assert re.search(r"key 'q'\s+stop\s+ok", screen), screen
    summary = screen[screen.rindex("events (latest last):"):]
    assert re.search(r"\d+ steps, 3 events", summary), summary
    assert "Traceback" not in screen
    assert (take / "take.scene").is_file()


def _run(args: list[str], tmp_path: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "MUJOCO_GL": "egl"}
    return subprocess.run([sys.executable, "-m", "aer_robot.cli", "live", "greeting",
                           "--robot", "aer_torso", "--sim", "--no-keyboard", "--no-gamepad",
                           "--no-shape-solver", "--duration", "1.5", "-o",
                           str(tmp_path / "take"), *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=600)


def test_without_a_terminal_status_lines_and_quiet_none(tmp_path: Path) -> None:
    p = _run([], tmp_path)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "status: t " in p.stdout and "keys:" not in p.stdout
    q = _run(["--quiet"], tmp_path)
    assert q.returncode == 0, q.stderr[-2000:]
    assert "status:" not in q.stdout and "keys:" not in q.stdout
    assert re.search(r"\d+ steps, 0 events", q.stdout), q.stdout


def test_the_feed_and_the_snapshot_hold_what_happened() -> None:
    setup = build_planner("greeting", robot="aer_torso", warm=False)
    mapping = load_mapping(None)
    gate = gate_for(mapping, setup.planner.library)
    r, w = os.pipe()
    keys = KeyboardInput(gate, mapping, fd=r)
    s = LiveSession(setup.planner, RecordingOutput(), rate_hz=setup.rate_hz,
                    clock=LockstepClock(), inputs=[keys])
    idle: list[float] = []
    s.on_idle = idle.append
    gate.on_drop = s.note_dropped
    os.write(w, b"wz")  # a mapped key and one that maps to nothing
    s.submit(SetControl("tension", 0.75))
    s.run(0.3)
    assert idle  # the idle hook ran between cycles
    ok = Gate(["wave"], on_drop=s.note_dropped)
    assert ok.admit(0.0, Trigger("dance", source="osc:/aer/trigger")) is None
    assert ok.admit(0.0, SetControl("tempo", 9.0, source="osc:/aer/control/tempo")) is None
    snap = s.snapshot()
    feed = [(f.source, f.what, f.outcome) for f in snap.feed]
    assert ("key 'w'", "trigger wave", "ok") in feed
    assert ("api", "tension = 0.75", "ok") in feed
    assert feed[-2:] == [("osc:/aer/trigger", "trigger dance", "unknown action"),
                         ("osc:/aer/control/tempo", "tempo = 9", "out of range")]
    assert snap.running and snap.running[0].startswith("wave")
    assert snap.controls["tension"] == 0.75
    assert snap.inputs["keyboard"]["unknown"] == 1 and snap.inputs["keyboard"]["accepted"] == 1
    from rich.console import Console

    console = Console(width=160, record=True, file=open(os.devnull, "w"))  # noqa: SIM115
    console.print(render(snap, title="t", keymap={"w": "trigger wave"}))
    text = console.export_text()
    assert "running: wave" in text and "tension 0.75" in text
    assert re.search(r"keyboard\s+2\s+1\s+1\s", text), text
    keys.close()
    os.close(r)
    os.close(w)
    s.close()
