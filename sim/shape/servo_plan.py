"""Moves within the servos' torque: a plan filter on predicted joint torque (issue 13.3;
the F filters of 7.4.3 with the torque limits of 6.2.2). Each joint follows the rehearsal's
own commands (the gain-space set point and stiffness of 6.2.5, gravity compensated as in
6.2.7) against its inertia, its planned damping and the servo's passive damping and friction;
the torque is the actuator's (within a few % of the dynamic rehearsal's peaks:
benchmarks/bench_torque_prediction.py). Only an element whose predicted torque exceeds
:data:`TORQUE_MARGIN` of its servo's stall torque, or whose speed exceeds :data:`SPEED_MARGIN`
of the no-load speed, is stretched (later moves shift back), or, where it opens on the lag of
a looser move, that move's end tension is raised. docs/shape.md.
"""

from __future__ import annotations

import copy
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.actuator import pd_equivalent
from aer_robot.arrays import FloatArray, IndexArray
from aer_robot.brep import BRep, Provenance, TransitionElement
from aer_robot.brep_elements import Gains, track_gains
from aer_robot.hardware.dynamixel.control_table import MotorSpec
from aer_robot.sim.actuators import Compensation, GainSpace
from aer_robot.sim.control import generate_commands, plan_schedule

#: the largest predicted torque, as a fraction of the servo's stall torque
TORQUE_MARGIN: Final = 0.9
#: the largest predicted speed, as a fraction of the no-load speed (the speed-torque line's
#: zero-torque end)
SPEED_MARGIN: Final = 0.9
#: the prediction's time step, s: the dynamic rehearsal's control period (500 Hz), so
#: that a tension step meets the same lag there as in the rehearsal
STEP_S: Final = 0.002
#: passes of predict-then-stretch at most (the compliant response is not a pure 1/s^2 law)
PASSES: Final = 8
#: a stretch is at least this factor (so that the passes converge) and at most the other
_MIN_STRETCH: Final = 1.03
_MAX_STRETCH: Final = 2.0
#: no element is stretched past this factor of its duration before the filter in all
_MAX_TOTAL_STRETCH: Final = 4.0
#: a move "opens" in its first quarter or 50 ms, whichever is longer
_OPENING: Final = 0.25
_OPENING_S: Final = 0.05


@dataclass(frozen=True)
class Prediction:
    """Per sample (rows) and DOF (columns, skeleton order): the torque holding the planned
    pose against gravity, the actuator torque commanded (N.m) and the speed (rad/s)."""

    t_s: FloatArray
    gravity_nm: FloatArray
    torque_nm: FloatArray
    speed_rad_s: FloatArray


_NO_CONSTRAINTS: dict[int, tuple[Any, Any]] = {}


def _free_of_constraints(model: Any) -> Any:
    """A copy of ``model`` without constraints (base held, no floor, no contacts), cached."""
    hit = _NO_CONSTRAINTS.get(id(model))
    if hit is None or hit[0] is not model:
        m = copy.copy(model)
        m.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        hit = _NO_CONSTRAINTS[id(model)] = (model, m)
    return hit[1]


