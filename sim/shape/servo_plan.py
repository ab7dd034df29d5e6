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


def _diagonal_index(m: Any) -> IndexArray:
    """Per DOF, the index of its diagonal entry in ``MjData.M`` (the mass matrix's sparse
    rows), as :func:`mujoco.mj_fullM` reads it."""
    rowadr = np.asarray(m.M_rowadr, dtype=np.int64)
    rownnz = np.asarray(m.M_rownnz, dtype=np.int64)
    colind = np.asarray(m.M_colind, dtype=np.int64)
    out = np.empty(m.nv, dtype=np.int64)
    for i in range(m.nv):
        row = np.arange(rowadr[i], rowadr[i] + rownnz[i])
        out[i] = int(row[np.flatnonzero(colind[row] == i)[0]])
    return out


#: per distinct pose (its bytes): the gravity torque and the joints' inertia
_Loads = dict[bytes, tuple[FloatArray, FloatArray]]


def _pose_loads(m: Any, q_plan: FloatArray, qpos_adr: IndexArray, dof_adr: IndexArray,
                cache: _Loads) -> tuple[FloatArray, FloatArray]:
    """Per row of ``q_plan``: the gravity torque holding the pose (mj_inverse at rest) and
    the joints' own inertia (the mass matrix's diagonal), each distinct pose computed once
    (a hold repeats its pose; ``cache`` keeps the poses of earlier passes)."""
    n, nd = q_plan.shape
    if n == 0:
        return np.empty((0, nd)), np.empty((0, nd))
    rows = np.ascontiguousarray(q_plan, dtype=np.float64)
    keys = rows.view(np.dtype((np.void, rows.dtype.itemsize * nd))).ravel()
    _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
    diag = _diagonal_index(m)[np.asarray(dof_adr, dtype=np.int64)]
    grav_u = np.empty((first.size, nd))
    inertia_u = np.empty((first.size, nd))
    data: Any = None
    for u, i in enumerate(first.tolist()):
        key = keys[i].tobytes()
        loads = cache.get(key)
        if loads is None:
            if data is None:
                data = mujoco.MjData(m)
            data.qpos[:] = m.qpos0
            data.qpos[qpos_adr] = rows[i]
            data.qvel[:] = 0.0
            data.qacc[:] = 0.0
            mujoco.mj_inverse(m, data)
            loads = cache[key] = (data.qfrc_inverse[dof_adr].copy(),
                                  np.maximum(data.M[diag], 1e-9))
        grav_u[u] = loads[0]
        inertia_u[u] = loads[1]
    inverse = inverse.ravel()
    return grav_u[inverse], inertia_u[inverse]


@dataclass(frozen=True)
class _Run:
    """One prediction with its per-step inputs (planned pose, stiffness, set point,
    damping) and the state at each step's start, so that the next pass re-predicts only
    from the first step whose inputs changed (the steps before it are the same)."""

    pred: Prediction
    inputs: tuple[FloatArray, FloatArray, FloatArray, FloatArray]
    inertia: FloatArray
    q_start: FloatArray
    v_start: FloatArray


def predict_torques(brep: BRep, model: Any, qpos_adr: IndexArray, dof_adr: IndexArray,
                    step_s: float = STEP_S) -> Prediction:
    """The predicted motion and actuator torque of ``brep`` (module doc).

    Each joint follows the set point and stiffness the rehearsal commands (the gain-space
    path of 6.2.5, :func:`~aer_robot.sim.control.generate_commands`; gravity compensated)
    against its own inertia at the planned pose, its planned damping and the joint's own
    passive damping and dry friction (the servo's, in the model), by backward Euler. The
    torque is the actuator's, as the rehearsal reports it: K (set point - q) - kd qdot plus
    the gravity at the planned pose."""
    return _predict(brep, model, qpos_adr, dof_adr, step_s, None, {}).pred


def _first_change(now: tuple[FloatArray, ...], before: tuple[FloatArray, ...]) -> int:
    """The first row where any of ``now``'s arrays differs from ``before``'s (NaN differs);
    the shorter length when none does."""
    k = min(now[0].shape[0], before[0].shape[0])
    same = np.ones(k, dtype=bool)
    for x, y in zip(now, before, strict=True):
        same &= np.all(x[:k] == y[:k], axis=1)
    bad = np.flatnonzero(~same)
    return int(bad[0]) if bad.size else k


