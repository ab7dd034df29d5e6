"""``aer rehearse``, ``aer demo``, ``aer compare``: rehearse before performing (thesis 7.5).

Plan (or read) a scene, rehearse it in MuJoCo (dynamic, kinematic), validate it and keep
the verdict for ``aer perform`` (``aer_robot.sim.validation_store``); ``--watch`` is 7.1's
perform-review-update loop. ``--mode servo`` is the hardware layer's: it is found through
the ``aer_robot.rehearsal_modes`` entry point, so sim imports nothing of hardware.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from aer_robot.brep import BRep
from aer_robot.cli.common import (
    EXIT_CHECK,
    EXIT_OK,
    FORMATTER,
    HIDDEN_ALIASES,
    SubParsers,
    add_out,
)
from aer_robot.errors import AerError, InputError, SourceLocation
from aer_robot.planning import plan_or_load, plan_scene

#: the entry-point group of rehearsal modes other layers add: ``mode = "module:function"``,
#: the function taking the plan and the parsed arguments and returning an exit code
REHEARSAL_MODES_GROUP = "aer_robot.rehearsal_modes"


#: the rehearsal mode of ``rehearse``, ``demo`` and ``compare`` when none is given
REHEARSAL_MODE = "dynamic"


def add_variant_options(p: argparse.ArgumentParser, each: str = "") -> None:
    """``--sketch`` and ``--edits``, as ``aer plan`` takes them."""
    more = f"; {each}" if each else ""
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH",
                   help=f"character sketch to layer (repeatable{more}; aer list sketches): "
                        "old_man, energetic, dejected or a .sketch file (default: none)")
    p.add_argument("--edits", action="append", default=[], metavar="PATH",
                   help=f"animator edits file to layer last (repeatable{more}; default: "
                        "none)")


def add_rehearsal_options(p: argparse.ArgumentParser) -> None:
    """The options of ``rehearse`` and ``demo``: mode, ground, actuator, balance."""
    p.add_argument("--mode", choices=("dynamic", "kinematic", "servo"), default=REHEARSAL_MODE,
                   help="physics with antagonistic actuators (default), kinematic playback, or "
                        "servo: the servos' own firmware model driven by the register values "
                        "the streamer would send (predicts the real robot)")
    p.add_argument("--ground", choices=("floor", "sticky"), default="floor",
                   help="floor (default): the plain floor with the robot config's friction "
                        "and the thesis's feedback balance (7.5.1), the only verdict aer "
                        "perform accepts; sticky welds the feet where they stand (7.7), for "
                        "exploration only")
    p.add_argument("--actuator", choices=("antagonistic", "pd"), default="antagonistic",
                   help="dynamic mode's joint actuator: the thesis's antagonistic springs "
                        "(6.3) or a plain PD servo")
    p.add_argument("--servo-mode", choices=("position", "current"), default="position",
                   help="servo model: position mode (back-EMF damping, the default) or "
                        "current mode (back-EMF compensated: loose joints sway)")
    p.add_argument("--no-balance", action="store_true",
                   help="dynamic mode: no balance controller on the legs (7.5.1 on the "
                        "floor, 5.3 on sticky ground)")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress lines (they go to standard error)")


def video_size(text: str) -> tuple[int, int]:
    """``--size WIDTHxHEIGHT``: even pixel counts from 16 to 4096 (H.264's 4:2:0)."""
    w, sep, h = text.lower().partition("x")
    if sep and w.isdigit() and h.isdigit():
        width, height = int(w), int(h)
        if all(16 <= v <= 4096 and v % 2 == 0 for v in (width, height)):
            return width, height
    raise argparse.ArgumentTypeError(
        f"found {text!r}, expected WIDTHxHEIGHT in pixels, each even and from 16 to 4096 "
        "(e.g. 640x480)")


def add_video_options(p: argparse.ArgumentParser) -> None:
    """The video's camera and size (``--video``, ``-o DIR``, ``aer demo``)."""
    p.add_argument("--camera", default="auto", metavar="NAME",
                   help="a camera of the robot's model, or auto (default: a free camera "
                        "that frames the robot and follows its centre of mass)")
    p.add_argument("--size", type=video_size, default=(640, 480), metavar="WxH",
                   help="video size in pixels (default 640x480)")


def register(sub: SubParsers) -> None:
    """Add ``rehearse``, ``demo`` and ``compare`` to ``aer``."""
    p = sub.add_parser(
        "rehearse", help="rehearse a scene or plan in MuJoCo and validate it",
        formatter_class=FORMATTER,
        epilog="examples:\n  aer rehearse greeting --sketch dejected -o out/\n"
               "  aer rehearse plan.json --mode kinematic --video out.mp4")
    p.add_argument("scene", help="scene file or shipped scene name (aer list scenes), or a "
                   "plan JSON")
    add_variant_options(p)
    p.add_argument("--robot", default=None, metavar="NAME_OR_TOML",
                   help="robot name (aer list robots) or config TOML (default: the scene's, "
                        "else aer_humanoid)")
    add_rehearsal_options(p)
    video = p.add_argument("--video", "--render", dest="render", type=Path, default=None,
                           metavar="OUT.mp4", help="write a video of the rehearsal (offscreen, "
                           "MUJOCO_GL=egl) with its timecode and the actions playing; "
                           "formerly --render, still accepted until the next release")
    setattr(video, HIDDEN_ALIASES, ("--render",))
    add_out(p, "write report.html, report.json, summary.txt, trajectory.csv, plots, contact "
            "sheet and video (rehearsal.mp4, or the --video file; none with --no-video) "
            "into DIR", old=("--report",), metavar="DIR", dest="report")
    add_video_options(p)
    p.add_argument("--no-video", action="store_true", help="-o DIR without the video")
    p.add_argument("--export", type=Path, default=None, metavar="FILE.mcap|FILE.csv",
                   help="write the trajectory as MCAP (Foxglove: a channel per joint, "
                        "/com, /balance, /actions) or CSV, chosen by the suffix")
    p.add_argument("--json", action="store_true", help="print report.json instead of a summary")
    p.add_argument("--view", action="store_true",
                   help="replay the rehearsal in the MuJoCo viewer (needs a display)")
    p.add_argument("--watch", action="store_true",
                   help="re-plan and re-rehearse whenever the scene, an action file, a "
                        "sketch or an edit file changes (Ctrl-C stops; use --mode kinematic "
                        "for sub-second turnaround)")
    p.set_defaults(func=cmd_rehearse)

    p = sub.add_parser(
        "demo", help="rehearse a shipped demo scene and write video, plots and report",
        formatter_class=FORMATTER,
        epilog="examples:\n  aer demo                   the greeting on aer_humanoid\n"
               "  aer demo greeting --sketch old_man -o demo-old-man")
    p.add_argument("name", nargs="?", default="greeting",
                   help="shipped scene (aer list scenes; default greeting)")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH",
                   help="character sketch to layer (repeatable; aer list sketches; default: "
                        "none)")
    add_out(p, "output folder (default ./aer-demo/NAME)", metavar="DIR")
    add_rehearsal_options(p)
    add_video_options(p)
    p.add_argument("--no-video", action="store_true", help="skip the MP4")
    p.add_argument("--json", action="store_true", help="print the report and paths as JSON")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser(
        "compare", help="one scene under several sketches or edit sets, side by side",
        formatter_class=FORMATTER,
        epilog="example:\n  aer compare greeting --sketch old_man --sketch energetic "
               "-o cmp/\n\nEach --sketch and each --edits is one variant; the plain "
               "scene is the first\nunless --no-base.")
    p.add_argument("scene", help="scene file or shipped scene name (aer list scenes)")
    add_variant_options(p, each="each is one variant")
    p.add_argument("--no-base", action="store_true", help="leave out the plain scene")
    p.add_argument("--mode", choices=("dynamic", "kinematic"), default=REHEARSAL_MODE,
                   help="rehearsal mode of every variant, as aer rehearse's (kinematic "
                        "playback follows the plan exactly: its tracking column is 0)")
    add_out(p, "folder for compare.mp4, compare_sheet.png, compare.json and compare.md",
            required=True, metavar="DIR")
    p.add_argument("--no-video", action="store_true", help="skip compare.mp4")
    p.add_argument("--no-progress", action="store_true",
                   help="no progress lines (they go to standard error)")
    p.add_argument("--json", action="store_true", help="print the table and paths as JSON")
    p.set_defaults(func=cmd_compare)


