"""``aer robot import|check``: bring your own robot (thesis 7.5 on a user's robot).

Registered by :func:`add_commands` through the ``robot`` entry point of
``aer_robot.commands``; each command sets its own ``func`` (returns the exit code: 0 ok,
1 a check failed, 2 bad input).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any


def add_commands(sub: Any) -> None:
    p = sub.add_parser("robot", help="bring your own robot: import a model, check a config",
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    rsub = p.add_subparsers(dest="robot_command", required=True, metavar="SUBCOMMAND")
    q = rsub.add_parser(
        "import", help="write a robot config (TOML) for an MJCF or URDF model",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  aer robot import op3/scene.xml -o myrobots --name op3 "
               "--servo-model XM430-W350 --baud 2000000")
    q.add_argument("model", type=Path, help="MJCF (with its includes; a scene is fine) or URDF")
    out = q.add_argument("-o", "--out", "--output", dest="output", type=Path, required=True,
                         metavar="DIR", help="folder to write the robot config into; "
                         "formerly --output, still accepted until the next release")
    out.aer_hidden_aliases = ("--output",)  # aer's help leaves the old name out
    q.add_argument("--name", default=None, help="robot name (default: the model file's)")
    g = q.add_mutually_exclusive_group()
    g.add_argument("--servos", type=Path, default=None, metavar="FILE",
                   help="pypot robot JSON (motors: id, type, offset, orientation, "
                        "angle_limit), or a TOML/CSV of joint id model")
    g.add_argument("--servo-model", default=None, metavar="M",
                   help="every joint is servo model M, IDs 1.. in joint order")
    q.add_argument("--protocol", type=int, choices=(1, 2), default=None,
                   help="the servos' protocol (default: their models' if they agree, else 2)")
    q.add_argument("--baud", type=int, default=None, metavar="B",
                   help="the bus's bit/s (default: 1000000)")
    q.set_defaults(func=_cmd_import)
    c = rsub.add_parser("check", help="check a robot config against its model; a picture sheet")
    c.add_argument("robot", help="robot config TOML (or a shipped robot name)")
    c.add_argument("--sheet", type=Path, default=None, metavar="OUT.png",
                   help="render the rest pose and each role moved by +0.3 rad")
    c.set_defaults(func=_cmd_check)


def _cmd_import(args: argparse.Namespace) -> int:
    from aer_robot.sim.robot_import.importer import import_robot

    result = import_robot(args.model, args.output, name=args.name, servos=args.servos,
                          servo_model_name=args.servo_model, protocol=args.protocol,
                          baud_bps=args.baud)
    for w in result.warnings:
        print(f"warning: {w}", file=sys.stderr)
    print(result.table)
    print(f"wrote {result.config}")
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    from aer_robot.sim.robot_import.check import check_robot

    notes: list[str] = []
    problems = check_robot(args.robot, sheet=args.sheet, notes=notes)
    for n in notes:
        print(f"note: {n}")
    for p in problems:
        print(p)
    if args.sheet is not None:
        print(f"wrote {args.sheet}")
    if not problems:
        print(f"{args.robot}: no problems found")
    return 1 if problems else 0


__all__ = ["add_commands"]
