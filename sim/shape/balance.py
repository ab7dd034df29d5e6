"""Kinematic balance (thesis 5.3): the centre of mass over a chosen point of the support.

The support polygon is the convex hull of the soles of the stance feet (the thesis's foot
monitor points). The balance point is the support centre (between the two sole centres, or
under the dominant foot when it alone carries the weight) plus the requested offset:
``balance_x_m`` forward and ``balance_y_m`` to the left, in the frame of the stance (x
perpendicular to the ankle line). One foot is the *root* (dominant) foot and balance acts
through it only: the X and Z error of the COM projection tilts the root ankle's pitch and roll
(the thesis's Z and X ankle axes), and the lower-body solver (:mod:`aer_robot.sim.shape.lower_body`)
places everything else so that the other foot stays rooted. Driving only one ankle, not both
ankles and hips as Wooten's controller did, is what keeps the feet from sliding or sinking
when the angles are set kinematically.

Two uses, as in the thesis:

- **Pose solving** (:func:`balance_search`): a direct search for the two ankle offsets that
  put the COM projection on the balance point (Newton steps on a finite-difference Jacobian,
  then Broyden updates), run inside the body shape solver.
- **Motion generation** (:class:`KinematicBalanceController`): feedback over time steps. Each
  step the planned pose's own ankle offsets (what the plan's leg angles imply) plus an
  integral of the COM error give the root ankle offsets; the lower-body solver returns the leg
  angles for the feet where they actually are. The rehearsal simulator calls ``step`` from a
  reactive controller's ``before_step`` (7.5) and sends the returned angles to the leg servos;
  with the sticky ground (7.7) this gives the lower-body adjustments a dynamic setting.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.robot_config import RobotConfig
from aer_robot.sim.errors import bad_argument
from aer_robot.sim.models import RobotModel
from aer_robot.sim.shape.body import ShapeBody, convex_hull, rz, shape_body
from aer_robot.sim.shape.lower_body import (
    LowerBodyGoal,
    LowerBodySolution,
    heading,
    solve_lower_body,
)

#: the balance search stops when the COM projection is this close to the balance point, m
BALANCE_TOL_M = 1e-4
#: largest ankle offset the search or the controller will use, rad
MAX_OFFSET_RAD = 0.5
#: a free foot this much higher than the root foot is lifted, not rooted (aer_robot.sim.feet's
#: convention for stance feet), m
LIFT_HEIGHT_M = 5e-3


def stance_of(dominant: float) -> tuple[str, tuple[str, ...]]:
    """(root foot, stance feet) for the ``dominant_foot`` signal: -1 right, 0 both, +1 left.

    Both feet on the ground still need a root foot for the lower-body solver: the right one
    (an arbitrary, documented choice; the result does not depend on it while both are planted).
    """
    if dominant >= 0.5:
        return "l", ("l",)
    if dominant <= -0.5:
        return "r", ("r",)
    return "r", ("l", "r")


def support_centre(body: ShapeBody, feet: Mapping[str, tuple[FloatArray, FloatArray]],
                   stance: tuple[str, ...]) -> FloatArray:
    """World xy of the support centre: the mean of the stance feet's sole centres."""
    pts = [p + r @ body.legs[s].sole_m.mean(axis=0) for s, (p, r) in feet.items()
           if s in stance]
    out: FloatArray = np.mean(pts, axis=0)[:2]
    return out


def balance_point(body: ShapeBody, feet: Mapping[str, tuple[FloatArray, FloatArray]],
                  stance: tuple[str, ...], forward_m: float, left_m: float) -> FloatArray:
    """World xy of the requested COM projection (support centre + offset in stance frame)."""
    c = support_centre(body, feet, stance)
    yaw = heading(dict(feet))
    cy, sy = math.cos(yaw), math.sin(yaw)
    out: FloatArray = c + np.array([cy * forward_m - sy * left_m, sy * forward_m + cy * left_m])
    return out


def support_polygon(body: ShapeBody, feet: Mapping[str, tuple[FloatArray, FloatArray]],
                    stance: tuple[str, ...]) -> FloatArray:
    pts = [(p + (r @ body.legs[s].sole_m.T).T)[:, :2] for s, (p, r) in feet.items()
           if s in stance]
    return convex_hull(np.concatenate(pts))


@dataclass
class BalanceResult:
    goal: LowerBodyGoal
    lower: LowerBodySolution
    com: FloatArray
    error_m: float
    evaluations: int
    notes: list[str] = field(default_factory=list)


def _evaluate(body: ShapeBody, q: FloatArray, goal: LowerBodyGoal,
              free_angles: list[float] | None) -> tuple[LowerBodySolution, FloatArray]:
    sol = solve_lower_body(body, goal, free_angles)
    for j, v in sol.angles.items():
        q[j] = v
    body.set_pose(q, sol.pelvis_pos, sol.pelvis_rot)
    return sol, body.com()[:2]


