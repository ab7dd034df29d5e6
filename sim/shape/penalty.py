"""Penalty functions of the torso optimisation (thesis 5.4.4, Fig 5.4, eq 5.6).

A penalty is zero at its desired value and rises on each side along a basin and a side cubic
Hermite segment, then a straight line; the sides have their own widths and heights (an
asymmetric penalty). The objective is their weighted sum (eq 5.6). Scalar Python, no numpy:
the optimiser calls it a few hundred times a pose. Notes: docs/shape.md, "sim/shape/penalty.py".
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


def _hermite(t: float, p0: float, m0: float, p1: float, m1: float, h: float) -> float:
    """Cubic Hermite on [0, 1] with slopes m0, m1 per unit of x over a segment of width h."""
    t2 = t * t
    t3 = t2 * t
    return ((2 * t3 - 3 * t2 + 1) * p0 + (t3 - 2 * t2 + t) * h * m0
            + (-2 * t3 + 3 * t2) * p1 + (t3 - t2) * h * m1)


@dataclass(frozen=True)
class Side:
    """One side of a penalty: basin width and height, then side width and height.

    Widths are in the parameter's unit; heights are penalty values at the segment ends.
    """

    basin: float = 0.3
    basin_height: float = 0.05
    side: float = 1.5
    side_height: float = 1.0

    def __post_init__(self) -> None:
        if min(self.basin, self.side) <= 0:
            raise ValueError(f"penalty widths must be > 0, got basin {self.basin}, "
                             f"side {self.side}")
        if not 0 <= self.basin_height < self.side_height:
            raise ValueError("penalty heights must satisfy 0 <= basin_height < side_height, "
                             f"got {self.basin_height}, {self.side_height}")
        # Fritsch-Carlson: the side segment rises monotonically when its end slopes, relative
        # to its secant, stay inside the circle of radius 3.
        secant = (self.side_height - self.basin_height) / self.side
        alpha = 1.5 * self.basin_height / self.basin / secant
        if alpha * alpha + 4.0 > 9.0:
            raise ValueError(f"penalty side too flat for its basin (basin slope / side secant "
                             f"= {alpha:.2f} > {5 ** 0.5:.2f}): widen the basin or raise the side")

    def value(self, u: float) -> float:
        """Penalty at distance u >= 0 from the desired value."""
        b, hb, s, hs = self.basin, self.basin_height, self.side, self.side_height
        m_basin = 1.5 * hb / b        # slope where the basin meets the side
        m_side = 2.0 * (hs - hb) / s  # slope at the outer end of the side (steepening)
        if u <= b:
            return _hermite(u / b, 0.0, 0.0, hb, m_basin, b)
        if u <= b + s:
            return _hermite((u - b) / s, hb, m_basin, hs, m_side, s)
        return hs + m_side * (u - b - s)


@dataclass(frozen=True)
class Penalty:
    """Four Hermite segments around ``desired`` (Fig 5.4): ``below`` and ``above`` sides."""

    desired: float
    below: Side = Side()
    above: Side = Side()

    def __call__(self, x: float) -> float:
        u = x - self.desired
        return self.above.value(u) if u >= 0 else self.below.value(-u)


def weighted_sum(weights: Sequence[float], penalties: Sequence[Penalty],
                 values: Sequence[float]) -> float:
    """Eq 5.6: obj = sum_i w_i f_i(x_i)."""
    return sum(w * p(x) for w, p, x in zip(weights, penalties, values, strict=True))


__all__ = ["Penalty", "Side", "weighted_sum"]
