"""The live session (thesis 7.5 Fig 7.3, 10.2.6): inputs -> incremental planner -> output.

Every control cycle the session polls its inputs (each within its per-cycle bound), hands
the events to the :class:`~aer_robot.live.planner.LivePlanner` at the first time not yet
streamed, lets it splice what is due, samples the BRep ``lookahead`` steps ahead of the
clock and pushes the commands to an :class:`~aer_robot.live.output.Output`. A failing
event is counted and logged, never fatal; ``stop`` (and :meth:`LiveSession.request_stop`,
a signal's) is always honoured: a soft hold, then ``Output.stop``. The clock is injected
(lockstep in tests, :class:`~aer_robot.live.output.WallClock` live); docs/live.md.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.clocks import Clock, LockstepClock
from aer_robot.live.events import Command, Event, Gaze, SetControl, Trigger
from aer_robot.live.feed import (
    FeedLine,
    Input,
    LiveSnapshot,
    SessionStats,
    coalesce,
    describe_event,
)
from aer_robot.live.launch import LiveSetup, build_planner
from aer_robot.live.output import CommandBlock, Measured, Output, RecordingOutput, WallClock
from aer_robot.live.planner import LivePlanner, TakeRecord, write_take
from aer_robot.live.stream_errors import CLOSE_ERRORS, STREAM_ERRORS
from aer_robot.mpi import ShapeSolver
from aer_robot.stop_signals import TERMINATING_SIGNALS as STOP_SIGNALS
from aer_robot.stop_signals import StopSignals


class LiveSession:
    """The control loop (module docstring). ``lookahead_steps``: how many control steps
    ahead of the clock commands are pushed (the commit horizon; 1 = the next step)."""

    def __init__(self, planner: LivePlanner, output: Output, *, rate_hz: float,
                 clock: Clock | None = None, inputs: Sequence[Input] = (),
                 lookahead_steps: int = 1, on_log: Callable[[str], None] | None = None,
                 measure_latency: bool = False,
                 ranges: dict[str, tuple[float, float]] | None = None,
                 on_status: Callable[[str], None] | None = None,
                 status_every_s: float = 1.0,
                 on_idle: Callable[[float], None] | None = None,
                 feed_lines: int = 200) -> None:
        if not (math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"control rate must be > 0 Hz, got {rate_hz}")
        self.planner = planner
        self.output = output
        self.rate = rate_hz
        self.dt = 1.0 / rate_hz
        self.clock = clock or LockstepClock()
        self.inputs = list(inputs)
        self.lookahead = max(0, int(lookahead_steps))
        self.pushed = -1  # index of the last pushed step
        self.queue: list[Event] = []
        self.stats = SessionStats()
        self.log = on_log or (lambda s: None)
        self.started = False
        self.finished = False
        self.measure_latency = measure_latency
        self.ranges = dict(ranges or {})
        self._watch: list[tuple[str, float, int, FloatArray]] = []
        #: why the session was asked to stop (a signal's name, ...), None while it runs
        self.stop_reason: str | None = None
        self.on_status = on_status
        self.status_every_s = status_every_s
        self._next_status_s = status_every_s
        #: called after each cycle with the time (s, on the session clock) left before the
        #: next cycle is due: the live screen draws only when its drawing fits in it
        self.on_idle = on_idle
        #: the latest handled and dropped events (bounded), for the live screen
        self.feed: deque[FeedLine] = deque(maxlen=max(1, feed_lines))
        self.gaze_rad = (0.0, 0.0)
        sk = planner.skeleton
        self.n_dofs = len(sk.dofs)

    # ----- programmatic input --------------------------------------------------------
    def submit(self, event: Event) -> None:
        self.queue.append(event)

    def request_stop(self, reason: str) -> None:
        """End the session at the next cycle (:meth:`run` returns; :meth:`close` then runs
        the output's soft stop). Safe from a signal handler: it only sets flags. While the
        output is starting (a soft start of seconds on the bus) the output is asked to stop
        too, if it can be (``request_stop`` on the output)."""
        if self.stop_reason is None:
            self.stop_reason = reason
        if not self.started:
            ask = getattr(self.output, "request_stop", None)
            if callable(ask):
                ask(reason)

    def note_dropped(self, reason: str, ev: Event) -> None:
        """An input dropped ``ev`` (``reason``: unknown, out of range, rate-limited): it
        goes into the feed (an input gate's ``on_drop``)."""
        self.feed.append(FeedLine((self.pushed + 1) * self.dt, ev.source or "?",
                                  describe_event(ev), reason))

    # ----- diagnostics ---------------------------------------------------------------
    def snapshot(self, running_scan: int = 32) -> LiveSnapshot:
        """The state now (see :class:`LiveSnapshot`). Bounded work: only the latest
        ``running_scan`` spliced instances are looked at for what is running."""
        p = self.planner
        t = (self.pushed + 1) * self.dt
        running: list[str] = []
        instances = p.timeline.instances
        for inst in instances[max(0, len(instances) - running_scan):]:
            if inst.kind in ("action", "rest") and inst.cut_s is None \
                    and inst.start_s <= t + 1e-9 and inst.end_s > t:
                running.append(inst.alias)
        queued = tuple(q.planned.entry.name for q in p.pending
                       if q.planned.kind in ("action", "rest"))
        st = self.stats
        return LiveSnapshot(t, self.rate, st.steps, tuple(running), queued, dict(p.controls),
                            self.gaze_rad, bool(p.idle_on), st.events, st.rejected,
                            len(st.errors), st.late_rows, self.input_stats(),
                            tuple(self.feed))

    def input_stats(self) -> dict[str, Any]:
        """Per input (by name): its counters (``InputStats.as_dict``)."""
        out: dict[str, Any] = {}
        for src in self.inputs:
            st = getattr(src, "stats", None)
            if st is not None and hasattr(st, "as_dict"):
                out[src.name] = st.as_dict()
        return out

    def output_skipped(self) -> int:
        """Rows the output skipped because they were late (the bus output's count; 0 for
        outputs that never skip)."""
        return int(getattr(self.output, "skipped", 0) or 0)

    def status_line(self) -> str:
        """One line: session time, steps, events and every input's counters."""
        st = self.stats
        parts = [f"t {(self.pushed + 1) * self.dt:7.2f} s", f"{st.steps} steps",
                 f"{st.events} events"]
        if st.rejected:
            parts.append(f"{st.rejected} rejected")
        if st.errors:
            parts.append(f"{len(st.errors)} errors")
        if st.late_rows:
            parts.append(f"{st.late_rows} late rows")
        skipped = self.output_skipped()
        if skipped:
            parts.append(f"{skipped} rows skipped")
        for src in self.inputs:
            stats = getattr(src, "stats", None)
            if stats is not None and hasattr(stats, "brief"):
                parts.append(f"{src.name}: {stats.brief()}")
        return " | ".join(parts)

    def summary(self) -> dict[str, Any]:
        """What the session did, for the command's summary and ``--json``."""
        st = self.stats
        return {"steps": st.steps, "events": st.events, "rejected": st.rejected,
                "errors": list(st.errors), "blocks": st.blocks, "late_rows": st.late_rows,
                "output_skipped_rows": self.output_skipped(), "stop_reason": self.stop_reason,
                "inputs": self.input_stats()}

    def _sample(self, first: int, last: int) -> CommandBlock:
        steps = np.arange(first, last + 1)
        t = np.asarray(steps * self.dt, dtype=np.float64)
        s = self.planner.brep.sample(t)
        n = self.n_dofs
        return CommandBlock(first, t, np.ascontiguousarray(s.value[:, :n]),
                            np.ascontiguousarray(s.tension), np.ascontiguousarray(s.damping),
                            np.ascontiguousarray(s.value[:, n:]))

    def _handle(self, ev: Event, at: float) -> None:
        p = self.planner
        if isinstance(ev, Trigger):
            p.trigger(ev.action, at, ev.mode)
        elif isinstance(ev, Command):
            p.command(ev.name, at)
        elif isinstance(ev, SetControl):
            value = ev.value
            if ev.relative:
                cur = p.controls.get(ev.name)
                base = 0.5 if cur is None else float(cur)
                lo, hi = self.ranges.get(ev.name, (-math.inf, math.inf))
                value = min(max(base + ev.value, lo), hi)
            p.set_control(ev.name, value, at)
        elif isinstance(ev, Gaze):
            p.gaze(ev.yaw_rad, ev.pitch_rad, at)

    def step(self) -> bool:
        """One control cycle; False once the session has finished."""
        if self.finished:
            return False
        if not self.started:
            self.planner.committed_s = 0.0
            self.planner.advance(0.0, 0.0)
            self.output.start(self._sample(0, 0))
            self.started = True
        now = self.clock.now()
        target = max(self.pushed, math.floor(now * self.rate + 1e-9) + self.lookahead)
        if target <= self.pushed:
            return True
        next_s = (self.pushed + 1) * self.dt
        until_s = target * self.dt
        self.planner.committed_s = next_s
        events: list[Event] = []
        for src in self.inputs:
            try:
                events.extend(src.poll(now))
            except STREAM_ERRORS as exc:  # an input must never stop the stream
                self.stats.errors.append(f"{src.name}: {exc!r}")
        events.extend(self.queue)
        self.queue = []
        for ev in coalesce(events):
            self.stats.events += 1
            outcome = "ok"
            try:
                before = self._sample(self.pushed + 1, self.pushed + 8) if \
                    self.measure_latency else None
                self._handle(ev, next_s)
                if isinstance(ev, Gaze):
                    self.gaze_rad = (ev.yaw_rad, ev.pitch_rad)
                if before is not None:
                    self._watch.append((repr(ev), ev.received_wall_s, self.pushed + 1,
                                        before.q_rad))
            except (KeyError, ValueError) as exc:
                self.stats.rejected += 1
                outcome = f"rejected: {exc}"
                self.log(f"rejected {ev!r}: {exc}")
            except STREAM_ERRORS as exc:  # planning failed: keep streaming the plan we have
                self.stats.errors.append(f"{ev!r}: {exc!r}")
                outcome = f"error: {exc!r}"
                self.log(f"error handling {ev!r}: {exc!r}")
            self.feed.append(FeedLine(next_s, ev.source or "api", describe_event(ev), outcome))
        try:
            self.planner.advance(until_s, next_s)
        except STREAM_ERRORS as exc:
            self.stats.errors.append(f"advance: {exc!r}")
            self.log(f"error splicing: {exc!r}")
        first = self.pushed < 0  # the first block holds steps 0..lookahead
        block = self._sample(self.pushed + 1, target)
        self.output.push(block)
        self._check_latency(block)
        self.pushed = target
        self.stats.steps = self.pushed + 1
        self.stats.blocks += 1
        self.stats.late_rows += max(0, block.n - (self.lookahead + 1 if first else 1))
        try:  # after the push: the planner's work ahead (solving ahead) never delays it
            self.planner.background()
        except STREAM_ERRORS as exc:
            self.stats.errors.append(f"background: {exc!r}")
        stop_at = self.planner.stop_at
        if stop_at is not None and until_s >= stop_at - 1e-9:
            self.close()
        if self.on_status is not None and until_s >= self._next_status_s - 1e-9:
            self._next_status_s = until_s + self.status_every_s
            self.on_status(self.status_line())
        return not self.finished

    def _check_latency(self, block: CommandBlock) -> None:
        if not self._watch:
            return
        wall = time.perf_counter()
        keep = []
        for what, t_in, step0, old in self._watch:
            i0 = block.step0 - step0
            hit = False
            for i in range(block.n):
                k = i0 + i
                if 0 <= k < old.shape[0] and np.max(np.abs(block.q_rad[i] - old[k])) > 1e-6:
                    hit = True
                    break
            if hit:
                self.stats.latencies.append((what, t_in, wall))
            elif block.step0 + block.n - step0 < old.shape[0]:
                keep.append((what, t_in, step0, old))
            else:
                self.stats.latencies.append((what, t_in, math.nan))
        self._watch = keep

    def run(self, duration_s: float | None = None) -> None:
        """Step until ``duration_s`` of session time (or stop)."""
        while not self.finished and self.stop_reason is None:
            if duration_s is not None and (self.pushed + 1) * self.dt > duration_s + 1e-9:
                break
            self.step()
            if self.stop_reason is not None:
                break
            due_s = (self.pushed + 1 - self.lookahead) * self.dt
            if self.on_idle is not None and not self.finished:
                self.on_idle(due_s - self.clock.now())
            self.clock.sleep_until(due_s)

    def close(self) -> None:
        if self.finished:
            return
        self.finished = True
        self.planner.close()
        try:
            self.output.stop()
        finally:
            for src in self.inputs:
                try:
                    src.close()
                except CLOSE_ERRORS as exc:
                    self.stats.errors.append(f"closing {src.name}: {exc!r}")

    def take(self) -> TakeRecord:
        return self.planner.take((self.pushed + 1) * self.dt)

    def save(self, directory: Path) -> Path:
        return write_take(self.take(), directory)



def run_live(source: str, output: Output, *, robot: str | None = None,
             sketches: Sequence[str] = (), edits: Sequence[str] = (),
             mapping: Path | None = None, inputs: Sequence[Input] = (),
             clock: Clock | None = None, rate_hz: float | None = None,
             duration_s: float | None = None, record: Path | None = None,
             on_log: Callable[[str], None] | None = None,
             solver: ShapeSolver | None = None, stop: StopSignals | None = None,
             on_status: Callable[[str], None] | None = None,
             on_session: Callable[[LiveSession], None] | None = None,
             on_idle: Callable[[float], None] | None = None) -> LiveSession:
    """Run a live session to its end (stop, ``duration_s``, a signal or Ctrl-C) and write
    the take.

    ``output`` is any :class:`Output` (``aer_robot.sim.live_output.SimOutput``, the streamer);
    ``inputs`` are opened sources (:func:`aer_robot.live.input_map.open_inputs` builds them
    from the command line); ``solver`` the body shape solver (see :func:`build_planner`);
    ``stop``: the active :class:`StopSignals` (a caught signal ends the session cleanly);
    ``on_status``: gets a status line every second of session time; ``on_session``: called
    with the session before it runs (so a caller can still report on it if the output
    raises); ``on_idle``: called between cycles with the time left (the live screen).
    Returns the finished session (stats, take). An exception from the output (the bus
    stream stopping) propagates after the session is closed and the take written."""
    setup = build_planner(source, robot=robot, sketches=sketches, edits=edits,
                          mapping=mapping, solver=solver)
    session = LiveSession(setup.planner, output, rate_hz=rate_hz or setup.rate_hz,
                          clock=clock or WallClock(), inputs=inputs,
                          lookahead_steps=setup.lookahead_steps, on_log=on_log,
                          on_status=on_status, on_idle=on_idle)
    if on_session is not None:
        on_session(session)
    if stop is not None:
        stop.attach(session)
    try:
        session.run(duration_s)
        if session.stop_reason is not None:
            session.log(f"{session.stop_reason}: soft stop, torque off, writing the take")
    except KeyboardInterrupt:
        session.stop_reason = session.stop_reason or "SIGINT"
        session.log("interrupted: holding and stopping")
    finally:
        session.close()
        if record is not None:
            path = session.save(record)
            session.log(f"take written to {path}")
    return session


__all__ = [
    "STOP_SIGNALS", "Clock", "CommandBlock", "FeedLine", "Input", "LiveSession", "LiveSetup",
    "LiveSnapshot", "LockstepClock", "Measured", "Output", "RecordingOutput", "SessionStats",
    "StopSignals", "WallClock", "build_planner", "describe_event", "run_live",
]
