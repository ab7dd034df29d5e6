"""The keen reach over Fig 5.6's grid and the working ranges of the reach sets (thesis 5.5.1,
Figs 5.6, 5.8, 5.9), solved on the real aer_humanoid MuJoCo model.

Inside a set's working range the wrist reaches its target within 1 cm, the feet stay where
they stood (< 1 mm) and the centre of mass projects inside the support polygon; a target
outside the range is reported, never silently posed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from aer_robot.sim.shape.figures import grid_targets
from aer_robot.sim.shape.shapesets import load_shape_set
from aer_robot.sim.shape.solver import BodyShapeSolver, PoseSolution


@pytest.fixture(scope="module")
def solver() -> BodyShapeSolver:
    return BodyShapeSolver("aer_humanoid")


def _check_pose(solver: BodyShapeSolver, sol: PoseSolution, target: np.ndarray) -> None:
    b = solver.body
    assert sol.reach_error_m["r"] < 0.01
    # the wrist point, measured again on the returned qpos (not the solver's own numbers)
    b.data.qpos[:] = sol.qpos
    import mujoco

    mujoco.mj_kinematics(b.model, b.data)
    assert float(np.linalg.norm(b.wrist_pos(b.arms["r"]) - target)) < 0.01
    for s, (p, r) in b.stand_feet.items():
        leg = b.legs[s]
        assert float(np.linalg.norm(b.body_pos(leg.foot_body) - p)) < 1e-3
        assert float(np.abs(b.body_rot(leg.foot_body) - r).max()) < 1e-3
    assert sol.com_margin_m > 0.0
    q = sol.q_rad
    assert np.all(q >= b.lower_rad - 1e-9) and np.all(q <= b.upper_rad + 1e-9)


def test_keen_reach_covers_fig_5_6_grid(solver: BodyShapeSolver) -> None:
    keen = load_shape_set("keen_reach")
    inside = 0
    for title, p in grid_targets(solver):
        sol = solver.solve_shape_set("keen_reach", 0.7, p, label=title)
        in_range = not keen.working_range.problems(solver.context(keen, 0.7, p))
        if in_range:
            inside += 1
            _check_pose(solver, sol, p)
            assert not sol.warnings, (title, sol.warnings)
        else:
            assert any("working range" in w for w in sol.warnings), title
        assert sol.iterations <= 15
    assert inside >= 14  # of the 15 targets of Fig 5.6, scaled to the robot


@pytest.mark.parametrize("name,intensity", [("keen_reach", 0.7), ("keen_reach_crouch", 0.7),
                                            ("beauty_line", 0.8), ("reach", 0.7),
                                            ("wary_reach", 0.8)])
def test_working_range_is_honest(solver: BodyShapeSolver, name: str, intensity: float) -> None:
    """Random targets (fixed seed): every one inside the set's range is reached properly."""
    sset = load_shape_set(name)
    h = solver.body.height_m
    c = solver.centre_xy
    rng = np.random.default_rng(7)
    tried = 0
    while tried < 6:
        th, hf, df = rng.uniform(-1.2, 1.2), rng.uniform(0.15, 0.9), rng.uniform(0.05, 0.5)
        p = np.array([c[0] + df * h * math.cos(th), c[1] + df * h * math.sin(th), hf * h])
        if sset.working_range.problems(solver.context(sset, intensity, p)):
            continue
        tried += 1
        _check_pose(solver, solver.solve_shape_set(name, intensity, p), p)


def test_targets_out_of_range_warn_and_are_not_silently_wrong(solver: BodyShapeSolver) -> None:
    far = np.array([0.9, -0.3, 0.3])
    sol = solver.solve_shape_set("keen_reach", 0.7, far)
    assert any("working range" in w for w in sol.warnings)
    assert any("cm from its target" in w for w in sol.warnings)
    assert sol.reach_error_m["r"] > 0.1
    assert sol.com_margin_m > 0  # still balanced while it strains toward it
    behind = np.array([-0.3, 0.1, 0.3])
    sol = solver.solve_shape_set("keen_reach", 0.7, behind)
    assert any("angle" in w for w in sol.warnings)


def test_low_target_crouch_variant_reaches_where_standing_cannot(solver: BodyShapeSolver
                                                                ) -> None:
    low = np.array([0.2, -0.1, 0.16])
    stand = solver.solve_shape_set("keen_reach", 0.7, low)
    crouch = solver.solve_shape_set("keen_reach_crouch", 0.7, low)
    assert any("working range" in w for w in stand.warnings)
    assert crouch.reach_error_m["r"] < 0.01 and not crouch.warnings
    b = solver.body
    knee = b.legs["r"].joints[3]
    assert crouch.q_rad[knee] > 0.6 > stand.q_rad[knee]


def test_thesis_frame_targets_scale_to_the_robot(solver: BodyShapeSolver) -> None:
    # the same physical target given in the thesis's frame and size, and in the robot's
    s = solver.body.height_m / 1.8
    thesis = (0.1, -0.3, 0.55)   # X left, Y up from the hips, Z forward (m of a 1.8 m human)
    robot = solver.target_to_world(
        __import__("aer_robot.properties.shape", fromlist=["ShapeSetCall"]).ShapeSetCall(
            "keen_reach", 0.7, thesis, frame="thesis"), {})
    assert robot is not None
    c = solver.centre_xy
    assert robot[0] == pytest.approx(c[0] + 0.55 * s)
    assert robot[1] == pytest.approx(c[1] + 0.1 * s)
    assert robot[2] == pytest.approx(solver.body.stand_pelvis_pos[2] - 0.3 * s)
