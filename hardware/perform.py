"""Performing a plan on the servos: the streamer (issue 5; thesis 7.5's control step on a bus).

:func:`prepare` turns a BRep into registers for every control cycle of the performance at
once, vectorised: ``BRep.sample`` at the control rate, joint angles clipped to the limits,
gravity torque at every planned pose (``mj_rne`` of the robot's MuJoCo model), and
:func:`hardware.mapping.map_to_registers` (equilibrium-point control, eqs 6.26-6.28 and 6.2.2).

:class:`Performer` streams them on a fixed-rate loop (a monotonic clock with deadlines;
jitter and lateness are logged; when more than a period late it skips rows to keep the
plan's time). Around the plan:

- **set-up** (:meth:`hardware.client.StreamBus.setup`) and a check that the bus matches the
  robot config; the USB latency timer is reported;
- **soft start**: from the present (measured) pose to the plan's pose at the start time
  code, along a minimum-jerk path whose peak speed stays under ``soft_speed_rad_s``, at a
  fraction of the plan's tension that ramps up to it over the last third;
- **the plan** from ``start_s`` to ``end_s`` (a seek), repeated ``loops`` times;
- **soft stop**: hold the last pose while the tension ramps down, then torque off.

Every command is limited: set point inside the antagonistic set points thL..thH, step per
cycle at most ``max_speed x period`` (catches seeks and loop wraps). Every cycle the telemetry
is watched (:class:`Watch`): temperature against the limit (warn, hold, stop margins) and a
predictive check (the first-order thermal model of the control table from the present current:
pypot #132, the sensor reacts late), input voltage, sustained load, hardware error status,
torque dropped (a reboot or shutdown), and missing telemetry (warn, then stop after
``max_comm_failures`` cycles, naming the servos that no longer answer). ``hold`` freezes the
plan's time; ``stop`` leaves through the soft stop. SIGINT/SIGTERM ask for a controlled stop.
The bus watchdog is armed while streaming, and torque is switched off on every exception
path (``finally``). Telemetry goes to an append-only log (:mod:`hardware.telemetry`).

A plan must have a passing validation record of its rehearsal (``sim.validation_store``,
keyed by the plan hash and the robot config hash) unless ``force``.
"""

from __future__ import annotations

import gc
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.brep import BRep
from aer_robot.clocks import Clock, LockstepClock
from hardware.client import StreamBus, Telemetry
from hardware.dynamixel.layout import PacketTable
from hardware.dynamixel.control_table import (
    HW_ELECTRICAL_SHOCK,
    HW_ENCODER,
    HW_INPUT_VOLTAGE,
    HW_OVERHEATING,
    HW_OVERLOAD,
    Family,
    Reg,
)
from hardware.dynamixel.units import JointPulses, rad_to_pulses
from hardware.errors import HardwareError, ValidationRequired
from hardware.dynamixel.layout import servo_layout
from hardware.mapping import (
    JointDrive,
    RegisterPlan,
    cannot_follow,
    drives_for,
    map_to_registers,
    rehearsal_pd_path,
)
from hardware.robot import RobotHardware
from hardware.telemetry import (
    PHASE_HOLD,
    PHASE_PLAN,
    PHASE_SOFT_START,
    PHASE_SOFT_STOP,
    TelemetryWriter,
)

FloatArray = NDArray[np.float64]
Out = Callable[[str], None]

ACTIONS: Final = ("warn", "hold", "stop")


# ---------------------------------------------------------------------------------------
# Clocks
# ---------------------------------------------------------------------------------------

class MonotonicClock:
    """Wall time: ``time.monotonic``; sleeps coarse, then spins the last half millisecond."""

    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t_s: float) -> None:
        while True:
            left = t_s - time.monotonic()
            if left <= 0:
                return
            if left > 0.0015:
                time.sleep(left - 0.001)
            elif left > 0.0002:
                time.sleep(0)


#: virtual time that jumps to each deadline (lockstep with an emulated bus: the loop runs
#: as fast as the bus answers; lateness is then meaningless and reads 0)
SteppedClock = LockstepClock


# ---------------------------------------------------------------------------------------
# Preparation
# ---------------------------------------------------------------------------------------

@dataclass
class Prepared:
    """Everything the loop streams, per control cycle: arrays (n_t, n_joints)."""

    hw: RobotHardware
    rate_hz: float
    times_s: FloatArray
    plan_rad: FloatArray
    tension: FloatArray
    damping: FloatArray
    external_torque_nm: FloatArray
    registers: RegisterPlan
    drives: list[JointDrive]
    plan_hash: str
    warnings: list[str] = field(default_factory=list)
    #: per joint, why its servo cannot follow the rehearsed gain path
    #: (:func:`hardware.mapping.cannot_follow`); absent joints can
    cannot_follow: dict[str, list[str]] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.times_s.size)


class GravityModel:
    """Gravity torque on each joint at a pose, from the robot's MuJoCo model: the rehearsal's
    predictive estimate :func:`sim.actuators.external_torque_rne` (``mj_rne`` at qdot = 0),
    the base where the model's qpos0 has it. None of this for a robot without a model: then
    zero."""

    def __init__(self, hw: RobotHardware) -> None:
        self.ok = False
        try:
            import mujoco

            from sim.actuators import external_torque_rne
            from sim.models import load_robot_model

            rm = load_robot_model(hw.config_path)
        except Exception:
            return
        self._mj = mujoco
        self._rne = external_torque_rne
        self.model = rm.model
        self.data = mujoco.MjData(rm.model)
        self.qpos0 = np.array(rm.model.qpos0)
        self.qadr = np.asarray(rm.qpos_adr)
        self.dadr = np.asarray(rm.dof_adr)
        self.mjcf_path = rm.mjcf_path
        self.ok = True

    def torque(self, q_rad: FloatArray) -> FloatArray:
        """(n_t, n) joint angles -> (n_t, n) gravity torques (N.m, the external torque)."""
        q = np.atleast_2d(q_rad)
        if not self.ok:
            return np.zeros_like(q)
        out = np.empty(q.shape)
        qpos = self.qpos0.copy()
        for k in range(q.shape[0]):
            qpos[self.qadr] = q[k]
            out[k] = self._rne(self.model, self.data, qpos)[self.dadr]
        return out


