"""Characters that validate (issue 13.2-13.4): a sketch's posture is the plan's rest from
the first frame (thesis 9.2-9.3), limbs stay clear of the body (a clearance penalty on
MuJoCo's geom distances beside the Fig 5.4 penalties), plan excursions under 1 mrad are
reported rather than failed, and a failing check's headline names its joint."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from aer_robot.brep import BRep, TransitionElement
from aer_robot.labels import Label
from aer_robot.planning import plan_scene
from aer_robot.sim.balance_control import balance_controllers
from aer_robot.sim.shape.clearance import CLEARANCE_M, Clearance, clearance_penalty, collision_pairs
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.validate import PLAN_LIMIT_TOLERANCE_RAD, validate

ROBOT = "aer_humanoid"
_PLANS: dict[str, BRep] = {}


def _plan(sketch: str) -> BRep:
    if sketch not in _PLANS:
        _PLANS[sketch] = plan_scene("greeting", [sketch], [], ROBOT)
    return _PLANS[sketch]


def test_old_man_posture_is_held_from_half_a_second() -> None:
    b = _plan("old_man")
    sk = b.skeleton
    # the posture is the old man's: hunched forward, knees bent (Table 9.2)
    assert b.rest["chest_pitch"] > 0.2
    assert b.rest["l_knee_bend_rad"] == pytest.approx(0.5, abs=0.05)
    ctl = balance_controllers(b, ROBOT, "dynamic", "floor")
    r = rehearse(b, ROBOT, "dynamic", ground="floor", controllers=ctl)
    assert validate(r).check("fall").ok
    # every torso and leg joint holds the posture from 0.5 s until an action first moves it
    checked = 0
    for name in ("abdomen_pitch", "chest_pitch", "l_knee_pitch", "r_knee_pitch",
                 "l_hip_pitch", "r_hip_pitch"):
        if name not in sk.dof_index_map:
            continue
        first = min((e.start_s for e in b.tracks[name]), default=r.t_s[-1])
        window = (r.t_s >= 0.5) & (r.t_s < first)
        assert window.sum() > 100, name
        j = r.dof_names.index(name)
        planned = r.q_plan_rad[window, j]
        assert np.allclose(planned, planned[0], atol=1e-9), name
        # the plan holds the posture there, and the robot performs it
        assert abs(planned[0]) > 0.05 or name.startswith("abdomen"), name
        assert np.max(np.abs(r.q_rad[window, j] - planned)) < 0.05, name
        checked += 1
    assert checked >= 4
    # the plan's rest is the posture: the soft start goes there (the plan's first row)
    first_row = b.sample(np.array([0.0]))
    k = first_row.tracks.index("chest_pitch")
    assert first_row.value[0, k] == pytest.approx(b.rest["chest_pitch"])


def test_rest_survives_the_plan_json() -> None:
    b = _plan("old_man")
    back = BRep.from_json(b.to_json(), b.skeleton)
    assert back.rest == pytest.approx(b.rest)
    assert back.dumps() == b.dumps()


def test_clearance_penalty_is_one_sided_and_rises_as_the_gap_closes() -> None:
    assert clearance_penalty(CLEARANCE_M) == 0.0
    assert clearance_penalty(1.0) == 0.0
    gaps = [CLEARANCE_M - 0.001, 0.015, 0.0, -0.005]
    vals = [clearance_penalty(g) for g in gaps]
    assert vals[0] > 0.0
    assert all(b > a for a, b in itertools.pairwise(vals))


def test_the_old_mans_hanging_arms_clear_the_body() -> None:
    """Each arm of the solved posture keeps the clearance from the robot's collision
    geometry (mj_geomDistance over the pairs MuJoCo collides); hanging straight down at
    the posture's own arm angle, the forearms would lie on the pelvis."""
    import mujoco

    from aer_robot.sim.models import load_robot_model

    b = _plan("old_man")
    rm = load_robot_model(ROBOT)
    m = rm.model
    assert collision_pairs(m)
    clear = Clearance(m)
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    for name, v in b.rest.items():
        if name in rm.skeleton.dof_index_map:
            d.qpos[rm.qpos_adr[rm.skeleton.dof_index_map[name]]] = v
    mujoco.mj_kinematics(m, d)
    for side in ("l", "r"):
        root = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{side}_upper_arm")
        gap = clear.closest(d, clear.limb_pairs(root))
        assert gap.distance_m >= 0.6 * CLEARANCE_M, (side, gap)
    # the same posture with both shoulders back at the robot's rest roll touches the body
    for side in ("l", "r"):
        j = rm.skeleton.dof_index_map[f"{side}_shoulder_roll"]
        d.qpos[rm.qpos_adr[j]] = rm.skeleton.dofs[j].rest_rad
    mujoco.mj_kinematics(m, d)
    worst = min(clear.closest(d, clear.limb_pairs(mujoco.mj_name2id(
        m, mujoco.mjtObj.mjOBJ_BODY, f"{s}_upper_arm"))).distance_m for s in ("l", "r"))
    assert worst < 0.6 * CLEARANCE_M
    # neighbours by construction (an upper arm beside the chest) count only when they touch
    assert clear.neighbours and all(p in clear.pairs for p in clear.neighbours)