def predict_torques(brep: BRep, model: Any, qpos_adr: IndexArray, dof_adr: IndexArray,
                    step_s: float = STEP_S) -> Prediction:
    """The predicted motion and actuator torque of ``brep`` (module doc).

    Each joint follows the set point and stiffness the rehearsal commands (the gain-space
    path of 6.2.5, :func:`~aer_robot.sim.control.generate_commands`; gravity compensated)
    against its own inertia at the planned pose, its planned damping and the joint's own
    passive damping and dry friction (the servo's, in the model), by backward Euler. The
    torque is the actuator's, as the rehearsal reports it: K (set point - q) - kd qdot plus
    the gravity at the planned pose."""
    m = _free_of_constraints(model)
    data = mujoco.MjData(m)
    n = int(np.floor(brep.duration_s / step_s)) + 2
    t = np.arange(n, dtype=np.float64) * step_s
    sk = brep.skeleton
    nd = len(sk.dof_names)
    sched = plan_schedule(brep, t)
    q_plan = sched.value_rad
    no_torque = np.zeros((n, nd))
    cmd = generate_commands(sched, sk, (Compensation.PASSIVE,) * nd, no_torque,
                            lambda times: np.zeros((np.asarray(times).size, nd)),
                            space=GainSpace.ANTAGONISTIC, control_params=brep.control_params)
    stiff, target = pd_equivalent(cmd.k_low, cmd.k_high, sk.theta_low_rad, sk.theta_high_rad)
    damp = np.maximum(cmd.k_damping, 0.0)
    passive = np.asarray(m.dof_damping[dof_adr], dtype=np.float64)
    friction = np.asarray(m.dof_frictionloss[dof_adr], dtype=np.float64)
    dense = np.zeros((m.nv, m.nv))
    q = q_plan[0].copy()
    v = np.zeros(nd)
    speed = np.empty((n, nd))
    torque = np.empty((n, nd))
    grav = np.empty((n, nd))
    for i in range(n):
        data.qpos[:] = m.qpos0
        data.qpos[qpos_adr] = q_plan[i]
        data.qvel[:] = 0.0
        data.qacc[:] = 0.0
        mujoco.mj_inverse(m, data)
        grav[i] = data.qfrc_inverse[dof_adr]
        mujoco.mj_fullM(m, data, dense)
        inertia = np.maximum(dense[dof_adr, dof_adr], 1e-9)
        # the torque commanded at the step's start, as the rehearsal reports it
        torque[i] = stiff[i] * (target[i] - q) - damp[i] * v + grav[i]
        # backward Euler of I a = K (sp - q) - (kd + b) v - f sign(v): stable at any
        # stiffness; the dry friction is exact (it stops the joint rather than reversing it)
        den = 1.0 + step_s * (damp[i] + passive + stiff[i] * step_s) / inertia
        v_free = (v + step_s / inertia * stiff[i] * (target[i] - q)) / den
        v = np.sign(v_free) * np.maximum(np.abs(v_free) - step_s * friction / (inertia * den),
                                         0.0)
        q = q + v * step_s
        speed[i] = v
    return Prediction(t, grav, torque, speed)


@dataclass(frozen=True)
class _Need:
    """What one element's window needs: a stretch ``factor`` (1: none), the torque's
    excess over the margin (``torque_excess``, motion torque / room; 0 when within) and
    when (``peak_s``) the predicted torque ``peak_nm`` peaks."""

    factor: float
    torque_excess: float
    peak_nm: float
    peak_s: float


def _stretch_needed(p: Prediction, j: int, win: NDArray[np.bool_], spec: MotorSpec,
                    torque_margin: float, speed_margin: float) -> _Need | None:
    """What one element's window needs; None when it is within both margins or only its
    gravity load is over (no stretch helps that)."""
    g = np.abs(p.gravity_nm[win, j])
    tau = np.abs(p.torque_nm[win, j])
    cap = torque_margin * spec.stall_torque_nm
    factor = 1.0
    excess = 0.0
    over = tau > cap
    if over.any():
        room = cap - g[over]
        motion = np.abs(p.torque_nm[win, j] - p.gravity_nm[win, j])[over]
        if np.all(room <= 0.0):
            return None
        ok = room > 0.0
        excess = float(np.max(motion[ok] / room[ok]))
        factor = max(factor, float(np.sqrt(excess)))
    speed = float(np.max(np.abs(p.speed_rad_s[win, j])))
    limit = speed_margin * spec.no_load_speed_rad_s
    if speed > limit:
        factor = max(factor, speed / limit)
    if factor <= 1.0:
        return None
    peak_s = float(p.t_s[np.flatnonzero(win)[int(np.argmax(tau))]])
    return _Need(min(max(factor, _MIN_STRETCH), _MAX_STRETCH), excess, float(tau.max()),
                 peak_s)


def _lagging_jump(e: TransitionElement, need: _Need, prev: TransitionElement | None,
                  prev_gains: Gains | None, gains: Gains) -> float | None:
    """The end tension (N.m/rad) to give ``prev`` when ``e``'s torque peaks in its opening
    because its tension jumps up while the joint still lags behind ``prev``'s low-tension
    move (the torque there is about e's start tension x a lag that falls as 1 / prev's end
    tension), or None when that is not the cause."""
    if prev is None or prev_gains is None or need.torque_excess <= 1.0:
        return None
    start = gains.tension_start_nm_per_rad
    low = prev_gains.tension_end_nm_per_rad
    if not start > low * _MIN_STRETCH:
        return None
    if need.peak_s - e.start_s > max(_OPENING * e.duration_s, _OPENING_S):
        return None
    return min(start, low * max(need.torque_excess, _MIN_STRETCH))


