"""General body kinematics for the shape solver (thesis 5.3, 5.4.1, 5.4.5; issue 12 point 4).

The solver's limbs come from MuJoCo's own kinematics, not from one robot's layout. Robot
variants are built here through ``mujoco.MjSpec`` from the shipped models: a sideways elbow
(the elbow's axis turned 90 degrees about the upper arm, so it bends toward the body, as on
an OP3), hips as three bodies (with and without an offset between the axes) and the ankle's
pitch and roll in separate bodies. Each keeps the project's joint names and sites.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import mujoco
import numpy as np
import pytest

from aer_robot.mpi import Planner
from aer_robot.scene import load_scene
from aer_robot.sim.errors import SimError
from aer_robot.sim.models import RobotModel, apply_joint_limits, load_robot_model
from aer_robot.sim.shape.arms import solve_arm
from aer_robot.sim.shape.body import ShapeBody, rx, ry, rz, shape_body
from aer_robot.sim.shape.figures import grid_targets
from aer_robot.sim.shape.lower_body import leg_ik
from aer_robot.sim.shape.solver import REACH_TOL_M, BodyShapeSolver, PoseSolution, ShapeSpec

SpecEdit = Callable[[mujoco.MjSpec], None]


# ---------------------------------------------------------------------------------------
# variants through MjSpec
# ---------------------------------------------------------------------------------------


def _rebind(rm: RobotModel, model: mujoco.MjModel) -> RobotModel:
    """The robot's joint order mapped into an edited model (joint names are kept)."""
    def jid(n: str) -> int:
        return int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n))

    ids = np.array([jid(n) for n in rm.joint_names], dtype=np.intp)
    assert np.all(ids >= 0)
    apply_joint_limits(model, ids, rm.skeleton.lower_rad, rm.skeleton.upper_rad)
    act = None
    if rm.actuator_ids is not None:
        act = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n)
                        for n in rm.joint_names], dtype=np.intp)
    free = [j for j in range(model.njnt)
            if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_FREE)]
    return RobotModel(name=rm.name, model=model, skeleton=rm.skeleton,
                      joint_names=rm.joint_names, joint_ids=ids,
                      qpos_adr=np.array(model.jnt_qposadr[ids], dtype=np.intp),
                      dof_adr=np.array(model.jnt_dofadr[ids], dtype=np.intp),
                      actuator_ids=act, root_joint_id=free[0] if free else -1,
                      config_path=rm.config_path, mjcf_path=rm.mjcf_path)


def variant(robot: str, *edits: SpecEdit) -> RobotModel:
    rm = load_robot_model(robot)
    spec = mujoco.MjSpec.from_file(str(rm.mjcf_path))
    spec.copy_during_attach = True
    for e in edits:
        e(spec)
    return _rebind(rm, spec.compile())


def sideways_elbows(spec: mujoco.MjSpec) -> None:
    """Each elbow's axis turned 90 degrees about the upper arm: it bends in the coronal
    plane, toward the body in its range (the left one about +x, the right one about -x)."""
    spec.joint("l_elbow_pitch").axis = [1.0, 0.0, 0.0]
    spec.joint("r_elbow_pitch").axis = [-1.0, 0.0, 0.0]


def split(body: str, joints: tuple[str, ...], offsets_m: tuple[tuple[float, ...], ...]
          ) -> SpecEdit:
    """Move a body's first joints into a chain of new bodies above it, one joint each; the
    body keeps the rest. ``offsets_m``: each new body's position in its parent, then the
    body's own in the last new one (the first offset is added to the body's position)."""
    def edit(spec: mujoco.MjSpec) -> None:
        old = spec.body(body)
        parent = old.parent
        pos = np.array(old.pos)
        cur = parent
        for k, jname in enumerate(joints):
            j = spec.joint(jname)
            axis, damping, armature, fl = (np.array(j.axis), float(j.damping[0]),
                                           float(j.armature), float(j.frictionloss))
            spec.delete(j)
            link = cur.add_body(name=f"{jname}_link",
                                pos=(pos if k == 0 else np.zeros(3)) + np.array(offsets_m[k]))
            link.explicitinertial = True
            link.mass = 1e-4
            link.inertia = [1e-8, 1e-8, 1e-8]
            nj = link.add_joint(name=jname, axis=axis)
            nj.damping = [damping] * len(nj.damping)
            nj.armature = armature
            nj.frictionloss = fl
            cur = link
        frame = cur.add_frame()
        new = frame.attach_body(old, "tmp_", "")
        spec.delete(old)
        for kind in (mujoco.mjtObj.mjOBJ_BODY, mujoco.mjtObj.mjOBJ_JOINT,
                     mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_SITE):
            for el in new.find_all(kind):
                el.name = el.name.removeprefix("tmp_")
        new.name = body
        new.pos = list(offsets_m[len(joints)])
        names = {a.name for a in spec.actuators}
        for a in list(spec.actuators):
            if a.name.startswith("tmp_"):
                if a.name.removeprefix("tmp_") in names:
                    spec.delete(a)
                else:
                    a.name = a.name.removeprefix("tmp_")
                    a.target = a.target.removeprefix("tmp_")
    return edit


