"""aer robot import (issue 12): public humanoids in different conventions come in as robot
configs whose roles the shipped scenes address; the robot hash covers included files."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from aer_robot.errors import InputError
from aer_robot.mpi import Planner
from aer_robot.scene import load_scene
from aer_robot.sim.robot_import.importer import import_robot

DATA = Path(__file__).parent / "data" / "robots"
POPPY = DATA / "poppy_humanoid" / "Poppy_Humanoid.URDF"
OP3 = DATA / "robotis_op3" / "scene.xml"
ARMS_HEAD = ("shoulder", "elbow", "neck", "head")


def _moved(config: Path) -> dict[str, float]:
    """Per DOF the range (rad) the greeting moves it through, planned without the shape
    solver (the solver's own kinematics are another change's)."""
    inputs = load_scene("greeting", robot=str(config))
    brep = Planner().plan(inputs)
    samples = brep.sample(np.linspace(0.0, brep.duration_s, 400))
    return {n: float(np.ptp(samples.column(n))) for n in inputs.skeleton.dof_names}


@pytest.mark.parametrize(("model", "kw"), [
    (POPPY, {"servo_model_name": "MX-28", "protocol": 1}),
    (OP3, {"servo_model_name": "XM430-W350", "baud_bps": 2_000_000}),
])
def test_public_humanoid_greets(tmp_path: Path, model: Path, kw: dict[str, object]) -> None:
    result = import_robot(model, tmp_path, name="bot", **kw)  # type: ignore[arg-type]
    moved = _moved(result.config)
    big = [n for n, r in moved.items() if r >= 0.1 and any(w in n for w in ARMS_HEAD)]
    assert len(big) >= 5, moved
    assert any("shoulder" in n for n in big) and any(n.startswith(("neck", "head")) for n in big)


def test_t_pose_and_mirrored_axes_op3(tmp_path: Path) -> None:
    """OP3's zero is a T-pose with mirrored axes: the roll zeros turn the arms down and the
    right shoulder pitch's axis (0 -1 0) is negated."""
    from aer_robot.sim.models import load_robot_model

    result = import_robot(OP3, tmp_path, name="op3", servo_model_name="XM430-W350")
    by = {d.model_joint: d for d in result.analysis.joints}
    assert by["l_sho_roll"].role == "l_shoulder_roll"
    assert abs(abs(by["l_sho_roll"].zero_rad) - math.pi / 2) < 1e-9
    assert by["r_sho_pitch"].role == "r_shoulder_pitch" and by["r_sho_pitch"].sign == -1
    rm = load_robot_model(result.config)
    import mujoco

    d = mujoco.MjData(rm.model)
    mujoco.mj_forward(rm.model, d)
    hand, shoulder = d.site("l_hand").xpos, d.site("l_shoulder").xpos
    assert hand[2] < shoulder[2] - 0.1   # the arm hangs at zero
    assert d.site("l_foot").xpos[2] == pytest.approx(0.0, abs=0.01)


def test_urdf_without_meshes_loads_with_warnings(tmp_path: Path) -> None:
    result = import_robot(POPPY, tmp_path, name="poppy", servo_model_name="MX-28", protocol=1)
    assert any("not found: replaced by" in w for w in result.warnings)
    assert {"abdomen_pitch", "chest_pitch", "l_knee_pitch", "r_elbow_pitch"} <= \
        result.analysis.roles_found


def test_pypot_servo_file(tmp_path: Path) -> None:
    motors = {"l_elbow_y": {"id": 44, "type": "MX-28", "offset": 0.0,
                            "orientation": "direct", "angle_limit": [-148, 1]},
              "r_hip_y": {"id": 23, "type": "MX-64", "offset": 0.0,
                          "orientation": "indirect", "angle_limit": [-85, 105]}}
    servos = tmp_path / "poppy.json"
    servos.write_text(json.dumps({"motors": motors}), encoding="utf-8")
    result = import_robot(POPPY, tmp_path / "out", name="poppy", servos=servos, protocol=1)
    text = result.config.read_text(encoding="utf-8")
    assert "servo_id = 44" in text and "servo_id = 23" in text
    # MX-64 is a known model now (issue 12.8): written as itself, with no substitution warning
    assert 'servo_model = "MX-64"' in text
    assert not any("MX-64" in w for w in result.warnings)


