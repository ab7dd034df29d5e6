"""Tension as compliance: a plan's gain path -> servo registers (thesis 6.2.2-6.2.7, 6.3.1).

:func:`rehearsal_pd_path` gives the dynamic rehearsal's gain path as its PD equivalent
(:mod:`aer_robot.actuator`, eqs 6.26-6.28); :func:`map_to_registers` turns K, goal and
damping into Goal Position, P/D gains (AX: compliance slope) and an effort limit per servo
family under the firmware model, scaled per joint by ``aer calibrate``. Every register is
clamped to its range and :class:`RegisterPlan` records what was (``CLAMP_*``);
:func:`cannot_follow` says where a servo cannot follow. docs/hardware.md, "Tension as
compliance".
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aer_robot.actuator import equilibrium_setpoint, pd_equivalent
from aer_robot.arrays import FloatArray
from aer_robot.brep import BRep
from aer_robot.hardware.dynamixel.control_table import (
    MODE_CURRENT_BASED_POSITION,
    Family,
    Reg,
    ServoModel,
)
from aer_robot.hardware.dynamixel.firmware import (
    AX_SLOPE_STEPS,
    FIRMWARE_TICK_S,
    MX1_FULL_SCALE,
    PWM_FULL,
)
from aer_robot.hardware.dynamixel.layout import ServoLayout
from aer_robot.hardware.dynamixel.units import IntArray, rad_to_pulses

CLAMP_P_HIGH: Final = 1
CLAMP_P_LOW: Final = 2
CLAMP_D: Final = 4
CLAMP_EFFORT: Final = 8
CLAMP_GOAL: Final = 16
CLAMP_SLOPE: Final = 32  # AX: the slope step is more than 25 % off the requested stiffness
CLAMP_NAMES: Final = {CLAMP_P_HIGH: "gain high", CLAMP_P_LOW: "gain low", CLAMP_D: "damping",
                      CLAMP_EFFORT: "effort", CLAMP_GOAL: "goal", CLAMP_SLOPE: "AX slope step"}
GAIN_MAX: Final = 16383
#: default effort headroom: the torque limit allows K x this much error beyond gravity
EFFORT_SPAN_RAD: Final = 0.35
#: the effort limit never drops below this fraction of the stall torque
EFFORT_FLOOR: Final = 0.1


# ---------------------------------------------------------------------------------------
# Per-joint register models
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class JointDrive:
    """What the mapping needs to know about one joint's servo."""

    model: ServoModel
    layout: ServoLayout
    direction: int = 1
    zero_offset_rad: float = 0.0
    supply_v: float | None = None
    stiffness_scale: float = 1.0
    damping_scale: float = 1.0

    @property
    def voltage(self) -> float:
        return self.model.motor.rated_voltage_v if self.supply_v is None else self.supply_v

    @property
    def mode(self) -> int:
        return self.layout.mode

    def stiffness_per_gain(self) -> float:
        """N.m/rad per unit of P gain (X, MX) under the model, times the calibration."""
        m = self.model
        if m.family is Family.X:
            per = m.motor.stall_torque_nm / 128.0 / PWM_FULL / m.rad_per_pulse
            if self.mode != MODE_CURRENT_BASED_POSITION:
                per *= self.voltage / m.motor.rated_voltage_v
            return per * self.stiffness_scale
        per = (m.motor.stall_torque_nm * self.voltage / m.motor.rated_voltage_v / 8.0
               / MX1_FULL_SCALE / m.rad_per_pulse)
        return per * self.stiffness_scale

    def damping_per_gain(self) -> float:
        """N.m.s/rad per unit of D gain."""
        m = self.model
        v_ratio = self.voltage / m.motor.rated_voltage_v
        if m.family is Family.X:
            per = m.motor.stall_torque_nm / 16.0 / PWM_FULL * FIRMWARE_TICK_S / m.rad_per_pulse
            if self.mode != MODE_CURRENT_BASED_POSITION:
                per *= v_ratio
            return per * self.damping_scale
        per = (m.motor.stall_torque_nm * v_ratio * 4.0 / 1000.0 / MX1_FULL_SCALE * 1e-3
               / m.rad_per_pulse)
        return per * self.damping_scale

    def inherent_damping(self) -> float:
        """Back-EMF damping the servo has with no D gain (0 in current-based position mode,
        whose current loop compensates it)."""
        if self.model.family is Family.X and self.mode == MODE_CURRENT_BASED_POSITION:
            return 0.0
        return self.model.motor.back_emf_damping_nm_s_per_rad

    def max_torque_nm(self) -> float:
        m = self.model
        if m.family is Family.X and self.mode == MODE_CURRENT_BASED_POSITION:
            return m.motor.stall_torque_nm
        return m.motor.stall_torque_nm * self.voltage / m.motor.rated_voltage_v


