"""Moves within the servos' torque: a plan filter on predicted joint torque (issue 13.3;
the F filters of 7.4.3 with the torque limits of 6.2.2). Each joint follows the rehearsal's
own commands (the gain-space set point and stiffness of 6.2.5, gravity compensated as in
6.2.7) against its inertia, its planned damping and the servo's passive damping and friction;
the torque is the actuator's (within a few % of the dynamic rehearsal's peaks:
benchmarks/bench_torque_prediction.py). Only an element whose predicted torque exceeds
:data:`TORQUE_MARGIN` of its servo's stall torque, or whose speed exceeds :data:`SPEED_MARGIN`
of the no-load speed, is stretched; later moves shift back. docs/shape.md.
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
from aer_robot.hardware.dynamixel.control_table import MotorSpec
from aer_robot.sim.actuators import Compensation, GainSpace
from aer_robot.sim.control import generate_commands, plan_schedule

#: the largest predicted torque, as a fraction of the servo's stall torque
TORQUE_MARGIN: Final = 0.9
#: the largest predicted speed, as a fraction of the no-load speed (the speed-torque line's
#: zero-torque end)
SPEED_MARGIN: Final = 0.9
#: the prediction's time step, s
STEP_S: Final = 0.005
#: passes of predict-then-stretch at most (the compliant response is not a pure 1/s^2 law)
PASSES: Final = 8
#: a stretch is at least this factor (so that the passes converge) and at most the other
_MIN_STRETCH: Final = 1.03
_MAX_STRETCH: Final = 2.0


@dataclass(frozen=True)
class Prediction:
    """Per sample (rows) and DOF (columns, skeleton order): the predicted motion's gravity
    torque and total torque (N.m) and speed (rad/s)."""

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
        # backward Euler of I a = K (sp - q) - (kd + b) v - f sign(v): stable at any
        # stiffness; the dry friction is exact (it stops the joint rather than reversing it)
        den = 1.0 + step_s * (damp[i] + passive + stiff[i] * step_s) / inertia
        v_free = (v + step_s / inertia * stiff[i] * (target[i] - q)) / den
        v = np.sign(v_free) * np.maximum(np.abs(v_free) - step_s * friction / (inertia * den),
                                         0.0)
        q = q + v * step_s
        speed[i] = v
        torque[i] = stiff[i] * (target[i] - q) - damp[i] * v + grav[i]
    return Prediction(t, grav, torque, speed)


def _stretch_needed(p: Prediction, j: int, win: NDArray[np.bool_], spec: MotorSpec,
                    torque_margin: float, speed_margin: float) -> tuple[float, float] | None:
    """(factor, peak torque) for one element's window; None when it is within both margins
    or only its gravity load is over (no stretch helps that)."""
    g = np.abs(p.gravity_nm[win, j])
    tau = np.abs(p.torque_nm[win, j])
    cap = torque_margin * spec.stall_torque_nm
    factor = 1.0
    over = tau > cap
    if over.any():
        room = cap - g[over]
        motion = np.abs(p.torque_nm[win, j] - p.gravity_nm[win, j])[over]
        if np.all(room <= 0.0):
            return None
        ok = room > 0.0
        factor = max(factor, float(np.sqrt(np.max(motion[ok] / room[ok]))))
    speed = float(np.max(np.abs(p.speed_rad_s[win, j])))
    limit = speed_margin * spec.no_load_speed_rad_s
    if speed > limit:
        factor = max(factor, speed / limit)
    if factor <= 1.0:
        return None
    return min(max(factor, _MIN_STRETCH), _MAX_STRETCH), float(tau.max())


def limit_to_servos(brep: BRep, model: Any, qpos_adr: IndexArray, dof_adr: IndexArray,
                    specs: Mapping[str, MotorSpec], torque_margin: float = TORQUE_MARGIN,
                    speed_margin: float = SPEED_MARGIN) -> list[str]:
    """Stretch the moves whose predicted torque or speed is over their servo's margins
    (module doc); returns one warning per stretched element (its total stretch)."""
    names = list(brep.skeleton.dof_names)
    first: dict[int, tuple[TransitionElement, float, float]] = {}
    for _ in range(PASSES):
        pred = predict_torques(brep, model, qpos_adr, dof_adr)
        todo: list[tuple[TransitionElement, float, float]] = []
        for j, name in enumerate(names):
            spec = specs.get(name)
            if spec is None:
                continue
            for e in brep.tracks[name]:
                if e.value is None or e.duration_s <= 0.0:
                    continue
                win = (pred.t_s >= e.start_s) & (pred.t_s <= e.start_s + e.duration_s)
                hit = _stretch_needed(pred, j, win, spec, torque_margin, speed_margin) \
                    if win.any() else None
                if hit is not None:
                    todo.append((e, hit[0], hit[1]))
        if not todo:
            break
        # latest first, so that an earlier stretch moves the later ones back with the rest
        for e, factor, peak in sorted(todo, key=lambda x: -x[0].start_s):
            old = e.duration_s
            first.setdefault(id(e), (e, old, peak))
            brep.shift_from(e.start_s + old, old * factor - old)
            e.duration_s = old * factor
        brep.touched()
    warnings: list[str] = []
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