def load_calibration(path: Path | None) -> dict[str, tuple[float, float]] | None:
    if path is None:
        return None
    from hardware.calibrate import read_calibration

    return read_calibration(path).scales()


def prepare(brep: BRep, hw: RobotHardware, *, rate_hz: float | None = None,
            calibration: dict[str, tuple[float, float]] | None = None, gravity: bool = True,
            gravity_model: GravityModel | None = None) -> Prepared:
    """Registers for the whole plan at the control rate (see the module docstring)."""
    if brep.skeleton.dof_names != hw.skeleton.dof_names:
        raise HardwareError(f"the plan is for robot {brep.skeleton.robot!r}, the bus for "
                            f"{hw.robot!r}")
    rate = float(rate_hz or hw.bus.control_rate_hz)
    n_t = math.floor(brep.duration_s * rate + 1e-9) + 1
    times = np.arange(n_t) / rate
    s = brep.sample(times)
    n = hw.n
    value = np.array(s.value[:, :n])
    sk = hw.skeleton
    warnings: list[str] = []
    clipped = (value < sk.lower_rad) | (value > sk.upper_rad)
    if np.any(clipped):
        bad = sorted({sk.dof_names[j] for j in np.nonzero(clipped)[1]})
        warnings.append(f"planned angles outside the joint limits were clipped: {bad}")
        value = np.clip(value, sk.lower_rad, sk.upper_rad)
    speed = np.abs(np.diff(value, axis=0)) * rate if n_t > 1 else np.zeros((0, n))
    limit = np.array([j.model.motor.no_load_speed_rad_s for j in hw.joints])
    fast = np.any(speed > limit, axis=0)
    if np.any(fast):
        names = [hw.joints[j].name for j in np.nonzero(fast)[0]]
        warnings.append(f"the plan moves faster than the servos' no-load speed: {names}")
    g = gravity_model if gravity_model is not None else (GravityModel(hw) if gravity else None)
    tau = g.torque(value) if g is not None else np.zeros_like(value)
    layouts = [servo_layout(j.model) for j in hw.joints]
    drives = drives_for([j.model for j in hw.joints], layouts, hw.direction, hw.zero_offset_rad,
                        calibration=calibration, names=[j.name for j in hw.joints])
    # the goals and gains of the rehearsal that validated (its gain path, as a PD law)
    path = rehearsal_pd_path(brep, times, tau, g.torque if g is not None else np.zeros_like)
    regs = map_to_registers(value, path.stiffness_nm_per_rad, path.damping_nm_s_per_rad,
                            drives, sk.theta_low_rad, sk.theta_high_rad, external_torque_nm=tau,
                            setpoint_rad=path.setpoint_rad, damping_over_back_emf=True)
    follow = cannot_follow(regs, path, drives, [j.name for j in hw.joints], rate,
                           external_torque_nm=tau)
    warnings += [f"{name} cannot follow the rehearsed motion: {'; '.join(why)}"
                 for name, why in follow.items()]
    return Prepared(hw=hw, rate_hz=rate, times_s=times, plan_rad=value,
                    tension=np.array(s.tension), damping=np.array(s.damping),
                    external_torque_nm=tau, registers=regs, drives=drives,
                    plan_hash=brep.plan_hash(), warnings=warnings, cannot_follow=follow)


def check_validation(brep: BRep, hw: RobotHardware, *, force: bool = False,
                     directory: Path | None = None) -> str:
    """Refuse a plan without a passing validation record (unless ``force``); returns a line
    saying what was found."""
    from sim.validation_store import find_verdict, robot_config_hash

    g = GravityModel(hw)
    if not g.ok:
        if force:
            return "no MuJoCo model for this robot: no validation possible (--force given)"
        raise ValidationRequired(f"robot {hw.robot} has no MuJoCo model, so no plan can be "
                                 "validated for it; use --force to perform anyway")
    rh = robot_config_hash(hw.config_path, g.mjcf_path)
    record = find_verdict(brep.plan_hash(), rh, directory=directory)
    # the dynamic rehearsal must have passed, and no other stored mode (servo) failed
    failed_modes = sorted(mode for mode, rep in (record or {}).get("reports", {}).items()
                          if isinstance(rep, dict) and not rep.get("validated"))
    # and on the plain floor: a sticky-ground rehearsal welds the feet (7.7), no verdict
    floor = record is not None and record.get("ground") == "floor"
    if record is not None and record.get("validated") and floor and not failed_modes:
        modes = "+".join(sorted(record.get("reports", {})))
        return (f"validation record found: plan {brep.plan_hash()[:12]} passed on this robot "
                f"({modes})")
    what = "no validation record" if record is None else (
        f"the validation record failed ({', '.join(failed_modes) or 'dynamic'} rehearsal)"
        if floor or failed_modes else "no plain-floor dynamic rehearsal in the validation "
        "record (sticky ground is for exploration; rehearse with --ground floor)")
    if force:
        return f"{what} for this plan on this robot configuration (--force given)"
    raise ValidationRequired(
        f"{what} for plan {brep.plan_hash()[:12]} on robot {hw.robot} (config hash "
        f"{rh[:12]}): rehearse it first (aer rehearse PLAN --robot {hw.robot}) or use --force")


# ---------------------------------------------------------------------------------------
# Watching the telemetry
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Finding:
    kind: str
    action: str
    servo_ids: tuple[int, ...]
    message: str


@dataclass
class WatchLimits:
    """Margins below each servo's Temperature Limit (degC) and other thresholds."""

    warn_margin_c: float = 10.0
    hold_margin_c: float = 5.0
    stop_margin_c: float = 2.0
    predict_horizon_s: float = 60.0
    voltage_warn_margin_v: float = 0.3
    load_warn_fraction: float = 0.95
    load_warn_s: float = 1.0
    max_comm_failures: int = 10
    hold_timeout_s: float = 10.0
    actions: dict[str, str] = field(default_factory=dict)  # kind -> action override


HW_BITS: Final = {HW_INPUT_VOLTAGE: "input voltage", HW_OVERHEATING: "overheating",
                  HW_ENCODER: "motor encoder", HW_ELECTRICAL_SHOCK: "electrical shock",
                  HW_OVERLOAD: "overload"}


