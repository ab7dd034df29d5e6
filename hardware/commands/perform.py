"""``aer perform`` and ``aer telemetry``: a plan on the servos, and its log read back.

Thesis 7.5 (perform what was rehearsed): a plan (or a scene planned now) streams to the
servos with a soft start, the bus watchdog armed and torque off at the end; every catchable
terminating signal soft-stops it (:mod:`aer_robot.stop_signals`, exit 128 + N).
``telemetry`` summarises, plots, exports (MCAP, CSV) and compares a log with the servo-mode
rehearsal.
"""

from __future__ import annotations

import argparse
import json
import signal
from pathlib import Path
from typing import Any

from aer_robot.cli.common import (
    EXIT_CHECK,
    EXIT_INPUT,
    EXIT_OK,
    FORMATTER,
    SubParsers,
    add_out,
    say,
)
from aer_robot.errors import InputError, SourceLocation
from aer_robot.hardware.commands.options import (
    BadOption,
    Out,
    check,
    check_watchdog,
    input_file,
    output_file,
    port_args,
    positive,
    print_flush,
)
from aer_robot.hardware.commands.report import reported
from aer_robot.planning import load_plan, plan_scene
from aer_robot.stop_signals import Interrupted, StopSignals, signal_exit_code


def register(sub: SubParsers) -> None:
    """Add ``perform`` and ``telemetry`` to ``aer``."""
    p = sub.add_parser("perform", help="perform a plan or scene on the servos",
                       formatter_class=FORMATTER, epilog="example:\n  aer perform greeting --robot "
                       "aer_torso --port /tmp/dxl -o run.tel")
    p.add_argument("plan", help="a plan JSON or a scene (aer list scenes)")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH",
                   help="a scene: character sketch to layer (repeatable; aer list sketches; "
                        "default: none)")
    p.add_argument("--edits", action="append", default=[], metavar="PATH",
                   help="a scene: animator edits file to layer last (repeatable; default: "
                        "none)")
    port_args(p)
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="control rate, at most 1000 (default: the robot's control_rate_hz)")
    p.add_argument("--start", type=float, default=0.0, metavar="S",
                   help="start at this time code of the plan")
    p.add_argument("--end", type=float, default=None, metavar="S",
                   help="end at this time code (default: the plan's end)")
    p.add_argument("--loops", type=int, default=1, help="play [start, end) this many times")
    p.add_argument("--soft-start", type=float, default=2.0, metavar="S",
                   help="seconds to ease from the present pose to the plan's first")
    p.add_argument("--soft-stop", type=float, default=1.0, metavar="S",
                   help="seconds to ease to rest at the end or on a stop")
    p.add_argument("--watchdog", type=float, default=0.1, metavar="S",
                   help="the servos' bus watchdog (20 ms units, 3 control periods..2.54 s): "
                        "a servo that hears nothing for S stops")
    p.add_argument("--reply-timeout", type=float, default=None, metavar="S",
                   help="how long past its wire time a reply may come (default: the SDK's "
                   "34 ms; an emulated bus on a busy machine: a few seconds)")
    p.add_argument("--max-comm-failures", type=int, default=10, metavar="N",
                   help="stop (soft stop, torque off) after N failed cycles in a row")
    p.add_argument("--keep-torque", action="store_true",
                   help="leave torque on at the end (the servos hold the rest pose)")
    p.add_argument("--force", action="store_true",
                   help="perform without a passing validation record")
    add_out(p, "write the telemetry log (aer telemetry reads it)", old=("--telemetry",),
            metavar="LOG", dest="telemetry")
    p.add_argument("--calibration", type=Path, default=None, metavar="TOML",
                   help="a stiffness calibration (aer calibrate; default: the robot's, if "
                        "written)")
    p.add_argument("-v", "--verbose", action="store_true",
                   help="list every register the set-up changes (else one summary line)")
    p.add_argument("--json", action="store_true",
                   help="print the summary as JSON (the other lines go to standard error)")
    add_audio_option(p)
    p.set_defaults(func=reported(cmd_perform))

    p = sub.add_parser("telemetry", help="summarise and plot a performance log",
                       formatter_class=FORMATTER, epilog="example:\n  aer telemetry run.tel "
                       "--plot run.png")
    p.add_argument("log", type=Path, help="a telemetry log (aer perform -o LOG)")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG",
                   help="write a plot of the joints' planned and measured angles")
    p.add_argument("--joints", default=None, metavar="J1,J2",
                   help="joints to plot (default: the most active)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--export", type=Path, default=None, metavar="FILE.mcap|FILE.csv",
                   help="write the log as MCAP (Foxglove: a channel per joint, /cycle, "
                   "/events) or CSV (a row per cycle), chosen by the suffix")
    p.add_argument("--compare-servo-rehearsal", default=None, metavar="PLAN_OR_SCENE",
                   help="rehearse the log's plan in servo mode (aer rehearse --mode servo) "
                   "and print how far the measured angles are from it, per joint")
    p.add_argument("--robot", default=None, help="robot of the comparison (default: the "
                   "log's)")
    p.add_argument("--calibration", type=Path, default=None,
                   help="the calibration the performance used")
    p.set_defaults(func=reported(cmd_telemetry))


