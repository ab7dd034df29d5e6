"""``aer pose`` (issue 15.3): posing the robot by hand in MuJoCo's viewer.

On an X virtual framebuffer (Debian's Xvfb; the viewer tests skip without it) the real
passive viewer runs: a child process opens the pose session, pulls the right hand through
the viewer's own perturbation (the ``MjvPerturb`` a Ctrl + right drag fills in, which the
viewer's ``sync`` turns into a force), lets go, checks the arm stays where it was left,
presses P through the session's key handler, and closes the window. The written file must
parse with the project's action parser, hold the moved joints' values and plan in a scene.
Every wait is for a state, with a generous timeout; nothing is timed. Headless parts (the
pose's rounding, clamping and choice of joints, the command's input checks) run anywhere.
"""

from __future__ import annotations

import json
import math
import os
import select
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from aer_robot.cli import main
from aer_robot.formats.actions import read_actions
from aer_robot.planning import plan_scene
from aer_robot.sim.pose import PoseSession

REPO = Path(__file__).resolve().parents[1]


POSE_SCRIPT = textwrap.dedent("""
    import json, sys, threading, time
    from pathlib import Path
    import mujoco
    import numpy as np
    from aer_robot.sim.pose import KEY_P, PoseSession

    out = Path(sys.argv[1])
    s = PoseSession("aer_torso", out, action="posed_by_hand")
    rest = s.joint_values()
    done = threading.Event()
    result = {}

    def wait(cond, what, timeout_s=120.0):
        end = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > end:
                result["error"] = f"waited for {what}"
                done.set()
                raise SystemExit(1)
            time.sleep(0.02)

    def moved(names):
        v = s.joint_values()
        return max(abs(v[n] - rest[n]) for n in names)

    def drive():
        wait(lambda: s.viewer is not None and s.viewer.is_running(), "the viewer")
        v = s.viewer
        hand = s.body("r_hand")
        with v.lock():  # what a double-click and Ctrl + right drag set in the viewer
            p = v.perturb
            p.select = hand
            p.active = int(mujoco.mjtPertBit.mjPERT_TRANSLATE)
            p.localpos[:] = 0.0
            p.localmass = float(s.m.body_subtreemass[hand])
            p.scale = 1.0
            p.refpos[:] = s.d.xpos[hand] + np.array([0.0, -0.25, 0.35])
        arm = ["r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow_pitch",
               "r_collar_roll", "r_collar_yaw"]
        wait(lambda: moved(arm) > 0.25, "the arm to move")
        with v.lock():
            v.perturb.active = 0  # let go
        # it stops and stays: wait until it is still, then watch it stay
        def still():
            a = s.joint_values(); time.sleep(0.2); b = s.joint_values()
            return max(abs(a[n] - b[n]) for n in a) < 1e-4
        wait(still, "the arm to come to rest")
        left = s.joint_values()
        s.key_callback(KEY_P)
        wait(lambda: out.exists(), "the file")
        result["left"] = left
        result["poses"] = s.poses
        result["after"] = s.joint_values()
        result["threads_before_close"] = threading.active_count()
        done.set()

    threading.Thread(target=drive, daemon=True).start()
    n = s.run(until=done.is_set)
    result["n"] = n
    result["rest"] = rest
    result["threads"] = [t.name for t in threading.enumerate() if not t.daemon]
    print("RESULT " + json.dumps(result))
""")


def test_a_dragged_pose_is_written_and_plans(virtual_display: str, tmp_path: Path) -> None:
    env = {**os.environ, "DISPLAY": virtual_display, "MUJOCO_GL": "egl"}
    env.pop("WAYLAND_DISPLAY", None)
    out = tmp_path / "posed.act"
    p = subprocess.run([sys.executable, "-c", POSE_SCRIPT, str(out)], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:] + p.stdout[-2000:]
    got = json.loads(next(x for x in p.stdout.splitlines()
                          if x.startswith("RESULT "))[len("RESULT "):])
    assert "error" not in got, got
    assert got["n"] == 1 and got["threads"] == ["MainThread"]
    left, rest, pose = got["left"], got["rest"], got["poses"][0]
    # the arm stayed where it was left (gravity off, the base pinned, damped joints)
    assert max(abs(got["after"][k] - left[k]) for k in left) < 0.01
    moved = {k for k in left if abs(left[k] - rest[k]) > 0.05}
    assert moved and moved <= set(pose)  # every joint that moved is in the pose
    assert not any(k.startswith("l_") for k in pose)  # the left arm did not move
    # the file parses with the project's parser and holds the values, 3 decimals
    actions = read_actions(out)
    assert [a.name for a in actions] == ["posed_by_hand"]
    (cycle,) = actions[0].cycles
    (written,) = cycle.poses
    values = {e.dof.text: float(e.properties[0].args[-1].text) for e in written.dofs}
    assert values == pose
    for k in moved:
        assert abs(values[k] - left[k]) <= 0.0005 + 1e-9
        assert values[k] == round(values[k], 3)
    # and it plans in a scene
    scene = tmp_path / "posed.scene"
    scene.write_text("robot aer_torso\nactions posed.act\ntrack arms\n  0.0 posed_by_hand\n")
    brep = plan_scene(str(scene), [], [], None, shape_solver=False)
    k = max(moved, key=lambda n: abs(left[n] - rest[n]))
    end = brep.sample([brep.duration_s - 1e-6])
    dofs = list(brep.skeleton.dof_names)
    assert math.isclose(float(end.value[0, dofs.index(k)]), values[k], abs_tol=1e-6)