def _rehearse_and_report(brep: BRep, args: argparse.Namespace, out_dir: Path | None,
                         video: Path | bool) -> tuple[Any, Any, dict[str, Path]]:
    from aer_robot.sim.balance_control import balance_controllers
    from aer_robot.sim.render import write_report_dir, write_video
    from aer_robot.sim.simulate import rehearse
    from aer_robot.sim.validate import validate
    from aer_robot.sim.validation_store import record_verdict

    robot = brep.meta.get("robot_config") or brep.skeleton.robot
    controllers = [] if args.no_balance else balance_controllers(brep, robot, args.mode,
                                                                 args.ground)
    rehearsal = rehearse(brep, robot, args.mode, ground=args.ground, actuator=args.actuator,
                         servo_mode=args.servo_mode, controllers=controllers,
                         progress=not args.no_progress and sys.stderr.isatty())
    report = validate(rehearsal)
    record_verdict(report.plan_hash, report.robot_hash, report.to_json())
    from aer_robot.sim.report_html import write_report_html

    camera = getattr(args, "camera", "auto")
    width, height = getattr(args, "size", (640, 480))
    if out_dir is not None or video is not False:
        from aer_robot.sim.render import check_camera

        check_camera(rehearsal, camera)  # before any file is written
    paths: dict[str, Path] = {}
    if out_dir is not None:
        paths = write_report_dir(rehearsal, report, out_dir, video=video is True,
                                 camera=camera, brep=brep, width=width, height=height)
    if isinstance(video, Path):
        paths["video"] = write_video(rehearsal, video, camera=camera, brep=brep, width=width,
                                     height=height)
    if getattr(args, "export", None) is not None:
        from aer_robot.sim.render import export_trajectory

        paths["export"] = export_trajectory(rehearsal, args.export, brep=brep)
    if out_dir is not None:
        paths["page"] = write_report_html(out_dir, report.to_json(), brep, paths, rehearsal)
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


