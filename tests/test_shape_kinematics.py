"""Body shape solver parts on real MuJoCo models (thesis 5.3, 5.4.1, 5.4.5, 5.4.6, Fig 5.4):
leg IK, the lower-body solver, kinematic balance (search and feedback), arms, gaze, penalties,
the reconstructed spine weights and their robot maps."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from aer_robot.sim.shape.arms import head_joints, solve_arm, solve_gaze
from aer_robot.sim.shape.balance import (
    KinematicBalanceController,
    balance_point,
    balance_search,
    support_polygon,
)
from aer_robot.sim.shape.body import ShapeBody, inside_margin_m, rx, ry, rz, shape_body
from aer_robot.sim.shape.lower_body import LowerBodyGoal, heading, leg_ik, solve_lower_body
from aer_robot.sim.shape.penalty import Penalty, Side
from aer_robot.sim.shape.spine import (
    CORONAL_WEIGHTS,
    SAGITTAL_WEIGHTS,
    torso_joints,
    torso_map,
)


@pytest.fixture(scope="module")
def body() -> ShapeBody:
    return shape_body("aer_humanoid")


@pytest.fixture(scope="module")
def small() -> ShapeBody:
    return shape_body("aer_small20")


def _feet_error(body: ShapeBody, feet: dict[str, tuple[np.ndarray, np.ndarray]]) -> float:
    worst = 0.0
    for s, (p, r) in feet.items():
        leg = body.legs[s]
        worst = max(worst, float(np.linalg.norm(body.body_pos(leg.foot_body) - p)),
                    float(np.abs(body.body_rot(leg.foot_body) - r).max()))
    return worst


# ---------------------------------------------------------------------------------------
# 5.4.1 lower body
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("robot", ["aer_humanoid", "aer_small20"])
def test_leg_ik_is_exact_against_mujoco_fk(robot: str) -> None:
    b = shape_body(robot)
    rng = np.random.default_rng(1)
    q = np.zeros(b.n_dofs)
    for _ in range(20):
        pp = b.stand_pelvis_pos + rng.normal(0, 0.015, 3) - [0, 0, 0.03]
        pr = rz(rng.normal(0, 0.2)) @ ry(rng.normal(0, 0.2)) @ rx(rng.normal(0, 0.1))
        for s, leg in b.legs.items():
            angles, err = leg_ik(leg, pp, pr, *b.stand_feet[s])
            assert err == 0.0
            q[list(leg.joints)] = angles
        b.set_pose(q, pp, pr)
        assert _feet_error(b, b.stand_feet) < 1e-9


def test_lower_body_keeps_feet_and_knees_and_applies_pelvis(body: ShapeBody) -> None:
    q = np.zeros(body.n_dofs)
    goal = LowerBodyGoal(feet=dict(body.stand_feet), root="r",
                         knee_rad={"l": 0.6, "r": 0.4}, ankle_offset_rad=(0.05, -0.03),
                         pelvis_x_rad=0.12, pelvis_y_rad=0.25, pelvis_z_rad=0.0)
    sol = solve_lower_body(body, goal)
    assert not sol.notes
    for j, v in sol.angles.items():
        q[j] = v
    body.set_pose(q, sol.pelvis_pos, sol.pelvis_rot)
    assert _feet_error(body, body.stand_feet) < 1e-9
    # both knee bends achieved exactly (the thesis's compromise), pelvic error minimised
    assert sol.knee_rad["l"] == pytest.approx(0.6, abs=1e-9)
    assert sol.knee_rad["r"] == pytest.approx(0.4, abs=1e-9)
    yaw = math.atan2(sol.pelvis_rot[1, 0], sol.pelvis_rot[0, 0])
    assert yaw == pytest.approx(0.25, abs=0.08)
    tilt = math.atan2(sol.pelvis_rot[0, 2], sol.pelvis_rot[2, 2])
    assert tilt == pytest.approx(0.12, abs=0.03)


def test_crouch_and_wide_stance_keep_the_feet(body: ShapeBody) -> None:
    q = np.zeros(body.n_dofs)
    for width in (0.0, 0.06):
        lateral = np.array([0.0, 1.0, 0.0])
        feet = {s: (p + (0.5 if s == "l" else -0.5) * width * lateral, r)
                for s, (p, r) in body.stand_feet.items()}
        goal = LowerBodyGoal(feet=feet, knee_rad={"l": 1.2, "r": 1.2}, pelvis_y_rad=-0.2)
        sol = solve_lower_body(body, goal)
        for j, v in sol.angles.items():
            q[j] = v
        body.set_pose(q, sol.pelvis_pos, sol.pelvis_rot)
        assert _feet_error(body, feet) < 1e-9
        assert sol.pelvis_pos[2] < body.stand_pelvis_pos[2] - 0.04  # a crouch lowers the hips


def test_free_knee_gives_way_and_says_so(body: ShapeBody) -> None:
    # a straight root leg leaves the free foot too far below for a 2.2 rad free knee
    goal = LowerBodyGoal(feet=dict(body.stand_feet), knee_rad={"l": 2.2, "r": 0.0})
    sol = solve_lower_body(body, goal)
    assert any("free knee" in n for n in sol.notes)


# ---------------------------------------------------------------------------------------
# 5.3 balance
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.03, 0.0), (-0.03, 0.04), (0.02, -0.05)])
def test_balance_search_puts_com_on_request_within_5mm(body: ShapeBody,
                                                       offset: tuple[float, float]) -> None:
    q = np.zeros(body.n_dofs)
    q[body.index["abdomen_pitch"]] = 0.5
    q[body.index["r_shoulder_pitch"]] = -1.0
    goal = LowerBodyGoal(feet=dict(body.stand_feet), knee_rad={"l": 0.3, "r": 0.3})
    target = balance_point(body, body.stand_feet, ("l", "r"), *offset)
    res = balance_search(body, q, goal, target)
    assert float(np.linalg.norm(body.com()[:2] - target)) < 0.005
    assert res.error_m < 1e-3
    assert _feet_error(body, body.stand_feet) < 1e-9
    assert inside_margin_m(support_polygon(body, body.stand_feet, ("l", "r")), body.com()) > 0


def test_single_support_balances_over_the_dominant_foot(body: ShapeBody) -> None:
    q = np.zeros(body.n_dofs)
    goal = LowerBodyGoal(feet=dict(body.stand_feet), root="l", knee_rad={"l": 0.1, "r": 0.5})
    target = balance_point(body, body.stand_feet, ("l",), 0.0, 0.0)
    balance_search(body, q, goal, target)
    poly = support_polygon(body, body.stand_feet, ("l",))
    assert inside_margin_m(poly, body.com()) > 0.01
    assert _feet_error(body, body.stand_feet) < 1e-9


def test_feedback_controller_converges_and_keeps_the_free_foot() -> None:
    """5.3's feedback: the COM error fed into the dominant ankle over steps, the other foot
    rooted by the lower-body IK. A kinematic loop: each step's angles are set on a MjData
    whose base is placed so that the root foot stays where it stands."""
    ctrl = KinematicBalanceController("aer_humanoid", gain_per_s=8.0)
    b = ctrl.body
    m = b.model
    d = mujoco.MjData(m)
    plan = np.zeros(b.n_dofs)
    plan[b.index["abdomen_pitch"]] = 0.6  # a bow the plan did not balance
    signals = {"balance_x_m": 0.01, "balance_y_m": 0.0, "dominant_foot": 0.0}
    q = plan.copy()
    goal = LowerBodyGoal(feet=dict(b.stand_feet))
    pose = solve_lower_body(b, goal)
    for j, v in pose.angles.items():
        q[j] = v
    pos, rot = pose.pelvis_pos, pose.pelvis_rot
    errors = []
    for _ in range(250):
        d.qpos[:] = m.qpos0
        d.qpos[b.qpos_adr] = q
        d.qpos[b.free_adr:b.free_adr + 3] = pos
        mujoco.mju_mat2Quat(d.qpos[b.free_adr + 3:b.free_adr + 7], rot.reshape(9))
        mujoco.mj_kinematics(m, d)
        legs = ctrl.step(d, q, signals, 0.01)
        errors.append(float(np.linalg.norm(ctrl.last_error_m)))
        for name, v in legs.items():
            q[b.index[name]] = v
        # where the root (right) foot stays: re-place the base for the new leg angles
        b.set_pose(q, np.zeros(3), np.eye(3))
        leg = b.legs["r"]
        r_f = b.body_rot(leg.foot_body)
        p_f = b.body_pos(leg.foot_body)
        a_w, r_w = b.stand_feet["r"]
        rot = r_w @ r_f.T
        pos = a_w - rot @ p_f
    assert errors[0] > 0.01
    assert errors[-1] < 0.005
    b.set_pose(q, pos, rot)
    assert _feet_error(b, b.stand_feet) < 1e-6


# ---------------------------------------------------------------------------------------
# 5.4.5 arms, 5.4.6 head
# ---------------------------------------------------------------------------------------


def test_arm_reaches_targets_and_swivel_moves_only_the_elbow(body: ShapeBody) -> None:
    q = np.zeros(body.n_dofs)
    body.set_pose(q, body.stand_pelvis_pos, body.stand_pelvis_rot)
    arm = body.arms["r"]
    s = body.shoulder_pos(arm)
    elbows = []
    for swivel in (0.0, 0.5):
        t = s + np.array([0.12, -0.05, -0.08])
        res = solve_arm(body, arm, target=t, length_frac=1.0, angle_rad=swivel, vertical=False)
        for j, v in res.angles.items():
            q[j] = v
        body.set_pose(q, body.stand_pelvis_pos, body.stand_pelvis_rot)
        assert float(np.linalg.norm(body.wrist_pos(arm) - t)) < 1e-6
        elbows.append(body.body_pos(arm.forearm_body))
    # positive swivel takes the elbow out, away from the body (the right arm: -y)
    assert elbows[1][1] < elbows[0][1] - 0.01


def test_hanging_arms_follow_the_vertical_and_the_length(body: ShapeBody) -> None:
    q = np.zeros(body.n_dofs)
    q[body.index["abdomen_pitch"]] = 0.5
    q[body.index["chest_pitch"]] = 0.3
    body.set_pose(q, body.stand_pelvis_pos, body.stand_pelvis_rot)
    arm = body.arms["l"]
    res = solve_arm(body, arm, target=None, length_frac=0.9, angle_rad=0.0, vertical=True)
    for j, v in res.angles.items():
        q[j] = v
    body.set_pose(q, body.stand_pelvis_pos, body.stand_pelvis_rot)
    up_arm = body.body_pos(arm.forearm_body) - body.shoulder_pos(arm)
    assert up_arm[2] / np.linalg.norm(up_arm) < -0.999  # the upper arm hangs straight down
    d = float(np.linalg.norm(body.wrist_pos(arm) - body.shoulder_pos(arm)))
    assert d == pytest.approx(0.9 * arm.reach_m, abs=1e-6)


def test_gaze_points_the_line_of_sight_at_the_target(body: ShapeBody) -> None:
    hj = head_joints(body)
    assert hj is not None
    q = np.zeros(body.n_dofs)
    target = np.array([0.5, 0.3, 0.4])
    solve_gaze(body, hj, q, target, 1.0, body.stand_pelvis_pos, body.stand_pelvis_rot)
    body.set_pose(q, body.stand_pelvis_pos, body.stand_pelvis_rot)
    eye = np.array(body.data.site_xpos[body.gaze_site])
    sight = np.array(body.data.site_xmat[body.gaze_site]).reshape(3, 3)[:, 0]
    to_t = (target - eye) / np.linalg.norm(target - eye)
    assert float(sight @ to_t) > math.cos(math.radians(1.0))
    q2 = np.zeros(body.n_dofs)
    solve_gaze(body, hj, q2, target, 0.5, body.stand_pelvis_pos, body.stand_pelvis_rot)
    assert q2[hj.yaw] == pytest.approx(0.5 * q[hj.yaw], abs=1e-9)


# ---------------------------------------------------------------------------------------
# Fig 5.4 penalties
# ---------------------------------------------------------------------------------------


def test_penalty_shape() -> None:
    p = Penalty(1.0, below=Side(0.5, 0.02, 1.0, 1.0), above=Side(0.1, 0.05, 0.3, 4.0))
    assert p(1.0) == 0.0
    xs = np.linspace(-3, 5, 2001)  # 1.0 on the grid
    vals = np.array([p(float(x)) for x in xs])
    i0 = int(np.argmin(np.abs(xs - 1.0)))
    assert np.all(np.diff(vals[:i0 + 1]) <= 1e-12)      # falls to the desired value
    assert np.all(np.diff(vals[i0:]) >= -1e-12)         # rises after it
    assert p(0.6) < 0.03                                # flat basin below
    assert p(1.25) > 1.0                                # steep above: asymmetric
    h = 1e-7
    for knot in (1.0, 1.1, 1.4, 0.5, -0.5):             # smooth (C1) where segments meet
        left = (p(knot) - p(knot - h)) / h
        right = (p(knot + h) - p(knot)) / h
        assert left == pytest.approx(right, abs=1e-4 * max(1.0, abs(left)))
    with pytest.raises(ValueError):
        Side(0.01, 0.5, 10.0, 0.6)  # a side too flat for its basin would not be monotone


# ---------------------------------------------------------------------------------------
# 5.4.2-5.4.4 spine weights and the torso map
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("table", [SAGITTAL_WEIGHTS, CORONAL_WEIGHTS])
def test_reconstructed_weights_follow_the_class_semantics(table: dict[str, tuple[float, ...]]
                                                          ) -> None:
    for cls, (ab, chest, neck, head) in table.items():
        if cls == "Straight":
            assert (ab, chest, neck, head) == (0, 0, 0, 0)
            continue
        if cls == "LargeC":   # every joint, abdomen included, the same way
            assert min(ab, chest, neck, head) > 0
        if cls == "SmallC":   # the spine curls one way, the abdomen keeps it within the spine
            assert min(chest, neck, head) > 0 and ab < 0
        if cls == "LargeS":   # the abdomen's curve against the whole spine above it
            assert ab > 0 and max(chest, neck, head) < 0
        if cls == "SmallS":   # the reversal inside the spine: abdomen against the chest
            assert ab * chest < 0
    # magnitudes as printed (only signs and leading points were lost)
    assert [abs(w) for w in SAGITTAL_WEIGHTS["LargeS"]] == [0.15, 0.1, 0.12, 0.1]
    assert [abs(w) for w in CORONAL_WEIGHTS["SmallC"]] == [0.15, 0.3, 0.12, 0.06]


def test_torso_map_on_each_robot(body: ShapeBody, small: ShapeBody) -> None:
    hm = torso_map(body.skeleton, "LargeC", "Straight", "align", "align")
    row = dict(zip(hm.joints, hm.matrix[:, 0], strict=True))
    assert row["abdomen_pitch"] == pytest.approx(0.15)
    assert row["chest_pitch"] == pytest.approx(0.15)
    assert row["neck_pitch"] == pytest.approx(0.15)
    assert row["head_pitch"] == pytest.approx(0.10)
    tm = torso_map(body.skeleton, "Straight", "Straight", "align", "align")
    tran = dict(zip(tm.joints, tm.matrix[:, 2], strict=True))
    assert tran["abdomen_yaw"] == pytest.approx(0.2) and tran["neck_yaw"] == pytest.approx(0.2)
    # collars: aligned up lifts both shoulders, opposed lifts the left and drops the right
    up = torso_map(body.skeleton, "Straight", "Straight", "align", "align")
    col = dict(zip(up.joints, up.matrix[:, 5], strict=True))
    assert col["l_collar_roll"] > 0 > col["r_collar_roll"]
    opp = torso_map(body.skeleton, "Straight", "Straight", "oppose", "oppose")
    col = dict(zip(opp.joints, opp.matrix[:, 5], strict=True))
    assert col["l_collar_roll"] > 0 and col["r_collar_roll"] > 0
    # aer_small20: no spine, the neck/head nod carries NeckX + HeadX, the abdomen and chest
    # fall to the pelvis
    assert set(torso_joints(small.skeleton)) == {"neck_yaw", "head_pitch"}
    sm = torso_map(small.skeleton, "LargeC", "Straight", "align", "align")
    assert dict(zip(sm.joints, sm.matrix[:, 0], strict=True))["head_pitch"] == pytest.approx(0.25)
    assert sm.pelvis[0, 0] == pytest.approx(0.30)


def test_heading_of_the_standing_feet_is_forward(body: ShapeBody) -> None:
    assert heading(dict(body.stand_feet)) == pytest.approx(0.0, abs=1e-12)


def test_solver_lifts_the_free_foot_and_balances_on_the_dominant_one() -> None:
    from aer_robot.sim.shape.solver import BodyShapeSolver, ShapeSpec

    s = BodyShapeSolver("aer_humanoid")
    sol = s.solve(ShapeSpec(values={"DominantFoot": 1.0, "LiftFoot": 0.04, "rKnee": 0.6}))
    b = s.body
    b.data.qpos[:] = sol.qpos
    mujoco.mj_kinematics(b.model, b.data)
    left, right = (b.body_pos(b.legs[x].foot_body) for x in ("l", "r"))
    assert float(np.linalg.norm(left - b.stand_feet["l"][0])) < 1e-6
    assert right[2] == pytest.approx(b.stand_feet["r"][0][2] + 0.04, abs=1e-6)
    assert sol.com_margin_m > 0.02  # over the middle of the left sole
    assert sol.signals["dominant_foot"] == 1.0
