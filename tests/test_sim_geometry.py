"""Support-polygon geometry of the balance check (thesis 7.5.1): convex hull and margin."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from aer_robot.sim.contacts import convex_hull_2d
from aer_robot.sim.validate import support_margin

points = arrays(np.float64, st.tuples(st.integers(3, 20), st.just(2)),
                elements=st.floats(-0.2, 0.2, allow_nan=False).map(lambda x: round(x, 4)))


@settings(max_examples=150, deadline=None)
@given(pts=points)
def test_hull_contains_every_point_and_is_counter_clockwise(pts: np.ndarray) -> None:
    hull = convex_hull_2d(pts)
    if len(hull) < 3:
        return  # collinear input
    a, b = hull, np.roll(hull, -1, axis=0)
    area2 = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    assert area2 > 0
    for p in pts:
        assert support_margin(p, hull) >= -1e-9


def test_margin_of_a_square() -> None:
    square = convex_hull_2d(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], float))
    assert len(square) == 4
    assert support_margin(np.array([0.5, 0.5]), square) == pytest.approx(0.5)
    assert support_margin(np.array([0.9, 0.5]), square) == pytest.approx(0.1)
    assert support_margin(np.array([1.5, 0.5]), square) == pytest.approx(-0.5)
    assert support_margin(np.array([2.0, 2.0]), square) == pytest.approx(-np.sqrt(2))
    assert support_margin(np.array([0.0, 0.0]), np.zeros((0, 2))) == -np.inf
    assert support_margin(np.array([0.0, 1.0]), np.array([[0.0, 0.0], [2.0, 0.0]])) == \
        pytest.approx(-1.0)
