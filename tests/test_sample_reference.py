"""The vectorised sampler (aer_robot/brep_sample.py, thesis 7.2, 7.5) against an element-by-
element reference evaluation on random plans: every track's value, tension, damping and
isoangle gains (6.10-6.11) equal, bit for bit in the value (np.array_equal), at random,
unsorted and boundary times. The reference walks each sample through the latest element that
has started (7.2), the element's curve (6.1) and its offsets (6.1.4), one element at a time.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from aer_robot.actuator import isoangle_gains
from aer_robot.brep import BRep, TransitionElement
from aer_robot.brep_elements import Samples, track_gains
from aer_robot.curves import PRESETS, CurveBank, Hermite2D, OffsetCurve
from aer_robot.errors import CurveError
from aer_robot.labels import Label
from aer_robot.skeleton import Skeleton, load_skeleton

SKELETON = load_skeleton("aer_humanoid")
#: a few DOF tracks and the signal tracks after them
TRACKS = [*SKELETON.track_names[:4], *SKELETON.track_names[len(SKELETON.dofs):][:2]]


def _curve(draw: st.DrawFn) -> Hermite2D:
    if draw(st.booleans()):
        return PRESETS[draw(st.sampled_from(sorted(PRESETS)))]
    tan = st.floats(0.0, 3.0, allow_nan=False).map(lambda x: round(x, 3))
    pos = st.floats(-3.0, 3.0, allow_nan=False).map(lambda x: round(x, 3))
    try:
        return Hermite2D(draw(tan), draw(pos), draw(tan), draw(pos))
    except CurveError:
        return PRESETS["ease_in_out"]


@st.composite
def plans(draw: st.DrawFn) -> BRep:
    b = BRep(SKELETON)
    opt_gain = st.none() | st.floats(0.5, 400.0)
    for track in TRACKS:
        t_s = draw(st.floats(-0.5, 1.0))
        for pose in range(draw(st.integers(0, 5))):
            dur = draw(st.sampled_from([0.0, 0.001, 0.25, 0.5]) | st.floats(1e-6, 2.0))
            hold = draw(st.sampled_from([0.0, 0.3]) | st.floats(0.0, 1.0))
            e = TransitionElement(track, Label("a", 0, pose, track, 0), 0, t_s, dur, hold,
                                  None if draw(st.integers(0, 5)) == 0
                                  else draw(st.floats(-1.5, 1.5)))
            e.curve = _curve(draw)
            e.start_tension, e.end_tension = draw(opt_gain), draw(opt_gain)
            e.start_damping, e.end_damping = draw(opt_gain), draw(opt_gain)
            if draw(st.integers(0, 3)) == 0:
                e.offsets = (OffsetCurve(draw(st.floats(0.0, 0.05)), draw(st.floats(0.0, 9.0)),
                                         draw(st.floats(-3.0, 3.0))),)
            b.add_transition_element(e)
            t_s = e.end_s + draw(st.sampled_from([0.0, 0.0, 0.2]))
    if draw(st.booleans()):  # the common case: no damping set anywhere (ratio x tension)
        for tr in b.tracks.values():
            for e in tr:
                e.start_damping = e.end_damping = None
    b.touched()
    return b


def _times(b: BRep, rng: np.random.Generator) -> np.ndarray:
    edges = [x for tr in b.tracks.values() for e in tr
             for x in (e.start_s, e.start_s + e.duration_s, e.end_s)]
    t = np.concatenate([rng.uniform(-1.0, b.duration_s + 1.0, 400), edges,
                        np.nextafter(edges, np.inf), np.nextafter(edges, -np.inf),
                        np.arange(int(b.duration_s * 100) + 2) / 100.0])
    return np.asarray(t[rng.permutation(t.size)])


def reference(b: BRep, times: np.ndarray) -> Samples:
    """Each sample through the elements one at a time (the slow path the sampler must equal)."""
    sk: Skeleton = b.skeleton
    order = np.argsort(times, kind="stable")
    t = times[order]
    n_t, names, n_d = t.size, sk.track_names, len(sk.dofs)
    value = np.empty((n_t, len(names)))
    tension = np.full((n_t, n_d), sk.default_tension_nm_per_rad)
    damping = np.full((n_t, n_d), sk.default_damping_ratio * sk.default_tension_nm_per_rad)
    ratio_only = all(e.start_damping is None and e.end_damping is None
                     for tr in b.tracks.values() for e in tr)
    for k, name in enumerate(names):
        value[:, k] = b.rest_value(name)
        before = b.rest_value(name)
        for e, g in zip(b.tracks[name], track_gains(b, name), strict=True):
            end = before if e.value is None else e.value
            held = t >= e.start_s  # from its start until a later element starts
            value[held, k] = end
            moving = held & (t < e.start_s + e.duration_s)
            if k < n_d:
                tension[held, k] = g.tension_end_nm_per_rad
                damping[held, k] = g.damping_end_nm_s_per_rad
            if moving.any():
                bank = CurveBank([e.curve.as_tuple()], cache=False)
                p = bank.progress(0, (t[moving] - e.start_s) * (1.0 / e.duration_s))
                value[moving, k] = p * (end - before) + before
                ramp = (g.tension_start_nm_per_rad != g.tension_end_nm_per_rad
                        or g.damping_start_nm_s_per_rad != g.damping_end_nm_s_per_rad)
                if k < n_d and ramp:
                    pc = np.clip(p, 0.0, 1.0)
                    t0, t1 = g.tension_start_nm_per_rad, g.tension_end_nm_per_rad
                    d0, d1 = g.damping_start_nm_s_per_rad, g.damping_end_nm_s_per_rad
                    tension[moving, k] = t0 + (t1 - t0) * pc
                    damping[moving, k] = d0 + (d1 - d0) * pc
            before = end
        for e in b.tracks[name]:
            during = (t >= e.start_s) & (t <= e.end_s)
            for c in e.offsets:
                value[during, k] += c.evaluate(t[during] - e.start_s, e.end_s - e.start_s)
    if ratio_only:
        damping = tension * sk.default_damping_ratio
    k_low, k_high = isoangle_gains(value[:, :n_d], tension, sk.theta_low_rad, sk.theta_high_rad)
    inv = np.empty_like(order)
    inv[order] = np.arange(order.size)
    return Samples(times_s=times, tracks=names, n_dofs=n_d, value=value[inv],
                   tension=tension[inv], damping=damping[inv], k_low=k_low[inv],
                   k_high=k_high[inv])


def _assert_equal(got: Samples, want: Samples) -> None:
    assert got.tracks == want.tracks and got.n_dofs == want.n_dofs
    for f in ("times_s", "value", "tension", "damping", "k_low", "k_high"):
        a, w = getattr(got, f), getattr(want, f)
        assert a.shape == w.shape, f
        bad = np.argwhere((a != w) & ~(np.isnan(a) & np.isnan(w)))
        assert bad.size == 0, (f"{f} differs at {bad[:3].tolist()}: "
                               f"{a[tuple(bad[0])]!r} != {w[tuple(bad[0])]!r}")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(plans(), st.integers(0, 2**31 - 1))
def test_sampler_equals_the_element_by_element_reference(b: BRep, seed: int) -> None:
    t = _times(b, np.random.default_rng(seed))
    _assert_equal(b.sample(t), reference(b, t))


@pytest.mark.parametrize(("scene", "rate_hz"),
                         [("wave_tension", 1000.0), ("greeting", 1000.0), ("greeting", 5000.0)])
def test_reference_on_a_planned_scene(scene: str, rate_hz: float) -> None:
    """A shipped scene under the old man's sketch (tension ramps, shake offsets), planned by
    the core alone (no shape solver), at the streamer's and the rehearsal's 1 kHz, and at
    5 kHz: more samples per DOF row than one piece of the gain computation, so pieces that
    no element changes (filled) lie beside pieces computed sample by sample."""
    from aer_robot.mpi import Planner
    from aer_robot.scene import load_scene

    b = Planner().plan(load_scene(scene, sketches=["old_man"]))
    t = np.arange(int(np.floor(b.duration_s * rate_hz + 1e-9)) + 1) / rate_hz  # sample_rate's
    want = reference(b, t)
    _assert_equal(b.sample(t), want)
    b.touched()
    _assert_equal(b.sample_rate(rate_hz), want)
    assert any(e.offsets for tr in b.tracks.values() for e in tr)  # the shake is sampled


@settings(max_examples=40, deadline=None)
@given(st.floats(0.0, 3.0), st.floats(0.0, 3.0), st.integers(0, 2**31 - 1))
def test_bucketed_inverse_is_np_interp_bit_for_bit(t_r0: float, t_r1: float, seed: int) -> None:
    """CurveBank's time-table inverse (the reference above shares it) against np.interp
    itself: random times, every table point and bucket edge and their neighbours, and
    values outside [0, 1], NaN and infinities."""
    from aer_robot.curves import _grid_u

    try:
        Hermite2D(t_r0, 0.0, t_r1, 0.0)
    except CurveError:
        return
    entry = CurveBank._build_table(t_r0, t_r1)
    if entry is None or entry[4] is None:
        return  # H_t(u) = u or a table with ties: np.interp itself is used
    table, inverse = entry[0], entry[4]
    u = _grid_u(CurveBank.GRID)
    edges = np.arange(inverse.BUCKETS + 1) / inverse.BUCKETS
    rng = np.random.default_rng(seed)
    x = np.concatenate([rng.uniform(0.0, 1.0, 20000), rng.uniform(-0.1, 1.1, 2000), table,
                        np.nextafter(table, 2.0), np.nextafter(table, -1.0), edges,
                        np.nextafter(edges, -1.0),
                        [0.0, -0.0, 1.0, 1.0 + 1e-16, 5.0, -3.0, np.nan, np.inf, -np.inf]])
    assert inverse.interp(x, table, u).tobytes() == np.interp(x, table, u).tobytes()
