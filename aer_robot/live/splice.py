"""Exact surgery on transition elements: cut, split, settle and velocity-matched starts.

The live planner changes a BRep's future (7.2) without touching its streamed past, keeping
the BRep's semantics: :func:`sub_curve` (a piece of a 2D Hermite curve is one, 6.1.2),
:func:`cut_track`, :func:`split_for_tension` (a new tension within the current transition,
6.3, 10.2.6), :func:`settle_element` (decelerate to rest, no velocity jump) and
:func:`match_start_velocity` (the interrupting action leaves with the track's velocity).
Deviation: a cut element's offset curve fades over its piece. docs/live.md,
"aer_robot/live/splice.py".
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace

import numpy as np

from aer_robot.brep import BRep, Gains, Provenance, TransitionElement, track_gains
from aer_robot.curves import Hermite2D, OffsetCurve, solve_u_scalar
from aer_robot.errors import CurveError
from aer_robot.labels import Label

#: a progress change below this counts as no motion along a piece
_FLAT_P = 1e-9
#: times closer than this are the same instant
EPS_S = 1e-9
#: channel name the live planner writes into provenance
PROV_CHANNEL = "planner"


# ---------------------------------------------------------------------------------------
# Curve algebra
# ---------------------------------------------------------------------------------------


def _coeffs(r0: float, r1: float) -> tuple[float, float, float]:
    """(a, b, c) of H(u) = a u^3 + b u^2 + c u with end tangents r0, r1 (eq 6.2)."""
    return -2.0 + r0 + r1, 3.0 - 2.0 * r0 - r1, r0


def _h(r0: float, r1: float, u: float) -> float:
    a, b, c = _coeffs(r0, r1)
    return ((a * u + b) * u + c) * u


def _dh(r0: float, r1: float, u: float) -> float:
    a, b, c = _coeffs(r0, r1)
    return (3.0 * a * u + 2.0 * b) * u + c


def u_at(curve: Hermite2D, tau: float) -> float:
    """The curve parameter u at normalised time tau (exact root, eq 6.4; in plain float
    arithmetic: :func:`~aer_robot.curves.solve_u_scalar`)."""
    if tau <= 0.0:
        return 0.0
    if tau >= 1.0:
        return 1.0
    return solve_u_scalar(tau, curve.t_r0, curve.t_r1)


def progress_at(curve: Hermite2D, tau: float) -> float:
    """Normalised progress p at normalised time tau."""
    return _h(curve.p_r0, curve.p_r1, u_at(curve, tau))


def slope_at(curve: Hermite2D, tau: float) -> float:
    """dp/dtau at normalised time tau (0 where the time curve is flat and p is too)."""
    u = u_at(curve, tau)
    dt = _dh(curve.t_r0, curve.t_r1, u)
    dp = _dh(curve.p_r0, curve.p_r1, u)
    if abs(dt) > 1e-9:
        return dp / dt
    # dt/du = 0 (an end with time tangent 0): use a short finite difference in tau
    h = 1e-6
    a, b = max(0.0, tau - h), min(1.0, tau + h)
    return (progress_at(curve, b) - progress_at(curve, a)) / (b - a)


def sub_curve(curve: Hermite2D, tau_a: float, tau_b: float
              ) -> tuple[Hermite2D, float, float] | None:
    """The part of ``curve`` over normalised times [tau_a, tau_b], renormalised to a 2D
    Hermite curve of its own, with the progress p_a, p_b at its ends.

    None when the part does not move in p (the piece is then a constant); callers split
    at :func:`p_extrema` first so that a piece never hides an excursion.
    """
    if not 0.0 <= tau_a < tau_b <= 1.0:
        raise ValueError(f"sub_curve: need 0 <= tau_a < tau_b <= 1, got {tau_a}, {tau_b}")
    ua, ub = u_at(curve, tau_a), u_at(curve, tau_b)
    pa, pb = _h(curve.p_r0, curve.p_r1, ua), _h(curve.p_r0, curve.p_r1, ub)
    dp = pb - pa
    if abs(dp) < _FLAT_P:
        return None
    du = ub - ua
    dtau = tau_b - tau_a
    t0 = max(0.0, du * _dh(curve.t_r0, curve.t_r1, ua) / dtau)
    t1 = max(0.0, du * _dh(curve.t_r0, curve.t_r1, ub) / dtau)
    p0 = du * _dh(curve.p_r0, curve.p_r1, ua) / dp
    p1 = du * _dh(curve.p_r0, curve.p_r1, ub) / dp
    try:
        return Hermite2D(t0, p0, t1, p1), pa, pb
    except CurveError:  # float noise on a nearly flat time curve
        return Hermite2D(max(t0, 0.0), p0, max(t1, 0.0), p1), pa, pb


def p_extrema(curve: Hermite2D, tau_a: float, tau_b: float) -> list[float]:
    """Normalised times strictly inside (tau_a, tau_b) where the progress has an extremum
    (anticipation and overshoot curves turn there)."""
    a, b, c = _coeffs(curve.p_r0, curve.p_r1)
    roots: list[float] = []
    qa, qb, qc = 3.0 * a, 2.0 * b, c
    if abs(qa) < 1e-12:
        if abs(qb) > 1e-12:
            roots.append(-qc / qb)
    else:
        disc = qb * qb - 4.0 * qa * qc
        if disc > 0:
            s = math.sqrt(disc)
            roots += [(-qb - s) / (2 * qa), (-qb + s) / (2 * qa)]
    out = []
    for u in roots:
        if 0.0 < u < 1.0:
            tau = _h(curve.t_r0, curve.t_r1, u)
            if tau_a + 1e-9 < tau < tau_b - 1e-9:
                out.append(tau)
    return sorted(out)


# ---------------------------------------------------------------------------------------
# Element gains as the sampler sees them
# ---------------------------------------------------------------------------------------




@dataclass(frozen=True)
class TrackState:
    """A track at an instant: value, velocity (units/s), tension, damping."""

    value: float
    velocity: float
    tension: float
    damping: float


def track_state(brep: BRep, track: str, t: float) -> TrackState:
    """The planned state of ``track`` just before ``t`` (left limits; offsets included in
    the value, the velocity is the transition's own)."""
    sk = brep.skeleton
    is_dof = not sk.is_signal(track)
    elements = brep.tracks[track]
    gains = track_gains(brep, track) if is_dof else []
    value = sk.rest_value(track)
    tension = sk.default_tension_nm_per_rad
    damping = sk.default_damping_ratio * tension
    velocity = 0.0
    for i, e in enumerate(elements):
        if e.start_s >= t - EPS_S:
            break
        v0 = value
        v1 = v0 if e.value is None else e.value
        g = gains[i] if is_dof else None
        if e.duration_s > 0 and t < e.start_s + e.duration_s - EPS_S:
            tau = (t - e.start_s) / e.duration_s
            p = progress_at(e.curve, tau)
            value = v0 + (v1 - v0) * p
            velocity = (v1 - v0) * slope_at(e.curve, tau) / e.duration_s
            if g is not None:
                pc = min(max(p, 0.0), 1.0)
                t0, t1 = g.tension_start_nm_per_rad, g.tension_end_nm_per_rad
                d0, d1 = g.damping_start_nm_s_per_rad, g.damping_end_nm_s_per_rad
                tension = t0 + (t1 - t0) * pc
                damping = d0 + (d1 - d0) * pc
        else:
            value, velocity = v1, 0.0
            if g is not None:
                tension, damping = g.tension_end_nm_per_rad, g.damping_end_nm_s_per_rad
        for o in e.offsets:
            if t <= e.end_s + EPS_S:
                value += float(o.evaluate(np.array([t - e.start_s]), e.span_s)[0])
    return TrackState(value, velocity, tension, damping)


def start_values(brep: BRep, track: str) -> list[float]:
    """Per element of a track, the value the track has when it begins (7.2)."""
    value = brep.skeleton.rest_value(track)
    out = []
    for e in brep.tracks[track]:
        out.append(value)
        if e.value is not None:
            value = e.value
    return out


def exact_offsets(e: TransitionElement, new_start_s: float) -> tuple[OffsetCurve, ...]:
    """``e``'s offset curves re-expressed for a piece of it starting at ``new_start_s``
    and lasting any span, exactly: an envelope sin(pi tau) over the element's span times a
    sine is the sum of two plain sines (product-to-sum), whose phases move with the start."""
    out: list[OffsetCurve] = []
    shift = new_start_s - e.start_s
    span = e.span_s
    for o in e.offsets:
        w = 2.0 * math.pi * o.frequency_hz
        if not o.envelope or span <= 0:
            out.append(OffsetCurve(o.amplitude, o.frequency_hz, o.phase_rad + w * shift,
                                   o.kind, envelope=False))
            continue
        half = o.amplitude / 2.0
        w1 = w - math.pi / span
        w2 = w + math.pi / span
        # A sin(w e + ph) sin(pi e / S) = A/2 [sin(w1 e + ph + pi/2) + sin(w2 e + ph - pi/2)]
        if w1 >= 0:
            out.append(OffsetCurve(half, w1 / (2 * math.pi),
                                   o.phase_rad + math.pi / 2 + w1 * shift, o.kind, False))
        else:  # sin(-a e + b) = sin(a e + pi - b)
            a = -w1
            out.append(OffsetCurve(half, a / (2 * math.pi),
                                   math.pi / 2 - o.phase_rad + a * shift, o.kind, False))
        out.append(OffsetCurve(half, w2 / (2 * math.pi),
                               o.phase_rad - math.pi / 2 + w2 * shift, o.kind, False))
    return tuple(out)


# ---------------------------------------------------------------------------------------
# Pieces
# ---------------------------------------------------------------------------------------


def _piece(e: TransitionElement, v0: float, g: Gains | None, tau_a: float, tau_b: float,
           start_s: float, why: str) -> list[TransitionElement]:
    """Elements reproducing ``e`` over normalised times [tau_a, tau_b] of its transition,
    split at progress extrema so every piece moves monotonically. Tensions are explicit."""
    v1 = v0 if e.value is None else e.value
    cuts = [tau_a, *p_extrema(e.curve, tau_a, tau_b), tau_b]
    out: list[TransitionElement] = []
    for a, b in itertools.pairwise(cuts):
        sub = sub_curve(e.curve, a, b)
        pa = progress_at(e.curve, a)
        pb = progress_at(e.curve, b) if sub is None else sub[2]
        curve = e.curve if sub is None else sub[0]
        piece = replace(
            e, start_s=e.start_s + a * e.duration_s, duration_s=(b - a) * e.duration_s,
            hold_s=0.0, value=None if e.value is None else v0 + (v1 - v0) * pb, curve=curve,
            offsets=exact_offsets(e, e.start_s + a * e.duration_s) if e.offsets else (),
            tags={**e.tags, "live_piece": [a, b]},
            provenance={k: list(v) for k, v in e.provenance.items()},
        )
        if g is not None:
            def at(x: float, lo: float, hi: float) -> float:
                return lo + (hi - lo) * min(max(x, 0.0), 1.0)
            piece.start_tension = at(pa, g.tension_start_nm_per_rad, g.tension_end_nm_per_rad)
            piece.end_tension = at(pb, g.tension_start_nm_per_rad, g.tension_end_nm_per_rad)
            if g.explicit_damping:
                d0, d1 = g.damping_start_nm_s_per_rad, g.damping_end_nm_s_per_rad
                piece.start_damping = at(pa, d0, d1)
                piece.end_damping = at(pb, d0, d1)
        piece.note("duration_s", Provenance("LiveSplice", PROV_CHANNEL, str(e.label), why))
        out.append(piece)
    if out:
        out[0].start_s = start_s
    return out


def cut_track(brep: BRep, track: str, elements: list[TransitionElement], t: float, why: str
              ) -> None:
    """Cut ``elements`` (of one action, on ``track``) at ``t``: those starting at or after
    ``t`` are removed, the one running at ``t`` ends there exactly where it is."""
    if not elements:
        return
    mine = {id(e) for e in elements}
    track_els = brep.tracks[track]
    if not cut_needed(elements, t):
        return
    gains = track_gains(brep, track) if not brep.skeleton.is_signal(track) else None
    starts = start_values(brep, track)
    new: list[TransitionElement] = []
    changed = False
    for i, e in enumerate(track_els):
        if id(e) not in mine:
            new.append(e)
            continue
        if e.start_s >= t - EPS_S:
            changed = True
            continue
        if e.end_s <= t + EPS_S:
            new.append(e)
            continue
        changed = True
        g = gains[i] if gains is not None else None
        move_end = e.start_s + e.duration_s
        if t >= move_end - EPS_S:  # in its hold: shorten the hold
            held = replace(e, hold_s=max(0.0, t - move_end),
                           offsets=exact_offsets(e, e.start_s) if e.offsets else (),
                           provenance={k: list(v) for k, v in e.provenance.items()},
                           tags={**e.tags, "live_cut_s": t})
            held.note("hold_s", Provenance("LiveCut", PROV_CHANNEL, str(e.label), why))
            new.append(held)
            continue
        tau = (t - e.start_s) / e.duration_s
        pieces = _piece(e, starts[i], g, 0.0, tau, e.start_s, why)
        for p in pieces:
            p.tags["live_cut_s"] = t
        new.extend(pieces)
    if changed:
        track_els[:] = new
        brep.touched()


def cut_needed(elements: list[TransitionElement], t: float) -> bool:
    """Whether :func:`cut_track` changes anything: some element starts at or after ``t`` or
    runs at ``t``. Most tracks of a cut action have no element left by then; for those the
    loop would keep the track as it is, so its gains and start values are not computed."""
    return not all(e.start_s < t - EPS_S and e.end_s <= t + EPS_S for e in elements)


def split_for_tension(brep: BRep, track: str, t: float, tension: float, ramp_s: float,
                      owner: tuple[int, Label], why: str) -> None:
    """From ``t`` on, ramp ``track``'s tension to ``tension`` without changing its motion.

    The element running at ``t`` is split there (exact pieces); the remainder ramps from
    the present tension to the new one along its own progress (a hold: over ``ramp_s``).
    With no element running, a stay element (value None) of ``owner`` does the ramp, up to
    the next element of the track. Later elements that carry tension on (None) follow.
    """
    els = brep.tracks[track]
    gains = track_gains(brep, track)
    starts = start_values(brep, track)
    for i, e in enumerate(els):
        if e.start_s >= t - EPS_S:
            if abs(e.start_s - t) <= EPS_S:
                e.end_tension = tension
                e.note("end_tension", Provenance("LiveTension", PROV_CHANNEL, str(e.label),
                                                 why))
                brep.touched()
                return
            break
        if e.end_s <= t + EPS_S:
            continue
        g = gains[i]
        move_end = e.start_s + e.duration_s
        if t < move_end - EPS_S:
            tau = (t - e.start_s) / e.duration_s
            head = _piece(e, starts[i], g, 0.0, tau, e.start_s, why)
            tail = _piece(e, starts[i], g, tau, 1.0, t, why)
            tail[0].start_s = t
            tail[-1].hold_s = e.hold_s
            _ramp_tail(tail, e, tau, g, tension)
            els[i:i + 1] = [*head, *tail]
        else:
            held = replace(e, hold_s=max(0.0, t - move_end),
                           offsets=exact_offsets(e, e.start_s) if e.offsets else (),
                           provenance={k: list(v) for k, v in e.provenance.items()})
            remaining = e.end_s - t
            r = min(ramp_s, remaining)
            stay = TransitionElement(
                track=track, label=e.label, action_id=e.action_id, start_s=t, duration_s=r,
                hold_s=remaining - r, value=None, start_tension=None, end_tension=tension,
                start_damping=None, end_damping=None, tags={"live": "tension"},
                offsets=exact_offsets(e, t) if e.offsets else ())
            stay.note("end_tension", Provenance("LiveTension", PROV_CHANNEL, str(e.label), why))
            els[i:i + 1] = [held, stay]
        brep.touched()
        return
    # no element running at t: a stay element up to the next one
    nxt = next((e.start_s for e in els if e.start_s >= t - EPS_S), math.inf)
    r = min(ramp_s, nxt - t)
    if r <= EPS_S:
        return
    aid, label = owner
    stay = TransitionElement(track=track, label=label, action_id=aid, start_s=t, duration_s=r,
                             value=None, end_tension=tension, tags={"live": "tension"})
    stay.note("end_tension", Provenance("LiveTension", PROV_CHANNEL, str(label), why))
    brep.add_transition_element(stay)


def _ramp_tail(tail: list[TransitionElement], e: TransitionElement, tau: float, g: Gains,
               tension: float) -> None:
    """The tail of a split ramps from the tension at the split to ``tension`` along its own
    progress q = (p - p_split) / (1 - p_split): each piece ends at the tension the tail has
    at that piece's end and starts where the previous ended (None: carry on)."""
    p_split = progress_at(e.curve, tau)
    t0, t1 = g.tension_start_nm_per_rad, g.tension_end_nm_per_rad
    t_split = t0 + (t1 - t0) * min(max(p_split, 0.0), 1.0)
    rest = 1.0 - p_split
    for p in tail:
        pb = progress_at(e.curve, p.tags["live_piece"][1])
        q = 1.0 if abs(rest) < 1e-12 else (pb - p_split) / rest
        p.start_tension = None
        p.end_tension = t_split + (tension - t_split) * min(max(q, 0.0), 1.0)


# ---------------------------------------------------------------------------------------
# Settles and matched starts
# ---------------------------------------------------------------------------------------

#: ease-out: p = 2 tau - tau^2, starts with slope 2 and ends at rest
EASE_OUT = Hermite2D(1.0, 2.0, 1.0, 0.0)


def settle_element(brep: BRep, track: str, t: float, state: TrackState, blend_s: float,
                   owner: tuple[int, Label], why: str) -> TransitionElement | None:
    """An element decelerating ``track`` from ``state.velocity`` to rest over ``blend_s``
    (it travels velocity x blend / 2, clamped to the limits); None when at rest already."""
    if abs(state.velocity) < 1e-6 or blend_s <= 0:
        return None
    lo, hi = brep.skeleton.limits(track)
    base = state.value
    target = min(max(base + state.velocity * blend_s / 2.0, lo), hi)
    if abs(target - base) < 1e-9:
        return None
    aid, label = owner
    e = TransitionElement(track=track, label=label, action_id=aid, start_s=t,
                          duration_s=blend_s, value=target, curve=EASE_OUT,
                          tags={"live": "settle"})
    if not brep.skeleton.is_signal(track):
        e.start_tension = e.end_tension = state.tension
    e.note("value", Provenance("LiveSettle", PROV_CHANNEL, str(label),
                               f"{why}: from {state.velocity:+.3f}/s to rest in {blend_s:g} s"))
    return e


def match_start_velocity(brep: BRep, e: TransitionElement, v0: float, velocity: float,
                         max_slope: float, why: str) -> bool:
    """Choose ``e``'s start tangent so it leaves ``v0`` with ``velocity`` (6.1.2: the
    initial slope of the progress is pR0 / tR0). The slope is clamped to +-max_slope and
    halved until the curve stays within the track's limits. True if the curve changed."""
    if e.duration_s <= 0 or e.value is None:
        return False
    span = e.value - v0
    if abs(span) < 1e-9:
        return False
    want = velocity * e.duration_s / span
    c = e.curve
    have = slope_at(c, 0.0)
    if abs(want - have) < 1e-6:
        return False
    want = min(max(want, -max_slope), max_slope)
    t_r0 = c.t_r0 if c.t_r0 >= 0.3 else 0.3
    lo, hi = brep.skeleton.limits(e.track)
    for _ in range(6):
        try:
            cand = Hermite2D(t_r0, want * t_r0, c.t_r1, c.p_r1)
        except CurveError:
            return False
        if within_limits(cand, v0, span, lo, hi):
            e.curve = cand
            e.note("curve", Provenance("LiveBlend", PROV_CHANNEL, str(e.label),
                                       f"{why}: start tangent for {velocity:+.3f}/s"))
            return True
        want *= 0.5
    return False


#: the normalised times at which a matched start is checked against the joint limits
LIMIT_TAUS = np.linspace(0.0, 1.0, 65)
LIMIT_TAUS.setflags(write=False)
#: how far inside the tolerance the exact progress range must lie to decide without samples
_RANGE_MARGIN = 1e-10


def within_limits(curve: Hermite2D, v0: float, span: float, lo: float, hi: float) -> bool:
    """Whether ``v0 + span p(tau)`` stays within [lo, hi] (1e-9 tolerance) at the 65
    :data:`LIMIT_TAUS`: the check of a matched start (:func:`match_start_velocity`).

    Fast path: the exact range of the progress over the whole curve (its ends and the
    extrema of H_p, :func:`progress_range`) bounds every sample, so when that range lies
    within the limits by :data:`_RANGE_MARGIN` (far above float rounding) so do the samples
    and the answer is the same without sampling. Otherwise (a curve that reaches a limit)
    the samples decide: :func:`within_limits_sampled`."""
    if abs(curve.p_r0) + abs(curve.p_r1) < 1e3:
        p_lo, p_hi = progress_range(curve.p_r0, curve.p_r1)
        a, b = v0 + span * p_lo, v0 + span * p_hi
        if (min(a, b) >= lo - 1e-9 + _RANGE_MARGIN
                and max(a, b) <= hi + 1e-9 - _RANGE_MARGIN):
            return True
    return within_limits_sampled(curve, v0, span, lo, hi)


def within_limits_sampled(curve: Hermite2D, v0: float, span: float, lo: float, hi: float
                          ) -> bool:
    """:func:`within_limits` by sampling the curve at :data:`LIMIT_TAUS` (the reference)."""
    vals = v0 + span * curve.progress(LIMIT_TAUS)
    return float(vals.min()) >= lo - 1e-9 and float(vals.max()) <= hi + 1e-9


def progress_range(p_r0: float, p_r1: float) -> tuple[float, float]:
    """Least and greatest H_p(u) over u in [0, 1] (eq 6.2): the ends (0 and 1) and where
    dH_p/du = 3 a u^2 + 2 b u + c vanishes inside. The time curve maps [0, 1] onto [0, 1]
    monotonically, so this is the range of the progress over the element."""
    a, b, c = _coeffs(p_r0, p_r1)
    vals = [0.0, _h(p_r0, p_r1, 1.0)]
    qa, qb = 3.0 * a, 2.0 * b
    if abs(qa) < 1e-12:
        if abs(qb) > 1e-12:
            vals.append(_h(p_r0, p_r1, min(max(-c / qb, 0.0), 1.0)))
    else:
        disc = qb * qb - 4.0 * qa * c
        if disc >= 0:
            sq = math.sqrt(disc)
            for u in ((-qb - sq) / (2 * qa), (-qb + sq) / (2 * qa)):
                vals.append(_h(p_r0, p_r1, min(max(u, 0.0), 1.0)))
    return min(vals), max(vals)
