"""The torso's direction-set search (thesis 5.4.4, eq 5.6).

The torso is solved by optimisation over its amplitudes: the coronal, sagittal and
transverse spine amplitudes, the abdomen X offset and the two collar amplitudes. Each has a
Hermite penalty around its desired value (Fig 5.4); each wrist target adds a penalty on the
shoulder-to-target distance around the desired arm length; joint limits add a third kind.
The weighted sum is minimised by scipy's Powell (Brent line searches along the unit vectors).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Final

import numpy as np
from scipy.optimize import minimize

from aer_robot.arrays import FloatArray
from aer_robot.sim.shape.body import ShapeBody, rx, ry, rz
from aer_robot.sim.shape.lower_body import LowerBodyGoal
from aer_robot.sim.shape.params import ShapeValues, number
from aer_robot.sim.shape.penalty import Penalty, Side
from aer_robot.sim.shape.spine import TorsoMap

#: penalties of the amplitudes (sag, cor, tran, abx, collar Y, collar Z; amplitude units)
_AMP_SIDES: Final = (Side(0.25, 0.04, 1.5, 1.0), Side(0.25, 0.04, 1.5, 1.0),
                     Side(0.25, 0.04, 1.5, 1.0), Side(0.25, 0.04, 1.5, 1.0),
                     Side(0.3, 0.04, 2.0, 1.0), Side(0.3, 0.04, 2.0, 1.0))
_REACH_WEIGHT: Final = 6.0
_LIMIT_WEIGHT: Final = 10.0
_LIMIT_SCALE_RAD: Final = 0.05
#: full extension is not wanted: the reach penalty's desired length stops short of it
_MAX_ARM_FRACTION: Final = 0.97


class TorsoSearch:
    """The optimisation half of :class:`~aer_robot.sim.shape.solver.BodyShapeSolver`."""

    body: ShapeBody
    xtol: float
    ftol: float
    max_iterations: int
    _kappa: float

    def _optimise(self, q: FloatArray, tmap: TorsoMap, tidx: np.ndarray, base_t: FloatArray,
                  x_des: FloatArray, x_start: FloatArray, active: list[int],
                  pose: tuple[FloatArray, FloatArray],
                  com_target: FloatArray | None, reach: Mapping[str, FloatArray],
                  vals: ShapeValues, base_pelvis: FloatArray, goal: LowerBodyGoal | None,
                  fixed: tuple[np.ndarray, FloatArray]) -> tuple[FloatArray, int, int]:
        """The direction-set search of 5.4.4 over the active amplitude axes."""
        b = self.body
        lo, hi = b.lower_rad[tidx], b.upper_rad[tidx]
        mat = tmap.matrix
        pmat = tmap.pelvis
        pens = [Penalty(float(x_des[k]), _AMP_SIDES[k], _AMP_SIDES[k]) for k in range(6)]
        active_pens = [pens[k] for k in active]
        arms = [(b.arms[s].shoulder_joint, t, self._reach_penalty(vals, s), b.arms[s].reach_m)
                for s, t in reach.items()]
        xanchor = b.data.xanchor  # the shoulder centres: first shoulder joints' anchors
        qq = q.copy()
        p0, r0 = pose
        kappa = self._kappa
        hips = 0.5 * (p0 + r0 @ b.legs["l"].hip_offset_m + p0 + r0 @ b.legs["r"].hip_offset_m
                      ) if b.has_legs else p0
        use_pelvis = bool(np.any(pmat != 0)) and goal is not None
        x = x_des.copy()
        xa = np.array(active)
        # search in units of each penalty's width, so one unit step is alike on every axis
        scale = np.array([_AMP_SIDES[k].basin + _AMP_SIDES[k].side for k in active])

        def objective(zs: FloatArray) -> float:
            x[xa] = x_des[xa] + zs * scale
            t = base_t + mat @ x
            tc = np.minimum(np.maximum(t, lo), hi)
            over = t - tc
            obj = _LIMIT_WEIGHT * float(over @ over) / (_LIMIT_SCALE_RAD ** 2)
            for pen, xk in zip(active_pens, x[xa].tolist(), strict=True):
                obj += pen(xk)
            if not arms:  # only limits and shape: no kinematics needed
                return obj
            qq[tidx] = tc
            qq[fixed[0]] = fixed[1]
            if use_pelvis:
                dp = pmat @ (x - x_des)
                rot = r0 @ rz(float(dp[1])) @ rx(float(dp[2])) @ ry(float(dp[0]))
                pos = hips - rot @ (r0.T @ (hips - p0))
            else:
                pos, rot = p0, r0
            b.set_pose(qq, pos, rot)
            sx = sy = 0.0
            if com_target is not None:
                c = b.com()
                sx = (com_target[0] - c[0]) / kappa
                sy = (com_target[1] - c[1]) / kappa
            for jnt_id, target, pen, reach_m in arms:
                s = xanchor[jnt_id]
                dx, dy, dz = target[0] - s[0] - sx, target[1] - s[1] - sy, target[2] - s[2]
                obj += _REACH_WEIGHT * pen(math.sqrt(dx * dx + dy * dy + dz * dz) / reach_m)
            return obj

        z0 = (x_start[xa] - x_des[xa]) / scale
        res = minimize(objective, z0, method="Powell",
                       options={"xtol": self.xtol, "ftol": self.ftol,
                                "maxiter": self.max_iterations})
        x[xa] = x_des[xa] + res.x * scale
        return x.copy(), int(res.nit), int(res.nfev)

    def _reach_penalty(self, vals: ShapeValues, side: str) -> Penalty:
        want = min(number(vals, "RArmLen" if side == "r" else "LArmLen"), _MAX_ARM_FRACTION)
        want = max(want, 0.3)
        room = max(0.995 - want - 0.02, 0.005)
        return Penalty(want, below=Side(0.05, 0.02, 0.4, 2.0),
                       above=Side(0.02, 0.02, room, 8.0))


__all__ = ["TorsoSearch"]