def balance_search(body: ShapeBody, q: FloatArray, goal: LowerBodyGoal, target_xy: FloatArray,
                   *, free_angles: list[float] | None = None, max_evaluations: int = 16
                   ) -> BalanceResult:
    """Find the root ankle offsets putting the COM projection on ``target_xy`` (5.3).

    ``q`` (DOF order, rad) holds the upper body; its leg entries are overwritten with the
    solution, and ``body``'s MjData is left at the solved pose.
    """
    alpha = np.array(goal.ankle_offset_rad, dtype=np.float64)
    evals = 0

    def f(al: FloatArray) -> tuple[LowerBodySolution, FloatArray, LowerBodyGoal]:
        nonlocal evals
        evals += 1
        g = replace(goal, ankle_offset_rad=(float(al[0]), float(al[1])))
        sol, com = _evaluate(body, q, g, free_angles)
        return sol, com - target_xy, g

    sol, err, g = f(alpha)
    jac = np.zeros((2, 2))
    h = 1e-3
    have_fd = False
    while float(np.linalg.norm(err)) > BALANCE_TOL_M and evals < max_evaluations:
        if not have_fd:
            for k in range(2):
                dal = alpha.copy()
                dal[k] += h
                _, e2, _ = f(dal)
                jac[:, k] = (e2 - err) / h
            have_fd = True
        try:
            step = -np.linalg.solve(jac, err)
        except np.linalg.LinAlgError:
            break
        new = np.clip(alpha + step, -MAX_OFFSET_RAD, MAX_OFFSET_RAD)
        sol_n, err_n, g_n = f(new)
        dx, df = new - alpha, err_n - err
        if float(dx @ dx) > 0:
            jac += np.outer(df - jac @ dx, dx) / float(dx @ dx)  # Broyden
        alpha, sol, err, g = new, sol_n, err_n, g_n
    if evals and float(np.linalg.norm(err)) > BALANCE_TOL_M:
        # leave the MjData at the returned solution
        _evaluate(body, q, g, free_angles)
    return BalanceResult(g, sol, body.com(), float(np.linalg.norm(err)), evals, list(sol.notes))


# ---------------------------------------------------------------------------------------
# The per-step controller for rehearsal (motion generation)
# ---------------------------------------------------------------------------------------


def implied_goal(body: ShapeBody, q_plan: FloatArray,
                 feet: Mapping[str, tuple[FloatArray, FloatArray]], root: str,
                 free_lifted: bool) -> LowerBodyGoal:
    """The lower-body goal that reproduces the planned leg angles with the root foot where
    it is: its knee bends, root ankle offsets and pelvis X/Y/Z relative to the stance."""
    body.set_pose(q_plan, np.zeros(3), np.eye(3))
    leg = body.legs[root]
    p_f = body.body_pos(leg.foot_body)
    r_f = body.body_rot(leg.foot_body)
    hip_local = leg.hip_offset_m
    a_w, r_w = feet[root]
    r_p = r_w @ r_f.T
    p_p = a_w - r_p @ p_f
    hip = p_p + r_p @ hip_local
    u = r_w.T @ (hip - a_w)
    u /= float(np.linalg.norm(u))
    alpha_r = -math.asin(max(-1.0, min(1.0, float(u[1]))))
    alpha_p = math.atan2(float(u[0]), float(u[2]))
    rel = rz(heading(dict(feet))).T @ r_p
    # rel = Rz(y) Rx(z) Ry(x): x = atan2(-m20, m22)... (ZXY Euler)
    pz = math.asin(max(-1.0, min(1.0, float(rel[2, 1]))))
    px = math.atan2(-float(rel[2, 0]), float(rel[2, 2]))
    py = math.atan2(-float(rel[0, 1]), float(rel[1, 1]))
    knees = {s: float(q_plan[lg.knee_dof]) for s, lg in body.legs.items()}
    return LowerBodyGoal(feet=dict(feet), root=root, knee_rad=knees,
                         ankle_offset_rad=(alpha_p, alpha_r), pelvis_x_rad=px,
                         pelvis_y_rad=py, pelvis_z_rad=pz, free_lifted=free_lifted)


