"""The robot's body as the shape solver sees it (thesis 5.2-5.4): zones, limb geometry, FK.

The solver works on a robot's MuJoCo model (:func:`sim.models.load_robot_model`): MuJoCo
does the forward kinematics (``mj_kinematics``), the centre of mass (body masses at their
``xipos``) and, where a limb has no closed form, the Jacobians (``mj_jacSite``). This module
reads from the model what the analytic parts of the solver need, by the joint-naming
convention every shipped robot follows (``{l,r}_hip_yaw/roll/pitch``, ``{l,r}_knee_pitch``,
``{l,r}_ankle_pitch/roll``, ``{l,r}_shoulder_pitch/roll[/yaw]``, ``{l,r}_elbow_pitch``,
``{l,r}_wrist_pitch``; sites ``{l,r}_shoulder``, ``{l,r}_hand``, ``{l,r}_foot``,
``head_gaze``):

- legs (5.4.1): hip centre in the pelvis frame, thigh and shank lengths, the sole's corners;
- arms (5.4.5): the shoulder's parent body, upper-arm and forearm offsets, the wrist point
  (the body of ``*_wrist_pitch``, or the hand site on a robot without wrists) and the reach;
- the standing pose (the model's ``qpos0``, its ``stand`` keyframe): feet, pelvis, height.

Every model frame is aligned with the world at the zero pose (docs/robots.md), which the
analytic solvers rely on (a leg hangs along -z, an arm along -z).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from sim.errors import SimError
from sim.models import RobotModel, load_robot_model

FloatArray = NDArray[np.float64]
SIDES: Final = ("l", "r")
LEG_JOINTS: Final = ("hip_yaw", "hip_roll", "hip_pitch", "knee_pitch", "ankle_pitch",
                     "ankle_roll")


def rx(a: float) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def ry(a: float) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rz(a: float) -> FloatArray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def mat2quat(mat: FloatArray) -> FloatArray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=np.float64).reshape(9))
    return q


@dataclass(frozen=True, eq=False)
class LegSpec:
    """One leg: DOF indices in :data:`LEG_JOINTS` order, geometry in metres."""

    side: str
    joints: tuple[int, ...]
    hip_offset_m: FloatArray   # hip joint centre in the pelvis frame, (3,)
    thigh_m: float             # hip centre to knee axis
    shank_m: float             # knee axis to ankle centre
    foot_body: int
    foot_site: int
    sole_m: FloatArray         # (4, 3) sole corners in the foot (ankle) frame

    def ankle_hip_distance(self, knee_rad: float) -> float:
        """Ankle-to-hip distance for a knee bend (the triangle of 5.4.1)."""
        a, b = self.thigh_m, self.shank_m
        return float(np.sqrt(max(a * a + b * b + 2 * a * b * np.cos(knee_rad), 1e-12)))


@dataclass(eq=False)
class ArmSpec:
    """One arm: shoulder DOFs (pitch, roll[, yaw]), elbow, geometry in the zero pose."""

    side: str
    shoulder: tuple[int, ...]
    elbow: int
    parent_body: int           # the body the shoulder joints rotate in (collar or trunk)
    upper_body: int
    forearm_body: int
    shoulder_offset_m: FloatArray  # upper-arm origin (shoulder centre) in the parent frame
    elbow_offset_m: FloatArray     # forearm origin in the upper-arm frame
    wrist_offset_m: FloatArray     # wrist point in the forearm frame (zero wrist angles)
    wrist_body: int            # body whose origin is the wrist point, -1: use wrist_site
    wrist_site: int
    shoulder_site: int

    def __post_init__(self) -> None:
        #: shoulder-to-elbow, elbow-to-wrist and straight-arm shoulder-to-wrist lengths, m
        self.upper_m = float(np.linalg.norm(self.elbow_offset_m))
        self.lower_m = float(np.linalg.norm(self.wrist_offset_m))
        self.reach_m = float(np.linalg.norm(self.elbow_offset_m + self.wrist_offset_m))

    @property
    def has_yaw(self) -> bool:
        return len(self.shoulder) == 3


@dataclass(eq=False)
class ShapeBody:
    """A robot model prepared for the shape solver; owns one ``MjData`` for its FK."""

    robot: RobotModel
    legs: dict[str, LegSpec] = field(default_factory=dict)
    arms: dict[str, ArmSpec] = field(default_factory=dict)

    def __post_init__(self) -> None:
        m = self.robot.model
        self.model: Any = m
        self.data: Any = mujoco.MjData(m)
        self.skeleton = self.robot.skeleton
        self.n_dofs = self.robot.n_joints
        self.index = self.skeleton.dof_index_map
        self.lower_rad = np.array(self.skeleton.lower_rad)
        self.upper_rad = np.array(self.skeleton.upper_rad)
        self.qpos_adr = np.array(self.robot.qpos_adr)
        self.free_adr = (int(m.jnt_qposadr[self.robot.root_joint_id])
                         if self.robot.floating_base else -1)
        self.root_body = 1
        self.body_mass = np.array(m.body_mass)
        self.total_mass_kg = float(self.body_mass.sum())
        self._build_legs()
        self._build_arms()
        self.gaze_site = self._site("head_gaze")
        # the standing pose
        self.data.qpos[:] = m.qpos0
        mujoco.mj_kinematics(m, self.data)
        self.stand_pelvis_pos = np.array(self.data.xpos[self.root_body])
        self.stand_pelvis_rot = np.array(self.data.xmat[self.root_body]).reshape(3, 3)
        self.stand_feet: dict[str, tuple[FloatArray, FloatArray]] = {
            s: (np.array(self.data.xpos[leg.foot_body]),
                np.array(self.data.xmat[leg.foot_body]).reshape(3, 3))
            for s, leg in self.legs.items()}
        self.height_m = self._top_of_body()
        self.stand_com = self.com()

    # ----- construction --------------------------------------------------------------
    def _site(self, name: str) -> int:
        return int(mujoco.mj_name2id(self.robot.model, mujoco.mjtObj.mjOBJ_SITE, name))

    def _joint_body(self, dof: str) -> int:
        jid = int(self.robot.joint_ids[self.index[dof]])
        return int(self.robot.model.jnt_bodyid[jid])

    def _build_legs(self) -> None:
        m = self.robot.model
        for s in SIDES:
            names = [f"{s}_{j}" for j in LEG_JOINTS]
            if not all(n in self.index for n in names):
                continue
            thigh = self._joint_body(names[0])
            shank = self._joint_body(names[3])
            foot = self._joint_body(names[4])
            knee_off = np.array(m.body_pos[shank])
            ankle_off = np.array(m.body_pos[foot])
            for what, off in (("knee", knee_off), ("ankle", ankle_off)):
                if abs(off[0]) > 1e-9 or abs(off[1]) > 1e-9 or off[2] >= 0:
                    raise SimError(f"{self.robot.name}: the {s} {what} is not straight below "
                                   "its parent joint; the lower-body solver needs a leg "
                                   "hanging along -z at the zero pose")
            geoms = [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) == foot
                     and int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX)
                     and int(m.geom_contype[g]) != 0]
            if not geoms:
                raise SimError(f"{self.robot.name}: foot body of {names[4]} has no colliding "
                               "box (its sole)")
            g = geoms[0]
            pos, size = np.array(m.geom_pos[g]), np.array(m.geom_size[g])
            corners = np.array([[sx * size[0], sy * size[1], -size[2]]
                                for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))]) + pos
            self.legs[s] = LegSpec(
                side=s, joints=tuple(self.index[n] for n in names),
                hip_offset_m=np.array(m.body_pos[thigh]), thigh_m=float(-knee_off[2]),
                shank_m=float(-ankle_off[2]), foot_body=foot,
                foot_site=self._site(f"{s}_foot"), sole_m=corners)

    def _build_arms(self) -> None:
        m = self.robot.model
        for s in SIDES:
            sh = [f"{s}_shoulder_{j}" for j in ("pitch", "roll", "yaw")]
            sh = [n for n in sh if n in self.index]
            elbow = f"{s}_elbow_pitch"
            if len(sh) < 2 or elbow not in self.index:
                continue
            upper = self._joint_body(sh[0])
            forearm = self._joint_body(elbow)
            wrist_name = f"{s}_wrist_pitch"
            wrist_site = self._site(f"{s}_hand")
            if wrist_name in self.index:
                wrist_body = self._joint_body(wrist_name)
                # wrist point: the wrist body's origin, through any bodies in between
                off = np.zeros(3)
                b = wrist_body
                while b != forearm:
                    off += np.array(m.body_pos[b])
                    b = int(m.body_parentid[b])
            else:
                wrist_body = -1
                off = np.array(m.site_pos[wrist_site])
                b = int(m.site_bodyid[wrist_site])
                while b != forearm:
                    off += np.array(m.body_pos[b])
                    b = int(m.body_parentid[b])
            self.arms[s] = ArmSpec(
                side=s, shoulder=tuple(self.index[n] for n in sh), elbow=self.index[elbow],
                parent_body=int(m.body_parentid[upper]), upper_body=upper,
                forearm_body=forearm, shoulder_offset_m=np.array(m.body_pos[upper]),
                elbow_offset_m=np.array(m.body_pos[forearm]), wrist_offset_m=off,
                wrist_body=wrist_body, wrist_site=wrist_site,
                shoulder_site=self._site(f"{s}_shoulder"))

    def _top_of_body(self) -> float:
        m, d = self.robot.model, self.data
        top = 0.0
        for g in range(m.ngeom):
            if int(m.geom_bodyid[g]) == 0:
                continue
            r = np.array(d.geom_xmat[g]).reshape(3, 3)
            t = int(m.geom_type[g])
            size = np.array(m.geom_size[g])
            if t == int(mujoco.mjtGeom.mjGEOM_BOX):
                ext = float(np.abs(r[2]) @ size)
            else:
                ext = float(m.geom_rbound[g])
            top = max(top, float(d.geom_xpos[g][2]) + ext)
        return top

    # ----- FK ------------------------------------------------------------------------
    def set_pose(self, q_rad: FloatArray, base_pos: FloatArray | None = None,
                 base_rot: FloatArray | None = None) -> None:
        """Write joint angles (DOF order) and the floating base, then run ``mj_kinematics``."""
        d = self.data
        d.qpos[self.qpos_adr] = q_rad
        if self.free_adr >= 0 and base_pos is not None and base_rot is not None:
            d.qpos[self.free_adr:self.free_adr + 3] = base_pos
            d.qpos[self.free_adr + 3:self.free_adr + 7] = mat2quat(base_rot)
        mujoco.mj_kinematics(self.robot.model, d)

    def com(self) -> FloatArray:
        """Whole-body centre of mass (m, world) of the current pose."""
        out: FloatArray = self.body_mass @ self.data.xipos / self.total_mass_kg
        return out

    def body_pos(self, body: int) -> FloatArray:
        return np.array(self.data.xpos[body])

    def body_rot(self, body: int) -> FloatArray:
        return np.array(self.data.xmat[body]).reshape(3, 3)

    def wrist_pos(self, arm: ArmSpec) -> FloatArray:
        if arm.wrist_body >= 0:
            return np.array(self.data.xpos[arm.wrist_body])
        return np.array(self.data.site_xpos[arm.wrist_site])

    def shoulder_pos(self, arm: ArmSpec) -> FloatArray:
        return np.array(self.data.xpos[arm.upper_body])

    def qpos(self) -> FloatArray:
        return np.array(self.data.qpos)

    def clamp(self, q_rad: FloatArray) -> FloatArray:
        out: FloatArray = np.clip(q_rad, self.lower_rad, self.upper_rad)
        return out

    @property
    def has_legs(self) -> bool:
        return len(self.legs) == 2 and self.free_adr >= 0

    def support_polygon(self, feet: dict[str, tuple[FloatArray, FloatArray]],
                        stance: tuple[str, ...]) -> FloatArray:
        """Corners (k, 2) of the soles of the stance feet, world xy (5.3's monitor points)."""
        pts = [p + r @ self.legs[s].sole_m.T for s, (p, r) in feet.items() if s in stance]
        xy = np.concatenate([c.T for c in pts])[:, :2]
        return convex_hull(xy)


def convex_hull(points: FloatArray) -> FloatArray:
    """Convex hull of 2-D points, counter-clockwise (Andrew's monotone chain), (k, 2)."""
    pts = sorted({(round(float(x), 9), round(float(y), 9)) for x, y in points})
    if len(pts) <= 2:
        return np.array(pts)

    def cross(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[tuple[float, float]] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[tuple[float, float]] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def inside_margin_m(polygon: FloatArray, point: FloatArray) -> float:
    """Signed distance (m) of a point inside a CCW convex polygon: > 0 inside."""
    best = np.inf
    k = len(polygon)
    for i in range(k):
        a, b = polygon[i], polygon[(i + 1) % k]
        e = b - a
        n = np.array([-e[1], e[0]]) / np.linalg.norm(e)  # inward normal of a CCW edge
        best = min(best, float(n @ (point[:2] - a)))
    return float(best)


def shape_body(robot: str | Path | RobotModel) -> ShapeBody:
    """A fresh :class:`ShapeBody` (its own MjData) for a robot name, config path or model."""
    rm = robot if isinstance(robot, RobotModel) else load_robot_model(robot)
    return ShapeBody(rm)


__all__ = ["ArmSpec", "LegSpec", "ShapeBody", "convex_hull", "inside_margin_m", "mat2quat",
           "rx", "ry", "rz", "shape_body"]
