"""The rehearsal's balance controllers, reactive controllers of 7.5 (thesis 5.3, 7.5.1, 7.7).

:class:`FeedbackBalance` (the first dynamic controller of 7.5.1, eqs 7.3-7.4, the default of
``aer rehearse``) offsets the stance ankles' set points from the centre of mass's projection
error and velocity, on the plain floor; :class:`BalanceReactive` runs the kinematic balance
of 5.3 as a reactive controller on the sticky ground (7.7). Both keep the plan's stiffness
and gravity compensation and only move the equilibrium. Notes: docs/rehearsal.md,
"sim/balance_control.py" and "Lower body, balance and the ground".
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.actuator import isoangle_gains
from aer_robot.arrays import FloatArray
from aer_robot.brep import BRep, ControlParam
from aer_robot.sim.errors import bad_argument
from aer_robot.sim.models import RobotModel
from aer_robot.sim.rehearsal import SimState
from aer_robot.sim.shape.balance import KinematicBalanceController
from aer_robot.sim.sim_model import SimModel, build_sim_model

#: one stance's overridden DOFs, offset signs, (u0, -K, -kd) control columns, thL, thH, span
_StanceCfg = tuple[NDArray[np.intp], list[float], NDArray[np.intp], list[float], list[float],
                   list[float]]
SIGNALS = ("balance_x_m", "balance_y_m", "dominant_foot")


class BalanceReactive:
    """A ReactiveController running the kinematic balance on the lower body."""

    def __init__(self, brep: BRep, robot: str | Path | RobotModel, *,
                 control_rate_hz: float = 500.0, gain_per_s: float = 6.0,
                 update_rate_hz: float = 50.0) -> None:
        self.brep = brep
        self.ctl = KinematicBalanceController(robot, gain_per_s=gain_per_s)
        sk = brep.skeleton
        self.legs = [d.name for d in sk.dofs if d.zone == "lower_body"]
        self.leg_index = np.array([sk.dof_index_map[n] for n in self.legs], dtype=np.int64)
        self.dt_s = 1.0 / control_rate_hz
        n = int(np.ceil(brep.duration_s * control_rate_hz)) + 2
        self._t = np.arange(n) * self.dt_s
        s = brep.sample(self._t)
        self._q = s.value[:, : s.n_dofs]
        self._tension = s.tension
        self._damping = s.damping
        self._sig = {name: (s.column(name) if name in s.tracks else np.zeros(n))
                     for name in SIGNALS}
        self._lo = sk.theta_low_rad
        self._hi = sk.theta_high_rad
        self._last_t: float | None = None
        self._period_s = 1.0 / update_rate_hz
        self._cached: dict[str, ControlParam] = {}
        self.ctl.reset()

    def _row(self, t_s: float) -> int:
        return int(min(max(round(t_s / self.dt_s), 0), self._t.size - 1))

    def before_step(self, t_s: float, state: SimState) -> Mapping[str, ControlParam] | None:
        # the leg commands are refreshed at update_rate_hz (the balance loop is far slower
        # than the servo loop) and held in between
        if self._last_t is not None and t_s - self._last_t < self._period_s - 1e-9:
            return self._cached
        k = self._row(t_s)
        q_plan = self._q[k]
        signals = {name: float(v[k]) for name, v in self._sig.items()}
        # the kinematic simulator calls once per frame, the dynamic one once per control step
        dt = self.dt_s if self._last_t is None else max(t_s - self._last_t, 0.0)
        self._last_t = t_s
        angles = self.ctl.step(state.data, q_plan, signals, dt)
        out: dict[str, ControlParam] = {}
        n_d = q_plan.size
        for name, j in zip(self.legs, self.leg_index, strict=True):
            if name not in angles:
                continue
            q_b = float(angles[name])
            lo, hi = float(self._lo[j]), float(self._hi[j])
            q_b = min(max(q_b, lo + 1e-6), hi - 1e-6)
            if state.planned_ctrl is not None:
                u0 = float(state.planned_ctrl[j])
                big_k = -float(state.planned_ctrl[n_d + j])
                kd = -float(state.planned_ctrl[2 * n_d + j])
                u_new = u0 + big_k * (q_b - float(q_plan[j]))
                k_high = float(np.clip((u_new - big_k * lo) / (hi - lo), 0.0, big_k))
                k_low = big_k - k_high
            else:
                t = float(self._tension[k, j])
                kl, kh = isoangle_gains(q_b, t, lo, hi)
                k_low, k_high, kd = float(kl), float(kh), float(self._damping[k, j])
            out[name] = ControlParam(q_b, k_low, k_high, kd, lo, hi)
        self._cached = out
        return out


#: the sway joints of a leg: (ankle pitch, ankle roll), (hip pitch, hip roll)
SWAY_JOINTS: Final = (("ankle_pitch", "ankle_roll"), ("hip_pitch", "hip_roll"))
#: the largest ankle offset the feedback controller commands, rad
MAX_OFFSET_RAD: Final = 0.3
#: one stance foot this much higher than the other is off the floor: the offset is held, m
LIFT_M: Final = 2e-3
#: foot placement (FeedbackBalance._place): the rate its hip offsets accumulate at, /s
PLACE_PER_S: Final = 30.0
#: foot placement's proportional gain (1: the hip offsets that would move a rigid leg's
#: foot by the whole error)
PLACE_P: Final = 2.0
#: rocking damping (FeedbackBalance): the shift per COM velocity while rocking, s
ROCK_KD_S: Final = 0.06
#: the largest foot-placement offset of a hip, rad
MAX_PLACE_RAD: Final = 0.1
#: one stance foot this much higher than the other is placed, not stood on, m
PLACE_LIFT_M: Final = 1e-3


class FeedbackBalance:
    """The feedback balance controller of 7.5.1 (eqs 7.3-7.4) for a plain floor.

    Every ``1 / rate_hz`` s (the rehearsal holds its overrides in between) it takes the
    centre of mass's projection X (``subtree_com`` of the base) and its velocity (the
    difference since the last update), the desired projection X_D (the centre of the stance
    feet's sole sites plus the plan's ``balance_x_m`` forward and ``balance_y_m`` left, in
    the feet's heading; the ``dominant_foot`` signal picks one foot), and forms the
    correction of eqs 7.3-7.4 in the stance frame, as a shift of the pelvis:

        shift = kp (X_D - X) - kd Xdot      (m; kp dimensionless, kd in s)

    clipped to ``max_shift_m``, and held (not accumulated) while a planned stance foot is
    more than ``lift_m`` above the other (anti-windup: rocking on one foot's edge, the
    ankles cannot move the centre of pressure; docs/thesis-deviations.md). The ankle offsets
    (pitch, roll) that sway the stance legs' parallelogram by that shift (from the joints'
    world axes and the hip-ankle vector at this instant) are added to both stance ankles'
    set points, and their negatives to the stance hips' pitch and roll, so the pelvis keeps
    its orientation (exact for level pelvis and flat feet, hip yaw 0). A robot whose ankles
    only pitch (Poppy) sways forward and back only: the roll pair is left to the plan. Each
    override keeps the plan's stiffness K and its gravity compensation u0 and moves the
    equilibrium: u0' = u0 + K offset (eqs 6.8-6.11).

    Two terms beyond 7.5.1 act only while a stance foot is lifted (a shove that tips the
    robot onto one foot's edge): foot placement (:meth:`_place`: the lifted leg's hips
    servoed so the foot lands where it stood) and rocking damping (the held shift less
    ``rock_kd_s`` times the COM velocity); docs/thesis-deviations.md.

    The thesis gives no gains; ours are measured on aer_humanoid (docs/rehearsal.md): kp
    4 /s, kd 1 (the accumulated form), at 100 Hz.
    """

    def __init__(self, brep: BRep, robot: str | Path | RobotModel | SimModel, *,
                 kp_per_s: float = 4.0, kd: float = 1.0, rate_hz: float = 100.0,
                 max_shift_m: float = 0.04, lift_m: float = LIFT_M,
                 place_per_s: float = PLACE_PER_S, place_lift_m: float = PLACE_LIFT_M,
                 place_p: float = PLACE_P, rock_kd_s: float = ROCK_KD_S) -> None:
        for name, v in (("kp_per_s", kp_per_s), ("kd", kd), ("max_shift_m", max_shift_m),
                        ("lift_m", lift_m), ("place_per_s", place_per_s),
                        ("place_lift_m", place_lift_m), ("place_p", place_p),
                        ("rock_kd_s", rock_kd_s)):
            if not (math.isfinite(v) and v >= 0):
                raise bad_argument(name, v, "a finite number >= 0")
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise bad_argument("rate_hz", rate_hz, "a positive rate (Hz)")
        sim = robot if isinstance(robot, SimModel) else build_sim_model(robot)
        m = sim.model
        sk = brep.skeleton
        if not (sim.floating_base and sim.foot_sites.size == 2):
            lacking = [f for f in ("l_foot", "r_foot")
                       if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f) < 0]
            raise bad_argument(
                "robot", sim.robot.name,
                "a floating-base robot with two feet (" + (
                    f"it lacks the foot sites {', '.join(lacking)}; aer robot import adds them"
                    if lacking else "its base is fixed") + ")")
        self.brep = brep
        self.kp, self.kd, self.max_shift_m = float(kp_per_s), float(kd), float(max_shift_m)
        #: a planned stance foot this much higher than the other is off the floor, m
        self.lift_m = float(lift_m)
        #: foot placement (:meth:`_place`): its rate (/s) and the lift that starts it (m)
        self.place_per_s, self.place_lift_m = float(place_per_s), float(place_lift_m)
        self.place_p = float(place_p)
        #: rocking damping: while rocking, the shift is the held one less rock_kd_s Xdot
        self.rock_kd_s = float(rock_kd_s)
        #: the rehearsal calls :meth:`before_step` at this rate and holds the result
        self.rate_hz = float(rate_hz)
        self.root_body = int(sim.root_body)
        self.foot_sites = np.asarray(sim.foot_sites, dtype=np.intp)
        self._foot_site = [int(v) for v in self.foot_sites]
        sides = ("l", "r")
        self.dof: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {}
        self.jid: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {}
        #: every leg has its ankle and hip roll: the sway is 2D, else pitch only
        self.sway_roll = all(f"{s}_{r}" in sk.dof_index_map for s in sides
                             for r in ("ankle_roll", "hip_roll"))
        for s in sides:
            (a_p, a_r), (h_p, h_r) = ((f"{s}_{a}", f"{s}_{b}") for a, b in SWAY_JOINTS)
            if not self.sway_roll:
                a_r, h_r = a_p, h_p   # placeholders, never overridden (pitch-only sway)
            missing = [n for n in (a_p, a_r, h_p, h_r) if n not in sk.dof_index_map]
            if missing:
                raise bad_argument("robot", sim.robot.name,
                                   f"a robot with the sway joints (missing {missing})")
            ix = sk.dof_index_map
            self.dof[s] = ((ix[a_p], ix[a_r]), (ix[h_p], ix[h_r]))
            self.jid[s] = ((int(m.joint(a_p).id), int(m.joint(a_r).id)),
                           (int(m.joint(h_p).id), int(m.joint(h_r).id)))
        self.names = sk.dof_names
        #: the rehearsal uses the predictive gravity estimate on these (aer_robot.sim.dynamic): the
        #: sampling estimate would integrate the offsets away
        self.predictive_dofs = tuple(d.name for d in sk.dofs if d.zone == "lower_body")
        self._lo = sk.theta_low_rad
        self._hi = sk.theta_high_rad
        self._lo_f = [float(v) for v in self._lo]
        self._hi_f = [float(v) for v in self._hi]
        self.dt_s = 1.0 / self.rate_hz
        sig_rate = 100.0
        n = int(np.ceil(brep.duration_s * sig_rate)) + 2
        t = np.arange(n) / sig_rate
        smp = brep.sample(t)
        self._sig_rate = sig_rate
        self._sig = {name: (smp.column(name) if name in smp.tracks else np.zeros(n))
                     for name in SIGNALS}
        self._dominant = self._sig["dominant_foot"].tolist()
        self._bx = self._sig["balance_x_m"].tolist()
        self._by = self._sig["balance_y_m"].tolist()
        self._q = smp.value[:, : smp.n_dofs]
        self._n_rows = int(self._q.shape[0])
        # the overridden DOFs and offset signs (+ankles, -hips) per stance: [one foot][foot]
        # (left or right alone) and [both][0] (the left leg's four, then the right's)
        legs = [np.array([ap, ar, hp, hr], dtype=np.intp)
                for (ap, ar), (hp, hr) in (self.dof["l"], self.dof["r"])]
        sign = np.array([1.0, 1.0, -1.0, -1.0])
        if not self.sway_roll:   # (ankle pitch, hip pitch): the pitch entries only
            legs = [leg[[0, 2]] for leg in legs]
            sign = np.array([1.0, -1.0])
        n_d = len(sk.dofs)

        def cfg(dofs: NDArray[np.intp], sgn: FloatArray) -> _StanceCfg:
            lo, hi = self._lo[dofs], self._hi[dofs]
            return (dofs, sgn.tolist(), np.stack([dofs, n_d + dofs, 2 * n_d + dofs]),
                    lo.tolist(), hi.tolist(), (hi - lo).tolist())

        one = [cfg(legs[0], sign), cfg(legs[1], sign)]
        both = cfg(np.concatenate(legs), np.concatenate([sign, sign]))
        self._stance_dofs = (one, [both, both])
        self._q_rows: list[list[float]] = self._q.tolist()
        self._dofs_lists = tuple([c[0].tolist() for c in group] for group in self._stance_dofs)
        self._rot = np.zeros((2, 2))
        # per row of the signals the stance (0 left, 1 right, 2 both), and per stance its
        # feet and the rows of site and joint arrays control_arrays reads
        self._stance_of = [0 if v >= 0.5 else 1 if v <= -0.5 else 2 for v in self._dominant]
        self._stance_rows: list[tuple[list[int], NDArray[np.intp], NDArray[np.intp],
                                      NDArray[np.intp], list[tuple[int, int, int, int]]]] = []
        for feet in ([0], [1], [0, 1]):
            anchors: list[int] = []
            axes: list[int] = []
            terms: list[tuple[int, int, int, int]] = []
            for i in feet:
                (ap, ar), (hp, _) = self.jid["lr"[i]]
                ankle = [ap, ar] if self.sway_roll else [ap]
                h = len(anchors)
                for c in range(len(ankle)):
                    terms.append((h, h + 3 + 3 * c, len(axes) + 3 * c, c))
                anchors += [3 * j + e for j in (hp, *ankle) for e in range(3)]
                axes += [3 * j + e for j in ankle for e in range(3)]
            self._stance_rows.append((feet, self.foot_sites[feet],
                                      np.array(anchors, dtype=np.intp),
                                      np.array(axes, dtype=np.intp), terms))
        # foot placement (docs/thesis-deviations.md): per leg the flat rows of xanchor (hip
        # pitch, hip roll, ankle pitch) and of xaxis (hip pitch, hip roll)
        self._swing_rows: list[tuple[NDArray[np.intp], NDArray[np.intp]]] = []
        for s in sides:
            (ap, _), (hp, hr) = self.jid[s]
            self._swing_rows.append((
                np.array([3 * j + e for j in (hp, hr, ap) for e in range(3)], dtype=np.intp),
                np.array([3 * j + e for j in (hp, hr) for e in range(3)], dtype=np.intp)))
        self.reset()

    def reset(self) -> None:
        self._last_t: float | None = None
        self._last_com = (0.0, 0.0)
        #: the last update's error X_D - X and velocity in the stance frame (m, m/s)
        self.last_error_m = np.zeros(2)
        self.last_velocity_m_s = np.zeros(2)
        self.last_shift_m = np.zeros(2)
        self._last_shift = (0.0, 0.0)
        #: each foot's sole position (x, y) on the last update with both feet down, m
        self._foot_ref: list[tuple[float, float] | None] = [None, None]
        #: each leg's foot-placement offsets (hip pitch, hip roll), rad
        self._swing = [(0.0, 0.0), (0.0, 0.0)]
        self._swing_int = [(0.0, 0.0), (0.0, 0.0)]
        self._last_dh = 0.0

    def before_step(self, t_s: float, state: SimState) -> Mapping[str, ControlParam] | None:
        upd = self.control_arrays(t_s, state)
        if upd is None:
            return None
        dofs, value, params = upd
        return {self.names[j]: ControlParam(v, *p)
                for j, v, p in zip(dofs.tolist(), value.tolist(), params.tolist(), strict=True)}

    def control_arrays(self, t_s: float, state: SimState
               ) -> tuple[NDArray[np.intp], FloatArray, FloatArray] | None:
        """One update as arrays: the overridden DOFs, their set points (rad) and per DOF
        (kL, kH, kd, thL, thH); None for no override. :meth:`before_step` wraps it in
        ControlParams; the dynamic rehearsal takes the arrays (aer_robot.sim.dynamic)."""
        d = state.data
        # one row of the plan's signals and angles at this time
        row = round(t_s * self._sig_rate)
        row = 0 if row < 0 else self._n_rows - 1 if row > self._n_rows - 1 else row
        # the plan's stance (dominant_foot: +1 left, -1 right, 0 both), not the contacts of
        # the moment: a foot a shove lifts is still meant to stand, so X_D stays put
        st = self._stance_of[row]
        stance, sites, anchors, axes, terms = self._stance_rows[st]
        # plain floats (the same operations as numpy's sum and mean over the stance feet);
        # each MjData array read once, its rows gathered in one indexing
        site_xpos, site_xmat = d.site_xpos, d.site_xmat
        fx, _, _, fy = site_xmat[sites[0], :4].tolist()
        px, py, h0 = site_xpos[sites[0]].tolist()
        # a stance foot off the floor (the robot rocks on the other foot's edge): the ankles
        # cannot move the centre of pressure there, so the offset is held, not accumulated
        # (anti-windup; what it accumulated would throw the robot onto the other foot)
        rocking = False
        if len(stance) == 2:
            m0, _, _, m3 = site_xmat[sites[1], :4].tolist()
            p0, p1, h1 = site_xpos[sites[1]].tolist()
            feet_xy = ((px, py), (p0, p1))
            fx, fy, px, py = fx + m0, fy + m3, px + p0, py + p1
            rocking = abs(h0 - h1) > self.lift_m
        yaw = math.atan2(fy, fx)
        cy, sy = math.cos(yaw), math.sin(yaw)
        n_st = len(stance)
        bx, by = self._bx[row], self._by[row]
        com_x, com_y = d.subtree_com[self.root_body, :2].tolist()
        com = (com_x, com_y)
        delta = np.array((px / n_st + (cy * bx - sy * by) - com_x,
                          py / n_st + (sy * bx + cy * by) - com_y))
        if self._last_t is None or t_s <= self._last_t:
            vel_w = np.zeros(2)
        else:
            dt_w = t_s - self._last_t
            vel_w = np.array(((com_x - self._last_com[0]) / dt_w,
                              (com_y - self._last_com[1]) / dt_w))
        self._last_t, self._last_com = t_s, com
        rot = self._rot  # world -> stance frame
        rot[0, 0], rot[0, 1], rot[1, 0], rot[1, 1] = cy, sy, -sy, cy
        err = rot @ delta
        vel = rot @ vel_w
        # eqs 7.3-7.4: the offset accumulates, per second here (rate-independent gains);
        # in plain floats, the same elementwise operations (and np.linalg.norm's a a + b b)
        (e0, e1), (v0, v1) = err.tolist(), vel.tolist()
        ls0, ls1 = self._last_shift
        kp, kd_s, dt = self.kp, self.kd, self.dt_s
        if rocking:
            s0, s1 = ls0, ls1
        else:
            s0 = ls0 + dt * (kp * e0 - kd_s * v0)
            s1 = ls1 + dt * (kp * e1 - kd_s * v1)
        norm = math.sqrt(s0 * s0 + s1 * s1)
        if norm > self.max_shift_m:
            scale = self.max_shift_m / norm
            s0, s1 = s0 * scale, s1 * scale
        self._last_shift = (s0, s1)
        if rocking:   # rocking damping: the held shift, less rock_kd_s times Xdot
            kr = self.rock_kd_s
            s0, s1 = s0 - kr * v0, s1 - kr * v1
        shift = np.array((s0, s1))
        self.last_error_m, self.last_velocity_m_s, self.last_shift_m = err, vel, shift
        # the pelvis moves by J @ offsets when both ankles turn by +offset and the hips by
        # -offset (the foot fixed, the shank turns by -offset about the ankle's axis); the
        # cross products in plain floats (the same operations as np.cross, a tenth the cost);
        # per stance leg the rows (hip pitch, ankle pitch[, ankle roll]) of xanchor and
        # (ankle pitch[, ankle roll]) of xaxis
        # (flat: taken from the raveled arrays; ``terms`` the offsets of the hip's anchor,
        # the ankle joint's anchor and axis, and the column, leg by leg)
        anc = d.xanchor.ravel().take(anchors).tolist()
        axs = d.xaxis.ravel().take(axes).tolist()
        j00 = j01 = j10 = j11 = 0.0
        for h, q, x, c in terms:
            ax, ay, az = axs[x:x + 3]
            lx, ly, lz = anc[h] - anc[q], anc[h + 1] - anc[q + 1], anc[h + 2] - anc[q + 2]
            cx, cy_ = -(ay * lz - az * ly), -(az * lx - ax * lz)
            if c == 0:
                j00, j10 = j00 + cx, j10 + cy_
            else:
                j01, j11 = j01 + cx, j11 + cy_
        b0, b1 = (rot.T @ shift).tolist()
        if self.sway_roll:
            solved = _solve2(j00 / n_st, j01 / n_st, j10 / n_st, j11 / n_st, b0, b1)
        else:   # the pitch offset nearest the shift (least squares), no roll
            a0, a1 = j00 / n_st, j10 / n_st
            nn = a0 * a0 + a1 * a1
            solved = ((a0 * b0 + a1 * b1) / nn, 0.0) if nn > 0.0 else None
        if solved is None:  # the legs are folded flat: no sway possible
            return None
        # (conditional expressions: what min(max(x, lo), hi) returns, at a fifth the cost)
        off_p, off_r = solved
        off_p = -MAX_OFFSET_RAD if off_p < -MAX_OFFSET_RAD else off_p
        off_p = MAX_OFFSET_RAD if off_p > MAX_OFFSET_RAD else off_p
        off_r = -MAX_OFFSET_RAD if off_r < -MAX_OFFSET_RAD else off_r
        off_r = MAX_OFFSET_RAD if off_r > MAX_OFFSET_RAD else off_r
        planned = state.planned_ctrl
        if planned is None:  # the kinematic simulator: the plan's poses are balanced (5.3)
            return None
        # both stance legs' (ankle pitch, ankle roll, hip pitch, hip roll), in plain floats
        # (what numpy's elementwise operations and minimum/maximum gave, a third the cost)
        extra = None
        if n_st == 2 and self.sway_roll and self.place_per_s > 0.0:
            (dp0, dr0), (dp1, dr1) = self._place(d, feet_xy, h0 - h1)
            extra = (-dp0, -dr0, dp0, dr0, -dp1, -dr1, dp1, dr1)
        dofs, sign, cols, lo_a, hi_a, span_a = self._stance_dofs[n_st == 2][stance[0]]
        dofs_l = self._dofs_lists[n_st == 2][stance[0]]
        u0s, ks, kds = planned[cols].tolist()  # (u0, -K, -kd) of these DOFs
        q_row = self._q_rows[row]
        flat: list[float] = []   # the (kL, kH, kd, thL, thH) rows, one after another
        values: list[float] = []
        ok = True
        offs = (sign[0] * off_p, sign[1] * off_r, sign[2] * off_p, sign[3] * off_r) \
            if self.sway_roll else (sign[0] * off_p, sign[1] * off_p)
        for i, (lo, hi, span) in enumerate(zip(lo_a, hi_a, span_a, strict=True)):
            off = offs[i % len(offs)] if extra is None else offs[i % 4] + extra[i]
            big_k, kd = -ks[i], -kds[i]
            u_new = u0s[i] + big_k * off
            k_high = (u_new - big_k * lo) / span
            k_high = 0.0 if k_high < 0.0 else k_high
            k_high = big_k if big_k < k_high else k_high
            # strictly inside (thL, thH), which a ControlParam requires (7.2): an offset
            # that reaches a set-point limit stops a nanoradian short of it
            q_set = q_row[dofs_l[i]] + off
            lo_in, hi_in = lo + 1e-9, hi - 1e-9
            q_set = lo_in if lo_in > q_set else q_set
            q_set = hi_in if hi_in < q_set else q_set
            k_low = big_k - k_high
            ok = ok and k_low >= 0 and k_high >= 0 and kd >= 0 and lo < q_set < hi
            flat += (k_low, k_high, kd, lo, hi)
            values.append(q_set)
        params = np.array(flat).reshape(-1, 5)
        if not ok:
            for v, prm in zip(values, params.tolist(), strict=True):
                ControlParam(v, *prm)  # raises the ControlParam's own error (7.2)
        return dofs, np.array(values), params

    def _place(self, d: Any, feet_xy: tuple[tuple[float, float], tuple[float, float]],
               dh_m: float) -> list[tuple[float, float]]:
        """Foot placement: while one planned stance foot is more than ``place_lift_m``
        above the other, its leg's hip pitch and roll (the ankle the opposite, so the sole
        stays parallel to the pelvis) are servoed so the foot comes back above where it
        stood (the sole site's x, y on the last update with both feet down); the offsets
        accumulate at ``place_per_s`` and are held once the foot is down."""
        swing = self._swing
        if abs(dh_m) <= self.place_lift_m:
            self._foot_ref = [feet_xy[0], feet_xy[1]]
            self._last_dh = dh_m
            return swing
        leg = 0 if dh_m > 0.0 else 1
        ref = self._foot_ref[leg]
        rising = abs(dh_m) >= abs(self._last_dh)
        self._last_dh = dh_m
        if ref is None or not rising:
            return swing
        ex, ey = ref[0] - feet_xy[leg][0], ref[1] - feet_xy[leg][1]
        anc_rows, axis_rows = self._swing_rows[leg]
        anc = d.xanchor.ravel().take(anc_rows).tolist()
        axs = d.xaxis.ravel().take(axis_rows).tolist()
        # the ankle's horizontal motion per radian of hip pitch and of hip roll: axis x r
        cols = []
        for c in range(2):
            ax, ay, az = axs[3 * c:3 * c + 3]
            rx, ry, rz = (anc[6] - anc[3 * c], anc[7] - anc[3 * c + 1],
                          anc[8] - anc[3 * c + 2])
            cols.append((ay * rz - az * ry, az * rx - ax * rz))
        solved = _solve2(cols[0][0], cols[1][0], cols[0][1], cols[1][1], ex, ey)
        if solved is None:
            return swing
        g = self.place_per_s * self.dt_s
        lim = MAX_PLACE_RAD
        ip, ir = self._swing_int[leg]
        ip = min(max(ip + g * solved[0], -lim), lim)
        ir = min(max(ir + g * solved[1], -lim), lim)
        integ = list(self._swing_int)
        integ[leg] = (ip, ir)
        self._swing_int = integ
        kp = self.place_p
        out = list(swing)
        out[leg] = (min(max(ip + kp * solved[0], -lim), lim),
                    min(max(ir + kp * solved[1], -lim), lim))
        self._swing = out
        return out


def _solve2(a00: float, a01: float, a10: float, a11: float, b0: float, b1: float
            ) -> tuple[float, float] | None:
    """x with [[a00, a01], [a10, a11]] x = [b0, b1] by LU with partial pivoting in the
    order of operations of LAPACK's getrf/getrs (what np.linalg.solve runs; the same
    result at a twentieth of the cost for a 2 x 2); None if singular or not finite."""
    if abs(a10) > abs(a00):
        a00, a01, a10, a11, b0, b1 = a10, a11, a00, a01, b1, b0
    if a00 == 0.0:
        return None
    lower = a10 * (1.0 / a00)
    u11 = a11 - lower * a01
    if u11 == 0.0:
        return None
    x1 = (b1 - lower * b0) / u11
    x0 = (b0 - a01 * x1) / a00
    if not (math.isfinite(x0) and math.isfinite(x1)):
        return None
    return x0, x1


def balance_controllers(brep: BRep, robot: Any, mode: str = "dynamic",
                        ground: str = "floor") -> list[BalanceReactive | FeedbackBalance]:
    """The balance controller for a dynamic rehearsal of a robot with legs and balance
    signals, else none: on the plain floor the feedback controller of 7.5.1 (eqs 7.3-7.4),
    on sticky ground the kinematic balance (5.3) that leans on it (7.5.1, 7.7). (The
    kinematic simulator replays the plan, whose poses the shape solver already balanced by
    direct search, 5.3.)"""
    sk = brep.skeleton
    if mode != "dynamic" or "balance_x_m" not in sk.signal_names or not any(
            d.zone == "lower_body" for d in sk.dofs):
        return []
    if ground == "sticky":
        return [BalanceReactive(brep, robot)]
    return [FeedbackBalance(brep, robot)]


__all__ = ["MAX_OFFSET_RAD", "SIGNALS", "SWAY_JOINTS", "BalanceReactive", "FeedbackBalance",
           "balance_controllers"]
