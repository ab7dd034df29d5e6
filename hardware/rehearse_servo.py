"""Servo-mode rehearsal: the plan through the servo firmware model on MuJoCo (thesis 7.5, 7.7).

The streamer's registers (:func:`aer_robot.hardware.perform.prepare`, as Sync Write packets)
go into the emulated servos of :mod:`aer_robot.hardware.emulator` on the robot's MuJoCo
model, in lockstep: resolution, clamps, saturation and heating show. ``aer rehearse --mode
servo`` runs :func:`rehearse_servo`; its report judges the servo against the dynamic
rehearsal of the same plan (:func:`dynamic_reference`, or :func:`compliant_response`);
:func:`agreement` measures the two (6.3's half-way points). docs/hardware.md, "Servo-mode
rehearsal".
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray
from aer_robot.brep import BRep
from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.control_table import Family, Reg
from aer_robot.hardware.dynamixel.layout import command_dtype, plan_groups
from aer_robot.hardware.dynamixel.units import JointPulses, rad_to_pulses
from aer_robot.hardware.emulator import Emulator, servos_from_robot
from aer_robot.hardware.mapping import FOLLOW_MIN_FRACTION, clamp_text
from aer_robot.hardware.perform import fill_commands, prepare
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.stiffness import load_calibration


@dataclass(frozen=True)
class ServoRehearsal:
    """Time series at the control rate: arrays (n_t, n_joints); angles rad, torques N.m,
    currents A, temperatures degC. ``hw_error`` is the Hardware Error Status bits."""

    robot: str
    dof_names: tuple[str, ...]
    rate_hz: float
    t_s: FloatArray
    q_plan_rad: FloatArray
    q_rad: FloatArray
    setpoint_rad: FloatArray
    stiffness_nm_per_rad: FloatArray
    torque_nm: FloatArray
    current_a: FloatArray
    temperature_c: FloatArray
    hw_error: NDArray[np.int64]
    clamps: NDArray[np.uint8]
    stall_torque_nm: FloatArray
    plan_hash: str
    robot_hash: str
    wall_time_s: float
    warnings: tuple[str, ...] = ()
    meta: dict[str, Any] = field(default_factory=dict)
    #: the plan's tension K (N.m/rad) and damping kd (N.m.s/rad) per cycle and joint (None:
    #: unknown, then the compliant response is the plan itself)
    tension_nm_per_rad: FloatArray | None = None
    damping_nm_s_per_rad: FloatArray | None = None
    #: the motion the servo is judged against, (n_t, n_joints) rad: the dynamic
    #: rehearsal's simulated angles at these times (None: the plan's compliant response)
    reference_rad: FloatArray | None = None
    #: the effort limit written per cycle and joint (N.m; None: unknown)
    effort_limit_nm: FloatArray | None = None
    #: per joint, why the servo cannot follow the rehearsed gain path, found at plan time
    #: (:func:`aer_robot.hardware.mapping.cannot_follow`)
    plan_limits: dict[str, list[str]] = field(default_factory=dict)

    @property
    def tracking_rms_rad(self) -> FloatArray:
        """Per joint RMS of measured - planned (rad): the plan's own lag included."""
        return np.asarray(np.sqrt(np.mean((self.q_rad - self.q_plan_rad) ** 2, axis=0)))

    @property
    def reference_name(self) -> str:
        """What :attr:`response_rad` is, for messages."""
        if self.reference_rad is not None:
            return "the dynamic rehearsal's motion"
        return "the plan's compliant response"

    @property
    def response_rad(self) -> FloatArray:
        """The motion the servo should perform, (n_t, n_joints): the dynamic rehearsal's
        (:attr:`reference_rad`) when known, else the plan's compliant response
        (:func:`compliant_response`)."""
        if self.reference_rad is not None:
            return self.reference_rad
        if self.tension_nm_per_rad is None or self.damping_nm_s_per_rad is None:
            return self.q_plan_rad
        return compliant_response(self.q_plan_rad, self.tension_nm_per_rad,
                                  self.damping_nm_s_per_rad, self.rate_hz,
                                  q0_rad=self.q_rad[0] if len(self.q_rad) else None)

    @property
    def response_rms_rad(self) -> FloatArray:
        """Per joint RMS of measured - :attr:`response_rad` (rad): what the servo adds to
        the rehearsed motion (or to the plan's designed lag)."""
        return np.asarray(np.sqrt(np.mean((self.q_rad - self.response_rad) ** 2, axis=0)))

    @property
    def lag_s(self) -> FloatArray:
        """Per joint, the plan's median damping / tension (s): its designed lag."""
        if self.tension_nm_per_rad is None or self.damping_nm_s_per_rad is None:
            return np.zeros(len(self.dof_names))
        with np.errstate(divide="ignore", invalid="ignore"):
            lag = np.where(self.tension_nm_per_rad > 0,
                           self.damping_nm_s_per_rad / self.tension_nm_per_rad, 0.0)
        return np.asarray(np.median(lag, axis=0), dtype=np.float64)

    @property
    def saturation_fraction(self) -> FloatArray:
        """Per joint, the fraction of cycles at >= 97 % of stall torque."""
        return np.asarray(np.mean(np.abs(self.torque_nm) >= 0.97 * self.stall_torque_nm,
                                  axis=0))

    def cannot_follow(self, *, min_fraction: float = FOLLOW_MIN_FRACTION
                      ) -> dict[str, list[str]]:
        """Per joint, where its servo could not do what the rehearsed gain path asks: the
        plan-time findings (rate, gravity torque, gain range) and, from this run, the
        torque held at the written effort limit or at stall (``torque``)."""
        out = {k: list(v) for k, v in self.plan_limits.items()}
        tau = np.abs(self.torque_nm)
        at_stall = tau >= 0.97 * self.stall_torque_nm
        at_effort = (tau >= 0.97 * self.effort_limit_nm) & ~at_stall \
            if self.effort_limit_nm is not None else np.zeros_like(at_stall)
        for j, name in enumerate(self.dof_names):
            for flags, what in ((at_stall[:, j], "at stall"),
                                (at_effort[:, j], "at the effort limit")):
                frac = float(np.mean(flags)) if flags.size else 0.0
                if frac >= min_fraction:
                    out.setdefault(name, []).append(
                        f"torque: {what} on {100 * frac:.0f} % of the cycles")
        return out

    def report(self, *, max_rms_rad: float = 0.1, max_saturation: float = 0.05
               ) -> dict[str, Any]:
        """A validation report: fails on hardware errors, on a joint straying from the
        motion it should perform (:attr:`response_rad`: the dynamic rehearsal's, or the
        plan's compliant response) by more than ``max_rms_rad`` RMS, or torque saturated
        more than ``max_saturation`` of the time. Tracking RMS against the planned angles
        above ``max_rms_rad`` only warns, naming the plan's designed lag (see the module
        doc)."""
        rms = self.tracking_rms_rad
        resp = self.response_rms_rad
        lag = self.lag_s
        sat = self.saturation_fraction
        problems = []
        warnings = list(self.warnings)
        errs = np.bitwise_or.reduce(self.hw_error, axis=0)
        for j, name in enumerate(self.dof_names):
            if errs[j]:
                problems.append(f"{name}: hardware error status {int(errs[j]):#04x}")
            if resp[j] > max_rms_rad:
                problems.append(f"{name}: strays from {self.reference_name} by RMS "
                                f"{resp[j]:.3f} rad > {max_rms_rad} (tracking RMS "
                                f"{rms[j]:.3f} rad)")
            elif rms[j] > max_rms_rad:
                warnings.append(f"{name}: tracking RMS {rms[j]:.3f} rad > {max_rms_rad}: the "
                                f"plan's damping over its tension lags by design (kd/K = "
                                f"{lag[j]:.2f} s); the servo follows {self.reference_name} "
                                f"within {resp[j]:.3f} rad RMS")
            if sat[j] > max_saturation:
                problems.append(f"{name}: torque saturated {100 * sat[j]:.0f} % of the time")
        clamped = np.bitwise_or.reduce(self.clamps, axis=0)
        names = self.dof_names
        return {
            "mode": "servo", "robot": self.robot, "plan_hash": self.plan_hash,
            "robot_hash": self.robot_hash, "validated": not problems, "problems": problems,
            "max_rms_rad": max_rms_rad,
            "tracking_rms_rad": {n: float(v) for n, v in zip(names, rms, strict=True)},
            "response_rms_rad": {n: float(v) for n, v in zip(names, resp, strict=True)},
            "reference": "dynamic" if self.reference_rad is not None else "compliant",
            "lag_s": {n: float(v) for n, v in zip(names, lag, strict=True)},
            "max_temperature_c": float(np.max(self.temperature_c)),
            "clamps": {n: clamp_text(int(c)) for n, c in zip(names, clamped,
                                                             strict=True) if c},
            "cannot_follow": self.cannot_follow(),
            "warnings": warnings, "wall_time_s": self.wall_time_s,
        }


