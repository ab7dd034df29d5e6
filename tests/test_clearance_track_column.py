"""The clearance filter's one-track column (thesis 5.4.4, 7.2): bit-identical to sampling the
whole plan, before and after an element's value moves, and ``None`` where moves overlap."""

from __future__ import annotations

import numpy as np
import pytest

from aer_robot.brep import BRep
from aer_robot.planning import plan_scene
from aer_robot.sim.shape.clearance import CHECK_STEP_S
from aer_robot.sim.shape.track_column import track_values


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


def test_a_moved_value_shows_in_its_column_as_in_a_resampled_plan(greeting: BRep) -> None:
    times = _filter_times(greeting)
    track = next(n for n in greeting.skeleton.dof_names
                 if sum(e.value is not None and e.duration_s > 0
                        for e in greeting.tracks[n]) >= 2)
    e = next(e for e in greeting.tracks[track] if e.value is not None and e.duration_s > 0)
    before = track_values(greeting, track, times)
    old = e.value
    try:
        e.value = float(old) + 0.1  # type: ignore[arg-type]
        greeting.touched()
        after = track_values(greeting, track, times)
        k = greeting.sample(times).tracks.index(track)
        assert after is not None and before is not None
        assert after.tobytes() == np.ascontiguousarray(
            greeting.sample(times).value[:, k]).tobytes()
        assert not np.array_equal(after, before)
    finally:
        e.value = old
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