ZERO = (0.0, 0.0, 0.0)
HIPS_3 = [split(f"{s}_thigh", (f"{s}_hip_yaw", f"{s}_hip_roll"), (ZERO, ZERO, ZERO))
          for s in "lr"]
#: hips as three bodies whose roll axis sits 1 cm below the yaw axis (no common centre)
HIPS_3_OFFSET = [split(f"{s}_thigh", (f"{s}_hip_yaw", f"{s}_hip_roll"),
                       (ZERO, (0.0, 0.0, -0.01), ZERO)) for s in "lr"]
ANKLES_2 = [split(f"{s}_foot", (f"{s}_ankle_pitch",), (ZERO, ZERO)) for s in "lr"]


@pytest.fixture(scope="module")
def small() -> BodyShapeSolver:
    return BodyShapeSolver("aer_small20")


@pytest.fixture(scope="module")
def small_sideways() -> BodyShapeSolver:
    return BodyShapeSolver(variant("aer_small20", sideways_elbows))


# ---------------------------------------------------------------------------------------
# the model read as it is
# ---------------------------------------------------------------------------------------


def test_the_variants_are_read_from_the_model() -> None:
    b = shape_body(variant("aer_small20", sideways_elbows, *HIPS_3, *ANKLES_2))
    assert np.allclose(b.arms["l"].elbow_axis, [1, 0, 0])
    assert np.allclose(b.arms["r"].elbow_axis, [-1, 0, 0])
    ref = shape_body("aer_small20")
    for s in "lr":
        leg, leg0 = b.legs[s], ref.legs[s]
        # three hip bodies and two ankle bodies: the same leg, still in closed form
        assert leg.analytic
        assert b.model.body(leg.foot_body).name == f"{s}_foot"
        assert np.allclose(leg.hip_offset_m, leg0.hip_offset_m)
        assert leg.ankle_hip_distance(0.7) == pytest.approx(leg0.ankle_hip_distance(0.7))
    off = shape_body(variant("aer_small20", *HIPS_3_OFFSET))
    assert not off.legs["l"].analytic and not off.legs["r"].analytic


@pytest.mark.parametrize("robot", ["aer_humanoid", "aer_small20"])
def test_the_numerical_leg_agrees_with_the_closed_form(robot: str) -> None:
    b = shape_body(robot)
    rng = np.random.default_rng(1)
    for _ in range(10):
        pp = b.stand_pelvis_pos + rng.normal(0, 0.015, 3) - [0, 0, 0.03]
        pr = rz(rng.normal(0, 0.2)) @ ry(rng.normal(0, 0.2)) @ rx(rng.normal(0, 0.1))
        for s, leg in b.legs.items():
            closed, err0 = leg_ik(leg, pp, pr, *b.stand_feet[s])
            numeric, err = leg_ik(leg, pp, pr, *b.stand_feet[s], body=b, numeric=True)
            assert err == err0 == 0.0
            assert np.allclose(closed, numeric, atol=1e-7)


def test_legs_without_a_hip_centre_are_solved_exactly() -> None:
    b = shape_body(variant("aer_small20", *HIPS_3_OFFSET))
    rng = np.random.default_rng(1)
    q = np.zeros(b.n_dofs)
    for _ in range(10):
        pp = b.stand_pelvis_pos + rng.normal(0, 0.01, 3) - [0, 0, 0.03]
        pr = rz(rng.normal(0, 0.15)) @ ry(rng.normal(0, 0.15)) @ rx(rng.normal(0, 0.08))
        for s, leg in b.legs.items():
            angles, err = leg_ik(leg, pp, pr, *b.stand_feet[s], body=b)
            assert err == 0.0
            q[list(leg.joints)] = angles
        b.set_pose(q, pp, pr)
        for s, (p, r) in b.stand_feet.items():
            leg = b.legs[s]
            assert float(np.linalg.norm(b.body_pos(leg.foot_body) - p)) < 1e-8
            assert float(np.abs(b.body_rot(leg.foot_body) - r).max()) < 1e-8


