"""The lower-body goal of a pose and its balance (thesis 5.3, 5.4.1).

From the shape values and the pose's signals: the stance (dominant foot, width, lifted
foot), the knee bends, the pelvis angles and the balance point inside the support polygon
(BalanceX/Z, the normalised CentreOfMass offsets, AdjustBalance); then the direct search for
the root ankle offsets that puts the centre of mass over it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import replace

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.sim.shape.balance import balance_point, balance_search, stance_of, support_polygon
from aer_robot.sim.shape.body import ShapeBody, inside_margin_m
from aer_robot.sim.shape.lower_body import LowerBodyGoal, heading
from aer_robot.sim.shape.params import ShapeValues, number
from aer_robot.sim.shape.solution import SUPPORT_MARGIN_M, ShapeSpec
from aer_robot.skeleton import Skeleton


class LowerGoal:
    """The lower-body half of :class:`~aer_robot.sim.shape.solver.BodyShapeSolver`."""

    body: ShapeBody
    skeleton: Skeleton
    _last_goal: LowerBodyGoal | None

    def _lower_goal(self, vals: ShapeValues, sig: Mapping[str, float], spec: ShapeSpec,
                    pelvis_extra: FloatArray
                    ) -> tuple[LowerBodyGoal | None, tuple[str, ...], FloatArray | None]:
        b = self.body
        if not b.has_legs:
            return None, (), None
        dom = float(sig.get("dominant_foot", number(vals, "DominantFoot")))
        root, stance = stance_of(dom)
        width = float(sig.get("stance_width_m", number(vals, "StanceWidth")))
        lift = max(0.0, number(vals, "LiftFoot")) if len(stance) == 1 else 0.0
        feet = {}
        yaw = heading(dict(b.stand_feet))
        lateral = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        for s, (p, r) in b.stand_feet.items():
            up = np.array([0.0, 0.0, lift if s not in stance else 0.0])
            feet[s] = (p + (0.5 if s == "l" else -0.5) * width * lateral + up, r)
        knees = {"l": float(sig.get("l_knee_bend_rad", number(vals, "lKnee"))),
                 "r": float(sig.get("r_knee_bend_rad", number(vals, "rKnee")))}
        knees = {k: max(0.0, v) for k, v in knees.items()}
        goal: LowerBodyGoal | None = LowerBodyGoal(feet=feet, root=root, knee_rad=knees)
        goal = self._with_pelvis(goal, vals, sig, pelvis_extra)
        # balance point
        poly = support_polygon(b, feet, stance)
        centre = balance_point(b, feet, stance, 0.0, 0.0)
        fwd_m = number(vals, "BalanceX")
        left_m = number(vals, "BalanceZ")
        cz, cx = number(vals, "CentreOfMassZ"), number(vals, "CentreOfMassX")
        if cz or cx:
            fwd_m += cz * self._extent(poly, centre, yaw, 1.0 if cz > 0 else -1.0, 0.0,
                                       "balance_x_m")
            left_m += cx * self._extent(poly, centre, yaw, 0.0, 1.0 if cx > 0 else -1.0,
                                        "balance_y_m")
        if spec.balance_adjust is not None:
            fwd_m = spec.balance_adjust[0](fwd_m)
            left_m = spec.balance_adjust[1](left_m)
        fwd_m = float(sig.get("balance_x_m", fwd_m))
        left_m = float(sig.get("balance_y_m", left_m))
        target = balance_point(b, feet, stance, fwd_m, left_m)
        margin = inside_margin_m(poly, target)
        if margin < 0:
            spec.notes.append(f"balance point ({fwd_m:.3f}, {left_m:.3f}) m is outside the "
                              "support polygon: the robot would fall")
        return goal, stance, target

    def _extent(self, poly: FloatArray, centre: FloatArray, yaw: float, fx: float, fy: float,
                signal: str) -> float:
        """Usable distance (m) from the support centre to the polygon edge along a stance
        direction, less the margin and within the robot's balance signal limits."""
        d = np.array([math.cos(yaw) * fx - math.sin(yaw) * fy,
                      math.sin(yaw) * fx + math.cos(yaw) * fy])
        lo_t, hi_t = 0.0, 1.0
        while hi_t - lo_t > 1e-4:
            mid = 0.5 * (lo_t + hi_t)
            if inside_margin_m(poly, centre + mid * d) > SUPPORT_MARGIN_M:
                lo_t = mid
            else:
                hi_t = mid
        ext = lo_t
        if signal in self.skeleton.signal_names:
            s_lo, s_hi = self.skeleton.limits(signal)
            ext = min(ext, s_hi if (fx + fy) > 0 else -s_lo)
        return ext

    def _with_pelvis(self, goal: LowerBodyGoal | None, vals: ShapeValues,
                     sig: Mapping[str, float], extra: FloatArray) -> LowerBodyGoal | None:
        if goal is None:
            return None
        return replace(
            goal,
            pelvis_x_rad=float(sig.get("pelvis_pitch_rad", number(vals, "PelvisX") + extra[0])),
            pelvis_y_rad=float(sig.get("pelvis_twist_rad", number(vals, "PelvisY") + extra[1])),
            pelvis_z_rad=float(sig.get("pelvis_roll_rad", number(vals, "PelvisZ") + extra[2])))

    def _balance(self, q: FloatArray, goal: LowerBodyGoal | None,
                 target: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        b = self.body
        if goal is None or target is None:
            return np.array(b.stand_pelvis_pos), np.array(b.stand_pelvis_rot)
        warm = self._last_goal
        if warm is not None and warm.feet is goal.feet and warm.root == goal.root:
            goal = replace(goal, ankle_offset_rad=warm.ankle_offset_rad)
        res = balance_search(b, q, goal, target)
        self._last_goal = res.goal
        return res.lower.pelvis_pos, res.lower.pelvis_rot


__all__ = ["LowerGoal"]