def test_bad_servo_file_names_line(tmp_path: Path) -> None:
    servos = tmp_path / "s.csv"
    servos.write_text("# joint, id, model\nl_elbow_y, x, MX-28\n", encoding="utf-8")
    with pytest.raises(InputError) as exc:
        import_robot(POPPY, tmp_path / "out", servos=servos)
    assert exc.value.location.line == 2


def test_hash_covers_included_file(tmp_path: Path) -> None:
    """Editing a file the model includes changes the robot hash (issue 12.7)."""
    from aer_robot.sim.validation_store import robot_config_hash

    robot = tmp_path / "robot"
    robot.mkdir()
    for f in ("scene.xml", "op3.xml"):
        (robot / f).write_text((OP3.parent / f).read_text(encoding="utf-8"), encoding="utf-8")
    result = import_robot(robot / "scene.xml", tmp_path / "cfg", name="op3",
                          servo_model_name="XM430-W350")
    before = robot_config_hash(result.config, robot / "scene.xml")
    inc = robot / "op3.xml"
    inc.write_text(inc.read_text(encoding="utf-8").replace('damping="1.084"',
                                                           'damping="0.5"'), encoding="utf-8")
    after = robot_config_hash(result.config, robot / "scene.xml")
    assert before != after


def test_op3_bus_serves_on_its_mujoco_plant(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """``aer bus serve --robot DIR/N.toml --plant mujoco`` builds the plant from the imported
    model's load-time edits (its meshes are missing: the raw file does not compile)."""
    import signal
    import subprocess
    import sys

    from aer_robot.cli import main

    result = import_robot(OP3, tmp_path, name="op3", servo_model_name="XM430-W350",
                          baud_bps=2_000_000)
    link = tmp_path / "dxl"
    proc = subprocess.Popen([sys.executable, "-m", "aer_robot.hardware.emulator", "--robot",
                             str(result.config), "--plant", "mujoco", "--link", str(link)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    try:
        seen = []
        for line in proc.stdout:
            seen.append(line)
            if line.startswith("READY"):
                break
        assert seen and seen[-1].startswith("READY"), seen
        assert main(["scan", "--port", str(link), "--baud", "2000000"]) == 0
        out = capsys.readouterr().out
        assert all(f"ID {sid:3d} XM430-W350" in out for sid in range(1, 21)), out
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0


def test_robot_check_names_a_wrong_sign_and_draws_the_sheet(tmp_path: Path) -> None:
    """aer robot check: a flipped model_sign on the OP3's right elbow is named with its fix;
    the shipped humanoid has no problem; the sheet is a picture of every joint."""
    from aer_robot.sim.robot_import.check import check_robot

    result = import_robot(OP3, tmp_path, name="op3", servo_model_name="XM430-W350")
    assert check_robot(str(result.config)) == []
    text = result.config.read_text(encoding="utf-8")
    at = text.index('model_joint = "r_el"')
    sign_at = text.index("model_sign = ", at)
    line_end = text.index("\n", sign_at)
    old = int(text[sign_at + len("model_sign = "):line_end])
    result.config.write_text(text[:sign_at] + f"model_sign = {-old}" + text[line_end:],
                             encoding="utf-8")
    problems = check_robot(str(result.config))
    assert any("r_elbow_pitch" in p and "flip its model_sign" in p for p in problems), problems
    assert check_robot("aer_humanoid") == []
    sheet = tmp_path / "sheet.png"
    check_robot("aer_small20", sheet=sheet)
    assert sheet.stat().st_size > 10_000
