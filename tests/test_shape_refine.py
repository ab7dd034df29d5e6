"""Exploration to refinement (thesis 5.5.1, 5.8.1, 9): a shape set's solved low-level vector
as posture-file text that loads back into the low-level interface and gives the same pose;
the shipped sketches' posture files (Tables 9.2, 9.4, 9.6) solve."""

from __future__ import annotations

import numpy as np
import pytest

from aer_robot.formats.posture import parse_posture
from aer_robot.posture import fold_posture, load_posture
from aer_robot.properties.shape import posture_values
from aer_robot.scene import configs_dir
from aer_robot.sim.shape.refine import posture_text
from aer_robot.sim.shape.solver import BodyShapeSolver, ShapeSpec


@pytest.fixture(scope="module")
def solver() -> BodyShapeSolver:
    return BodyShapeSolver("aer_humanoid")


def _load(text: str) -> dict[str, float | str | bool]:
    return dict(posture_values(dict(fold_posture(parse_posture(text, "<aer shape>"),
                                                 "<aer shape>").values)))


def test_posture_set_round_trips_through_posture_text(solver: BodyShapeSolver) -> None:
    text = posture_text("alberts", 0.8, solver=solver)
    assert "SagClass LargeC" in text and "ArmsVertical true" in text
    values = _load(text)
    direct = solver.solve_shape_set("alberts", 0.8)
    again = solver.solve(ShapeSpec(values=values))
    assert np.max(np.abs(direct.q_rad - again.q_rad)) < 1e-3


def test_reach_set_text_keeps_the_solved_torso(solver: BodyShapeSolver) -> None:
    target = (0.2, -0.1, 0.42)
    text = posture_text("keen_reach", 0.7, target, solver=solver)
    assert "# reach target [0.2, -0.1, 0.42]" in text
    reach = solver.solve_shape_set("keen_reach", 0.7, target)
    refined = solver.solve(ShapeSpec(values=_load(text)))
    b = solver.body
    # spine and collars: exactly the solved amplitudes (the optimiser's result, not the
    # set's desired values); the arm is now free (the posture file has no wrist target)
    for name in ("abdomen_pitch", "chest_pitch", "abdomen_yaw", "l_collar_yaw",
                 "r_collar_roll"):
        i = b.index[name]
        assert refined.q_rad[i] == pytest.approx(reach.q_rad[i], abs=2e-3), name


@pytest.mark.parametrize("name", ["oldMan.shp", "energetic.shp", "dejected.shp"])
def test_sketch_postures_solve_balanced(solver: BodyShapeSolver, name: str) -> None:
    values = dict(posture_values(dict(load_posture(configs_dir() / "postures" / name).values)))
    sol = solver.solve(ShapeSpec(default=values))
    assert not sol.warnings
    assert sol.com_margin_m > 0.02 and sol.feet_moved_m < 1e-6
    b = solver.body
    if name == "oldMan.shp":
        assert sol.q_rad[b.index["chest_pitch"]] == pytest.approx(0.3 * 1.6)
        assert sol.q_rad[b.legs["l"].joints[3]] == pytest.approx(0.5)
    if name == "dejected.shp":
        assert sol.q_rad[b.index["abdomen_roll"]] == pytest.approx(0.15 * 0.4)


def test_small20_solves_with_its_pelvis_standing_in_for_the_spine() -> None:
    s = BodyShapeSolver("aer_small20")
    sol = s.solve_shape_set("alberts", 1.0)
    assert not sol.warnings
    b = s.body
    # Large C's abdomen and chest weights tilt the trunk (the pelvis) forward
    b.set_pose(sol.q_rad, *_pelvis(sol.qpos, b.free_adr))
    trunk = b.body_rot(b.root_body)
    assert trunk[0, 2] > 0.2  # the trunk's up axis leans forward
    tgt = np.array([0.16, -0.08, 0.3])
    reach = s.solve_shape_set("reach", 0.5, tgt)
    assert reach.reach_error_m["r"] < 0.01


def _pelvis(qpos: np.ndarray, adr: int) -> tuple[np.ndarray, np.ndarray]:
    import mujoco

    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, qpos[adr + 3:adr + 7])
    return qpos[adr:adr + 3], rot.reshape(3, 3)
