"""The plan filter's torque planning (issue 13.3; thesis 6.2.2, 6.2.5-6.2.7): the torque
prediction follows what the dynamic rehearsal does, tensions too low to hold against gravity
get a floor, a move that opens on a low-tension lag gets its predecessor's end tension
raised, and the low-tension style of 6.4.1 (go_left_flamboyant) validates."""

from __future__ import annotations

import numpy as np
import pytest

from aer_robot.brep import BRep
from aer_robot.brep_elements import track_gains
from aer_robot.planning import plan_scene
from aer_robot.sim.balance_control import balance_controllers
from aer_robot.sim.models import load_robot_model
from aer_robot.sim.rehearsal import Rehearsal
from aer_robot.sim.servos import servo_spec
from aer_robot.sim.shape.servo_plan import TORQUE_MARGIN, predict_torques
from aer_robot.sim.shape.tension_floor import (
    GRAVITY_MARGIN,
    gravity_tension_floor,
    raise_tension_floors,
)
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.validate import validate

ROBOT = "aer_humanoid"


def _rehearse(b: BRep) -> Rehearsal:
    ctl = balance_controllers(b, ROBOT, "dynamic", "floor")
    return rehearse(b, ROBOT, "dynamic", ground="floor", controllers=ctl)


def test_the_predicted_peaks_are_the_rehearsals() -> None:
    """Before, the prediction drove each joint exactly along the plan without the servo's
    passive damping and ran 1.15-2.5x the rehearsal's peaks on the energetic wave_tension
    (r_shoulder_pitch 3.66 N.m predicted, 1.47 rehearsed); now every joint loaded over a
    third of its stall is predicted within 15 %."""
    b = plan_scene("wave_tension", ["energetic"], [], ROBOT)
    rm = load_robot_model(ROBOT)
    assert rm.config is not None
    p = predict_torques(b, rm.model, np.asarray(rm.qpos_adr), np.asarray(rm.dof_adr))
    r = _rehearse(b)
    checked = 0
    for j, (name, model) in enumerate(zip(b.skeleton.dof_names, rm.config.servo_models,
                                          strict=True)):
        if model is None:
            continue
        stall = servo_spec(model).stall_torque_nm
        rehearsed = float(np.max(np.abs(r.torque_nm[:, r.dof_names.index(name)])))
        predicted = float(np.max(np.abs(p.torque_nm[:, j])))
        if rehearsed < stall / 3:
            continue
        checked += 1
        assert predicted == pytest.approx(rehearsed, rel=0.15), name
    assert checked >= 4


def test_a_tension_floor_is_raised_where_gravity_would_fold_the_torso() -> None:
    """abdomen_pitch carries the upper body: at 0.5 N.m/rad it would fold (6.2.6); the
    floor lifts every element to GRAVITY_MARGIN x what gravity needs, and leaves a joint
    gravity does not load (neck_yaw, a vertical axis) as it was."""
    b = plan_scene("go_left_police", [], [], ROBOT)
    rm = load_robot_model(ROBOT)
    qa, da = np.asarray(rm.qpos_adr), np.asarray(rm.dof_adr)
    for e in b.tracks["abdomen_pitch"]:
        e.start_tension = e.end_tension = 0.5
    b.touched()
    neck_before = [(g.tension_start_nm_per_rad, g.tension_end_nm_per_rad)
                   for g in track_gains(b, "neck_yaw")]
    t, floor = gravity_tension_floor(b, rm.model, qa, da)
    j = list(b.skeleton.dof_names).index("abdomen_pitch")
    assert float(floor[:, j].max()) > 2 * 0.5
    warnings = raise_tension_floors(b, rm.model, qa, da)
    assert any("abdomen_pitch" in w and "gravity" in w for w in warnings)
    for e, g in zip(b.tracks["abdomen_pitch"], track_gains(b, "abdomen_pitch"), strict=True):
        win = (t >= e.start_s) & (t <= e.start_s + e.span_s)
        if win.any():
            assert min(g.tension_start_nm_per_rad, g.tension_end_nm_per_rad) >= \
                float(floor[win, j].max()) - 1e-9
    assert not any("neck_yaw" in w for w in warnings)
    assert neck_before == [(g.tension_start_nm_per_rad, g.tension_end_nm_per_rad)
                           for g in track_gains(b, "neck_yaw")]
    assert GRAVITY_MARGIN > 1.0


def test_a_move_opening_on_a_lag_gets_a_tenser_predecessor_and_stays_within_stall() -> None:
    """The dejected wave's moves fall from 12 to 3 N.m/rad (6.3); each next move opened at
    12 N.m/rad on the joint still lagging the last one at 3, and r_shoulder_yaw touched
    193 % of its 1.5 N.m stall. The filter raises the lagging move's end tension (not a
    stretch: the plan keeps its wave timing) and the rehearsal peaks under the stall."""
    b = plan_scene("greeting", ["dejected"], [], ROBOT)
    lag = [w for w in b.warnings if "does not open on a lag" in w]
    assert any("r_shoulder_yaw" in w for w in lag)
    assert not any("r_shoulder_yaw" in w and "slowed" in w for w in b.warnings)
    sat = validate(_rehearse(b)).check("torque_saturation")
    assert sat.ok
    assert sat.figures["peak_to_stall"] < 1.0, sat.message
    assert TORQUE_MARGIN < 1.0


@pytest.mark.parametrize("sketch", ["old_man", "energetic", "dejected"])
def test_the_flamboyant_go_left_validates(sketch: str) -> None:
    """go_left_flamboyant (6.4.1's low-tension style) failed on aer_humanoid under every
    sketch (dejected: the torso folded and the robot fell at 11.5 s; energetic: the COM left
    the support; old_man: a hand on the thigh); the gravity floors make all three
    validate."""
    rep = validate(_rehearse(plan_scene("go_left_flamboyant", [sketch], [], ROBOT)))
    assert rep.validated, rep.summary()