def compliant_response(plan_rad: FloatArray, tension_nm_per_rad: FloatArray,
                       damping_nm_s_per_rad: FloatArray, rate_hz: float, *,
                       q0_rad: FloatArray | None = None) -> FloatArray:
    """The plan's compliant response: the planned angles through the first-order lag of its
    own equilibrium-point control, ``kd qdot = K (v - q)`` (eq 6.8 with inertia and the
    gravity the set point compensates left out), the planned angle held over each control
    period (exact for a held input: ``q_k = v_k + (q_(k-1) - v_k) exp(-K_k / (kd_k rate))``;
    no lag where kd = 0). Arrays (n_t, n_joints); starts at ``q0_rad`` (default: the plan's
    first pose)."""
    v = np.atleast_2d(np.asarray(plan_rad, dtype=np.float64))
    k = np.broadcast_to(np.asarray(tension_nm_per_rad, dtype=np.float64), v.shape)
    kd = np.broadcast_to(np.asarray(damping_nm_s_per_rad, dtype=np.float64), v.shape)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        decay = np.where((kd > 0) & (k > 0), np.exp(-k / (kd * rate_hz)), 0.0)
    out = np.empty_like(v)
    if not len(v):
        return out
    q = v[0].copy() if q0_rad is None else np.asarray(q0_rad, dtype=np.float64).copy()
    out[0] = q
    for i in range(1, v.shape[0]):
        q = v[i] + (q - v[i]) * decay[i]
        out[i] = q
    return out


