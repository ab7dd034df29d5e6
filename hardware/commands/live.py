"""``aer live``: puppeteer a robot live (thesis 10.2.6), on the MuJoCo plant or the servos.

Inputs (keys, MIDI, OSC, gamepad) drive the incremental planner of
:mod:`aer_robot.live.session`; the output is ``aer_robot.sim.live_output.SimOutput`` (``--sim``, the
default) or ``aer_robot.hardware.live_output.BusOutput`` (``--port``): this command needs both
layers,
so the hardware layer registers it. Signals end the session through the soft stop
(:mod:`aer_robot.stop_signals`); the summary's exit code is 1 when a check failed, 128 + N
when signal N ended it.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from collections.abc import Callable
from typing import Any

from aer_robot.cli.common import EXIT_CHECK, EXIT_OK, FORMATTER, SubParsers, say
from aer_robot.errors import AerError, InputError, SourceLocation
from aer_robot.hardware.commands.report import reported
from aer_robot.live.launch import DESCRIPTION as LIVE_DESCRIPTION
from aer_robot.live.launch import add_live_arguments
from aer_robot.stop_signals import StopSignals


def register(sub: SubParsers) -> None:
    """Add ``live`` to ``aer``."""
    p = sub.add_parser("live", help="puppeteer live: keys/MIDI/OSC trigger actions and play "
                       "tension, tempo, gaze (OSC on 127.0.0.1 only unless --allow-remote "
                       "--token)", description=LIVE_DESCRIPTION,
                       formatter_class=FORMATTER)
    add_live_arguments(p)
    p.add_argument("--view", action="store_true",
                   help="show the live simulation in the MuJoCo viewer, synced every control "
                        "step (the --sim output; needs a display)")
    p.add_argument("-q", "--quiet", action="store_true",
                   help="no live screen and no status lines (for scripts); the summary and "
                        "errors are still printed")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="--port: list every register the set-up changes (else one summary "
                        "line)")
    from aer_robot.hardware.commands.perform import add_audio_option

    add_audio_option(p)
    p.set_defaults(func=reported(cmd_live))


def cmd_live(args: argparse.Namespace) -> int:
    if args.view:  # checked before any input opens (the terminal's mode, sockets, ports)
        if args.port:
            raise InputError(SourceLocation("--view"), "--view with --port",
                             "--sim: the viewer shows the simulated plant")
        from aer_robot.sim.live_output import require_display

        require_display("--view")
    # from here on every terminating signal ends the session through the soft stop (torque
    # off) and the take is written; nothing is open yet
    with StopSignals(defer=True) as stop:
        return _live(args, stop)


def _status_printer() -> Callable[[str], None]:
    """The running status line: redrawn in place on a terminal, else a line whenever it
    changed (at most one a second of session time)."""
    tty = sys.stdout.isatty()
    last: list[str] = []

    def show(line: str) -> None:
        body = line.split(" | ", 1)[1] if " | " in line else line
        if tty:
            with contextlib.suppress(OSError, ValueError):
                sys.stdout.write("\r\x1b[K" + line[:200])
                sys.stdout.flush()
        elif not last or last[0] != body:
            say(f"status: {line}")
        last[:] = [body]

    return show


def _screen_for(args: argparse.Namespace, mapping: Any, robot: str) -> Any:
    """The live screen (aer_robot.live.screen) when stdout is a terminal and not --quiet
    or --json; else None (then the status lines, or nothing with --quiet)."""
    if args.quiet or getattr(args, "json", False) or not sys.stdout.isatty():
        return None
    from aer_robot.live.screen import LiveScreen

    output = f"servos on {args.port}" if args.port else "MuJoCo" + (" viewer" if args.view
                                                                     else "")
    keys = mapping.keyboard if not args.no_keyboard else {}
    return LiveScreen(keys, title=f"{args.scene} on {robot} -> {output}")


def _live(args: argparse.Namespace, stop: StopSignals) -> int:
    from aer_robot.live.input_map import load_mapping
    from aer_robot.live.inputs import (
        GamepadInput,
        KeyboardInput,
        MidiInput,
        OscInput,
        find_gamepad,
        gate_for,
    )
    from aer_robot.live.session import LiveSession, build_planner, run_live
    from aer_robot.robot_config import load_robot_config

    setup = build_planner(args.scene, robot=args.robot, sketches=args.sketch,
                          edits=args.edits, mapping=args.mapping, warm=False)
    # the robot the planner read (once): the solver, the bus and the simulator get the object
    config = load_robot_config(args.robot or setup.planner.skeleton.robot)
    solver = None  # the body shape solver, as aer plan plugs it in (shape sets, intensity)
    if not getattr(args, "no_shape_solver", False) and setup.planner.uses_shape_data():
        from aer_robot.sim.shape.solver import BodyShapeSolver

        solver = BodyShapeSolver(config)
    mapping = load_mapping(args.mapping)
    actions = setup.planner.library
    inputs: list[Any] = []
    sessions: list[LiveSession] = []
    screen = _screen_for(args, mapping, args.robot or setup.planner.skeleton.robot)

    player = _live_audio(args, screen)

    def on_session(session: LiveSession) -> None:
        sessions.append(session)
        if player is not None:  # the music's start is the session's first cycle, time 0
            player.clock = session.clock
            player.schedule(0.0, 0.0)
        for src in inputs:  # what an input's gate drops goes into the screen's feed
            gate = getattr(src, "gate", None)
            if gate is not None:
                gate.on_drop = session.note_dropped
        if screen is not None:
            screen.attach(session)

    def finish(bus: dict[str, Any]) -> int:
        if screen is not None:
            screen.stop()  # the last state stays on the terminal, the summary follows
        return _live_report(args, sessions[0] if sessions else None, stop, bus)

    try:
        if not args.no_keyboard:
            inputs.append(KeyboardInput(gate_for(mapping, actions), mapping))
        if args.midi or args.midi_virtual:
            inputs.append(MidiInput(gate_for(mapping, actions), mapping,
                                    port=args.midi or args.midi_virtual,
                                    virtual=bool(args.midi_virtual)))
        if args.osc is not None:
            osc = OscInput(gate_for(mapping, actions), host=args.osc_host, port=args.osc,
                           prefix=mapping.osc_prefix, allow_remote=args.allow_remote,
                           token=args.token)
            say(f"OSC listening on {osc.host}:{osc.port}")
            inputs.append(osc)
        if not args.no_gamepad:
            device = find_gamepad() if args.gamepad == "auto" else args.gamepad
            if device is not None:
                say(f"gamepad: {device}")
                inputs.append(GamepadInput(gate_for(mapping, actions), mapping,
                                           device=device))
        rate = args.rate or setup.rate_hz
        common: dict[str, Any] = dict(
            robot=args.robot, sketches=args.sketch, edits=args.edits, mapping=args.mapping,
            inputs=inputs, rate_hz=rate, duration_s=args.duration, record=args.record,
            on_log=say if screen is None else screen.log, solver=solver, stop=stop,
            on_status=None if screen is not None or args.quiet else _status_printer(),
            on_session=on_session, on_idle=None if screen is None else screen.on_idle)
        if screen is not None:
            screen.start()
        if args.port:
            from aer_robot.hardware.live_output import BusOutput, StreamStopped
            from aer_robot.hardware.robot import load_robot_hardware

            hw = load_robot_hardware(config)
            if hw.skeleton.dof_names != setup.planner.skeleton.dof_names:
                raise AerError(f"the session is for robot {setup.planner.skeleton.robot!r}, "
                               f"the bus config for {hw.robot!r}")
            from aer_robot.hardware.perform import PerformOptions, SteppedClock

            if not 0 < args.watchdog <= 2.54:
                raise InputError(SourceLocation("--watchdog"), f"--watchdog {args.watchdog:g}",
                                 "a time in (0, 2.54] s (the servos' Bus Watchdog range)")
            if args.reply_timeout is not None and not args.reply_timeout > 0:
                raise InputError(SourceLocation("--reply-timeout"),
                                 f"--reply-timeout {args.reply_timeout:g}", "a time > 0 s")
            from aer_robot.hardware.commands.perform import SetupLines

            bus_log = SetupLines(say if screen is None else screen.log,
                                 verbose=getattr(args, "verbose", False))
            bus_output = BusOutput(hw, args.port, rate_hz=rate, out=bus_log,
                                   options=PerformOptions(watchdog_s=args.watchdog,
                                                          reply_timeout_s=args.reply_timeout),
                                   clock=SteppedClock() if args.lockstep else None)
            stream_stop: str | None = None
            try:
                run_live(args.scene, bus_output, clock=bus_output.clock, **common)
            except StreamStopped as exc:  # the take is written, torque is off
                stream_stop = str(exc)
            return finish({
                "skipped_rows": bus_output.skipped,
                "watchdog_tripped": list(bus_output.watchdog_tripped),
                "bus_stop_reason": bus_output.stop_reason or stream_stop,
                "bus_errors": list(bus_output.errors)})
        from aer_robot.sim.live_output import SimOutput

        output = SimOutput(config, rate_hz=rate,
                           lockstep=False, view=args.view)
        run_live(args.scene, output, **common)
        return finish({})
    finally:
        if player is not None:
            player.close()
        if screen is not None:
            screen.stop()  # after a failure (else finish stopped it already)
        for src in inputs:  # the session closes them; this covers a failure before it
            with contextlib.suppress(OSError, AerError):
                src.close()


def _live_audio(args: argparse.Namespace, screen: Any) -> Any:
    """The opened player of the scene's audio (``--audio``, on by default when the scene
    names one), or None. Session time t plays the audio of time t: with ``--port`` the
    session clock starts at the end of the soft start, the first cycle."""
    if args.audio is False:
        return None
    from aer_robot.hardware.audio_player import player_for
    from aer_robot.scene import scene_audio

    clip = scene_audio(args.scene)
    if clip is None:
        if args.audio:
            raise InputError(SourceLocation("--audio"), f"{args.scene}, which names no audio",
                             "a scene with an 'audio FILE [offset S]' line")
        return None
    log = say if screen is None else screen.log
    end = max(clip.end_s, 0.0) if args.duration is None else args.duration
    log(f"audio: {clip.path}")
    return player_for(clip, 0.0, end, 1, None, realtime=not args.lockstep, out=log)


def _live_report(args: argparse.Namespace, session: Any, stop: StopSignals,
                 bus: dict[str, Any]) -> int:
    """The session's summary (text, or JSON with ``--json``) and its exit code: 1 when rows
    were skipped, a bus watchdog tripped or the bus watch stopped the stream; else 128 + N
    when signal N ended it; else 0."""
    summary: dict[str, Any] = session.summary() if session is not None else {}
    summary.update(bus)
    summary["take"] = str(args.record)
    summary["signal"] = stop.reason
    problems = []
    if bus.get("skipped_rows"):
        problems.append(f"{bus['skipped_rows']} control rows skipped (late)")
    if bus.get("watchdog_tripped"):
        problems.append(f"bus watchdog tripped on IDs {bus['watchdog_tripped']}")
    reason = bus.get("bus_stop_reason")
    if reason and not (stop.reason and stop.reason in reason):
        problems.append(f"the bus stream stopped: {reason}")
    summary["problems"] = problems
    code = EXIT_CHECK if problems else stop.exit_code if stop.reason else EXIT_OK
    summary["exit_code"] = code
    if sys.stdout.isatty():
        say("")  # end the status line
    if getattr(args, "json", False):
        say(json.dumps(summary))
        for p in problems:
            say(f"error: {p}", err=True)
        return code
    if session is not None:
        st = session.stats
        say(f"{st.steps} steps, {st.events} events, {st.rejected} rejected by the planner, "
             f"{len(st.errors)} errors, {st.late_rows} late rows"
             + (f", {bus['skipped_rows']} late rows skipped" if "skipped_rows" in bus else "")
             + f"; take in {args.record}")
        for name, c in summary["inputs"].items():
            say(f"  {name}: {c['received']} received, {c['accepted']} accepted, "
                 f"{c['malformed']} malformed, {c['out_of_range']} out of range, "
                 f"{c['unknown']} unknown, {c['rate_limited']} rate-limited, "
                 f"{c['unauthorised']} unauthorised, {c['over_bound']} dropped by the "
                 f"per-cycle bound, {c['kernel_dropped']} lost in the kernel (busiest poll "
                 f"{c['busiest_poll']} messages)")
    if stop.reason:
        say(f"stopped by {stop.reason}: soft stop, torque off")
    for p in problems:
        say(f"error: {p}", err=True)
    return code
