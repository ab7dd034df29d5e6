"""The ``aer`` command line: the one place that wires planning, simulation and hardware.

The planning core never imports ``sim`` or ``hardware``; this module does, lazily, inside
the commands that need them (the layering test exempts only this file).

Exit codes: 0 success; 1 a check failed (e.g. a rehearsal did not validate); 2 bad input
(file, line and column are printed); 3 the planner could not honour a request; 4 another
project error; 130 interrupted.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import math
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aer_robot.brep import BRep, TransitionElement
from aer_robot.errors import AerError, InputError, PlanError, SourceLocation

EXIT_OK, EXIT_CHECK, EXIT_INPUT, EXIT_PLAN, EXIT_ERROR = 0, 1, 2, 3, 4
#: ``aer sample`` bounds: the rate and the rows of one CSV (docs/formats.md, Limits)
MAX_SAMPLE_RATE_HZ = 10_000.0
MAX_SAMPLE_ROWS = 10_000_000
#: ``aer shape --target``: coordinates within this many metres of the origin
MAX_TARGET_M = 100.0

EPILOG = """examples:
  aer plan greeting -o plan.json                 plan a shipped demo scene
  aer plan my.scene --sketch old_man --edits refine.edits -o plan.json
  aer sample plan.json --rate 100 -o traj.csv    joint angles (rad) at 100 Hz
  aer explain plan.json --dof r_elbow_pitch --at 2.5
  aer properties                                 every property with its parameters
  aer rehearse greeting --report out/            simulate, validate, plots and video
  aer demo                                       the built-in demo, end to end