class Watch:
    """The per-cycle checks of the module docstring; :meth:`check` returns findings."""

    def __init__(self, hw: RobotHardware, stream: StreamBus, limits: WatchLimits, rate_hz: float,
                 temperature_limit_c: Sequence[float], voltage_limits_v: Sequence[tuple[float,
                                                                                      float]]
                 ) -> None:
        self.hw = hw
        self.stream = stream
        self.limits = limits
        self.period = 1.0 / rate_hz
        self.temp_limit = np.asarray(temperature_limit_c, dtype=np.float64)
        self.vmin = np.array([v[0] for v in voltage_limits_v])
        self.vmax = np.array([v[1] for v in voltage_limits_v])
        models = [j.model for j in hw.joints]
        self.r_th = np.array([m.thermal.thermal_resistance_k_per_w for m in models])
        self.tau_th = np.array([m.thermal.time_constant_s for m in models])
        self.ambient = np.array([m.thermal.ambient_c for m in models])
        self.resistance = np.array([m.motor.resistance_ohm for m in models])
        self.stall_i = np.array([m.motor.stall_current_a for m in models])
        self.has_current = np.array([m.current_unit_a is not None and m.family is Family.X
                                     for m in models])
        self.ids = np.array(hw.ids)
        self.comm_failures = 0
        self.missing_ids: tuple[int, ...] = ()  # servos missing from the last telemetry
        self.load_s = np.zeros(hw.n)
        self.warned: set[tuple[str, int]] = set()
        self.last: Telemetry | None = None

    def diagnose(self, finding: Finding) -> Finding:
        """Name the servos that no longer answer a ping in a ``comm_lost`` finding: only
        those whose telemetry was missing, and only if several pings in a row fail (a
        healthy servo whose one ping was lost on a loaded machine is not named)."""
        dead = self.stream.unresponsive(self.missing_ids)
        return Finding(finding.kind, finding.action, tuple(dead),
                       finding.message.rsplit(";", 1)[0]
                       + f"; servos not answering a ping: {dead or 'none'}")

    def _act(self, kind: str, default: str) -> str:
        return self.limits.actions.get(kind, default)

    def check(self, tel: Telemetry, *, diagnose: bool = True) -> list[Finding]:
        """The findings of one cycle's telemetry; ``diagnose=False`` leaves the ping of a
        lost bus to the caller (:meth:`diagnose`: it must not run while a read is in
        flight)."""
        lim = self.limits
        out: list[Finding] = []
        ok = tel.ok
        if not np.all(ok):
            self.comm_failures += 1
            missing = tuple(int(i) for i in self.ids[~ok])
            self.missing_ids = missing
            if self.comm_failures >= lim.max_comm_failures:
                dead = self.stream.unresponsive(missing) if diagnose else []
                out.append(Finding("comm_lost", self._act("comm_lost", "stop"), tuple(dead),
                                   f"telemetry missing for {self.comm_failures} cycles; "
                                   f"servos not answering a ping: {dead or 'none'}"))
            else:
                out.append(Finding("telemetry_missing", self._act("telemetry_missing", "warn"),
                                   missing, f"no telemetry this cycle from {len(missing)} "
                                   f"servo(s) (SDK result {tel.result}); keeping the last"))
        else:
            self.comm_failures = 0
        if not np.any(ok):
            return out
        err = np.where(ok, tel.hw_error, 0)
        if np.any(err > 0):
            bad = np.nonzero(err > 0)[0]
            words = {int(self.ids[j]): [n for b, n in HW_BITS.items() if int(err[j]) & b]
                     for j in bad}
            out.append(Finding("hardware_error", self._act("hardware_error", "stop"),
                               tuple(int(self.ids[j]) for j in bad),
                               f"hardware error status: {words}"))
        off = ok & (tel.torque_enabled == 0)
        if np.any(off):
            out.append(Finding("torque_lost", self._act("torque_lost", "stop"),
                               tuple(int(i) for i in self.ids[off]),
                               "torque switched off by the servo (reboot, brown-out or "
                               "shutdown)"))
        temp = np.where(ok, tel.temperature_c, np.nan)
        for margin, kind, act in ((lim.stop_margin_c, "overheat_stop", "stop"),
                                  (lim.hold_margin_c, "overheat_hold", "hold"),
                                  (lim.warn_margin_c, "overheat_warn", "warn")):
            hot = temp >= self.temp_limit - margin
            if np.any(hot):
                out.append(Finding(kind, self._act(kind, act),
                                   tuple(int(i) for i in self.ids[hot]),
                                   f"temperature {np.nanmax(temp[hot]):.0f} degC within "
                                   f"{margin:g} degC of the limit"))
                break
        # predictive: the thermal model from the present current (pypot #132)
        amps = np.where(self.has_current, np.abs(tel.load), np.abs(tel.load) * self.stall_i)
        t_ss = self.ambient + amps ** 2 * self.resistance * self.r_th
        pred = t_ss + (temp - t_ss) * np.exp(-lim.predict_horizon_s / self.tau_th)
        risky = ok & (pred >= self.temp_limit) & (temp < self.temp_limit - lim.warn_margin_c)
        if np.any(risky):
            j = int(np.nonzero(risky)[0][0])
            with np.errstate(divide="ignore", invalid="ignore"):
                frac = (self.temp_limit[j] - t_ss[j]) / (temp[j] - t_ss[j])
                eta = -self.tau_th[j] * math.log(frac) if 0 < frac < 1 else float("nan")
            out.append(Finding("overheat_predicted", self._act("overheat_predicted", "warn"),
                               tuple(int(i) for i in self.ids[risky]),
                               f"at the present current, servo {int(self.ids[j])} reaches "
                               f"its temperature limit in about {eta:.0f} s"))
        volts = np.where(ok, tel.voltage_v, np.nan)
        low = volts < self.vmin
        if np.any(low):
            out.append(Finding("undervoltage", self._act("undervoltage", "stop"),
                               tuple(int(i) for i in self.ids[low]),
                               f"input voltage {np.nanmin(volts[low]):.1f} V below the limit"))
        elif np.any(volts < self.vmin + lim.voltage_warn_margin_v):
            sel = volts < self.vmin + lim.voltage_warn_margin_v
            out.append(Finding("voltage_low", self._act("voltage_low", "warn"),
                               tuple(int(i) for i in self.ids[sel]),
                               f"input voltage {np.nanmin(volts[sel]):.1f} V near the limit"))
        frac = np.where(self.has_current, np.abs(tel.load) / self.stall_i, np.abs(tel.load))
        heavy = ok & (frac >= lim.load_warn_fraction)
        self.load_s = np.where(heavy, self.load_s + self.period, 0.0)
        if np.any(self.load_s >= lim.load_warn_s):
            sel = self.load_s >= lim.load_warn_s
            out.append(Finding("overload_risk", self._act("overload_risk", "warn"),
                               tuple(int(i) for i in self.ids[sel]),
                               f"load at the limit for {lim.load_warn_s:g} s"))
        self.last = tel
        return out


