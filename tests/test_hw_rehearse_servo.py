"""The MuJoCo plant behind the bus, and the servo-mode rehearsal
(aer_robot.hardware.rehearse_servo):
the same firmware model on the robot's real MuJoCo model."""

from __future__ import annotations

import numpy as np
import pytest

from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel.control_table import Reg
from aer_robot.hardware.dynamixel.units import pulses_to_rad, rad_to_pulses
from aer_robot.hardware.emulator import emulated_bus
from aer_robot.hardware.rehearse_servo import rehearse_servo
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S
from aer_robot.planning import plan_scene


def test_sdk_commands_move_the_mujoco_robot() -> None:
    hw = load_robot_hardware("aer_torso")
    j = hw.by_name("l_shoulder_pitch")
    with emulated_bus("aer_torso", plant="mujoco") as h, \
            Bus(h.port, baud_bps=hw.bus.baud_bps, reply_timeout_s=TEST_REPLY_TIMEOUT_S) as bus:
        sid = j.servo_id
        bus.write(sid, Reg.POSITION_P_GAIN, 800)
        bus.write(sid, Reg.TORQUE_ENABLE, 1)
        bus.write(sid, Reg.GOAL_POSITION, int(rad_to_pulses(-1.0, j.model)))
        h.request(cmd="advance", seconds=1.5)
        state = h.request(cmd="state")
        q = state["angles_rad"][j.index]
        # it holds the arm forward (the other joints are limp and settle under gravity)
        assert q == pytest.approx(-1.0, abs=0.02)
        meas = float(pulses_to_rad(bus.read(sid, Reg.PRESENT_POSITION), j.model))
        assert meas == pytest.approx(q, abs=0.002)
        # the servo works against gravity: a current flows
        assert bus.read(sid, Reg.PRESENT_CURRENT) != 0
        # with torque off the servo applies nothing: the MuJoCo state alone moves it
        bus.write(sid, Reg.TORQUE_ENABLE, 0)
        h.request(cmd="advance", seconds=0.2)
        emu = h.emulator
        assert emu is not None and emu.bank.torque_nm[j.index] == 0.0


def test_rehearse_servo_time_series_and_report() -> None:
    from aer_robot.sim.models import load_robot_model
    from aer_robot.sim.validation_store import robot_config_hash

    brep = plan_scene("greeting", [], [], "aer_torso")
    r = rehearse_servo(brep, "aer_torso", end_s=3.0)
    n = len(r.dof_names)
    assert r.q_rad.shape == (301, n) == r.torque_nm.shape == r.temperature_c.shape
    assert np.all(r.temperature_c >= 24.9)
    moving = np.ptp(r.q_plan_rad, axis=0) > 0.3
    assert moving.any()
    assert np.all(r.tracking_rms_rad < 0.15)
    for k in np.nonzero(moving)[0]:
        assert np.ptp(r.q_rad[:, k]) > 0.5 * np.ptp(r.q_plan_rad[:, k])
    rep = r.report(max_rms_rad=0.15)
    assert rep["mode"] == "servo" and rep["validated"], rep["problems"]
    rm = load_robot_model("aer_torso")
    assert rep["robot_hash"] == robot_config_hash(rm.config_path, rm.mjcf_path)
    assert rep["plan_hash"] == brep.plan_hash()


def test_realtime_plant_follows_the_wall_clock() -> None:
    import time

    with emulated_bus("aer_torso", plant="mujoco", realtime=True) as h:
        t0 = h.request(cmd="state")["time_s"]
        # no host, no packets: the plant moves on by itself (in lockstep it would not),
        # waited for up to far longer than any pause of a loaded machine
        deadline = time.monotonic() + 20.0
        t1 = t0
        while t1 - t0 < 0.2 and time.monotonic() < deadline:
            time.sleep(0.02)
            t1 = h.request(cmd="state")["time_s"]
        wall1 = time.monotonic()
        emu = h.emulator
        assert emu is not None
        served_s = wall1 - emu._t0  # wall time since the emulator began serving
    assert t1 - t0 >= 0.2
    # and never ahead of the wall clock (behind it only by what a busy machine costs)
    assert t1 <= served_s + emu.plant.dt_s