@dataclass
class RegisterPlan:
    """Registers for every cycle and joint: arrays (n_t, n_joints) (see the module doc).

    ``goal`` is pulses; ``p_gain``, ``d_gain`` the X/MX gains (AX: the slope written);
    ``effort`` in the effort register's units (Goal Current units, Goal PWM units or
    Torque Limit 0..1023); ``margin``/``punch`` for AX. SI companions: ``setpoint_rad``,
    ``stiffness_nm_per_rad`` (requested K), ``achieved_nm_per_rad`` (the K the written gain
    gives under the model), ``damping_nm_s_per_rad``, ``effort_nm``; ``clamps`` the mask.
    """

    goal: IntArray
    p_gain: IntArray
    d_gain: IntArray
    effort: IntArray
    margin: IntArray
    punch: IntArray
    setpoint_rad: FloatArray
    stiffness_nm_per_rad: FloatArray
    achieved_nm_per_rad: FloatArray
    damping_nm_s_per_rad: FloatArray
    effort_nm: FloatArray
    clamps: NDArray[np.uint8]

    @property
    def n_steps(self) -> int:
        return int(self.goal.shape[0])


def map_to_registers(
    value_rad: ArrayLike, tension: ArrayLike, damping: ArrayLike, drives: Sequence[JointDrive],
    theta_low_rad: ArrayLike, theta_high_rad: ArrayLike, *,
    external_torque_nm: ArrayLike = 0.0, effort_span_rad: float = EFFORT_SPAN_RAD,
    setpoint_rad: ArrayLike | None = None, damping_over_back_emf: bool = False,
    path_rate_hz: float | None = None,
) -> RegisterPlan:
    """Map a plan (arrays (n_t, n_joints): angle rad, tension N.m/rad, damping N.m.s/rad;
    external torque N.m broadcastable) to registers, vectorised (see the module doc).

    By default the goal is the isoangle set point of ``value_rad`` at every cycle (a hold,
    or a move whose tension does not change). ``setpoint_rad`` gives the goal instead (the
    PD equivalent of a gain path, :func:`rehearsal_pd_path`; ``tension`` is then its K).
    ``damping_over_back_emf``: ``damping`` comes on top of the motor's back-EMF damping,
    as in the dynamic rehearsal's position mode, whose joint damping holds the back-EMF
    (the D gain then adds back what a current-based servo's loop removes); by default the
    back-EMF is part of ``damping`` (the D gain supplies only what it lacks).
    ``path_rate_hz`` (with ``setpoint_rad``, the rows' rate): the effort limit also covers
    the gain path's expected lag and, where the effort register caps the PWM (a voltage),
    the back-EMF at the expected speed (:func:`expected_lag`), so the limit does not hold
    back the motion the rehearsal performed.
    """
    v = np.atleast_2d(np.asarray(value_rad, dtype=np.float64))
    n_t, n = v.shape
    if len(drives) != n:
        raise ValueError(f"{len(drives)} drives for {n} joints")
    tens = np.broadcast_to(np.asarray(tension, dtype=np.float64), (n_t, n))
    damp = np.broadcast_to(np.asarray(damping, dtype=np.float64), (n_t, n))
    tau = np.broadcast_to(np.asarray(external_torque_nm, dtype=np.float64), (n_t, n))
    lo = np.broadcast_to(np.asarray(theta_low_rad, dtype=np.float64), (n,))
    hi = np.broadcast_to(np.asarray(theta_high_rad, dtype=np.float64), (n,))
    if setpoint_rad is None:
        _, _, stiffness, sp = equilibrium_setpoint(v, tens, lo, hi, tau)
    else:
        stiffness = np.array(tens)
        sp = np.array(np.broadcast_to(np.asarray(setpoint_rad, dtype=np.float64), (n_t, n)))
    lag = np.zeros((n_t, n))
    speed = np.zeros((n_t, n))
    if setpoint_rad is not None and path_rate_hz is not None:
        emf = np.array([d.model.motor.back_emf_damping_nm_s_per_rad for d in drives])
        lag, speed = expected_lag(sp, stiffness, damp + (emf if damping_over_back_emf else 0.0),
                                  tau, path_rate_hz)

    goal = np.zeros((n_t, n), dtype=np.int64)
    p_gain = np.zeros((n_t, n), dtype=np.int64)
    d_gain = np.zeros((n_t, n), dtype=np.int64)
    effort = np.zeros((n_t, n), dtype=np.int64)
    margin = np.zeros((n_t, n), dtype=np.int64)
    punch = np.zeros((n_t, n), dtype=np.int64)
    achieved = np.zeros((n_t, n))
    effort_nm = np.zeros((n_t, n))
    clamps = np.zeros((n_t, n), dtype=np.uint8)

    for j, dr in enumerate(drives):
        m = dr.model
        k = stiffness[:, j]
        sp_j = np.clip(sp[:, j], lo[j], hi[j])
        pulses = rad_to_pulses(sp_j, m, direction=dr.direction, zero_offset_rad=dr.zero_offset_rad)
        plo, phi = (0, 4095) if m.family is Family.X else m.position_register_range
        if m.family is Family.X and dr.mode == MODE_CURRENT_BASED_POSITION:
            plo, phi = -1_048_575, 1_048_575
        goal[:, j] = np.clip(pulses, plo, phi)
        clamps[:, j] |= np.where(goal[:, j] != pulses, CLAMP_GOAL, 0).astype(np.uint8)
        tmax = dr.max_torque_nm()
        want = np.abs(tau[:, j]) + k * (effort_span_rad + lag[:, j])
        eff = np.clip(want, EFFORT_FLOOR * tmax, tmax)
        clamps[:, j] |= np.where(want > tmax, CLAMP_EFFORT, 0).astype(np.uint8)
        effort_nm[:, j] = eff
        # a PWM cap is a voltage: at speed w the back-EMF takes emf x w of it
        pwm_eff = eff if dr.inherent_damping() == 0.0 else np.minimum(
            eff + m.motor.back_emf_damping_nm_s_per_rad * speed[:, j], tmax)
        if m.family is Family.AX:
            tl = np.rint(eff / tmax * 1023).astype(np.int64)
            punch_frac = 32 / 1023
            with np.errstate(divide="ignore"):
                span = np.where(k > 0, (tl / 1023 - punch_frac) * tmax
                                / (k * dr.stiffness_scale * m.rad_per_pulse), np.inf)
            steps = np.array(AX_SLOPE_STEPS, dtype=np.float64)
            choice = steps[np.argmin(np.abs(np.log(np.maximum(span, 1e-9))[:, None]
                                            - np.log(steps)[None, :]), axis=1)]
            slope = choice.astype(np.int64)
            p_gain[:, j] = slope
            eff_k = (tl / 1023 - punch_frac) * tmax / (slope * m.rad_per_pulse) \
                * dr.stiffness_scale
            achieved[:, j] = eff_k
            with np.errstate(divide="ignore", invalid="ignore"):
                off = np.abs(eff_k / np.where(k > 0, k, np.nan) - 1.0)
            clamps[:, j] |= np.where(np.nan_to_num(off, nan=0.0) > 0.25, CLAMP_SLOPE,
                                     0).astype(np.uint8)
            effort[:, j] = tl
            margin[:, j] = 1
            punch[:, j] = 32
            continue
        per_p = dr.stiffness_per_gain()
        p_raw = k / per_p
        p_top = GAIN_MAX if m.family is Family.X else 254
        p = np.clip(np.rint(p_raw), 0, p_top).astype(np.int64)
        clamps[:, j] |= np.where(p_raw > p_top, CLAMP_P_HIGH, 0).astype(np.uint8)
        clamps[:, j] |= np.where((p == 0) & (k > 0), CLAMP_P_LOW, 0).astype(np.uint8)
        p_gain[:, j] = p
        achieved[:, j] = p * per_p
        # the D gain supplies what the servo's own damping (back-EMF, unless the current
        # loop removes it) lacks of the damping wanted
        want_d = damp[:, j] + (m.motor.back_emf_damping_nm_s_per_rad
                               if damping_over_back_emf else 0.0)
        d_need = np.maximum(want_d - dr.inherent_damping(), 0.0)
        d_raw = d_need / dr.damping_per_gain()
        d_top = GAIN_MAX if m.family is Family.X else 254
        d_gain[:, j] = np.clip(np.rint(d_raw), 0, d_top).astype(np.int64)
        clamps[:, j] |= np.where(d_raw > d_top, CLAMP_D, 0).astype(np.uint8)
        if m.family is Family.X:
            reg = dr.layout.effort_register
            if reg == Reg.GOAL_CURRENT and m.current_unit_a is not None:
                amps = eff / m.motor.torque_constant_nm_per_a
                lim = m[Reg.CURRENT_LIMIT].default or 0
                effort[:, j] = np.clip(np.rint(amps / m.current_unit_a), 0, lim)
            else:
                effort[:, j] = np.clip(np.rint(pwm_eff / tmax * PWM_FULL), 0, PWM_FULL)
        else:
            effort[:, j] = np.clip(np.rint(pwm_eff / tmax * 1023), 0, 1023)
    return RegisterPlan(goal=goal, p_gain=p_gain, d_gain=d_gain, effort=effort, margin=margin,
                        punch=punch, setpoint_rad=sp, stiffness_nm_per_rad=stiffness,
                        achieved_nm_per_rad=achieved, damping_nm_s_per_rad=np.array(damp),
                        effort_nm=effort_nm, clamps=clamps)


