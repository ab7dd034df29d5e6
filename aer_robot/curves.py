"""Transition curves: the 2D Hermite transition function and offset curves (thesis 6.1).

A transition function maps normalised time ``t`` in [0, 1] to progress ``p`` through the
parametric cubic Hermite curve of eqs 6.1-6.4 (``u`` from ``t = H_t(u)`` by the analytic
cubic root, then ``p = H_p(u)``), vectorised so the BRep evaluates every element of every
track in one call. Tangent order follows the script's ``2DHermite tR0 pR0 tR1 pR1``.
Fig 6.7's preset uses ``tR1 = 0.5`` where the OCR reads 5 (docs/thesis-deviations.md);
more in docs/core.md, "aer_robot/curves.py".
"""

from __future__ import annotations

import math
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aer_robot.arrays import FloatArray
from aer_robot.errors import CurveError

_EPS_DEGENERATE: Final = 1e-9
_EPS_FOLD: Final = 1e-9


@dataclass(frozen=True)
class Hermite2D:
    """The four tangents of a 2D Hermite transition function (6.1.2).

    ``t_r0``/``t_r1`` shape the time curve, ``p_r0``/``p_r1`` the position curve. A set whose
    time curve folds back (``dH_t/du < 0`` somewhere in [0, 1]) raises :class:`CurveError`.
    """

    t_r0: float
    p_r0: float
    t_r1: float
    p_r1: float

    def __post_init__(self) -> None:
        for name in ("t_r0", "p_r0", "t_r1", "p_r1"):
            v = getattr(self, name)
            if not (math.isfinite(v) if type(v) is float else np.isfinite(v)):
                raise CurveError(f"tangent {name} must be finite, got {v!r}")
        check_no_foldback(self.t_r0, self.t_r1)

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (self.t_r0, self.p_r0, self.t_r1, self.p_r1)

    def progress(self, t_norm: ArrayLike) -> FloatArray:
        """Normalised progress p for normalised times t (clipped to [0, 1])."""
        t = np.asarray(t_norm, dtype=np.float64)
        tan = np.broadcast_to(np.asarray(self.as_tuple()), (*t.shape, 4))
        return hermite_progress(t, tan)

    @staticmethod
    def average(curves: list[Hermite2D]) -> Hermite2D:
        """Tangent-wise average (SetTransitionFunction AVG, 6.1.3).

        ``dH_t/du`` is linear in the tangents, so an average of curves that do not fold back
        does not fold back either.
        """
        arr = np.mean([c.as_tuple() for c in curves], axis=0)
        return Hermite2D(*(float(x) for x in arr))