@pytest.mark.parametrize("edits", [HIPS_3, HIPS_3_OFFSET, ANKLES_2],
                         ids=["hips-3-bodies", "hips-3-bodies-offset", "ankles-2-bodies"])
def test_sketch_postures_balance_on_leg_variants(edits: list[SpecEdit],
                                                 small: BodyShapeSolver) -> None:
    from aer_robot.posture import load_posture
    from aer_robot.properties.shape import posture_values
    from aer_robot.scene import configs_dir

    solver = BodyShapeSolver(variant("aer_small20", *edits))
    b = solver.body
    for f in ("oldMan.shp", "energetic.shp", "dejected.shp"):
        vals = dict(posture_values(dict(load_posture(configs_dir() / "postures" / f).values)))
        sol = solver.solve(ShapeSpec(default=vals))
        ref = small.solve(ShapeSpec(default=vals))
        assert sol.feet_moved_m < 1e-4, f
        assert sol.com_margin_m > 0.0, f
        assert float(np.linalg.norm(sol.com_m[:2] - sol.com_target_xy)) < 1e-3, f
        if edits is not HIPS_3_OFFSET:  # the same leg: the same posture
            assert np.allclose(sol.q_rad, ref.q_rad, atol=1e-4), f
        for s in "lr":  # the knee bends as asked
            assert sol.q_rad[b.legs[s].joints[3]] == pytest.approx(
                ref.q_rad[small.body.legs[s].joints[3]], abs=1e-6)


# ---------------------------------------------------------------------------------------
# arms: a sideways elbow
# ---------------------------------------------------------------------------------------


def _keen_errors(solver: BodyShapeSolver) -> dict[str, float]:
    out = {}
    for title, p in grid_targets(solver):
        sol = solver.solve_shape_set("keen_reach", 0.7, p, label=title)
        # measured again on the returned pose, not the solver's own number
        b = solver.body
        b.data.qpos[:] = sol.qpos
        mujoco.mj_kinematics(b.model, b.data)
        out[title] = float(np.linalg.norm(b.wrist_pos(b.arms["r"]) - p))
    return out


def test_keen_reach_reaches_with_a_sideways_elbow_as_on_aer_small20(
        small: BodyShapeSolver, small_sideways: BodyShapeSolver) -> None:
    ref = _keen_errors(small)
    side = _keen_errors(small_sideways)
    # aer_small20's two-joint shoulder leaves some of Fig 5.6's grid out of reach (its
    # shoulder roll range); every target it reaches, the sideways elbow reaches too
    reached = [t for t, e in ref.items() if e < REACH_TOL_M]
    assert len(reached) >= 5
    for t in reached:
        assert side[t] < REACH_TOL_M, (t, side[t], ref[t])


def test_keen_reach_scene_reaches_the_cup_with_a_sideways_elbow(
        small: BodyShapeSolver, small_sideways: BodyShapeSolver) -> None:
    """configs/scenes/reach_keen.scene's cup (placed for aer_humanoid), scaled to the small
    robot about its support centre and hip height and brought into the keen reach's working
    range (within 0.35 of the height): the keen reach touches it with the sideways elbow as
    on aer_small20, or closer."""
    inputs = load_scene("reach_keen")
    cup = np.array(inputs.world["cup"], dtype=np.float64)
    big = shape_body("aer_humanoid")
    k = small.body.height_m / big.height_m
    c_big = BodyShapeSolver("aer_humanoid", max_iterations=1).centre_xy
    target = np.array([*(small.centre_xy + k * (cup[:2] - c_big)),
                       small.body.stand_pelvis_pos[2] + k * (cup[2] - big.stand_pelvis_pos[2])])
    off = target[:2] - small.centre_xy
    target[:2] = small.centre_xy + off * min(1.0, 0.35 * small.body.height_m
                                             / float(np.linalg.norm(off)))
    errs = [solver.solve_shape_set("keen_reach", 0.7, target, label="cup").reach_error_m["r"]
            for solver in (small, small_sideways)]
    # (aer_small20's own two-joint shoulder stops short of this one, as of several grid
    # targets: the sideways elbow must do at least as well)
    assert errs[1] <= max(errs[0], REACH_TOL_M), errs


def test_the_elbow_solution_bends_about_the_models_axis(small_sideways: BodyShapeSolver
                                                        ) -> None:
    b = small_sideways.body
    q = np.zeros(b.n_dofs)
    b.set_pose(q, b.stand_pelvis_pos, b.stand_pelvis_rot)
    for side in "lr":
        arm = b.arms[side]
        s = b.shoulder_pos(arm)
        out = 1.0 if side == "l" else -1.0
        for t in (s + np.array([0.1, 0.0, -0.08]), s + np.array([0.05, 0.03 * out, -0.12])):
            res = solve_arm(b, arm, target=t, length_frac=1.0, angle_rad=0.0, vertical=False)
            assert res.reach_short_m == 0.0
            for j, v in res.angles.items():
                q[j] = v
            b.set_pose(q, b.stand_pelvis_pos, b.stand_pelvis_rot)
            assert float(np.linalg.norm(b.wrist_pos(arm) - t)) < 1e-6


