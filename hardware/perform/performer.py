"""The Performer: a prepared plan streamed on a fixed-rate loop with soft start and stop,
command limits, the watch and the bus watchdog (thesis 7.5's control step on servos;
docs/hardware.md, "Performing")."""

from __future__ import annotations

import gc
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray
from aer_robot.hardware.dynamixel.control_table import Family, Reg
from aer_robot.hardware.dynamixel.layout import PacketTable
from aer_robot.hardware.dynamixel.units import JointPulses, rad_to_pulses
from aer_robot.hardware.errors import HardwareError
from aer_robot.hardware.mapping import RegisterPlan, map_to_registers
from aer_robot.hardware.perform.clocks import Clock, MonotonicClock
from aer_robot.hardware.perform.packets import fill_commands, plan_packets
from aer_robot.hardware.perform.prepare import GravityModel, Prepared
from aer_robot.hardware.perform.summary import PerformResult
from aer_robot.hardware.perform.watch import Finding, Watch, WatchLimits
from aer_robot.hardware.stream_bus import StreamBus
from aer_robot.hardware.telemetry import (
    PHASE_HOLD,
    PHASE_PLAN,
    PHASE_SOFT_START,
    PHASE_SOFT_STOP,
    TelemetryWriter,
)

Out = Callable[[str], None]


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