"""


def _add_plan_inputs(p: argparse.ArgumentParser) -> None:
    p.add_argument("scene", help="scene file, or the name of a shipped scene (e.g. greeting)")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH",
                   help="character sketch to layer (repeatable): old_man, energetic, "
                        "dejected or a .sketch file")
    p.add_argument("--edits", action="append", default=[], metavar="PATH",
                   help="animator edits file to layer last (repeatable)")
    p.add_argument("--robot", default=None,
                   help="robot name or config TOML (default: the scene's, else aer_humanoid)")


def _add_rehearsal_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--mode", choices=("dynamic", "kinematic", "servo"), default="dynamic",
                   help="physics with antagonistic actuators (default), kinematic playback, or "
                        "servo: the servos' own firmware model driven by the register values "
                        "the streamer would send (predicts the real robot)")
    p.add_argument("--ground", choices=("floor", "sticky"), default="floor",
                   help="floor (default): the plain floor with the robot config's friction "
                        "and the thesis's feedback balance (7.5.1), the only verdict aer "
                        "perform accepts; sticky welds the feet where they stand (7.7), for "
                        "exploration only")
    p.add_argument("--actuator", choices=("antagonistic", "pd"), default="antagonistic")
    p.add_argument("--servo-mode", choices=("position", "current"), default="position",
                   help="servo model: position mode (back-EMF damping, the default) or "
                        "current mode (back-EMF compensated: loose joints sway)")
    p.add_argument("--no-balance", action="store_true",
                   help="dynamic mode: no balance controller on the legs (7.5.1 on the "
                        "floor, 5.3 on sticky ground)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="aer", description="Expressive, character-driven movement for servo robots "
        "(Neff's AER system): plan, rehearse and perform.",
        formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG)
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("plan", help="plan a scene into a BRep (aer-brep/1 JSON)",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  aer plan greeting --sketch old_man -o plan.json")
    _add_plan_inputs(p)
    p.add_argument("-o", "--output", type=Path, required=True, help="plan JSON to write")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    p.add_argument("--no-shape-solver", action="store_true",
                   help="plan without the body shape solver (postures and reach not solved)")

    p = sub.add_parser("sample", help="sample a plan into a CSV trajectory",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  aer sample plan.json --rate 100 -o traj.csv")
    p.add_argument("plan", type=Path)
    p.add_argument("--rate", type=float, required=True, metavar="HZ")
    p.add_argument("-o", "--output", type=Path, required=True, help="CSV: t, then one column "
                   "per DOF in radians")
    p.add_argument("--signals", action="store_true", help="also write the signal tracks")

    p = sub.add_parser("explain", help="why a joint does what it does at a time",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example:\n  aer explain plan.json --dof l_elbow_pitch --at 3.2")
    p.add_argument("plan", type=Path)
    p.add_argument("--dof", required=True, help="DOF or signal name")
    p.add_argument("--at", type=float, default=None, metavar="SECONDS",
                   help="time to explain (default: every element of the track)")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser(
        "rehearse", help="rehearse a scene or plan in MuJoCo and validate it",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  aer rehearse greeting --sketch dejected --report out/\n"
               "  aer rehearse plan.json --mode kinematic --render out.mp4")
    p.add_argument("scene", help="scene file or shipped scene name, or a plan JSON")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH")
    p.add_argument("--edits", action="append", default=[], metavar="PATH")
    p.add_argument("--robot", default=None)
    _add_rehearsal_options(p)
    p.add_argument("--render", type=Path, default=None, metavar="OUT.mp4",
                   help="write a video of the rehearsal (offscreen, MUJOCO_GL=egl)")
    p.add_argument("--report", type=Path, default=None, metavar="DIR",
                   help="write report.json, summary.txt, plots, contact sheet (and video)")
    p.add_argument("--json", action="store_true", help="print report.json instead of a summary")
    p.add_argument("--view", action="store_true",
                   help="replay the rehearsal in the MuJoCo viewer (needs a display)")
    p.add_argument("--watch", action="store_true",
                   help="re-plan and re-rehearse whenever the scene, an action file, a "
                        "sketch or an edit file changes (Ctrl-C stops; use --mode kinematic "
                        "for sub-second turnaround)")

    p = sub.add_parser(
        "demo", help="rehearse a shipped demo scene and write video, plots and report",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n  aer demo                   the greeting on aer_humanoid\n"
               "  aer demo greeting --sketch old_man --out demo-old-man")
    p.add_argument("name", nargs="?", default="greeting", help="shipped scene (default greeting)")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="output folder (default ./aer-demo/NAME)")
    _add_rehearsal_options(p)
    p.add_argument("--no-video", action="store_true", help="skip the MP4")
    p.add_argument("--json", action="store_true", help="print the report and paths as JSON")

    p = sub.add_parser(
        "compare", help="one scene under several sketches or edit sets, side by side",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  aer compare greeting --sketch old_man --sketch energetic "
               "--out cmp/\n\nEach --sketch and each --edits is one variant; the plain "
               "scene is the first\nunless --no-base.")
    p.add_argument("scene")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH")
    p.add_argument("--edits", action="append", default=[], metavar="PATH")
    p.add_argument("--no-base", action="store_true", help="leave out the plain scene")
    p.add_argument("--mode", choices=("dynamic", "kinematic"), default="kinematic")
    p.add_argument("--out", type=Path, required=True, metavar="DIR")
    p.add_argument("--no-video", action="store_true")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser(
        "tension-scale", help="calibration charts and a normalised tension scale (6.3.5)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  aer tension-scale --robot aer_torso -o aer_torso.tension.toml "
               "--plot chart.png\n\nPoint a robot config's [tension] scale_file at the "
               "result to use\nlevels (very_loose ... very_tense) in SetTension lines.")
    p.add_argument("--robot", default="aer_torso",
                   help="a fixed-base robot (the thesis calibrates its torso skeleton)")
    p.add_argument("-o", "--output", type=Path, required=True, help="tension scale TOML")
    p.add_argument("--plot", type=Path, default=None, help="calibration chart PNG")
    p.add_argument("--joints", nargs="*", default=None, help="joints (default: upper body)")

    p = sub.add_parser(
        "shape", help="solve a shape set and print its low-level parameters (5.5.1, 9.1)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  aer shape keen_reach --intensity 0.7 --target 0.3 -0.2 0.9 "
               "> keen.shp\n\nThe output is a posture file: copy it into a sketch's "
               "default posture or a\nSetPosture and fine-tune the low-level values.")
    p.add_argument("shape_set", help="shape set name (configs/shapesets) or file")
    p.add_argument("--intensity", type=float, required=True)
    p.add_argument("--target", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"))
    p.add_argument("--frame", choices=("robot", "thesis"), default="robot",
                   help="target in the robot's world frame (m) or the thesis's frame")
    p.add_argument("--robot", default="aer_humanoid")
    p.add_argument("--json", action="store_true", help="the posture text inside JSON")

    from aer_robot.live.session import DESCRIPTION as LIVE_DESCRIPTION
    from aer_robot.live.session import add_live_arguments

    p = sub.add_parser("live", help="puppeteer live: keys/MIDI/OSC trigger actions and play "
                       "tension, tempo, gaze (OSC on 127.0.0.1 only unless --allow-remote "
                       "--token)", description=LIVE_DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_live_arguments(p)
    p.add_argument("--view", action="store_true",
                   help="show the live simulation in the MuJoCo viewer, synced every control "
                        "step (the --sim output; needs a display)")

    from hardware.cli import add_commands

    add_commands(sub)  # bus serve|budget, scan, servo get|set, calibrate, perform, telemetry,
    # capture: the hardware layer's commands, each with its own ``func``

    p = sub.add_parser("properties", help="list the property registry")
    p.add_argument("--markdown", action="store_true", help="the reference page in Markdown")
    return ap


# ---------------------------------------------------------------------------------------


def load_plan(path: Path) -> BRep:
    from aer_robot.skeleton import load_skeleton

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(SourceLocation(str(path)), f"unreadable plan ({exc.strerror})",
                         "a plan JSON written by 'aer plan'") from None
    except UnicodeDecodeError as exc:
        raise InputError(SourceLocation(str(path)), f"byte {exc.object[exc.start]:#04x} at "
                         f"offset {exc.start} that is not UTF-8", "a UTF-8 plan JSON") from None
    except json.JSONDecodeError as exc:
        raise InputError(SourceLocation(str(path), exc.lineno, exc.colno), exc.msg,
                         "valid JSON") from None
    if not isinstance(data, dict) or not isinstance(data.get("robot"), str):
        raise InputError(SourceLocation(str(path)), "a JSON without a robot name",
                         "an aer-brep/1 plan")
    meta = data.get("meta")
    robot = (meta.get("robot_config") if isinstance(meta, dict) else None) or data["robot"]
    try:
        skeleton = load_skeleton(str(robot))
    except InputError as exc:
        if exc.location.path not in ("--robot", str(robot)):
            raise
        raise InputError(SourceLocation(str(path)), f"a plan for robot {robot!r}",
                         exc.expected, suggestion=exc.suggestion) from None
    return BRep.from_json(data, skeleton, str(path))


def plan_scene(scene: str, sketches: Sequence[str], edits: Sequence[str],
               robot: str | None, *, shape_solver: bool = True) -> BRep:
    """Plan a scene with the body shape solver (MuJoCo kinematics) plugged into M2."""
    from aer_robot.live.takes import plan_inputs
    from aer_robot.mpi import Planner
    from aer_robot.scene import load_scene

    inputs = load_scene(scene, sketches=sketches, edits=edits, robot=robot)
    if robot and (robot.endswith(".toml") or Path(robot).exists()):
        inputs.meta["robot_config"] = str(Path(robot).resolve())
    solver = None
    if shape_solver:
        from sim.shape.solver import BodyShapeSolver

        solver = BodyShapeSolver(robot or inputs.skeleton.robot, script=inputs.script)
    return plan_inputs(inputs, Planner(solver=solver))


def cmd_plan(args: argparse.Namespace) -> int:
    brep = plan_scene(args.scene, args.sketch, args.edits, args.robot,
                      shape_solver=not args.no_shape_solver)
    args.output.write_text(brep.dumps(), encoding="utf-8")
    n = sum(len(t) for t in brep.tracks.values())
    summary = {"plan": str(args.output), "robot": brep.skeleton.robot,
               "duration_s": brep.duration_s, "elements": n, "plan_hash": brep.plan_hash(),
               "warnings": brep.warnings}
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"planned {args.scene} on {brep.skeleton.robot}: {brep.duration_s:.2f} s, "
              f"{n} transition elements -> {args.output}")
        for w in brep.warnings:
            print(f"warning: {w}")
    return EXIT_OK


def _plan_or_load(scene: str, sketches: Sequence[str], edits: Sequence[str],
                  robot: str | None) -> BRep:
    if scene.endswith(".json"):
        if sketches or edits:
            raise InputError(SourceLocation(scene), "--sketch/--edits with a plan JSON",
                             "a scene (sketches and edits apply when planning)")
        return load_plan(Path(scene))
    return plan_scene(scene, sketches, edits, robot)


def _rehearse_and_report(brep: BRep, args: argparse.Namespace, out_dir: Path | None,
                         video: Path | bool) -> tuple[Any, Any, dict[str, Path]]:
    from sim.balance_control import balance_controllers
    from sim.render import write_report_dir, write_video
    from sim.simulate import rehearse
    from sim.validate import validate
    from sim.validation_store import record_verdict

    robot = brep.meta.get("robot_config") or brep.skeleton.robot
    controllers = [] if args.no_balance else balance_controllers(brep, robot, args.mode,
                                                                 args.ground)
    rehearsal = rehearse(brep, robot, args.mode, ground=args.ground, actuator=args.actuator,
                         servo_mode=args.servo_mode, controllers=controllers,
                         progress=not args.no_progress and sys.stderr.isatty())
    report = validate(rehearsal)
    record_verdict(report.plan_hash, report.robot_hash, report.to_json())
    from sim.report_html import write_report_html

    paths: dict[str, Path] = {}
    if out_dir is not None:
        paths = write_report_dir(rehearsal, report, out_dir, video=video is True)
    if isinstance(video, Path):
        paths["video"] = write_video(rehearsal, video)
    if out_dir is not None:
        paths["page"] = write_report_html(out_dir, report.to_json(), brep, paths)
    return rehearsal, report, paths


@dataclass
class WatchEvent:
    """One turn of the perform-review-update loop (7.1) under ``--watch``."""

    run: int
    ok: bool
    latency_s: float  # from noticing the change to the report
    text: str
    report: Any = None


def watch(args: argparse.Namespace, *, on_event: Callable[[WatchEvent], None],
          should_stop: Callable[[], bool] = lambda: False, poll_s: float = 0.05) -> int:
    """Re-plan and re-rehearse on every change of an input file until ``should_stop``."""
    import time

    from aer_robot.live.takes import plan_inputs
    from aer_robot.scene import load_scene

    files: list[Path] = [Path(args.scene)] if Path(args.scene).exists() else []
    run = 0
    changed_at = time.monotonic()
    while not should_stop():
        run += 1
        try:
            inputs = load_scene(args.scene, sketches=args.sketch, edits=args.edits,
                                robot=args.robot)
            files = inputs.files
            brep = plan_inputs(inputs)
            _, report, _ = _rehearse_and_report(brep, args, args.report, False)
            latency = time.monotonic() - changed_at
            on_event(WatchEvent(run, True, latency, report.summary(), report))
        except AerError as exc:
            on_event(WatchEvent(run, False, time.monotonic() - changed_at, f"error: {exc}"))
        stamps = _mtimes(files)
        while not should_stop():
            time.sleep(poll_s)
            if _mtimes(files) != stamps:
                changed_at = time.monotonic()
                break
    return EXIT_OK


def _mtimes(files: Sequence[Path]) -> list[int]:
    out: list[int] = []
    for f in files:
        try:
            out.append(f.stat().st_mtime_ns)
        except OSError:
            out.append(-1)
    return out


def _print_event(ev: WatchEvent) -> None:
    print(f"--- run {ev.run} ({'ok' if ev.ok else 'input error'}, {ev.latency_s * 1e3:.0f} ms "
          "after the change) ---")
    print(ev.text, end="" if ev.text.endswith("\n") else "\n", flush=True)


def _rehearse_servo(brep: BRep, args: argparse.Namespace) -> int:
    from hardware.rehearse_servo import rehearse_servo
    from sim.validation_store import record_verdict

    result = rehearse_servo(brep, brep.meta.get("robot_config") or brep.skeleton.robot)
    report = result.report()
    record_verdict(brep.plan_hash(), report["robot_hash"], report)
    if args.json:
        print(json.dumps(report, indent=1, sort_keys=True, default=str))
    else:
        print(f"servo-mode rehearsal of plan {brep.plan_hash()[:12]}: "
              f"{'VALIDATED' if report.get('validated') else 'NOT VALIDATED'}")
        for k, v in sorted(report.items()):
            if k not in ("checks", "validated"):
                print(f"  {k}: {v}")
    return EXIT_OK if report.get("validated") else EXIT_CHECK


def cmd_rehearse(args: argparse.Namespace) -> int:
    if args.mode == "servo":
        return _rehearse_servo(_plan_or_load(args.scene, args.sketch, args.edits, args.robot),
                               args)
    if args.watch:
        try:
            return watch(args, on_event=_print_event)
        except KeyboardInterrupt:
            return EXIT_OK
    brep = _plan_or_load(args.scene, args.sketch, args.edits, args.robot)
    rehearsal, report, paths = _rehearse_and_report(brep, args, args.report,
                                                    args.render if args.render else False)
    if args.json:
        print(json.dumps(report.to_json(), indent=1, sort_keys=True))
    else:
        print(report.summary(), end="")
        for name, path in paths.items():
            print(f"{name}: {path}")
    if args.view:
        _view(rehearsal)
    return EXIT_OK if report.validated else EXIT_CHECK


def _view(rehearsal: Any) -> None:
    """Replay the last rehearsal in real time in the interactive MuJoCo viewer."""
    import os
    import time

    if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        raise InputError(SourceLocation("--view"), "no display (DISPLAY is not set)",
                         "a desktop session; use --render OUT.mp4 or --report DIR here")
    import mujoco
    import mujoco.viewer

    model = rehearsal.model
    data = mujoco.MjData(model)
    with mujoco.viewer.launch_passive(model, data) as viewer:
        start = time.monotonic()
        for k, t in enumerate(rehearsal.frame_t_s):
            if not viewer.is_running():
                break
            data.qpos[:] = rehearsal.frame_qpos[k]
            mujoco.mj_forward(model, data)
            viewer.sync()
            time.sleep(max(0.0, float(t - rehearsal.frame_t_s[0]) - (time.monotonic() - start)))


def cmd_demo(args: argparse.Namespace) -> int:
    out = args.out or Path.cwd() / "aer-demo" / args.name
    brep = plan_scene(args.name, args.sketch, [], None)
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.json").write_text(brep.dumps(), encoding="utf-8")
    if not args.json:
        print(f"planned {args.name} on {brep.skeleton.robot}: {brep.duration_s:.1f} s; "
              f"rehearsing ({args.mode}) ...", flush=True)
    _, report, paths = _rehearse_and_report(brep, args, out, not args.no_video)
    paths = {"plan": out / "plan.json", **paths}
    if args.json:
        print(json.dumps({"report": report.to_json(),
                          "paths": {k: str(v) for k, v in paths.items()}}, indent=1))
    else:
        print(report.summary(), end="")
        for name, path in paths.items():
            print(f"{name}: {path}")
    return EXIT_OK if report.validated else EXIT_CHECK


def cmd_compare(args: argparse.Namespace) -> int:
    from sim.compare import Variant, compare

    specs: list[tuple[str, list[str], list[str]]] = []
    if not args.no_base:
        specs.append(("base", [], []))
    specs += [(f"sketch {Path(s).stem}", [s], []) for s in args.sketch]
    specs += [(f"edits {Path(e).name}", [], [e]) for e in args.edits]
    variants = [Variant(label, plan_scene(args.scene, sk, ed, None)) for label, sk, ed in specs]
    result = compare(variants, args.out, mode=args.mode, video=not args.no_video)
    if args.json:
        print(json.dumps({"variants": [m.__dict__ for m in result["table"]],
                          "paths": {k: str(v) for k, v in result["paths"].items()}}, indent=1))
    else:
        print(result["markdown"])
        for name, path in result["paths"].items():
            print(f"{name}: {path}")
    return EXIT_OK


def cmd_shape(args: argparse.Namespace) -> int:
    from sim.shape.refine import posture_text
    from sim.shape.shapesets import ShapeSetError, load_shape_set

    if not 0.0 <= args.intensity <= 1.0:  # also refuses nan
        raise InputError(SourceLocation("--intensity"), f"--intensity {args.intensity:g}",
                         "an intensity in [0, 1] (0 neutral, 1 the full shape set)")
    if args.target is not None and not all(abs(x) <= MAX_TARGET_M for x in args.target):
        raise InputError(SourceLocation("--target"), f"--target {args.target}",
                         f"three finite coordinates within {MAX_TARGET_M:g} m")
    try:
        load_shape_set(args.shape_set)
    except ShapeSetError as exc:
        raise InputError(SourceLocation(args.shape_set), str(exc),
                         "a shipped shape set name or a shape-set TOML file") from None
    text = posture_text(args.shape_set, args.intensity, args.target, robot=args.robot,
                        frame=args.frame)
    if args.json:
        print(json.dumps({"shape_set": args.shape_set, "intensity": args.intensity,
                          "target": args.target, "robot": args.robot, "posture": text}))
    else:
        print(text, end="")
    return EXIT_OK


def cmd_live(args: argparse.Namespace) -> int:
    if args.view:  # checked before any input opens (the terminal's mode, sockets, ports)
        if args.port:
            raise InputError(SourceLocation("--view"), "--view with --port",
                             "--sim: the viewer shows the simulated plant")
        from sim.live_output import require_display

        require_display("--view")
    from aer_robot.live.session import StopSignals

    # from here on SIGINT, SIGTERM, SIGHUP and SIGQUIT end the session through the soft
    # stop (torque off) and the take is written; nothing is open yet
    with StopSignals() as stop:
        return _live(args, stop)


def _say(text: str, *, err: bool = False) -> None:
    """Print, never raising: after a SIGHUP the terminal may be gone, and the clean-up
    (soft stop, torque off, the take) must not fail on a print."""
    with contextlib.suppress(OSError, ValueError):
        if sys.stdout.isatty():  # over the status line, not after it
            sys.stdout.write("\r\x1b[K")
        print(text, file=sys.stderr if err else sys.stdout, flush=True)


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
            _say(f"status: {line}")
        last[:] = [body]

    return show


def _live(args: argparse.Namespace, stop: Any) -> int:
    from aer_robot.live.inputs import (
        GamepadInput,
        KeyboardInput,
        MidiInput,
        OscInput,
        find_gamepad,
        gate_for,
    )
    from aer_robot.live.mapping import load_mapping
    from aer_robot.live.session import LiveSession, build_planner, run_live

    setup = build_planner(args.scene, robot=args.robot, sketches=args.sketch,
                          edits=args.edits, mapping=args.mapping, warm=False)
    solver = None  # the body shape solver, as aer plan plugs it in (shape sets, intensity)
    if not getattr(args, "no_shape_solver", False) and setup.planner.uses_shape_data():
        from sim.shape.solver import BodyShapeSolver

        solver = BodyShapeSolver(args.robot or setup.planner.skeleton.robot)
    mapping = load_mapping(args.mapping)
    actions = setup.planner.library
    inputs: list[Any] = []
    sessions: list[LiveSession] = []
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
            _say(f"OSC listening on {osc.host}:{osc.port}")
            inputs.append(osc)
        if not args.no_gamepad:
            device = find_gamepad() if args.gamepad == "auto" else args.gamepad
            if device is not None:
                _say(f"gamepad: {device}")
                inputs.append(GamepadInput(gate_for(mapping, actions), mapping,
                                           device=device))
        rate = args.rate or setup.rate_hz
        common: dict[str, Any] = dict(
            robot=args.robot, sketches=args.sketch, edits=args.edits, mapping=args.mapping,
            inputs=inputs, rate_hz=rate, duration_s=args.duration, record=args.record,
            on_log=_say, solver=solver, stop=stop, on_status=_status_printer(),
            on_session=sessions.append)
        if args.port:
            from hardware.live_output import BusOutput, StreamStopped
            from hardware.robot import load_robot_hardware

            hw = load_robot_hardware(args.robot or setup.planner.skeleton.robot)
            if hw.skeleton.dof_names != setup.planner.skeleton.dof_names:
                raise AerError(f"the session is for robot {setup.planner.skeleton.robot!r}, "
                               f"the bus config for {hw.robot!r}")
            from hardware.perform import PerformOptions, SteppedClock

            if not 0 < args.watchdog <= 2.54:
                raise InputError(SourceLocation("--watchdog"), f"--watchdog {args.watchdog:g}",
                                 "a time in (0, 2.54] s (the servos' Bus Watchdog range)")
            if args.reply_timeout is not None and not args.reply_timeout > 0:
                raise InputError(SourceLocation("--reply-timeout"),
                                 f"--reply-timeout {args.reply_timeout:g}", "a time > 0 s")
            bus_output = BusOutput(hw, args.port, rate_hz=rate, out=_say,
                                   options=PerformOptions(watchdog_s=args.watchdog,
                                                          reply_timeout_s=args.reply_timeout),
                                   clock=SteppedClock() if args.lockstep else None)
            stream_stop: str | None = None
            try:
                run_live(args.scene, bus_output, clock=bus_output.clock, **common)
            except StreamStopped as exc:  # the take is written, torque is off
                stream_stop = str(exc)
            return _live_report(args, sessions[0] if sessions else None, stop, {
                "skipped_rows": bus_output.skipped,
                "watchdog_tripped": list(bus_output.watchdog_tripped),
                "bus_stop_reason": bus_output.stop_reason or stream_stop,
                "bus_errors": list(bus_output.errors)})
        from sim.live_output import SimOutput

        output = SimOutput(args.robot or setup.planner.skeleton.robot, rate_hz=rate,
                           lockstep=False, view=args.view)
        run_live(args.scene, output, **common)
        return _live_report(args, sessions[0] if sessions else None, stop, {})
    finally:
        for src in inputs:  # the session closes them; this covers a failure before it
            with contextlib.suppress(OSError, AerError):
                src.close()


def _live_report(args: argparse.Namespace, session: Any, stop: Any,
                 bus: dict[str, Any]) -> int:
    """The session's summary (text, or JSON with ``--json``) and its exit code: 1 when rows
    were skipped, a bus watchdog tripped or the bus watch stopped the stream; else 130 when
    a signal ended it; else 0."""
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
    code = EXIT_CHECK if problems else 130 if stop.reason else EXIT_OK
    summary["exit_code"] = code
    if sys.stdout.isatty():
        _say("")  # end the status line
    if getattr(args, "json", False):
        _say(json.dumps(summary))
        for p in problems:
            _say(f"error: {p}", err=True)
        return code
    if session is not None:
        st = session.stats
        _say(f"{st.steps} steps, {st.events} events, {st.rejected} rejected by the planner, "
             f"{len(st.errors)} errors, {st.late_rows} late rows"
             + (f", {bus['skipped_rows']} late rows skipped" if "skipped_rows" in bus else "")
             + f"; take in {args.record}")
        for name, c in summary["inputs"].items():
            _say(f"  {name}: {c['received']} received, {c['accepted']} accepted, "
                 f"{c['malformed']} malformed, {c['out_of_range']} out of range, "
                 f"{c['unknown']} unknown, {c['rate_limited']} rate-limited, "
                 f"{c['unauthorised']} unauthorised, {c['over_bound']} dropped by the "
                 f"per-cycle bound, {c['kernel_dropped']} lost in the kernel (busiest poll "
                 f"{c['busiest_poll']} messages)")
    if stop.reason:
        _say(f"stopped by {stop.reason}: soft stop, torque off")
    for p in problems:
        _say(f"error: {p}", err=True)
    return code


def cmd_tension_scale(args: argparse.Namespace) -> int:
    from aer_robot.skeleton import load_skeleton
    from sim.calibrate import calibration_chart, plot_calibration, write_tension_scale

    sk = load_skeleton(args.robot)
    for j in args.joints or ():
        if j not in sk.dof_index_map:
            raise InputError(SourceLocation("--joints"), f"joint {j!r}",
                             f"a joint of {sk.robot}", suggestion=_suggest(j, sk.dof_names))
    chart = calibration_chart(args.robot, joints=args.joints)
    path = write_tension_scale(chart, args.output)
    print(f"tension scale for {len(chart.joints)} joints of {chart.robot} -> {path}")
    if args.plot:
        print(f"calibration chart -> {plot_calibration(chart, args.plot)}")
    return EXIT_OK


def cmd_sample(args: argparse.Namespace) -> int:
    if not 0.0 < args.rate <= MAX_SAMPLE_RATE_HZ:  # also refuses nan
        raise InputError(SourceLocation("--rate"), f"--rate {args.rate:g}",
                         f"a rate in (0, {MAX_SAMPLE_RATE_HZ:g}] Hz")
    brep = load_plan(args.plan)
    rows = brep.duration_s * args.rate
    if rows > MAX_SAMPLE_ROWS:
        raise InputError(SourceLocation("--rate"), f"{rows:.0f} samples ({brep.duration_s:g} s "
                         f"at {args.rate:g} Hz)", f"at most {MAX_SAMPLE_ROWS} rows: a lower "
                         "--rate")
    s = brep.sample_rate(args.rate)
    n = len(brep.skeleton.track_names) if args.signals else s.n_dofs
    cols = ["t", *s.tracks[:n]]
    data = np.column_stack([s.times_s, s.value[:, :n]])
    with args.output.open("w", encoding="utf-8") as f:
        f.write(",".join(cols) + "\n")
        np.savetxt(f, data, delimiter=",", fmt="%.9g")
    print(f"{len(s.times_s)} samples x {n} tracks at {args.rate:g} Hz -> {args.output}")
    return EXIT_OK


def _explain_element(brep: BRep, e: TransitionElement) -> dict[str, Any]:
    return {
        "label": str(e.label), "start_s": e.start_s, "duration_s": e.duration_s,
        "hold_s": e.hold_s, "end_s": e.end_s, "start_value": brep.start_value(e),
        "value": e.value, "curve": list(e.curve.as_tuple()),
        "tension": [e.start_tension, e.end_tension], "damping": [e.start_damping,
                                                                   e.end_damping],
        "base": {"start_s": e.tags.get("base_start_s"), "duration_s": e.base_duration_s,
                 "hold_s": e.base_hold_s},
        "provenance": {k: [p.to_json() for p in v] for k, v in e.provenance.items()},
    }


def cmd_explain(args: argparse.Namespace) -> int:
    if args.at is not None and not math.isfinite(args.at):
        raise InputError(SourceLocation("--at"), f"--at {args.at}", "a time in seconds")
    brep = load_plan(args.plan)
    if args.dof not in brep.tracks:
        raise InputError(SourceLocation("--dof"), f"track {args.dof!r}",
                         f"a DOF or signal of {brep.skeleton.robot}",
                         suggestion=_suggest(args.dof, brep.tracks))
    track = brep.tracks[args.dof]
    if args.at is None:
        chosen = list(track)
    else:
        active = [e for e in track if e.start_s <= args.at < e.end_s]
        before = [e for e in track if e.end_s <= args.at]
        chosen = active or before[-1:]
    out = [_explain_element(brep, e) for e in chosen]
    if args.json:
        print(json.dumps(out, indent=1))
        return EXIT_OK
    if not out:
        print(f"{args.dof}: no element acts at {args.at} s; it rests at "
              f"{brep.skeleton.rest_value(args.dof):.3f}")
        return EXIT_OK
    for d in out:
        at = args.at
        phase = ""
        if at is not None:
            if at < d["start_s"] + d["duration_s"]:
                phase = " (moving)"
            elif at < d["end_s"]:
                phase = " (holding)"
            else:
                phase = " (finished; the track holds its value)"
        print(f"{args.dof} {d['label']}{phase}")
        print(f"  moves {d['start_value']:.3f} -> "
              f"{'stays' if d['value'] is None else format(d['value'], '.3f')} from "
              f"{d['start_s']:.3f} s for {d['duration_s']:.3f} s, holds {d['hold_s']:.3f} s")
        b = d["base"]
        if b["start_s"] is not None:
            print(f"  base layout: start {b['start_s']:.3f} s, duration {b['duration_s']:.3f} s,"
                  f" hold {b['hold_s']:.3f} s")
        for attr, provs in sorted(d["provenance"].items()):
            print(f"  {attr}:")
            for prop, channel, level, params in provs:
                print(f"    {prop:<22} {channel:<24} {level:<22} {params}")
    return EXIT_OK


def _suggest(word: str, choices: Any) -> str | None:
    from aer_robot.errors import did_you_mean

    return did_you_mean(word, list(choices))


def cmd_properties(args: argparse.Namespace) -> int:
    from aer_robot.scene import shipped_registry

    reg = shipped_registry()
    if args.markdown:
        print(properties_markdown())
        return EXIT_OK
    for cls in reg.classes():
        params = " ".join(p.name if not p.optional else f"[{p.name}]" for p in cls.params)
        merges = "/".join(c.value for c in cls.combine_types)
        print(f"{cls.name:<24} {cls.category.value:<14} {merges:<12} {params}")
    return EXIT_OK


def properties_markdown() -> str:
    """The property reference, generated from the registry so it cannot drift."""
    from aer_robot.scene import shipped_registry

    lines = ["# Property reference", "",
             "Generated by `aer properties --markdown` from the property registry.", ""]
    for cls in shipped_registry().classes():
        lines.append(f"## {cls.name}")
        lines.append("")
        if cls.aliases:
            lines.append(f"Aliases: {', '.join(cls.aliases)}.  ")
        lines.append(f"Category: {cls.category.value} · acts at: {cls.min_level.name.lower()} "
                     f"· merges: {', '.join(c.value for c in cls.combine_types)}"
                     f"{'' if cls.combinable else ' (not combined: each applies)'}")
        lines.append("")
        lines.append(cls.doc or "(no description)")
        lines.append("")
        if cls.params:
            lines.append("| parameter | kind | default | meaning |")
            lines.append("|---|---|---|---|")
            for p in cls.params:
                kind = p.kind + (f": {', '.join(p.choices)}" if p.choices else "")
                default = "" if not p.optional else repr(p.default)
                lines.append(f"| {p.name} | {kind} | {default} | {p.doc} |")
            lines.append("")
    return "\n".join(lines)


COMMANDS = {"plan": cmd_plan, "sample": cmd_sample, "explain": cmd_explain,
            "properties": cmd_properties, "rehearse": cmd_rehearse, "demo": cmd_demo,
            "tension-scale": cmd_tension_scale, "compare": cmd_compare,
            "shape": cmd_shape, "live": cmd_live}


def _quiet_broken_pipe() -> int:
    """The reader of our output went away (``aer ... | head``): stop quietly. Standard
    output is pointed at /dev/null so the interpreter's last flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, io.UnsupportedOperation):  # stdout without a descriptor
        pass
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        func = getattr(args, "func", None)
        result = int(func(args)) if func is not None else COMMANDS[args.command](args)
        sys.stdout.flush()
        return result
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except OSError as exc:
        if exc.filename is None:
            raise
        # a file the user named cannot be written or read (a missing folder, no permission)
        print(f"error: {exc.filename}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_INPUT
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except PlanError as exc:
        print(f"error: cannot plan: {exc}", file=sys.stderr)
        return EXIT_PLAN
    except AerError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except _device_errors() as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_ERROR


def _device_errors() -> type[Exception]:
    """The root of the Dynamixel device layer's errors (that layer imports nothing of AER, so
    they are no AerError), imported only when an exception gets this far."""
    from hardware.dynamixel.errors import DeviceError

    return DeviceError


if __name__ == "__main__":
    sys.exit(main())
