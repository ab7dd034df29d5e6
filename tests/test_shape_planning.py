"""The body shape solver plugged into the planner (M2 of 7.4.2; thesis 5.5.2-5.5.3, 5.6.2,
9.1-9.3): sketches' default postures, CalcPose reaches, CreateRecoil, AdjustBalance,
low-level edits over a shape set, VaryReachExtent, and the properties' parse errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from aer_robot.brep import BRep
from aer_robot.errors import InputError
from aer_robot.mpi import Planner
from aer_robot.properties.shape import SetReach, reach_extent
from aer_robot.scene import load_scene
from aer_robot.sim.shape.solver import BodyShapeSolver


@pytest.fixture(scope="module")
def solver() -> BodyShapeSolver:
    return BodyShapeSolver("aer_humanoid")


def _value_at_end(brep: BRep, track: str, action: str, pose: int, cycle: int = 0) -> float:
    for e in brep.tracks[track]:
        if e.label.action == action and e.label.pose == pose and e.label.cycle == cycle:
            assert e.value is not None
            return float(e.value)
    raise AssertionError(f"no element of {action} pose {pose} on {track}")


def _pose_q(solver: BodyShapeSolver, brep: BRep, action: str, pose: int) -> np.ndarray:
    """Joint angles the plan holds at the end of a pose (tracks it does not set: rest)."""
    q = np.zeros(solver.body.n_dofs)
    for i, name in enumerate(solver.skeleton.dof_names):
        for e in brep.tracks[name]:
            if e.label.action == action and e.label.pose == pose and e.value is not None:
                q[i] = e.value
    return q


def _planted(solver: BodyShapeSolver, q: np.ndarray) -> None:
    """Set the body at q with the right foot where it stands (as a stance foot stays)."""
    b = solver.body
    b.set_pose(q, np.zeros(3), np.eye(3))
    leg = b.legs["r"]
    r_f, p_f = b.body_rot(leg.foot_body), b.body_pos(leg.foot_body)
    a_w, r_w = b.stand_feet["r"]
    rot = r_w @ r_f.T
    b.set_pose(q, a_w - rot @ p_f, rot)


def _scene(tmp_path: Path, actions: str, objects: str = "", edits: str = "",
           robot: str = "aer_humanoid") -> Path:
    (tmp_path / "a.act").write_text(actions)
    lines = [f"robot {robot}", "actions a.act", objects]
    if edits:
        (tmp_path / "x.edits").write_text(edits)
        lines.append("edits x.edits")
    lines += ["track main", "  0.0 act"]
    p = tmp_path / "s.scene"
    p.write_text("\n".join(lines) + "\n")
    return p


def test_greeting_with_the_old_man_applies_the_hunched_posture(solver: BodyShapeSolver) -> None:
    inputs = load_scene("greeting", sketches=["old_man"])
    plain = Planner().plan(load_scene("greeting", sketches=["old_man"]))
    assert any("no body shape solver" in w for w in plain.warnings)
    brep = Planner(solver=BodyShapeSolver("aer_humanoid", script=inputs.script)).plan(inputs)
    assert not any("no body shape solver" in w for w in brep.warnings)
    brep.validate()
    # the torso action carries the spine and the lower body: Small C hunch, knees bent .5
    assert _value_at_end(brep, "chest_pitch", "lean_left", 0) == pytest.approx(0.48, abs=0.01)
    assert _value_at_end(brep, "abdomen_pitch", "lean_left", 0) < 0  # Small C: within spine
    for knee in ("l_knee_pitch", "r_knee_pitch"):
        assert _value_at_end(brep, knee, "lean_left", 0) == pytest.approx(0.5, abs=1e-6)
    assert _value_at_end(brep, "r_knee_bend_rad", "lean_left", 0) == pytest.approx(0.5)
    # the action's own values win over the solved posture (SOLVER merges below ACTION)
    assert _value_at_end(brep, "abdomen_roll", "lean_left", 0) == pytest.approx(-0.15)
    assert _value_at_end(brep, "balance_y_m", "lean_left", 0) == pytest.approx(0.02)
    # the arm actions carry the collars and arms: curled inward and down, arms hanging
    assert _value_at_end(brep, "l_collar_roll", "wave", 0) < -0.2   # down (ColZ -2.6)
    assert _value_at_end(brep, "l_collar_yaw", "wave", 0) < 0       # forward (ColY 1)
    assert _value_at_end(brep, "l_elbow_pitch", "wave", 0) < -0.3   # bent arms (.9)
    # the wave's own value (with the sketch's VaryExtent 0.8), not the solver's
    assert _value_at_end(brep, "r_shoulder_roll", "wave", 0) == pytest.approx(0.8 * -1.3)
    # the head actions carry the neck's share of the hunch
    assert _value_at_end(brep, "neck_pitch", "look_left", 0) == pytest.approx(0.24, abs=0.01)
    # the plan's values are inside the joint limits without the limit filter's help
    assert not any("outside" in w for w in brep.warnings)


def test_the_solver_finds_action_tracks_without_a_script() -> None:
    inputs = load_scene("greeting", sketches=["energetic"])
    brep = Planner(solver=BodyShapeSolver("aer_humanoid")).plan(inputs)
    brep.validate()
    # energetic: shoulders raised and pulled back, the arms hanging vertical although the
    # collars lift them and the chest arches back
    assert _value_at_end(brep, "l_collar_roll", "wave", 0) > 0.1
    assert _value_at_end(brep, "l_collar_yaw", "wave", 0) > 0.05
    assert _value_at_end(brep, "l_shoulder_pitch", "wave", 0) > 0.03


def test_calcpose_reach_in_a_plan_reaches_the_world_object(tmp_path: Path,
                                                           solver: BodyShapeSolver) -> None:
    scene = _scene(tmp_path, """<Action> act