def expected_lag(setpoint_rad: FloatArray, stiffness_nm_per_rad: FloatArray,
                 damping_nm_s_per_rad: FloatArray, external_torque_nm: FloatArray,
                 rate_hz: float) -> tuple[FloatArray, FloatArray]:
    """The lag (rad) and speed (rad/s) a joint is expected to have on a gain path, arrays
    (n_t, n): the first-order response ``kd qdot = K (q_eq - q)`` to the path's equilibrium
    ``q_eq = set point + tau_ext / K`` held over each period (inertia left out; where K = 0
    the joint stays). For the effort limit of :func:`map_to_registers`."""
    k = np.asarray(stiffness_nm_per_rad, dtype=np.float64)
    kd = np.asarray(damping_nm_s_per_rad, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        eq = np.where(k > 0, setpoint_rad + external_torque_nm / np.where(k > 0, k, 1.0),
                      np.nan)
        decay = np.where(k > 0, np.where(kd > 0, np.exp(-k / (kd * rate_hz)), 0.0), 1.0)
    lag = np.zeros(k.shape)
    speed = np.zeros(k.shape)
    if not k.shape[0]:
        return lag, speed
    q = np.where(np.isnan(eq[0]), 0.0, eq[0])
    for i in range(1, k.shape[0]):
        target = np.where(np.isnan(eq[i]), q, eq[i])
        q_new = target + (q - target) * decay[i]
        speed[i] = np.abs(q_new - q) * rate_hz
        lag[i] = np.abs(target - q_new)
        q = q_new
    return lag, speed


@dataclass(frozen=True)
class PdPath:
    """The dynamic rehearsal's actuator commands as the PD law they equal (eqs 6.26-6.28),
    per control cycle and joint, arrays (n_t, n_joints): K = kL + kH (N.m/rad), the
    antagonistic equilibrium (kL thL + kH thH) / K (rad) and kd (N.m.s/rad)."""

    stiffness_nm_per_rad: FloatArray
    setpoint_rad: FloatArray
    damping_nm_s_per_rad: FloatArray


def rehearsal_pd_path(brep: BRep, times_s: FloatArray, torque_planned_nm: FloatArray,
                      gravity_nm: Callable[[FloatArray], FloatArray]) -> PdPath:
    """The gains and set points the dynamic rehearsal applies at ``times_s``, as a PD law.

    The rehearsal's own command generator (:func:`aer_robot.sim.control.generate_commands`) with the
    predictive compensation on every joint (6.2.7): each transition's gains move on the
    straight line in (kL, kH) space between the isoangle points of its start and its end,
    each under the gravity torque of its planned pose there (6.2.2), so a tension change
    warps the motion (6.3.1); holds are on the isoangle line of the planned angle under the
    planned pose's gravity. ``torque_planned_nm`` is that gravity at every time (n_t, n);
    ``gravity_nm`` maps joint angles (m, n) to it (for the transitions' ends). A PD servo
    with this K and goal applies the antagonistic pair's torque at every state.
    """
    from aer_robot.sim.actuators import Compensation
    from aer_robot.sim.control import generate_commands, plan_schedule

    sk = brep.skeleton
    sched = plan_schedule(brep, np.asarray(times_s, dtype=np.float64))
    n = len(sk.dofs)

    def torque_at(t: FloatArray) -> FloatArray:
        q = np.clip(brep.sample(np.asarray(t)).value[:, :n], sk.lower_rad, sk.upper_rad)
        return np.asarray(gravity_nm(q), dtype=np.float64)

    cmd = generate_commands(sched, sk, (Compensation.PREDICTIVE,) * n,
                            np.asarray(torque_planned_nm, dtype=np.float64), torque_at,
                            control_params=brep.control_params)
    stiffness, sp = pd_equivalent(cmd.k_low, cmd.k_high, cmd.theta_low_rad,
                                  cmd.theta_high_rad)
    return PdPath(stiffness_nm_per_rad=stiffness, setpoint_rad=sp,
                  damping_nm_s_per_rad=np.array(cmd.k_damping))


#: a limit hit on fewer than this fraction of the cycles is not reported
FOLLOW_MIN_FRACTION: Final = 0.01


def cannot_follow(regs: RegisterPlan, path: PdPath, drives: Sequence[JointDrive],
                  names: Sequence[str], rate_hz: float, *,
                  external_torque_nm: ArrayLike = 0.0) -> dict[str, list[str]]:
    """Per joint, where its servo cannot do what the rehearsal's gain path asks: ``rate``
    (the goal moves faster than the servo's no-load speed at its supply), ``torque``
    (gravity alone needs more than the servo's maximum torque; what the motion needs
    beyond it shows in the servo-mode rehearsal), ``gain`` (the stiffness or damping is
    outside the gain registers' range, or the AX slope step is more than 25 % off). Each
    reason says on what fraction of the cycles; joints that can follow are left out."""
    sp = np.asarray(path.setpoint_rad)
    n_t = sp.shape[0]
    tau = np.broadcast_to(np.asarray(external_torque_nm, dtype=np.float64), sp.shape)
    out: dict[str, list[str]] = {}
    for j, (dr, name) in enumerate(zip(drives, names, strict=True)):
        reasons: list[str] = []
        m = dr.model
        top = m.motor.no_load_speed_rad_s * dr.voltage / m.motor.rated_voltage_v
        if n_t > 1:
            speed = np.abs(np.diff(sp[:, j])) * rate_hz
            fast = float(np.mean(speed > top))
            if fast >= FOLLOW_MIN_FRACTION:
                reasons.append(f"rate: the goal moves at up to {float(speed.max()):.2f} rad/s, "
                               f"above the no-load speed {top:.2f} rad/s, on {100 * fast:.0f} "
                               "% of the cycles")
        tmax = dr.max_torque_nm()
        heavy = float(np.mean(np.abs(tau[:, j]) > tmax))
        if heavy >= FOLLOW_MIN_FRACTION:
            reasons.append(f"torque: gravity needs up to {float(np.abs(tau[:, j]).max()):.2f} "
                           f"N.m, above the servo's {tmax:.2f} N.m, on {100 * heavy:.0f} % of "
                           "the cycles")
        c = regs.clamps[:, j]
        for bit, what in ((CLAMP_P_HIGH, "the stiffness is above the P gain range"),
                          (CLAMP_P_LOW, "the stiffness rounds to P = 0"),
                          (CLAMP_D, "the damping is above the D gain range"),
                          (CLAMP_SLOPE, "the AX slope step is more than 25 % off")):
            frac = float(np.mean((c & bit) > 0))
            if frac >= FOLLOW_MIN_FRACTION:
                reasons.append(f"gain: {what} on {100 * frac:.0f} % of the cycles")
        if reasons:
            out[name] = reasons
    return out


def drives_for(models: Sequence[ServoModel], layouts: Sequence[ServoLayout],
               direction: ArrayLike, zero_offset_rad: ArrayLike, *,
               calibration: Mapping[str, tuple[float, float]] | None = None,
               names: Sequence[str] | None = None,
               supply_v: Sequence[float | None] | None = None) -> list[JointDrive]:
    """One :class:`JointDrive` per joint; ``calibration`` maps joint name -> (stiffness
    scale, damping scale)."""
    out = []
    dirs = np.broadcast_to(np.asarray(direction, dtype=np.float64), (len(models),))
    zeros = np.broadcast_to(np.asarray(zero_offset_rad, dtype=np.float64), (len(models),))
    for k, (m, lay) in enumerate(zip(models, layouts, strict=True)):
        scale = (1.0, 1.0)
        if calibration is not None and names is not None and names[k] in calibration:
            scale = calibration[names[k]]
        out.append(JointDrive(model=m, layout=lay, direction=int(dirs[k]),
                              zero_offset_rad=float(zeros[k]),
                              supply_v=None if supply_v is None else supply_v[k],
                              stiffness_scale=scale[0], damping_scale=scale[1]))
    return out


def clamp_text(mask: int) -> str:
    return ", ".join(name for bit, name in CLAMP_NAMES.items() if mask & bit) or "none"


__all__ = [
    "CLAMP_D",
    "CLAMP_EFFORT",
    "CLAMP_GOAL",
    "CLAMP_NAMES",
    "CLAMP_P_HIGH",
    "CLAMP_P_LOW",
    "CLAMP_SLOPE",
    "EFFORT_FLOOR",
    "EFFORT_SPAN_RAD",
    "FOLLOW_MIN_FRACTION",
    "GAIN_MAX",
    "JointDrive",
    "PdPath",
    "RegisterPlan",
    "cannot_follow",
    "clamp_text",
    "drives_for",
    "expected_lag",
    "map_to_registers",
    "rehearsal_pd_path",
]
