"""The servo filter's re-prediction (issue 16.3; thesis 6.2.2, 7.4.3): a pass that reuses
the previous pass's steps ahead of the first changed input, and the poses it computed,
predicts bit for bit what a prediction from scratch does."""

from __future__ import annotations

import numpy as np

from aer_robot.planning import plan_scene
from aer_robot.sim.models import load_robot_model
from aer_robot.sim.shape.servo_plan import _first_change, _predict, predict_torques

ROBOT = "aer_humanoid"


def test_a_reused_prediction_is_the_fresh_one() -> None:
    b = plan_scene("wave_tension", ["energetic"], [], ROBOT)
    rm = load_robot_model(ROBOT)
    qpos_adr, dof_adr = np.asarray(rm.qpos_adr), np.asarray(rm.dof_adr)
    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
    before = _predict(b, rm.model, qpos_adr, dof_adr, 0.002, None, cache)
    # stretch a move in the plan's second half, as the filter does
    moves = [e for track in b.tracks.values() for e in track
             if e.value is not None and e.duration_s > 0.0
             and e.start_s > 0.5 * b.duration_s]
    assert moves
    e = min(moves, key=lambda x: x.start_s)
    old = e.duration_s
    b.shift_from(e.start_s + old, 0.5 * old)
    e.duration_s = 1.5 * old
    b.touched()
    reused = _predict(b, rm.model, qpos_adr, dof_adr, 0.002, before, cache)
    fresh = predict_torques(b, rm.model, qpos_adr, dof_adr)
    i0 = _first_change(reused.inputs, before.inputs)
    assert 0 < i0 < reused.pred.t_s.size  # a prefix was kept, the rest predicted again
    for field in ("t_s", "gravity_nm", "torque_nm", "speed_rad_s"):
        a, z = getattr(reused.pred, field), getattr(fresh, field)
        assert a.shape == z.shape
        assert np.array_equal(a.view(np.int64), z.view(np.int64)), field
    # the stretched move itself is predicted differently than before (the test has teeth)
    k = min(before.pred.t_s.size, reused.pred.t_s.size)
    assert not np.array_equal(reused.pred.torque_nm[:k], before.pred.torque_nm[:k])
