"""The robot's body as the shape solver sees it (thesis 5.2-5.4): zones, limb geometry, FK.

The solver works on a robot's MuJoCo model (:func:`aer_robot.sim.models.load_robot_model`): MuJoCo
does the forward kinematics (``mj_kinematics``), the centre of mass (body masses at their
``xipos``) and the Jacobians of the numerical limb solves (:mod:`aer_robot.sim.shape.kinematics`).
This
module reads every limb from the model at the zero pose (joint anchors ``xanchor``, axes
``xaxis``, body frames), by the joint-naming convention (``{l,r}_hip_yaw/roll/pitch``,
``{l,r}_knee_pitch``, ``{l,r}_ankle_pitch/roll``, ``{l,r}_shoulder_pitch/roll[/yaw]``,
``{l,r}_elbow_pitch``, ``{l,r}_wrist_pitch``; sites ``{l,r}_shoulder``, ``{l,r}_hand``,
``{l,r}_foot``, ``head_gaze``), whatever the axes and however the joints are spread over
bodies:

- legs (5.4.1): hip centre in the pelvis frame, the hip-to-ankle distance across the knee's
  own axis, the foot frame (the body of the ``*_foot`` site) and its sole's corners, and
  whether the leg has the layout the closed form is exact for;
- arms (5.4.5): the shoulder's parent body, its joints' axes, the shoulder-to-elbow and
  elbow-to-wrist vectors and the elbow's axis, the wrist point (the body of
  ``*_wrist_pitch``, or the hand site on a robot without wrists) and the reach;
- the standing pose (the model's ``qpos0``, its ``stand`` keyframe): feet, pelvis, height.

A limb with some of its roles but not all, or without a site it needs, is an error naming
exactly the missing DOFs or sites.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray
from aer_robot.robot_config import RobotConfig
from aer_robot.sim.errors import SimError
from aer_robot.sim.models import RobotModel, load_robot_model
from aer_robot.sim.shape.kinematics import HingeReach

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
    """One leg: DOF indices in :data:`LEG_JOINTS` order, geometry in metres, read from the
    model at the zero pose (any joint axes, hip and ankle joints in one body or several).

    ``knee`` is the hip-centre-to-ankle-centre distance across the knee (its axis and
    anchors from MuJoCo); ``analytic`` says the leg has the layout the closed form of
    :func:`aer_robot.sim.shape.lower_body.leg_ik` is exact for (hip axes z, x, y meeting in one
    point,
    knee and ankle pitch about y straight below it, ankle roll about x, the foot frame at the
    ankle centre and aligned with the pelvis at the zero pose); other legs are solved by
    damped least squares on MuJoCo's Jacobians from the closed form's answer. A leg may
    lack the hip yaw, hip roll or ankle roll (Poppy's ankles pitch only): ``joints`` holds
    the DOFs present, ``roles`` their places in :data:`LEG_JOINTS`; a missing DOF is held
    at zero (:meth:`full`, :meth:`pick` convert between the two).
    """

    side: str
    joints: tuple[int, ...]
    hip_offset_m: FloatArray   # hip joint centre in the pelvis frame, (3,)
    thigh_m: float             # hip centre to knee axis
    shank_m: float             # knee axis to ankle centre
    foot_body: int
    foot_site: int
    sole_m: FloatArray         # (4, 3) sole corners in the foot frame
    knee: HingeReach | None = None
    ankle_local_m: FloatArray = field(default_factory=lambda: np.zeros(3))  # in the foot frame
    analytic: bool = True
    qpos_adr: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    dof_adr: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    roles: tuple[int, ...] = (0, 1, 2, 3, 4, 5)

    @property
    def knee_dof(self) -> int:
        """The knee's DOF index."""
        return self.joints[self.roles.index(3)]

    def full(self, present: Sequence[float]) -> list[float]:
        """Angles of the DOFs present, in :data:`LEG_JOINTS` order with zeros for the rest."""
        out = [0.0] * len(LEG_JOINTS)
        for r, v in zip(self.roles, present, strict=True):
            out[r] = float(v)
        return out

    def pick(self, angles: Sequence[float]) -> list[float]:
        """The DOFs present's angles from a :data:`LEG_JOINTS`-ordered list."""
        return [angles[r] for r in self.roles]

    def ankle_hip_distance(self, knee_rad: float) -> float:
        """Ankle-to-hip distance for a knee bend (the triangle of 5.4.1), any knee axis."""
        if self.knee is not None:
            return self.knee.distance(knee_rad)
        a, b = self.thigh_m, self.shank_m
        return float(np.sqrt(max(a * a + b * b + 2 * a * b * np.cos(knee_rad), 1e-12)))


@dataclass(eq=False)
class ArmSpec:
    """One arm: shoulder DOFs (pitch, roll[, yaw]), elbow, geometry at the zero pose.

    Vectors are in the shoulder's parent frame at the zero pose: ``elbow_offset_m`` from the
    shoulder centre (the first shoulder joint's anchor) to the elbow's anchor,
    ``wrist_offset_m`` from there to the wrist point, ``axes`` the shoulder joints' axes
    (k, 3) and ``elbow`` reach's ``n`` the elbow's axis, whichever way it points.
    ``analytic``: the shoulder axes are orthonormal and meet in one point, so the shoulder
    angles have a closed form; otherwise they are polished by damped least squares.
    """

    side: str
    shoulder: tuple[int, ...]
    elbow: int
    parent_body: int           # the body the shoulder joints rotate in (collar or trunk)
    upper_body: int            # the body of the last shoulder joint (the upper arm)
    forearm_body: int
    shoulder_offset_m: FloatArray  # shoulder centre in the parent frame
    elbow_offset_m: FloatArray     # shoulder centre to elbow anchor (parent frame, zero pose)
    wrist_offset_m: FloatArray     # elbow anchor to wrist point (parent frame, zero pose)
    wrist_body: int            # body whose origin is the wrist point, -1: use wrist_site
    wrist_site: int
    shoulder_site: int
    shoulder_joint: int = -1   # MuJoCo joint id of the first shoulder joint (its anchor)
    axes: FloatArray = field(default_factory=lambda: np.zeros((0, 3)))
    elbow_axis: FloatArray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))
    parent_rot0: FloatArray = field(default_factory=lambda: np.eye(3))
    analytic: bool = True

    def __post_init__(self) -> None:
        #: shoulder-to-elbow, elbow-to-wrist and straight-arm shoulder-to-wrist lengths, m
        self.upper_m = float(np.linalg.norm(self.elbow_offset_m))
        self.lower_m = float(np.linalg.norm(self.wrist_offset_m))
        self.reach_m = float(np.linalg.norm(self.elbow_offset_m + self.wrist_offset_m))
        self._hinge: HingeReach | None = None
        #: the shoulder's axes as a frame (columns: roll, pitch, their cross product), in
        #: which the shoulder is the standard pitch-roll[-yaw] chain; the yaw's sign in it
        self.basis = np.eye(3)
        self.yaw_sign = 1.0
        if len(self.axes) >= 2:
            a1, a2 = self.axes[0], self.axes[1]
            self.basis = np.column_stack((a2, a1, np.cross(a2, a1)))
            if len(self.axes) >= 3:
                self.yaw_sign = 1.0 if float(self.axes[2] @ self.basis[:, 2]) >= 0 else -1.0

    @property
    def has_yaw(self) -> bool:
        return len(self.shoulder) == 3

    def reach(self, lo_rad: float, hi_rad: float) -> HingeReach:
        """Shoulder-to-wrist distance across the elbow, for the elbow's range (kept)."""
        h = self._hinge
        if h is None or h.lo != lo_rad or h.hi != hi_rad:
            h = self._hinge = HingeReach(self.elbow_offset_m, self.wrist_offset_m,
                                         self.elbow_axis, lo_rad, hi_rad)
        return h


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
        #: a second MjData for the numerical limb solves (leaves ``data``'s pose alone)
        self.scratch: Any = mujoco.MjData(m)
        #: the last numerical solution of each leg (a restart point)
        self.leg_seeds: dict[str, FloatArray] = {}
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

    def _jid(self, dof: str) -> int:
        return int(self.robot.joint_ids[self.index[dof]])

    @staticmethod
    def _clean(v: FloatArray) -> FloatArray:
        """A zero-pose vector without forward kinematics' rounding (model data are given
        far coarser than 1e-12 m), so closed forms read exactly the model's numbers."""
        out = np.round(np.asarray(v, dtype=np.float64), 12) + 0.0
        return np.asarray(out, dtype=np.float64)

    def _zero_pose(self) -> Any:
        """An MjData at the zero pose (every hinge 0, the base at the world origin)."""
        m = self.robot.model
        d = mujoco.MjData(m)
        d.qpos[:] = 0.0
        if self.free_adr >= 0:
            d.qpos[self.free_adr + 3] = 1.0
        mujoco.mj_kinematics(m, d)
        return d

    def _roles(self, what: str, side: str, roles: tuple[str, ...],
               optional: tuple[str, ...] = ()) -> list[str] | None:
        """The DOF names of a limb's roles; None when the robot has none of them (no such
        limb); an error naming the missing ones when it has only some."""
        names = [f"{side}_{r}" for r in roles]
        have = [n for n in names if n in self.index]
        extra = [f"{side}_{r}" for r in optional if f"{side}_{r}" in self.index]
        if not have and not extra:
            return None
        missing = [n for n in names if n not in self.index]
        if missing:
            raise SimError(f"{self.robot.name}: the {side} {what} has DOFs {have + extra} but "
                           f"lacks {missing}; expected DOFs {names} (joint names of "
                           "docs/robots.md)")
        return names

    def _need_site(self, name: str, what: str) -> int:
        sid = self._site(name)
        if sid < 0:
            raise SimError(f"{self.robot.name}: the {what} needs a site named {name!r} "
                           "(expected frames: docs/robots.md), the model has none")
        return sid

    def _chain_dofs(self, body: int, stop: int) -> list[int]:
        """DOF indices of the hinges on the path from ``body`` up to (not into) ``stop``."""
        m = self.robot.model
        by_jid = {int(j): i for i, j in enumerate(self.robot.joint_ids)}
        out: list[int] = []
        b = body
        while b > 0 and b != stop:
            for j in range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b])):
                if j in by_jid:
                    out.append(by_jid[j])
            b = int(m.body_parentid[b])
        return out

    def _build_legs(self) -> None:
        m = self.robot.model
        d = self._zero_pose()
        p_rot = np.array(d.xmat[self.root_body]).reshape(3, 3)
        p_pos = np.array(d.xpos[self.root_body])

        def local(v: FloatArray) -> FloatArray:
            out: FloatArray = p_rot.T @ v
            return out

        for s in SIDES:
            if self._roles("leg", s, ("hip_pitch", "knee_pitch", "ankle_pitch"),
                           optional=("hip_yaw", "hip_roll", "ankle_roll")) is None:
                continue
            roles = tuple(k for k, r in enumerate(LEG_JOINTS) if f"{s}_{r}" in self.index)
            names = [f"{s}_{LEG_JOINTS[k]}" for k in roles]
            fsite = self._need_site(f"{s}_foot", f"{s} leg")
            foot = int(m.site_bodyid[fsite])
            jids = [self._jid(n) for n in names]
            chain = self._chain_dofs(foot, self.root_body)
            idx = [self.index[n] for n in names]
            if sorted(chain) != sorted(idx):
                other = sorted(self.skeleton.dof_names[i] for i in set(chain) - set(idx))
                lost = sorted(self.skeleton.dof_names[i] for i in set(idx) - set(chain))
                raise SimError(f"{self.robot.name}: the {s} leg's chain from the pelvis to the "
                               f"body of site {s}_foot has DOFs {other} besides the leg's, or "
                               f"lacks {lost}; expected exactly {names}")
            # anchors and axes by place in LEG_JOINTS (a missing DOF has none)
            anchor = dict(zip(roles, (self._clean(d.xanchor[j]) for j in jids), strict=True))
            axis = dict(zip(roles, (self._clean(local(np.array(d.xaxis[j]))) for j in jids),
                            strict=True))
            hip = self._clean(local(anchor[2] - p_pos))    # the hip pitch axis's anchor
            knee_p = self._clean(local(anchor[3] - p_pos))
            ankle = self._clean(local(anchor[4] - p_pos))  # the ankle pitch axis's anchor
            f_rot = self._clean(np.array(d.xmat[foot]).reshape(3, 3))
            f_pos = self._clean(local(np.array(d.xpos[foot]) - p_pos))
            ankle_local = self._clean(f_rot.T @ (p_rot @ (ankle - f_pos)))
            k_dof = self.index[f"{s}_knee_pitch"]
            knee_range = (float(self.lower_rad[k_dof]), float(self.upper_rad[k_dof]))
            knee = HingeReach(knee_p - hip, ankle - knee_p, axis[3], *knee_range)
            want = [(0, 0, 1), (1, 0, 0), (0, 1, 0), (0, 1, 0), (0, 1, 0), (1, 0, 0)]
            straight = (np.allclose((knee_p - hip)[:2], 0, atol=1e-9)
                        and np.allclose((ankle - knee_p)[:2], 0, atol=1e-9)
                        and (knee_p - hip)[2] < 0 and (ankle - knee_p)[2] < 0)
            analytic = bool(
                len(roles) == len(LEG_JOINTS)
                and all(np.allclose(axis[k], w, atol=1e-9) for k, w in enumerate(want))
                and all(np.allclose(anchor[k], anchor[2], atol=1e-9) for k in (0, 1))
                and np.allclose(anchor[5], anchor[4], atol=1e-9) and straight
                and np.allclose(ankle_local, 0, atol=1e-9)
                and np.allclose(p_rot.T @ f_rot, np.eye(3), atol=1e-9))
            geoms = [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) == foot
                     and int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX)
                     and int(m.geom_contype[g]) != 0]
            if not geoms:
                raise SimError(f"{self.robot.name}: the body of site {s}_foot "
                               f"({m.body(foot).name!r}) has no colliding box; expected the "
                               "sole as a box geom there")
            g = geoms[0]
            pos, size = np.array(m.geom_pos[g]), np.array(m.geom_size[g])
            gq = np.array(m.geom_quat[g])
            g_rot = np.zeros(9)
            mujoco.mju_quat2Mat(g_rot, gq)
            g_rot3 = g_rot.reshape(3, 3)
            corners = np.array([pos + g_rot3 @ np.array([sx * size[0], sy * size[1], -size[2]])
                                for sx, sy in ((1, 1), (1, -1), (-1, -1), (-1, 1))])
            self.legs[s] = LegSpec(
                side=s, joints=tuple(idx), hip_offset_m=hip,
                thigh_m=float(np.linalg.norm(knee_p - hip)),
                shank_m=float(np.linalg.norm(ankle - knee_p)), foot_body=foot,
                foot_site=fsite, sole_m=corners, knee=knee, ankle_local_m=ankle_local,
                analytic=analytic, roles=roles,
                qpos_adr=np.array([int(m.jnt_qposadr[j]) for j in jids], dtype=np.intp),
                dof_adr=np.array([int(m.jnt_dofadr[j]) for j in jids], dtype=np.intp))

    def _build_arms(self) -> None:
        m = self.robot.model
        d = self._zero_pose()
        for s in SIDES:
            names = self._roles("arm", s, ("shoulder_pitch", "shoulder_roll", "elbow_pitch"),
                                optional=("shoulder_yaw",))
            if names is None:
                continue
            sh = [f"{s}_shoulder_{j}" for j in ("pitch", "roll", "yaw")]
            sh = [n for n in sh if n in self.index]
            elbow = f"{s}_elbow_pitch"
            sh_j = [self._jid(n) for n in sh]
            first = self._joint_body(sh[0])
            upper = self._joint_body(sh[-1])
            forearm = self._joint_body(elbow)
            parent = int(m.body_parentid[first])
            wrist_name = f"{s}_wrist_pitch"
            wrist_site = self._site(f"{s}_hand")
            if wrist_name in self.index:
                wrist_body = self._joint_body(wrist_name)
                wrist_w = np.array(d.xpos[wrist_body])
            else:
                wrist_site = self._need_site(f"{s}_hand", f"{s} arm (it has no {wrist_name})")
                wrist_body = -1
                wrist_w = np.array(d.site_xpos[wrist_site])
            r_par = self._clean(np.array(d.xmat[parent]).reshape(3, 3))
            centre = np.array(d.xanchor[sh_j[0]])
            e_jid = self._jid(elbow)
            e_anchor = np.array(d.xanchor[e_jid])
            axes = self._clean(np.array([r_par.T @ np.array(d.xaxis[j]) for j in sh_j]))
            e_axis = self._clean(r_par.T @ np.array(d.xaxis[e_jid]))
            meet = all(np.allclose(np.array(d.xanchor[j]), centre, atol=1e-9) for j in sh_j)
            ortho = bool(np.allclose(axes @ axes.T, np.eye(len(sh_j)), atol=1e-9))
            self.arms[s] = ArmSpec(
                side=s, shoulder=tuple(self.index[n] for n in sh), elbow=self.index[elbow],
                parent_body=parent, upper_body=upper, forearm_body=forearm,
                shoulder_offset_m=self._clean(r_par.T @ (centre - np.array(d.xpos[parent]))),
                elbow_offset_m=self._clean(r_par.T @ (e_anchor - centre)),
                wrist_offset_m=self._clean(r_par.T @ (wrist_w - e_anchor)),
                wrist_body=wrist_body, wrist_site=wrist_site,
                shoulder_site=self._site(f"{s}_shoulder"), shoulder_joint=sh_j[0],
                axes=axes, elbow_axis=e_axis, parent_rot0=r_par, analytic=meet and ortho)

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
        """The shoulder centre (world, m): the first shoulder joint's anchor."""
        return np.array(self.data.xanchor[arm.shoulder_joint])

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


def shape_body(robot: RobotConfig | str | Path | RobotModel) -> ShapeBody:
    """A fresh :class:`ShapeBody` (its own MjData) for a robot config (a name or path is
    read once) or a loaded model; a config's RobotModel is shared (:func:`load_robot_model`)."""
    rm = robot if isinstance(robot, RobotModel) else load_robot_model(robot)
    return ShapeBody(rm)


__all__ = ["ArmSpec", "LegSpec", "ShapeBody", "convex_hull", "inside_margin_m", "mat2quat",
           "rx", "ry", "rz", "shape_body"]