<Pose>
SetDuration ABS 1.0
dof r_wrist_pitch -0.3
<CalcPose>
SetReach keen_reach cup 0.7
</CalcPose>
</Pose>
<Pose>
SetDuration ABS 1.0
dof r_wrist_pitch 0
</Pose>
</Action>
""", objects="object cup 0.18 -0.12 0.36")
    brep = Planner(solver=solver).plan(load_scene(scene))
    brep.validate()
    q = _pose_q(solver, brep, "act", 0)
    _planted(solver, q)
    b = solver.body
    assert float(np.linalg.norm(b.wrist_pos(b.arms["r"]) - [0.18, -0.12, 0.36])) < 0.01
    for s, (p, _) in b.stand_feet.items():
        assert float(np.linalg.norm(b.body_pos(b.legs[s].foot_body) - p)) < 1e-3
    # the whole body was solved for the reaching pose: spine, legs and balance signals too
    assert q[b.index["abdomen_pitch"]] > 0.2
    assert any(e.label.action == "act" for e in brep.tracks["balance_x_m"])


def test_thesis_9_2_calcpose_line_binds_and_warns_out_of_range(tmp_path: Path) -> None:
    scene = _scene(tmp_path, """<Action> act
<Pose>
Time transition 1
Time hold 0.1
2DHermite 1 0 1 0
<dof2> r_wrist_roll
DesiredAngle -.3
</dof>
<CalcPose>
SetReach beautyLine -.5 -.3 -.9 .8
</CalcPose>
</Pose>
</Action>
""")
    s = BodyShapeSolver("aer_humanoid")
    brep = Planner(solver=s).plan(load_scene(scene))
    brep.validate()
    assert any("beauty_line's working range" in w for w in s.warnings)
    call = next(p for p in load_scene(scene).script.entries()[0].action.cycles[0].poses[0].calc
                if isinstance(p, SetReach)).values["call"]
    assert call.shape_set == "beauty_line" and call.target == (-0.5, -0.3, -0.9)
    assert call.intensity == 0.8 and call.frame == "thesis"


def test_create_recoil_expands_into_pose_tempo_tension_and_warp(tmp_path: Path,
                                                               solver: BodyShapeSolver) -> None:
    scene = _scene(tmp_path, """<Action> act