# ---------------------------------------------------------------------------------------
# The loop
# ---------------------------------------------------------------------------------------

def fill_commands(arrays: Sequence[NDArray[Any]], groups: Sequence[Any],
                  members: Sequence[NDArray[np.intp]], pulses: NDArray[np.int64],
                  regs: RegisterPlan, k: int | slice) -> None:
    """Write row ``k`` of ``regs`` (goal ``pulses`` per joint) into the per-group sync-write
    arrays (:meth:`hardware.client.StreamBus.command_arrays`); with ``k`` a slice, rows
    ``k`` into arrays of shape (rows, members) (``pulses`` then (rows, joints))."""
    for a, mem, g in zip(arrays, members, groups, strict=True):
        names = a.dtype.names or ()
        a["goal_position"] = pulses[..., mem]
        if g.layout.model.family is Family.AX:
            slope = regs.p_gain[k, mem]
            a["cw_slope"] = slope
            a["ccw_slope"] = slope
            a["cw_margin"] = regs.margin[k, mem]
            a["ccw_margin"] = regs.margin[k, mem]
            a["torque_limit"] = regs.effort[k, mem]
            a["moving_speed"] = 0
            continue
        a["p_gain"] = regs.p_gain[k, mem]
        a["d_gain"] = regs.d_gain[k, mem]
        if "effort" in names:
            a["effort"] = regs.effort[k, mem]
        if "torque_limit" in names:
            a["torque_limit"] = regs.effort[k, mem]
            a["i_gain"] = 0
            a["moving_speed"] = 0


def plan_packets(prepared: Prepared, stream: StreamBus
                 ) -> tuple[FloatArray | None, PacketTable | None]:
    """Every plan cycle's Sync Write bytes, built at once (the cycle then only sends them,
    unless the per-cycle step limit changes its set points): the set points clipped to the
    joint limits and the packets, or (None, None) off the wire path."""
    if any(io.wire is None for io in stream._io):
        return None, None
    hw = prepared.hw
    regs = prepared.registers
    sp = np.clip(regs.setpoint_rad, hw.skeleton.theta_low_rad, hw.skeleton.theta_high_rad)
    pulses = rad_to_pulses(sp, JointPulses.of([j.model for j in hw.joints]),
                           direction=hw.direction, zero_offset_rad=hw.zero_offset_rad)
    entries = [np.repeat(a[None, :], sp.shape[0], axis=0) for a in stream.command_arrays()]
    fill_commands(entries, stream.groups, [np.array(g.members) for g in stream.groups],
                  pulses, regs, slice(None))
    return sp, stream.build_packets(entries)


class _NotStarted(Exception):
    """A stop was requested before torque went on (Performer.run ends at once)."""


@dataclass
class PerformOptions:
    start_s: float = 0.0
    end_s: float | None = None
    loops: int = 1
    soft_start_s: float = 2.0
    soft_stop_s: float = 1.0
    soft_tension_fraction: float = 0.3
    soft_speed_rad_s: float = 0.6
    max_speed_factor: float = 1.5
    watchdog_s: float = 0.1
    #: read every servo's Bus Watchdog this often while torque is on (a trip reads -1)
    watchdog_check_s: float = 0.25
    #: a commanded-vs-measured gap this large (rad) on a joint that does not move asks for
    #: a watchdog check at once (a tripped servo stands still while the commands go on)
    trip_gap_rad: float = 0.15
    # past its wire time, how long a reply may come (None: the SDK's 34 ms; see Bus)
    reply_timeout_s: float | None = None
    keep_torque: bool = False
    limits: WatchLimits = field(default_factory=WatchLimits)
    setup: bool = True


@dataclass
class PerformResult:
    cycles: int
    plan_cycles: int
    missed_deadlines: int
    stopped: str | None
    findings: list[Finding]
    late_s: FloatArray
    cpu_s: FloatArray
    changes: list[str]

    @property
    def ok(self) -> bool:
        return self.stopped is None


