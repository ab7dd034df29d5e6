"""A live output on the servo bus: ``aer live --port P`` (thesis 7.5's control step, live).

Implements ``aer_robot.live.session.Output`` on the streamer of :mod:`aer_robot.hardware.perform`,
with ``aer perform``'s safety and nothing re-implemented: **start** connects, sets the servos
up, soft-starts to the first command with the watchdog armed; **push** clips, maps
(:func:`aer_robot.hardware.mapping.map_to_registers`) and runs the Performer's cycle, paced on
the output's clock (late rows skipped); **stop** (idempotent, also on any exception) soft-stops,
then torque off and the watchdog disarmed whatever failed before. Watchdog trips stop the
stream as ``aer perform`` does. Pass :attr:`BusOutput.clock` to the session. docs/hardware.md,
"Live output" and "hardware/live_output.py".
"""

from __future__ import annotations

import contextlib
import math
import termios
from pathlib import Path

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.errors import AerError
from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel.errors import DeviceError
from aer_robot.hardware.dynamixel.layout import servo_layout
from aer_robot.hardware.errors import HardwareError
from aer_robot.hardware.mapping import RegisterPlan, drives_for, map_to_registers
from aer_robot.hardware.perform import (
    Clock,
    Finding,
    GravityModel,
    MonotonicClock,
    Performer,
    PerformOptions,
    Prepared,
    Watch,
)
from aer_robot.hardware.perform.performer import Out
from aer_robot.hardware.robot import RobotHardware, load_robot_hardware
from aer_robot.hardware.stiffness import load_calibration
from aer_robot.hardware.stream_bus import StreamBus
from aer_robot.hardware.telemetry import PHASE_HOLD, PHASE_PLAN, PHASE_SOFT_START, TelemetryWriter
from aer_robot.hardware.telemetry_decode import Telemetry
from aer_robot.live.session import CommandBlock, Measured
from aer_robot.robot_config import RobotConfig

#: what a step of the shutdown may raise and the shutdown outlives: the project's errors
#: (the bus's CommError, ServoError, ... under HardwareError), the device layer's (a packet
#: that cannot be decoded), the port's or a file's OSError, and termios.error, which the
#: SDK's port calls (pyserial's flush) raise when the device went away (EIO)
_SHUTDOWN_ERRORS = (AerError, DeviceError, OSError, termios.error)
#: what a telemetry file's flush or close may raise (ValueError: already closed)
_FILE_ERRORS = (OSError, ValueError)



class StreamStopped(HardwareError):
    """The watch stopped the stream (overheating, undervoltage, torque lost, the bus lost,
    a hold that timed out): the servos went through the soft stop and torque is off."""


class SessionClock:
    """The live session's clock on the output's time: zero at the end of the soft start
    (reads 0 before); ``sleep_until`` sleeps on the output's clock."""

    def __init__(self, inner: Clock) -> None:
        self.inner = inner
        self.origin: float | None = None

    def now(self) -> float:
        return 0.0 if self.origin is None else self.inner.now() - self.origin

    def sleep_until(self, t_s: float) -> None:
        if self.origin is not None:
            self.inner.sleep_until(self.origin + t_s)


