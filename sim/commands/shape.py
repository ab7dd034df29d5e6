"""``aer shape`` and ``aer tension-scale``: shape sets solved (thesis 5.5.1, 9.1) and the
calibrated tension scale of 6.3.5, both on the robot's MuJoCo model.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from aer_robot.cli.common import (
    EXIT_OK,
    FORMATTER,
    SubParsers,
    add_out,
    is_stdout,
    suggest,
    write_text_out,
)
from aer_robot.errors import InputError, SourceLocation

#: ``aer shape --target``: coordinates within this many metres of the origin
MAX_TARGET_M = 100.0


def register(sub: SubParsers) -> None:
    """Add ``tension-scale`` and ``shape`` to ``aer``."""
    p = sub.add_parser(
        "tension-scale", help="calibration charts and a normalised tension scale (6.3.5)",
        formatter_class=FORMATTER,
        epilog="example:\n  aer tension-scale --robot aer_torso -o aer_torso.tension.toml "
               "--plot chart.png\n\nPoint a robot config's [tension] scale_file at the "
               "result to use\nlevels (very_loose ... very_tense) in SetTension lines.")
    p.add_argument("--robot", default="aer_torso", metavar="NAME_OR_TOML",
                   help="robot name or config TOML; a floating base is pinned at its "
                        "standing pose (the thesis calibrates its torso skeleton)")
    add_out(p, "tension scale TOML to write", required=True, old=("--output",),
            metavar="TOML", dest="output")
    p.add_argument("--plot", type=Path, default=None, metavar="PNG",
                   help="calibration chart PNG")
    p.add_argument("--joints", nargs="*", default=None, help="joints (default: upper body)")
    p.set_defaults(func=cmd_tension_scale)

    p = sub.add_parser(
        "shape", help="solve a shape set and print its low-level parameters (5.5.1, 9.1)",
        formatter_class=FORMATTER,
        epilog="example:\n  aer shape keen_reach --intensity 0.7 --target 0.3 -0.2 0.9 "
               "> keen.shp\n\nThe output is a posture file: copy it into a sketch's "
               "default posture or a\nSetPosture and fine-tune the low-level values.")
    p.add_argument("shape_set", help="shape set name (aer list shapesets) or file")
    p.add_argument("--intensity", type=float, required=True,
                   help="0 neutral .. 1 the full shape set")
    p.add_argument("--target", type=float, nargs=3, default=None, metavar=("X", "Y", "Z"),
                   help="the reach or gaze target, m (default: the shape set's own)")
    p.add_argument("--frame", choices=("robot", "thesis"), default="robot",
                   help="target in the robot's world frame (m) or the thesis's frame")
    p.add_argument("--robot", default="aer_humanoid", metavar="NAME_OR_TOML",
                   help="robot name (aer list robots) or config TOML")
    add_out(p, "posture file to write", metavar="FILE.shp", default="-", stdout=True)
    p.add_argument("--json", action="store_true", help="the posture text inside JSON")
    p.set_defaults(func=cmd_shape)


def cmd_tension_scale(args: argparse.Namespace) -> int:
    from aer_robot.robot_config import load_robot_config
    from aer_robot.sim.calibrate import calibration_chart, plot_calibration, write_tension_scale

    config = load_robot_config(args.robot)  # --robot read once, the object passed on
    sk = config.skeleton
    for j in args.joints or ():
        if j not in sk.dof_index_map:
            raise InputError(SourceLocation("--joints"), f"joint {j!r}",
                             f"a joint of {sk.robot}", suggestion=suggest(j, sk.dof_names))
    chart = calibration_chart(config, joints=args.joints)
    path = write_tension_scale(chart, args.output)
    print(f"tension scale for {len(chart.joints)} joints of {chart.robot} -> {path}")
    if chart.base_pinned:
        print(f"the floating base was pinned: {chart.root_body} held at the model's standing "
              f"pose, as on a torso stand (it moved {chart.base_drift_m:.1e} m)")
    if args.plot:
        print(f"plotting the calibration chart {args.plot} ...", flush=True)
        print(f"wrote {plot_calibration(chart, args.plot)}")
    return EXIT_OK


def cmd_shape(args: argparse.Namespace) -> int:
    from aer_robot.sim.shape.refine import posture_text
    from aer_robot.sim.shape.shapesets import ShapeSetError, load_shape_set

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
        text = json.dumps({"shape_set": args.shape_set, "intensity": args.intensity,
                           "target": args.target, "robot": args.robot, "posture": text}) + "\n"
    where = write_text_out(args.out, text)
    if not is_stdout(args.out):
        print(f"wrote {where}")
    return EXIT_OK
