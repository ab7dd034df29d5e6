"""Transition curves (6.1): Hermite solve, presets, fold-back, offsets, fast path."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from aer_robot.curves import (
    PRESETS,
    CurveBank,
    Hermite2D,
    OffsetCurve,
    hermite_position,
    preset,
    solve_u,
)
from aer_robot.errors import CurveError

T = np.linspace(0.0, 1.0, 2001)


def _bisect_u(t: np.ndarray, t_r0: float, t_r1: float) -> np.ndarray:
    a, b, c = -2 + t_r0 + t_r1, 3 - 2 * t_r0 - t_r1, t_r0
    lo, hi = np.zeros_like(t), np.ones_like(t)
    for _ in range(80):
        m = 0.5 * (lo + hi)
        f = ((a * m + b) * m + c) * m - t
        lo, hi = np.where(f < 0, m, lo), np.where(f < 0, hi, m)
    return 0.5 * (lo + hi)


def _residual(t: np.ndarray, c: Hermite2D) -> np.ndarray:
    u = solve_u(t, c.t_r0, c.t_r1)
    a, b, cc = -2 + c.t_r0 + c.t_r1, 3 - 2 * c.t_r0 - c.t_r1, c.t_r0
    return np.abs(((a * u + b) * u + cc) * u - t)


def test_ease_in_out_is_smoothstep() -> None:
    # tangents 1 0 1 0: t = u, p = 3u^2 - 2u^3 (Fig 6.1)
    p = PRESETS["ease_in_out"].progress(T)
    assert np.allclose(p, 3 * T**2 - 2 * T**3, atol=1e-12)


def test_linear_preset_is_identity() -> None:
    assert np.allclose(PRESETS["linear"].progress(T), T, atol=1e-12)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_hit_endpoints_and_match_bisection(name: str) -> None:
    c = PRESETS[name]
    p = c.progress(T)
    assert p[0] == pytest.approx(0.0, abs=1e-12)
    assert p[-1] == pytest.approx(1.0, abs=1e-12)
    ref = hermite_position(_bisect_u(T, c.t_r0, c.t_r1), c.p_r0, c.p_r1)
    assert np.max(np.abs(p - ref)) < 1e-6  # bisection itself is limited where dt/du = 0
    assert np.max(_residual(T, c)) < 1e-12  # backward error of the analytic root


def test_affordance_shapes() -> None:
    t = np.array([0.2, 0.5, 0.8])
    assert np.all(PRESETS["anticipation"].progress([0.1, 0.2]) < 0)  # moves back first
    assert np.max(PRESETS["overshoot"].progress(T)) > 1.05  # goes past and returns
    ao = PRESETS["anticipation_overshoot"].progress(T)
    assert ao.min() < -0.05 and ao.max() > 1.05
    fast = PRESETS["fast_start"].progress(t)
    slow = PRESETS["fast_end"].progress(t)
    assert np.all(fast > t) and np.all(slow < t)


def test_degenerate_quadratic_and_linear_time_curves() -> None:
    # tR0 + tR1 = 2 makes the cubic term vanish (quadratic); 1, 1 makes t linear in u.
    q = Hermite2D(2, 0, 0, 0.5)  # a = 0, b = -1
    u = solve_u(T, 2, 0)
    assert np.allclose(((0 * u - 1) * u + 2) * u, T, atol=1e-12)
    assert q.progress([0.0, 1.0]).tolist() == pytest.approx([0.0, 1.0])
    assert np.allclose(solve_u(T, 1, 1), T)


def test_foldback_rejected_with_clear_error() -> None:
    with pytest.raises(CurveError, match="fold back"):
        Hermite2D(1.5, -2, 5, -2)  # the OCR's Fig 6.7 tangents
    with pytest.raises(CurveError, match="unknown transition preset"):
        preset("wobble")


@settings(max_examples=300, deadline=None)
@given(st.floats(-1, 4), st.floats(-4, 4), st.floats(-1, 4), st.floats(-4, 4))
def test_any_valid_tangents_solve_monotonically(a: float, b: float, c: float, d: float) -> None:
    try:
        curve = Hermite2D(a, b, c, d)
    except CurveError:
        return
    u = solve_u(T, curve.t_r0, curve.t_r1)
    assert np.all(np.diff(u) >= -1e-9)  # a function of t: u increases with t
    assert np.max(_residual(T, curve)) < 1e-11
    bank = CurveBank([curve.as_tuple()])
    assert np.max(np.abs(bank.progress(0, T) - curve.progress(T))) < 2e-7


def test_average_of_valid_curves_is_valid() -> None:
    avg = Hermite2D.average([PRESETS["ease_in_out"], PRESETS["linear"]])
    assert avg.as_tuple() == (0.5, 0.0, 0.5, 0.0)


def test_offset_curve_envelope_vanishes_at_boundaries() -> None:
    shake = OffsetCurve(0.017, 7.0)
    e = np.linspace(0, 2.0, 401)
    v = shake.evaluate(e, 2.0)
    assert abs(v[0]) < 1e-12 and abs(v[-1]) < 1e-12
    assert np.max(np.abs(v)) > 0.012
    # 7 Hz over 2 s: about 28 sign changes
    crossings = np.count_nonzero(np.diff(np.sign(v[1:-1])) != 0)
    assert 24 <= crossings <= 30
    with pytest.raises(CurveError):
        OffsetCurve(0.1, -1.0)
