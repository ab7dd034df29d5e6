"""Feet and stance in the rehearsal: planting, the stance chain, the stance hold (thesis 7.7).

:func:`plant_feet` places a floating base so that the stance feet keep their world pose
(the kinematic simulator, and the weld schedule of the dynamic one); :func:`chain_dofs`
are the joints between the base and a foot; :func:`stance_tension_floor` is the whole
body's gravity stiffness M g h_com that the placeholder stance hold raises the legs to;
:func:`scan_low_gains` is the low-gain check (6.2.6) with the stance legs left out.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray, IndexArray
from aer_robot.brep import BRep
from aer_robot.sim.actuators import GravityLever, LowGainWarning, low_gain_scan
from aer_robot.sim.sim_model import SimModel

#: a foot whose sole is this much above the lowest stance foot is lifted (kinematic), m
LIFT_HEIGHT_M: Final = 5e-3


def mat2quat(mat: FloatArray) -> FloatArray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat).ravel())
    return q


def _quat2mat(q: FloatArray) -> FloatArray:
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


def _anchor(pos: FloatArray, mats: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Mean frame of the stance feet: mean position, normalised mean quaternion."""
    quats = [mat2quat(r) for r in mats]
    q = quats[0].copy()
    for other in quats[1:]:
        q += other if float(np.dot(other, quats[0])) >= 0 else -other
    q /= np.linalg.norm(q)
    return pos.mean(axis=0), _quat2mat(q)


@dataclass(frozen=True)
class Placement:
    """Full ``qpos`` rows (n, nq) for joint angles with the stance feet planted, which feet
    are in stance (n, n_feet) and the world positions of the foot sites (n, n_feet, 3)."""

    qpos: FloatArray
    stance: NDArray[np.bool_]
    foot_pos_m: FloatArray