def rehearse_servo(brep: BRep, robot: str | Path = "aer_humanoid", *,
                   rate_hz: float | None = None, calibration: Path | None = None,
                   plant_base: str = "stand", settle_s: float = 0.3,
                   end_s: float | None = None, reference: str = "dynamic") -> ServoRehearsal:
    """Rehearse ``brep`` on ``robot`` through the servo firmware model (see the module doc).

    Args:
        brep: the plan (its skeleton must be the robot's).
        robot: a shipped robot name or a robot TOML path (it needs a MuJoCo model).
        rate_hz: control rate (default: the robot config's).
        calibration: a calibration file of ``aer calibrate`` (stiffness scales).
        plant_base: ``"stand"`` (a floating base welded where it stands) or ``"floor"``.
        settle_s: time at the first pose before the plan starts.
        end_s: stop the rehearsal here (default: the plan's end).
        reference: what the servo is judged against: ``"dynamic"`` (the dynamic
            rehearsal of the same plan, the motion that validates: its angles at the
            control cycles) or ``"compliant"`` (the plan's compliant response, no physics).
    """
    if reference not in ("dynamic", "compliant"):
        raise ValueError(f"reference {reference!r}: expected 'dynamic' or 'compliant'")
    wall0 = time.perf_counter()
    hw = load_robot_hardware(robot)
    prepared = prepare(brep, hw, rate_hz=rate_hz, calibration=load_calibration(calibration))
    rate = prepared.rate_hz
    cfgs, _proto, _baud = servos_from_robot(robot)
    emu = Emulator(cfgs, plant="mujoco", robot=robot, lockstep_step_s=1.0 / rate,
                   plant_base=plant_base)
    models = [j.model for j in hw.joints]
    groups = plan_groups(models, hw.ids, firmware={s.servo_id: s.firmware_version
                                                  for s in emu.servos})
    # set-up as the streamer does it, written straight into the servos
    for g in groups:
        for k, lay in zip(g.members, g.layouts, strict=True):
            s = emu.servos[k]
            m = s.model
            if m.family is Family.X:
                s.write(m[Reg.OPERATING_MODE].address, bytes([lay.mode]))
                for slot, block in ((lay.command_slot, lay.command),
                                    (lay.telemetry_slot, lay.telemetry)):
                    a = m[f"indirect_address_{slot}"].address
                    s.write(a, b"".join(t.to_bytes(2, "little") for t in block.targets(m)))
    emu.plant.set_angles(prepared.plan_rad[0])
    emu._sync_shaft()
    for s in emu.servos:
        s.write(s.model[Reg.TORQUE_ENABLE].address, b"\x01")
    arrays: list[NDArray[Any]] = []
    for g in groups:
        arr = np.zeros(len(g.ids), dtype=command_dtype(g.layout))
        arr["id"] = g.ids
        arrays.append(arr)
    members = [np.array(g.members) for g in groups]
    units = JointPulses.of(models)
    regs = prepared.registers
    lo, hi = hw.skeleton.theta_low_rad, hw.skeleton.theta_high_rad

    def send(k: int) -> None:
        sp = np.clip(regs.setpoint_rad[k], lo, hi)
        pulses = rad_to_pulses(sp, units, direction=hw.direction,
                               zero_offset_rad=hw.zero_offset_rad)
        fill_commands(arrays, groups, members, pulses, regs, k)
        for g, a in zip(groups, arrays, strict=True):
            lay = g.layout
            params = bytes([lay.command_address & 0xFF, lay.command_address >> 8,
                            lay.command.size, 0]) + a.tobytes()
            emu.handle_bytes(P.encode_p2(P.BROADCAST_ID, P.SYNC_WRITE, params), 0.0)
        # an (empty) Sync Read closes the cycle, as the streamer's reads do
        emu.handle_bytes(P.encode_instruction(2, P.BROADCAST_ID, P.SYNC_READ,
                                              bytes([0, 0, 0, 0])), 0.0)
        emu.outbox.clear()

    n_settle = round(settle_s * rate)
    for _ in range(n_settle):
        send(0)
    n_t = prepared.n_steps if end_s is None else min(prepared.n_steps,
                                                      round(end_s * rate) + 1)
    n = hw.n
    q = np.empty((n_t, n))
    tau = np.empty((n_t, n))
    cur = np.empty((n_t, n))
    temp = np.empty((n_t, n))
    err = np.empty((n_t, n), dtype=np.int64)
    b = emu.bank
    for k in range(n_t):
        send(k)
        q[k] = emu.plant.angles_rad()[emu.joint_of]
        tau[k] = b.torque_nm * emu.direction
        cur[k] = b.current_a
        temp[k] = b.present_temperature()
        err[k] = b.hw_error
    from aer_robot.sim.validation_store import robot_config_hash

    ref: FloatArray | None = None
    if reference == "dynamic":
        ref = dynamic_reference(brep, robot, prepared.times_s[:n_t], hw.skeleton.dof_names)

    mp = emu.plant
    rh = robot_config_hash(hw.config_path, mp.robot.mjcf_path) if hasattr(mp, "robot") else ""
    return ServoRehearsal(
        robot=hw.robot, dof_names=hw.skeleton.dof_names, rate_hz=rate,
        t_s=prepared.times_s[:n_t], q_plan_rad=prepared.plan_rad[:n_t], q_rad=q,
        setpoint_rad=regs.setpoint_rad[:n_t], stiffness_nm_per_rad=regs.stiffness_nm_per_rad[:n_t],
        torque_nm=tau, current_a=cur, temperature_c=temp, hw_error=err,
        clamps=regs.clamps[:n_t],
        stall_torque_nm=np.array([m.motor.stall_torque_nm for m in models]),
        plan_hash=prepared.plan_hash, robot_hash=rh,
        wall_time_s=time.perf_counter() - wall0, warnings=tuple(prepared.warnings),
        tension_nm_per_rad=prepared.tension[:n_t, :n],
        damping_nm_s_per_rad=prepared.damping[:n_t, :n],
        effort_limit_nm=regs.effort_nm[:n_t], plan_limits=dict(prepared.cannot_follow),
        reference_rad=ref)


