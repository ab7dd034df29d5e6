"""The clearance filter's one-track column (thesis 5.4.4, 7.2): bit-identical to sampling the
whole plan, before and after an element's value moves, and ``None`` where moves overlap."""

from __future__ import annotations

import numpy as np
import pytest

from aer_robot.brep import BRep
from aer_robot.planning import plan_scene
from aer_robot.sim.shape.clearance import CHECK_STEP_S
from aer_robot.sim.shape.track_column import TrackColumns, track_values


@pytest.fixture(scope="module")
def greeting() -> BRep:
    return plan_scene("greeting", ["old_man"], [], "aer_humanoid")


def _filter_times(brep: BRep) -> np.ndarray:
    ends = {e.start_s + e.duration_s for tr in brep.tracks.values() for e in tr}
    grid = {float(x) for x in np.arange(0.0, brep.duration_s, CHECK_STEP_S)}
    return np.array(sorted(ends | grid)) + 1e-6


def _assert_columns_equal(brep: BRep, times: np.ndarray) -> None:
    rows = brep.sample(times)
    for k, name in enumerate(rows.tracks):
        column = track_values(brep, name, times)
        assert column is not None, name
        assert column.tobytes() == np.ascontiguousarray(rows.value[:, k]).tobytes(), name


def test_every_track_column_is_the_sampled_plans(greeting: BRep) -> None:
    # the plan has offsets (old_man's tremor) and moves on many curves
    assert any(e.offsets for tr in greeting.tracks.values() for e in tr)
    _assert_columns_equal(greeting, _filter_times(greeting))
    _assert_columns_equal(greeting, np.arange(0.0, greeting.duration_s + 0.5, 1e-3))


def _column(brep: BRep, track: str, times: np.ndarray) -> bytes:
    k = brep.sample(times).tracks.index(track)
    return np.ascontiguousarray(brep.sample(times).value[:, k]).tobytes()


def test_moved_values_show_in_their_columns_as_in_a_resampled_plan(greeting: BRep) -> None:
    """One TrackColumns over a series of moved values (a moving element, the ones after it,
    an element with offsets): each column as the whole plan sampled again."""
    times = _filter_times(greeting)
    columns = TrackColumns(greeting, times)
    valued = [(n, e) for n in greeting.skeleton.dof_names for e in greeting.tracks[n]
              if e.value is not None and e.duration_s > 0]
    with_offsets = [(n, e) for n, e in valued if e.offsets]
    assert with_offsets
    picks = [valued[3], valued[4], valued[len(valued) // 2], with_offsets[0], valued[3]]
    saved = [(e, e.value) for _, e in picks]
    try:
        for step, (track, e) in enumerate(picks):
            before = columns.values(track)
            assert before is not None and before.tobytes() == _column(greeting, track, times)
            e.value = float(e.value) + 0.05 * (step + 1)  # type: ignore[arg-type]
            greeting.touched()
            after = columns.values(track)
            assert after is not None and after.tobytes() == _column(greeting, track, times)
            assert not np.array_equal(after, before)
    finally:
        for e, v in reversed(saved):
            e.value = v
        greeting.touched()


def test_overlapping_moves_leave_it_to_the_sampler(greeting: BRep) -> None:
    times = _filter_times(greeting)
    track = next(n for n in greeting.skeleton.dof_names
                 if sum(e.duration_s > 0 for e in greeting.tracks[n]) >= 2)
    first, second = [e for e in greeting.tracks[track]][:2]
    old = first.duration_s
    try:
        # the first move now runs past the second's start
        first.duration_s = second.start_s - first.start_s + 0.5
        assert track_values(greeting, track, times) is None
    finally:
        first.duration_s = old
        greeting.touched()


def test_clears_is_a_zero_penalty_over_random_arm_poses() -> None:
    """``Clearance.clears`` (stopping at the first pair within its clearance) answers as the
    summed penalty does, on arm poses that often bring the arm into the body."""
    from aer_robot.sim.shape.clearance import Clearance
    from aer_robot.sim.shape.solver import BodyShapeSolver

    body = BodyShapeSolver("aer_humanoid").body
    clear = Clearance(body.model)
    rng = np.random.default_rng(16)
    names = body.skeleton.dof_names
    seen = {True: 0, False: 0}
    for side, arm in sorted(body.arms.items()):
        pairs = clear.limb_pairs(arm.upper_body)
        assert pairs, side
        for _ in range(150):
            q = np.zeros(body.n_dofs)
            for j in (*arm.shoulder, arm.elbow):
                q[int(j)] = rng.uniform(*body.skeleton.limits(names[int(j)]))
            body.set_pose(q)
            want = clear.penalty(body.data, pairs) <= 0.0
            assert clear.clears(body.data, pairs) == want
            seen[want] += 1
    assert seen[True] > 10 and seen[False] > 10, seen
