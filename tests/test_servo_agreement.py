"""The servo path performs the motion that validated (issue 13.1; thesis 6.2.2-6.2.7, 6.3).

The streamer's goals and gains are the dynamic rehearsal's own gain path as a PD law
(eqs 6.26-6.28): a tension change warps the motion on the servos as it does in rehearsal
(6.3.1). Measured on aer_humanoid through the firmware model (aer_robot.hardware.rehearse_servo)
against the real dynamic rehearsal; benchmarks/bench_servo_agreement.py prints the table
for every demo scene and sketch.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from aer_robot.actuator import equilibrium_setpoint
from aer_robot.hardware.dynamixel.control_table import MODE_CURRENT_BASED_POSITION, MODE_POSITION
from aer_robot.hardware.dynamixel.layout import servo_layout
from aer_robot.hardware.dynamixel.models import servo_model
from aer_robot.hardware.mapping import JointDrive, PdPath, cannot_follow, map_to_registers
from aer_robot.hardware.perform import prepare
from aer_robot.hardware.rehearse_servo import ServoRehearsal, agreement, rehearse_servo
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.mpi import Planner
from aer_robot.scene import load_scene
from aer_robot.sim.simulate import rehearse

ROBOT = "aer_humanoid"
SHOULDERS = ("r_shoulder_roll", "r_shoulder_pitch")
PULSES_PER_RAD = 4096 / (2 * math.pi)


def plan(scene: str, sketch: str | None = None):  # type: ignore[no-untyped-def]
    return Planner().plan(load_scene(scene, sketches=[] if sketch is None else [sketch]))


def test_goals_are_the_dynamic_rehearsals_equilibrium_through_a_tension_change() -> None:
    """Mid-move of the dejected shoulders' 400 -> 100 transitions the goal is the
    antagonistic equilibrium the dynamic rehearsal applies (kL thL + kH thH) / K, not the
    isoangle point of the planned angle; K is the rehearsal's kL + kH."""
    brep = plan("greeting_friend", "dejected")
    hw = load_robot_hardware(ROBOT)
    prepared = prepare(brep, hw)
    dyn = rehearse(brep, ROBOT, "dynamic", analyse_gains=False)
    regs = prepared.registers
    thl, thh = hw.skeleton.theta_low_rad, hw.skeleton.theta_high_rad
    gaps: list[float] = []
    for name in SHOULDERS:
        j = hw.skeleton.dof_names.index(name)
        for e in brep.tracks[name]:
            if e.value is None or abs(e.value - brep.start_value(e)) < 0.5:
                continue
            assert e.start_tension == pytest.approx(4 * e.end_tension)
            t_mid = e.start_s + 0.5 * e.duration_s
            k = int(np.argmin(np.abs(prepared.times_s - t_mid)))
            i = int(np.argmin(np.abs(dyn.t_s - prepared.times_s[k])))
            kl, kh = dyn.k_low[i, j], dyn.k_high[i, j]
            eq = (kl * thl[j] + kh * thh[j]) / (kl + kh)
            assert regs.stiffness_nm_per_rad[k, j] == pytest.approx(kl + kh, rel=1e-6)
            assert regs.setpoint_rad[k, j] == pytest.approx(eq, abs=0.02)
            # the isoangle goal of the planned angle (the path before issue 13) is far off
            _, _, _, iso = equilibrium_setpoint(prepared.plan_rad[k, j], kl + kh, thl[j],
                                                thh[j], prepared.external_torque_nm[k, j])
            gaps.append(abs(float(iso) - regs.setpoint_rad[k, j]))
    assert len(gaps) >= 4
    print("isoangle goal - rehearsal equilibrium, rad:", np.round(gaps, 3))
    assert np.median(gaps) > 0.2, gaps


@pytest.mark.parametrize(("scene", "sketch"), [("greeting_friend", "dejected"),
                                               ("wave_tension", None),
                                               ("twist", "energetic")])
def test_servo_mode_performs_the_dynamic_rehearsals_motion(scene: str,
                                                           sketch: str | None) -> None:
    brep = plan(scene, sketch)
    servo = rehearse_servo(brep, ROBOT)
    a = agreement(brep, servo)
    name, worst = a.worst
    assert a.median_rms_rad < 0.03
    assert worst < 0.1, (name, worst)
    assert a.moves
    assert a.half_gap < 0.05, (a.half_median_servo, a.half_median_dynamic)
    report = servo.report()
    assert report["validated"], report["problems"]
    assert report["reference"] == "dynamic"
    if sketch == "dejected":
        # the effect itself (thesis 6.3): the falling tension gets the arm there late
        assert a.half_median_dynamic > 0.8 and a.half_median_servo > 0.8


