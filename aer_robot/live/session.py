"""The live session: inputs -> incremental planner -> output, one control step at a time.

Figure 7.3's time step, live (thesis 7.5, 10.2.6): every control cycle the session drains
its inputs (keyboard, MIDI, OSC: :mod:`aer_robot.live.events`), hands the events to the
:class:`~aer_robot.live.planner.LivePlanner` at the first time not yet streamed, lets it
splice what is due, samples the BRep for the new steps (``lookahead`` steps ahead of the
clock: the commit horizon) and pushes the commands to an :class:`Output` (the MuJoCo plant
of ``aer_robot.sim.live_output``, or the servo streamer). Errors while handling an event are counted
and logged, never fatal: the stream goes on with the plan it has. ``stop`` is always
honoured: a soft hold, then ``Output.stop``.

The clock is injected: :class:`LockstepClock` (tests, benchmarks: time advances one control
period per step, as fast as the machine runs) or :class:`WallClock` (real time).

Every input's work per cycle is bounded (``aer_robot.live.inputs.PollBound``), so no input
can delay a cycle; a block of more than one row (the loop fell behind) is counted
(``late_rows``). :meth:`LiveSession.request_stop` (what
:class:`aer_robot.stop_signals.StopSignals` calls on a terminating signal) ends the session
at the next cycle through ``Output.stop`` (the soft stop), or, during ``Output.start``,
asks the output to cut its soft start short.

The live screen (:mod:`aer_robot.live.screen`) reads the session between cycles: every
handled event and every event an input's gate dropped goes into :attr:`LiveSession.feed`
(a bounded list), :meth:`LiveSession.snapshot` is the state now (running and queued
actions, controls, gaze, counters), and ``on_idle`` is called after each cycle with the
time left before the next one is due, so a caller never draws into a cycle's time.
"""

from __future__ import annotations

import argparse
import math
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from aer_robot.clocks import Clock, LockstepClock
from aer_robot.live.events import Command, Event, Gaze, SetControl, Trigger
from aer_robot.live.planner import LivePlanner, TakeRecord, write_take
from aer_robot.mpi import ShapeSolver
from aer_robot.stop_signals import TERMINATING_SIGNALS as STOP_SIGNALS
from aer_robot.stop_signals import StopSignals

FloatArray = NDArray[np.float64]


# ---------------------------------------------------------------------------------------
# The output protocol (implemented by aer_robot.sim.live_output.SimOutput; the streamer later)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CommandBlock:
    """Commands for consecutive control steps: per step and DOF (n, n_dofs) the set point
    (rad), tension T = kL + kH (N.m/rad) and damping (N.m.s/rad); signals (n, n_signals)
    ride along for a balance controller. ``step0`` is the first step's index."""

    step0: int
    times_s: FloatArray
    q_rad: FloatArray
    tension: FloatArray
    damping: FloatArray
    signals: FloatArray

    @property
    def n(self) -> int:
        return int(self.times_s.size)


@dataclass(frozen=True)
class Measured:
    """What the plant reports: time (s), joint angles (rad) and speeds (rad/s)."""

    t_s: float
    q_rad: FloatArray
    qdot_rad_s: FloatArray


class Output(Protocol):
    """Where commands go. ``start`` gets the first command (the pose at t = 0) before any
    push; ``push`` gets every control step once, in order; ``measured`` is the latest state
    (None if the output cannot measure); ``stop`` ends the output safely (idempotent)."""

    def start(self, first: CommandBlock) -> None: ...

    def push(self, block: CommandBlock) -> None: ...

    def measured(self) -> Measured | None: ...

    def stop(self) -> None: ...


class RecordingOutput:
    """An output that keeps every pushed block (tests, benchmarks, dry runs)."""

    def __init__(self) -> None:
        self.blocks: list[CommandBlock] = []
        self.push_wall_s: list[float] = []
        self.started = False
        self.stopped = False

    def start(self, first: CommandBlock) -> None:
        self.started = True

    def push(self, block: CommandBlock) -> None:
        self.blocks.append(block)
        self.push_wall_s.append(time.perf_counter())

    def measured(self) -> Measured | None:
        return None

    def stop(self) -> None:
        self.stopped = True

    def q(self) -> FloatArray:
        return np.concatenate([b.q_rad for b in self.blocks]) if self.blocks else np.zeros(0)