class Performer:
    """Streams a :class:`Prepared` performance on a :class:`StreamBus` (see the module doc)."""

    def __init__(self, prepared: Prepared, stream: StreamBus, *,
                 options: PerformOptions | None = None, clock: Clock | None = None,
                 writer: TelemetryWriter | None = None, out: Out = print,
                 wall_clock: Callable[[], float] | None = None) -> None:
        self.prepared = prepared
        self.stream = stream
        self.options = options or PerformOptions()
        self.clock: Clock = clock or MonotonicClock()
        self.writer = writer
        self.out = out
        hw = prepared.hw
        self.hw = hw
        self.n = hw.n
        self.period = 1.0 / prepared.rate_hz
        self.models = [j.model for j in hw.joints]
        self.pulse_units = JointPulses.of(self.models)
        self.direction = hw.direction
        self.zero_offset_rad = hw.zero_offset_rad
        self.theta_low_rad = hw.skeleton.theta_low_rad
        self.theta_high_rad = hw.skeleton.theta_high_rad
        self.max_step = np.array([m.motor.no_load_speed_rad_s for m in self.models]) \
            * self.options.max_speed_factor * self.period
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
        self._wd_every = max(1, round(self.options.watchdog_check_s * prepared.rate_hz))
        self._since_wd_check = 0
        self._wd_check_now = False
        self._gap_check_cycle = -(10 ** 9)
        self.watchdog_checks = 0
        #: called once with (clock time, plan time) of the first plan cycle's send, before
        #: it goes out (the audio player starts its sound there: hardware/audio_player.py)
        self.on_plan_start: Callable[[float, float], None] | None = None

    def _precompute(self) -> tuple[FloatArray | None, PacketTable | None]:
        return plan_packets(self.prepared, self.stream)

    # ----- control -------------------------------------------------------------------
    def request_stop(self, reason: str = "stop requested") -> None:
        """Ask for a controlled stop (signal handlers call this)."""
        self._stop_requested = True
        if self._stop_reason is None:
            self._stop_reason = reason

    # ----- one cycle -----------------------------------------------------------------
    def _fill(self, sp_rad: FloatArray, regs: RegisterPlan, k: int) -> None:
        pulses = rad_to_pulses(sp_rad, self.pulse_units, direction=self.direction,
                               zero_offset_rad=self.zero_offset_rad)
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
        on_plan = regs is self.prepared.registers and self._plan_packets is not None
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
            sp = np.minimum(np.maximum(sp_rad, self.theta_low_rad), self.theta_high_rad)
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
        if lost and self.stream.watchdog_s > 0:
            self._last_tx_wall = self._wall()  # the diagnosis ended re-sending the goals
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
        wd_s = self.options.watchdog_s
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
                "watchdog_tripped", self.options.limits.actions.get("watchdog_tripped", "stop"),
                tripped, f"bus watchdog tripped on {len(tripped)} servo(s) (Bus Watchdog "
                f"reads -1: they stopped where they were and refuse goals){silent}; "
                f"watchdog {wd_s * 1e3:.0f} ms"))
        elif gap > wd_s:
            found.append(Finding(
                "deadline_gap", self.options.limits.actions.get("deadline_gap", "warn"), (),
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
        self.stream.arm_watchdog(self.options.watchdog_s)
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
                far = tel.ok & (np.abs(sp - meas) > self.options.trip_gap_rad) & (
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
        regs = map_to_registers(q, tens, damp, self.prepared.drives, self.theta_low_rad,
                                self.theta_high_rad,
                                external_torque_nm=g)
        return q, regs

    def run(self) -> PerformResult:
        """Set up, soft start, plan, soft stop; torque off on every exception path."""
        st = self.stream
        prepared = self.prepared
        changes: list[str] = []
        stopped: str | None = None
        plan_cycles = 0
        self._gravity: GravityModel | None = GravityModel(self.hw)
        temp_limits, vlims = self._limits_from_servos()
        self.watch = Watch(self.hw, st, self.options.limits, prepared.rate_hz, temp_limits, vlims)
        try:
            if self.options.setup:
                st.check_servos()
                limits = [(float(a), float(b)) for a, b in zip(self.theta_low_rad,
                                                               self.theta_high_rad,
                                                               strict=True)]
                changes = st.setup(position_limits_rad=limits)
                for c in changes:
                    self.out(f"setup: {c}")
            report = st.bus.check_latency()
            self.out(report.advice())
            for w in prepared.warnings:
                self.out(f"warning: {w}")
            tel = st.read()
            if not np.all(tel.ok):
                raise HardwareError("cannot read the present pose of every servo before "
                                    "starting")
            q0 = tel.position_rad.copy()
            self.last_cmd = q0.copy()
            self.last_meas = q0.copy()
            i0 = round(self.options.start_s * prepared.rate_hz)
            i_end = prepared.n_steps - 1 if self.options.end_s is None else round(
                min(self.options.end_s, prepared.times_s[-1]) * prepared.rate_hz)
            if not 0 <= i0 <= i_end:
                raise HardwareError(f"start {self.options.start_s} s is outside the plan "
                                    f"(0..{prepared.times_s[i_end]:.2f} s)")
            # soft start: present pose -> plan pose at i0, low tension up to the plan's
            t_plan0 = prepared.tension[i0]
            t_soft = self.options.soft_tension_fraction * t_plan0
            dq = float(np.max(np.abs(prepared.plan_rad[i0] - q0)))
            dur = max(self.options.soft_start_s,
                      1.875 * dq / max(self.options.soft_speed_rad_s, 1e-3))
            q_ss, regs_ss = self._ramp_plan(q0, prepared.plan_rad[i0], t_soft, t_plan0, dur,
                                            prepared.damping[i0], tension_up=True)
            if self._stop_requested:  # asked to stop before torque went on
                raise _NotStarted
            self._fill(q0, regs_ss, 0)  # goals = where it is, before torque on
            st.send(self.arrays)
            st.torque(True)
            self.torque_on = True
            st.arm_watchdog(self.options.watchdog_s)
            self._last_tx_wall = self._wall()
            gc.freeze()  # the plan and models are permanent: no collector pauses for them
            self._t_start = self.clock.now()
            t = self._t_start
            for k in range(q_ss.shape[0]):
                t += self.period
                findings = self._step(regs_ss.setpoint_rad[k], q_ss[k], regs_ss, k,
                                      PHASE_SOFT_START, prepared.times_s[i0], t)
                stopped = self._stop_if_needed(findings)
                if stopped:
                    break
            hold_since: float | None = None
            loop_i = 0
            k = i0
            if stopped is None and self.on_plan_start is not None:
                self.on_plan_start(t + self.period, float(prepared.times_s[k]))
            while stopped is None and loop_i < self.options.loops:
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
                    if loop_i >= self.options.loops:
                        break
                phase = PHASE_PLAN if hold_since is None else PHASE_HOLD
                findings = self._step(prepared.registers.setpoint_rad[k], prepared.plan_rad[k],
                                      prepared.registers,
                                      k, phase, float(prepared.times_s[k]), t)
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
                    if self.clock.now() - hold_since > self.options.limits.hold_timeout_s:
                        stopped = "hold timed out"
                        break
                    continue  # the plan's time does not advance while holding
                k += 1
            if not self._tripped() or self._recover_from_trip():
                self._soft_stop(t)
            self._finish_pending()
            if not self.options.keep_torque or stopped is not None:
                st.disarm_watchdog()
                failed = st.bus.torque_off_best_effort(st.ids)
                self.torque_on = False
                if failed:
                    self.out(f"error: torque off not confirmed by IDs {failed}")
        except _NotStarted:
            stopped = self._stop_reason
            self.out(f"stopped before torque on: {stopped}")
        finally:
            if self.torque_on and (not self.options.keep_torque or stopped is not None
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
        tens = self.prepared.tension[min(max(self.cycle - 1, 0), self.prepared.n_steps - 1)]
        for attempt in range(2):
            q = self.last_cmd.copy()
            q_rows, regs = self._ramp_plan(q, q, tens, self.options.soft_tension_fraction * tens,
                                           self.options.soft_stop_s, self.prepared.damping[0],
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


__all__ = ["Out", "PerformOptions", "Performer"]