class Performer:
    """Streams a :class:`Prepared` performance on a :class:`StreamBus` (see the module doc)."""

    def __init__(self, prepared: Prepared, stream: StreamBus, *,
                 options: PerformOptions | None = None, clock: Clock | None = None,
                 writer: TelemetryWriter | None = None, out: Out = print,
                 wall_clock: Callable[[], float] | None = None) -> None:
        self.p = prepared
        self.stream = stream
        self.opt = options or PerformOptions()
        self.clock: Clock = clock or MonotonicClock()
        self.writer = writer
        self.out = out
        hw = prepared.hw
        self.hw = hw
        self.n = hw.n
        self.period = 1.0 / prepared.rate_hz
        self.models = [j.model for j in hw.joints]
        self.pulse_units = JointPulses.of(self.models)
        self.dir = hw.direction
        self.zero = hw.zero_offset_rad
        self.lo = hw.skeleton.theta_low_rad
        self.hi = hw.skeleton.theta_high_rad
        self.max_step = np.array([m.motor.no_load_speed_rad_s for m in self.models]) \
            * self.opt.max_speed_factor * self.period
        self.arrays = stream.command_arrays()
        self._members = [np.array(g.members) for g in stream.groups]
        self._stop_reason: str | None = None
        self._stop_requested = False
        self.findings: list[Finding] = []
        self.last_cmd = np.zeros(self.n)
        self.last_meas = np.zeros(self.n)
        self.cycle = 0
        self.late: list[float] = []
        self.cpu: list[float] = []
        self.missed = 0
        self.row = np.zeros(1, dtype=writer.dtype) if writer is not None else None
        self._printed: set[tuple[str, tuple[int, ...]]] = set()
        self._pending: tuple[Any, ...] | None = None
        self.torque_on = False
        self._plan_sp, self._plan_packets = self._precompute()
        # per plan row: is the step from the row before within the per-cycle step limit?
        self._plan_step_ok: NDArray[np.bool_] | None = None
        if self._plan_sp is not None:
            ok = np.zeros(self._plan_sp.shape[0], dtype=bool)
            ok[1:] = np.all(np.abs(np.diff(self._plan_sp, axis=0)) <= self.max_step, axis=1)
            self._plan_step_ok = ok
        self._sent_plan_k = -2  # the plan row the last cycle sent as it is (-2: none)
        self._next_packet: bytes = b""
        self._next_packet_k = -1
        # the bus watchdog guard: the servos' watchdog runs on real time whatever the
        # loop's clock (a lockstep clock is virtual), so the host's silence is measured on
        # ``wall_clock`` (default time.monotonic)
        self._wall: Callable[[], float] = wall_clock or time.monotonic
        self._last_tx_wall: float | None = None
        self._wd_ids = stream.watchdog_ids if stream.bus.protocol == 2 else []
        self._wd_every = max(1, round(self.opt.watchdog_check_s * prepared.rate_hz))
        self._since_wd_check = 0
        self._wd_check_now = False
        self._gap_check_cycle = -(10 ** 9)
        self.watchdog_checks = 0

    def _precompute(self) -> tuple[FloatArray | None, PacketTable | None]:
        return plan_packets(self.p, self.stream)

    # ----- control -------------------------------------------------------------------
    def request_stop(self, reason: str = "stop requested") -> None:
        """Ask for a controlled stop (signal handlers call this)."""
        self._stop_requested = True
        if self._stop_reason is None:
            self._stop_reason = reason

    # ----- one cycle -----------------------------------------------------------------
    def _fill(self, sp_rad: FloatArray, regs: RegisterPlan, k: int) -> None:
        pulses = rad_to_pulses(sp_rad, self.pulse_units, direction=self.dir,
                               zero_offset_rad=self.zero)
        fill_commands(self.arrays, self.stream.groups, self._members, pulses, regs, k)

    def _step(self, sp_rad: FloatArray, plan_rad: FloatArray, regs: RegisterPlan, k: int,
              phase: int, plan_t: float, deadline: float) -> list[Finding]:
        """One cycle: commands out, the first read request out, then - while those bytes
        and the replies are on the wire - the previous cycle's checks and log record, then
        the telemetry in. Returns the findings of the previous cycle's telemetry (the
        streamer reacts one cycle later than it could, and gains the host's time back)."""
        self.clock.sleep_until(deadline)
        t0 = time.perf_counter()
        now = self.clock.now()
        late = max(0.0, now - deadline)
        tripped = self._watchdog_guard(plan_t) if self.torque_on and self._wd_ids else []
        # joint range, then the step limit (ufuncs: np.clip's own overhead is several
        # microseconds a call, and this is the cycle's critical path)
        on_plan = regs is self.p.registers and self._plan_packets is not None
        if (on_plan and self._sent_plan_k == k - 1 and self._plan_step_ok is not None
                and self._plan_sp is not None and self._plan_step_ok[k]):
            # the previous cycle sent plan row k - 1 unclipped and the plan's step to row
            # k is within the step limit (checked for the whole plan before it started):
            # the clips below would give row k as it is
            sp = self._plan_sp[k]
            assert self._plan_packets is not None
            packet = self._next_packet if self._next_packet_k == k else self._plan_packets[k]
            self.stream.send_packet(packet)
            self._sent_plan_k = k
        else:
            last = self.last_cmd
            sp = np.minimum(np.maximum(sp_rad, self.lo), self.hi)
            sp = np.minimum(np.maximum(sp, last - self.max_step), last + self.max_step)
            if (on_plan and self._plan_packets is not None and self._plan_sp is not None
                    and bool((sp == self._plan_sp[k]).all())):
                self.stream.send_packet(self._plan_packets[k])
                self._sent_plan_k = k
            else:
                self._fill(sp, regs, k)
                self.stream.send(self.arrays, begin_read=True)
                self._sent_plan_k = -2
        self.last_cmd = sp
        self._last_tx_wall = self._wall()
        if self._sent_plan_k == k and self._plan_packets is not None \
                and k + 1 < len(self._plan_packets):
            # the next plan cycle's bytes, fetched while this cycle is on the wire
            self._next_packet, self._next_packet_k = self._plan_packets[k + 1], k + 1
        findings = self._finish_pending(diagnose=False)
        # the telemetry is decoded in the next cycle's _finish_pending, while that cycle's
        # packets are on the wire
        raw = self.stream.finish_read_raw()
        lost = [self.watch.diagnose(f) for f in findings if f.kind == "comm_lost"]
        if lost:
            findings = [f for f in findings if f.kind != "comm_lost"] + lost
            self.findings = [f for f in self.findings if f.kind != "comm_lost"] + lost
            if ("comm_lost", lost[0].servo_ids) not in self._printed:
                self._printed.add(("comm_lost", lost[0].servo_ids))
                self.out(f"{lost[0].action}: comm_lost: {lost[0].message}")
                if self.writer is not None:
                    self.writer.event("comm_lost", action=lost[0].action,
                                      servo_ids=list(lost[0].servo_ids),
                                      message=lost[0].message, cycle=self.cycle)
        cpu = time.perf_counter() - t0
        self.late.append(late)
        self.cpu.append(cpu)
        self._pending = (raw, sp, plan_rad, regs.stiffness_nm_per_rad[k], regs.clamps[k],
                         phase, plan_t, now, late, cpu)
        return tripped + findings

    # ----- the bus watchdog ------------------------------------------------------------
    def _watchdog_guard(self, plan_t: float) -> list[Finding]:
        """Before a cycle's writes: has a servo's bus watchdog tripped? Its Bus Watchdog
        register is read every ``watchdog_check_s``, at once when the host was silent for
        more than half the watchdog time (a pause, a descheduled process, a slow disk),
        and when a joint that stands still is far from its command (what a tripped servo
        does). A trip is a ``watchdog_tripped`` stop; a silence longer than the watchdog
        that the servos survived is a ``deadline_gap`` warning."""
        wd_s = self.opt.watchdog_s
        if wd_s <= 0:
            return []
        gap = 0.0 if self._last_tx_wall is None else self._wall() - self._last_tx_wall
        self._since_wd_check += 1
        if not (self._wd_check_now or self._since_wd_check >= self._wd_every
                or gap > 0.5 * wd_s):
            return []
        self._wd_check_now = False
        self._since_wd_check = 0
        self.watchdog_checks += 1
        state = self.stream.watchdog_state()
        tripped = tuple(sid for sid, v in state.items() if v == -1)
        found: list[Finding] = []
        if tripped:
            silent = f"; the host sent nothing for {gap * 1e3:.0f} ms" if gap > wd_s else ""
            found.append(Finding(
                "watchdog_tripped", self.opt.limits.actions.get("watchdog_tripped", "stop"),
                tripped, f"bus watchdog tripped on {len(tripped)} servo(s) (Bus Watchdog "
                f"reads -1: they stopped where they were and refuse goals){silent}; "
                f"watchdog {wd_s * 1e3:.0f} ms"))
        elif gap > wd_s:
            found.append(Finding(
                "deadline_gap", self.opt.limits.actions.get("deadline_gap", "warn"), (),
                f"the host sent nothing for {gap * 1e3:.0f} ms, longer than the bus watchdog "
                f"({wd_s * 1e3:.0f} ms), but no servo tripped"))
        for f in found:
            self._announce(f, plan_t)
        self.findings += found
        return found

    def _announce(self, f: Finding, plan_t: float) -> None:
        key = (f.kind, f.servo_ids)
        if key in self._printed:
            return
        self._printed.add(key)
        self.out(f"{f.action}: {f.kind}: {f.message}")
        if self.writer is not None:
            self.writer.event(f.kind, action=f.action, servo_ids=list(f.servo_ids),
                              message=f.message, cycle=self.cycle, plan_t_s=plan_t)

    def _tripped(self) -> bool:
        return any(f.kind == "watchdog_tripped" for f in self.findings)

    def _recover_from_trip(self) -> bool:
        """After a trip the servos hold where they stopped and refuse goals: finish the
        pending cycle, read where they are, make that pose the command (the last command
        ran on without them: going back to it would be a jump), then write Bus Watchdog 0
        (which clears the trip and lets goals in again: the goals the servos hold are
        their own present positions, so nothing moves) and re-arm it for the soft stop.
        False (said why) when that failed: then no soft stop, torque off at once."""
        try:
            self._clear_trip()
        except HardwareError as exc:
            self.out(f"error: the tripped watchdog could not be cleared ({exc}); torque off "
                     "without a soft stop")
            if self.writer is not None:
                self.writer.event("watchdog_not_cleared", cycle=self.cycle, message=str(exc))
            return False
        return True

    def _clear_trip(self) -> None:
        self._finish_pending()
        tel = self.stream.read()
        meas = np.where(tel.ok, tel.position_rad, self.last_meas)
        self.last_meas = meas
        self.last_cmd = meas.copy()
        self._sent_plan_k = -2
        self.stream.arm_watchdog(self.opt.watchdog_s)
        self._last_tx_wall = self._wall()
        self._since_wd_check = 0
        after = self.stream.watchdog_state()
        still = sorted(sid for sid, v in after.items() if v == -1)
        if still:
            raise HardwareError(f"the bus watchdog of servos {still} could not be cleared")
        self.out("watchdog: cleared (Bus Watchdog 0, then re-armed); soft stop from the "
                 "measured pose")
        if self.writer is not None:
            self.writer.event("watchdog_cleared", cycle=self.cycle,
                              message="Bus Watchdog written 0 and re-armed; soft stop from "
                                      "the measured pose")

    def _finish_pending(self, *, diagnose: bool = True) -> list[Finding]:
        """Watch and log the last cycle's telemetry (see :meth:`_step`)."""
        if self._pending is None:
            return []
        raw, sp, plan_rad, stiffness, clamps, phase, plan_t, now, late, cpu = self._pending
        self._pending = None
        tel = self.stream.decode(raw)
        findings = self.watch.check(tel, diagnose=diagnose)
        meas = np.where(tel.ok, tel.position_rad, self.last_meas)
        self.last_meas = meas
        if self.torque_on and self._wd_ids and self.cycle - self._gap_check_cycle >= 10:
            # a tripped servo stands still wherever its commands go: ask for a check
            with np.errstate(invalid="ignore"):
                far = tel.ok & (np.abs(sp - meas) > self.opt.trip_gap_rad) & (
                    np.abs(tel.velocity_rad_s) < 0.05)
            if bool(far.any()):
                self._wd_check_now = True
                self._gap_check_cycle = self.cycle
        if self.writer is not None and self.row is not None:
            r = self.row
            r["t_s"] = now - self._t_start
            r["plan_t_s"] = plan_t
            r["cycle"] = self.cycle
            r["phase"] = phase
            r["late_s"] = late
            r["cpu_s"] = cpu
            r["plan_rad"] = plan_rad
            r["cmd_rad"] = sp
            r["meas_rad"] = meas
            r["meas_rad_s"] = np.nan_to_num(tel.velocity_rad_s)
            r["load"] = np.nan_to_num(tel.load)
            r["voltage_v"] = np.nan_to_num(tel.voltage_v)
            r["temperature_c"] = np.nan_to_num(tel.temperature_c)
            r["stiffness"] = stiffness
            r["hw_error"] = np.clip(tel.hw_error, 0, 255)
            r["clamps"] = clamps
            r["ok"] = tel.ok
            self.writer.write(r)
        self.cycle += 1
        for f in findings:
            if f.kind == "comm_lost" and not diagnose:
                continue  # reported by _report once the ping diagnosis is done
            key = (f.kind, f.servo_ids)
            if key not in self._printed:
                self._printed.add(key)
                self.out(f"{f.action}: {f.kind}: {f.message}")
                if self.writer is not None:
                    self.writer.event(f.kind, action=f.action, servo_ids=list(f.servo_ids),
                                      message=f.message, cycle=self.cycle, plan_t_s=plan_t)
        self.findings += findings
        return findings

    # ----- phases --------------------------------------------------------------------
    def _ramp_plan(self, q_from: FloatArray, q_to: FloatArray, t_from: FloatArray,
                   t_to: FloatArray, duration_s: float, damping: FloatArray,
                   tension_up: bool) -> tuple[FloatArray, RegisterPlan]:
        """Rows of a minimum-jerk move from ``q_from`` to ``q_to`` while the tension goes
        from ``t_from`` to ``t_to`` (ramped in the last or first third)."""
        n_s = max(round(duration_s / self.period), 1)
        s = (np.arange(1, n_s + 1) / n_s)[:, None]
        mj = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
        q = q_from + (q_to - q_from) * mj
        w = np.clip((s - 2 / 3) * 3, 0, 1) if tension_up else np.clip(s * 3, 0, 1)
        w = w * w * (3 - 2 * w)
        tens = t_from + (t_to - t_from) * w
        damp = damping * np.where(t_to > 0, tens / np.maximum(t_to, 1e-9), 1.0)
        if self._gravity is None:
            g = np.zeros_like(q)
        elif np.array_equal(q_from, q_to):
            # a hold (the soft stop): one pose, one inverse-dynamics call; this runs while
            # the bus watchdog is armed, so it must be quick
            g = np.broadcast_to(self._gravity.torque(q_from[None, :])[0], q.shape)
        else:
            g = self._gravity.torque(q)
        regs = map_to_registers(q, tens, damp, self.p.drives, self.lo, self.hi,
                                external_torque_nm=g)
        return q, regs

    def run(self) -> PerformResult:
        """Set up, soft start, plan, soft stop; torque off on every exception path."""
        st = self.stream
        p = self.p
        changes: list[str] = []
        stopped: str | None = None
        plan_cycles = 0
        self._gravity: GravityModel | None = GravityModel(self.hw)
        temp_limits, vlims = self._limits_from_servos()
        self.watch = Watch(self.hw, st, self.opt.limits, p.rate_hz, temp_limits, vlims)
        try:
            if self.opt.setup:
                st.check_servos()
                limits = [(float(a), float(b)) for a, b in zip(self.lo, self.hi, strict=True)]
                changes = st.setup(position_limits_rad=limits)
                for c in changes:
                    self.out(f"setup: {c}")
            report = st.bus.check_latency()
            self.out(report.advice())
            for w in p.warnings:
                self.out(f"warning: {w}")
            tel = st.read()
            if not np.all(tel.ok):
                raise HardwareError("cannot read the present pose of every servo before "
                                    "starting")
            q0 = tel.position_rad.copy()
            self.last_cmd = q0.copy()
            self.last_meas = q0.copy()
            i0 = round(self.opt.start_s * p.rate_hz)
            i_end = p.n_steps - 1 if self.opt.end_s is None else round(
                min(self.opt.end_s, p.times_s[-1]) * p.rate_hz)
            if not 0 <= i0 <= i_end:
                raise HardwareError(f"start {self.opt.start_s} s is outside the plan "
                                    f"(0..{p.times_s[i_end]:.2f} s)")
            # soft start: present pose -> plan pose at i0, low tension up to the plan's
            t_plan0 = p.tension[i0]
            t_soft = self.opt.soft_tension_fraction * t_plan0
            dq = float(np.max(np.abs(p.plan_rad[i0] - q0)))
            dur = max(self.opt.soft_start_s, 1.875 * dq / max(self.opt.soft_speed_rad_s, 1e-3))
            q_ss, regs_ss = self._ramp_plan(q0, p.plan_rad[i0], t_soft, t_plan0, dur,
                                            p.damping[i0], tension_up=True)
            if self._stop_requested:  # asked to stop before torque went on
                raise _NotStarted
            self._fill(q0, regs_ss, 0)  # goals = where it is, before torque on
            st.send(self.arrays)
            st.torque(True)
            self.torque_on = True
            st.arm_watchdog(self.opt.watchdog_s)
            self._last_tx_wall = self._wall()
            gc.freeze()  # the plan and models are permanent: no collector pauses for them
            self._t_start = self.clock.now()
            t = self._t_start
            for k in range(q_ss.shape[0]):
                t += self.period
                findings = self._step(regs_ss.setpoint_rad[k], q_ss[k], regs_ss, k,
                                      PHASE_SOFT_START, p.times_s[i0], t)
                stopped = self._stop_if_needed(findings)
                if stopped:
                    break
            hold_since: float | None = None
            loop_i = 0
            k = i0
            while stopped is None and loop_i < self.opt.loops:
                t += self.period
                now = self.clock.now()
                if now > t + self.period:  # late by more than a period: keep plan time
                    skip = int((now - t) / self.period)
                    self.missed += skip
                    t += skip * self.period
                    k += skip
                if k > i_end:
                    loop_i += 1
                    k = i0 + (k - i_end - 1)
                    if loop_i >= self.opt.loops:
                        break
                phase = PHASE_PLAN if hold_since is None else PHASE_HOLD
                findings = self._step(p.registers.setpoint_rad[k], p.plan_rad[k], p.registers,
                                      k, phase, float(p.times_s[k]), t)
                plan_cycles += 1
                stopped = self._stop_if_needed(findings)
                if stopped:
                    break
                holding = any(f.action == "hold" for f in findings)
                if holding and hold_since is None:
                    hold_since = self.clock.now()
                    self.out("hold: the plan's time is frozen until the condition clears")
                elif not holding and hold_since is not None:
                    hold_since = None
                    self.out("hold released: resuming the plan")
                if hold_since is not None:
                    if self.clock.now() - hold_since > self.opt.limits.hold_timeout_s:
                        stopped = "hold timed out"
                        break
                    continue  # the plan's time does not advance while holding
                k += 1
            if not self._tripped() or self._recover_from_trip():
                self._soft_stop(t)
            self._finish_pending()
            if not self.opt.keep_torque or stopped is not None:
                st.disarm_watchdog()
                failed = st.bus.torque_off_best_effort(st.ids)
                self.torque_on = False
                if failed:
                    self.out(f"error: torque off not confirmed by IDs {failed}")
        except _NotStarted:
            stopped = self._stop_reason
            self.out(f"stopped before torque on: {stopped}")
        finally:
            if self.torque_on and (not self.opt.keep_torque or stopped is not None
                                   or self._stop_reason is not None):
                failed = st.bus.torque_off_best_effort(st.ids)
                with_watchdog = [m for m in self.models if m.family is Family.X]
                if with_watchdog:
                    st.disarm_watchdog()
                self.torque_on = False
                if failed:
                    self.out(f"error: torque off failed for IDs {failed}")
            if self._pending is not None:
                self._finish_pending()
            if self.writer is not None:
                self.writer.flush()
        stopped = stopped or (self._stop_reason if self._stop_requested else None)
        return PerformResult(cycles=self.cycle, plan_cycles=plan_cycles,
                             missed_deadlines=self.missed, stopped=stopped,
                             findings=self.findings, late_s=np.array(self.late),
                             cpu_s=np.array(self.cpu), changes=changes)

    def _stop_if_needed(self, findings: Sequence[Finding] = ()) -> str | None:
        for f in findings:
            if f.action == "stop":
                self._stop_reason = f"{f.kind}: {f.message}"
                return self._stop_reason
        if self._stop_requested:
            return self._stop_reason or "stop requested"
        return None

    def _soft_stop(self, t: float) -> None:
        """Hold the last command while the tension ramps down. A watchdog trip found on
        the way (the host stalled again) is cleared once and the ramp restarts from the
        measured pose; a second one leaves it to the torque off."""
        tens = self.p.tension[min(max(self.cycle - 1, 0), self.p.n_steps - 1)]
        for attempt in range(2):
            q = self.last_cmd.copy()
            q_rows, regs = self._ramp_plan(q, q, tens, self.opt.soft_tension_fraction * tens,
                                           self.opt.soft_stop_s, self.p.damping[0],
                                           tension_up=False)
            tripped = False
            for k in range(q_rows.shape[0]):
                t += self.period
                found = self._step(regs.setpoint_rad[k], q_rows[k], regs, k,
                                   PHASE_SOFT_STOP, float("nan"), t)
                if any(f.kind == "watchdog_tripped" for f in found):
                    tripped = True
                    break
            if not tripped:
                return
            if attempt > 0 or not self._recover_from_trip():
                return

    def _limits_from_servos(self) -> tuple[list[float], list[tuple[float, float]]]:
        """Temperature and voltage limits as the servos hold them (their EEPROM)."""
        temps, volts = [], []
        for sid, m in zip(self.stream.ids, self.models, strict=True):
            try:
                temps.append(float(self.stream.bus.read(sid, Reg.TEMPERATURE_LIMIT)))
                volts.append((0.1 * self.stream.bus.read(sid, Reg.MIN_VOLTAGE_LIMIT),
                              0.1 * self.stream.bus.read(sid, Reg.MAX_VOLTAGE_LIMIT)))
            except HardwareError:
                temps.append(float(m[Reg.TEMPERATURE_LIMIT].default or 70))
                volts.append((0.1 * (m[Reg.MIN_VOLTAGE_LIMIT].default or 0),
                              0.1 * (m[Reg.MAX_VOLTAGE_LIMIT].default or 255)))
        return temps, volts


