"""The shape solver's data (thesis 5.5.3): a pose's shape spec, its solution, the constants.

:class:`ShapeSpec` is one pose's shape data read from its properties (5.5.2, 7.4.2);
:class:`PoseSolution` the solved whole-body pose with its diagnostics; ``fingerprint``
keys identical shape data so a pose is solved once; ``weighted`` blends a default posture's
value by its weight (Table 5.5).
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.properties.base import Affine
from aer_robot.sim.shape.params import BY_NAME, ShapeValues

#: the thesis's character, whose metres the ``thesis`` frame uses
THESIS_HEIGHT_M: Final = 1.8
#: a wrist this far from its target after solving is reported
REACH_TOL_M: Final = 0.01
#: keep the balance point this far inside the support polygon's edge (the +-1 of the
#: normalised CentreOfMass offsets)
SUPPORT_MARGIN_M: Final = 0.01


@dataclass
class ShapeSpec:
    """One pose's shape data, read from its properties (or built directly)."""

    values: ShapeValues = field(default_factory=dict)     # the action's (canonical keys)
    default: ShapeValues = field(default_factory=dict)    # the character's default posture
    reach: dict[str, FloatArray] = field(default_factory=dict)  # "l"/"r" -> wrist target (m)
    look: FloatArray | None = None                        # point reacted to / looked at (m)
    signals: dict[str, float] = field(default_factory=dict)     # the pose's own signals
    balance_adjust: tuple[Affine, Affine] | None = None   # AdjustBalance (forward, left), m
    fixed: dict[str, float] = field(default_factory=dict)  # the pose's own joint values, rad
    notes: list[str] = field(default_factory=list)


@dataclass
class PoseSolution:
    """A solved pose with its diagnostics. Angles rad, lengths m, times s."""

    q_rad: FloatArray
    qpos: FloatArray
    signals: dict[str, float]
    amplitudes: FloatArray          # the solved action amplitudes (AMPLITUDES order)
    values: ShapeValues             # the final low-level vector (for refinement)
    iterations: int = 0             # direction-set iterations (0: no optimisation needed)
    evaluations: int = 0            # objective evaluations
    reach_error_m: dict[str, float] = field(default_factory=dict)
    com_m: FloatArray = field(default_factory=lambda: np.zeros(3))
    com_target_xy: FloatArray = field(default_factory=lambda: np.zeros(2))
    support: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    com_margin_m: float = 0.0       # distance of the COM projection inside the support
    feet_moved_m: float = 0.0       # largest displacement of a stance foot from its place
    warnings: list[str] = field(default_factory=list)
    solve_time_s: float = 0.0
    label: str = ""

    def angles(self, names: Sequence[str]) -> dict[str, float]:
        return {n: float(self.q_rad[i]) for i, n in enumerate(names)}


@dataclass(frozen=True)
class SolveStats:
    label: str
    solve_time_s: float
    iterations: int
    evaluations: int


def crc(text: str) -> int:
    return zlib.crc32(text.encode("utf-8")) & 0x7FFFFFFF


def fingerprint(spec: ShapeSpec) -> str:
    """A key identifying a spec's content (numbers rounded to 1e-9)."""
    def norm(v: object) -> object:
        if isinstance(v, float):
            return round(v, 9)
        if isinstance(v, np.ndarray):
            return tuple(round(float(x), 9) for x in v.ravel())
        if isinstance(v, dict):
            return tuple(sorted((k, norm(x)) for k, x in v.items()))
        if isinstance(v, Affine):
            return (round(v.scale, 9), round(v.offset, 9))
        if isinstance(v, (tuple, list)):
            return tuple(norm(x) for x in v)
        return v
    return repr((norm(spec.values), norm(spec.default), norm(spec.reach), norm(spec.look),
                 norm(spec.signals), norm(spec.balance_adjust), norm(spec.fixed),
                 tuple(spec.notes)))


def weighted(key: str, value: object, weight: float) -> Any:
    """A default-posture value at a blend weight: its deviation from neutral times weight."""
    k = BY_NAME[key]
    if k.kind != "number" or weight == 1.0:
        return value
    n = float(k.neutral)
    return n + weight * (float(value) - n)  # type: ignore[arg-type]



__all__ = ["REACH_TOL_M", "SUPPORT_MARGIN_M", "THESIS_HEIGHT_M", "PoseSolution", "ShapeSpec",
           "SolveStats", "crc", "fingerprint", "weighted"]