# ---------------------------------------------------------------------------------------
# Clocks (Clock and LockstepClock: aer_robot.clocks, shared with aer_robot.hardware.perform)
# ---------------------------------------------------------------------------------------


class WallClock:
    """Seconds since construction on the monotonic clock; sleeps coarse, spins the end."""

    def __init__(self) -> None:
        self.t0 = time.monotonic()

    def now(self) -> float:
        return time.monotonic() - self.t0

    def sleep_until(self, t_s: float) -> None:
        while True:
            left = t_s - self.now()
            if left <= 0:
                return
            time.sleep(left - 0.001 if left > 0.0015 else 0)


# ---------------------------------------------------------------------------------------
# Inputs
# ---------------------------------------------------------------------------------------


class Input(Protocol):
    """A source of events, polled once per control step with the session time."""

    name: str

    def poll(self, now_s: float) -> list[Event]: ...

    def close(self) -> None: ...


@dataclass
class SessionStats:
    steps: int = 0
    events: int = 0
    #: events the planner refused (an unknown action or control reaching it, a bad value)
    rejected: int = 0
    errors: list[str] = field(default_factory=list)
    #: blocks pushed (in lockstep: one per step) and the rows beyond one per block (the
    #: loop fell behind and caught up: those rows reached the output late)
    blocks: int = 0
    late_rows: int = 0
    #: per handled event: (event, wall time received, wall time its first changed command
    #: was pushed, or NaN while unchanged)
    latencies: list[tuple[str, float, float]] = field(default_factory=list)


@dataclass(frozen=True)
class FeedLine:
    """One line of the event feed: session time (s), where it came from, what it asked
    for and what became of it (``ok``, ``rejected: ...``, ``error: ...``, or why an input
    dropped it: ``unknown``, ``out of range``, ``rate-limited``)."""

    t_s: float
    source: str
    what: str
    outcome: str


def describe_event(ev: Event) -> str:
    """An event in a few words (``trigger wave``, ``tension = 0.5``, ``gaze 0.6 0``)."""
    if isinstance(ev, Trigger):
        return f"{ev.mode if ev.mode == 'queue' else 'trigger'} {ev.action}"
    if isinstance(ev, Command):
        return ev.name.replace("_", " ")
    if isinstance(ev, SetControl):
        if ev.relative:
            return f"{ev.name} {ev.value:+g}"
        return f"{ev.name} = {ev.value:g}"
    return f"gaze {ev.yaw_rad:g} {ev.pitch_rad:g}"


@dataclass(frozen=True)
class LiveSnapshot:
    """The session as it is now, for the live screen: session time (s), steps, the
    actions running and queued (instance aliases), every control's value (None: never
    set), gaze (yaw, pitch rad), idle on or off, the session's counters, every input's
    counters (``InputStats.as_dict``) and the latest feed lines (oldest first)."""

    t_s: float
    rate_hz: float
    steps: int
    running: tuple[str, ...]
    queued: tuple[str, ...]
    controls: dict[str, float | None]
    gaze_rad: tuple[float, float]
    idle_on: bool
    events: int
    rejected: int
    errors: int
    late_rows: int
    inputs: dict[str, dict[str, int]]
    feed: tuple[FeedLine, ...]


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
            except Exception as exc:  # an input must never stop the stream
                self.stats.errors.append(f"{src.name}: {exc!r}")
        events.extend(self.queue)
        self.queue = []
        for ev in _coalesce(events):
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
            except Exception as exc:  # planning failed: keep streaming the plan we have
                self.stats.errors.append(f"{ev!r}: {exc!r}")
                outcome = f"error: {exc!r}"
                self.log(f"error handling {ev!r}: {exc!r}")
            self.feed.append(FeedLine(next_s, ev.source or "api", describe_event(ev), outcome))
        try:
            self.planner.advance(until_s, next_s)
        except Exception as exc:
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
        except Exception as exc:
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
                except Exception as exc:
                    self.stats.errors.append(f"closing {src.name}: {exc!r}")

    def take(self) -> TakeRecord:
        return self.planner.take((self.pushed + 1) * self.dt)

    def save(self, directory: Path) -> Path:
        return write_take(self.take(), directory)


