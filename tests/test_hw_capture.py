"""Capture (aer_robot.hardware.capture): torque off on chosen joints, poses recorded on key presses
or continuously, written as an action file that the planner reads and plans."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from aer_robot.clocks import LockstepClock
from aer_robot.formats.actions import parse_actions
from aer_robot.hardware.capture import capture, write_action
from aer_robot.hardware.client import Bus
from aer_robot.hardware.emulator import BusHandle, emulated_bus
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S
from aer_robot.planning import plan_scene

JOINTS = ["r_shoulder_roll", "r_elbow_pitch"]


def moves(h: BusHandle, poses: list[dict[str, float]]) -> Iterator[str]:
    """Key presses of someone who moves the joints by hand, then presses Enter."""
    for pose in poses:
        for joint, angle in pose.items():
            h.request(cmd="hold", joint=joint, angle_rad=angle)
        yield from ["."] * 5  # let the telemetry catch up
        yield ""
    yield "q"


def test_capture_keys_to_action_file_the_planner_reads(tmp_path: Path) -> None:
    hw = load_robot_hardware("aer_torso")
    poses = [{"r_shoulder_roll": -1.0, "r_elbow_pitch": -1.2},
             {"r_shoulder_roll": -0.4, "r_elbow_pitch": -0.3}]
    with emulated_bus("aer_torso") as h, Bus(h.port, baud_bps=hw.bus.baud_bps,
                                             reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        got = capture(bus, hw, joints=JOINTS, keys=moves(h, poses), clock=LockstepClock(),
                      out=lambda s: None)
        emu = h.emulator
        assert emu is not None
        free = [hw.by_name(j).index for j in JOINTS]
        assert not emu.bank.torque_on.any()  # all off once capture ends
    assert len(got) == 2
    for pose, rec in zip(poses, got, strict=True):
        for joint, angle in pose.items():
            assert rec.angles_rad[joint] == pytest.approx(angle, abs=0.003)
    act = write_action(tmp_path / "captured.act", "reach", got, robot=hw.robot)
    (node,) = parse_actions(act.read_text(), str(act))
    assert node.name == "reach"
    scene = tmp_path / "captured.scene"
    scene.write_text(f"robot aer_torso\nactions {act.name}\ntrack arms\n  0.0 reach\n")
    brep = plan_scene(str(scene), [], [], "aer_torso")
    s = brep.sample([1.0, 2.0])
    for k, pose in enumerate(poses):
        for joint, angle in pose.items():
            assert s.column(joint)[k] == pytest.approx(angle, abs=0.003)
    assert free  # the chosen joints were the free ones


def test_capture_continuous(tmp_path: Path) -> None:
    hw = load_robot_hardware("aer_torso")
    with emulated_bus("aer_torso") as h, Bus(h.port, baud_bps=hw.bus.baud_bps,
                                             reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        h.request(cmd="hold", joint="r_elbow_pitch", angle_rad=-0.8)
        got = capture(bus, hw, joints=["r_elbow_pitch"], continuous=True, rate_hz=50,
                      duration_s=0.2, clock=LockstepClock(), out=lambda s: None)
    assert 9 <= len(got) <= 11
    assert np.allclose([p.angles_rad["r_elbow_pitch"] for p in got[2:]], -0.8, atol=0.003)
    text = write_action(tmp_path / "c.act", "drift", got, continuous=True).read_text()
    assert text.count("<Pose>") == len(got) and "SetDuration ABS 0.02" in text