class _LivePerformer(Performer):
    """The Performer's set-up, soft start, cycle and soft stop, driven row by row."""

    t: float = 0.0  # the deadline of the last cycle sent (output clock)

    def begin(self, gravity: GravityModel | None) -> str | None:
        """What :meth:`Performer.run` does before the plan: set-up, the present pose, the
        soft start to the first command (``self.prepared``'s only row). Returns a stop reason if
        the watch stopped the soft start."""
        st, prepared = self.stream, self.prepared
        self._gravity = gravity
        temp_limits, vlims = self._limits_from_servos()
        self.watch = Watch(self.hw, st, self.options.limits, prepared.rate_hz, temp_limits, vlims)
        if self.options.setup:
            st.check_servos()
            limits = [(float(a), float(b)) for a, b in zip(self.theta_low_rad,
                                                           self.theta_high_rad, strict=True)]
            for c in st.setup(position_limits_rad=limits):
                self.out(f"setup: {c}")
        self.out(st.bus.check_latency().advice())
        tel = st.read()
        if not np.all(tel.ok):
            raise HardwareError("cannot read the present pose of every servo before starting")
        q0 = tel.position_rad.copy()
        self.last_cmd = q0.copy()
        self.last_meas = q0.copy()
        t_plan0 = prepared.tension[0]
        dq = float(np.max(np.abs(prepared.plan_rad[0] - q0)))
        dur = max(self.options.soft_start_s,
                  1.875 * dq / max(self.options.soft_speed_rad_s, 1e-3))
        q_ss, regs_ss = self._ramp_plan(q0, prepared.plan_rad[0],
                                        self.options.soft_tension_fraction * t_plan0, t_plan0,
                                        dur, prepared.damping[0], tension_up=True)
        if self._stop_requested:  # asked to stop (a signal) before torque went on
            return self._stop_reason or "stop requested"
        self._fill(q0, regs_ss, 0)  # goals = where it is, before torque on
        st.send(self.arrays)
        self.torque_on = True  # from here on, every exit path switches it off
        st.torque(True)
        st.arm_watchdog(self.options.watchdog_s)
        self._t_start = self.clock.now()
        self.t = self._t_start
        for k in range(q_ss.shape[0]):
            self.t += self.period
            found = self._step(regs_ss.setpoint_rad[k], q_ss[k], regs_ss, k, PHASE_SOFT_START,
                               0.0, self.t)
            stopped = self._stop_if_needed(found)
            if stopped:
                return stopped
        return None

    def latest(self) -> Telemetry | None:
        """The telemetry of the last cycle (read, not yet watched)."""
        if self._pending is not None:
            return self.stream.decode(self._pending[0])  # decoded on demand (Performer)
        return self.watch.last if hasattr(self, "watch") else None

    def end(self, *, soft: bool) -> list[str]:
        """The soft stop (if ``soft`` and torque is on), then - whatever happens - the
        watchdog disarmed and torque off. Returns the errors met on the way."""
        errors: list[str] = []
        try:
            if soft and self.torque_on:
                # after a bus watchdog trip: cleared first, the soft stop from the measured
                # pose (Performer.run does the same); if it cannot be cleared, torque off
                if not self._tripped() or self._recover_from_trip():
                    self._soft_stop(max(self.t, self.clock.now()))
                self._finish_pending()
        except _SHUTDOWN_ERRORS as exc:  # the bus may be what failed: torque off regardless
            errors.append(f"soft stop failed: {exc!r}")
        finally:
            if self.torque_on:  # torque off first, then the watchdog (as Performer.run)
                failed = self.stream.bus.torque_off_best_effort(self.stream.ids)
                self.torque_on = False
                if failed:
                    errors.append(f"torque off not confirmed by IDs {failed}")
            try:
                self.stream.disarm_watchdog()
            except _SHUTDOWN_ERRORS as exc:
                errors.append(f"watchdog not disarmed: {exc!r}")
            if self._pending is not None:
                try:
                    self._finish_pending()
                except _SHUTDOWN_ERRORS as exc:
                    errors.append(f"last telemetry not logged: {exc!r}")
            if self.writer is not None:
                with contextlib.suppress(*_FILE_ERRORS):
                    self.writer.flush()
        return errors


