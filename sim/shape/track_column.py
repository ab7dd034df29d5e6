"""One track's values at given times, from a BRep's public element data (thesis 7.2).

The clearance filter (5.4.4) moves one element's value at a time; only that track changes,
so it re-evaluates one column instead of re-compiling and re-sampling the whole plan.
:class:`TrackColumns` repeats :meth:`aer_robot.brep.BRep.sample`'s value arithmetic (step
fill, the curve bank's moving samples, offsets) operation for operation, bit-identical,
keeping the value-free progress and offset arrays per track; where a track's moves overlap
(the sampler's write order would matter) it answers ``None`` and the caller samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.curves import CurveBank


@dataclass(frozen=True)
class _Layout:
    """What of a track's column does not depend on its values: per element the sample where
    it starts, its moving samples' progress, its offsets' arrays."""

    key: tuple[Any, ...]
    i_start: list[int]
    moving: list[tuple[int, int, FloatArray] | None]
    offsets: list[tuple[int, int, list[FloatArray]]]


def _key(elements: list[Any]) -> tuple[Any, ...]:
    # the objects themselves (frozen curves, offset tuples): compared by identity first
    return tuple((e, e.start_s, e.duration_s, e.hold_s, e.curve, e.offsets) for e in elements)


def _layout(elements: list[Any], t: FloatArray) -> _Layout | None:
    start = np.array([e.start_s for e in elements], dtype=np.float64)
    dur = np.array([e.duration_s for e in elements], dtype=np.float64)
    i_start = np.searchsorted(t, start, side="left")
    i_move_end = np.searchsorted(t, start + dur, side="left")
    if np.any(np.diff(i_start) < 0):
        return None  # out of time order: the sampler raises its own error
    # a move still running where the next element starts: the sampler's write order decides
    if np.any(i_move_end[:-1] > i_start[1:]):
        return None
    banks: dict[tuple[float, float, float, float], CurveBank] = {}
    moving: list[tuple[int, int, FloatArray] | None] = []
    offsets: list[tuple[int, int, list[FloatArray]]] = []
    for j, e in enumerate(elements):
        a, z = int(i_start[j]), int(i_move_end[j])
        if z <= a:
            moving.append(None)
        else:  # the curve bank's progress (6.1), as the sampler computes it
            tn = t[a:z].copy()
            tn -= start[j]
            tn *= 1.0 / dur[j]  # a moving element has dur > 0
            key = e.curve.as_tuple()
            bank = banks.get(key)
            if bank is None:
                bank = banks[key] = CurveBank([key])
            moving.append((a, z, bank.progress(0, tn)))
        if e.offsets:  # offset curves over the element's transition and hold
            end = float(np.float64(e.end_s))
            zo = int(np.searchsorted(t, end, side="right"))
            if zo > a:
                elapsed = t[a:zo] - start[j]
                span = float(end - start[j])
                offsets.append((a, zo, [c.evaluate(elapsed, span) for c in e.offsets]))
    return _Layout(_key(elements), [int(i) for i in i_start], moving, offsets)


class TrackColumns:
    """Columns of ``brep.sample(times_s).value`` one track at a time (``times_s`` sorted
    ascending), each track's value-free arrays kept while its elements keep their times,
    durations, curves and offsets."""

    def __init__(self, brep: Any, times_s: FloatArray) -> None:
        self.brep = brep
        self.times_s = np.asarray(times_s, dtype=np.float64)
        self._layouts: dict[str, _Layout | None] = {}
        #: per track, the rest value, element states (start, end value) and column last given
        self._last: dict[str, tuple[float, list[tuple[float, float]], FloatArray]] = {}

    def values(self, track: str) -> FloatArray | None:
        """The track's column, or ``None`` where its elements overlap in the samples. After
        the first call only the samples of elements whose start or end value changed are
        computed again (each sample is one element's: the moves do not overlap)."""
        t = self.times_s
        elements = list(self.brep.tracks[track])
        rest = float(self.brep.rest_value(track))
        if not elements:
            return np.full(t.size, rest)
        lay = self._layouts.get(track)
        if lay is None or lay.key != _key(elements):
            lay = self._layouts[track] = _layout(elements, t)
            self._last.pop(track, None)
        if lay is None:
            return None
        states: list[tuple[float, float]] = []
        value = rest
        for e in elements:
            v0 = value
            value = value if e.value is None else float(e.value)
            states.append((v0, value))
        ends = [*lay.i_start[1:], t.size]
        last = self._last.get(track)
        if last is None or last[0] != rest:
            out = np.full(t.size, rest)
            changed = range(len(elements))
            lo, hi = 0, t.size
        else:
            out = last[2].copy()
            changed, lo, hi = range(0), 0, 0
            diff = [j for j, (x, y) in enumerate(zip(last[1], states, strict=True)) if x != y]
            if diff:
                changed = range(diff[0], diff[-1] + 1)
                lo, hi = lay.i_start[diff[0]], ends[diff[-1]]
        # held and idle samples: the state after the latest element that has started; the
        # moving samples through the curve between the previous state and the element's
        for j in changed:
            v0, v1 = states[j]
            out[lay.i_start[j]:ends[j]] = v1
            move = lay.moving[j]
            if move is not None:
                ma, mz, p = move
                moved = p * (v1 - v0)
                moved += v0
                out[ma:mz] = moved
        if changed:  # the offsets, in the sampler's order, over the samples computed again
            for a, z, waves in lay.offsets:
                wa, wz = max(a, lo), min(z, hi)
                if wa < wz:
                    for w in waves:
                        out[wa:wz] += w[wa - a:wz - a]
        self._last[track] = (rest, states, out)
        return out.copy()


def track_values(brep: Any, track: str, times_s: FloatArray) -> FloatArray | None:
    """``brep.sample(times_s).value`` of ``track`` (``times_s`` sorted ascending), or
    ``None`` where the track's elements overlap in the samples (the caller samples)."""
    return TrackColumns(brep, times_s).values(track)


__all__ = ["TrackColumns", "track_values"]
