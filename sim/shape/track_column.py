"""One track's values at given times, from a BRep's public element data (thesis 7.2).

The clearance filter (5.4.4) moves one element's value at a time; only that element's track
changes, so it re-evaluates that one column instead of re-compiling and re-sampling the
whole plan. :func:`track_values` repeats :meth:`aer_robot.brep.BRep.sample`'s value
arithmetic (the step fill, the curve bank's moving samples, the offsets) operation for
operation, so its column is bit-identical to the plan's; where a track's moves overlap (the
sampler's write order would matter) it answers ``None`` and the caller samples the plan.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.curves import CurveBank


def track_values(brep: Any, track: str, times_s: FloatArray) -> FloatArray | None:
    """``brep.sample(times_s).value`` of ``track`` (``times_s`` sorted ascending), or
    ``None`` where the track's elements overlap in the samples (the caller samples)."""
    t = times_s
    n_t = t.size
    elements = list(brep.tracks[track])
    value = float(brep.rest_value(track))
    out = np.full(n_t, value)
    if not elements:
        return out
    start = np.array([e.start_s for e in elements], dtype=np.float64)
    dur = np.array([e.duration_s for e in elements], dtype=np.float64)
    i_start = np.searchsorted(t, start, side="left")
    i_move_end = np.searchsorted(t, start + dur, side="left")
    if np.any(np.diff(i_start) < 0):
        return None  # out of time order: the sampler raises its own error
    # a move still running where the next element starts: the sampler's write order decides
    if np.any(i_move_end[:-1] > i_start[1:]):
        return None
    v0s: list[float] = []
    v1s: list[float] = []
    for e in elements:
        end_val = value if e.value is None else float(e.value)
        v0s.append(value)
        v1s.append(end_val)
        value = end_val
    v0 = np.array(v0s, dtype=np.float64)
    v1 = np.array(v1s, dtype=np.float64)
    # held and idle samples: the state after the latest element that has started
    for j in range(len(elements)):
        out[int(i_start[j]):] = v1[j]
    # moving samples through the element's curve (6.1)
    banks: dict[tuple[float, float, float, float], CurveBank] = {}
    for j, e in enumerate(elements):
        a, z = int(i_start[j]), int(i_move_end[j])
        if z <= a:
            continue
        tn = t[a:z].copy()
        tn -= start[j]
        tn *= 1.0 / dur[j]  # a moving element has dur > 0
        key = e.curve.as_tuple()
        bank = banks.get(key)
        if bank is None:
            bank = banks[key] = CurveBank([key])
        p = bank.progress(0, tn)
        moved = p * (v1[j] - v0[j])
        moved += v0[j]
        out[a:z] = moved
    # offset curves over each element's transition and hold
    for j, e in enumerate(elements):
        if not e.offsets:
            continue
        end = float(np.float64(e.end_s))
        a = int(i_start[j])
        z = int(np.searchsorted(t, end, side="right"))
        if z > a:
            elapsed = t[a:z] - start[j]
            span = float(end - start[j])
            for c in e.offsets:
                out[a:z] += c.evaluate(elapsed, span)
    return out


__all__ = ["track_values"]