<Pose>
SetDuration ABS 1.0
CreateRecoil strong spider 1.0
dof r_wrist_pitch 0.1
</Pose>
</Action>
""", objects="object spider 0.3 0.15 0.3")
    brep = Planner(solver=solver).plan(load_scene(scene))
    brep.validate()
    e = next(x for x in brep.tracks["r_wrist_pitch"] if x.label.action == "act")
    assert e.duration_s == pytest.approx(0.6)                 # tempo up (style strong)
    assert e.end_tension is not None and e.start_tension is not None
    assert e.end_tension == pytest.approx(1.8 * e.start_tension)  # tension rises
    assert e.curve is not None and e.curve.as_tuple()[1] == pytest.approx(2.0)  # fast start
    # the recoil pose: abdomen pulled back, weight shifted away (spider on the left)
    assert _value_at_end(brep, "abdomen_pitch", "act", 0) < -0.2
    assert _value_at_end(brep, "balance_y_m", "act", 0) < -0.01
    assert _value_at_end(brep, "abdomen_yaw", "act", 0) < 0   # twisted away, to the right


def test_adjust_balance_puts_the_com_within_5mm(tmp_path: Path, solver: BodyShapeSolver
                                                ) -> None:
    scene = _scene(tmp_path, """<Action> act
<Pose>
SetDuration ABS 1.0
AdjustBalance ABS 0.02 -0.035
dof balance_x_m 0.02
</Pose>
<Pose>
SetDuration ABS 1.0
SetPosture SagClass LargeC SagAmp 2.5
AdjustBalance ABS -0.02 0.03 left
dof balance_x_m -0.02
</Pose>
</Action>
""")
    brep = Planner(solver=solver).plan(load_scene(scene))
    brep.validate()
    from aer_robot.sim.shape.balance import balance_point

    b = solver.body
    for pose, fwd, left, stance in ((0, 0.02, -0.035, ("l", "r")), (1, -0.02, 0.03, ("l",))):
        q = _pose_q(solver, brep, "act", pose)
        _planted(solver, q)
        target = balance_point(b, b.stand_feet, stance, fwd, left)
        assert float(np.linalg.norm(b.com()[:2] - target)) < 0.005
        assert _value_at_end(brep, "balance_y_m", "act", pose) == pytest.approx(left, abs=1e-6)
    assert _value_at_end(brep, "dominant_foot", "act", 1) == 1.0


def test_an_edit_overrides_one_key_of_the_shape_set(tmp_path: Path) -> None:
    actions = """<Action> act
<Pose>
SetDuration ABS 1.0
SetPosture alberts 1.0
dof r_wrist_pitch 0
</Pose>
</Action>
"""
    s = BodyShapeSolver("aer_humanoid")
    base = Planner(solver=s).plan(load_scene(_scene(tmp_path, actions)))
    edited = Planner(solver=s).plan(load_scene(_scene(
        tmp_path, actions, edits="SetPosture {act 0 0} KneeBend 0.2\n")))
    assert _value_at_end(base, "r_knee_pitch", "act", 0) == pytest.approx(0.9)
    assert _value_at_end(edited, "r_knee_pitch", "act", 0) == pytest.approx(0.2)
    # the rest of the old man is kept
    assert _value_at_end(edited, "chest_pitch", "act", 0) == pytest.approx(
        _value_at_end(base, "chest_pitch", "act", 0))


def test_vary_reach_extent_scales_the_hand_distance_and_keeps_the_direction(
        tmp_path: Path, solver: BodyShapeSolver) -> None:
    actions = """<Action> act