class BusOutput:
    """The servo bus as a live output (see the module docstring).

    ``robot``: a robot name, config TOML or :class:`RobotHardware`; ``port``: the serial
    device (or the emulator's pty); ``baud_bps`` and ``rate_hz`` default to the config's
    ``[bus]``; ``options``: the Performer's soft start/stop, speed factor, watchdog and
    watch limits (``start_s``, ``end_s``, ``loops`` and ``keep_torque`` do not apply);
    ``clock``: the output's clock (:class:`aer_robot.hardware.perform.MonotonicClock`; a
    :class:`aer_robot.hardware.perform.SteppedClock` in lockstep with an emulated bus);
    ``calibration``: an ``aer calibrate`` file; ``telemetry``: an append-only log."""

    def __init__(self, robot: RobotConfig | str | Path | RobotHardware, port: str, *,
                 baud_bps: int | None = None, rate_hz: float | None = None,
                 options: PerformOptions | None = None, clock: Clock | None = None,
                 calibration: Path | None = None, gravity: bool = True,
                 telemetry: Path | None = None, out: Out = print) -> None:
        self.hw = robot if isinstance(robot, RobotHardware) else load_robot_hardware(robot)
        self.port = port
        self.baud = int(baud_bps or self.hw.bus.baud_bps)
        self.rate = float(rate_hz or self.hw.bus.control_rate_hz)
        if not (math.isfinite(self.rate) and self.rate > 0):
            raise HardwareError(f"control rate must be > 0 Hz, got {self.rate}")
        self.period = 1.0 / self.rate
        self.options = options or PerformOptions()
        self.inner_clock: Clock = clock or MonotonicClock()
        self.clock = SessionClock(self.inner_clock)
        self.calibration = load_calibration(calibration)
        self.gravity = gravity
        self.telemetry_path = telemetry
        self.out = out
        sk = self.hw.skeleton
        self.lower = np.asarray(sk.lower_rad, dtype=np.float64)
        self.upper = np.asarray(sk.upper_rad, dtype=np.float64)
        layouts = [servo_layout(j.model) for j in self.hw.joints]
        self.drives = drives_for([j.model for j in self.hw.joints], layouts, self.hw.direction,
                                 self.hw.zero_offset_rad, calibration=self.calibration,
                                 names=[j.name for j in self.hw.joints])
        self.performer: _LivePerformer | None = None
        self.bus: Bus | None = None
        self.writer: TelemetryWriter | None = None
        self._g: GravityModel | None = None
        self.started = False
        self.stopped = False
        self.stop_reason: str | None = None
        self.errors: list[str] = []
        self.clipped: set[str] = set()
        self.skipped = 0
        self.steps = 0
        #: IDs of the servos whose bus watchdog tripped (see the module docstring)
        self.watchdog_tripped: list[int] = []
        self._stop_request: str | None = None
        self._t_ss_end = 0.0
        self._hold_since: float | None = None
        self._held: tuple[FloatArray, FloatArray, RegisterPlan, int] | None = None
        self._meas: Measured | None = None

    # ----- mapping ----------------------------------------------------------------------
    def _registers(self, q: FloatArray, tension: FloatArray, damping: FloatArray
                   ) -> tuple[FloatArray, RegisterPlan]:
        """Rows (n, n_joints) -> (clipped angles, registers), as :func:`prepare` does."""
        n = self.hw.n
        q = np.array(np.atleast_2d(q)[:, :n], dtype=np.float64)
        if q.shape[1] != n:
            raise HardwareError(f"commands for {q.shape[1]} joints, the bus has {n}")
        bad = (q < self.lower) | (q > self.upper) | ~np.isfinite(q)
        if np.any(bad):
            names = {self.hw.skeleton.dof_names[j] for j in np.nonzero(bad)[1]}
            new = sorted(names - self.clipped)
            if new:
                self.out(f"warning: commanded angles outside the joint limits were clipped: "
                         f"{new}")
                self.clipped |= names
            q = np.clip(np.nan_to_num(q, nan=0.0), self.lower, self.upper)
        t = np.atleast_2d(np.asarray(tension, dtype=np.float64))
        d = np.atleast_2d(np.asarray(damping, dtype=np.float64))
        g = self._g.torque(q) if self._g is not None else np.zeros_like(q)
        sk = self.hw.skeleton
        regs = map_to_registers(q, t, d, self.drives, sk.theta_low_rad, sk.theta_high_rad,
                                external_torque_nm=g)
        return q, regs

    # ----- Output protocol ----------------------------------------------------------------
    def start(self, first: CommandBlock) -> None:
        if self.started:
            raise HardwareError("BusOutput.start called twice")
        self.started = True
        hw = self.hw
        self._g = GravityModel(hw) if self.gravity else None
        if self._g is not None and not self._g.ok:
            self._g = None
        q, regs = self._registers(first.q_rad[:1], first.tension[:1], first.damping[:1])
        prepared = Prepared(hw=hw, rate_hz=self.rate, times_s=np.zeros(1), plan_rad=q,
                            tension=np.array(first.tension[:1], dtype=np.float64),
                            damping=np.array(first.damping[:1], dtype=np.float64),
                            external_torque_nm=np.zeros_like(q), registers=regs,
                            drives=self.drives, plan_hash="live")
        self.bus = Bus(self.port, protocol=hw.bus.protocol, baud_bps=self.baud,
                       reply_timeout_s=self.options.reply_timeout_s).open()
        try:
            stream = StreamBus(self.bus, [j.model for j in hw.joints], hw.ids,
                               direction=hw.direction, zero_offset_rad=hw.zero_offset_rad)
            if self.telemetry_path is not None:
                self.writer = TelemetryWriter(self.telemetry_path, robot=hw.robot,
                                              joints=hw.skeleton.dof_names, ids=hw.ids,
                                              rate_hz=self.rate, plan_hash="live")
            self.performer = _LivePerformer(prepared, stream, options=self.options,
                                            clock=self.inner_clock, writer=self.writer,
                                            out=self.out)
            if self._stop_request is not None:
                self.performer.request_stop(self._stop_request)
            stopped = self.performer.begin(self._g)
            self._t_ss_end = self.performer.t
            self.clock.origin = self._t_ss_end
            self._held = (regs.setpoint_rad[0], q[0], regs, 0)
            self._update_measured(0)
            if stopped:
                self._stop_now(stopped)
        except BaseException as exc:
            if not isinstance(exc, StreamStopped):
                self._abort(exc)
            raise

    def push(self, block: CommandBlock) -> None:
        if self.stopped or self.performer is None:
            return
        try:
            self._push(block)
        except BaseException as exc:
            if not isinstance(exc, StreamStopped):
                self._abort(exc)
            raise

    def measured(self) -> Measured | None:
        return self._meas

    def request_stop(self, reason: str) -> None:
        """Cut the soft start short (a signal while :meth:`start` runs): it leaves at its
        next row through the soft stop. Only sets flags (safe from a signal handler)."""
        if self._stop_request is None:
            self._stop_request = reason
        if self.performer is not None:
            self.performer.request_stop(reason)

    def check_watchdogs(self) -> list[int]:
        """Read every X servo's Bus Watchdog (between cycles); the IDs that read -1
        (tripped) and were not known yet are added to :attr:`watchdog_tripped` (and to the
        Performer's findings, so its soft stop clears the trip first) and returned."""
        perf = self.performer
        if perf is None or not perf.torque_on:
            return []
        state = perf.stream.watchdog_state()
        new = [int(sid) for sid, v in state.items()
               if v == -1 and sid not in self.watchdog_tripped]
        if new:
            self.watchdog_tripped += new
            f = Finding("watchdog_tripped", "stop", tuple(new),
                        f"bus watchdog tripped on IDs {new} (found at the end of the stream: "
                        "those servos stopped following)")
            perf.findings.append(f)
            perf._announce(f, math.nan)
        return new

    def stop(self) -> None:
        if self.stopped:
            return
        self.stopped = True
        try:
            if self.performer is not None:
                if self.performer.torque_on:
                    try:  # before the soft stop, which disarms the watchdog at its end
                        self.performer._finish_pending()
                        self.check_watchdogs()
                    except _SHUTDOWN_ERRORS as exc:  # the bus may be what failed
                        self.errors.append(f"watchdog check failed: {exc!r}")
                self.errors += self.performer.end(soft=True)
                for e in self.errors:
                    self.out(f"error: {e}")
        finally:
            self._close()

    # ----- internals ----------------------------------------------------------------------
    def _push(self, block: CommandBlock) -> None:
        perf = self.performer
        assert perf is not None
        q, regs = self._registers(block.q_rad, block.tension, block.damping)
        # the soft stop holds the last commanded tension
        for i in range(block.n):
            step = block.step0 + i
            deadline = self._t_ss_end + step * self.period
            if i < block.n - 1 and perf.clock.now() > deadline + self.period:
                self.skipped += 1  # late by more than a period: keep the session's time
                continue
            holding = self._hold_since is not None
            if holding and self._held is not None:
                sp, plan_rad, r, k = self._held
                phase = PHASE_HOLD
            else:
                sp, plan_rad, r, k = regs.setpoint_rad[i], q[i], regs, i
                phase = PHASE_PLAN
                perf.prepared.tension[0] = block.tension[i]
                perf.prepared.damping[0] = block.damping[i]
            perf.t = deadline
            found = perf._step(sp, plan_rad, r, k, phase, float(block.times_s[i]), deadline)
            if phase == PHASE_PLAN:
                self._held = (perf.last_cmd.copy(), plan_rad, r, k)
            self.steps += 1
            self._update_measured(step)
            self._watch(found)

    def _watch(self, found: list[Finding]) -> None:
        perf = self.performer
        assert perf is not None
        for f in found:  # the streamer's own watch may find trips too
            if f.kind == "watchdog_tripped":
                self.watchdog_tripped += [i for i in f.servo_ids
                                          if i not in self.watchdog_tripped]
        stopped = perf._stop_if_needed(found)
        if stopped:
            self._stop_now(stopped)
        holding = any(f.action == "hold" for f in found)
        now = perf.clock.now()
        if holding and self._hold_since is None:
            self._hold_since = now
            self.out("hold: the last command is held until the condition clears")
        elif not holding and self._hold_since is not None:
            self._hold_since = None
            self.out("hold released: following the session again")
        if self._hold_since is not None and \
                now - self._hold_since > self.options.limits.hold_timeout_s:
            self._stop_now("hold timed out")

    def _update_measured(self, step: int) -> None:
        perf = self.performer
        tel = perf.latest() if perf is not None else None
        if tel is None:
            return
        prev = self._meas
        q_prev = prev.q_rad if prev is not None else np.full(self.hw.n, np.nan)
        v_prev = prev.qdot_rad_s if prev is not None else np.zeros(self.hw.n)
        self._meas = Measured(step * self.period, np.where(tel.ok, tel.position_rad, q_prev),
                              np.where(tel.ok, tel.velocity_rad_s, v_prev))

    def _stop_now(self, reason: str) -> None:
        self.stop_reason = reason
        self.out(f"stop: {reason}")
        self.stop()
        raise StreamStopped(f"the bus stream stopped: {reason}")

    def _abort(self, exc: BaseException) -> None:
        """An exception in start or push: soft stop if the bus still answers, torque off
        regardless; the exception is then re-raised by the caller."""
        if self.stopped:
            return
        self.stopped = True
        self.stop_reason = f"error: {exc!r}"
        try:
            if self.performer is not None:
                self.errors += self.performer.end(soft=True)
            elif self.bus is not None:
                failed = self.bus.torque_off_best_effort(self.hw.ids)
                if failed:
                    self.errors.append(f"torque off not confirmed by IDs {failed}")
            for e in self.errors:
                self.out(f"error: {e}")
        finally:
            self._close()

    def _close(self) -> None:
        if self.writer is not None:
            with contextlib.suppress(*_FILE_ERRORS):
                self.writer.close()
            self.writer = None
        if self.bus is not None:
            with contextlib.suppress(*_SHUTDOWN_ERRORS):
                self.bus.close()
            self.bus = None


__all__ = ["BusOutput", "SessionClock", "StreamStopped"]