def dynamic_reference(brep: BRep, robot: str | Path, times_s: FloatArray,
                      dof_names: Sequence[str]) -> FloatArray:
    """The simulated angles (rad) at ``times_s``, columns in ``dof_names`` order, of the
    dynamic rehearsal whose verdict ``aer perform`` accepts: what ``aer rehearse`` runs by
    default (position-mode servos, the plain floor, the feedback balance of 7.5.1 where
    the robot has legs)."""
    from aer_robot.sim.balance_control import balance_controllers
    from aer_robot.sim.simulate import rehearse

    end = float(times_s[-1]) if len(times_s) else 0.0
    dyn = rehearse(brep, robot, "dynamic", ground="floor", analyse_gains=False,
                   controllers=balance_controllers(brep, robot, "dynamic", "floor"),
                   end_s=end if 0.0 < end < brep.duration_s else None)
    cols = [dyn.dof_names.index(n) for n in dof_names]
    return np.stack([np.interp(times_s, dyn.t_s, dyn.q_rad[:, c]) for c in cols], axis=1)


@dataclass(frozen=True)
class Agreement:
    """How closely a servo-mode rehearsal performs the dynamic rehearsal's motion.

    ``rms_rad`` per joint (servo - dynamic, RMS over the cycles); for every large shoulder
    move (``moves``: (joint, label)), the fraction of the move's planned duration at which
    each rehearsal is half-way there (``half_servo``, ``half_dynamic``; NaN: never)."""

    dof_names: tuple[str, ...]
    rms_rad: FloatArray
    moves: tuple[tuple[str, str], ...]
    half_servo: FloatArray
    half_dynamic: FloatArray

    @property
    def median_rms_rad(self) -> float:
        return float(np.median(self.rms_rad))

    @property
    def worst(self) -> tuple[str, float]:
        j = int(np.argmax(self.rms_rad))
        return self.dof_names[j], float(self.rms_rad[j])

    @property
    def half_median_servo(self) -> float:
        return float(np.nanmedian(self.half_servo)) if self.moves else float("nan")

    @property
    def half_median_dynamic(self) -> float:
        return float(np.nanmedian(self.half_dynamic)) if self.moves else float("nan")

    @property
    def half_gap(self) -> float:
        """|median half-way fraction, servo - dynamic| (0 without shoulder moves)."""
        if not self.moves:
            return 0.0
        return abs(self.half_median_servo - self.half_median_dynamic)