<Pose>
SetDuration ABS 1.0
dof r_shoulder_pitch -0.8
dof r_shoulder_roll -0.3
dof r_shoulder_yaw 0.2
dof r_elbow_pitch -1.2
</Pose>
<Pose>
SetDuration ABS 1.0
dof r_shoulder_pitch -0.6
dof r_shoulder_roll -0.2
dof r_shoulder_yaw 0.1
dof r_elbow_pitch -0.6
</Pose>
</Action>
"""
    # the shipped robot config declares its arm segments (shoulder-elbow, elbow-wrist)
    from aer_robot.skeleton import find_robot_config, load_toml

    cfg = find_robot_config("aer_humanoid")
    assert load_toml(cfg)[0]["arm"] == {"upper_arm_m": 0.11, "forearm_m": 0.09}
    base = Planner().plan(load_scene(_scene(tmp_path, actions, robot=str(cfg))))
    far = Planner().plan(load_scene(_scene(tmp_path, actions, robot=str(cfg),
                                           edits="VaryReachExtent {act} 0.8\n")))
    b = solver.body
    arm = b.arms["r"]
    d_base, d_far = [], []
    for pose in (0, 1):
        dirs = []
        for plan, out in ((base, d_base), (far, d_far)):
            q = _pose_q(solver, plan, "act", pose)
            b.set_pose(q, b.stand_pelvis_pos, b.stand_pelvis_rot)
            v = b.wrist_pos(arm) - b.shoulder_pos(arm)
            out.append(float(np.linalg.norm(v)))
            dirs.append(v / np.linalg.norm(v))
        assert float(dirs[0] @ dirs[1]) > math.cos(math.radians(0.5))  # same direction
    # the average distance scaled by 0.8, each pose's offset from it kept
    avg = sum(d_base) / 2
    for db, df in zip(d_base, d_far, strict=True):
        assert df == pytest.approx(0.8 * avg + (db - avg), abs=1e-6)
    # the edit's own closed form on the robot's segment lengths (equal by default)
    new_e, _ = reach_extent([-1.2, -0.6], 1.0, 1.0, 1.0)
    assert new_e == pytest.approx([-1.2, -0.6])


@pytest.mark.parametrize("line,message", [
    ("SetReach keen_rech 0.1 0.2 0.3 0.7", "did you mean 'keen_reach'"),
    ("SetReach keen_reach 0.7", "without a target"),
    ("SetReach keen_reach 0.1 0.2 0.7", "values after the shape set"),
    ("SetReach keen_reach 0.1 0.2 0.3 0.7 frame=moon", "frame"),
    ("SetReach keen_reach 0.1 0.2 0.3 0.7 colour=red", "keyword"),
    ("SetPosture SagClass LargeX", "one of LargeS"),
    ("SetPosture SagAmpp 2", "did you mean 'SagAmp'"),
    ("SetPosture SagAmp", "without a value"),
    ("CreateRecoil furious cup 0.5", "recoil style"),
    ("AdjustBalance ABS 0.01", "AdjustBalance forward_m left_m"),
])
def test_shape_properties_report_bad_lines(tmp_path: Path, line: str, message: str) -> None:
    scene = _scene(tmp_path, f"<Action> act\n<Pose>\n{line}\ndof r_wrist_pitch 0\n</Pose>\n"
                             "</Action>\n")
    with pytest.raises(InputError, match=message) as info:
        load_scene(scene)
    assert "a.act:3" in str(info.value)


def test_the_extended_request_interface(solver: BodyShapeSolver) -> None:
    """What the solver reads once the planner passes more (docs/shape.md): the action's
    tracks (ownership) and the pose's own joint values (held while the rest is solved)."""
    from dataclasses import dataclass, field

    from aer_robot.labels import Label
    from aer_robot.mpi import ShapeRequest
    from aer_robot.properties.base import Channel, Combine, Level, Origin
    from aer_robot.properties.shape import SetPosture

    @dataclass(frozen=True)
    class Request(ShapeRequest):
        action_tracks: tuple[str, ...] = ()
        dof_values: dict[str, float] = field(default_factory=dict)

    from aer_robot.errors import SourceLocation

    o = Origin(Channel.SKETCH, "sketch:test", Level.ACTION, 0, "{*}", SourceLocation("t"))
    prop = SetPosture(Combine.ABS, {"params": {"SagClass": "LargeC", "SagAmp": 2.0}}, o)
    req = Request(solver.skeleton, Label("bow", 0, 0), (prop,), {}, {}, {},
                  action_tracks=("abdomen_pitch", "r_shoulder_pitch"),
                  dof_values={"abdomen_pitch": 0.1, "r_shoulder_pitch": -1.0})
    out = solver.solve_pose(req)
    assert set(out) == {d.name for d in solver.skeleton.dofs if d.zone in ("torso", "arms")}
    assert out["abdomen_pitch"] == pytest.approx(0.1)     # held
    assert out["chest_pitch"] == pytest.approx(0.3)       # Large C 2.0 around it
    assert out["r_shoulder_pitch"] == pytest.approx(-1.0)
    solver.take_warnings()
    solver.solve_shape_set("keen_reach", 0.7, (0.9, -0.3, 0.3), label="far")
    news = solver.take_warnings()
    assert any("working range" in w for w in news) and solver.take_warnings() == []
