"""The dynamic rehearsal: antagonistic actuators on MuJoCo physics (thesis 6.2.7-6.2.8, 7.5, 7.7).

Commands for the whole plan are precomputed (:mod:`aer_robot.sim.control`, gravity on a grid by
``mj_rne``); the robot settles, then the loop copies one control row per step and records
the state, doing Python work only at events: sampled external torques (6.2.7), sticky-ground
weld toggles, shoves, frames and reactive controllers (7.5). docs/rehearsal.md has details.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final, NamedTuple

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.actuator import isoangle_gains
from aer_robot.arrays import FloatArray, IndexArray
from aer_robot.brep import BRep, ControlParam
from aer_robot.sim.actuators import (
    Compensation,
    GainSpace,
    LowGainWarning,
    external_torque_inverse,
    gravity_lever_from,
)
from aer_robot.sim.contacts import ContactLog, HullCache, RawContacts, contact_log, raw_contacts
from aer_robot.sim.control import (
    Commands,
    PlanSchedule,
    generate_commands,
    plan_schedule,
    resolve_compensation,
)
from aer_robot.sim.errors import SimError, bad_argument
from aer_robot.sim.feet import (
    chain_dofs,
    mat2quat,
    plant_feet,
    scan_low_gains,
    stance_tension_floor,
)
from aer_robot.sim.rehearsal import ReactiveController, Rehearsal, n_samples, sim_state
from aer_robot.sim.shove_response import SHOVE_RECOVERY_S
from aer_robot.sim.sim_model import SimModel


@dataclass(frozen=True)
class _Shove:
    body: int
    site: int
    force_n: FloatArray
    start_step: int
    stop_step: int


class DynamicRehearsal:
    """One dynamic rehearsal: precompute, settle, step, assemble."""

    def __init__(self, brep: BRep, sim: SimModel, duration: float, *, ground: str,
                 space: GainSpace, timestep_s: float, control_rate_hz: float,
                 frame_rate_hz: float, compensation: Mapping[str, Compensation | str] | None,
                 sampling_rate_hz: float, compensation_rate_hz: float, lower_body: str,
                 stance_tension: float | None, controllers: tuple[ReactiveController, ...],
                 settle_s: float, analyse: bool, progress: bool, wall0: float) -> None:
        self.brep, self.sim, self.ground, self.space = brep, sim, ground, space
        self.m = sim.model
        self.m.opt.timestep = timestep_s
        sub = 1.0 / (control_rate_hz * timestep_s)
        if abs(sub - round(sub)) > 1e-6 or round(sub) < 1:
            raise bad_argument("control_rate_hz", control_rate_hz,
                               f"a rate whose period is a whole number of {timestep_s} s steps")
        self.n_sub = round(sub)
        self.rate = control_rate_hz
        self.n = n_samples(duration, control_rate_hz)
        self.t = np.arange(self.n) / control_rate_hz
        self.frame_every = max(1, round(control_rate_hz / frame_rate_hz))
        self.sample_every = max(1, round(control_rate_hz / sampling_rate_hz))
        self.grid_every = max(1, round(control_rate_hz / compensation_rate_hz))
        self.compensation = compensation
        self.lower_body = lower_body
        self.stance_tension = stance_tension
        self.controllers = controllers
        self.settle_steps = round(settle_s * control_rate_hz)
        self.analyse = analyse
        self.progress = progress
        self.wall0 = wall0
        self.warnings: list[str] = []
        self.n_d = sim.n_dofs

    # ----- precompute ------------------------------------------------------------------
    def _plan(self) -> tuple[PlanSchedule, Commands, FloatArray, NDArray[np.bool_],
                             list[LowGainWarning]]:
        sim, m, rm = self.sim, self.m, self.sim.robot
        sk = self.brep.skeleton
        sched = plan_schedule(self.brep, self.t)
        methods = resolve_compensation(sk, self.compensation,
                                       floating_base=sim.floating_base and sim.has_feet)
        # a controller that sets these DOFs' equilibrium itself (the feedback balance of
        # 7.5.1) needs the predictive estimate there: the sampling one re-solves the gains
        # for the planned angle, an integrator that fights the controller's offsets
        forced = {n for c in self.controllers for n in getattr(c, "predictive_dofs", ())}
        if forced:
            methods = tuple(Compensation.PREDICTIVE
                            if name in forced and mth == Compensation.SAMPLING else mth
                            for name, mth in zip(sk.dof_names, methods, strict=True))
        self.methods = methods
        grid_idx = np.unique(np.append(np.arange(0, self.n, self.grid_every), self.n - 1))
        placed = plant_feet(sim, sched.value_rad[grid_idx])
        qpos_grid, stance_grid = placed.qpos, placed.stance
        scratch = mujoco.MjData(m)
        n_g, n_d = grid_idx.size, sim.n_dofs
        tau_grid = np.empty((n_g, n_d))
        axes = np.empty((n_g, n_d, 3))
        r = np.empty((n_g, n_d, 3))
        body = np.asarray(m.jnt_bodyid[rm.joint_ids])
        dof_sel, jnt_sel = _selector(rm.dof_adr), _selector(rm.joint_ids)
        body_sel = _selector(body)
        # a grid pose equal to the one before has its figures (a hold): copied, not redone
        repeat = np.zeros(n_g, dtype=bool)
        repeat[1:] = np.all(qpos_grid[1:] == qpos_grid[:-1], axis=1)
        xaxis, subtree_com, xanchor = scratch.xaxis, scratch.subtree_com, scratch.xanchor
        # the predictive estimate (6.2.7): external_torque_rne's steps, inlined (qdot = 0
        # set once; the bias force negated for the whole grid at the end)
        qpos_s, bias = scratch.qpos, np.empty(m.nv)
        scratch.qvel[:] = 0.0
        kinematics, com_pos, rne = mujoco.mj_kinematics, mujoco.mj_comPos, mujoco.mj_rne
        for g in range(n_g):
            if repeat[g]:
                tau_grid[g], axes[g], r[g] = tau_grid[g - 1], axes[g - 1], r[g - 1]
                continue
            qpos_s[:] = qpos_grid[g]
            kinematics(m, scratch)
            com_pos(m, scratch)
            rne(m, scratch, 0, bias)
            tau_grid[g] = bias[dof_sel]
            axes[g] = xaxis[jnt_sel]
            r[g] = subtree_com[body_sel] - xanchor[jnt_sel]
        np.negative(tau_grid, out=tau_grid)
        grid_t = self.t[grid_idx]

        def torque_at(times: FloatArray) -> FloatArray:
            return _interp_rows(grid_t, tau_grid, np.asarray(times))

        tau_steps = torque_at(self.t)
        floor_t: FloatArray | None = None
        self.stance_floor = 0.0
        standing = sim.floating_base and sim.has_feet
        # M g h_com at the first pose: the stance hold's default level and the stance check's
        needed = self.analyse or (self.lower_body == "hold" and self.stance_tension is None)
        gravity_level = stance_tension_floor(sim, qpos_grid[0]) if standing and needed else 0.0
        if self.lower_body == "hold" and standing:
            level = (gravity_level if self.stance_tension is None
                     else float(self.stance_tension))
            self.stance_floor = level
            floor_t = np.zeros(n_d)
            floor_t[chain_dofs(sim)] = level
        cmd = generate_commands(sched, sk, methods, tau_steps, torque_at, space=self.space,
                                control_params=self.brep.control_params,
                                tension_floor=floor_t)
        low: list[LowGainWarning] = []
        if self.analyse:
            force = m.body_subtreemass[body][:, None] * np.asarray(m.opt.gravity)[None, :]
            lever = gravity_lever_from(axes, r, np.broadcast_to(force, r.shape))
            low = scan_low_gains(sim, grid_t, sched.value_rad[grid_idx], cmd.k_low[grid_idx],
                        cmd.k_high[grid_idx], tau_grid, lever, self.brep)
            if standing:
                low += self._stance_check(grid_t, cmd, grid_idx, axes, gravity_level)
        # weld schedule (per foot, per step) from the planted stance
        stance_steps = stance_grid[np.searchsorted(grid_idx, np.arange(self.n), side="right") - 1]
        return sched, cmd, qpos_grid[0], stance_steps, low

    def _stance_check(self, grid_t: FloatArray, cmd: Commands, grid_idx: IndexArray,
                      axes: FloatArray, level: float) -> list[LowGainWarning]:
        """Stance-leg joints about horizontal axes below half the body's gravity stiffness
        ``level`` = M g h_com: the stance folds (6.2.6 for the whole body)."""
        sim = self.sim
        chain = chain_dofs(sim)
        out = []
        tension = cmd.stiffness[grid_idx]
        for j in chain:
            horizontal = np.abs(axes[:, j, 2]) < 0.5
            low = horizontal & (tension[:, j] < 0.5 * level)
            if low.any():
                i = int(np.flatnonzero(low)[0])
                out.append(LowGainWarning(
                    dof=sim.robot.joint_names[j], time_s=float(grid_t[i]), kind="unstable",
                    tension_nm_per_rad=float(tension[i, j]),
                    gravity_stiffness_nm_per_rad=0.5 * level, n_equilibria=0))
        return out

    def _shoves(self) -> list[_Shove]:
        m = self.m
        out = []
        for k, s in enumerate(self.brep.meta.get("shoves", []) or []):
            name = str(s["body"])
            body = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name))
            site = -1
            if body < 0:
                site = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name))
                if site < 0:
                    bodies = [m.body(i).name for i in range(1, m.nbody)]
                    sites = [m.site(i).name for i in range(m.nsite)]
                    raise SimError(f"shove {k}: {name!r} is neither a body nor a site of "
                                   f"{self.sim.robot.name}; bodies {bodies}, sites {sites}")
                body = int(m.site_bodyid[site])
            force = np.asarray(s["force_n"], dtype=np.float64).reshape(3)
            a = math.floor(float(s["start_s"]) * self.rate + 0.5)
            z = math.floor((float(s["start_s"]) + float(s["duration_s"])) * self.rate + 0.5)
            out.append(_Shove(body, site, force, a, max(z, a + 1)))
        return out

    # ----- run -------------------------------------------------------------------------
    def run(self) -> Rehearsal:
        sim, m, rm = self.sim, self.m, self.sim.robot
        sched, cmd, qpos0, stance_steps, low = self._plan()
        self.warnings += [w.message() for w in low]
        n, n_d = self.n, sim.n_dofs
        bias = cmd.bias_nm
        stiff = cmd.stiffness
        ctrl = np.empty((n, 3 * n_d))
        ctrl[:, :n_d] = bias
        ctrl[:, n_d:2 * n_d] = -stiff
        ctrl[:, 2 * n_d:] = -cmd.k_damping
        sampled = np.array([c == Compensation.SAMPLING for c in self.methods])
        s_idx = np.flatnonzero(sampled)
        s_dof = np.asarray(rm.dof_adr)[s_idx]
        cols: slice | IndexArray = s_idx
        cols_k: slice | IndexArray = n_d + s_idx
        if s_idx.size and np.array_equal(s_idx, np.arange(s_idx[0], s_idx[-1] + 1)):
            cols = slice(int(s_idx[0]), int(s_idx[-1]) + 1)
            cols_k = slice(n_d + int(s_idx[0]), n_d + int(s_idx[-1]) + 1)
        tension_cmd = stiff[:, cols].copy()
        value_s = np.ascontiguousarray(sched.value_rad[:, cols])
        thl_s = np.ascontiguousarray(cmd.theta_low_rad[:, cols])
        thh_s = np.ascontiguousarray(cmd.theta_high_rad[:, cols])
        lo_s = rm.skeleton.theta_low_rad[s_idx]
        hi_s = rm.skeleton.theta_high_rad[s_idx]
        overrides = bool(cmd.overridden[:, cols].any())
        d = mujoco.MjData(m)
        scratch = mujoco.MjData(m)
        d.qpos[:] = qpos0
        mujoco.mj_forward(m, d)
        every = self.sample_every

        def resample(k: int, row_ctrl: FloatArray | None = None) -> None:
            """The sampling method (6.2.7): external torque from the simulated state, gains
            re-solved for the planned angle until the next sample."""
            if not s_idx.size:
                return
            tau = external_torque_inverse(m, d, scratch, ignore_equality=sim.sticky_eq)[s_dof]
            a, z = k, min(k + every, n)
            kl, kh = isoangle_gains(value_s[a:z], tension_cmd[a:z], lo_s, hi_s, tau)
            if overrides:
                keep = cmd.overridden[a:z, cols]
                kl = np.where(keep, cmd.k_low[a:z, cols], kl)
                kh = np.where(keep, cmd.k_high[a:z, cols], kh)
            cmd.k_low[a:z, cols] = kl
            cmd.k_high[a:z, cols] = kh
            u0 = kl * thl_s[a:z] + kh * thh_s[a:z]
            ctrl[a:z, cols] = u0
            ctrl[a:z, cols_k] = -(kl + kh)
            if row_ctrl is not None:
                row_ctrl[cols] = u0[0]
                row_ctrl[cols_k] = -(kl[0] + kh[0])

        # settle at the initial pose (floor only), then weld the stance feet where they are
        row0 = ctrl[0].copy()
        for k in range(self.settle_steps):
            if k % self.sample_every == 0:
                resample(0, row0)
            d.ctrl[:] = row0
            mujoco.mj_step(m, d, self.n_sub)
        self._check_warnings(d, -self.settle_steps / self.rate)
        d.time = 0.0
        welds_on = np.zeros(sim.foot_sites.size, dtype=bool)
        weld_events: dict[int, NDArray[np.bool_]] = {}
        if self.ground == "sticky" and sim.has_feet:
            weld_events[0] = stance_steps[0]
            changes = np.flatnonzero(np.any(stance_steps[1:] != stance_steps[:-1], axis=1)) + 1
            for step in changes:
                weld_events[int(step)] = stance_steps[step]
        shoves = self._shoves()
        shove_start: dict[int, list[_Shove]] = {}
        shove_stop: dict[int, list[_Shove]] = {}
        for s in shoves:
            shove_start.setdefault(s.start_step, []).append(s)
            shove_stop.setdefault(min(s.stop_step, n), []).append(s)
        active: list[_Shove] = []

        event = [False] * n
        for k in range(0, n, self.sample_every):
            event[k] = True
        for k in (*weld_events, *shove_start, *shove_stop):
            if 0 <= k < n:
                event[k] = True
        # a controller with a ``rate_hz`` runs at its own rate and its overrides are held
        # until its next call (7.5: the balance loop is far slower than the control loop);
        # one without runs before every control step
        ctl_every = [max(1, round(self.rate / float(r)))
                     if (r := getattr(c, "rate_hz", None)) else 1 for c in self.controllers]
        if any(e == 1 for e in ctl_every):
            event = [True] * n
        else:
            for e in set(ctl_every):
                for k in range(0, n, e):
                    event[k] = True
        event_steps = [k for k in range(n) if event[k]]
        next_event = [n] * n
        for a, z in zip(event_steps, [*event_steps[1:], n], strict=True):
            next_event[a] = z
        held: list[_Held] = [_NO_HELD for _ in self.controllers]
        #: a rated controller's control_arrays (it gives its overrides as arrays), else None
        self._arrays = [getattr(c, "control_arrays", None) if e > 1 else None
                        for c, e in zip(self.controllers, ctl_every, strict=True)]
        held_from = [0] * len(self.controllers)
        #: the held overrides' spans, written into the record after the loop (in call order,
        #: so later writes win as they did when each span was written at its end)
        spans: list[tuple[int, int, _Held]] = []
        held_cols = np.zeros(0, dtype=np.intp)
        held_vals = np.zeros(0)
        frame = [False] * n
        frame_steps = list(range(0, n, self.frame_every))
        for k in frame_steps:
            frame[k] = True
        n_f = len(frame_steps)
        self.frame_steps = np.array(frame_steps, dtype=np.intp)
        qpos_rec = np.empty((n, m.nq))
        qvel_rec = np.empty((n, m.nv))
        com = np.empty((n_f, 3))
        foot_pos = np.empty((n_f, sim.foot_sites.size, 3))
        base_pos = np.empty((n_f, 3))
        base_up = np.empty((n_f, 3))
        root = max(sim.root_body, 0)
        logs: list[RawContacts] = []
        bar = _progress_bar(n, self.progress)
        q_sel, v_sel = _selector(rm.qpos_adr), _selector(rm.dof_adr)
        self._t_list: list[float] = self.t.tolist()
        elliptic = int(m.opt.cone) == int(mujoco.mjtCone.mjCONE_ELLIPTIC)
        f = 0
        # the hot loop: views bound once (MjData arrays are views of its C buffers)
        step, qpos_v, qvel_v, ctrl_v = mujoco.mj_step, d.qpos, d.qvel, d.ctrl
        subtree_com, site_xpos, xpos, xmat = d.subtree_com, d.site_xpos, d.xpos, d.xmat
        feet, n_sub, sample_every = _selector(sim.foot_sites), self.n_sub, self.sample_every
        # the rows as views, made once (a row view per step costs as much as its copy);
        # ctrl's rows see the held overrides written into ctrl at events
        qpos_rows, qvel_rows, ctrl_rows = list(qpos_rec), list(qvel_rec), list(ctrl)
        for k in range(n):
            if event[k]:
                if k in weld_events:
                    welds_on = self._set_welds(d, weld_events[k], welds_on)
                if k % sample_every == 0:
                    resample(k)
                for s in shove_stop.get(k, ()):
                    active.remove(s)
                    d.xfrc_applied[s.body] = 0.0
                active.extend(shove_start.get(k, ()))
                if self.controllers:
                    changed = self._react(k, d, cmd, ctrl, q_sel, v_sel, ctl_every, held,
                                          held_from, spans)
                    if changed:
                        held_cols, held_vals = _held_arrays(held, n_d)
                if held_cols.size:
                    # the held overrides over the rows up to the next event, at once (they
                    # change only at events; this row was read as planned_ctrl above)
                    for row in ctrl_rows[k:next_event[k]]:   # (row views: a third the cost)
                        row[held_cols] = held_vals
            qpos_rows[k][:] = qpos_v
            qvel_rows[k][:] = qvel_v
            ctrl_v[:] = ctrl_rows[k]
            for s in active:
                self._push(d, s)
            step(m, d, n_sub)
            if frame[k]:
                com[f] = subtree_com[0]
                foot_pos[f] = site_xpos[feet]
                base_pos[f] = xpos[root]
                base_up[f] = xmat[root, 2::3]
                raw = raw_contacts(m, d, f, forces=True, elliptic=elliptic)
                if raw is not None:
                    logs.append(raw)
                f += 1
                if bar is not None:
                    bar.update(k + 1 - bar.n)
                if f % 25 == 0:
                    self._check_warnings(d, float(self.t[k]))
        self._check_warnings(d, float(self.t[-1]))
        for i, h in enumerate(held):
            spans.append((held_from[i], n, h))
        _write_held(cmd, spans, disjoint=sum(e > 1 for e in ctl_every) == 1)
        if bar is not None:
            bar.update(n - bar.n)
            bar.close()
        return self._assemble(sched, cmd, qpos_rec, qvel_rec, com, foot_pos, base_pos,
                              base_up, contact_log(m, sim.geom_is_floor, logs), low)

    def _set_welds(self, d: Any, want: NDArray[np.bool_], on: NDArray[np.bool_]
                   ) -> NDArray[np.bool_]:
        sim, m = self.sim, self.m
        for i in range(sim.foot_sites.size):
            if want[i] and not on[i]:
                site = sim.foot_sites[i]
                mocap = int(m.body_mocapid[m.site_bodyid[sim.sticky_sites[i]]])
                d.mocap_pos[mocap] = d.site_xpos[site]
                d.mocap_quat[mocap] = mat2quat(np.array(d.site_xmat[site]))
            d.eq_active[sim.sticky_eq[i]] = bool(want[i])
        return want.copy()

    @staticmethod
    def _push(d: Any, s: _Shove) -> None:
        d.xfrc_applied[s.body, :3] = s.force_n
        if s.site >= 0:
            lever = np.asarray(d.site_xpos[s.site]) - np.asarray(d.xipos[s.body])
            d.xfrc_applied[s.body, 3:] = np.cross(lever, s.force_n)

    def _react(self, k: int, d: Any, cmd: Commands, ctrl: FloatArray,
               qadr: IndexArray | slice, vadr: IndexArray | slice, every: list[int],
               held: list[_Held], held_from: list[int],
               spans: list[tuple[int, int, _Held]]) -> bool:
        """Call the controllers due at step ``k``: an every-step controller's overrides go
        into this step's row; a rated one's replace its held overrides (the previous ones'
        span up to here is queued for the record). Returns whether the held set changed."""
        n_d = self.n_d
        # (copies the state owns: the DOF rows are taken from its copies of qpos and qvel)
        qpos, qvel = d.qpos.copy(), d.qvel.copy()
        state = sim_state(self._t_list[k], k, qpos[qadr], qvel[vadr], qpos, qvel, d,
                          ctrl[k].copy())
        index = self.brep.skeleton.dof_index_map
        changed = False
        for i, c in enumerate(self.controllers):
            if k % every[i]:
                continue
            arrays = self._arrays[i]
            if arrays is not None:
                # a rated controller that gives its overrides as arrays (FeedbackBalance):
                # (DOF indices, set points, (kL, kH, kd, thL, thH) rows), held as they are
                upd = arrays(state.t_s, state)
                spans.append((held_from[i], k, held[i]))
                held[i] = _NO_HELD if upd is None else _Held(np.asarray(upd[0], dtype=np.intp),
                                                             np.asarray(upd[2]))
                held_from[i] = k
                changed = True
                continue
            overrides = c.before_step(state.t_s, state)
            by_dof: dict[int, ControlParam] = {}
            for name, cp in (overrides or {}).items():
                if name not in index:
                    raise SimError(self.brep.skeleton.unknown_track_message(name))
                by_dof[index[name]] = cp
            if every[i] > 1:
                spans.append((held_from[i], k, held[i]))
                held[i], held_from[i] = _held(by_dof), k
                changed = True
                continue
            for j, cp in by_dof.items():
                cmd.set_override(k, j, cp)
                ctrl[k, j] = cp.k_low * cp.theta_low + cp.k_high * cp.theta_high
                ctrl[k, n_d + j] = -(cp.k_low + cp.k_high)
                ctrl[k, 2 * n_d + j] = -cp.k_damping
        return changed

    @staticmethod
    def _check_warnings(d: Any, t_s: float) -> None:
        for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                  mujoco.mjtWarning.mjWARN_BADQPOS):
            if d.warning[int(w)].number > 0:
                raise SimError(f"physics diverged at t = {t_s:.3f} s ({w.name}); lower the "
                               "timestep or raise joint armature/damping")

    def _assemble(self, sched: PlanSchedule, cmd: Commands, qpos_rec: FloatArray,
                  qvel_rec: FloatArray, com: FloatArray, foot_pos: FloatArray,
                  base_pos: FloatArray, base_up: FloatArray, contacts: ContactLog,
                  low: list[LowGainWarning]) -> Rehearsal:
        sim, rm = self.sim, self.sim.robot
        q = np.ascontiguousarray(qpos_rec[:, rm.qpos_adr])
        qd = np.ascontiguousarray(qvel_rec[:, rm.dof_adr])
        torque = cmd.bias_nm - cmd.stiffness * q - cmd.k_damping * qd
        applied = np.clip(torque, -sim.stall_torque_nm, sim.stall_torque_nm)
        frames = self.frame_steps
        n_f = frames.size
        polys: list[FloatArray] = [np.zeros((0, 2))] * n_f
        in_contact = np.zeros((n_f, sim.foot_sites.size), dtype=bool)
        sup = np.flatnonzero(contacts.support)
        if sup.size:
            hulls = HullCache()
            frames_sup = contacts.frame[sup]
            # the support points of all frames rounded at once, then hulled frame by frame
            rounded = hulls.rounded(contacts.pos_m[sup, :2])
            starts = np.flatnonzero(np.diff(frames_sup)) + 1
            bounds = zip([0, *starts.tolist()], [*starts.tolist(), sup.size], strict=True)
            for (a, z), f in zip(bounds, frames_sup[np.append(0, starts)].tolist(), strict=True):
                polys[f] = hulls.of_rounded(rounded[a:z])
            for i, b in enumerate(sim.foot_bodies):
                hit = sup[(contacts.body[sup] == b).any(axis=1)]
                in_contact[contacts.frame[hit], i] = True
        wall = time.perf_counter() - self.wall0
        return Rehearsal(
            robot=rm.name, mode="dynamic", ground=self.ground, actuator=str(self.space),
            servo_mode=sim.servo_mode, dof_names=rm.joint_names,
            timestep_s=float(self.m.opt.timestep), control_rate_hz=self.rate,
            frame_rate_hz=self.rate / self.frame_every, t_s=self.t,
            q_plan_rad=sched.value_rad, q_rad=q, qdot_rad_s=qd, torque_nm=torque,
            torque_applied_nm=applied, k_low=cmd.k_low, k_high=cmd.k_high,
            k_damping=cmd.k_damping, compensation=self.methods, frame_index=frames,
            frame_t_s=self.t[frames], frame_qpos=qpos_rec[frames], com_m=com,
            support_polygons=tuple(polys), contacts=contacts, foot_pos_m=foot_pos,
            foot_in_contact=in_contact, base_pos_m=base_pos, base_up=base_up,
            low_gain=tuple(low), warnings=tuple(self.warnings), sim=sim,
            plan_hash=self.brep.plan_hash(), wall_time_s=wall,
            meta={"stance_hold": self.stance_floor > 0,
                  "stance_tension_nm_per_rad": self.stance_floor,
                  "settle_s": self.settle_steps / self.rate,
                  "sampling_rate_hz": self.rate / self.sample_every,
                  "compensation_rate_hz": self.rate / self.grid_every,
                  "shoves": list(self.brep.meta.get("shoves", []) or []),
                  "plan_duration_s": float(self.brep.duration_s),
                  "shove_recovery_s": SHOVE_RECOVERY_S},
        )


class _Held(NamedTuple):
    """A rated controller's overrides held until its next call: DOF indices ``dofs`` and
    per DOF (kL, kH, kd, thL, thH) in ``params`` (n, 5). (A named tuple: made at every
    call of a rated controller, a fifth the cost of a frozen dataclass.)"""

    dofs: IndexArray
    params: FloatArray


_NO_HELD: Final = _Held(np.zeros(0, dtype=np.intp), np.zeros((0, 5)))


def _held(by_dof: Mapping[int, ControlParam]) -> _Held:
    if not by_dof:
        return _NO_HELD
    return _Held(np.fromiter(by_dof, dtype=np.intp, count=len(by_dof)),
                 np.array([(cp.k_low, cp.k_high, cp.k_damping, cp.theta_low, cp.theta_high)
                           for cp in by_dof.values()], dtype=np.float64))


def _held_arrays(held: list[_Held], n_d: int) -> tuple[IndexArray, FloatArray]:
    """The control columns and values of the held overrides (later controllers win)."""
    live = [h for h in held if h.dofs.size]
    if not live:
        return np.zeros(0, dtype=np.intp), np.zeros(0)
    if len(live) == 1:
        dofs = live[0].dofs
        # u0 = kL thL + kH thH, -K, -kd in plain floats (the same operations as the
        # elementwise ones below, a third the cost for the few DOFs a controller holds)
        u0_l: list[float] = []
        k_l: list[float] = []
        kd_l: list[float] = []
        for kl, kh, kd, tl, th in live[0].params.tolist():
            u0_l.append(kl * tl + kh * th)
            k_l.append(-(kl + kh))
            kd_l.append(-kd)
        return _held_cols(n_d, dofs), np.array(u0_l + k_l + kd_l)
    else:
        merged: dict[int, FloatArray] = {}
        for h in live:
            merged.update(zip(h.dofs.tolist(), h.params, strict=True))
        dofs = np.fromiter(merged, dtype=np.intp, count=len(merged))
        p = np.array(list(merged.values()))
    # u0 = kL thL + kH thH, -K, -kd (the same float operations as per ControlParam),
    # written into one buffer; the columns of a DOF set are built once (a controller
    # overrides the same few sets again and again)
    n = dofs.size
    vals = np.empty(3 * n)
    u0, big_k = vals[:n], vals[n:2 * n]
    np.multiply(p[:, 0], p[:, 3], out=u0)
    u0 += p[:, 1] * p[:, 4]
    np.add(p[:, 0], p[:, 1], out=big_k)
    np.negative(big_k, out=big_k)
    np.negative(p[:, 2], out=vals[2 * n:])
    return _held_cols(n_d, dofs), vals


def _held_cols(n_d: int, dofs: IndexArray) -> IndexArray:
    """The (u0, -K, -kd) control columns of a DOF set, built once per set."""
    key = (n_d, dofs.tobytes())
    cols = _HELD_COLS.get(key)
    if cols is None:
        cols = np.concatenate([dofs, n_d + dofs, 2 * n_d + dofs])
        cols.setflags(write=False)
        if len(_HELD_COLS) < 256:
            _HELD_COLS[key] = cols
    return cols


#: the control columns of held DOF sets, by (n_dofs, the DOF indices' bytes)
_HELD_COLS: dict[tuple[int, bytes], IndexArray] = {}


def _write_held(cmd: Commands, spans: list[tuple[int, int, _Held]], *,
                disjoint: bool = False) -> None:
    """Write held overrides into the record's rows [a, z), span by span in order; with
    ``disjoint`` (one controller's spans: no two share a row) spans over the same DOFs are
    written at once."""
    live = [(a, z, h) for a, z, h in spans if z > a and h.dofs.size]
    if disjoint:
        groups: dict[bytes, list[tuple[int, int, _Held]]] = {}
        for span in live:
            groups.setdefault(span[2].dofs.tobytes(), []).append(span)
        for group in groups.values():
            j = group[0][2].dofs
            lengths = np.array([z - a for a, z, _ in group])
            rows = np.repeat(np.array([a for a, _, _ in group]) - np.cumsum(lengths) + lengths,
                             lengths) + np.arange(int(lengths.sum()))
            p = np.repeat(np.stack([h.params for _, _, h in group]), lengths, axis=0)
            r = rows[:, None]
            cmd.k_low[r, j] = p[:, :, 0]
            cmd.k_high[r, j] = p[:, :, 1]
            cmd.k_damping[r, j] = p[:, :, 2]
            cmd.theta_low_rad[r, j] = p[:, :, 3]
            cmd.theta_high_rad[r, j] = p[:, :, 4]
            cmd.overridden[r, j] = True
        return
    for a, z, h in live:
        j, p = h.dofs, h.params
        cmd.k_low[a:z, j] = p[:, 0]
        cmd.k_high[a:z, j] = p[:, 1]
        cmd.k_damping[a:z, j] = p[:, 2]
        cmd.theta_low_rad[a:z, j] = p[:, 3]
        cmd.theta_high_rad[a:z, j] = p[:, 4]
        cmd.overridden[a:z, j] = True


def _selector(adr: IndexArray) -> IndexArray | slice:
    """A slice for contiguous addresses (a view, copied by the caller), else the indices."""
    a = np.asarray(adr, dtype=np.intp)
    if a.size and np.array_equal(a, np.arange(a[0], a[0] + a.size)):
        return slice(int(a[0]), int(a[0]) + a.size)
    return a


def _interp_rows(xp: FloatArray, fp: FloatArray, x: FloatArray) -> FloatArray:
    """Row-wise linear interpolation of fp (len(xp), k) at x (m,), clamped at the ends."""
    if xp.size == 1:
        return np.repeat(fp, x.size, axis=0)
    i = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, xp.size - 2)
    w = np.clip((x - xp[i]) / (xp[i + 1] - xp[i]), 0.0, 1.0)[:, None]
    return np.asarray(fp[i] * (1.0 - w) + fp[i + 1] * w)


def _progress_bar(total: int, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", desc="rehearsal")


__all__ = [
    "DynamicRehearsal",
]