def plant_feet(sim: SimModel, joint_q_rad: FloatArray, data: Any | None = None) -> Placement:
    """Place the robot for joint angles (n, n_dofs) so the stance feet stay where they stood.

    Fixed base: the joints written into ``qpos0``. Floating base with feet: at the first
    row the base is placed so that the mean frame of the feet is flat on the floor (z = 0);
    after that the base moves so that the stance feet keep their world pose. A foot is lifted
    when its sole is more than 5 mm above the lowest foot; when the stance set changes the
    new stance frame is taken where it is (no jump). Kinematics run only at rows where a
    joint between the base and a foot changed.
    """
    m = sim.model
    rm = sim.robot
    q = np.asarray(joint_q_rad, dtype=np.float64)
    n = q.shape[0]
    qpos = np.tile(np.asarray(m.qpos0), (n, 1))
    qpos[:, rm.qpos_adr] = q
    n_feet = int(sim.foot_sites.size)
    stance = np.ones((n, n_feet), dtype=bool)
    feet_world = np.zeros((n, n_feet, 3))
    if n_feet == 0:
        return Placement(qpos, stance, feet_world)
    d = mujoco.MjData(m) if data is None else data
    if not rm.floating_base:
        d.qpos[:] = qpos[0]
        mujoco.mj_kinematics(m, d)
        feet_world[:] = np.asarray(d.site_xpos[sim.foot_sites])
        return Placement(qpos, stance, feet_world)
    adr = int(m.jnt_qposadr[rm.root_joint_id])
    legs = q[:, chain_dofs(sim)]
    changed = np.ones(n, dtype=bool)
    if n > 1:
        changed[1:] = np.any(legs[1:] != legs[:-1], axis=1)
    rows = np.flatnonzero(changed)
    world_anchor: tuple[FloatArray, FloatArray] | None = None
    r_wb = np.eye(3)
    p_wb = np.zeros(3)
    prev_set: tuple[bool, ...] = ()
    base_rows = np.empty((rows.size, 7))
    stance_rows = np.empty((rows.size, n_feet), dtype=bool)
    feet_rows = np.empty((rows.size, n_feet, 3))
    for k, i in enumerate(rows):
        d.qpos[:] = qpos[i]
        d.qpos[adr:adr + 7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(m, d)
        feet_pos = np.array(d.site_xpos[sim.foot_sites])
        feet_mat = np.array(d.site_xmat[sim.foot_sites]).reshape(n_feet, 3, 3)
        heights = (feet_pos @ r_wb.T)[:, 2]
        on = heights <= heights.min() + LIFT_HEIGHT_M
        cur_set = tuple(bool(x) for x in on)
        p_ba, r_ba = _anchor(feet_pos[on], feet_mat[on])
        if world_anchor is None:
            world_anchor = (np.array([p_ba[0], p_ba[1], 0.0]), np.eye(3))
        elif cur_set != prev_set:
            world_anchor = (p_wb + r_wb @ p_ba, r_wb @ r_ba)
        p_wa, r_wa = world_anchor
        r_wb = r_wa @ r_ba.T
        p_wb = p_wa - r_wb @ p_ba
        prev_set = cur_set
        base_rows[k, :3] = p_wb
        base_rows[k, 3:] = mat2quat(r_wb)
        stance_rows[k] = on
        feet_rows[k] = feet_pos @ r_wb.T + p_wb
    which = np.cumsum(changed) - 1
    qpos[:, adr:adr + 7] = base_rows[which]
    return Placement(qpos, stance_rows[which], feet_rows[which])


def chain_dofs(sim: SimModel) -> IndexArray:
    """DOFs on the kinematic path from the base to a foot (their change moves the base)."""
    m = sim.model
    ancestors: set[int] = set()
    for b in sim.foot_bodies:
        body = int(b)
        while body > 0:
            ancestors.add(body)
            body = int(m.body_parentid[body])
    return np.array([j for j, jid in enumerate(sim.robot.joint_ids)
                     if int(m.jnt_bodyid[jid]) in ancestors], dtype=np.intp)


def stance_tension_floor(sim: SimModel, qpos: FloatArray) -> float:
    """The whole body's gravity stiffness about its feet, M g h_com (N.m/rad) at ``qpos``.

    A stance joint with less tension than this cannot hold the body's tilt alone; two legs
    share it, and below half of it the low-gain check warns. The placeholder stance hold
    raises the lower-body tension to this value (13.3 N.m/rad on aer_humanoid). Measured on
    the greeting with the stance estimated *predictively* (``mj_rne``, legs' own weight
    only): tensions 4-10 fall within 3-7 s, 13.3 stands on sticky ground (falls at 11.6 s
    on the plain floor), 20 stands on both. With the default *sampling* estimate even 4
    stands: in the closed stance chain the sampled "external" torque contains the ground's
    reaction to the actuators, so re-solving the gains on it integrates the angle error
    (docs/rehearsal.md). A real robot has that only with foot-force or current sensing,
    hence the floor.
    """
    m = sim.model
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    feet_z = float(np.min(d.site_xpos[sim.foot_sites][:, 2])) if sim.has_feet else 0.0
    h = float(d.subtree_com[0][2]) - feet_z
    mass = float(np.sum(m.body_mass))
    return mass * float(-m.opt.gravity[2]) * max(h, 0.0)


def scan_low_gains(sim: SimModel, times: FloatArray, q: FloatArray, k_low: FloatArray,
          k_high: FloatArray, tau: FloatArray, lever: GravityLever, brep: BRep
          ) -> list[LowGainWarning]:
    """Low-gain scan (6.2.6) over all DOFs but the stance legs of a floating base, whose
    subtree gravity is not their load (they are checked against the stance floor)."""
    sk = brep.skeleton
    checked = np.ones(sim.n_dofs, dtype=bool)
    if sim.floating_base and sim.has_feet:
        checked[chain_dofs(sim)] = False
    return low_gain_scan(sk.dof_names, times, q, k_low, k_high, sk.theta_low_rad,
                         sk.theta_high_rad, tau, lever, sk.lower_rad, sk.upper_rad,
                         checked=checked)


__all__ = [
    "LIFT_HEIGHT_M", "Placement", "chain_dofs", "mat2quat", "plant_feet", "scan_low_gains",
    "stance_tension_floor",
]