def add_audio_option(p: argparse.ArgumentParser) -> None:
    """``--audio`` / ``--no-audio`` (aer perform, aer live)."""
    p.add_argument("--audio", action=argparse.BooleanOptionalAction, default=None,
                   help="play the scene's audio (audio FILE) in time with the first plan "
                        "cycle, through sounddevice (default: on when the scene names audio; "
                        "--no-audio mutes)")


def audio_player(brep: Any, wanted: bool | None, source: str, start_s: float,
                 end_s: float | None, loops: int, clock: Any, out: Out, *,
                 realtime: bool = True) -> Any:
    """The opened :class:`aer_robot.hardware.audio_player.AudioPlayer` of the plan's audio, or None
    (muted, or no audio named; ``--audio`` without audio is bad input)."""
    from aer_robot.audio import plan_audio

    if wanted is False:
        return None
    clip = plan_audio(brep.meta, source)
    if clip is None:
        if wanted:
            raise InputError(SourceLocation("--audio"), f"{source}, which names no audio",
                             "a scene with an 'audio FILE [offset S]' line (or a plan of one)")
        return None
    from aer_robot.hardware.audio_player import player_for

    end = brep.duration_s if end_s is None else min(end_s, brep.duration_s)
    out(f"audio: {clip.path} from plan time {start_s:g} s")
    return player_for(clip, start_s, end, loops, clock, realtime=realtime, out=out)


def load_plan_or_scene(target: str, robot: str | None, sketches: list[str] | None = None,
                       edits: list[str] | None = None) -> Any:
    """A plan JSON (``*.json``) or a scene planned now."""
    from aer_robot.hardware.perform import has_mjcf, plan_without_solver

    if target.endswith(".json") and Path(target).is_file():
        return load_plan(Path(target))
    if robot is not None and not has_mjcf(robot) and not sketches and not edits:
        return plan_without_solver(target, robot)  # a bench rig: no body to solve shapes on
    return plan_scene(target, sketches or [], edits or [], robot)


def cmd_perform(args: argparse.Namespace, out: Out = print_flush) -> int:
    from aer_robot.hardware.perform import Performer
    from aer_robot.hardware.robot import load_robot_hardware
    from aer_robot.robot_config import load_robot_config

    # --robot read once: the servos, the plan's skeleton and the model all come from it (the
    # plan is given the name as typed, which a plan records when it is a path)
    hw = load_robot_hardware(load_robot_config(args.robot))
    try:
        positive("--rate", args.rate)
        check(args.rate is None or args.rate <= 1000, "--rate", args.rate, "at most 1000 Hz")
        check_watchdog(args.watchdog, args.rate or hw.bus.control_rate_hz)
        positive("--start", args.start, zero=True)
        positive("--end", args.end)
        check(args.end is None or args.end > args.start, "--end", args.end,
               f"a time after --start ({args.start:g} s)")
        check(args.loops >= 1, "--loops", args.loops, "an integer >= 1")
        positive("--soft-start", args.soft_start, zero=True)
        positive("--soft-stop", args.soft_stop, zero=True)
        check(args.max_comm_failures >= 1, "--max-comm-failures", args.max_comm_failures,
               "an integer >= 1")
        check(args.baud is None or args.baud > 0, "--baud", args.baud, "bit/s > 0")
        positive("--reply-timeout", args.reply_timeout)
        output_file("-o", args.telemetry)
        input_file("--calibration", args.calibration)
    except BadOption as exc:
        out(f"error: {exc.message}")
        return EXIT_INPUT
    holder: list[Performer] = []

    def stop(signum: int) -> bool:
        if not holder:
            return False  # nothing on the bus yet: end here (Interrupted)
        out(f"stop requested ({signal.Signals(signum).name}): soft stop")
        for p in holder:
            p.request_stop("interrupted")
        return True

    if args.json and out is print_flush:  # standard output is the JSON summary alone
        out = err_flush
    log = SetupLines(out, verbose=args.verbose)
    with StopSignals(stop) as guard:
        try:
            return _perform(args, hw, holder, guard, log)
        except Interrupted as exc:
            log(f"interrupted ({exc}) before the performance started")
            return exc.exit_code
        finally:
            log.flush()


