"""The kinematic rehearsal: DOF values set directly, feet planted (thesis 7.5, 7.7).

The plan (with ControlParam values and reactive-controller overrides) sampled at the frame
rate, the floating base placed by :func:`aer_robot.sim.feet.plant_feet`, then kinematics and
collision detection per frame for self-contacts, COM and the planted support polygon; the
low-gain scan (6.2.6) from the subtree gravity at each frame.
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from aer_robot.actuator import isoangle_gains
from aer_robot.arrays import FloatArray
from aer_robot.brep import BRep
from aer_robot.sim.actuators import LowGainWarning, gravity_lever_from
from aer_robot.sim.contacts import RawContacts, contact_log, planted_support, raw_contacts
from aer_robot.sim.errors import SimError
from aer_robot.sim.feet import plant_feet, scan_low_gains
from aer_robot.sim.rehearsal import ReactiveController, Rehearsal, SimState, n_samples
from aer_robot.sim.sim_model import SimModel


def _quat_up(quat: FloatArray) -> FloatArray:
    """World z axis of frames given as quaternions (n, 4) (w, x, y, z)."""
    w, x, y, z = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    return np.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), axis=1)


def _kinematic_overrides(brep: BRep, sim: SimModel, t: FloatArray, q: FloatArray,
                         control_rate_hz: float,
                         controllers: tuple[ReactiveController, ...]) -> FloatArray:
    """The DOF values the kinematic simulator receives (7.5): the plan's, replaced by the
    ``value`` of ControlParams (keyed by control step = round(t x control rate)) and of
    reactive controllers, which are called once per frame with the planned state."""
    if not brep.control_params and not controllers:
        return q
    out = q.copy()
    steps = np.round(t * control_rate_hz).astype(np.int64)
    frame_of = {int(k): i for i, k in enumerate(steps)}
    index = brep.skeleton.dof_index_map
    for (track, step), cp in brep.control_params.items():
        i = frame_of.get(step)
        if i is not None and track in index:
            out[i, index[track]] = cp.value
    if controllers:
        m = sim.model
        d = mujoco.MjData(m)
        qdot = np.gradient(q, t, axis=0) if t.size > 1 else np.zeros_like(q)
        placed = plant_feet(sim, out, d).qpos
        for i in range(t.size):
            d.qpos[:] = placed[i]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            state = SimState(t_s=float(t[i]), step=int(steps[i]), q_rad=out[i].copy(),
                             qdot_rad_s=qdot[i], qpos=placed[i].copy(),
                             qvel=np.zeros(m.nv), data=d)
            for c in controllers:
                for name, cp in (c.before_step(state.t_s, state) or {}).items():
                    if name not in index:
                        raise SimError(brep.skeleton.unknown_track_message(name))
                    out[i, index[name]] = cp.value
    return out


def rehearse_kinematic(brep: BRep, sim: SimModel, duration: float, rate_hz: float,
                        wall0: float, *, analyse: bool, control_rate_hz: float,
                        controllers: tuple[ReactiveController, ...]) -> Rehearsal:
    m = sim.model
    rm = sim.robot
    n = n_samples(duration, rate_hz)
    t = np.arange(n) / rate_hz
    samples = brep.sample(t)
    n_d = sim.n_dofs
    q_plan = np.ascontiguousarray(samples.value[:, :n_d])
    q = _kinematic_overrides(brep, sim, t, q_plan, control_rate_hz, controllers)
    d = mujoco.MjData(m)
    placed = plant_feet(sim, q, d)
    qpos, stance = placed.qpos, placed.stance
    # self-contacts only: the floor is switched off (the support comes from the planted soles)
    saved = (m.geom_contype[sim.floor_geoms].copy(), m.geom_conaffinity[sim.floor_geoms].copy())
    m.geom_contype[sim.floor_geoms] = 0
    m.geom_conaffinity[sim.floor_geoms] = 0
    com = np.empty((n, 3))
    logs: list[RawContacts] = []
    joint_body = np.asarray(m.jnt_bodyid[rm.joint_ids])
    jid = rm.joint_ids
    axes = np.empty((n if analyse else 0, n_d, 3))
    anchors = np.empty_like(axes)
    sub_com = np.empty_like(axes)
    try:
        for i in range(n):
            d.qpos[:] = qpos[i]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_collision(m, d)
            com[i] = d.subtree_com[0]
            if d.ncon:
                raw = raw_contacts(m, d, i, forces=False)
                if raw is not None:
                    logs.append(raw)
            if analyse:
                axes[i] = d.xaxis[jid]
                anchors[i] = d.xanchor[jid]
                sub_com[i] = d.subtree_com[joint_body]
    finally:
        m.geom_contype[sim.floor_geoms] = saved[0]
        m.geom_conaffinity[sim.floor_geoms] = saved[1]
    polys = planted_support(sim, qpos, stance, d)
    if rm.floating_base:
        adr = int(m.jnt_qposadr[rm.root_joint_id])
        base_pos = qpos[:, adr:adr + 3].copy()
        base_up = _quat_up(qpos[:, adr + 3:adr + 7])
    else:
        base_pos = np.zeros((n, 3))
        base_up = np.tile([0.0, 0.0, 1.0], (n, 1))
    qdot = np.gradient(q, t, axis=0) if n > 1 else np.zeros_like(q)
    nan = np.full_like(q, np.nan)
    tension = np.ascontiguousarray(samples.tension)
    low: list[LowGainWarning] = []
    if analyse:
        force = m.body_subtreemass[joint_body][:, None] * np.asarray(m.opt.gravity)[None, :]
        r = sub_com - anchors
        lever = gravity_lever_from(axes, r, np.broadcast_to(force, r.shape))
        tau = lever.torque_nm
        kl, kh = isoangle_gains(q, tension, rm.skeleton.theta_low_rad,
                                rm.skeleton.theta_high_rad, tau)
        low = scan_low_gains(sim, t, q, kl, kh, tau, lever, brep)
    wall = time.perf_counter() - wall0
    return Rehearsal(
        robot=rm.name, mode="kinematic", ground="planted", actuator="none",
        servo_mode=sim.servo_mode, dof_names=rm.joint_names, timestep_s=1.0 / rate_hz,
        control_rate_hz=rate_hz, frame_rate_hz=rate_hz, t_s=t, q_plan_rad=q_plan, q_rad=q,
        qdot_rad_s=qdot, torque_nm=nan, torque_applied_nm=nan.copy(), k_low=samples.k_low,
        k_high=samples.k_high, k_damping=np.ascontiguousarray(samples.damping),
        compensation=(), frame_index=np.arange(n, dtype=np.intp), frame_t_s=t,
        frame_qpos=qpos, com_m=com,
        support_polygons=polys, contacts=contact_log(m, sim.geom_is_floor, logs),
        foot_pos_m=placed.foot_pos_m, foot_in_contact=stance, base_pos_m=base_pos,
        base_up=base_up, low_gain=tuple(low), warnings=tuple(w.message() for w in low),
        sim=sim, plan_hash=brep.plan_hash(), wall_time_s=wall,
        meta={"stance_hold": False, "planned_contacts": True},
    )


__all__ = [
    "rehearse_kinematic",
]
