"""Moves the servos can drive: a plan filter on planned joint speeds (issue 13.3; the
thesis's F filters, 7.4.3, with a robot's servos in mind).

A position-mode servo's torque falls linearly from its stall torque at rest to nothing at
its no-load speed, so a move planned near the no-load speed leaves no torque to accelerate
or hold the limb: the rehearsal finds it at the stall clamp. The filter therefore slows
every transition element whose planned peak speed (the move's size times its transition
curve's steepest slope over its duration) exceeds :data:`SPEED_MARGIN` of its servo's
no-load speed: the element's move is stretched to that speed and everything after it in
the plan moves back by the same time, so the actions stay in step.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Final

import numpy as np

from aer_robot.brep import BRep, Provenance

#: the largest planned peak speed, as a fraction of the servo's no-load speed (the rest of
#: the servo's torque accelerates and holds the limb)
SPEED_MARGIN: Final = 0.5
_T: Final = np.linspace(0.0, 1.0, 201)


def peak_slope(progress: np.ndarray) -> float:
    """The steepest slope of a sampled progress curve over normalised time (1: linear)."""
    return float(np.max(np.abs(np.diff(progress))) * (progress.size - 1))


def slow_to_servos(brep: BRep, no_load_rad_s: Mapping[str, float],
                   margin: float = SPEED_MARGIN) -> list[str]:
    """Stretch the moves planned faster than ``margin`` x their servo's no-load speed
    (module doc); returns one warning per stretched element."""
    warnings: list[str] = []
    slopes: dict[tuple[float, float, float, float], float] = {}
    dofs = [n for n in brep.skeleton.dof_names if no_load_rad_s.get(n, 0.0) > 0.0]
    elements = sorted((e for n in dofs for e in brep.tracks[n]),
                      key=lambda e: (e.start_s, e.track))
    for e in elements:
        if e.value is None or e.duration_s <= 0.0:
            continue
        key = e.curve.as_tuple()
        slope = slopes.get(key)
        if slope is None:
            slope = slopes[key] = peak_slope(e.curve.progress(_T))
        size = abs(e.value - brep.start_value(e))
        limit = margin * no_load_rad_s[e.track]
        peak = size * slope / e.duration_s
        if peak <= limit * (1 + 1e-9):
            continue
        need_s = size * slope / limit
        delta = need_s - e.duration_s
        move_end = e.start_s + e.duration_s
        brep.shift_from(move_end, delta)
        e.duration_s = need_s
        e.note("duration_s", Provenance(
            "ServoSpeed", "planner", str(e.label),
            f"peak {peak:.2f} rad/s > {margin:.0%} of the servo's no-load speed: "
            f"{need_s - delta:.3f} -> {need_s:.3f} s"))
        warnings.append(f"{e.label}: {e.track} planned at {peak:.2f} rad/s, over "
                        f"{margin:.0%} of its servo's {no_load_rad_s[e.track]:.2f} rad/s "
                        f"no-load speed: slowed to {need_s:.3f} s (later moves {delta:+.3f} s)")
    brep.touched()
    return warnings


__all__ = ["SPEED_MARGIN", "peak_slope", "slow_to_servos"]
