"""Balance under the character sketches on the plain floor (thesis 5.3, 7.5.1, 9.3; issue
13.4): the plan filter balances the old man's bow over his bent knees, the feedback balance
holds its offset while the robot rocks on one foot (anti-windup), and what the shipped
sideways shove still does (a foot lifts; docs/demos.md)."""

from __future__ import annotations

import numpy as np
import pytest

from aer_robot.brep import BRep
from aer_robot.planning import plan_scene
from aer_robot.sim.balance_control import FeedbackBalance, balance_controllers
from aer_robot.sim.rehearsal import Rehearsal
from aer_robot.sim.shape.balance import support_polygon
from aer_robot.sim.shape.body import inside_margin_m, shape_body
from aer_robot.sim.shape.plan_balance import MIN_MARGIN_M, planned_margin_m
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.validate import validate

ROBOT = "aer_humanoid"


def _floor(brep: BRep, controller: FeedbackBalance | None = None,
           robot: str = ROBOT) -> Rehearsal:
    ctl = [controller] if controller else balance_controllers(brep, robot, "dynamic", "floor")
    return rehearse(brep, robot, "dynamic", ground="floor", controllers=ctl)


def _balanced_poses(brep: BRep) -> list[str]:
    return sorted({str(e.label) for es in brep.tracks.values() for e in es
                   if any(p.property == "PlanBalance" for p in e.provenance.get("value", []))})


@pytest.mark.parametrize("robot", [ROBOT, "aer_small20"])
@pytest.mark.parametrize("scene", ["bow_stiff", "bow_succession"])
def test_the_old_mans_bow_validates_on_the_plain_floor(scene: str, robot: str) -> None:
    """The bow's hips-back leg values were written for straight knees; over the old man's
    0.5 rad knee bend they put the planned COM 37 mm past the support (the robot fell at
    1.8 s). The plan filter re-balances the bowed pose's legs; the rehearsal `aer perform`
    accepts validates, the COM well inside."""
    brep = plan_scene(scene, ["old_man"], [], robot)
    assert any("{bow_hips 0 0}: the legs balanced" in w for w in brep.warnings), brep.warnings
    report = validate(_floor(brep, robot=robot))
    assert report.validated and report.for_streamer, report.summary()
    assert report.check("balance").figures["min_margin_m"] > 0.03
    kinematic = validate(rehearse(brep, robot, "kinematic", ground="floor"))
    assert kinematic.check("balance").ok, kinematic.summary()


def test_the_balanced_bow_keeps_the_knees_and_an_upright_pelvis() -> None:
    """Only the sway changes: the knees stay the old man's, the hips and ankles turn
    opposite ways (the pelvis level, as bow_hips means it), and the held pose's COM sits
    on the support centre."""
    brep = plan_scene("bow_stiff", ["old_man"], [], ROBOT)
    body = shape_body(ROBOT)
    names = brep.skeleton.dof_names
    t = next(e.start_s + e.duration_s for e in brep.tracks["r_hip_pitch"]
             if e.label.action == "bow_hips" and e.label.pose == 0) + 0.1
    q = brep.sample(np.array([t])).value[0, : len(names)]
    ix = brep.skeleton.dof_index_map
    for side in "lr":
        assert q[ix[f"{side}_knee_pitch"]] == pytest.approx(brep.rest[f"{side}_knee_pitch"])
        pitch_sum = sum(q[ix[f"{side}_{j}"]] for j in ("hip_pitch", "knee_pitch", "ankle_pitch"))
        assert abs(pitch_sum) < 0.02, pitch_sum
    assert planned_margin_m(body, np.array(q, dtype=np.float64), 0.0) > MIN_MARGIN_M
    poly = support_polygon(body, body.stand_feet, ("l", "r"))
    assert inside_margin_m(poly, body.com()[:2]) > 0.05


def test_balanced_plans_are_left_alone() -> None:
    """The filter acts only where the planned COM comes near the edge: the bow without a
    sketch and under the energetic one (balanced as written) keep their leg values."""
    for sketches in ([], ["energetic"]):
        brep = plan_scene("bow_stiff", sketches, [], ROBOT)
        assert _balanced_poses(brep) == [], sketches
        assert not any("legs balanced" in w for w in brep.warnings)


