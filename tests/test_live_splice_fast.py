"""The splicer's fast paths give the results of the straightforward computation (issue 8).

Fast paths (aer_robot/live/splice.py, aer_robot/curves.py): the curve parameter of one time
in plain float arithmetic (``curves.solve_u_scalar`` for numpy's ``solve_u`` on a
one-element array), a matched start's joint-limit check decided from the progress's exact
range (``splice.within_limits``; sampling only near a limit), ``cut_track`` skipping tracks
where the cut changes nothing (``splice.cut_needed``), and the curve bank's time tables
shared between BRep compiles (``CurveBank.time_table``). Each is compared with the
straightforward computation: the functions one by one on sweeps and hypothesis cases, and
whole live sessions over the shipped library (cuts at many times, tensions, tempos, gaze,
hold, rest; the shape actions with the body shape solver) played once with the fast paths
and once with the straightforward ones; the BReps must agree to 1e-12 (they are in fact
bit-identical here). No timing is asserted.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from live_driver import CUP, DT, play

from aer_robot import curves
from aer_robot.curves import PRESETS, CurveBank, Hermite2D, solve_u, solve_u_scalar
from aer_robot.errors import CurveError
from aer_robot.live import splice
from aer_robot.live.planner import LivePlanner, PlannerOptions
from aer_robot.skeleton import Skeleton

TOL = 1e-12
GESTURES = ("wave", "beckon", "nod", "shrug", "twist", "bow", "greet_wave", "look_left",
            "dance_arms", "twist_cycle", "gesture_right", "lean_left")
SHAPES = ("reach_keen", "recoil_strong", "reach_beauty", "recoil_shrink", "reach_default")


# ---------------------------------------------------------------------------------------
# The straightforward computation
# ---------------------------------------------------------------------------------------


def _u_at_reference(curve: Hermite2D, tau: float) -> float:
    """splice.u_at as it was: numpy's vectorised root on a one-element array."""
    if tau <= 0.0:
        return 0.0
    if tau >= 1.0:
        return 1.0
    return float(solve_u(np.array([tau]), curve.t_r0, curve.t_r1)[0])


class _UncachedBank(CurveBank):
    """A curve bank that builds every time table afresh (no sharing between banks)."""

    def __init__(self, curves_: list[tuple[float, float, float, float]]) -> None:
        super().__init__(curves_, cache=False)