def _drive(name: str, mode: int) -> JointDrive:
    m = servo_model(name)
    return JointDrive(model=m, layout=servo_layout(m, mode))


def test_d_gain_adds_the_back_emf_the_rehearsal_has() -> None:
    """The dynamic rehearsal's position-mode joint damping holds the motor's back-EMF and
    the plan's kd comes on top: a PWM-mode servo has the back-EMF itself (D = kd), a
    current-based one's current loop removes it (D = kd + back-EMF)."""
    xm = servo_model("XM430-W350")
    d3, d5 = _drive("XM430-W350", MODE_POSITION), _drive("XM430-W350",
                                                         MODE_CURRENT_BASED_POSITION)
    per_d = 4.1 / 16 / 885 * 1e-3 * PULSES_PER_RAD  # N.m.s/rad per unit of D at 12 V
    emf = xm.motor.back_emf_damping_nm_s_per_rad
    regs = map_to_registers([[0.2, 0.2]], [[4.0, 4.0]], [[0.4, 0.4]], [d3, d5], [-1.0, -1.0],
                            [1.0, 1.0], setpoint_rad=[[0.1, 0.1]], damping_over_back_emf=True)
    assert regs.d_gain[0, 0] == round(0.4 / per_d)
    assert regs.d_gain[0, 1] == round((0.4 + emf) / per_d)
    # the goal is the set point given, not the isoangle point of the angle
    assert regs.goal[0, 0] == round(2048 + 0.1 * PULSES_PER_RAD)
    assert regs.setpoint_rad[0, 0] == pytest.approx(0.1)


def test_cannot_follow_names_rate_torque_and_gain_per_joint() -> None:
    xl = _drive("XL330-M288", MODE_CURRENT_BASED_POSITION)
    rate = 100.0
    n_t = 101
    t = np.arange(n_t) / rate
    fast = np.where(t < 0.5, 0.0, 1.0)  # a 1 rad goal step: 100 rad/s for one cycle
    calm = 0.2 * np.sin(t)
    sp = np.stack([fast, calm, calm], axis=1)
    k = np.stack([np.full(n_t, 2.0), np.full(n_t, 2.0), np.full(n_t, 2.0)], axis=1)
    kd = np.stack([np.full(n_t, 0.05), np.full(n_t, 5.0), np.full(n_t, 0.05)], axis=1)
    tau = np.stack([np.zeros(n_t), np.zeros(n_t), np.full(n_t, 0.9)], axis=1)
    drives = [xl, xl, xl]
    regs = map_to_registers(sp, k, kd, drives, [-2.0] * 3, [2.0] * 3, setpoint_rad=sp,
                            damping_over_back_emf=True, external_torque_nm=tau)
    out = cannot_follow(regs, PdPath(k, sp, kd), drives, ["a", "b", "c"], rate,
                        external_torque_nm=tau)
    assert [r.split(":")[0] for r in out["a"]] == ["rate"]
    assert [r.split(":")[0] for r in out["b"]] == ["gain"]
    assert "D gain" in out["b"][0]
    assert [r.split(":")[0] for r in out["c"]] == ["torque"]


def test_servo_verdict_judges_against_the_dynamic_motion() -> None:
    """With a dynamic reference the servo fails where it strays from it, even if it
    tracks the plan."""
    rate = 100.0
    t = np.arange(201) / rate
    planned = np.clip(t - 0.5, 0.0, 1.0)[:, None]
    warped = planned ** 3  # what the rehearsal did: a late start, a fast end
    z = np.zeros_like(planned)

    def run(q: np.ndarray) -> ServoRehearsal:
        return ServoRehearsal(
            robot="rig", dof_names=("shoulder",), rate_hz=rate, t_s=t, q_plan_rad=planned,
            q_rad=q, setpoint_rad=planned, stiffness_nm_per_rad=z + 5.0, torque_nm=z,
            current_a=z, temperature_c=z + 25.0, hw_error=np.zeros(z.shape, np.int64),
            clamps=np.zeros(z.shape, np.uint8), stall_torque_nm=np.array([4.1]),
            plan_hash="0" * 64, robot_hash="0" * 64, wall_time_s=0.0, reference_rad=warped)

    good = run(warped).report()
    assert good["validated"] and good["response_rms_rad"]["shoulder"] == 0.0
    bad = run(planned).report()
    assert not bad["validated"]
    assert "strays from the dynamic rehearsal's motion" in bad["problems"][0]