class _Recording(BodyShapeSolver):
    """The body shape solver, keeping every pose it solves (to measure them afterwards)."""

    def __init__(self, robot: RobotModel, **kw: object) -> None:
        super().__init__(robot, **kw)  # type: ignore[arg-type]
        self.solved: list[tuple[ShapeSpec, PoseSolution]] = []

    def solve(self, spec: ShapeSpec, *, label: str = "") -> PoseSolution:
        sol = super().solve(spec, label=label)
        self.solved.append((spec, sol))
        return sol


def _arm_clearance_m(b: ShapeBody, qpos: np.ndarray, sides: list[str]) -> float:
    """Smallest distance between the forearm's (and hand's) colliding geoms of these arms and
    the trunk's and legs' (m, negative: penetration)."""
    m = b.model
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    arms = [b.arms[s] for s in sides]
    arm_bodies = {a.forearm_body for a in arms} | {a.wrist_body for a in arms
                                                   if a.wrist_body >= 0}
    legs = {b.root_body}
    for leg in b.legs.values():
        for j in leg.joints:
            legs.add(int(m.jnt_bodyid[b.robot.joint_ids[j]]))
    def colliding(bodies: set[int]) -> list[int]:
        return [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in bodies
                and int(m.geom_contype[g]) | int(m.geom_conaffinity[g])]
    best = np.inf
    fromto = np.zeros(6)
    for g1 in colliding(arm_bodies):
        for g2 in colliding(legs):
            best = min(best, float(mujoco.mj_geomDistance(m, d, g1, g2, 0.2, fromto)))
    return float(best)


@pytest.mark.parametrize("sketch", ["old_man", "energetic", "dejected"])
def test_forearms_stay_off_the_body_in_the_greeting(sketch: str) -> None:
    """The greeting's postures (its sketch's default posture on every pose) on the sideways
    elbow: the arms the solver poses (not those an action sets joint by joint) keep their
    forearms and hands off the trunk and the thighs."""
    inputs = load_scene("greeting", robot="aer_small20", sketches=[sketch])
    solver = _Recording(variant("aer_small20", sideways_elbows), script=inputs.script)
    Planner(solver=solver).plan(inputs)
    b = solver.body
    checked = 0
    for spec, sol in solver.solved:
        names = b.skeleton.dof_names
        sides = [s for s, a in b.arms.items()
                 if not any(names[j] in spec.fixed for j in (*a.shoulder, a.elbow))]
        if sides:
            checked += 1
            clearance = _arm_clearance_m(b, sol.qpos, sides)
            assert clearance > 0.003, (sol.label, sides, clearance)
    assert checked >= 5


def test_hanging_arms_bend_forward_with_a_shoulder_yaw() -> None:
    """A three-joint shoulder turns a sideways elbow so that the forearm bends forward, as
    the closed form did for a forward elbow."""
    b = shape_body(variant("aer_humanoid", sideways_elbows))
    q = np.zeros(b.n_dofs)
    b.set_pose(q, b.stand_pelvis_pos, b.stand_pelvis_rot)
    for side in "lr":
        arm = b.arms[side]
        res = solve_arm(b, arm, target=None, length_frac=0.8, angle_rad=0.0, vertical=False)
        for j, v in res.angles.items():
            q[j] = v
        b.set_pose(q, b.stand_pelvis_pos, b.stand_pelvis_rot)
        elbow = b.body_pos(arm.forearm_body)
        wrist = b.wrist_pos(arm)
        up = elbow - b.shoulder_pos(arm)
        assert up[2] / np.linalg.norm(up) < -0.999          # the upper arm hangs
        fore = (wrist - elbow) / np.linalg.norm(wrist - elbow)
        assert fore[0] > 0.5                                  # the forearm goes forward
        assert abs(fore[1]) < 1e-6
        d = float(np.linalg.norm(wrist - b.shoulder_pos(arm)))
        assert d == pytest.approx(0.8 * arm.reach_m, abs=1e-6)


# ---------------------------------------------------------------------------------------
# what a model must have
# ---------------------------------------------------------------------------------------


