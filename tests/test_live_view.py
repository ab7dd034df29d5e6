"""``aer live --sim --view``: the live simulation in MuJoCo's passive viewer (issue 8).

Headless, what can be checked is checked: with no display the option is refused at once
(before any input opens) with an error naming it, and a display that cannot be opened is
refused the same way instead of GLFW ending the process from the viewer's thread. Where an
X virtual framebuffer (``Xvfb``) is installed, the real viewer runs on it, in a child
process: it is synced after every control step, lockstep and real time, closes with the
output's ``stop`` and leaves nothing running, so the process exits cleanly; and the command
line runs a short session with ``--view``. Without Xvfb that test skips (nothing of the
viewer is faked)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from aer_robot.cli import main
from aer_robot.errors import InputError
from aer_robot.sim.live_output import SimOutput, require_display

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture
def no_display(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)


def test_view_without_a_display_is_a_clear_error(no_display: None, tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(InputError, match="--view") as err:
        SimOutput("aer_torso", view=True)
    assert "DISPLAY" in str(err.value) and "desktop session" in str(err.value)
    take = tmp_path / "take"
    code = main(["live", "greeting", "--robot", "aer_torso", "--sim", "--view",
                 "--no-keyboard", "--no-gamepad", "--duration", "0.2", "--record", str(take)])
    assert code == 2
    msg = capsys.readouterr().err
    assert msg.startswith("error: --view: found no display (neither DISPLAY nor "
                          "WAYLAND_DISPLAY is set), expected a desktop session"), msg
    assert not take.exists()  # refused before the session started
    # the viewer shows the simulation: not with the bus output
    code = main(["live", "greeting", "--view", "--port", "/dev/null", "--no-keyboard",
                 "--record", str(take)])
    assert code == 2 and "--view with --port" in capsys.readouterr().err


def test_a_display_that_cannot_be_opened_is_refused(monkeypatch: pytest.MonkeyPatch) -> None:
    n = next(n for n in range(4242, 4300) if not Path(f"/tmp/.X11-unix/X{n}").exists())
    monkeypatch.setenv("DISPLAY", f":{n}")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(InputError, match=f"--view: found a display that cannot be opened "
                       f"\\(':{n}'\\)"):
        require_display("--view")


VIEW_SCRIPT = textwrap.dedent("""
    import json, threading
    from aer_robot.live.events import Trigger
    from aer_robot.live.session import LiveSession, LockstepClock, WallClock, build_planner
    from aer_robot.sim.live_output import SimOutput

    out = {}
    for mode in ("lockstep", "realtime"):
        setup = build_planner("greeting", robot="aer_torso")
        lock = mode == "lockstep"
        sim = SimOutput("aer_torso", rate_hz=setup.rate_hz, lockstep=lock, view=True)
        clock = LockstepClock() if lock else WallClock.started()
        s = LiveSession(setup.planner, sim, rate_hz=setup.rate_hz, clock=clock)
        s.submit(Trigger("wave"))
        s.run(0.5)
        v = sim.viewer
        running = v.running
        with sim._lock:
            steps, syncs = sim.k, v.syncs
        s.close()
        out[mode] = {"running": running, "steps": steps, "syncs": syncs,
                     "closed": v.closed, "alive": [t.is_alive() for t in v._threads],
                     "after_stop_running": v.running}
    out["threads"] = [t.name for t in threading.enumerate()]
    print("RESULT " + json.dumps(out))
""")


def test_the_viewer_syncs_every_control_step_and_closes(virtual_display: str,
                                                        tmp_path: Path) -> None:
    env = {**os.environ, "DISPLAY": virtual_display, "MUJOCO_GL": "egl"}
    env.pop("WAYLAND_DISPLAY", None)
    p = subprocess.run([sys.executable, "-c", VIEW_SCRIPT], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]  # closed cleanly: no crash at exit
    line = next(x for x in p.stdout.splitlines() if x.startswith("RESULT "))
    got = json.loads(line[len("RESULT "):])
    lock, real = got["lockstep"], got["realtime"]
    # lockstep: 0.5 s at 100 Hz pushed 51 steps (plus the lookahead), each shown once,
    # after the first view at start
    assert lock["running"] and lock["steps"] >= 50 and lock["syncs"] == lock["steps"] + 1
    # real time: the physics thread syncs after each of its control steps
    assert real["running"] and real["steps"] > 0 and real["syncs"] == real["steps"] + 1
    for mode in (lock, real):  # stop closed the window and its thread ended
        assert mode["closed"] and not mode["after_stop_running"] and mode["alive"] == [False]
    assert got["threads"] == ["MainThread"]
    # the command line: a short session with --view, its take written
    take = tmp_path / "take"
    p = subprocess.run([sys.executable, "-m", "aer_robot.cli", "live", "greeting", "--robot",
                        "aer_torso", "--sim", "--view", "--no-keyboard", "--no-gamepad",
                        "--duration", "0.5", "--record", str(take)], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    assert (take / "take.scene").is_file()