def err_flush(s: str) -> None:
    say(s, err=True)


class SetupLines:
    """An :data:`Out` that collapses the set-up's ``setup: ID n: ...`` lines (one per
    register changed, ~150 on a humanoid) into one summary line, unless ``verbose``."""

    def __init__(self, out: Out, *, verbose: bool = False) -> None:
        self.out = out
        self.verbose = verbose
        self.changes: list[str] = []

    def __call__(self, line: str) -> None:
        if line.startswith("setup: ") and not self.verbose:
            self.changes.append(line.removeprefix("setup: "))
            return
        self.flush()
        self.out(line)

    def flush(self) -> None:
        if self.changes:
            self.out(setup_summary(self.changes))
            self.changes = []


def setup_summary(changes: list[str]) -> str:
    """``setup: 60 registers changed on 20 servos (return delay 0 x20, ...); -v lists
    them`` from the set-up's ``ID n: what [value]`` lines."""
    servos: set[str] = set()
    kinds: dict[str, int] = {}
    for c in changes:
        sid, _, what = c.partition(": ")
        servos.add(sid)
        words = what.split()
        kind = " ".join(words[:-1]) if len(words) > 1 and _number(words[-1]) else what
        kinds[kind] = kinds.get(kind, 0) + 1
    parts = ", ".join(f"{k} x{n}" for k, n in kinds.items())
    return (f"setup: {len(changes)} register{'s' if len(changes) != 1 else ''} changed on "
            f"{len(servos)} servo{'s' if len(servos) != 1 else ''} ({parts}); -v lists them")


