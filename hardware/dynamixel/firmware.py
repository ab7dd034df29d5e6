"""Servo firmware and motor model, vectorised over all servos of a bus (thesis 6.2.4 on a servo).

One :class:`FirmwareBank` holds the run-time state of every emulated servo in numpy arrays
and advances them together; the emulated bus (:mod:`aer_robot.hardware.emulator`) and the servo-mode
rehearsal (:mod:`aer_robot.hardware.rehearse_servo`) both drive it. Registers are the source of
truth
(:meth:`FirmwareBank.refresh` / :meth:`FirmwareBank.publish`). Position loops (X, MX-28,
AX-12A compliance), the DC motor, the thermal model, hardware errors and the stiffness
models the tension mapping inverts: the equations are in docs/hardware.md, "The device layer".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.hardware.dynamixel.control_table import (
    HW_INPUT_VOLTAGE,
    HW_OVERHEATING,
    HW_OVERLOAD,
    MODE_CURRENT,
    MODE_CURRENT_BASED_POSITION,
    MODE_EXTENDED_POSITION,
    MODE_POSITION,
    MODE_PWM,
    MODE_VELOCITY,
    Family,
    Reg,
    ServoModel,
)
from aer_robot.hardware.dynamixel.units import FloatArray, IntArray

BoolArray = NDArray[np.bool_]

PWM_FULL: Final = 885.0
MX1_FULL_SCALE: Final = 426.7
OVERLOAD_TIME_S: Final = 2.0
#: the firmware's position-loop period that the D gain is referred to [model]
FIRMWARE_TICK_S: Final = 1e-3

_FAMILY_CODE: Final = {Family.X: 0, Family.MX1: 1, Family.AX: 2}
#: np.clip's own ufunc (what np.clip calls with both bounds), without its Python layers
_clip: Final[Any] = getattr(np, "_core").umath.clip  # noqa: B009 (not in numpy's stubs)


def _any(a: NDArray[Any]) -> bool:
    """``a.any()`` (NaN counts as true in both), a fraction of its cost on short arrays."""
    return bool(np.count_nonzero(a))


def _nan_to_num(x: FloatArray) -> FloatArray:
    """``np.nan_to_num(x)`` of a float64 array, the same values, without its Python layers."""
    out: FloatArray = np.where(np.isnan(x), 0.0, x)
    if np.count_nonzero(np.isinf(out)):
        out = np.nan_to_num(out)
    return out


def ax_slope_step(value: int) -> int:
    """The effective AX-12A compliance slope of a written value (e-Manual table: 0-3 -> 2,
    4-7 -> 4, 8-15 -> 8, 16-31 -> 16, 32-63 -> 32, 64-127 -> 64, 128-254 -> 128)."""
    v = max(int(value), 0)
    if v < 4:
        return 2
    return min(1 << (v.bit_length() - 1), 128)


AX_SLOPE_STEPS: Final = (2, 4, 8, 16, 32, 64, 128)


# ---------------------------------------------------------------------------------------
# Stiffness and damping models (the inverse is in aer_robot.hardware.mapping)
# ---------------------------------------------------------------------------------------

def x_stiffness_nm_per_rad(p_gain: float, model: ServoModel, supply_v: float, *,
                           mode: int = MODE_POSITION) -> float:
    """Small-error stiffness of an X servo at Position P Gain ``p_gain`` (model above).

    PWM modes: tau = tau_stall (V/V_rated) (P/128)/885 per pulse; mode 5 drives current, so
    the supply voltage drops out (as long as the current loop is not saturated).
    """
    per_pulse = model.motor.stall_torque_nm * (p_gain / 128.0) / PWM_FULL
    if mode != MODE_CURRENT_BASED_POSITION:
        per_pulse *= supply_v / model.motor.rated_voltage_v
    return per_pulse / model.rad_per_pulse


def x_damping_nm_s_per_rad(d_gain: float, model: ServoModel, supply_v: float, *,
                           mode: int = MODE_POSITION) -> float:
    """Damping added by Position D Gain ``d_gain`` (de/dt counted per firmware tick)."""
    per = model.motor.stall_torque_nm * (d_gain / 16.0) / PWM_FULL * FIRMWARE_TICK_S
    if mode != MODE_CURRENT_BASED_POSITION:
        per *= supply_v / model.motor.rated_voltage_v
    return per / model.rad_per_pulse


def mx1_stiffness_nm_per_rad(p_gain: float, model: ServoModel, supply_v: float,
                             torque_limit_fraction: float = 1.0) -> float:
    per_pulse = (model.motor.stall_torque_nm * supply_v / model.motor.rated_voltage_v
                 * torque_limit_fraction * (p_gain / 8.0) / MX1_FULL_SCALE)
    return per_pulse / model.rad_per_pulse


def ax_stiffness_nm_per_rad(slope: int, model: ServoModel, supply_v: float,
                            torque_limit_fraction: float = 1.0, punch_fraction: float = 0.0
                            ) -> float:
    """Mean stiffness across the compliance slope: output from punch to the torque limit
    over ``ax_slope_step(slope)`` pulses."""
    span = ax_slope_step(slope)
    rise = max(torque_limit_fraction - punch_fraction, 0.0)
    tau = model.motor.stall_torque_nm * supply_v / model.motor.rated_voltage_v * rise
    return tau / (span * model.rad_per_pulse)


# ---------------------------------------------------------------------------------------
# The bank
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Snapshot:
    """Present values of every servo in register units (arrays (n,)), for the control
    tables: positions and velocities as the registers report them."""

    position: IntArray
    velocity: IntArray
    current_a: FloatArray
    pwm: IntArray
    voltage: IntArray
    temperature: IntArray
    hw_error: IntArray
    moving: IntArray
    in_position: IntArray
    traj_pos: IntArray
    traj_vel: IntArray
    tick_ms: int
    torque_off: BoolArray
    watchdog_tripped: BoolArray


@dataclass
class _Params:
    """Decoded register parameters of one servo (refreshed on writes)."""

    torque_on: bool
    mode: int
    reverse: bool
    homing_offset: float
    goal_position: float
    goal_velocity: float
    goal_current_a: float
    goal_pwm: float
    kpp: float
    kpi: float
    kpd: float
    ff1: float
    ff2: float
    kvp: float
    kvi: float
    pwm_limit: float
    current_limit_a: float
    profile_velocity: float
    profile_acceleration: float
    temperature_limit: float
    min_voltage: float
    max_voltage: float
    shutdown_mask: int
    torque_limit: float
    margin_cw: float
    margin_ccw: float
    slope_cw: float
    slope_ccw: float
    punch: float
    moving_speed: float
    moving_threshold: float


class FirmwareBank:
    """The dynamic state of ``n`` servos (see the module docstring).

    Shaft quantities are at the servo's output in the servo's own sense of rotation
    (positive = counter-clockwise as its encoder counts), before Drive Mode reversal.
    Arrays have shape (n,).
    """

    def __init__(self, models: Sequence[ServoModel], *, supply_v: Sequence[float] | None = None,
                 ambient_c: float = 25.0) -> None:
        self.models = tuple(models)
        n = self.n = len(self.models)
        self.family = np.array([_FAMILY_CODE[m.family] for m in self.models], dtype=np.int64)
        self.is_x = self.family == 0
        self.is_mx1 = self.family == 1
        self.is_ax = self.family == 2
        mot = [m.motor for m in self.models]
        self.stall_torque = np.array([m.stall_torque_nm for m in mot])
        self.stall_current = np.array([m.stall_current_a for m in mot])
        self.rated_v = np.array([m.rated_voltage_v for m in mot])
        self.no_load = np.array([m.no_load_speed_rad_s for m in mot])
        self.resistance = self.rated_v / self.stall_current
        self.kt = self.stall_torque / self.stall_current
        self.ke = self.rated_v / self.no_load
        self.rad_per_pulse = np.array([m.rad_per_pulse for m in self.models])
        self.center = np.array([float(m.center_pulse) for m in self.models])
        self.vel_unit = np.array([m.rad_s_per_velocity_unit for m in self.models])
        self.r_th = np.array([m.thermal.thermal_resistance_k_per_w for m in self.models])
        self.tau_th = np.array([m.thermal.time_constant_s for m in self.models])
        self.ambient_c = ambient_c
        self.reset_voltage = np.array([m.reset_voltage_v for m in self.models])
        # electrical environment
        self.supply_v = (self.rated_v.copy() if supply_v is None
                         else np.asarray(supply_v, dtype=np.float64).copy())
        self.voltage_override = np.full(n, np.nan)
        # mechanical state (from the plant)
        self.shaft_rad = np.zeros(n)
        self.shaft_rad_s = np.zeros(n)
        self.turn_offset = np.zeros(n)  # pulses removed by Clear (multi-turn reset)
        # firmware state
        self.temperature_c = np.full(n, ambient_c)
        self.temperature_override = np.full(n, np.nan)
        self.integrator = np.zeros(n)
        self.vel_integrator = np.zeros(n)
        self.traj_pos = np.zeros(n)
        self.traj_vel = np.zeros(n)
        self.traj_acc = np.zeros(n)
        self.pwm = np.zeros(n)
        self.current_a = np.zeros(n)
        self.torque_nm = np.zeros(n)
        self.hw_error = np.zeros(n, dtype=np.int64)
        self.forced_error = np.zeros(n, dtype=np.int64)
        self.shutdown = np.zeros(n, dtype=bool)
        self.overload_s = np.zeros(n)
        self.watchdog_tripped = np.zeros(n, dtype=bool)
        self.time_s = 0.0
        self.boot_time_s = np.zeros(n)
        #: bumped on every state change; :meth:`snapshot` caches on it
        self.version = 0
        self._snap: Snapshot | None = None
        self._snap_version = -1
        self._rows: Snapshot | None = None
        self._rows_of: Snapshot | None = None
        self._decay = np.ones(n)
        self._decay_dt = -1.0
        # parameters
        self.torque_on = np.zeros(n, dtype=bool)
        self.mode = np.full(n, MODE_POSITION, dtype=np.int64)
        self.reverse = np.zeros(n, dtype=bool)
        self.homing_offset = np.zeros(n)
        self.goal_position = np.zeros(n)
        self.goal_velocity = np.zeros(n)
        self.goal_current_a = np.zeros(n)
        self.goal_pwm = np.full(n, PWM_FULL)
        self.kpp = np.zeros(n)
        self.kpi = np.zeros(n)
        self.kpd = np.zeros(n)
        self.ff1 = np.zeros(n)
        self.ff2 = np.zeros(n)
        self.kvp = np.zeros(n)
        self.kvi = np.zeros(n)
        self.pwm_limit = np.full(n, PWM_FULL)
        self.current_limit_a = self.stall_current.copy()
        self.profile_velocity = np.zeros(n)
        self.profile_acceleration = np.zeros(n)
        self.temperature_limit = np.full(n, 80.0)
        self.min_voltage = np.zeros(n)
        self.max_voltage = np.full(n, 100.0)
        self.shutdown_mask = np.zeros(n, dtype=np.int64)
        self.torque_limit = np.ones(n)
        self.margin_cw = np.zeros(n)
        self.margin_ccw = np.zeros(n)
        self.slope_cw = np.full(n, 32.0)
        self.slope_ccw = np.full(n, 32.0)
        self.punch = np.zeros(n)
        self.moving_speed = np.zeros(n)
        self.moving_threshold = np.zeros(n)
        self._led = np.zeros(n)

    # ----- derived present values ----------------------------------------------------
    @property
    def input_voltage(self) -> FloatArray:
        return np.where(np.isnan(self.voltage_override), self.supply_v, self.voltage_override)

    def present_position_pulses(self) -> FloatArray:
        """Present Position (pulses, float): Drive Mode reversal and Homing Offset applied."""
        sign = np.where(self.reverse, -1.0, 1.0)
        out: FloatArray = (self.center + sign * self.shaft_rad / self.rad_per_pulse
                           + self.homing_offset - self.turn_offset)
        return out

    def present_velocity_units(self) -> FloatArray:
        sign = np.where(self.reverse, -1.0, 1.0)
        out: FloatArray = sign * self.shaft_rad_s / self.vel_unit
        return out

    def present_temperature(self) -> FloatArray:
        return np.where(np.isnan(self.temperature_override), self.temperature_c,
                        self.temperature_override)

    def touch(self) -> None:
        """Note a change made from outside (faults, overrides): snapshots are stale."""
        self.version += 1

    def snapshot(self) -> Snapshot:
        """The present values of every servo, computed once per state version."""
        if self._snap is not None and self._snap_version == self.version:
            return self._snap
        sign = np.where(self.reverse, -1.0, 1.0)
        vel = self.present_velocity_units()
        pos = self.present_position_pulses()
        snap = Snapshot(
            position=np.rint(pos).astype(np.int64), velocity=np.rint(vel).astype(np.int64),
            current_a=sign * self.current_a, pwm=np.rint(self.pwm).astype(np.int64),
            voltage=np.rint(self.input_voltage * 10).astype(np.int64),
            temperature=_clip(np.rint(self.present_temperature()), 0, 255).astype(np.int64),
            hw_error=self.hw_error.copy(),
            moving=(np.abs(vel) > np.maximum(self.moving_threshold, 1.0)).astype(np.int64),
            in_position=(np.abs(self.goal_position - pos) < 20).astype(np.int64),
            traj_pos=np.rint(self.traj_pos).astype(np.int64),
            traj_vel=np.rint(self.traj_vel * self.rad_per_pulse / self.vel_unit).astype(
                np.int64),
            tick_ms=int(self.time_s * 1000) % 32768, torque_off=~self.torque_on | self.shutdown,
            watchdog_tripped=self.watchdog_tripped.copy())
        self._snap, self._snap_version = snap, self.version
        return snap

    def snapshot_rows(self) -> Snapshot:
        """:meth:`snapshot` with its arrays as Python lists, for code that reads one
        servo's values at a time (the emulator's registers: a list item costs a fraction
        of a numpy scalar's indexing and conversion); made once per snapshot."""
        snap = self.snapshot()
        if self._rows is None or self._rows_of is not snap:
            values: dict[str, Any] = {}
            for f in fields(snap):
                v = getattr(snap, f.name)
                values[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
            self._rows, self._rows_of = Snapshot(**values), snap
        return self._rows

    # ----- lifecycle -----------------------------------------------------------------
    def boot(self, i: int) -> None:
        """Power-on / reboot of servo ``i``: controller state cleared, errors recomputed."""
        self.version += 1
        self.integrator[i] = 0.0
        self.vel_integrator[i] = 0.0
        self.hw_error[i] = 0
        self.forced_error[i] = 0
        self.shutdown[i] = False
        self.overload_s[i] = 0.0
        self.watchdog_tripped[i] = False
        self.torque_on[i] = False
        self.boot_time_s[i] = self.time_s
        if self.is_x[i]:
            # the multi-turn count starts within one turn after a boot (e-Manual)
            pos0 = float(self.present_position_pulses()[i])
            self.turn_offset[i] += math.floor(pos0 / 4096.0) * 4096.0
        pos = float(self.present_position_pulses()[i])
        self.traj_pos[i] = pos
        self.traj_vel[i] = 0.0
        self.goal_position[i] = pos

    def refresh(self, i: int, mem: bytearray | bytes,
                names: frozenset[str] | set[str] | None = None) -> None:
        """Re-read servo ``i``'s parameters from its control-table memory (only the
        registers ``names`` when that is enough: the streamed goals and gains)."""
        self.version += 1
        m = self.models[i]
        fast = _FAST_X if m.family is Family.X else _FAST_P1
        if names is not None and names and all(n in fast for n in names):
            for name in names:
                r = m.by_name[name]
                value = r.decode(mem, r.address)
                attr, scale = fast[name]
                if scale == "current":
                    getattr(self, attr)[i] = value * (m.current_unit_a or 0.0)
                elif scale == "p1frac":
                    getattr(self, attr)[i] = value / 1023.0
                else:
                    getattr(self, attr)[i] = value
            return
        p = _decode(m, mem)
        was_on = bool(self.torque_on[i])
        self.torque_on[i] = p.torque_on and not self.shutdown[i]
        if self.torque_on[i] and not was_on:
            self.integrator[i] = 0.0
            self.vel_integrator[i] = 0.0
            self.traj_pos[i] = self.present_position_pulses()[i]
            self.traj_vel[i] = 0.0
        self.mode[i] = p.mode
        self.reverse[i] = p.reverse
        self.homing_offset[i] = p.homing_offset
        self.goal_position[i] = p.goal_position
        self.goal_velocity[i] = p.goal_velocity
        self.goal_current_a[i] = p.goal_current_a
        self.goal_pwm[i] = p.goal_pwm
        self.kpp[i], self.kpi[i], self.kpd[i] = p.kpp, p.kpi, p.kpd
        self.ff1[i], self.ff2[i] = p.ff1, p.ff2
        self.kvp[i], self.kvi[i] = p.kvp, p.kvi
        self.pwm_limit[i] = p.pwm_limit
        self.current_limit_a[i] = p.current_limit_a
        self.profile_velocity[i] = p.profile_velocity
        self.profile_acceleration[i] = p.profile_acceleration
        self.temperature_limit[i] = p.temperature_limit
        self.min_voltage[i], self.max_voltage[i] = p.min_voltage, p.max_voltage
        self.shutdown_mask[i] = p.shutdown_mask
        self.torque_limit[i] = p.torque_limit
        self.margin_cw[i], self.margin_ccw[i] = p.margin_cw, p.margin_ccw
        self.slope_cw[i], self.slope_ccw[i] = p.slope_cw, p.slope_ccw
        self.punch[i] = p.punch
        self.moving_speed[i] = p.moving_speed
        self.moving_threshold[i] = p.moving_threshold

    def hold_position(self, i: int) -> float:
        """Make servo ``i`` hold where it is (bus watchdog stop); returns the new goal."""
        self.version += 1
        pos = float(self.present_position_pulses()[i])
        self.goal_position[i] = pos
        self.traj_pos[i] = pos
        self.traj_vel[i] = 0.0
        self.goal_velocity[i] = 0.0
        self.goal_pwm[i] = 0.0 if self.mode[i] == MODE_PWM else self.goal_pwm[i]
        return pos

    # ----- one firmware tick ---------------------------------------------------------
    def step(self, dt_s: float, shaft_rad: FloatArray, shaft_rad_s: FloatArray) -> FloatArray:
        """Advance every servo by ``dt_s`` at the given shaft state; returns the output
        torque (N.m, shaft sense), shape (n,)."""
        self.shaft_rad[:] = shaft_rad
        self.shaft_rad_s[:] = shaft_rad_s
        self.time_s += dt_s
        self.version += 1
        n = self.n
        v_in = self.input_voltage
        sign = np.where(self.reverse, -1.0, 1.0)
        pos = (self.center + sign * self.shaft_rad / self.rad_per_pulse + self.homing_offset
               - self.turn_offset)
        vel_units = sign * self.shaft_rad_s / self.vel_unit
        vel_pulse_ms = vel_units * self.vel_unit / self.rad_per_pulse * 1e-3
        on = self.torque_on & ~self.shutdown
        dt_ms = dt_s * 1e3
        mode = self.mode

        # --- trajectory (profile) for position modes of X and speed-limited P1 goals ----
        goal = self.goal_position
        if (_any(self.profile_velocity) or _any(self.profile_acceleration)
                or _any(self.moving_speed)):
            pv = np.where(self.is_x, self.profile_velocity, self.moving_speed) * \
                self.vel_unit / self.rad_per_pulse  # pulses/s
            pa = np.where(self.is_x, self.profile_acceleration
                          * (214.577 * 2 * math.pi / 3600.0) / self.rad_per_pulse, 0.0)
            dist = goal - self.traj_pos
            with np.errstate(invalid="ignore"):
                v_lim = np.where(pv > 0, pv, np.inf)
                v_brake = np.where(pa > 0, np.sqrt(2.0 * pa * np.abs(dist)), np.inf)
                v_des = np.where(dist == 0, 0.0, np.sign(dist) * np.minimum(v_lim, v_brake))
            dv_max = np.where(pa > 0, pa * dt_s, np.inf)
            v_new = self.traj_vel + _clip(v_des - self.traj_vel, -dv_max, dv_max)
            stepped = np.isinf(v_lim) & np.isinf(v_brake)
            step = np.where(stepped, dist, v_new * dt_s)
            overshoot = np.abs(step) >= np.abs(dist)
            new_traj = np.where(overshoot, goal, self.traj_pos + step)
            self.traj_acc = np.where(stepped, 0.0, (v_new - self.traj_vel) / dt_s)
            self.traj_vel = np.where(overshoot | stepped, 0.0, v_new)
            self.traj_pos = np.where(on, new_traj, pos)
        else:
            self.traj_pos = np.where(on, goal, pos)
            self.traj_vel = np.zeros(n)
            self.traj_acc = np.zeros(n)
        traj_vel_ms = self.traj_vel * 1e-3
        e = self.traj_pos - pos
        de = traj_vel_ms - vel_pulse_ms

        pwm_cmd = np.zeros(n)  # PWM units (885 = 100 %), servo sense
        cur_cmd = np.full(n, np.nan)  # A: current-driven modes

        # --- X series -------------------------------------------------------------------
        x = self.is_x & on
        if _any(x):
            posmode = x & ((mode == MODE_POSITION) | (mode == MODE_EXTENDED_POSITION)
                           | (mode == MODE_CURRENT_BASED_POSITION))
            cb = posmode & (mode == MODE_CURRENT_BASED_POSITION)
            self.integrator = np.where(posmode, self.integrator + e * dt_ms, 0.0)
            u = self.kpp * (e / 128.0) + self.kpd * (de / 16.0)
            if _any(self.kpi):
                u = u + self.kpi / 65536.0 * self.integrator
            if _any(self.ff1) or _any(self.ff2):
                u = u + self.ff1 / 4.0 * traj_vel_ms + self.ff2 / 4.0 * (self.traj_acc * 1e-6)
            lim = np.minimum(self.pwm_limit, np.abs(self.goal_pwm))
            pwm_cmd = np.where(posmode & ~cb, _clip(u, -lim, lim), pwm_cmd)
            if _any(cb):
                i_lim = np.minimum(np.abs(self.goal_current_a), self.current_limit_a)
                cur_cmd = np.where(cb, _clip(u / PWM_FULL * self.stall_current, -i_lim,
                                               i_lim), cur_cmd)
            other = x & ~posmode
            if _any(other):
                velmode = x & (mode == MODE_VELOCITY)
                ev = self.goal_velocity - vel_units
                self.vel_integrator = np.where(velmode, self.vel_integrator + ev * dt_ms, 0.0)
                uv = self.kvp / 128.0 * ev + self.kvi / 65536.0 * self.vel_integrator
                pwm_cmd = np.where(velmode, _clip(uv, -lim, lim), pwm_cmd)
                pwm_cmd = np.where(x & (mode == MODE_PWM),
                                   _clip(self.goal_pwm, -self.pwm_limit, self.pwm_limit),
                                   pwm_cmd)
                cur_cmd = np.where(x & (mode == MODE_CURRENT),
                                   _clip(self.goal_current_a, -self.current_limit_a,
                                           self.current_limit_a), cur_cmd)

        # --- MX on Protocol 1 -------------------------------------------------------------
        mx = self.is_mx1 & on
        if _any(mx):
            self.integrator = np.where(mx, self.integrator + e * dt_s, self.integrator)
            u = ((self.kpp / 8.0) * e + self.kpi * 1000.0 / 2048.0 * self.integrator
                 + self.kpd * 4.0 / 1000.0 * de) / MX1_FULL_SCALE
            pwm_cmd = np.where(mx, _clip(u, -self.torque_limit, self.torque_limit)
                               * PWM_FULL, pwm_cmd)

        # --- AX compliance ----------------------------------------------------------------
        ax = self.is_ax & on
        if _any(ax):
            ccw = e > 0
            margin = np.where(ccw, self.margin_ccw, self.margin_cw)
            slope_raw = np.where(ccw, self.slope_ccw, self.slope_cw)
            slope = np.array([ax_slope_step(int(v)) for v in slope_raw], dtype=np.float64)
            beyond = np.abs(e) - margin
            punch = np.minimum(self.punch, self.torque_limit)
            frac = np.where(beyond > 0, np.minimum(
                punch + beyond / slope * (self.torque_limit - punch), self.torque_limit), 0.0)
            pwm_cmd = np.where(ax, np.sign(e) * frac * PWM_FULL, pwm_cmd)

        # --- motor ------------------------------------------------------------------------
        omega = self.shaft_rad_s  # shaft sense
        emf = self.ke * omega
        current_driven = ~np.isnan(cur_cmd)
        current = np.where(on, (sign * pwm_cmd / PWM_FULL * v_in - emf) / self.resistance, 0.0)
        pwm = np.where(on, sign * pwm_cmd, 0.0)
        if _any(current_driven):
            top = np.minimum(self.pwm_limit / PWM_FULL, 1.0) * v_in
            i_cur = _clip(sign * _nan_to_num(cur_cmd), (-top - emf) / self.resistance,
                            (top - emf) / self.resistance)
            current = np.where(current_driven, i_cur, current)
            pwm = np.where(current_driven, sign * (current * self.resistance + emf)
                           / np.maximum(v_in, 1e-6) * PWM_FULL, pwm)
        self.current_a = current
        self.pwm = pwm
        torque = self.kt * current
        self.torque_nm = torque

        # --- thermal ----------------------------------------------------------------------
        if dt_s != self._decay_dt:
            self._decay = np.exp(-dt_s / self.tau_th)
            self._decay_dt = dt_s
        target = self.ambient_c + current * current * self.resistance * self.r_th
        self.temperature_c = target + (self.temperature_c - target) * self._decay

        # --- hardware errors and shutdown ---------------------------------------------------
        temp = self.present_temperature()
        err = np.where((v_in < self.min_voltage) | (v_in > self.max_voltage),
                       HW_INPUT_VOLTAGE, 0)
        err |= np.where(temp >= self.temperature_limit, HW_OVERHEATING, 0)
        lim_pwm = np.minimum(self.pwm_limit, np.where(self.is_x, np.abs(self.goal_pwm),
                                                      self.torque_limit * PWM_FULL))
        saturated = on & (np.abs(pwm) >= 0.97 * np.maximum(lim_pwm, 1.0)) & \
            (np.abs(omega) < 0.05 * self.no_load)
        self.overload_s = np.where(saturated, self.overload_s + dt_s, 0.0)
        err |= np.where(self.overload_s >= OVERLOAD_TIME_S, HW_OVERLOAD, 0)
        err |= self.forced_error
        # latched: once raised an error stays until reboot (X: "only a reboot clears it")
        self.hw_error |= err
        if _any(self.shutdown_mask):
            trip = (self.hw_error & self.shutdown_mask) != 0
            if _any(trip & ~self.shutdown):
                self.shutdown |= trip
                self.torque_on &= ~self.shutdown
        return np.where(on, torque, 0.0)


#: registers a streamed write touches, and the bank array each one sets (and its scale)
_FAST_X: Final[dict[str, tuple[str, str]]] = {
    Reg.GOAL_POSITION: ("goal_position", ""), Reg.POSITION_P_GAIN: ("kpp", ""),
    Reg.POSITION_D_GAIN: ("kpd", ""), Reg.POSITION_I_GAIN: ("kpi", ""),
    Reg.GOAL_PWM: ("goal_pwm", ""), Reg.GOAL_CURRENT: ("goal_current_a", "current"),
    Reg.GOAL_VELOCITY: ("goal_velocity", ""), Reg.FEEDFORWARD_1ST_GAIN: ("ff1", ""),
    Reg.FEEDFORWARD_2ND_GAIN: ("ff2", ""), Reg.VELOCITY_P_GAIN: ("kvp", ""),
    Reg.VELOCITY_I_GAIN: ("kvi", ""), Reg.PROFILE_VELOCITY: ("profile_velocity", ""),
    Reg.PROFILE_ACCELERATION: ("profile_acceleration", ""), Reg.LED: ("_led", ""),
}
_FAST_P1: Final[dict[str, tuple[str, str]]] = {
    Reg.GOAL_POSITION: ("goal_position", ""), Reg.P_GAIN: ("kpp", ""),
    Reg.I_GAIN: ("kpi", ""), Reg.D_GAIN: ("kpd", ""), Reg.MOVING_SPEED: ("moving_speed", ""),
    Reg.CW_COMPLIANCE_MARGIN: ("margin_cw", ""), Reg.CCW_COMPLIANCE_MARGIN: ("margin_ccw", ""),
    Reg.CW_COMPLIANCE_SLOPE: ("slope_cw", ""), Reg.CCW_COMPLIANCE_SLOPE: ("slope_ccw", ""),
    Reg.PUNCH: ("punch", "p1frac"), Reg.LED: ("_led", ""),
}


def _decode(m: ServoModel, mem: bytearray | bytes) -> _Params:
    """Registers -> parameters in the units the bank uses (pulses, A, PWM units, V)."""
    def get(name: str, default: float = 0.0) -> float:
        if not m.has(name):
            return default
        return float(m.by_name[name].decode(mem, m.by_name[name].address))

    if m.family is Family.X:
        cur_unit = m.current_unit_a or 0.0
        has_cur = m.has(Reg.CURRENT_LIMIT)
        return _Params(
            torque_on=get(Reg.TORQUE_ENABLE) == 1.0, mode=int(get(Reg.OPERATING_MODE, 3)),
            reverse=bool(int(get(Reg.DRIVE_MODE)) & 1), homing_offset=get(Reg.HOMING_OFFSET),
            goal_position=get(Reg.GOAL_POSITION), goal_velocity=get(Reg.GOAL_VELOCITY),
            goal_current_a=get(Reg.GOAL_CURRENT) * cur_unit if has_cur else 0.0,
            goal_pwm=get(Reg.GOAL_PWM), kpp=get(Reg.POSITION_P_GAIN),
            kpi=get(Reg.POSITION_I_GAIN), kpd=get(Reg.POSITION_D_GAIN),
            ff1=get(Reg.FEEDFORWARD_1ST_GAIN), ff2=get(Reg.FEEDFORWARD_2ND_GAIN),
            kvp=get(Reg.VELOCITY_P_GAIN), kvi=get(Reg.VELOCITY_I_GAIN),
            pwm_limit=get(Reg.PWM_LIMIT, PWM_FULL),
            current_limit_a=(get(Reg.CURRENT_LIMIT) * cur_unit if has_cur
                             else m.motor.stall_current_a),
            profile_velocity=get(Reg.PROFILE_VELOCITY),
            profile_acceleration=get(Reg.PROFILE_ACCELERATION),
            temperature_limit=get(Reg.TEMPERATURE_LIMIT, 80),
            min_voltage=get(Reg.MIN_VOLTAGE_LIMIT) * 0.1,
            max_voltage=get(Reg.MAX_VOLTAGE_LIMIT) * 0.1,
            shutdown_mask=int(get(Reg.SHUTDOWN)), torque_limit=1.0, margin_cw=0.0,
            margin_ccw=0.0, slope_cw=32.0, slope_ccw=32.0, punch=0.0, moving_speed=0.0,
            moving_threshold=get(Reg.MOVING_THRESHOLD))
    ax = m.family is Family.AX
    return _Params(
        torque_on=get(Reg.TORQUE_ENABLE) == 1.0, mode=MODE_POSITION, reverse=False,
        homing_offset=get(Reg.MULTI_TURN_OFFSET), goal_position=get(Reg.GOAL_POSITION),
        goal_velocity=0.0, goal_current_a=0.0, goal_pwm=PWM_FULL,
        kpp=get(Reg.P_GAIN), kpi=get(Reg.I_GAIN), kpd=get(Reg.D_GAIN), ff1=0.0, ff2=0.0,
        kvp=0.0, kvi=0.0, pwm_limit=PWM_FULL, current_limit_a=m.motor.stall_current_a,
        profile_velocity=0.0, profile_acceleration=0.0,
        temperature_limit=get(Reg.TEMPERATURE_LIMIT, 80),
        min_voltage=get(Reg.MIN_VOLTAGE_LIMIT) * 0.1,
        max_voltage=get(Reg.MAX_VOLTAGE_LIMIT) * 0.1,
        shutdown_mask=(xl320_shutdown_mask if is_xl320_style(m) else _p1_shutdown_mask)(
            int(get(Reg.SHUTDOWN))),
        torque_limit=min(get(Reg.TORQUE_LIMIT), get(Reg.MAX_TORQUE)) / 1023.0,
        margin_cw=get(Reg.CW_COMPLIANCE_MARGIN) if ax else 0.0,
        margin_ccw=get(Reg.CCW_COMPLIANCE_MARGIN) if ax else 0.0,
        slope_cw=get(Reg.CW_COMPLIANCE_SLOPE, 32) if ax else 32.0,
        slope_ccw=get(Reg.CCW_COMPLIANCE_SLOPE, 32) if ax else 32.0,
        punch=get(Reg.PUNCH) / 1023.0, moving_speed=get(Reg.MOVING_SPEED),
        moving_threshold=0.0)


def _p1_shutdown_mask(p1_bits: int) -> int:
    """Protocol 1 Shutdown bits (0 voltage, 2 overheating, 5 overload) -> the X-style
    hardware error bits the bank raises (0 voltage, 2 overheating, 5 overload): the same."""
    return p1_bits & (HW_INPUT_VOLTAGE | HW_OVERHEATING | HW_OVERLOAD)


#: XL-320 Shutdown (18) / Hardware Error Status (50) bit -> the bank's X-style bit
#: (e-Manual xl320 "Shutdown(18)": bit 0 overload, bit 1 overheating, bit 2 input voltage)
_XL320_BITS: Final = ((0x01, HW_OVERLOAD), (0x02, HW_OVERHEATING), (0x04, HW_INPUT_VOLTAGE))


def is_xl320_style(m: ServoModel) -> bool:
    """A P/I/D-gain (MX1 family) model on Protocol 2 firmware: the XL-320."""
    return m.family is Family.MX1 and m.protocol == 2


def xl320_shutdown_mask(bits: int) -> int:
    """XL-320 Shutdown bits -> the X-style hardware error bits the bank raises."""
    return sum(x for b, x in _XL320_BITS if bits & b)


def xl320_error_bits(hw_error: int) -> int:
    """The bank's X-style hardware error bits -> XL-320 Hardware Error Status (50)."""
    return sum(b for b, x in _XL320_BITS if hw_error & x)


__all__ = [
    "AX_SLOPE_STEPS", "FIRMWARE_TICK_S", "MX1_FULL_SCALE", "OVERLOAD_TIME_S", "PWM_FULL",
    "FirmwareBank", "Snapshot", "ax_slope_step", "ax_stiffness_nm_per_rad",
    "is_xl320_style", "mx1_stiffness_nm_per_rad",
    "x_damping_nm_s_per_rad", "x_stiffness_nm_per_rad", "xl320_error_bits",
    "xl320_shutdown_mask",
]
