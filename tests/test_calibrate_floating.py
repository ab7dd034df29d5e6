"""Calibration on floating-base robots (issue 12.9): ``aer tension-scale`` pins the free joint
at the model's standing pose (thesis 6.3.5 measures on a torso stand), on aer_humanoid and on
imported humanoids (built and public); ``aer calibrate`` on the emulated bus of a
floating-base robot measures on the plant's stand and stops, naming the stand, when the
robot stands on the floor."""

from __future__ import annotations

import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest
from robot_builders import write_sideways_mjcf

from aer_robot.cli import main
from aer_robot.hardware.client import Bus
from aer_robot.hardware.emulator import emulated_bus
from aer_robot.hardware.errors import HardwareError
from aer_robot.hardware.perform import SteppedClock
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.stiffness import calibrate
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S
from aer_robot.sim.calibrate import calibration_chart, pinned_base, tension_scale
from aer_robot.sim.sim_model import build_sim_model

TENSIONS = (2.0, 8.0)
ARM_ROLES = ("l_shoulder_pitch", "l_shoulder_roll", "l_elbow_pitch",
             "r_shoulder_pitch", "r_shoulder_roll", "r_elbow_pitch")


@pytest.fixture(scope="module")
def torso_scale() -> dict[str, dict[str, float]]:
    return tension_scale(calibration_chart("aer_torso", tensions=TENSIONS))


@pytest.fixture
def sideways(tmp_path: Path) -> Path:
    from aer_robot.sim.robot_import.importer import import_robot

    model = write_sideways_mjcf(tmp_path / "sideways.xml")
    return import_robot(model, tmp_path / "cfg", servo_model_name="XM430-W350").config


def _arm_joints(robot: str | Path) -> list[str]:
    from aer_robot.robot_config import load_robot_config

    return [d.name for d in load_robot_config(robot).skeleton.dofs if d.zone == "arms"]


def _sane(scale: dict[str, dict[str, float]], joints: list[str]) -> None:
    assert set(joints) <= set(scale), sorted(set(joints) - set(scale))
    for joint in joints:
        values = list(scale[joint].values())
        assert all(np.isfinite(values)) and values == sorted(values) and values[0] > 0, (
            joint, values)
        assert 0.05 < scale[joint]["medium"] < 50.0, (joint, scale[joint])


def test_the_pinned_model_has_no_free_joint_and_stands_where_qpos0_has_it() -> None:
    sim = build_sim_model("aer_humanoid", servo_mode="current")
    pinned, root = pinned_base(sim)
    assert root == "pelvis" and not pinned.floating_base
    assert mujoco.mjtJoint.mjJNT_FREE not in set(pinned.model.jnt_type.tolist())
    assert pinned.robot.joint_names == sim.robot.joint_names
    d = mujoco.MjData(pinned.model)
    mujoco.mj_kinematics(pinned.model, d)
    free_adr = int(sim.model.jnt_qposadr[sim.robot.root_joint_id])
    standing = np.array(sim.model.qpos0[free_adr:free_adr + 3])
    np.testing.assert_allclose(d.xpos[pinned.model.body(root).id], standing, atol=1e-12)


def test_tension_scale_on_aer_humanoid_matches_the_torso_stand(
        torso_scale: dict[str, dict[str, float]]) -> None:
    chart = calibration_chart("aer_humanoid", tensions=TENSIONS)
    assert chart.base_pinned and chart.root_body == "pelvis"
    assert chart.base_drift_m == 0.0  # the root body did not move during any push
    scale = tension_scale(chart)
    arms = _arm_joints("aer_humanoid")
    assert len(arms) >= 14
    _sane(scale, arms)
    # aer_torso is aer_humanoid's upper body on a fixed pelvis at its standing height: pinned,
    # the humanoid's arms measure as the torso's (a base left free would not)
    for joint in arms:
        for level, value in scale[joint].items():
            assert value == pytest.approx(torso_scale[joint][level], rel=0.02), (joint, level)