def agreement(brep: BRep, servo: ServoRehearsal, *, min_move_rad: float = 0.5) -> Agreement:
    """Compare ``servo`` with its dynamic reference (``rehearse_servo(reference="dynamic")``):
    per-joint RMS, and the half-way points of the shoulder moves of at least
    ``min_move_rad`` (thesis 6.3: a move whose tension falls gets there late)."""
    if servo.reference_rad is None:
        raise ValueError("the servo rehearsal has no dynamic reference "
                         "(rehearse_servo(..., reference='dynamic'))")
    ref = servo.reference_rad
    rms = np.sqrt(np.mean((servo.q_rad - ref) ** 2, axis=0))
    t = servo.t_s
    moves: list[tuple[str, str]] = []
    half_s: list[float] = []
    half_d: list[float] = []
    names = list(servo.dof_names)

    def half(q: FloatArray, q0: float, q1: float, start_s: float, dur_s: float) -> float:
        idx = np.flatnonzero((t >= start_s) & ((q - q0) / (q1 - q0) >= 0.5))
        return float((t[idx[0]] - start_s) / dur_s) if idx.size else float("nan")

    for name in names:
        if "shoulder" not in name:
            continue
        j = names.index(name)
        for e in brep.tracks[name]:
            if e.value is None or e.duration_s <= 0:
                continue
            q0 = brep.start_value(e)
            if abs(e.value - q0) < min_move_rad or e.start_s > t[-1]:
                continue
            moves.append((name, str(e.label)))
            half_s.append(half(servo.q_rad[:, j], q0, e.value, e.start_s, e.duration_s))
            half_d.append(half(ref[:, j], q0, e.value, e.start_s, e.duration_s))
    return Agreement(dof_names=servo.dof_names, rms_rad=np.asarray(rms), moves=tuple(moves),
                     half_servo=np.array(half_s), half_dynamic=np.array(half_d))


def series_names() -> Sequence[str]:
    """The time-series fields of a :class:`ServoRehearsal` (for CSV export)."""
    return ("q_plan_rad", "q_rad", "setpoint_rad", "stiffness_nm_per_rad", "torque_nm",
            "current_a", "temperature_c")


__all__ = ["Agreement", "ServoRehearsal", "agreement", "compliant_response",
           "dynamic_reference", "rehearse_servo", "series_names"]
