"""The aesthetic effects of tension control (thesis 6.3) in dynamic rehearsal.

Envelope warping by tension changes (6.3.1), end effects of a loose arm (6.3.3) and
the reaction of loose and tense characters to the same shove (6.3.4).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from aer_robot.brep import BRep, TransitionElement
from aer_robot.labels import Label
from aer_robot.sim.models import RobotModel
from aer_robot.sim.rehearsal import Rehearsal
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.testbench import Move, limb_plan, limb_robot
from aer_robot.skeleton import load_skeleton


@pytest.fixture(scope="module")
def weightless_limb(tmp_path_factory: pytest.TempPathFactory) -> RobotModel:
    return limb_robot(tmp_path_factory.mktemp("limb_g0"), zero="horizontal", gravity=False)


@pytest.fixture(scope="module")
def hanging_limb(tmp_path_factory: pytest.TempPathFactory) -> RobotModel:
    return limb_robot(tmp_path_factory.mktemp("limb_down"), zero="down")


def _move(limb: RobotModel, t0: float, t1: float, actuator: str = "antagonistic") -> list[float]:
    """Angle at 25, 50, 75 % of a 1 s linear move 0 -> 1 rad with tension t0 -> t1."""
    plan = limb_plan(limb, [Move(0.0, 0.01, 0.0, t0, t0, hold_s=0.5),
                            Move(0.51, 1.0, 1.0, t0, t1, hold_s=0.3)])
    r = rehearse(plan, limb, "dynamic", actuator=actuator, settle_s=0.0)
    return [float(r.q_rad[np.searchsorted(r.t_s, 0.51 + x), 0]) for x in (0.25, 0.5, 0.75)]


def test_tension_decrease_starts_slow_and_ends_fast(weightless_limb: RobotModel) -> None:
    """6.3.1: with a linear transition function, tension 400 -> 100 lags the constant-tension
    motion (starts slow, accelerates at the end), 100 -> 400 leads it (fast start, eases in);
    interpolating in PD space does not warp (eq 6.34 is linear in u when F = 0)."""
    decrease = _move(weightless_limb, 400.0, 100.0)
    constant = _move(weightless_limb, 100.0, 100.0)
    increase = _move(weightless_limb, 100.0, 400.0)
    for k in range(3):
        assert decrease[k] < constant[k] - 0.08 < increase[k] - 0.16
    assert decrease[1] < 0.25 and increase[1] > 0.6
    # the decrease covers most of its distance in the last quarter
    assert 1.0 - decrease[2] > decrease[1]
    pd = _move(weightless_limb, 400.0, 100.0, actuator="pd")
    assert pd == pytest.approx(constant, abs=0.03)


def _sway(limb: RobotModel, t0: float, t1: float) -> tuple[int, float]:
    """Bring the hanging limb from horizontal to the side; zero crossings afterwards and the
    overshoot (rad) past the side."""
    plan = limb_plan(limb, [Move(0.0, 0.01, -np.pi / 2, t0, t0, hold_s=1.0),
                            Move(1.01, 0.6, 0.0, t0, t1, hold_s=3.0)])
    r = rehearse(plan, limb, "dynamic", settle_s=0.0)
    after = r.q_rad[r.t_s >= 1.61, 0]
    return int(np.count_nonzero(np.diff(np.sign(after)) != 0)), float(after.max())


def test_loose_arm_overshoots_and_sways_tense_does_not(hanging_limb: RobotModel) -> None:
    """6.3.3: an arm brought to the side while its tension drops (200 -> 10) overshoots and
    swings; at high tension (400) it stops at the side. Damping is a tenth of tension."""
    crossings_loose, overshoot_loose = _sway(hanging_limb, 200.0, 10.0)
    crossings_tense, overshoot_tense = _sway(hanging_limb, 400.0, 400.0)
    assert crossings_loose >= 3
    assert overshoot_loose > 0.2
    assert crossings_tense == 0
    assert overshoot_tense < 0.01


def _torso_hold(tension: float, shove: dict[str, object]) -> BRep:
    sk = load_skeleton("aer_torso")
    plan = BRep(sk)
    for n in sk.dof_names:
        plan.add_transition_element(TransitionElement(
            track=n, label=Label("hold", dof=n), action_id=0, start_s=0.0, duration_s=0.1,
            hold_s=1.6, value=sk.dof(n).rest_rad, start_tension=tension, end_tension=tension))
    plan.meta["shoves"] = [shove]
    return plan


def _head_excursion_m(r: Rehearsal) -> float:
    m = r.model
    d = mujoco.MjData(m)
    site = m.site("head_gaze").id
    pos = []
    for qpos in r.frame_qpos:
        d.qpos[:] = qpos
        mujoco.mj_kinematics(m, d)
        pos.append(np.array(d.site_xpos[site]))
    arr = np.array(pos)
    return float(np.max(np.linalg.norm(arr - arr[0], axis=1)))


def test_same_shove_deflects_a_loose_character_several_times_more() -> None:
    """6.3.4 / Fig 6.20: the same 5 N sideways shove at the chest for 0.2 s moves the head
    of the loose torso (4 N.m/rad) several times further than of the tense one (30)."""
    shove = {"body": "torso", "force_n": [0.0, 5.0, 0.0], "start_s": 0.5, "duration_s": 0.2}
    loose = _head_excursion_m(rehearse(_torso_hold(4.0, shove), "aer_torso", "dynamic"))
    tense = _head_excursion_m(rehearse(_torso_hold(30.0, shove), "aer_torso", "dynamic"))
    assert loose > 3.0 * tense
    assert tense > 1e-3  # the tense character moves too, only less