def test_tension_scale_on_an_imported_humanoid(
        sideways: Path, torso_scale: dict[str, dict[str, float]],
        capsys: pytest.CaptureFixture[str]) -> None:
    out = sideways.with_name("sideways.tension.toml")
    assert main(["tension-scale", "--robot", str(sideways), "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "floating base was pinned" in printed and "hips" in printed
    text = out.read_text(encoding="utf-8")
    assert "The floating base was pinned: the free joint of hips" in text
    scale = tomllib.loads(text)["joint"]
    _sane(scale, _arm_joints(sideways))
    # the same servo model (XM430-W350) on a smaller arm: the same order of magnitude
    for joint in ARM_ROLES:
        ratio = scale[joint]["medium"] / torso_scale[joint]["medium"]
        assert 1 / 3 < ratio < 3, (joint, scale[joint], torso_scale[joint])


DATA = Path(__file__).parent / "data" / "robots"


@pytest.mark.parametrize(("model", "kw", "same_servo"), [
    (DATA / "robotis_op3" / "scene.xml", {"servo_model_name": "XM430-W350"}, True),
    (DATA / "poppy_humanoid" / "Poppy_Humanoid.URDF",
     {"servo_model_name": "MX-28", "protocol": 1}, False),
])
def test_tension_scale_on_public_humanoids(
        tmp_path: Path, model: Path, kw: dict[str, object], same_servo: bool,
        torso_scale: dict[str, dict[str, float]]) -> None:
    """The OP3 (MJCF) and Poppy (a URDF, whose compiler fuses static bodies: the pinned root
    must stay a body of its own, not part of the world)."""
    from aer_robot.sim.robot_import.importer import import_robot

    config = import_robot(model, tmp_path, name="bot", **kw).config  # type: ignore[arg-type]
    arms = _arm_joints(config)
    chart = calibration_chart(config, joints=arms, tensions=TENSIONS)
    assert chart.base_pinned and chart.base_drift_m == 0.0
    pinned, root = pinned_base(build_sim_model(config, servo_mode="current"))
    assert root == chart.root_body and pinned.model.body(root).id > 0
    assert not chart.unstable.any() and not chart.saturated.any()
    scale = tension_scale(chart)
    _sane(scale, arms)
    if same_servo:
        for joint in ARM_ROLES:
            ratio = scale[joint]["medium"] / torso_scale[joint]["medium"]
            assert 1 / 3 < ratio < 3, (joint, scale[joint], torso_scale[joint])


def _root_xpos(h: object) -> np.ndarray:
    plant = h.emulator.plant  # type: ignore[attr-defined]
    rm = plant.robot
    return np.array(plant.data.xpos[int(rm.model.jnt_bodyid[rm.root_joint_id])])


def test_calibrate_on_the_emulated_stand_of_a_floating_robot() -> None:
    hw = load_robot_hardware("aer_humanoid")
    lines: list[str] = []
    with emulated_bus("aer_humanoid", plant="mujoco") as h, \
            Bus(h.port, protocol=hw.bus.protocol, baud_bps=hw.bus.baud_bps,
                reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        start = _root_xpos(h)
        cal = calibrate(bus, hw, joints=["l_shoulder_pitch"], gains=(300, 800), settle_s=0.6,
                        clock=SteppedClock(), out=lines.append)
        drift_m = float(np.linalg.norm(_root_xpos(h) - start))
    assert any("must hang on a stand" in s for s in lines), lines
    assert drift_m < 0.005  # the stand held the pelvis (0.7 mm measured)
    j = cal.joints["l_shoulder_pitch"]
    assert len(j.samples) == 2 and j.samples[1][1] > 1.8 * j.samples[0][1]
    assert j.stiffness_scale == pytest.approx(1.0, abs=0.2), j


def test_calibrate_stops_when_the_floating_robot_stands_on_the_floor(sideways: Path) -> None:
    """On the floor the legs carry the body and the robot tips over: before this check it
    wrote made-up scales (5.1 and 0.05 on aer_humanoid); now it names the stand."""
    hw = load_robot_hardware(sideways)
    with emulated_bus(sideways, plant="mujoco", plant_base="floor") as h, \
            Bus(h.port, protocol=hw.bus.protocol, baud_bps=hw.bus.baud_bps,
                reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus, \
            pytest.raises(HardwareError, match=r"floating base.*stand"):
        calibrate(bus, hw, joints=["l_shoulder_pitch"], gains=(300, 800), settle_s=0.6,
                  clock=SteppedClock(), out=lambda s: None)
