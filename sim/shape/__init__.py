"""The body shape solver (thesis ch 5): kinematic balance (5.3), the analytic lower body
(5.4.1), torso shape classes and optimisation (5.4.2-5.4.4), arms and head (5.4.5-5.4.6),
shape sets (5.5, 5.7) and the default-posture blend (5.5.2), on the project's MuJoCo robots.
docs/shape.md describes it; ``BodyShapeSolver`` plugs into ``aer_robot.mpi.Planner``.
"""

from __future__ import annotations

from aer_robot.sim.shape.balance import KinematicBalanceController, balance_search
from aer_robot.sim.shape.refine import posture_text
from aer_robot.sim.shape.shapesets import ShapeSet, ShapeSetError, load_shape_set, shape_set_names
from aer_robot.sim.shape.solver import BodyShapeSolver, PoseSolution, ShapeSpec

__all__ = [
    "BodyShapeSolver", "KinematicBalanceController", "PoseSolution", "ShapeSet", "ShapeSetError",
    "ShapeSpec", "balance_search", "load_shape_set", "posture_text", "shape_set_names",
]