def _number(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def _perform(args: argparse.Namespace, hw: Any, holder: list[Any], guard: StopSignals,
             out: Out) -> int:
    from aer_robot.clocks import LockstepClock, WallClock
    from aer_robot.hardware.perform import PerformOptions, WatchLimits, perform, summarize

    brep = load_plan_or_scene(args.plan, args.robot, args.sketch, args.edits)
    clock = LockstepClock() if args.lockstep else WallClock()
    player = audio_player(brep, args.audio, args.plan, args.start, args.end, args.loops, clock,
                          out, realtime=not args.lockstep)

    def attach(performer: Any) -> None:
        holder.append(performer)
        if player is not None:
            performer.on_plan_start = player.schedule

    opts = PerformOptions(start_s=args.start, end_s=args.end, loops=args.loops,
                          soft_start_s=args.soft_start, soft_stop_s=args.soft_stop,
                          keep_torque=args.keep_torque, watchdog_s=args.watchdog,
                          reply_timeout_s=args.reply_timeout,
                          limits=WatchLimits(max_comm_failures=args.max_comm_failures))
    from aer_robot.hardware.errors import ValidationRequired

    try:
        result = perform(brep, hw, args.port, baud_bps=args.baud, rate_hz=args.rate,
                         options=opts, clock=clock,
                         telemetry=args.telemetry, force=args.force,
                         calibration=args.calibration, out=out, on_performer=attach)
    except ValidationRequired as exc:
        out(f"refused: {exc}")
        return EXIT_CHECK
    finally:
        if player is not None:
            player.close()
    summary = summarize(result, args.rate or hw.bus.control_rate_hz)
    if args.json:
        code = _perform_code(result, guard)
        print(json.dumps({**summary, "stopped": result.stopped, "exit_code": code,
                          "telemetry": None if args.telemetry is None else str(args.telemetry)},
                         indent=1, default=str), flush=True)
        return code
    out(f"performed {summary['plan_cycles']} plan cycles ({summary['cycles']} in all), "
        f"{summary['missed_deadlines']} missed deadlines, late p99 "
        f"{summary['late_ms_p99']:.2f} ms, host CPU {summary['cpu_ms_mean']:.2f} ms/cycle")
    if result.stopped:
        out(f"stopped: {result.stopped}")
    if args.telemetry is not None:
        out(f"wrote {args.telemetry}")
    return _perform_code(result, guard)


def _perform_code(result: Any, guard: StopSignals) -> int:
    """The exit code of a performance: 128 + N when signal N stopped it, 1 when the watch
    stopped it, else 0."""
    if result.stopped:
        if result.stopped == "interrupted" and guard.signum is not None:
            return guard.exit_code
        return signal_exit_code(signal.SIGINT) if result.stopped == "interrupted" else EXIT_CHECK
    if guard.signum is not None:  # a signal in the soft stop of a run that had ended
        return guard.exit_code
    return EXIT_OK


def cmd_telemetry(args: argparse.Namespace, out: Out = print_flush) -> int:
    from aer_robot.hardware.telemetry import clamp_lines, plot_log, read_log

    if args.plot is not None and not args.plot.parent.is_dir():
        raise InputError(SourceLocation("--plot"), f"{str(args.plot)!r}, whose folder "
                         f"{str(args.plot.parent)!r} does not exist",
                         "a PNG path in an existing folder")
    if args.export is not None:
        if args.export.suffix.lower() not in (".mcap", ".csv"):
            raise InputError(SourceLocation("--export"), f"{str(args.export)!r}",
                             "a file name ending in .mcap or .csv")
        if args.export.is_dir() or not (args.export.parent if str(args.export.parent)
                                        else Path(".")).is_dir():
            raise InputError(SourceLocation("--export"), f"{str(args.export)!r}",
                             "a file in an existing folder")
    log = read_log(args.log)
    if args.joints:
        unknown = [j for j in args.joints.split(",") if j not in log.joints]
        if unknown:
            raise InputError(SourceLocation("--joints"), f"joint {unknown[0]!r}",
                             f"joints of the log: {', '.join(log.joints)}")
    s = log.summary()
    agree = None
    if args.compare_servo_rehearsal:
        from aer_robot.hardware.rehearse_servo import compare_servo_rehearsal

        robot = args.robot or str(log.header.get("robot") or "") or None
        brep = load_plan_or_scene(args.compare_servo_rehearsal, robot)
        agree = compare_servo_rehearsal(log, brep, robot, calibration=args.calibration)
        s["servo_rehearsal"] = agree.to_json()
    if args.json:
        out(json.dumps(s, indent=1))
    else:
        out(f"{args.log}: {s['records']} cycles of {s.get('robot')} at {s.get('rate_hz')} Hz")
        if s["records"]:
            out(f"  phases {s['phases']}, late p99 {s['late_ms']['p99']:.2f} ms, host CPU "
                f"{s['cpu_ms']['mean']:.2f} ms/cycle, missing telemetry {s['missing_telemetry']}")
            rms = s.get("tracking_rms_rad", {})
            worst = sorted(rms.items(), key=lambda kv: -kv[1] if kv[1] == kv[1] else 0)[:5]
            out("  tracking RMS (rad): " + ", ".join(f"{k} {v:.3f}" for k, v in worst))
            out(f"  max temperature {s['max_temperature_c']:.1f} degC, events "
                f"{sorted(set(s['events']))}")
            for line in clamp_lines(s):
                out("  " + line)
    if agree is not None and not args.json:
        out("  " + agree.summary())
    if args.plot:
        joints = args.joints.split(",") if args.joints else None
        out(f"plotting {args.plot} ...")
        plot_log(log, args.plot, joints)
        out(f"wrote {args.plot}")
    if args.export:
        from aer_robot.hardware.telemetry import export_log

        export_log(log, args.export)
        out(f"wrote {args.export}")
    return EXIT_OK
