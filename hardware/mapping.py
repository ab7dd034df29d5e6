"""Tension as compliance: a plan's angle, tension, damping -> servo registers (thesis 6.2.2-6.2.4).

The gains and their PD equivalent come from :mod:`aer_robot.actuator` (equilibrium-point
control: the set point ``v - tau_ext / K``, between thL and thH); here they become Goal
Position, P/D gains (AX: compliance slope) and an effort limit per servo family under the
firmware model of :mod:`hardware.firmware`, scaled per joint by ``aer calibrate``. Every
register is clamped to its range and :class:`RegisterPlan` records what was (``CLAMP_*``).
docs/hardware.md, "Tension as compliance", has the models and their sources.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aer_robot.actuator import equilibrium_setpoint
from hardware.control_table import (
    MODE_CURRENT_BASED_POSITION,
    Family,
    Reg,
    ServoModel,
)
from hardware.firmware import (
    AX_SLOPE_STEPS,
    FIRMWARE_TICK_S,
    MX1_FULL_SCALE,
    PWM_FULL,
)
from hardware.layout import ServoLayout
from hardware.units import rad_to_pulses

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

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
) -> RegisterPlan:
    """Map a plan (arrays (n_t, n_joints): angle rad, tension N.m/rad, damping N.m.s/rad;
    external torque N.m broadcastable) to registers, vectorised (see the module doc)."""
    v = np.atleast_2d(np.asarray(value_rad, dtype=np.float64))
    n_t, n = v.shape
    if len(drives) != n:
        raise ValueError(f"{len(drives)} drives for {n} joints")
    tens = np.broadcast_to(np.asarray(tension, dtype=np.float64), (n_t, n))
    damp = np.broadcast_to(np.asarray(damping, dtype=np.float64), (n_t, n))
    tau = np.broadcast_to(np.asarray(external_torque_nm, dtype=np.float64), (n_t, n))
    lo = np.broadcast_to(np.asarray(theta_low_rad, dtype=np.float64), (n,))
    hi = np.broadcast_to(np.asarray(theta_high_rad, dtype=np.float64), (n,))
    _, _, stiffness, sp = equilibrium_setpoint(v, tens, lo, hi, tau)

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
        want = np.abs(tau[:, j]) + k * effort_span_rad
        eff = np.clip(want, EFFORT_FLOOR * tmax, tmax)
        clamps[:, j] |= np.where(want > tmax, CLAMP_EFFORT, 0).astype(np.uint8)
        effort_nm[:, j] = eff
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
        d_need = np.maximum(damp[:, j] - dr.inherent_damping(), 0.0)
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
                effort[:, j] = np.clip(np.rint(eff / tmax * PWM_FULL), 0, PWM_FULL)
        else:
            effort[:, j] = np.clip(np.rint(eff / tmax * 1023), 0, 1023)
    return RegisterPlan(goal=goal, p_gain=p_gain, d_gain=d_gain, effort=effort, margin=margin,
                        punch=punch, setpoint_rad=sp, stiffness_nm_per_rad=stiffness,
                        achieved_nm_per_rad=achieved, damping_nm_s_per_rad=np.array(damp),
                        effort_nm=effort_nm, clamps=clamps)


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
    "CLAMP_D", "CLAMP_EFFORT", "CLAMP_GOAL", "CLAMP_NAMES", "CLAMP_P_HIGH", "CLAMP_P_LOW",
    "CLAMP_SLOPE", "EFFORT_FLOOR", "EFFORT_SPAN_RAD", "GAIN_MAX", "JointDrive",
    "RegisterPlan", "clamp_text", "drives_for", "map_to_registers",
]
