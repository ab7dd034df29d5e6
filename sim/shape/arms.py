"""Arms and head (thesis 5.4.5, 5.4.6): analytic elbow and swivel, arm-out, gaze.

Arms. With a wrist target, the elbow angle follows from the shoulder-to-target distance (the
arm triangle), and a rotation of the triangle about the shoulder-to-target line, the
*swivel*, sets how far the elbow is from the chest; the swivel is the shape parameter
``RArmAngle`` / ``LArmAngle`` (0: the elbow hangs naturally, below and a little behind and
outside the line; positive swings it out, away from the body). Without a target the upper
arm hangs, rotated out from the side by that same parameter, and the elbow bends the forearm
forward until the shoulder-to-wrist distance is the arm length (``RArmLen``, a fraction of
the straight arm); with ``ArmsVertical`` the upper arm hangs along the world's vertical
instead of the torso's, so a hunched character's arms still hang down.

The elbow may bend about any axis: the arm triangle's distances are across the elbow's own
axis (:class:`~aer_robot.sim.shape.kinematics.HingeReach`). The shoulder's orientation is built
from two
vectors (upper arm to the elbow, shoulder to the wrist, as the model has them) and converted
to the robot's shoulder joints in the frame of their axes: pitch-roll-yaw (closed form, both
Euler branches tried against the joint limits) or, on a robot without a shoulder yaw,
pitch-roll pointing (the arm plane then follows from the two joints). A shoulder whose axes
do not meet or are not orthonormal is finished by damped least squares on MuJoCo's
Jacobians. A hanging arm's elbow axis is turned across the body with the sense that bends the
forearm forward.

Head. The gaze solution turns the neck's yaw joint toward the target and pitches the head so
that the line of sight from the ``head_gaze`` site passes through it (closed form for a neck
with yaw about z and nod about y; Gauss-Newton on ``mj_jacSite`` for any other);
``GazeFactor`` blends from the shape's own head angles (0) to full alignment (1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.sim.shape.body import ArmSpec, ShapeBody, mat2quat, rx, ry
from aer_robot.sim.shape.kinematics import HingeReach, PointTask, cross3, solve_points

#: reference for the natural elbow direction: down, a little back and out (body frame)
_ELBOW_DOWN, _ELBOW_BACK, _ELBOW_OUT = 1.0, 0.5, 0.3


@dataclass(frozen=True)
class ArmResult:
    angles: dict[int, float]
    reach_short_m: float    # how far the wanted wrist point lies beyond what the arm can do
    clamped: bool           # a joint limit changed the solution


def _perp(v: FloatArray, axis: FloatArray) -> FloatArray:
    out: FloatArray = v - float(v @ axis) * axis
    return out


def _triad(a0: FloatArray, b0: FloatArray, a1: FloatArray, b1: FloatArray) -> FloatArray:
    """Rotation taking unit a0 to a1 with b0's perpendicular part to b1's."""
    def frame(a: FloatArray, b: FloatArray) -> FloatArray:
        n = _perp(b, a)
        nn = float(np.linalg.norm(n))
        if nn < 1e-9:
            n = _perp(np.array([1.0, 0.0, 0.0]), a)
            if float(np.linalg.norm(n)) < 1e-9:
                n = _perp(np.array([0.0, 1.0, 0.0]), a)
            nn = float(np.linalg.norm(n))
        n = n / nn
        return np.column_stack((a, n, cross3(a, n)))
    out: FloatArray = frame(a1, b1) @ frame(a0, b0).T
    return out


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def _violation(body: ShapeBody, joints: tuple[int, ...], vals: list[float]) -> float:
    v = 0.0
    for j, x in zip(joints, vals, strict=True):
        v += max(0.0, body.lower_rad[j] - x) + max(0.0, x - body.upper_rad[j])
    return v


def _shoulder_angles(body: ShapeBody, arm: ArmSpec, r_local: FloatArray,
                     v0: FloatArray) -> list[float]:
    """Shoulder joint angles realising the upper-arm rotation r_local (parent frame, relative
    to the zero pose), for any orthonormal shoulder axes: in the frame of the axes
    (``arm.basis``) the shoulder is the chain Ry(pitch) Rx(roll) [Rz(yaw)]."""
    qb = arm.basis
    rl = qb.T @ r_local @ qb
    if arm.has_yaw:  # R = Ry(p) Rx(r) Rz(y)
        r = math.asin(max(-1.0, min(1.0, -float(rl[1, 2]))))
        p = math.atan2(float(rl[0, 2]), float(rl[2, 2]))
        y = math.atan2(float(rl[1, 0]), float(rl[1, 1]))
        alt = [_wrap(p + math.pi), _wrap(math.pi - r), _wrap(y + math.pi)]
        ys = arm.yaw_sign
        cands = [[p, r, ys * y], [alt[0], alt[1], ys * alt[2]]]
    else:  # R = Ry(p) Rx(r): point v0 along the wanted direction
        vb = qb.T @ v0
        t = rl @ vb
        t /= float(np.linalg.norm(t))
        u = vb / float(np.linalg.norm(vb))
        amp = math.hypot(float(u[1]), float(u[2]))
        gamma = math.atan2(float(u[2]), float(u[1]))
        c = max(-1.0, min(1.0, float(t[1]) / max(amp, 1e-9)))
        cands = []
        for r in (math.acos(c) - gamma, -math.acos(c) - gamma):
            r = _wrap(r)
            w = rx(r) @ u
            p = _wrap(math.atan2(float(t[0]), float(t[2])) - math.atan2(float(w[0]), float(w[2])))
            cands.append([p, r])
    return min(cands, key=lambda c: (_violation(body, arm.shoulder, c), abs(c[0]) + abs(c[1])))


def _polish(body: ShapeBody, arm: ArmSpec, vals: list[float], wrist_w: FloatArray,
            elbow_w: FloatArray | None) -> list[float]:
    """Damped least squares on the shoulder and elbow (MuJoCo Jacobians) from the closed
    form's answer: wrist on its point and, with three or more shoulder joints, the elbow on
    its point. For arms whose shoulder axes do not meet or are not orthonormal."""
    m, d = body.model, body.data
    joints = (*arm.shoulder, arm.elbow)
    ja = np.array(joints, dtype=np.intp)
    adr = body.qpos_adr[ja]
    dof = np.array([int(m.jnt_dofadr[body.robot.joint_ids[j]]) for j in joints], dtype=np.intp)
    d.qpos[adr] = vals
    if arm.wrist_body >= 0:
        wrist = PointTask(arm.wrist_body, np.zeros(3), wrist_w)
    else:
        wrist = PointTask(int(m.site_bodyid[arm.wrist_site]),
                          np.array(m.site_pos[arm.wrist_site]), wrist_w)
    tasks = [wrist]
    if elbow_w is not None and len(arm.shoulder) >= 3:
        e_jid = int(body.robot.joint_ids[arm.elbow])
        tasks.append(PointTask(arm.forearm_body, np.array(m.jnt_pos[e_jid]), elbow_w, 0.3))
    q, _ = solve_points(m, d, adr, dof, body.lower_rad[ja], body.upper_rad[ja], tasks,
                        tol_m=1e-10)
    return [float(v) for v in q]


def _result(body: ShapeBody, arm: ArmSpec, vals: list[float], short: float) -> ArmResult:
    joints = (*arm.shoulder, arm.elbow)
    clamped_vals = [min(max(v, body.lower_rad[j]), body.upper_rad[j])
                    for j, v in zip(joints, vals, strict=True)]
    clamped = any(abs(u - v) > 1e-9 for u, v in zip(vals, clamped_vals, strict=True))
    return ArmResult(dict(zip(joints, clamped_vals, strict=True)), short, clamped)


def solve_arm(body: ShapeBody, arm: ArmSpec, *, target: FloatArray | None, length_frac: float,
              angle_rad: float, vertical: bool) -> ArmResult:
    """Angles of the shoulder joints and elbow for the current torso pose in ``body``.

    ``target`` is the wanted wrist point (world, m) or None; ``length_frac`` the arm length
    without a target (fraction of the straight arm); ``angle_rad`` the swivel with a target
    and the arm-out angle without; ``vertical`` hangs a target-less arm along world -z.
    The elbow may bend about any axis (its axis and the arm's offsets come from the model).
    """
    parent = body.body_rot(arm.parent_body)
    s_w = body.shoulder_pos(arm)
    side = 1.0 if arm.side == "l" else -1.0
    fwd, left, up = parent[:, 0], parent[:, 1], parent[:, 2]
    out_w = side * left
    if target is None:
        return _hanging_arm(body, arm, parent, length_frac, angle_rad, vertical)
    tgt = np.asarray(target, dtype=np.float64)
    swivel = angle_rad
    hinge = arm.reach(float(body.lower_rad[arm.elbow]), float(body.upper_rad[arm.elbow]))
    a = arm.upper_m
    d_vec = tgt - s_w
    d = float(np.linalg.norm(d_vec))
    # the elbow's range bounds the reachable distances
    d_min, d_max = hinge.range_m()
    short = max(0.0, d - d_max) + max(0.0, d_min - d)
    d_use = min(max(d, d_min + 1e-9), d_max - 1e-9)
    e = hinge.best_angle(d_use)
    t_hat = d_vec / max(d, 1e-9)
    # elbow on the circle about the shoulder-to-wrist line
    b_eff = arm.lower_m
    x = (a * a - b_eff * b_eff + d_use * d_use) / (2 * d_use)
    rad = math.sqrt(max(a * a - x * x, 0.0))
    h = -_ELBOW_DOWN * up - _ELBOW_BACK * fwd + _ELBOW_OUT * out_w
    n0 = _perp(h, t_hat)
    if float(np.linalg.norm(n0)) < 1e-6:
        n0 = _perp(-fwd, t_hat)
    n0 /= float(np.linalg.norm(n0))
    n1 = cross3(t_hat, n0)
    if float(n1 @ out_w) < 0:
        n1 = -n1
    n = math.cos(swivel) * n0 + math.sin(swivel) * n1
    elbow_w = s_w + x * t_hat + rad * n
    v0 = hinge.vector(e)                       # shoulder-to-wrist, parent frame, zero pose
    u0 = arm.elbow_offset_m / a
    u1 = (elbow_w - s_w) / max(float(np.linalg.norm(elbow_w - s_w)), 1e-9)
    r_world = _triad(u0, v0 / float(np.linalg.norm(v0)), u1, t_hat)
    r_local = parent.T @ r_world
    sh = _shoulder_angles(body, arm, r_local, v0)
    vals = [*sh, e]
    if not arm.analytic:
        vals = _polish(body, arm, vals, s_w + d_use * t_hat, elbow_w)
    return _result(body, arm, vals, short)


def _hanging_arm(body: ShapeBody, arm: ArmSpec, parent: FloatArray, length_frac: float,
                 angle_rad: float, vertical: bool) -> ArmResult:
    """No target: the upper arm hangs (along the torso, or the world's vertical), rotated
    out from the side by the arm angle, and the elbow bends the forearm forward (its axis
    turned across the body, as far as the shoulder's joints can turn it) until the
    shoulder-to-wrist distance is the requested fraction of the arm."""
    side = 1.0 if arm.side == "l" else -1.0
    fwd, left = parent[:, 0], parent[:, 1]
    down = -parent[:, 2]
    if vertical:
        down = np.array([0.0, 0.0, -1.0])
        fwd = _perp(fwd, down)
        fwd /= max(float(np.linalg.norm(fwd)), 1e-9)
        left = cross3(-down, fwd)
    lateral = _perp(left, down)
    lateral /= max(float(np.linalg.norm(lateral)), 1e-9)
    # out from the side: rotate the hanging direction toward this side's lateral direction
    u1 = math.cos(angle_rad) * down + math.sin(angle_rad) * side * lateral
    axis = cross3(u1, fwd)                 # elbow axis: horizontal, across the body
    if float(axis @ left) < 0:
        axis = -axis
    hinge = arm.reach(float(body.lower_rad[arm.elbow]), float(body.upper_rad[arm.elbow]))
    e = _elbow_for_length(body, arm, hinge, length_frac)
    v0 = hinge.vector(e)
    u0 = arm.elbow_offset_m / arm.upper_m
    bend = v0 - arm.elbow_offset_m - arm.wrist_offset_m  # where the bend takes the wrist
    # the elbow axis's sense that bends the forearm forward (the other sense turns the arm
    # half a turn about its hanging line, which sends the bend backward)
    r_world = _triad(u0, arm.elbow_axis, u1, axis)
    if float((r_world @ bend) @ fwd) < -1e-12:
        r_world = _triad(u0, -arm.elbow_axis, u1, axis)
    r_local = parent.T @ r_world
    sh = _shoulder_angles(body, arm, r_local, v0)
    vals = [*sh, e]
    if not arm.analytic:
        s_w = body.shoulder_pos(arm)
        vals = _polish(body, arm, vals, s_w + parent @ (r_local @ v0), None)
    return _result(body, arm, vals, 0.0)


def _elbow_for_length(body: ShapeBody, arm: ArmSpec, hinge: HingeReach,
                      length_frac: float) -> float:
    """Elbow angle giving a shoulder-to-wrist distance of length_frac x the reach."""
    d = min(max(length_frac, 0.0), 1.0) * arm.reach_m
    return hinge.best_angle(d)


# ---------------------------------------------------------------------------------------
# Head (5.4.6)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class HeadJoints:
    yaw: int      # turns the head about the vertical (thesis NeckY / HeadY)
    pitch: int    # nods the head (thesis HeadX)
    roll: int     # -1 when the robot has none (thesis HeadZ)
    #: the neck's layout is the closed form's (yaw about its parent's z, pitch about y of the
    #: body carrying the ``head_gaze`` site, both at their bodies' origins, frames aligned);
    #: otherwise the line of sight is aimed by Gauss-Newton on MuJoCo's site Jacobian
    analytic: bool = True


def head_joints(body: ShapeBody) -> HeadJoints | None:
    tmap = body.skeleton.thesis_index_map
    yaw = tmap.get(13) or tmap.get(16)
    pitch = tmap.get(12)
    if not yaw or not pitch or body.gaze_site < 0:
        return None
    roll = tmap.get(14)
    m = body.model
    jy = int(body.robot.joint_ids[body.index[yaw[0]]])
    jp = int(body.robot.joint_ids[body.index[pitch[0]]])
    by, bp = int(m.jnt_bodyid[jy]), int(m.jnt_bodyid[jp])
    ident = np.array([1.0, 0.0, 0.0, 0.0])
    analytic = bool(
        np.allclose(m.jnt_axis[jy], [0, 0, 1]) and np.allclose(m.jnt_axis[jp], [0, 1, 0])
        and np.allclose(m.jnt_pos[jy], 0) and np.allclose(m.jnt_pos[jp], 0)
        and int(m.site_bodyid[body.gaze_site]) == bp
        and np.allclose(m.site_quat[body.gaze_site], ident)
        and all(np.allclose(m.body_quat[b], ident) for b in (by, bp)))
    return HeadJoints(body.index[yaw[0]], body.index[pitch[0]],
                      body.index[roll[0]] if roll else -1, analytic)


def _aim(body: ShapeBody, joints: HeadJoints, q: FloatArray, target: FloatArray,
         base_pos: FloatArray, base_rot: FloatArray) -> None:
    """Yaw and pitch that put the ``head_gaze`` site's x axis (the line of sight) through
    the target: Gauss-Newton on ``mj_jacSite`` from the angles in ``q`` (written back)."""
    m, d = body.model, body.scratch
    d.qpos[body.qpos_adr] = q
    if body.free_adr >= 0:
        d.qpos[body.free_adr:body.free_adr + 3] = base_pos
        d.qpos[body.free_adr + 3:body.free_adr + 7] = mat2quat(base_rot)
    js = np.array([joints.yaw, joints.pitch], dtype=np.intp)
    adr = body.qpos_adr[js]
    cols = np.array([int(m.jnt_dofadr[body.robot.joint_ids[j]]) for j in js], dtype=np.intp)
    jacp = np.zeros((3, int(m.nv)))
    jacr = np.zeros((3, int(m.nv)))
    site = body.gaze_site
    for _ in range(30):
        mujoco.mj_kinematics(m, d)
        p = np.array(d.site_xpos[site])
        x = np.array(d.site_xmat[site]).reshape(3, 3)[:, 0]
        v = target - p
        length = float(np.linalg.norm(v))
        t = v / max(length, 1e-9)
        e = t - x
        if float(np.linalg.norm(e)) < 1e-10:
            break
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jacp, jacr, site)
        jx = np.cross(jacr[:, cols].T, x).T            # dx = w x x
        jt = -(np.eye(3) - np.outer(t, t)) @ jacp[:, cols] / max(length, 1e-9)
        step = np.linalg.lstsq(jt - jx, -e, rcond=None)[0]
        d.qpos[adr] = d.qpos[adr] + step
    q[js] = d.qpos[adr]


def solve_gaze(body: ShapeBody, joints: HeadJoints, q: FloatArray, target: FloatArray,
               factor: float, base_pos: FloatArray, base_rot: FloatArray) -> None:
    """Blend the head joints in ``q`` toward looking at ``target`` (world) by ``factor``."""
    m = body.model
    shape = (q[joints.yaw], q[joints.pitch], q[joints.roll] if joints.roll >= 0 else 0.0)
    if joints.roll >= 0:
        q[joints.roll] = 0.0
    for _ in range(2):
        body.set_pose(q, base_pos, base_rot)
        yaw_body = int(m.jnt_bodyid[body.robot.joint_ids[joints.yaw]])
        r_par = body.body_rot(int(m.body_parentid[yaw_body]))
        p = r_par.T @ (target - body.body_pos(yaw_body))
        q[joints.yaw] = math.atan2(float(p[1]), float(p[0]))
        body.set_pose(q, base_pos, base_rot)
        pitch_body = int(m.jnt_bodyid[body.robot.joint_ids[joints.pitch]])
        r_pb = body.body_rot(pitch_body)
        # the pitch joint's own frame without its rotation
        r0 = r_pb @ ry(float(q[joints.pitch])).T
        p = r0.T @ (target - body.body_pos(pitch_body))
        eye = r_pb.T @ (np.array(body.data.site_xpos[body.gaze_site]) - body.body_pos(pitch_body))
        rr = math.hypot(float(p[0]), float(p[2]))
        beta = math.atan2(float(p[2]), float(p[0]))
        q[joints.pitch] = math.asin(max(-1.0, min(1.0, float(eye[2]) / max(rr, 1e-6)))) - beta
    if not joints.analytic:
        _aim(body, joints, q, np.asarray(target, dtype=np.float64), base_pos, base_rot)
    f = min(max(factor, 0.0), 1.0)
    # the head looks as far as its joints go
    for j in (joints.yaw, joints.pitch):
        q[j] = min(max(q[j], body.lower_rad[j]), body.upper_rad[j])
    q[joints.yaw] = (1 - f) * shape[0] + f * q[joints.yaw]
    q[joints.pitch] = (1 - f) * shape[1] + f * q[joints.pitch]
    if joints.roll >= 0:
        q[joints.roll] = (1 - f) * shape[2]


__all__ = ["ArmResult", "HeadJoints", "head_joints", "solve_arm", "solve_gaze"]