def _progress(args: argparse.Namespace, text: str) -> None:
    """A progress line on standard error (the result stays alone on standard output);
    none with ``--no-progress`` or ``--json``."""
    if not getattr(args, "no_progress", False) and not getattr(args, "json", False):
        print(text, file=sys.stderr, flush=True)


def _rehearse_servo(brep: BRep, args: argparse.Namespace) -> int:
    """``--mode servo``: the servo firmware model, which the hardware layer provides."""
    found = [ep for ep in entry_points(group=REHEARSAL_MODES_GROUP) if ep.name == "servo"]
    if not found:
        raise AerError("--mode servo needs the hardware layer's servo-mode rehearsal "
                       f"(entry point 'servo' in {REHEARSAL_MODES_GROUP!r}); reinstall "
                       "aer-robot")
    mode: Callable[[BRep, argparse.Namespace], int] = found[0].load()
    return int(mode(brep, args))


def cmd_rehearse(args: argparse.Namespace) -> int:
    if args.mode == "servo":
        return _rehearse_servo(plan_or_load(args.scene, args.sketch, args.edits, args.robot),
                               args)
    if args.watch:
        try:
            return watch(args, on_event=_print_event)
        except KeyboardInterrupt:
            return EXIT_OK
    if args.export is not None and args.export.suffix.lower() not in (".mcap", ".csv"):
        raise InputError(SourceLocation("--export"), f"{str(args.export)!r}",
                         "a file name ending in .mcap or .csv")
    brep = plan_or_load(args.scene, args.sketch, args.edits, args.robot)
    # --report includes the video: the --render file when given, else rehearsal.mp4
    video: Path | bool = args.render if args.render else (
        args.report is not None and not args.no_video)
    _progress(args, f"rehearsing {args.scene} ({args.mode})"
              + (f", then the report into {args.report}" if args.report else "")
              + (f", then rendering {video}" if isinstance(video, Path) else "") + " ...")
    rehearsal, report, paths = _rehearse_and_report(brep, args, args.report, video)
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
                         "a desktop session; use --video OUT.mp4 or -o DIR here")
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
        print(f"wrote {out / 'plan.json'}", flush=True)
        print(f"planned {args.name} on {brep.skeleton.robot}: {brep.duration_s:.1f} s; "
              f"rehearsing ({args.mode}), then the report"
              f"{'' if args.no_video else ' and video'} into {out} ...", flush=True)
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
    from aer_robot.sim.compare import Variant, compare

    specs: list[tuple[str, list[str], list[str]]] = []
    if not args.no_base:
        specs.append(("base", [], []))
    specs += [(f"sketch {Path(s).stem}", [s], []) for s in args.sketch]
    specs += [(f"edits {Path(e).name}", [], [e]) for e in args.edits]
    variants = []
    for k, (label, sk, ed) in enumerate(specs, 1):
        _progress(args, f"planning variant {k}/{len(specs)}: {label} ...")
        variants.append(Variant(label, plan_scene(args.scene, sk, ed, None)))
    result = compare(variants, args.out, mode=args.mode, video=not args.no_video,
                     on_progress=lambda text: _progress(args, text))
    if args.json:
        print(json.dumps({"variants": [m.__dict__ for m in result["table"]],
                          "paths": {k: str(v) for k, v in result["paths"].items()}}, indent=1))
    else:
        print(result["markdown"])
        for name, path in result["paths"].items():
            print(f"{name}: {path}")
    return EXIT_OK