def _time_coeffs(t_r0: ArrayLike, t_r1: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Coefficients (a, b, c) of H_t(u) = a u^3 + b u^2 + c u (eq 6.2 with tangents)."""
    r0 = np.asarray(t_r0, dtype=np.float64)
    r1 = np.asarray(t_r1, dtype=np.float64)
    return -2.0 + r0 + r1, 3.0 - 2.0 * r0 - r1, r0


def check_no_foldback(t_r0: float, t_r1: float) -> None:
    """Raise CurveError when the time curve t = H_t(u) is not monotone on [0, 1]."""
    # _time_coeffs in plain floats (the same operations; a tenth of the cost per curve)
    r0, r1 = float(t_r0), float(t_r1)
    a, b, c = -2.0 + r0 + r1, 3.0 - 2.0 * r0 - r1, r0
    # dH_t/du = 3a u^2 + 2b u + c; its minimum on [0, 1] is at an end or at the vertex.
    candidates = [0.0, 1.0]
    if abs(a) > _EPS_DEGENERATE:
        vertex = -b / (3.0 * a)
        if 0.0 < vertex < 1.0:
            candidates.append(vertex)
    worst_u = min(candidates, key=lambda u: 3 * a * u * u + 2 * b * u + c)
    worst = 3 * a * worst_u * worst_u + 2 * b * worst_u + c
    if worst < -_EPS_FOLD:
        raise CurveError(
            f"transition tangents tR0={t_r0:g}, tR1={t_r1:g} make the time curve fold back "
            f"(dt/du = {worst:.3g} at u = {worst_u:.3g}); 6.1.2 requires t = H_t(u) to be a "
            "function: use time tangents whose curve rises monotonically, e.g. in [0, 3]"
        )


def solve_u(t_norm: ArrayLike, t_r0: ArrayLike, t_r1: ArrayLike) -> FloatArray:
    """Solve t = H_t(u) for u in [0, 1], vectorised (eq 6.4).

    Uses the analytic root of the cubic (Cardano / trigonometric form), the quadratic formula
    or the line's root when the leading coefficients vanish, then two Newton polish steps so
    that nearly degenerate cubics keep full precision.
    """
    t = np.clip(np.asarray(t_norm, dtype=np.float64), 0.0, 1.0)
    a, b, c = _time_coeffs(t_r0, t_r1)
    a, b, c, t = np.broadcast_arrays(a, b, c, t)
    u = np.empty_like(t)

    cubic = np.abs(a) > _EPS_DEGENERATE
    quad = ~cubic & (np.abs(b) > _EPS_DEGENERATE)
    lin = ~cubic & ~quad

    if np.any(lin):
        cl = c[lin]
        u[lin] = np.where(np.abs(cl) > _EPS_DEGENERATE, t[lin] / np.where(cl == 0, 1, cl), t[lin])

    if np.any(quad):
        bq, cq, tq = b[quad], c[quad], t[quad]
        disc = np.maximum(cq * cq + 4.0 * bq * tq, 0.0)
        sq = np.sqrt(disc)
        # numerically stable pair of roots of b u^2 + c u - t = 0
        qv = -0.5 * (cq + np.copysign(sq, cq + (cq == 0)))
        with np.errstate(divide="ignore", invalid="ignore"):
            r1 = np.where(qv != 0, qv / bq, 0.0)
            r2 = np.where(qv != 0, -tq / qv, 0.0)
        u[quad] = _pick_in_unit(np.stack([r1, r2]))

    if np.any(cubic):
        ac, bc, cc, tc = a[cubic], b[cubic], c[cubic], t[cubic]
        bn, cn, dn = bc / ac, cc / ac, -tc / ac
        p = cn - bn * bn / 3.0
        q = 2.0 * bn**3 / 27.0 - bn * cn / 3.0 + dn
        half_q = q / 2.0
        disc = half_q * half_q + (p / 3.0) ** 3  # numpy squares by a product
        shift = -bn / 3.0
        roots = np.full((3, ac.size), np.nan)
        flat = np.abs(p) < 1e-12  # x^3 + q = 0: a (near) triple root
        roots[0, flat] = np.cbrt(-q[flat]) + shift[flat]
        one = ~flat & (disc > 0)
        if np.any(one):
            sd = np.sqrt(disc[one])
            roots[0, one] = np.cbrt(-q[one] / 2.0 + sd) + np.cbrt(-q[one] / 2.0 - sd) + shift[one]
        three = ~flat & ~one
        if np.any(three):
            p3 = p[three]
            m = 2.0 * np.sqrt(-p3 / 3.0)
            arg = np.clip(3.0 * q[three] / (p3 * m), -1.0, 1.0)
            theta = np.arccos(arg) / 3.0
            for k in range(3):
                roots[k, three] = m * np.cos(theta - 2.0 * np.pi * k / 3.0) + shift[three]
        u[cubic] = _pick_in_unit(roots)

    # Newton polish: H_t is monotone on [0, 1], so this converges from the analytic guess.
    for _ in range(2):
        f = ((a * u + b) * u + c) * u - t
        df = (3.0 * a * u + 2.0 * b) * u + c
        step = np.where(np.abs(df) > 1e-12, f / np.where(df == 0, 1, df), 0.0)
        u = np.clip(u - step, 0.0, 1.0)
    # the ends are exact whatever the conditioning of the cubic there
    return np.where(t >= 1.0, 1.0, np.where(t <= 0.0, 0.0, u))


def _pick_in_unit(roots: FloatArray) -> FloatArray:
    """Of candidate roots (k, n), the one per column that lies in (or nearest to) [0, 1]."""
    r = np.where(np.isfinite(roots), roots, np.inf)
    dist = np.maximum(-r, 0.0) + np.maximum(r - 1.0, 0.0)
    idx = np.argmin(dist, axis=0)
    chosen = np.take_along_axis(r, idx[None, :], axis=0)[0]
    return np.clip(np.where(np.isfinite(chosen), chosen, 0.0), 0.0, 1.0)


def solve_u_scalar(t_norm: float, t_r0: float, t_r1: float) -> float:
    """:func:`solve_u` for one time and one tangent pair, in plain float arithmetic.

    The same steps as the vectorised solver (the same branch, root formula, root choice and
    two Newton polish steps, operation for operation), without numpy's per-call overhead on
    one-element arrays (about 5 us here against 60-200 us): the splicer asks for single
    values. Results agree with :func:`solve_u` to a few ulp (the transcendental functions
    may round differently in the last bit; the Newton steps then agree), tested in
    tests/test_live_splice_fast.py.
    """
    try:
        return _solve_u_scalar(float(t_norm), float(t_r0), float(t_r1))
    except (ArithmeticError, ValueError):  # overflow in ** (numpy gives inf there): as there
        return float(solve_u(np.array([t_norm], dtype=np.float64), t_r0, t_r1)[0])


def _solve_u_scalar(t_norm: float, r0: float, r1: float) -> float:
    t = min(max(t_norm, 0.0), 1.0)
    a, b, c = -2.0 + r0 + r1, 3.0 - 2.0 * r0 - r1, r0
    if abs(a) > _EPS_DEGENERATE:
        bn, cn, dn = b / a, c / a, -t / a
        p = cn - bn * bn / 3.0
        q = 2.0 * bn**3 / 27.0 - bn * cn / 3.0 + dn
        half_q = q / 2.0
        disc = half_q * half_q + (p / 3.0) ** 3  # numpy squares by a product
        shift = -bn / 3.0
        roots: tuple[float, ...]
        if abs(p) < 1e-12:  # x^3 + q = 0: a (near) triple root
            roots = (math.cbrt(-q) + shift,)
        elif disc > 0:
            sd = math.sqrt(disc)
            roots = (math.cbrt(-q / 2.0 + sd) + math.cbrt(-q / 2.0 - sd) + shift,)
        else:
            m = 2.0 * math.sqrt(-p / 3.0)
            arg = min(max(3.0 * q / (p * m), -1.0), 1.0)
            theta = math.acos(arg) / 3.0
            roots = tuple(m * math.cos(theta - 2.0 * math.pi * k / 3.0) + shift
                          for k in range(3))
        u = _pick_in_unit_scalar(roots)
    elif abs(b) > _EPS_DEGENERATE:
        disc = max(c * c + 4.0 * b * t, 0.0)
        sq = math.sqrt(disc)
        qv = -0.5 * (c + math.copysign(sq, c + (1.0 if c == 0 else 0.0)))
        u = _pick_in_unit_scalar((qv / b, -t / qv) if qv != 0 else (0.0, 0.0))
    else:
        u = t / c if abs(c) > _EPS_DEGENERATE else t
    for _ in range(2):
        f = ((a * u + b) * u + c) * u - t
        df = (3.0 * a * u + 2.0 * b) * u + c
        step = f / df if abs(df) > 1e-12 else 0.0
        u = min(max(u - step, 0.0), 1.0)
    return 1.0 if t >= 1.0 else 0.0 if t <= 0.0 else u


def _pick_in_unit_scalar(roots: tuple[float, ...]) -> float:
    """:func:`_pick_in_unit` for one column: the first root in (or nearest to) [0, 1]."""
    best, best_d = math.inf, math.inf  # no finite root: 0, as there
    for x in roots:
        if math.isfinite(x):
            d = max(-x, 0.0) + max(x - 1.0, 0.0)
            if d < best_d:  # argmin: the first of equal distances
                best, best_d = x, d
    return min(max(best if math.isfinite(best) else 0.0, 0.0), 1.0)


def hermite_position(u: ArrayLike, p_r0: ArrayLike, p_r1: ArrayLike) -> FloatArray:
    """H_p(u) of eq 6.2: normalised position along the curve at parameter u."""
    uu = np.asarray(u, dtype=np.float64)
    u2 = uu * uu
    u3 = u2 * uu
    r0, r1 = np.asarray(p_r0), np.asarray(p_r1)
    return np.asarray((-2.0 * u3 + 3.0 * u2) + (u3 - 2.0 * u2 + uu) * r0 + (u3 - u2) * r1,
                      dtype=np.float64)


def hermite_progress(t_norm: ArrayLike, tangents: ArrayLike) -> FloatArray:
    """Progress p for normalised times, with tangents of shape (..., 4) = (tR0, pR0, tR1, pR1)."""
    tan = np.asarray(tangents, dtype=np.float64)
    u = solve_u(t_norm, tan[..., 0], tan[..., 2])
    return hermite_position(u, tan[..., 1], tan[..., 3])


#: The affordances of Figures 6.1-6.7 with the thesis's tangents (tR0, pR0, tR1, pR1).
PRESETS: Final[dict[str, Hermite2D]] = {
    "ease_in_out": Hermite2D(1, 0, 1, 0),  # Fig 6.1
    "linear": Hermite2D(0, 0, 0, 0),  # Fig 6.2a
    "semi_linear": Hermite2D(0.4, 0, 0.4, 0),  # Fig 6.2b
    "fast_start": Hermite2D(0.1, 2, 1, 0),  # Fig 6.3a
    "fast_start_soft": Hermite2D(0.5, 2, 0.5, 0.5),  # Fig 6.3b
    "fast_end": Hermite2D(2, 0, 0, 0.5),  # Fig 6.4a
    "fast_end_soft": Hermite2D(2, 0, 0.5, 0.5),  # Fig 6.4b
    "anticipation": Hermite2D(1, -2.5, 0.5, 0),  # Fig 6.5a
    "anticipation_late": Hermite2D(0, -2.5, 1, 0),  # Fig 6.5b
    "overshoot": Hermite2D(0.5, 0, 1, -1.5),  # Fig 6.6a
    "overshoot_late": Hermite2D(1, 0, 0.3, -2),  # Fig 6.6b
    "anticipation_overshoot": Hermite2D(1.5, -2, 0.5, -2),  # Fig 6.7 (see module doc)
}

DEFAULT_CURVE: Final = PRESETS["ease_in_out"]


def preset(name: str) -> Hermite2D:
    """A named affordance; raises CurveError listing the names when unknown."""
    try:
        return PRESETS[name]
    except KeyError:
        raise CurveError(
            f"unknown transition preset {name!r}; known: {', '.join(sorted(PRESETS))}"
        ) from None


OFFSET_KINDS: Final = ("sine",)


@dataclass(frozen=True)
class OffsetCurve:
    """An offset added to a transition (6.1.4), e.g. the old man's shake.

    ``value(t) = amplitude * sin(2 pi f (t - t0) + phase) * envelope`` over the element's
    transition and hold. The envelope ``sin(pi tau)`` (tau the element-normalised time) fades
    the offset in and out so it never makes the DOF jump at an element boundary; the thesis
    does not say how its sinusoid met the boundaries, so this is our choice.
    """

    amplitude: float
    frequency_hz: float
    phase_rad: float = 0.0
    kind: str = "sine"
    envelope: bool = True

    def __post_init__(self) -> None:
        if self.kind not in OFFSET_KINDS:
            raise CurveError(f"unknown offset curve kind {self.kind!r}; known: {OFFSET_KINDS}")
        if not (np.isfinite(self.amplitude) and np.isfinite(self.frequency_hz)):
            raise CurveError("offset curve amplitude and frequency must be finite")
        if self.frequency_hz < 0:
            raise CurveError(f"offset curve frequency must be >= 0 Hz, got {self.frequency_hz}")

    def evaluate(self, elapsed_s: ArrayLike, span_s: float) -> FloatArray:
        """Offset at times ``elapsed_s`` after the element start, the element lasting span_s."""
        e = np.asarray(elapsed_s, dtype=np.float64)
        wave = self.amplitude * np.sin(2.0 * np.pi * self.frequency_hz * e + self.phase_rad)
        if self.envelope and span_s > 0:
            wave = wave * np.sin(np.pi * np.clip(e / span_s, 0.0, 1.0))
        return np.asarray(wave, dtype=np.float64)


class CurveBank:
    """Fast evaluation of many samples on a few distinct curves: the sampling hot path.

    For each distinct tangent set, ``t = H_t(u)`` is tabulated on a uniform grid of u
    (``GRID`` + 1 points) and a query's u is the linearly interpolated inverse (np.interp's
    values, its cell found through a bucket grid: :class:`_Inverse`). Where the
    time curve is nearly flat (``dH_t/du < FLAT_SLOPE``, typically at an end whose time
    tangent is 0) interpolation is poor, so those samples take the analytic root of
    :func:`solve_u`; a curve that flattens in its interior takes one Newton step everywhere.
    The result agrees with the analytic root to better than 2e-7 in p (tested over the
    presets and random tangents), a 1/7000th of a Dynamixel encoder step for a 1 rad move,
    at a fraction of the analytic root's cost. Curves with H_t(u) = u (ease-in-out and
    every set with tR0 = tR1 = 1) need no solve at all. A table depends on the time tangents
    only, so tables are shared between banks (:meth:`time_table`; ``cache=False`` builds
    them afresh, with the same values).
    """

    GRID: Final = 16384
    FLAT_SLOPE: Final = 0.05
    #: how many time-curve tables are kept between banks (a table and its inverse: 1 MB)
    CACHE_SIZE: Final = 96

    def __init__(self, curves: list[tuple[float, float, float, float]], *,
                 cache: bool = True) -> None:
        self.curves = curves
        self._u = _grid_u(self.GRID)
        self._tables: list[_TableEntry] = [
            self.time_table(t_r0, t_r1) if cache else self._build_table(t_r0, t_r1)
            for t_r0, _, t_r1, _ in curves]

    @classmethod
    def time_table(cls, t_r0: float, t_r1: float) -> _TableEntry:
        """The tabulated time curve of a tangent pair, shared by every bank (a live take
        re-compiles its BRep after each change, with the same few time curves): built once
        and kept (least recently used first out, ``CACHE_SIZE``), read-only. Identical to a
        fresh :meth:`_build_table`: it depends on the time tangents only."""
        key = (float(t_r0), float(t_r1))
        with _TABLES_LOCK:
            if key in _TABLES:
                _TABLES.move_to_end(key)
                return _TABLES[key]
        entry = cls._build_table(*key)
        if entry is not None:
            entry[0].setflags(write=False)
            if entry[4] is not None:
                entry[4].freeze()
        with _TABLES_LOCK:
            _TABLES[key] = entry
            while len(_TABLES) > cls.CACHE_SIZE:
                _TABLES.popitem(last=False)
        return entry

    @classmethod
    def _build_table(cls, t_r0: float, t_r1: float) -> _TableEntry:
        a, b, c = (float(x) for x in _time_coeffs(t_r0, t_r1))
        if abs(a) < _EPS_DEGENERATE and abs(b) < _EPS_DEGENERATE:
            return None
        u = _grid_u(cls.GRID)
        table = ((a * u + b) * u + c) * u
        flat = ((3.0 * a * u + 2.0 * b) * u + c) < cls.FLAT_SLOPE
        n = flat.size
        head = int(np.argmin(flat)) if not flat.all() else n  # flat prefix length
        tail = int(np.argmin(flat[::-1])) if not flat.all() else n  # flat suffix length
        interior = bool(flat[head : n - tail].any()) or head + tail >= n
        t_lo = float(table[min(head, n - 1)])
        t_hi = float(table[max(n - 1 - tail, 0)])
        return (table, t_lo, t_hi, interior, _Inverse.build(table, u))

    def progress(self, curve_id: int, t_norm: FloatArray) -> FloatArray:
        """p at normalised times in [0, 1] (the sampler's moving samples)."""
        t_r0, p_r0, t_r1, p_r1 = self.curves[curve_id]
        entry = self._tables[curve_id]
        if entry is None:
            a, b, c = (float(x) for x in _time_coeffs(t_r0, t_r1))
            u = t_norm / c if abs(c) > _EPS_DEGENERATE else np.array(t_norm, dtype=np.float64)
            return _horner_p(u, p_r0, p_r1)
        table, t_lo, t_hi, interior, inverse = entry
        u = (np.interp(t_norm, table, self._u) if inverse is None
             else inverse.interp(t_norm, table, self._u))
        if interior:
            a, b, c = (float(x) for x in _time_coeffs(t_r0, t_r1))
            f = ((a * u + b) * u + c) * u - t_norm
            df = (3.0 * a * u + 2.0 * b) * u + c
            u = np.clip(u - f / np.maximum(df, 1e-12), 0.0, 1.0)
            edge = np.nonzero(df < self.FLAT_SLOPE)[0]
        elif t_lo > 0.0 or t_hi < 1.0:
            edge = np.nonzero((t_norm < t_lo) | (t_norm > t_hi))[0]
        else:
            edge = np.empty(0, dtype=np.int64)
        if edge.size:
            u[edge] = solve_u(t_norm[edge], t_r0, t_r1)
        return _horner_p(u, p_r0, p_r1)


class _Inverse:
    """``np.interp(x, table, u)`` on one increasing time table, bit for bit, without the
    binary search per query: x's bucket of a uniform grid of ``BUCKETS`` over [0, 1] names
    the table cell, or the two cells either side of the bucket's one table point (one
    comparison with ``split``); the other buckets (two or more points, the first, and the
    last, which also takes x >= 1, NaN and x < 0) go to np.interp itself. The cell's value is
    numpy's formula, ``slope[j] * (x - table[j]) + u[j]`` with numpy's slopes."""

    BUCKETS: Final = 1 << 16

    def __init__(self, cell: NDArray[np.int32], split: FloatArray, slope: FloatArray,
                 u_step: float | None) -> None:
        self.cell = cell  # per bucket: the cell below its start; -1: np.interp
        self.split = split  # per bucket: its one table point, else NaN (never >=)
        self.slope = slope  # numpy's (u[j+1] - u[j]) / (table[j+1] - table[j]); 0 at the end
        self.u_step = u_step  # u[j] = j * u_step exactly (None: read u)

    @classmethod
    def build(cls, table: FloatArray, u: FloatArray) -> _Inverse | None:
        if not bool(np.all(np.diff(table) > 0.0)) or table[0] != 0.0:
            return None  # numpy's ties and its left value: np.interp throughout
        m = cls.BUCKETS
        scaled = table * float(m)  # exact: m is a power of two
        top = m + 2
        # points <= b / m and points < (b + 1) / m, per bucket b (both sorted: counting)
        at_most = np.cumsum(np.bincount(np.minimum(np.ceil(scaled), top).astype(np.intp),
                                        minlength=top + 1))[:m]
        below_next = np.cumsum(np.bincount(np.minimum(np.floor(scaled), top).astype(np.intp),
                                           minlength=top + 1))[:m]
        cell = at_most - 1
        inside = below_next - at_most
        split = np.full(m + 1, np.nan)
        one = np.flatnonzero(inside == 1)
        split[one] = table[cell[one] + 1]
        cell = np.append(np.where(inside <= 1, cell, -1), -1)  # bucket m: x >= 1
        cell[0] = -1
        split[0] = np.nan
        slope = np.append((u[1:] - u[:-1]) / (table[1:] - table[:-1]), 0.0)
        step = 1.0 / (u.size - 1)
        exact = bool(np.array_equal(np.arange(u.size) * step, u))
        return cls(cell.astype(np.int32), split, slope, step if exact else None)

    def freeze(self) -> None:
        for a in (self.cell, self.split, self.slope):
            a.setflags(write=False)

    def interp(self, x: FloatArray, table: FloatArray, u: FloatArray) -> FloatArray:
        """np.interp(x, table, u) for the table this was built on."""
        # NaN and inf: a bucket out of range, clipped to np.interp's; their cell arithmetic
        # (replaced) may overflow
        with np.errstate(invalid="ignore", over="ignore"):
            b = (x * float(self.BUCKETS)).astype(np.intp)
            j = np.take(self.cell, b, mode="clip")
            j += x >= np.take(self.split, b, mode="clip")
            fallback = np.flatnonzero(j < 0)
            out = np.take(table, j, mode="clip")
            np.subtract(x, out, out=out)
            out *= np.take(self.slope, j, mode="clip")
            out += np.take(u, j, mode="clip") if self.u_step is None else j * self.u_step
        if fallback.size:
            out[fallback] = np.interp(x[fallback], table, u)
        return out


_TableEntry = tuple[FloatArray, float, float, bool, _Inverse | None] | None
#: CurveBank's time-curve tables by (tR0, tR1), least recently used first
_TABLES: OrderedDict[tuple[float, float], _TableEntry] = OrderedDict()
_TABLES_LOCK = threading.Lock()
_GRIDS: dict[int, FloatArray] = {}


def _grid_u(n: int) -> FloatArray:
    """The uniform grid of u of a curve bank (n + 1 points), shared and read-only."""
    g = _GRIDS.get(n)
    if g is None:
        g = np.linspace(0.0, 1.0, n + 1)
        g.setflags(write=False)
        _GRIDS[n] = g
    return g


def _horner_p(u: FloatArray, p_r0: float, p_r1: float) -> FloatArray:
    """H_p(u) of eq 6.2 in Horner form (scalar tangents): ((A u + B) u + C) u, in place."""
    out = u * (-2.0 + p_r0 + p_r1)
    out += 3.0 - 2.0 * p_r0 - p_r1
    out *= u
    out += p_r0
    out *= u
    return out