@contextmanager
def reference(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Every fast path replaced by the straightforward computation."""
    from aer_robot import brep_sample

    with monkeypatch.context() as m:
        m.setattr(splice, "u_at", _u_at_reference)
        m.setattr(splice, "within_limits", splice.within_limits_sampled)
        m.setattr(splice, "cut_needed", lambda elements, t: True)
        m.setattr(brep_sample, "CurveBank", _UncachedBank)  # where the BRep compiles its bank
        yield


def _curves() -> list[Hermite2D]:
    """The presets, their averages and seeded random sets (time tangents in [0, 3], some
    at the degenerate values: linear, quadratic and H_t(u) = u time curves)."""
    out = list(PRESETS.values())
    out += [Hermite2D.average([a, b]) for a, b in itertools.combinations(PRESETS.values(), 2)]
    rng = np.random.default_rng(20050)
    special = [0.0, 0.3, 0.5, 1.0, 2.0, 3.0]
    while len(out) < 400:
        t0 = float(rng.choice(special)) if rng.random() < 0.3 else float(rng.uniform(0, 3))
        t1 = float(rng.choice(special)) if rng.random() < 0.3 else float(rng.uniform(0, 3))
        if rng.random() < 0.1:  # a = 0: a quadratic time curve
            t1 = 2.0 - t0
        try:
            out.append(Hermite2D(t0, float(rng.uniform(-4, 4)), t1, float(rng.uniform(-3, 3))))
        except CurveError:
            continue
    return out


CURVES = _curves()
TAUS = np.concatenate([np.linspace(0.0, 1.0, 101), [1e-12, 1e-6, 0.5 - 1e-9, 1 - 1e-6,
                                                    1 - 1e-12, -0.1, 1.1]])


# ---------------------------------------------------------------------------------------
# The functions one by one
# ---------------------------------------------------------------------------------------


def test_scalar_root_matches_the_vectorised_root_on_a_sweep() -> None:
    for c in CURVES:
        want = solve_u(TAUS, c.t_r0, c.t_r1)
        got = np.array([solve_u_scalar(float(t), c.t_r0, c.t_r1) for t in TAUS])
        assert np.max(np.abs(got - want)) <= TOL, c
    # every branch of the root: linear (H_t = u, tR0 = tR1 = 1; H_t = c u), quadratic,
    # cubic with one real root, three real roots, and the near triple root
    for t_r0, t_r1 in [(1.0, 1.0), (0.0, 2.0), (2.0, 0.0), (0.5, 1.5), (0.1, 1.0),
                       (3.0, 3.0), (0.0, 0.0), (1.0, 1.0 + 2e-9), (1.5, 0.5 - 1e-10)]:
        want = solve_u(TAUS, t_r0, t_r1)
        got = np.array([solve_u_scalar(float(t), t_r0, t_r1) for t in TAUS])
        assert np.max(np.abs(got - want)) <= TOL, (t_r0, t_r1)


@settings(max_examples=400, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(0.0, 3.0), st.floats(-0.2, 1.2))
def test_scalar_root_matches_the_vectorised_root(t_r0: float, t_r1: float, t: float) -> None:
    try:
        curves.check_no_foldback(t_r0, t_r1)
    except CurveError:
        assume(False)
    want = float(solve_u(np.array([t]), t_r0, t_r1)[0])
    assert abs(solve_u_scalar(t, t_r0, t_r1) - want) <= TOL


def test_progress_slope_and_pieces_match_the_reference(monkeypatch: pytest.MonkeyPatch
                                                        ) -> None:
    inner = [0.0, 1e-7, 0.01, *(float(x) for x in np.linspace(0.05, 0.95, 10)), 1 - 1e-7, 1.0]
    some = CURVES[::2]
    cuts = ((0.0, 0.37), (0.37, 1.0), (0.1, 0.9), (0.0, 1e-3))
    fast = [(splice.progress_at(c, x), splice.slope_at(c, x)) for c in some for x in inner]
    pieces_fast = [splice.sub_curve(c, a, b) for c in some for a, b in cuts]
    with reference(monkeypatch):
        ref = [(splice.progress_at(c, x), splice.slope_at(c, x)) for c in some for x in inner]
        pieces_ref = [splice.sub_curve(c, a, b) for c in some for a, b in cuts]
    assert np.max(np.abs(np.array(fast) - np.array(ref))) <= TOL
    for f, r in zip(pieces_fast, pieces_ref, strict=True):
        assert (f is None) == (r is None)
        if f is not None and r is not None:
            assert np.max(np.abs(np.array([*f[0].as_tuple(), f[1], f[2]])
                                 - np.array([*r[0].as_tuple(), r[1], r[2]]))) <= TOL


def test_progress_range_bounds_the_curve() -> None:
    u = np.linspace(0.0, 1.0, 20001)
    for c in CURVES:
        lo, hi = splice.progress_range(c.p_r0, c.p_r1)
        p = curves.hermite_position(u, c.p_r0, c.p_r1)
        assert lo <= float(p.min()) + 1e-12 and hi >= float(p.max()) - 1e-12
        assert lo >= float(p.min()) - 1e-6 and hi <= float(p.max()) + 1e-6  # and is tight


def _limit_cases() -> Iterator[tuple[Hermite2D, float, float, float, float]]:
    rng = np.random.default_rng(7)
    for c in CURVES[::3]:
        v0, span = float(rng.uniform(-1, 1)), float(rng.uniform(-1.5, 1.5))
        vals = v0 + span * c.progress(splice.LIMIT_TAUS)
        vmin, vmax = float(vals.min()), float(vals.max())
        # limits at the samples' extremes, just inside or outside the 1e-9 tolerance
        for d_lo, d_hi in itertools.product((-0.3, -2e-9, -1e-9, 0.0, 0.2),
                                            (0.3, 2e-9, 1e-9, 0.0, -0.2)):
            yield c, v0, span, vmin + d_lo, vmax + d_hi


def test_limit_check_matches_sampling() -> None:
    n = fast_yes = 0
    for c, v0, span, lo, hi in _limit_cases():
        want = splice.within_limits_sampled(c, v0, span, lo, hi)
        assert splice.within_limits(c, v0, span, lo, hi) == want, (c, v0, span, lo, hi)
        n += 1
        fast_yes += want
    assert 0 < fast_yes < n  # both answers occur


@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(-6.0, 6.0), st.floats(0.0, 3.0), st.floats(-4.0, 4.0),
       st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(-1e-8, 0.5),
       st.floats(-1e-8, 0.5))
def test_limit_check_matches_sampling_fuzzed(t_r0: float, p_r0: float, t_r1: float,
                                             p_r1: float, v0: float, span: float,
                                             d_lo: float, d_hi: float) -> None:
    try:
        c = Hermite2D(t_r0, p_r0, t_r1, p_r1)
    except CurveError:
        assume(False)
        return
    vals = v0 + span * c.progress(splice.LIMIT_TAUS)
    lo, hi = float(vals.min()) - d_lo, float(vals.max()) + d_hi
    assert splice.within_limits(c, v0, span, lo, hi) == \
        splice.within_limits_sampled(c, v0, span, lo, hi)


def test_shared_time_tables_give_the_same_samples() -> None:
    tangents = [c.as_tuple() for c in CURVES]
    t = np.concatenate([np.linspace(0.0, 1.0, 997), [1e-9, 1 - 1e-9]])
    cached, fresh = CurveBank(tangents), CurveBank(tangents, cache=False)
    again = CurveBank(tangents[::-1])
    for i in range(len(tangents)):
        want = fresh.progress(i, t.copy())
        assert np.array_equal(cached.progress(i, t.copy()), want)
        assert np.array_equal(again.progress(len(tangents) - 1 - i, t.copy()), want)
    table = CurveBank.time_table(0.3, 1.0)
    assert table is not None and CurveBank.time_table(0.3, 1.0) is table
    assert not table[0].flags.writeable
    assert CurveBank.time_table(1.0, 1.0) is None  # H_t(u) = u: no table
    assert len(curves._TABLES) <= CurveBank.CACHE_SIZE


# ---------------------------------------------------------------------------------------
# Whole sessions: fast paths against the straightforward computation
# ---------------------------------------------------------------------------------------


def _events(rng: np.random.Generator, actions: tuple[str, ...], n: int
            ) -> tuple[dict[int, tuple[Any, ...]], int]:
    """Triggers at random times (most cut the running action at some point of a
    transition), with tension, tempo, extent, gaze, hold and rest in between."""
    ev: dict[int, tuple[Any, ...]] = {}
    k = 0
    for _ in range(n):
        k += int(rng.integers(12, 110))
        ev[k] = ("trigger", actions[int(rng.integers(len(actions)))])
        for lo, hi, p, what in ((1, 20, 0.5, ("tension", float(rng.random()))),
                                (21, 40, 0.4, ("tempo", float(rng.uniform(0.6, 1.6)))),
                                (41, 50, 0.2, ("extent", float(rng.uniform(0.7, 1.3)))),
                                (51, 60, 0.2, ("gaze", float(rng.uniform(-0.4, 0.4)), -0.1)),
                                (61, 70, 0.1, ("hold",)), (71, 80, 0.05, ("rest",))):
            if rng.random() < p:
                ev[k + int(rng.integers(lo, hi))] = what
    return ev, k + 150


_play = play  # the session's stepping (tests/live_driver.py)


def _fields(lp: LivePlanner) -> dict[str, list[tuple[Any, ...]]]:
    return {tr: [(e.label, e.action_id, e.start_s, e.duration_s, e.hold_s, e.value,
                  *e.curve.as_tuple(), e.start_tension, e.end_tension, e.start_damping,
                  e.end_damping, tuple((o.amplitude, o.frequency_hz, o.phase_rad)
                                       for o in e.offsets)) for e in els]
            for tr, els in lp.brep.tracks.items()}


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return abs(a - b) <= TOL
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def _compare(make: Any, events: dict[int, tuple[Any, ...]], steps: int,
             monkeypatch: pytest.MonkeyPatch) -> None:
    fast = make()
    sent_fast = _play(fast, events, steps)
    with reference(monkeypatch):
        ref = make()
        sent_ref = _play(ref, events, steps)
        full_ref = ref.brep.sample(np.arange(steps) * DT)
    full_fast = fast.brep.sample(np.arange(steps) * DT)
    assert np.max(np.abs(sent_fast - sent_ref)) <= TOL
    assert np.max(np.abs(full_fast.value - full_ref.value)) <= TOL
    assert np.max(np.abs(full_fast.tension - full_ref.tension)) <= TOL
    ff, fr = _fields(fast), _fields(ref)
    assert ff.keys() == fr.keys()
    for tr in ff:
        assert len(ff[tr]) == len(fr[tr]), tr
        for x, y in zip(ff[tr], fr[tr], strict=True):
            assert _same(x, y), (tr, x, y)
    assert sum(len(v) for v in ff.values()) > 0


@pytest.mark.parametrize("seed", range(9))
def test_sessions_match_the_straightforward_splice(skeleton: Skeleton, registry, library,
                                                   seed: int, monkeypatch: pytest.MonkeyPatch
                                                   ) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    events, steps = _events(rng, GESTURES, 6)
    opts = PlannerOptions()
    if seed % 3 == 1:  # no idle, a higher slope limit: more matched starts reach a limit
        opts = replace(opts, idle=replace(opts.idle, enabled=False))
        opts = replace(opts, blend=replace(opts.blend, max_start_slope=8.0))
    _compare(lambda: LivePlanner(skeleton, library, registry=registry, options=opts),
             events, steps, monkeypatch)


@pytest.fixture(scope="module")
def solver():  # type: ignore[no-untyped-def]
    from aer_robot.sim.shape.solver import BodyShapeSolver

    return BodyShapeSolver("aer_humanoid")


@pytest.mark.parametrize("seed", range(3))
def test_shape_sessions_match_the_straightforward_splice(
        skeleton: Skeleton, registry, library, solver, seed: int,  # type: ignore[no-untyped-def]
        monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(100 + seed)
    events, steps = _events(rng, SHAPES, 4)
    for k in sorted(events)[::3]:  # intensity changes too
        events.setdefault(k + 5, ("intensity", float(rng.uniform(0.1, 1.0))))
    _compare(lambda: LivePlanner(skeleton, library, registry=registry, solver=solver,
                                 world={"cup": CUP}), events, steps, monkeypatch)