def _coalesce(events: Sequence[Event]) -> list[Event]:
    """Keep every trigger and command in order; of continuous controls (and gaze) only the
    latest per name within one control step."""
    last: dict[str, int] = {}
    for i, ev in enumerate(events):
        if isinstance(ev, SetControl) and not ev.relative:
            last[f"c:{ev.name}"] = i
        elif isinstance(ev, Gaze):
            last["gaze"] = i
    out = []
    for i, ev in enumerate(events):
        if isinstance(ev, SetControl) and not ev.relative and last[f"c:{ev.name}"] != i:
            continue
        if isinstance(ev, Gaze) and last["gaze"] != i:
            continue
        out.append(ev)
    return out


# ---------------------------------------------------------------------------------------
# Entry point and command line
# ---------------------------------------------------------------------------------------

DESCRIPTION = """Puppeteer a robot live: trigger actions and play tension, tempo, extent,
amplitude, gaze and balance while the plan is extended and streamed (thesis 10.2.6).
Inputs: the keyboard in this terminal (always), MIDI (--midi PORT, or --midi-virtual NAME
to open a virtual port) and OSC over UDP (--osc PORT). OSC listens on 127.0.0.1 only
unless --osc-host says otherwise, which needs --allow-remote and a shared --token that
every message must carry as its first argument. The mapping file (default:
configs/live/default.toml) says which key, note, controller or address drives what.
The take is written as SCENE + EDITS (+ ACT) to --record DIR; `aer plan DIR/take.scene`
re-plans it to the same motion."""