def test_the_braced_shove_stands_under_the_old_man_thanks_to_the_anti_windup() -> None:
    """The shipped 7.3 N sideways push lifts the left foot (the robot rocks on the right
    foot's edge). Accumulating the COM error while the ankles cannot move the centre of
    pressure wound the offset up and threw the robot onto the other foot, back and forth
    until it fell (3.5 s); holding it while a stance foot is off the floor, it stands."""
    brep = plan_scene("shove_braced", ["old_man"], [], ROBOT)
    held = validate(_floor(brep, FeedbackBalance(brep, ROBOT)))
    assert held.check("fall").ok and held.check("joint_speed").ok, held.summary()
    assert held.check("foot_slip").ok and held.check("self_collision").ok, held.summary()
    wound = validate(_floor(brep, FeedbackBalance(brep, ROBOT, lift_m=1.0)))
    assert not wound.check("fall").ok, wound.summary()


@pytest.mark.parametrize(("scene", "sketch", "recovered"), [("shove_loose", "old_man", True),
                                                            ("shove_loose", "dejected", False),
                                                            ("shove_braced", "dejected", True)])
def test_the_sideways_shove_lifts_a_foot_but_the_robot_stands(scene: str, sketch: str,
                                                              recovered: bool) -> None:
    """What stays (docs/demos.md): the push's moment about the right foot's outer edge is
    above the weight's, a foot lifts whatever the ankles do; the robot does not fall. The
    balance check reads the lift as a push response (sim/shove_response.py): recovered
    when the lifted foot lands within foot_slip's 5 mm of where it stood (foot placement
    brings it back: loose, old man 1.4 mm; braced, dejected 1.4 mm), not when it lands
    further (loose, dejected: 6.0 mm, the foot tipped on its edge while it slid)."""
    brep = plan_scene(scene, [sketch], [], ROBOT)
    report = validate(_floor(brep))
    assert report.check("fall").ok, report.summary()
    (push,) = report.check("balance").figures["push_responses"]
    assert push["frames_outside"] > 0 and push["worst_margin_m"] < 0.0, report.summary()
    assert push["recovered"] == recovered, report.summary()
    assert report.validated == recovered, report.summary()
    if not recovered:
        assert "moved" in push["reason"]


def test_foot_placement_lands_the_lifted_foot_where_it_stood() -> None:
    """The loose shove under the old man: without foot placement the lifted foot lands
    8.8 mm off (a small step, not recovered); with it within foot_slip's 5 mm."""
    brep = plan_scene("shove_loose", ["old_man"], [], ROBOT)
    placed = validate(_floor(brep, FeedbackBalance(brep, ROBOT)))
    (push,) = placed.check("balance").figures["push_responses"]
    assert push["recovered"] and push["feet_moved_m"] < 0.005, placed.summary()
    free = validate(_floor(brep, FeedbackBalance(brep, ROBOT, place_per_s=0.0,
                                                 place_p=0.0)))
    (push,) = free.check("balance").figures["push_responses"]
    assert not push["recovered"] and push["feet_moved_m"] > 0.005, free.summary()


def test_rocking_damping_stops_the_small_robot_rocking_after_the_braced_shove() -> None:
    """aer_small20's braced stance under the old man rocks from foot to foot after the
    push: still on one foot at the window's end (3.2 s) without the damping term; with
    it both feet are down and the push response is a recovery."""
    robot = "aer_small20"
    brep = plan_scene("shove_braced", ["old_man"], [], robot)
    damped = validate(_floor(brep, FeedbackBalance(brep, robot), robot))
    (push,) = damped.check("balance").figures["push_responses"]
    assert push["recovered"] and damped.validated, damped.summary()
    rocking = validate(_floor(brep, FeedbackBalance(brep, robot, rock_kd_s=0.0), robot))
    (push,) = rocking.check("balance").figures["push_responses"]
    assert not push["recovered"] and "off the floor" in push["reason"], rocking.summary()
