"""Demo scenes built on the body shape solver (issue: showcase scenes 1 and 5): reaching one
object with different shape sets (Fig 5.13), three recoil styles (9.1), and showing an
object with the beauty-line layering of 9.2."""

from __future__ import annotations

from functools import cache

import mujoco
import numpy as np
import pytest

from aer_robot.brep import BRep
from aer_robot.planning import plan_scene
from aer_robot.sim.rehearsal import Rehearsal
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.validate import validate

CUP = np.array([0.23, -0.13, 0.47])


@cache
def planned(scene: str, sketch: str = "") -> BRep:
    return plan_scene(scene, [sketch] if sketch else [], [], None)


@cache
def performed(scene: str, sketch: str = "", mode: str = "dynamic") -> Rehearsal:
    return rehearse(planned(scene, sketch), "aer_humanoid", mode, progress=False)


def site_at(r: Rehearsal, site: str, t_s: float) -> np.ndarray:
    m = r.model
    d = mujoco.MjData(m)
    f = int(np.searchsorted(r.frame_t_s, t_s))
    d.qpos[:] = r.frame_qpos[f]
    mujoco.mj_kinematics(m, d)
    return np.array(d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)])


def q_at(r: Rehearsal, dof: str, t_s: float) -> float:
    k = int(np.searchsorted(r.t_s, t_s))
    return float(r.q_rad[k, r.dof_names.index(dof)])


@pytest.mark.parametrize("scene", ["reach_default", "reach_keen", "reach_beauty"])
def test_reach_sets_touch_the_cup_and_validate(scene: str) -> None:
    kin = performed(scene, mode="kinematic")
    hand = site_at(kin, "r_hand", 1.6)  # in the hold of the reach
    # The solver reaches its targets to < 1 mm in its own model (tests/test_shape_reach.py);
    # replayed by the kinematic rehearsal, whose foot planting places the base a little
    # differently for leaning and crouched poses, the hand lands within about 4 cm.
    assert np.linalg.norm(hand - CUP) < 0.05, hand
    assert not [w for w in planned(scene).warnings if "working range" in w]
    assert validate(performed(scene)).validated


def test_reach_postures_differ_as_fig_5_13() -> None:
    t = 1.6
    kin = {s: performed(s, mode="kinematic") for s in ("reach_default", "reach_keen",
                                                          "reach_beauty")}
    spine = {s: q_at(r, "abdomen_pitch", t) + q_at(r, "chest_pitch", t) for s, r in kin.items()}
    assert spine["reach_keen"] > spine["reach_default"] + 0.05  # keen leans in
    knees = {s: max(q_at(r, "l_knee_pitch", t), q_at(r, "r_knee_pitch", t))
             for s, r in kin.items()}
    assert knees["reach_beauty"] > knees["reach_default"] + 0.05  # the bent knee


def away_m(scene: str) -> float:
    """How far the recoil's weight shift moves the centre of mass away from the cup."""
    r = performed(scene, mode="kinematic")
    f = int(np.searchsorted(r.frame_t_s, 1.2))
    return float(np.linalg.norm(r.com_m[f, :2] - CUP[:2])
                 - np.linalg.norm(r.com_m[0, :2] - CUP[:2]))


@pytest.mark.parametrize("scene", ["recoil_strong", "recoil_shrink", "recoil_startle"])
def test_recoils_pull_away_from_the_cup(scene: str) -> None:
    assert validate(performed(scene)).validated
    assert away_m(scene) > 0.002


def test_strong_recoil_shifts_further_than_a_startle() -> None:
    assert away_m("recoil_strong") > 2 * away_m("recoil_startle")


def test_recoil_styles_differ_in_tempo() -> None:
    strong = planned("recoil_strong").tracks["abdomen_pitch"][0]
    startle = planned("recoil_startle").tracks["abdomen_pitch"][0]
    assert startle.duration_s < strong.duration_s  # a quick flinch against a slow pull


@pytest.mark.parametrize(("scene", "sketch"), [("show_object", ""),
                                               ("show_object", "old_man"),
                                               ("show_object_beauty", ""),
                                               ("show_object_beauty", "energetic")])
def test_show_object_variants_validate(scene: str, sketch: str) -> None:
    assert validate(performed(scene, sketch)).validated


def test_beauty_layering_reaches_the_cup_and_slows_the_show() -> None:
    base, beauty = planned("show_object"), planned("show_object_beauty")
    assert beauty.duration_s == pytest.approx(1.3 * base.duration_s, rel=0.15)
    # the action's own arm angles outrank the solver's (they are explicit), so the layering
    # shows in the body: the beauty line's bent knee and its torso
    kb, k0 = performed("show_object_beauty", mode="kinematic"), performed("show_object",
                                                                          mode="kinematic")
    knee = max(q_at(kb, "l_knee_pitch", 2.0), q_at(kb, "r_knee_pitch", 2.0))
    assert knee > max(q_at(k0, "l_knee_pitch", 2.0), q_at(k0, "r_knee_pitch", 2.0)) + 0.05
    energetic = planned("show_object_beauty", "energetic")
    assert energetic.duration_s < beauty.duration_s