def add_live_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``aer live`` (the lead wires the command in aer_robot/cli.py)."""
    p.add_argument("scene", help="a scene (its actions, sketches and edits are used; its "
                   "script is not played) or an action file/directory to puppeteer")
    p.add_argument("--robot", default=None, help="robot name or config TOML")
    out = p.add_mutually_exclusive_group()
    out.add_argument("--port", default=None, metavar="DEVICE",
                     help="stream to the servos on this serial port (hardware streamer)")
    out.add_argument("--sim", action="store_true",
                     help="drive the MuJoCo plant in real time (the default output)")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH",
                   help="character sketch to layer (repeatable; aer list sketches; default: "
                        "the scene's)")
    p.add_argument("--edits", action="append", default=[], metavar="PATH",
                   help="animator edits file to layer (repeatable; default: the scene's)")
    p.add_argument("--mapping", type=Path, default=None, metavar="TOML",
                   help="input mapping (default configs/live/default.toml)")
    p.add_argument("--midi", default=None, metavar="PORT", help="MIDI input port to open")
    p.add_argument("--midi-virtual", default=None, metavar="NAME",
                   help="open a virtual MIDI input port called NAME (ALSA)")
    p.add_argument("--osc", type=int, default=None, metavar="PORT",
                   help="listen for OSC on UDP PORT (127.0.0.1 unless --osc-host)")
    p.add_argument("--osc-host", default="127.0.0.1", metavar="ADDR",
                   help="address to listen on; anything but loopback needs --allow-remote "
                        "and --token")
    p.add_argument("--allow-remote", action="store_true",
                   help="allow listening beyond this machine (with --token)")
    p.add_argument("--token", default=None,
                   help="shared token: OSC messages must carry it as their first argument")
    p.add_argument("--no-keyboard", action="store_true", help="do not read the terminal")
    p.add_argument("--gamepad", nargs="?", const="auto", default="auto", metavar="DEVICE",
                   help="a gamepad (Linux joystick API); default: the first /dev/input/js* "
                        "when one is present")
    p.add_argument("--no-gamepad", action="store_true", help="ignore any gamepad")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="control rate (default: the robot's bus control_rate_hz)")
    record = p.add_argument("-o", "--out", "--record", dest="record", type=Path,
                            default=Path("live-take"), metavar="DIR",
                            help="where the take is written when the session ends (default "
                                 "./live-take); formerly --record, still accepted until the "
                                 "next release")
    # aer's help (aer_robot.cli.common.Formatter) leaves the old name out of the listing
    record.aer_hidden_aliases = ("--record",)  # type: ignore[attr-defined]
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="end the session after S seconds")
    p.add_argument("--watchdog", type=float, default=0.1, metavar="S",
                   help="--port: the servos' bus watchdog (default 0.1 s; at most 2.54): a "
                        "servo that hears nothing for S stops where it is")
    p.add_argument("--reply-timeout", type=float, default=None, metavar="S",
                   help="--port: how long past its wire time a servo's reply may come "
                        "(default the SDK's 34 ms)")
    p.add_argument("--lockstep", action="store_true",
                   help="--port: step the session as fast as the bus answers (an emulated "
                        "bus in lockstep, `aer bus serve`), not on the wall clock")
    p.add_argument("--json", action="store_true",
                   help="print the summary as JSON (steps, late and skipped rows, watchdog "
                        "trips, every input's counters, the exit code)")
    p.add_argument("--no-shape-solver", action="store_true",
                   help="plan without the body shape solver (shape sets, postures and the "
                        "intensity control then do nothing; re-plan the take with aer plan "
                        "--no-shape-solver)")


@dataclass
class LiveSetup:
    """What :func:`build_planner` makes from a scene or action library."""

    planner: LivePlanner
    rate_hz: float
    lookahead_steps: int


def build_planner(source: str, *, robot: str | None = None, sketches: Sequence[str] = (),
                  edits: Sequence[str] = (), mapping: Path | None = None,
                  solver: ShapeSolver | None = None, warm: bool = True,
                  presolve: bool = True) -> LiveSetup:
    """A LivePlanner for a scene (its robot, actions, sketches, edits and world objects) or
    for an action file or directory (the shipped robot unless ``robot``). ``solver``: the
    body shape solver to plug into planning (``aer live`` passes ``aer_robot.sim.shape``'s);
    ``warm``: solve the shape-set actions ahead at start, ``presolve``: again in a
    separate process after each intensity change (:class:`LivePlanner`)."""
    from aer_robot.formats.scene import read_scene
    from aer_robot.live.input_map import load_mapping
    from aer_robot.robot_config import load_robot_config
    from aer_robot.scene import (
        find_scene,
        load_action_library,
        load_edits,
        load_sketch,
        shipped_registry,
    )
    from aer_robot.skeleton import DEFAULT_ROBOT

    registry = shipped_registry()
    m = load_mapping(mapping)
    src = Path(source)
    action_paths: list[Path] = []
    sketch_names = list(sketches)
    edit_paths = list(edits)
    robot_name = robot
    world: dict[str, tuple[float, float, float]] = {}
    if src.suffix == ".act" or src.is_dir():
        action_paths = [src]
    else:
        scene_path = find_scene(source)
        node = read_scene(scene_path)
        action_paths = [scene_path.parent / t.text for t in node.action_paths]
        sketch_names = [t.text for t in node.sketches] + sketch_names
        edit_paths = [str(scene_path.parent / t.text) for t in node.edits] + edit_paths
        robot_name = robot or (node.robot.text if node.robot else None)
        world = {o.name: o.position_m for o in node.objects}
    config = load_robot_config(robot_name or DEFAULT_ROBOT)  # read once
    sk = config.skeleton
    lib = load_action_library(action_paths, sk, registry)
    sk_atts = [load_sketch(s, sk, registry) for s in sketch_names]
    ed_atts = [load_edits(e, sk, registry, (Path.cwd(),)) for e in edit_paths]
    planner = LivePlanner(sk, lib.actions, registry=registry, sketches=sk_atts, edits=ed_atts,
                          options=m.options, sketch_names=sketch_names, edit_paths=edit_paths,
                          action_paths=[str(p) for p in action_paths], solver=solver,
                          world=world, warm=warm, presolve=presolve)
    bus = config.bus_table
    rate = float(bus.get("control_rate_hz", 100.0) if isinstance(bus, dict) else 100.0)
    return LiveSetup(planner, m.rate_hz or rate, m.lookahead_steps)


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
    "DESCRIPTION", "STOP_SIGNALS", "Clock", "CommandBlock", "FeedLine", "Input",
    "LiveSession", "LiveSnapshot", "LockstepClock", "Measured", "Output", "RecordingOutput",
    "SessionStats", "StopSignals",
    "WallClock", "add_live_arguments", "build_planner", "describe_event", "run_live",
]