def _predict(brep: BRep, model: Any, qpos_adr: IndexArray, dof_adr: IndexArray,
             step_s: float, before: _Run | None, cache: _Loads) -> _Run:
    """:func:`predict_torques`, reusing ``before``'s steps ahead of the first step whose
    inputs differ from its (each step depends only on its own and the earlier inputs)."""
    m = _free_of_constraints(model)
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
    shape = (n, nd)
    stiff = np.broadcast_to(stiff, shape)
    target = np.broadcast_to(target, shape)
    damp = np.broadcast_to(damp, shape)
    inputs = (q_plan, stiff, target, damp)
    passive = np.asarray(m.dof_damping[dof_adr], dtype=np.float64)
    friction = np.asarray(m.dof_frictionloss[dof_adr], dtype=np.float64)
    grav = np.empty(shape)
    inertia = np.empty(shape)
    q_start = np.empty(shape)
    v_start = np.empty(shape)
    speed = np.empty(shape)
    i0 = 0
    q = q_plan[0].copy()
    v = np.zeros(nd)
    if before is not None and before.q_start.shape[1] == nd and before.pred.t_s.size > 0:
        i0 = min(_first_change(inputs, before.inputs), before.q_start.shape[0] - 1)
        if i0 > 0:
            grav[:i0] = before.pred.gravity_nm[:i0]
            inertia[:i0] = before.inertia[:i0]
            q_start[:i0] = before.q_start[:i0]
            v_start[:i0] = before.v_start[:i0]
            speed[:i0] = before.pred.speed_rad_s[:i0]
            q = before.q_start[i0].copy()
            v = before.v_start[i0].copy()
    grav[i0:], inertia[i0:] = _pose_loads(m, q_plan[i0:], qpos_adr, dof_adr, cache)
    # the state-free factors of each step, elementwise as the step would compute them
    den = 1.0 + step_s * (damp[i0:] + passive + stiff[i0:] * step_s) / inertia[i0:]
    gain = step_s / inertia[i0:] * stiff[i0:]
    stop = step_s * friction / (inertia[i0:] * den)
    tgt = target[i0:]
    for k in range(n - i0):
        q_start[i0 + k] = q
        v_start[i0 + k] = v
        # backward Euler of I a = K (sp - q) - (kd + b) v - f sign(v): stable at any
        # stiffness; the dry friction is exact (it stops the joint rather than reversing it)
        v_free = (v + gain[k] * (tgt[k] - q)) / den[k]
        v = np.sign(v_free) * np.maximum(np.abs(v_free) - stop[k], 0.0)
        q = q + v * step_s
        speed[i0 + k] = v
    # the torque commanded at each step's start, as the rehearsal reports it
    torque = stiff * (target - q_start) - damp * v_start + grav
    return _Run(Prediction(t, grav, torque, speed), inputs, inertia, q_start, v_start)


@dataclass(frozen=True)
class _Need:
    """What one element's window needs: a stretch ``factor`` (1: none), the torque's
    excess over the margin (``torque_excess``, motion torque / room; 0 when within) and
    when (``peak_s``) the predicted torque ``peak_nm`` peaks."""

    factor: float
    torque_excess: float
    peak_nm: float
    peak_s: float


def _stretch_needed(p: Prediction, j: int, win: slice, spec: MotorSpec,
                    torque_margin: float, speed_margin: float) -> _Need | None:
    """What one element's window (the samples ``win``) needs; None when it is within both
    margins or only its gravity load is over (no stretch helps that)."""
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
    peak_s = float(p.t_s[int(win.start) + int(np.argmax(tau))])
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
    run: _Run | None = None
    loads: _Loads = {}
    for _ in range(PASSES):
        run = _predict(brep, model, qpos_adr, dof_adr, STEP_S, run, loads)
        pred = run.pred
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
                # the samples in [start, start + duration] (the times ascend)
                lo = int(np.searchsorted(pred.t_s, e.start_s, side="left"))
                hi = int(np.searchsorted(pred.t_s, e.start_s + e.duration_s, side="right"))
                need = _stretch_needed(pred, j, slice(lo, hi), spec, torque_margin,
                                       speed_margin) if hi > lo else None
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
