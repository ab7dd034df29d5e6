"""aer robot import on models built for the tests (issue 12): CamelCase names, a T-pose zero,
mirrored axes, missing meshes, no spine and Protocol 1 servos (a URDF); a sideways elbow, one
waist joint and no ranges (an MJCF). The greeting moves their arms and head, the emulated bus
serves an imported robot's servos, and the failures of point 6 are loud."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from robot_builders import write_camel_urdf, write_sideways_mjcf

from aer_robot.cli import main
from aer_robot.errors import InputError
from aer_robot.mpi import Planner
from aer_robot.scene import load_scene
from aer_robot.sim.robot_import.importer import import_robot

ARMS_HEAD = ("shoulder", "elbow", "neck", "head")


def _greeting_moves(config: Path) -> dict[str, float]:
    inputs = load_scene("greeting", robot=str(config))
    brep = Planner().plan(inputs)
    samples = brep.sample(np.linspace(0.0, brep.duration_s, 400))
    return {n: float(np.ptp(samples.column(n))) for n in inputs.skeleton.dof_names}


@pytest.fixture
def camel(tmp_path: Path) -> Path:
    (tmp_path / "model").mkdir()
    model = write_camel_urdf(tmp_path / "model" / "camelbot.urdf")
    result = import_robot(model, tmp_path / "cfg", name="camel", servo_model_name="AX-12A")
    return result.config


def test_camel_urdf_roles_signs_zeros(tmp_path: Path) -> None:
    (tmp_path / "m").mkdir()
    model = write_camel_urdf(tmp_path / "m" / "camelbot.urdf")
    result = import_robot(model, tmp_path / "cfg", servo_model_name="AX-12A")
    by = {d.model_joint: d for d in result.analysis.joints}
    # T-pose: the roll joints turn the arms down by a quarter turn
    assert abs(abs(by["LeftShoulderRoll"].zero_rad) - np.pi / 2) < 1e-9
    # mirrored axes: the right side's negated axes are undone by the sign
    assert by["RightHipPitch"].role == "r_hip_pitch" and by["RightHipPitch"].sign == -1
    assert by["LeftHipPitch"].sign == 1
    assert by["RightKnee"].role == "r_knee_pitch"
    assert by["RightKnee"].lower_rad == pytest.approx(0.0, abs=1e-9)
    # the missing meshes are named, the arms without ranges take the role's limits
    assert sum("not found: replaced by" in w for w in result.warnings) >= 20
    assert by["LeftElbow"].limit_source == "role default"
    text = result.config.read_text(encoding="utf-8")
    assert 'model = "../m/camelbot.urdf"' in text and "protocol = 1" in text


def test_camel_greets_and_its_bus_serves(camel: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    moved = _greeting_moves(camel)
    big = [n for n, r in moved.items() if r >= 0.1 and any(w in n for w in ARMS_HEAD)]
    assert len(big) >= 5, moved
    link = tmp_path / "dxl"
    proc = subprocess.Popen([sys.executable, "-m", "aer_robot.hardware.emulator",
                             "--robot", str(camel),
                             "--link", str(link)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    try:
        for line in proc.stdout:
            if line.startswith("READY"):
                break
        assert main(["scan", "--port", str(link), "--protocol", "1", "--ids", "1-20"]) == 0
        out = capsys.readouterr().out
        for sid in range(1, 21):
            assert f"ID {sid:3d} AX-12A" in out, out
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0


def test_sideways_elbow_mjcf(tmp_path: Path) -> None:
    model = write_sideways_mjcf(tmp_path / "sideways.xml")
    result = import_robot(model, tmp_path / "cfg", servo_model_name="XM430-W350")
    by = {d.model_joint: d for d in result.analysis.joints}
    assert by["left_elbow"].role == "l_elbow_pitch" and "sideways" in by["left_elbow"].note
    assert by["left_elbow"].sign == -by["right_elbow"].sign   # both bend inward
    assert by["waist"].role == "abdomen_yaw"
    assert by["nod"].role == "head_pitch"
    from aer_robot.sim.robot_import.check import check_robot

    assert check_robot(str(result.config)) == []   # every probed sign moves its limb right
    moved = _greeting_moves(result.config)
    big = [n for n, r in moved.items() if r >= 0.1 and any(w in n for w in ARMS_HEAD)]
    assert len(big) >= 5, moved


def test_scene_the_robot_barely_performs_is_an_error(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """recoil_startle names only abdomen_pitch, which aer_small20 lacks: exit 2 naming it,
    unless --allow-missing."""
    out = tmp_path / "p.json"
    assert main(["plan", "recoil_startle", "--robot", "aer_small20", "-o", str(out),
                 "--no-shape-solver"]) == 2
    err = capsys.readouterr().err
    assert "abdomen_pitch" in err and "0 of 1 DOF entries" in err
    assert main(["plan", "recoil_startle", "--robot", "aer_small20", "-o", str(out),
                 "--no-shape-solver", "--allow-missing"]) == 0
    inputs = load_scene("recoil_startle", robot="aer_small20")
    with pytest.raises(InputError):
        Planner().plan(inputs)


def test_plan_that_moves_nothing_does_not_validate() -> None:
    from aer_robot.sim.simulate import rehearse
    from aer_robot.sim.validate import validate

    inputs = load_scene("recoil_startle", robot="aer_small20")
    inputs.allow_missing = True
    brep = Planner().plan(inputs)
    report = validate(rehearse(brep, "aer_small20", mode="kinematic"))
    assert not report.validated
    motion = report.check("motion")
    assert not motion.ok and "moves no joint" in motion.message
    moving = Planner().plan(load_scene("greeting", robot="aer_small20"))
    assert validate(rehearse(moving, "aer_small20", mode="kinematic")).check("motion").ok


def test_bad_model_path_names_the_line(tmp_path: Path) -> None:
    from aer_robot.skeleton import load_model_binding

    cfg = tmp_path / "r.toml"
    cfg.write_text('[robot]\nname = "r"\nmodel = "nowhere.xml"\n\n[[joint]]\nname = "x"\n',
                   encoding="utf-8")
    with pytest.raises(InputError) as exc:
        load_model_binding(cfg)
    assert exc.value.location.line == 3 and "nowhere.xml" in str(exc.value)


def test_floating_robot_without_feet_names_the_sites(tmp_path: Path) -> None:
    """Balance on a free-floating robot without foot sites names the sites it expects,
    instead of 'not applicable: the base is fixed'."""
    import re

    from aer_robot.sim.balance_control import FeedbackBalance
    from aer_robot.sim.errors import SimError

    model = write_sideways_mjcf(tmp_path / "sideways.xml")
    config = import_robot(model, tmp_path / "cfg", servo_model_name="XM430-W350").config
    text = config.read_text(encoding="utf-8")
    blocks = text.split("\n\n")
    text = "\n\n".join(b for b in blocks if not re.match(r'\[\[site\]\]\nname = "[lr]_foot"', b))
    config.write_text(text, encoding="utf-8")
    brep = Planner().plan(load_scene("greeting", robot=str(config)))
    with pytest.raises(SimError) as exc:
        FeedbackBalance(brep, str(config))
    assert "l_foot" in str(exc.value) and "r_foot" in str(exc.value)
