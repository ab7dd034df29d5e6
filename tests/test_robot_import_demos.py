"""Issue 12, "what it must show": on each of four imported humanoids at least 6 of the 8
demo scenes validate in dynamic rehearsal on the plain floor (the verdict ``aer perform``
accepts), and ``aer bus serve --robot`` then ``aer scan --robot`` finds every servo.

The robots: the OP3 from MuJoCo Menagerie (T-pose zero, mirrored axes, sideways elbows, no
spine, the model's damping and armature; XM430-W350 at 2 Mbit/s), the Poppy Humanoid URDF
(meshes missing, ankles that only pitch; MX-28, Protocol 1), the camel URDF (CamelCase, no
spine; AX-12A, Protocol 1) and the sideways MJCF (one waist joint, no ranges). Each is
imported and its scenes rehearsed once, in module fixtures, as ``aer rehearse`` runs them.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from robot_builders import write_camel_urdf, write_sideways_mjcf

from aer_robot.cli import main
from aer_robot.sim.robot_import.importer import import_robot

DATA = Path(__file__).parent / "data" / "robots"
SCENES = ("greeting", "wave", "bow_stiff", "reach_keen", "recoil_startle", "twist",
          "go_left_police", "show_object")
#: the issue's bar: at least this many of the 8 scenes validate on every robot
AT_LEAST = 6


def _op3(out: Path) -> Path:
    return import_robot(DATA / "robotis_op3" / "scene.xml", out, name="op3",
                        servo_model_name="XM430-W350", baud_bps=2_000_000).config


def _poppy(out: Path) -> Path:
    return import_robot(DATA / "poppy_humanoid" / "Poppy_Humanoid.URDF", out, name="poppy",
                        servo_model_name="MX-28", protocol=1).config


def _camel(out: Path) -> Path:
    (out / "model").mkdir(parents=True)
    model = write_camel_urdf(out / "model" / "camelbot.urdf")
    return import_robot(model, out / "cfg", name="camel", servo_model_name="AX-12A").config


def _sideways(out: Path) -> Path:
    out.mkdir(parents=True)
    model = write_sideways_mjcf(out / "sideways.xml")
    return import_robot(model, out / "cfg", name="sideways",
                        servo_model_name="XM430-W350").config


ROBOTS: dict[str, Callable[[Path], Path]] = {
    "op3": _op3, "poppy": _poppy, "camel": _camel, "sideways": _sideways}


@pytest.fixture(scope="module")
def configs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("imported")
    return {name: make(root / name) for name, make in ROBOTS.items()}


def rehearse_scene(scene: str, config: Path) -> tuple[bool, str, Any]:
    """(validated, the failing checks or the error, the report or None): what
    ``aer rehearse SCENE --robot CONFIG`` does with its defaults (dynamic, plain floor,
    antagonistic actuators, the feedback balance)."""
    from aer_robot.errors import AerError
    from aer_robot.planning import plan_scene
    from aer_robot.sim.balance_control import balance_controllers
    from aer_robot.sim.errors import SimError
    from aer_robot.sim.simulate import rehearse
    from aer_robot.sim.validate import validate

    try:
        brep = plan_scene(scene, [], [], str(config))
    except AerError as exc:   # e.g. a scene the robot performs less than half of
        return False, f"not planned: {exc}", None
    robot = str(config)
    try:
        rehearsal = rehearse(brep, robot, "dynamic", ground="floor",
                             controllers=balance_controllers(brep, robot, "dynamic", "floor"))
    except (AerError, SimError) as exc:
        return False, f"rehearsal error: {exc}", None
    report = validate(rehearsal)
    bad = "; ".join(f"{c.name}: {c.message}" for c in report.checks
                    if not c.ok and c.severity == "error")
    return report.validated, bad, report


@pytest.fixture(scope="module")
def verdicts(configs: dict[str, Path]) -> dict[str, dict[str, tuple[bool, str, Any]]]:
    return {name: {scene: rehearse_scene(scene, cfg) for scene in SCENES}
            for name, cfg in configs.items()}


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_six_of_the_eight_demo_scenes_validate(
        robot: str, verdicts: dict[str, dict[str, tuple[bool, str, Any]]]) -> None:
    table = verdicts[robot]
    passed = [s for s, (ok, _, _) in table.items() if ok]
    failed = {s: why for s, (ok, why, _) in table.items() if not ok}
    assert len(passed) >= AT_LEAST, f"{robot}: {len(passed)} of 8 validate; failed: {failed}"
    for scene in passed:
        report = table[scene][2]
        # the verdict aer perform accepts: dynamic, on the plain floor, and something moved
        assert report.mode == "dynamic" and report.ground == "floor", scene
        assert report.for_streamer, scene
        assert report.check("motion").ok and report.check("fall").ok, scene


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_bus_serve_then_scan_finds_every_servo(
        robot: str, configs: dict[str, Path], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """``aer bus serve --robot CONFIG`` (the emulator) and ``aer scan --robot CONFIG``: the
    scan uses the robot's protocol, baud and IDs and finds each servo with its model."""
    from aer_robot.hardware.robot import load_robot_hardware

    config = configs[robot]
    hw = load_robot_hardware(config)
    link = tmp_path / "dxl"
    proc = subprocess.Popen([sys.executable, "-m", "aer_robot.cli", "bus", "serve",
                             "--robot", str(config), "--link", str(link)],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    try:
        seen = []
        for line in proc.stdout:
            seen.append(line)
            if line.startswith("READY"):
                break
        assert seen and seen[-1].startswith("READY"), seen
        capsys.readouterr()
        assert main(["scan", "--port", str(link), "--robot", str(config)]) == 0
        out = capsys.readouterr().out
        assert len(hw.joints) >= 18
        for j in hw.joints:
            assert f"ID {j.servo_id:3d} {j.model.name}" in out, (j.name, out)
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=120) == 0


