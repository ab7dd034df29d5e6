"""Calibration (aer_robot.hardware.stiffness) against the emulated bus with the MuJoCo plant: the
measured stiffness of the position loop agrees with the model the mapping uses, so the
scales come out near 1; the file round-trips and the mapping applies it."""

from __future__ import annotations

from pathlib import Path

import pytest

from aer_robot.clocks import LockstepClock
from aer_robot.hardware.client import Bus
from aer_robot.hardware.emulator import emulated_bus
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.stiffness import (
    Calibration,
    JointCalibration,
    calibrate,
    load_calibration,
    read_calibration,
)
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S


def test_calibrate_against_the_emulator(tmp_path: Path) -> None:
    hw = load_robot_hardware("aer_torso")
    joints = ["l_shoulder_pitch"]
    with emulated_bus("aer_torso", plant="mujoco") as h, \
            Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        cal = calibrate(bus, hw, joints=joints, gains=(300, 800), settle_s=0.6,
                        clock=LockstepClock(), out=lambda s: None)
    assert set(cal.joints) == set(joints)
    for j in cal.joints.values():
        assert len(j.samples) == 2
        assert j.stiffness_scale == pytest.approx(1.0, abs=0.2), j
        # a higher gain measured stiffer
        assert j.samples[1][1] > 1.8 * j.samples[0][1]
    path = cal.write(tmp_path / "torso.cal.toml")
    back = read_calibration(path)
    assert back.robot == "aer_torso"
    assert back.joints["l_shoulder_pitch"].stiffness_scale == pytest.approx(
        cal.joints["l_shoulder_pitch"].stiffness_scale, rel=1e-5)
    assert load_calibration(path) == back.scales()


def test_calibration_file_errors(tmp_path: Path) -> None:
    from aer_robot.hardware.errors import HardwareError

    bad = tmp_path / "bad.toml"
    bad.write_text('format = "something-else"\n')
    with pytest.raises(HardwareError, match="not an aer-calibration"):
        read_calibration(bad)
    cal = Calibration("rig", {"j0": JointCalibration("j0", stiffness_scale=-1.0)})
    cal.write(bad)
    with pytest.raises(HardwareError, match="must be > 0"):
        read_calibration(bad)