def limit_to_servos(brep: BRep, model: Any, qpos_adr: IndexArray, dof_adr: IndexArray,
                    specs: Mapping[str, MotorSpec], torque_margin: float = TORQUE_MARGIN,
                    speed_margin: float = SPEED_MARGIN) -> list[str]:
    """Keep the moves within their servo's margins (module doc): where a move's torque
    peaks as it opens because its tension jumps up while the joint lags behind a
    low-tension move, that move's end tension is raised (6.2.2: the lag is the tension's);
    other moves over the margins are stretched. Returns one warning per changed element."""
    names = list(brep.skeleton.dof_names)
    first: dict[int, tuple[TransitionElement, float, float]] = {}
    raised: dict[int, tuple[TransitionElement, float, float, str]] = {}
    for _ in range(PASSES):
        pred = predict_torques(brep, model, qpos_adr, dof_adr)
        todo: list[tuple[TransitionElement, float, float]] = []
        tense: list[tuple[TransitionElement, float, float, float, str]] = []
        for j, name in enumerate(names):
            spec = specs.get(name)
            if spec is None:
                continue
            track = brep.tracks[name]
            gains = track_gains(brep, name)
            for k, e in enumerate(track):
                if e.value is None or e.duration_s <= 0.0:
                    continue
                win = (pred.t_s >= e.start_s) & (pred.t_s <= e.start_s + e.duration_s)
                need = _stretch_needed(pred, j, win, spec, torque_margin, speed_margin) \
                    if win.any() else None
                if need is None:
                    continue
                prev = track[k - 1] if k > 0 else None
                end = _lagging_jump(e, need, prev, gains[k - 1] if k > 0 else None, gains[k])
                if prev is not None and end is not None:
                    tense.append((prev, gains[k - 1].tension_end_nm_per_rad, end,
                                  need.peak_nm, str(e.label)))
                else:
                    todo.append((e, need.factor, need.peak_nm))
        if not todo and not tense:
            break
        for prev, old_t, new_t, peak, by in tense:
            raised.setdefault(id(prev), (prev, old_t, peak, by))
            prev.end_tension = max(new_t, prev.end_tension or 0.0)
        # latest first, so that an earlier stretch moves the later ones back with the rest
        for e, factor, peak in sorted(todo, key=lambda x: -x[0].start_s):
            old = e.duration_s
            base = first.setdefault(id(e), (e, old, peak))[1]
            factor = min(factor, _MAX_TOTAL_STRETCH * base / old)
            if factor <= 1.0:
                continue
            brep.shift_from(e.start_s + old, old * factor - old)
            e.duration_s = old * factor
        brep.touched()
    warnings: list[str] = []
    for prev, old_t, peak, by in sorted(raised.values(), key=lambda x: (x[0].start_s,
                                                                        x[0].track)):
        spec = specs[prev.track]
        new_t = float(prev.end_tension or 0.0)
        prev.note("end_tension", Provenance(
            "ServoTorque", "planner", str(prev.label),
            f"{by} predicted at {peak:.2f} N.m against {spec.stall_torque_nm:g} N.m stall as "
            f"it opens: end tension {old_t:.2f} -> {new_t:.2f} N.m/rad"))
        warnings.append(f"{prev.label}: {prev.track} end tension {old_t:.2f} -> {new_t:.2f} "
                        f"N.m/rad, so that the next move ({by}, predicted at {peak:.2f} N.m "
                        f"against {spec.stall_torque_nm:g} N.m stall) does not open on a lag")
    for e, old, peak in sorted(first.values(), key=lambda x: (x[0].start_s, x[0].track)):
        spec = specs[e.track]
        e.note("duration_s", Provenance(
            "ServoTorque", "planner", str(e.label),
            f"predicted {peak:.2f} N.m against {spec.stall_torque_nm:g} N.m stall: "
            f"{old:.3f} -> {e.duration_s:.3f} s"))
        warnings.append(f"{e.label}: {e.track} predicted at {peak:.2f} N.m or over "
                        f"{speed_margin:.0%} of its no-load speed ({spec.stall_torque_nm:g} "
                        f"N.m stall, {torque_margin:.0%} allowed): slowed {old:.3f} -> "
                        f"{e.duration_s:.3f} s")
    return warnings


__all__ = ["PASSES", "SPEED_MARGIN", "STEP_S", "TORQUE_MARGIN", "Prediction",
           "limit_to_servos", "predict_torques"]
