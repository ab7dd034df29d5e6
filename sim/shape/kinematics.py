"""General limb kinematics on the MuJoCo model (thesis 5.4.1, 5.4.5: any arm and leg chain).

The shape solver's limbs are read from the model, not assumed: every hinge's axis and anchor
come from MuJoCo at the zero pose (``mj_kinematics``), so an elbow may bend about any axis,
hip and ankle joints may sit in one body or several. Two tools serve the arm and leg solvers:

- :class:`HingeReach`: the distance between two points on either side of one hinge (shoulder
  and wrist across the elbow, hip and ankle across the knee) as a function of the hinge
  angle, ``|u + R_n(q) w|``, and its inverse within the joint's range. With ``R_n`` by
  Rodrigues, ``u . R_n(q) w = A + B cos q + C sin q``, so the inverse is exact for any axis.
- :func:`solve_points`: damped least squares (Levenberg-Marquardt) on MuJoCo's Jacobians
  (``mj_comPos`` + ``mj_jac``): joint angles of a chain that put chosen points of its bodies
  on world targets and, optionally, one body's orientation on a target rotation. The limb
  solvers use their geometric construction as the starting point, so on a limb whose
  construction is exact (every shipped robot's) the search stops at once, and on any other it
  converges from close by.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray


def cross3(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product of two 3-vectors, as ``np.cross`` computes it (which costs ~50 us a
    call on small arrays: the limb solvers call it in their inner loops)."""
    a0, a1, a2 = float(a[0]), float(a[1]), float(a[2])
    b0, b1, b2 = float(b[0]), float(b[1]), float(b[2])
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def axis_rot(axis: FloatArray, angle_rad: float) -> FloatArray:
    """Rotation matrix (3, 3) about a unit axis by an angle (Rodrigues)."""
    x, y, z = (float(v) for v in axis)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    t = 1.0 - c
    return np.array([[c + x * x * t, x * y * t - z * s, x * z * t + y * s],
                     [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
                     [z * x * t - y * s, z * y * t + x * s, c + z * z * t]])


@dataclass(frozen=True)
class HingeReach:
    """``|u + R_n(q) w|`` for a hinge of axis ``n`` between the vectors ``u`` and ``w`` (m).

    ``u`` runs from the chain's first point to the hinge's anchor, ``w`` from the anchor to
    the chain's last point, both in one frame at the zero pose; ``lo``/``hi`` the hinge's
    range (rad).
    """

    u: FloatArray
    w: FloatArray
    n: FloatArray
    lo: float
    hi: float

    def __post_init__(self) -> None:
        un, nw = float(self.u @ self.n), float(self.n @ self.w)
        a0 = un * nw
        b = float(self.u @ self.w) - a0
        c = float(self.u @ np.cross(self.n, self.w))
        k = float(self.u @ self.u + self.w @ self.w) + 2.0 * a0
        object.__setattr__(self, "_coef", (k, b, c, a0))
        lo, hi = max(self.lo, -math.pi), min(self.hi, math.pi)
        qs = [lo, hi]
        phi = math.atan2(c, b)
        for cand in (phi, phi + math.pi, phi - math.pi):
            if lo <= cand <= hi:
                qs.append(cand)
        ds = [self.distance(q) for q in qs]
        object.__setattr__(self, "_range", (min(ds), max(ds)))

    def _coefficients(self) -> tuple[float, float, float, float]:
        out: tuple[float, float, float, float] = self._coef  # type: ignore[attr-defined]
        return out

    def vector(self, q_rad: float) -> FloatArray:
        """``u + R_n(q) w``: first point to last point at hinge angle q."""
        out: FloatArray = self.u + axis_rot(self.n, q_rad) @ self.w
        return out

    def distance(self, q_rad: float) -> float:
        k, b, c, _ = self._coefficients()
        return math.sqrt(max(k + 2.0 * (b * math.cos(q_rad) + c * math.sin(q_rad)), 1e-12))

    def range_m(self) -> tuple[float, float]:
        """Smallest and largest distance the hinge's range allows."""
        out: tuple[float, float] = self._range  # type: ignore[attr-defined]
        return out

    def angles_for(self, d_m: float) -> list[float]:
        """Hinge angles (in [-pi, pi]) giving distance d: both branches, clamped to what the
        axis can do (the nearest extreme when d is out of its reach)."""
        k, b, c, _ = self._coef  # type: ignore[attr-defined]
        rho = math.hypot(b, c)
        if rho < 1e-12:
            return [0.0]
        phi = math.atan2(c, b)
        beta = math.acos(max(-1.0, min(1.0, (d_m * d_m - k) / (2.0 * rho))))
        two_pi = 2 * math.pi
        return [(phi - beta + math.pi) % two_pi - math.pi,
                (phi + beta + math.pi) % two_pi - math.pi]

    def best_angle(self, d_m: float) -> float:
        """The branch for distance d inside the range (or least outside it); on a tie the
        smaller angle (a forward-bending elbow's and a backward-bending knee's own branch
        when the range does not decide)."""
        lo, hi = self.lo, self.hi
        best_q, best_v = 0.0, math.inf
        for q in self.angles_for(d_m):
            v = round(max(0.0, lo - q) + max(0.0, q - hi), 12)
            if v < best_v or (v == best_v and q < best_q):
                best_q, best_v = q, v
        return min(max(best_q, lo), hi)


@dataclass(frozen=True)
class PointTask:
    """A point fixed in a body (its local coordinates, m) to be put on a world target."""

    body: int
    local_m: FloatArray
    target_m: FloatArray
    weight: float = 1.0


def _rot_error(target: FloatArray, current: FloatArray) -> FloatArray:
    """Rotation vector (rad) taking ``current`` to ``target`` (both world rotations)."""
    qt = np.zeros(4)
    qc = np.zeros(4)
    mujoco.mju_mat2Quat(qt, np.ascontiguousarray(target).reshape(9))
    mujoco.mju_mat2Quat(qc, np.ascontiguousarray(current).reshape(9))
    out = np.zeros(3)
    mujoco.mju_subQuat(out, qt, qc)
    return out


def solve_points(model: Any, data: Any, qpos_adr: NDArray[np.intp], dof_adr: NDArray[np.intp],
                 lo: FloatArray, hi: FloatArray, tasks: list[PointTask], *,
                 rot_body: int = -1, rot_target: FloatArray | None = None,
                 rot_weight_m: float = 0.1, tol_m: float = 1e-9, max_iter: int = 60,
                 clamp: bool = True) -> tuple[FloatArray, float]:
    """Damped least squares on the chain's joints (their ``qpos``/dof addresses) so that the
    tasks' points reach their targets (and ``rot_body``'s orientation ``rot_target``, its
    error weighted as a lever of ``rot_weight_m`` metres). ``data.qpos`` holds the start and
    is left at the solution; returns (joint angles, final weighted error, m)."""
    nv = int(model.nv)
    jacp = np.zeros((3, nv))
    jacr = np.zeros((3, nv))
    q = np.array(data.qpos[qpos_adr], dtype=np.float64)
    lam2 = 1e-6

    def residual() -> tuple[FloatArray, list[FloatArray]]:
        mujoco.mj_kinematics(model, data)
        errs = []
        for t in tasks:
            p = data.xpos[t.body] + data.xmat[t.body].reshape(3, 3) @ t.local_m
            errs.append(t.weight * (t.target_m - p))
        if rot_body >= 0 and rot_target is not None:
            errs.append(rot_weight_m * _rot_error(rot_target,
                                                  data.xmat[rot_body].reshape(3, 3)))
        return np.concatenate(errs), errs

    e, _ = residual()
    err = float(np.linalg.norm(e))
    for _ in range(max_iter):
        if err < tol_m:
            break
        mujoco.mj_comPos(model, data)
        rows = []
        for t in tasks:
            p = data.xpos[t.body] + data.xmat[t.body].reshape(3, 3) @ t.local_m
            mujoco.mj_jac(model, data, jacp, jacr, p, t.body)
            rows.append(t.weight * jacp[:, dof_adr])
        if rot_body >= 0 and rot_target is not None:
            mujoco.mj_jacBody(model, data, jacp, jacr, rot_body)
            rows.append(rot_weight_m * jacr[:, dof_adr])
        jac = np.vstack(rows)
        jtj = jac.T @ jac
        step = np.linalg.solve(jtj + lam2 * np.eye(len(q)) * max(1.0, float(np.trace(jtj))),
                               jac.T @ e)
        q_new = q + step
        if clamp:
            q_new = np.clip(q_new, lo, hi)
        data.qpos[qpos_adr] = q_new
        e_new, _ = residual()
        err_new = float(np.linalg.norm(e_new))
        if err_new < err:
            q, e, err = q_new, e_new, err_new
            lam2 = max(lam2 * 0.3, 1e-12)
        else:
            lam2 *= 10.0
            data.qpos[qpos_adr] = q
            mujoco.mj_kinematics(model, data)
            if lam2 > 1e6:
                break
    data.qpos[qpos_adr] = q
    mujoco.mj_kinematics(model, data)
    return q, err


__all__ = ["HingeReach", "PointTask", "axis_rot", "cross3", "solve_points"]