def _limit_plan(excess: dict[str, float]) -> BRep:
    from aer_robot.sim.models import load_robot_model

    sk = load_robot_model(ROBOT).skeleton
    b = BRep(sk)
    for k, (name, over) in enumerate(excess.items()):
        lo, _ = sk.limits(name)
        b.add_transition_element(TransitionElement(
            track=name, label=Label("limit", 0, k, name), action_id=0, start_s=0.2,
            duration_s=0.5, hold_s=0.5, value=lo - over))
    return b


def test_a_plan_excursion_under_1_mrad_is_reported_not_failed() -> None:
    r = rehearse(_limit_plan({"r_elbow_pitch": 0.2e-3}), ROBOT, "kinematic")
    c = validate(r).check("joint_limits")
    assert c.ok
    assert "r_elbow_pitch 0.20 mrad" in c.message
    assert c.figures["plan_excursions_within_tolerance_rad"]["r_elbow_pitch"] == pytest.approx(
        0.2e-3, rel=0.05)
    assert PLAN_LIMIT_TOLERANCE_RAD > 0.2e-3


def test_the_headline_names_the_joint_that_fails() -> None:
    r = rehearse(_limit_plan({"r_elbow_pitch": 0.5e-3, "l_shoulder_pitch": 5e-3}), ROBOT,
                 "kinematic")
    rep = validate(r)
    c = rep.check("joint_limits")
    assert not c.ok
    assert "l_shoulder_pitch" in c.message.split(";")[0]
    assert c.figures["worst_dof"] == "l_shoulder_pitch"
    assert "l_shoulder_pitch" in c.fix and " s:" in c.fix and "{* * * l_shoulder_pitch}" in c.fix
    assert "fix: l_shoulder_pitch" in rep.summary()


def _predicted_over(b: BRep) -> tuple[float, float]:
    """The worst predicted torque / stall and speed / no-load of the plan's moves."""
    from aer_robot.sim.models import load_robot_model
    from aer_robot.sim.servos import servo_spec
    from aer_robot.sim.shape.servo_plan import predict_torques

    rm = load_robot_model(ROBOT)
    cfg = rm.config
    assert cfg is not None
    p = predict_torques(b, rm.model, np.asarray(rm.qpos_adr), np.asarray(rm.dof_adr))
    torque = speed = 0.0
    for j, (name, model) in enumerate(zip(b.skeleton.dof_names, cfg.servo_models,
                                          strict=True)):
        if model is None:
            continue
        spec = servo_spec(model)
        for e in b.tracks[name]:
            if e.value is None or e.duration_s <= 0:
                continue
            win = (p.t_s >= e.start_s) & (p.t_s <= e.start_s + e.duration_s)
            torque = max(torque, float(np.max(np.abs(p.torque_nm[win, j])))
                         / spec.stall_torque_nm)
            speed = max(speed, float(np.max(np.abs(p.speed_rad_s[win, j])))
                        / spec.no_load_speed_rad_s)
    return torque, speed


def test_only_the_moves_over_the_servos_torque_are_slowed() -> None:
    """The energetic sketch's beckon asked aer_humanoid's right elbow for 2.97 N.m against
    its 1.5 N.m stall in the rehearsal. Planned with the servo filter, every move's
    predicted torque is within TORQUE_MARGIN of its servo's stall and its speed within
    SPEED_MARGIN of the no-load speed; only the moves over them were stretched (the plain
    greeting's moves, within both, keep their timing), so the energetic greeting stays
    short (9.02 s before), and the rehearsal no longer sits at the stall clamp."""
    from aer_robot.sim.shape.servo_plan import SPEED_MARGIN, TORQUE_MARGIN

    b = _plan("energetic")
    torque, speed = _predicted_over(b)
    assert torque <= TORQUE_MARGIN + 0.02 and speed <= SPEED_MARGIN + 0.02
    slowed = [w for w in b.warnings if "slowed" in w]
    assert slowed and any("r_elbow_pitch" in w for w in slowed)
    assert 9.02 < b.duration_s < 11.0
    plain = plan_scene("greeting", [], [], ROBOT)
    assert not [w for w in plain.warnings if "slowed" in w]
    assert plain.duration_s == pytest.approx(12.2)
    ctl = balance_controllers(b, ROBOT, "dynamic", "floor")
    rep = validate(rehearse(b, ROBOT, "dynamic", ground="floor", controllers=ctl))
    sat = rep.check("torque_saturation")
    assert sat.ok, sat.message