def test_a_missing_foot_site_is_named() -> None:
    def drop(spec: mujoco.MjSpec) -> None:
        spec.delete(spec.site("l_foot"))
    with pytest.raises(SimError, match="'l_foot'"):
        shape_body(variant("aer_small20", drop))


def _cut_joint(tmp_path: Path, joint: str) -> RobotModel:
    """aer_small20 without one joint (its config block, actuator and joint)."""
    rm = load_robot_model("aer_small20")
    text = rm.config_path.read_text()
    start = text.index(f'name = "{joint}"')
    block_start = text.rindex("[[joint]]", 0, start)
    block_end = text.find("[[joint]]", start)
    (tmp_path / "cut.toml").write_text(text[:block_start] + text[block_end:])
    spec = mujoco.MjSpec.from_file(str(rm.mjcf_path))
    spec.delete(spec.actuator(joint))
    spec.delete(spec.joint(joint))
    for key in list(spec.keys):
        spec.delete(key)
    (tmp_path / rm.mjcf_path.name).write_text(spec.to_xml())
    return load_robot_model(tmp_path / "cut.toml", mjcf_dir=tmp_path)


def test_a_missing_leg_role_is_named(tmp_path: Path) -> None:
    """A robot whose left leg lacks its ankle pitch: the error names exactly that DOF."""
    with pytest.raises(SimError, match=r"lacks \['l_ankle_pitch'\]"):
        shape_body(_cut_joint(tmp_path, "l_ankle_pitch"))


def test_a_leg_without_ankle_roll_is_solved_with_its_dofs(tmp_path: Path) -> None:
    """Poppy's ankles pitch only: a leg without its ankle roll is solved numerically with
    the DOFs present (the missing one held at zero), and a foot pose it can reach (one of
    its own forward kinematics) is found again."""
    b = shape_body(_cut_joint(tmp_path, "l_ankle_roll"))
    leg, other = b.legs["l"], b.legs["r"]
    assert leg.roles == (0, 1, 2, 3, 4) and other.roles == (0, 1, 2, 3, 4, 5)
    assert not leg.analytic and len(leg.joints) == 5
    assert leg.knee_dof == b.index["l_knee_pitch"]
    q = np.zeros(b.n_dofs)
    for name, v in (("l_hip_roll", 0.05), ("l_hip_pitch", -0.3), ("l_knee_pitch", 0.6),
                    ("l_ankle_pitch", -0.3)):
        q[b.index[name]] = v
    b.set_pose(q, b.stand_pelvis_pos, b.stand_pelvis_rot)
    foot_pos = b.body_pos(leg.foot_body).copy()
    foot_rot = np.array(b.data.xmat[leg.foot_body]).reshape(3, 3)
    angles, err = leg_ik(leg, np.array(b.stand_pelvis_pos), np.array(b.stand_pelvis_rot),
                         foot_pos, foot_rot, body=b)
    assert err == 0.0 and len(angles) == 6 and angles[5] == 0.0
    for name, k in (("l_hip_roll", 1), ("l_hip_pitch", 2), ("l_knee_pitch", 3),
                    ("l_ankle_pitch", 4)):
        assert angles[k] == pytest.approx(q[b.index[name]], abs=1e-4), name


# ---------------------------------------------------------------------------------------
# gaze
# ---------------------------------------------------------------------------------------


def test_gaze_aims_the_line_of_sight_with_a_tilted_nod_axis() -> None:
    from aer_robot.sim.shape.arms import head_joints, solve_gaze

    def tilt(spec: mujoco.MjSpec) -> None:
        a = np.array([0.3, 1.0, 0.2])
        spec.joint("head_pitch").axis = a / np.linalg.norm(a)

    b = shape_body(variant("aer_small20", tilt))
    hj = head_joints(b)
    assert hj is not None
    for target in (np.array([0.5, 0.3, 0.4]), np.array([0.6, -0.2, 0.2])):
        q = np.zeros(b.n_dofs)
        solve_gaze(b, hj, q, target, 1.0, b.stand_pelvis_pos, b.stand_pelvis_rot)
        b.set_pose(q, b.stand_pelvis_pos, b.stand_pelvis_rot)
        eye = np.array(b.data.site_xpos[b.gaze_site])
        sight = np.array(b.data.site_xmat[b.gaze_site]).reshape(3, 3)[:, 0]
        to_t = (target - eye) / np.linalg.norm(target - eye)
        assert float(sight @ to_t) > np.cos(np.radians(1.0))
    # the shipped necks keep the closed form; this one is aimed numerically
    assert not hj.analytic
    assert all(head_joints(shape_body(r)).analytic  # type: ignore[union-attr]
               for r in ("aer_humanoid", "aer_small20"))