class KinematicBalanceController:
    """Feedback balance for rehearsal (5.3, 7.5): call :meth:`step` once per control step.

    Args:
        robot: robot name, config path or :class:`~aer_robot.sim.models.RobotModel` (must have
        legs).
        gain_per_s: integral gain, 1/s: the COM error (m) divided by the root leg's length
            (m) times this gain is the ankle-offset rate (rad/s).
        max_offset_rad: the feedback's ankle offsets are clipped to +-this.

    ``step(data, planned_q_rad, signals, dt_s)`` reads the live state (``data``: the
    simulator's MjData, read only: actual COM from body ``xipos``, actual foot frames), the
    planned joint angles at this step (DOF order, rad; shape (n_dofs,)) and the planned signal
    values (``balance_x_m``, ``balance_y_m``, ``dominant_foot``; missing ones are 0; with one
    dominant foot, the other is rooted unless it is more than 5 mm higher: lifted), and
    returns the lower-body joint angles (rad) by DOF name. Everything else of the plan is left
    alone. :meth:`reset` clears the integral (call it when a rehearsal starts).
    """

    def __init__(self, robot: RobotConfig | str | Path | RobotModel, *, gain_per_s: float = 6.0,
                 max_offset_rad: float = 0.3) -> None:
        if gain_per_s < 0:
            raise bad_argument("gain_per_s", gain_per_s, "a gain >= 0 (1/s)")
        if not 0 < max_offset_rad <= MAX_OFFSET_RAD:
            raise bad_argument("max_offset_rad", max_offset_rad, f"in (0, {MAX_OFFSET_RAD}]")
        self.body = shape_body(robot)
        if not self.body.has_legs:
            raise bad_argument("robot", self.body.robot.name,
                               "a floating-base robot with two legs")
        self.gain_per_s = gain_per_s
        self.max_offset_rad = max_offset_rad
        self.integral_rad = np.zeros(2)
        self.last_error_m = np.zeros(2)
        self._root = ""
        self._names = self.body.skeleton.dof_names

    def reset(self) -> None:
        self.integral_rad = np.zeros(2)
        self.last_error_m = np.zeros(2)
        self._root = ""

    def step(self, data: Any, planned_q_rad: FloatArray, signals: Mapping[str, float],
             dt_s: float) -> dict[str, float]:
        """One feedback step: the leg angles to command now (module and class doc)."""
        b = self.body
        m = b.robot.model
        feet = {s: (np.array(data.xpos[lg.foot_body]),
                    np.array(data.xmat[lg.foot_body]).reshape(3, 3))
                for s, lg in b.legs.items()}
        root, stance = stance_of(float(signals.get("dominant_foot", 0.0)))
        if root != self._root:  # the dominant foot changed: the integral belongs to it
            self.integral_rad = np.zeros(2)
            self._root = root
        # the rehearsal model may append bodies (sticky-ground anchors) after the robot's
        com = (np.asarray(m.body_mass) @ np.asarray(data.xipos)[: m.nbody]) / b.total_mass_kg
        target = balance_point(b, feet, stance, float(signals.get("balance_x_m", 0.0)),
                               float(signals.get("balance_y_m", 0.0)))
        err_w = target - com[:2]
        yaw = heading(feet)
        cy, sy = math.cos(yaw), math.sin(yaw)
        err = np.array([cy * err_w[0] + sy * err_w[1], -sy * err_w[0] + cy * err_w[1]])
        self.last_error_m = err
        q_plan = np.asarray(planned_q_rad, dtype=np.float64).copy()
        free = "l" if root == "r" else "r"
        # a free foot whose sole is off the floor is lifted: the IK does not root it
        lifted = len(stance) == 1 and float(
            (feet[free][0] - feet[root][0])[2]) > LIFT_HEIGHT_M
        goal = implied_goal(b, q_plan, feet, root, free_lifted=lifted)
        length = b.legs[root].ankle_hip_distance(goal.knee_rad[root])
        rate = self.gain_per_s * dt_s / max(length, 1e-3)
        self.integral_rad += rate * np.array([err[0], -err[1]])
        self.integral_rad = np.clip(self.integral_rad, -self.max_offset_rad,
                                    self.max_offset_rad)
        alpha = np.array(goal.ankle_offset_rad) + self.integral_rad
        goal = replace(goal, ankle_offset_rad=(float(alpha[0]), float(alpha[1])))
        free_angles = b.legs[free].full([float(q_plan[j]) for j in b.legs[free].joints])
        sol = solve_lower_body(b, goal, free_angles)
        return {self._names[j]: float(v) for j, v in sol.angles.items()}

    def solve_static(self, planned_q_rad: FloatArray, signals: Mapping[str, float]
                     ) -> tuple[dict[str, float], BalanceResult]:
        """Pose-solving mode (direct search) for the standing feet: leg angles that put the
        COM on the requested point for this upper body, and the search's result."""
        b = self.body
        root, stance = stance_of(float(signals.get("dominant_foot", 0.0)))
        q = np.asarray(planned_q_rad, dtype=np.float64).copy()
        goal = implied_goal(b, q, b.stand_feet, root, free_lifted=False)
        target = balance_point(b, b.stand_feet, stance, float(signals.get("balance_x_m", 0.0)),
                               float(signals.get("balance_y_m", 0.0)))
        res = balance_search(b, q, goal, target)
        return {self._names[j]: float(v) for j, v in res.lower.angles.items()}, res


__all__ = [
    "BALANCE_TOL_M", "BalanceResult", "KinematicBalanceController", "balance_point",
    "balance_search", "implied_goal", "stance_of", "support_centre", "support_polygon",
]
