"""The analytic lower body (thesis 5.4.1, Fig 5.1).

Inputs: where each foot is (ankle position and foot orientation), the desired knee bends,
the balance routine's X and Z offsets of the root ankle, and the desired pelvis orientation:
X (sagittal tilt), Y (twist, relative to the line through the two ankles) and Z (coronal
tilt). The algorithm, as in the thesis:

1. **Root hip.** The root knee's bend is taken exactly; it fixes the root ankle-to-hip
   distance. The balance offsets tilt that vector about the ankle's pitch and roll axes, which
   places the root hip.
2. **Free hip.** It lies on the circle of points at the hip width from the root hip and at
   the free leg's ankle-to-hip distance (its knee bend) from the free ankle: the circle's plane
   is perpendicular to the line from the root hip to the free ankle. The desired pelvic Y and
   Z rotations are applied to the hip vector, which is intersected with that plane (or, when it
   lies nearly in the plane, its end point is projected onto it) and moved to the closest point
   of the circle. This achieves the knee angle exactly and minimises the pelvic error, the
   compromise the thesis uses; when the circle does not exist (the feet too far apart for the
   free knee, or too close) the free knee is the one that gives way, and the caller is told.
3. **Pelvis.** The hip vector gives the pelvis's lateral axis; the desired up vector (the
   pelvic X rotation) projected perpendicular to it gives the remaining rotation about it.
4. **Legs.** Each leg of the robot (hip yaw, roll, pitch; knee; ankle pitch, roll) is then
   solved from the pelvis pose and its foot pose (:func:`leg_ik`), which keeps the foot
   orientations: in closed form when the leg has its layout (intersecting hip and ankle axes
   on the body axes, :class:`~aer_robot.sim.shape.body.LegSpec`), else by damped least squares on
   MuJoCo's Jacobians started from the closed form's answer. The knee's distances (steps 1-2)
   are across the knee's own axis, read from the model.

A lifted free foot (single support) is not solved for: it keeps the leg's given angles.
Stance width, knee bends, pelvic twist and crouch are all these inputs: a crouch is both
knees bent, which lowers the hips along the vectors of steps 1-2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.sim.shape.body import LegSpec, ShapeBody, mat2quat, rx, ry, rz
from aer_robot.sim.shape.kinematics import PointTask, cross3, solve_points

#: ankle-to-hip vectors within this angle of the plane use the projection of step 2
_PLANE_EPS = 0.05


@dataclass(frozen=True)
class LowerBodyGoal:
    """What the lower body should do (5.4.1). Angles rad, positions m (world)."""

    feet: dict[str, tuple[FloatArray, FloatArray]]  # side -> (ankle position, foot rotation)
    root: str = "r"
    knee_rad: dict[str, float] = field(default_factory=lambda: {"l": 0.0, "r": 0.0})
    ankle_offset_rad: tuple[float, float] = (0.0, 0.0)  # root ankle (pitch, roll): balance
    pelvis_x_rad: float = 0.0   # sagittal tilt, + forward
    pelvis_y_rad: float = 0.0   # twist, + to the robot's left
    pelvis_z_rad: float = 0.0   # coronal tilt, + raises the left hip
    free_lifted: bool = False


@dataclass
class LowerBodySolution:
    pelvis_pos: FloatArray
    pelvis_rot: FloatArray
    angles: dict[int, float]          # DOF index -> angle (rad)
    knee_rad: dict[str, float]        # achieved knee bends
    notes: list[str] = field(default_factory=list)


def heading(feet: dict[str, tuple[FloatArray, FloatArray]]) -> float:
    """Yaw (rad) of the stance: perpendicular to the ankle line (right to left ankle)."""
    if "l" in feet and "r" in feet:
        d = feet["l"][0] - feet["r"][0]
        return math.atan2(d[1], d[0]) - math.pi / 2
    rot = next(iter(feet.values()))[1]
    return math.atan2(rot[1, 0], rot[0, 0])


def leg_ik(leg: LegSpec, pelvis_pos: FloatArray, pelvis_rot: FloatArray,
           ankle_pos: FloatArray, foot_rot: FloatArray, *, body: ShapeBody | None = None,
           numeric: bool | None = None) -> tuple[list[float], float]:
    """Leg angles (hip yaw, roll, pitch, knee, ankle pitch, roll) that put the foot (its
    body's origin, ``ankle_pos``, and rotation) at its pose from this pelvis pose; returns
    (angles, distance error m) where the error is how far the hip is beyond the leg's reach
    (0 when reachable).

    A leg of the closed form's layout (``leg.analytic``) is solved in closed form; any other
    (or ``numeric=True``, which needs ``body``) by damped least squares on MuJoCo's
    Jacobians of the foot's body, started from the closed form's answer with the knee set
    from the hip-to-ankle distance (exact for any knee axis)."""
    closed = _leg_closed_form(leg, pelvis_pos, pelvis_rot, ankle_pos, foot_rot)
    if (leg.analytic if numeric is None else not numeric):
        return closed
    if body is None:
        raise ValueError(f"leg_ik: the {leg.side} leg needs the numerical solve: pass body=")
    return _leg_numeric(body, leg, pelvis_pos, pelvis_rot, ankle_pos, foot_rot, closed[0])


def _leg_numeric(body: ShapeBody, leg: LegSpec, pelvis_pos: FloatArray, pelvis_rot: FloatArray,
                 ankle_pos: FloatArray, foot_rot: FloatArray, seed: list[float]
                 ) -> tuple[list[float], float]:
    m, d = body.model, body.scratch
    if body.free_adr >= 0:
        d.qpos[body.free_adr:body.free_adr + 3] = pelvis_pos
        d.qpos[body.free_adr + 3:body.free_adr + 7] = mat2quat(pelvis_rot)
    hip = pelvis_pos + pelvis_rot @ leg.hip_offset_m
    ankle = ankle_pos + foot_rot @ leg.ankle_local_m
    dist = float(np.linalg.norm(hip - ankle))
    q0 = np.array(leg.pick(seed), dtype=np.float64)   # the DOFs present (LegSpec doc)
    if leg.knee is not None:
        lo_m, hi_m = leg.knee.range_m()
        reach_err = max(0.0, dist - hi_m)
        q0[leg.roles.index(3)] = leg.knee.best_angle(min(max(dist, lo_m), hi_m))
    else:
        reach_err = max(0.0, dist - (leg.thigh_m + leg.shank_m))
    prev = body.leg_seeds.get(leg.side)
    d.qpos[leg.qpos_adr] = q0
    ja = np.array(leg.joints, dtype=np.intp)
    task = [PointTask(leg.foot_body, np.zeros(3), np.asarray(ankle_pos, dtype=np.float64))]
    q, err = solve_points(m, d, leg.qpos_adr, leg.dof_adr, body.lower_rad[ja],
                          body.upper_rad[ja], task, rot_body=leg.foot_body, rot_target=foot_rot,
                          rot_weight_m=leg.thigh_m, tol_m=1e-11, clamp=False)
    if err > 1e-6 and prev is not None:  # try again from the last solution of this leg
        d.qpos[leg.qpos_adr] = prev
        q2, err2 = solve_points(m, d, leg.qpos_adr, leg.dof_adr, body.lower_rad[ja],
                                body.upper_rad[ja], task, rot_body=leg.foot_body,
                                rot_target=foot_rot, rot_weight_m=leg.thigh_m, tol_m=1e-11,
                                clamp=False)
        if err2 < err:
            q, err = q2, err2
    body.leg_seeds[leg.side] = q.copy()
    return leg.full([float(v) for v in q]), reach_err


def _leg_closed_form(leg: LegSpec, pelvis_pos: FloatArray, pelvis_rot: FloatArray,
                     ankle_pos: FloatArray, foot_rot: FloatArray) -> tuple[list[float], float]:
    """The closed form of a leg with the standard layout (LegSpec doc)."""
    a, b = leg.thigh_m, leg.shank_m
    hip = pelvis_pos + pelvis_rot @ leg.hip_offset_m
    r = foot_rot.T @ (hip - ankle_pos)
    length = float(np.linalg.norm(r))
    reach_err = max(0.0, length - (a + b))
    length = min(max(length, abs(a - b) + 1e-9), a + b)
    cos_k = (length * length - a * a - b * b) / (2 * a * b)
    k = math.acos(max(-1.0, min(1.0, cos_k)))
    ar = math.atan2(r[1], r[2])
    sx, sz = float(r[0]), math.hypot(r[1], r[2])
    ap = math.atan2(-a * math.sin(k), a * math.cos(k) + b) - math.atan2(sx, sz)
    m = pelvis_rot.T @ foot_rot @ rx(-ar)
    hr = math.asin(max(-1.0, min(1.0, m[2, 1])))
    phi = math.atan2(-m[2, 0], m[2, 2])
    hy = math.atan2(-m[0, 1], m[1, 1])
    hp = phi - k - ap
    return [hy, hr, hp, k, ap, ar], reach_err


def solve_lower_body(body: ShapeBody, goal: LowerBodyGoal, free_angles: list[float] | None = None
                     ) -> LowerBodySolution:
    """Steps 1-4 of the module doc: pelvis pose and the leg angles."""
    legs = body.legs
    root = goal.root
    free = "l" if root == "r" else "r"
    lr, lf = legs[root], legs[free]
    a_r, r_r = goal.feet[root]
    notes: list[str] = []

    # 1. root hip
    k_r = goal.knee_rad[root]
    up_r = r_r @ (ry(goal.ankle_offset_rad[0]) @ rx(goal.ankle_offset_rad[1]))[:, 2]
    hip_r = a_r + r_r @ lr.ankle_local_m + lr.ankle_hip_distance(k_r) * up_r

    # desired pelvis orientation (twist relative to the ankle line, then coronal, sagittal)
    r_des = (rz(heading(goal.feet) + goal.pelvis_y_rad) @ rx(goal.pelvis_z_rad)
             @ ry(goal.pelvis_x_rad))
    hip_vec_local = lf.hip_offset_m - lr.hip_offset_m
    width = float(np.linalg.norm(hip_vec_local))
    v = r_des @ (hip_vec_local / width)

    # 2. free hip on the circle
    k_f = goal.knee_rad[free]
    if goal.free_lifted or free not in goal.feet:
        hip_f = hip_r + width * v
    else:
        a_f = goal.feet[free][0] + goal.feet[free][1] @ lf.ankle_local_m
        line = a_f - hip_r
        dist = float(np.linalg.norm(line))
        axis = line / dist
        c_len = lf.ankle_hip_distance(k_f)
        lo, hi = abs(dist - width), dist + width
        if not lo <= c_len <= hi:
            c_new = min(max(c_len, lo), min(hi, lf.thigh_m + lf.shank_m))
            notes.append(f"free knee {k_f:.3f} rad cannot keep the {free} foot planted with "
                         "this balance offset and stance; the free knee gives way")
            c_len = c_new
        x = (dist * dist + width * width - c_len * c_len) / (2 * dist)
        rho = math.sqrt(max(width * width - x * x, 0.0))
        centre = hip_r + x * axis
        cos_va = float(v @ axis)
        if abs(cos_va) > _PLANE_EPS:
            p = hip_r + (x / cos_va) * v
        else:
            end = hip_r + width * v
            p = end - float((end - centre) @ axis) * axis
        radial = p - centre
        radial -= float(radial @ axis) * axis
        n = float(np.linalg.norm(radial))
        if n < 1e-12:
            radial = np.cross(axis, [0.0, 0.0, 1.0])
            n = float(np.linalg.norm(radial))
        hip_f = centre + rho * radial / n

    # 3. pelvis frame from the hip vector and the desired up vector
    y_axis = (hip_f - hip_r) / float(np.linalg.norm(hip_f - hip_r))
    if hip_vec_local[1] < 0:  # root is the left hip: the lateral axis points from free to root
        y_axis = -y_axis
    up = r_des[:, 2]
    z_axis = up - float(up @ y_axis) * y_axis
    z_axis /= float(np.linalg.norm(z_axis))
    x_axis = cross3(y_axis, z_axis)
    rot = np.column_stack((x_axis, y_axis, z_axis))
    pos = hip_r - rot @ lr.hip_offset_m

    # 4. legs
    angles: dict[int, float] = {}
    knees: dict[str, float] = {}
    for side, leg in legs.items():
        if side == free and (goal.free_lifted or free not in goal.feet):
            vals = free_angles if free_angles is not None else [0.0] * 6
            knees[side] = vals[3]
        else:
            vals, err = leg_ik(leg, pos, rot, *goal.feet[side], body=body)
            if err > 1e-4:
                notes.append(f"{side} foot {err * 1000:.1f} mm out of the leg's reach")
            knees[side] = vals[3]
        for j, v_ in zip(leg.joints, leg.pick(vals), strict=True):
            angles[j] = v_
    return LowerBodySolution(pos, rot, angles, knees, notes)


__all__ = ["LowerBodyGoal", "LowerBodySolution", "heading", "leg_ik", "solve_lower_body"]