def perform(brep: BRep, hw: RobotHardware, port: str, *, baud_bps: int | None = None,
            rate_hz: float | None = None, options: PerformOptions | None = None,
            clock: Clock | None = None, telemetry: Path | None = None, force: bool = False,
            calibration: Path | None = None, out: Out = print,
            on_performer: Callable[[Performer], None] | None = None,
            validation_dir: Path | None = None, guardian: bool | None = None
            ) -> PerformResult:
    """Check the validation record, prepare, connect and perform (see the module doc).

    ``guardian``: run :class:`hardware.guardian.Guardian` (torque off by broadcast if this
    process dies, ``kill -9`` included); None: where a servo has no bus watchdog (the
    Protocol 1 models)."""
    from hardware.client import Bus
    from hardware.guardian import guarded

    out(check_validation(brep, hw, force=force, directory=validation_dir))
    prepared = prepare(brep, hw, rate_hz=rate_hz, calibration=load_calibration(calibration))
    bus = Bus(port, protocol=hw.bus.protocol, baud_bps=baud_bps or hw.bus.baud_bps,
              reply_timeout_s=options.reply_timeout_s if options is not None else None).open()
    writer = None
    if guardian is None:
        guardian = any(j.model.family is not Family.X for j in hw.joints)
    try:
        guard = guarded(port, protocol=hw.bus.protocol, needed=guardian)
        guard.__enter__()
    except BaseException:
        bus.close()
        raise
    try:
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids, direction=hw.direction,
                           zero_offset_rad=hw.zero_offset_rad)
        if telemetry is not None:
            writer = TelemetryWriter(telemetry, robot=hw.robot, joints=hw.skeleton.dof_names,
                                     ids=hw.ids, rate_hz=prepared.rate_hz,
                                     plan_hash=prepared.plan_hash)
        performer = Performer(prepared, stream, options=options, clock=clock, writer=writer,
                              out=out)
        if on_performer is not None:
            on_performer(performer)
        result = performer.run()
    finally:
        try:
            if writer is not None:
                writer.close()
            bus.close()
        finally:
            guard.__exit__(None, None, None)
    return result


def summarize(result: PerformResult, rate_hz: float) -> dict[str, Any]:
    late = result.late_s
    return {"cycles": result.cycles, "plan_cycles": result.plan_cycles,
            "missed_deadlines": result.missed_deadlines, "stopped": result.stopped,
            "rate_hz": rate_hz,
            "late_ms_p99": float(np.percentile(late, 99) * 1e3) if late.size else 0.0,
            "cpu_ms_mean": float(np.mean(result.cpu_s) * 1e3) if result.cpu_s.size else 0.0,
            "findings": sorted({f.kind for f in result.findings})}


__all__ = [
    "Clock",
    "Finding",
    "GravityModel",
    "MonotonicClock",
    "PerformOptions",
    "PerformResult",
    "Performer",
    "Prepared",
    "SteppedClock",
    "Watch",
    "WatchLimits",
    "check_validation",
    "fill_commands",
    "load_calibration",
    "perform",
    "plan_packets",
    "prepare",
    "summarize",
]