def test_load_time_edits_give_the_servo_physics(configs: dict[str, Path]) -> None:
    """What made the scenes validate, at load time: the project's actuators carry no bias of
    the model's ``<default><position kp=...>`` (the OP3's elbows stalled at 0.19 rad on a
    hidden -21.1 q spring); a joint the model gives no damping or armature (the camel's URDF)
    gets its servo's back-EMF damping and the armature floor, a model's own are kept (the
    OP3's 1.084 and 0.045); the contact model is the shipped robots' (elliptic, impratio 10)."""
    import mujoco
    import numpy as np

    from aer_robot.sim.robot_import.edit import ARMATURE_FLOOR_KG_M2
    from aer_robot.sim.servos import servo_spec
    from aer_robot.sim.sim_model import build_sim_model

    op3 = build_sim_model(configs["op3"])
    m = op3.model
    assert m.nu == 3 * len(op3.robot.joint_names)
    assert np.all(m.actuator_biastype == int(mujoco.mjtBias.mjBIAS_NONE))
    assert np.all(m.actuator_biasprm == 0.0)
    adr = np.asarray(op3.robot.dof_adr)
    assert np.allclose(m.dof_damping[adr], 1.084) and np.allclose(m.dof_armature[adr], 0.045)
    camel = build_sim_model(configs["camel"])
    adr = np.asarray(camel.robot.dof_adr)
    emf = servo_spec("AX-12A").back_emf_damping_nm_s_per_rad
    assert np.allclose(camel.model.dof_damping[adr], emf)
    assert np.allclose(camel.model.dof_armature[adr], ARMATURE_FLOOR_KG_M2)
    for sim in (op3, camel):
        assert sim.model.opt.cone == int(mujoco.mjtCone.mjCONE_ELLIPTIC)
        assert sim.model.opt.impratio >= 10.0


def test_plan_balance_keeps_the_legs_a_solve_would_make_worse(configs: dict[str, Path]) -> None:
    """Poppy's ankles only pitch: the plan filter's balance solve of the bow's legs would take
    the planned COM from 7 mm inside the support polygon's edge to 40 mm outside it (the robot
    fell at 0.86 s), so the plan keeps its own legs and says so."""
    from aer_robot.planning import plan_scene

    brep = plan_scene("bow_stiff", [], [], str(configs["poppy"]))
    kept = [w for w in brep.warnings if "so the plan's legs are kept" in w]
    assert kept, brep.warnings
    balanced = [e for track in brep.tracks.values() for e in track
                for p in e.provenance.get("value", []) if p.property == "PlanBalance"]
    assert balanced == []
    assert rehearse_scene("bow_stiff", configs["poppy"])[0]