def test_a_pose_rounds_clamps_and_keeps_the_joints_it_wrote(tmp_path: Path) -> None:
    out = tmp_path / "p.act"
    s = PoseSession("aer_torso", out)
    assert s.capture() is None and not out.exists()  # nothing moved: nothing written
    lo, hi = s.skeleton.limits("r_elbow_pitch")
    s.set_joint("r_elbow_pitch", lo - 1.0)  # past the limit: held at it
    s.set_joint("r_shoulder_pitch", 0.123456)
    pose = s.capture()
    assert pose is not None and set(pose) == {"r_elbow_pitch", "r_shoulder_pitch"}
    assert lo <= pose["r_elbow_pitch"] <= hi and abs(pose["r_elbow_pitch"] - lo) < 1e-3
    assert pose["r_shoulder_pitch"] == 0.123
    s.set_joint("r_shoulder_pitch", s.skeleton.rest_value("r_shoulder_pitch"))
    second = s.capture()  # back at rest, but written: the second pose brings it back
    assert second is not None and "r_shoulder_pitch" in second
    actions = read_actions(out)
    assert len(actions[0].cycles[0].poses) == 2
    assert "dof r_shoulder_pitch 0.123" in out.read_text()


def test_the_command_checks_its_inputs(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["pose", "aer_torso", "-o", str(tmp_path / "x.txt")]) == 2
    assert "expected a file name ending .act" in capsys.readouterr().err
    there = tmp_path / "there.act"
    there.write_text("keep me\n")
    assert main(["pose", "aer_torso", "-o", str(there)]) == 2
    assert "which exists" in capsys.readouterr().err and there.read_text() == "keep me\n"
    assert main(["pose", "aer_torso", "-o", str(tmp_path / "y.act"), "--action", "a b"]) == 2
    assert "--action" in capsys.readouterr().err
    assert main(["pose", "no_such_robot", "-o", str(tmp_path / "z.act")]) == 2
    assert not (tmp_path / "z.act").exists()


#: the real ``aer pose`` command line; a thread stands in for the user's hand: it finds the
#: command's session, moves a joint and presses P through the viewer's key handler, twice
#: (the second P just before the signal), then says so on standard output
SIGNAL_SCRIPT = textwrap.dedent("""
    import gc, sys, threading, time
    from aer_robot.cli import main
    from aer_robot.sim.pose import KEY_P, PoseSession

    out = sys.argv[1]

    def wait(cond, what, timeout_s=120.0):
        end = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > end:
                print("ERROR waited for " + what, flush=True)
                return False
            time.sleep(0.02)
        return True

    def session():  # the command's, once its viewer is open
        s = next((o for o in gc.get_objects() if isinstance(o, PoseSession)), None)
        v = getattr(s, "viewer", None)
        return s if v is not None and v.is_running() else None

    def drive():
        try:
            steps()
        except BaseException as exc:  # anything: the test reads it instead of waiting
            print(f"ERROR {exc!r}", flush=True)

    def steps():
        if not wait(lambda: session() is not None, "the viewer"):
            return
        s = session()
        s.set_joint("r_shoulder_pitch", 0.4)
        s.key_callback(KEY_P)
        if not wait(lambda: len(s.poses) == 1, "the first pose"):
            return
        s.set_joint("r_elbow_pitch", s.skeleton.rest_value("r_elbow_pitch") - 0.3)
        s.key_callback(KEY_P)
        print("ASKED", flush=True)

    threading.Thread(target=drive, daemon=True).start()
    sys.exit(main(["pose", "aer_torso", "-o", out, "--action", "by_hand"]))
""")


@pytest.mark.parametrize("signame", ["SIGTERM", "SIGHUP", "SIGINT"])
def test_every_terminating_signal_ends_it_with_the_poses_written(
        virtual_display: str, tmp_path: Path, signame: str) -> None:
    """A real ``aer pose`` on the real viewer, ended by a real signal from outside: exit
    128 + N as after Ctrl-C, the viewer closed, both poses (the last P just before the
    signal included) in the file, which parses."""
    import signal

    env = {**os.environ, "DISPLAY": virtual_display, "MUJOCO_GL": "egl"}
    env.pop("WAYLAND_DISPLAY", None)
    out = tmp_path / "posed.act"
    proc = subprocess.Popen([sys.executable, "-c", SIGNAL_SCRIPT, str(out)], cwd=REPO,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout is not None
        lines: list[str] = []
        deadline = time.monotonic() + 300.0  # far above any start-up on a loaded machine
        while time.monotonic() < deadline and proc.poll() is None:
            if not select.select([proc.stdout], [], [], 1.0)[0]:
                continue
            line = proc.stdout.readline()
            lines.append(line)
            if line.startswith(("ASKED", "ERROR")):
                break
        assert lines and lines[-1].startswith("ASKED"), "".join(lines)
        sig = getattr(signal, signame)
        proc.send_signal(sig)
        rest, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    said = "".join(lines) + rest
    assert proc.returncode == 128 + int(sig), (proc.returncode, said, err[-3000:])
    assert f"ended by {signame}: 2 poses in {out}" in said, said
    assert "Traceback" not in err, err[-3000:]
    actions = read_actions(out)
    assert [a.name for a in actions] == ["by_hand"]
    poses = actions[0].cycles[0].poses
    assert len(poses) == 2
    second = {e.dof.text: float(e.properties[0].args[-1].text) for e in poses[1].dofs}
    assert second["r_shoulder_pitch"] == 0.4 and "r_elbow_pitch" in second
