"""``aer pose ROBOT -o FILE.act``: pose the robot by hand in MuJoCo's viewer (issue 15.3;
thesis 7.3.2: actions as key poses); :mod:`aer_robot.sim.pose` holds the robot and writes the poses.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from aer_robot.cli.common import EXIT_OK, FORMATTER, SubParsers, say
from aer_robot.errors import InputError, SourceLocation
from aer_robot.stop_signals import StopSignals


def register(sub: SubParsers) -> None:
    """Add ``pose`` to ``aer``."""
    p = sub.add_parser(
        "pose", help="pose the robot by hand in the MuJoCo viewer; P appends the pose to an "
        "action file", formatter_class=FORMATTER,
        description="Open the robot in MuJoCo's viewer, held in place (no gravity, the base "
        "pinned, the joints damped: a dragged limb stays where it is left). Double-click a "
        "body and Ctrl + right drag to pull it (Ctrl + left drag turns it); P appends the "
        "present pose to FILE.act as a <Pose> of dof lines (rad, 3 decimals, within the "
        "joint limits; the joints that left their rest or that an earlier pose wrote). "
        "Close the window (or send any terminating signal: Ctrl-C, SIGTERM, SIGHUP) to "
        "end. The file is an action file (docs/formats.md): add it to "
        "a scene's actions.",
        epilog="example:\n  aer pose aer_torso -o my_pose.act --action my_pose")
    p.add_argument("robot", help="robot name (aer list robots) or config TOML")
    p.add_argument("-o", "--out", type=Path, default=Path("posed.act"), metavar="FILE.act",
                   help="the action file to write (rewritten whole at each pose)")
    p.add_argument("--action", default="posed", metavar="NAME",
                   help="the action's name in the file")
    p.add_argument("--force", action="store_true", help="replace FILE.act if it exists")
    p.set_defaults(func=cmd_pose)


def cmd_pose(args: argparse.Namespace) -> int:
    from aer_robot.formats.lexer import NAME_RE
    from aer_robot.sim.live_output import require_display
    from aer_robot.sim.pose import PoseSession, check_out

    if not NAME_RE.match(args.action):
        raise InputError(SourceLocation("--action"), repr(args.action),
                         "an action name (letters, digits, _ . -)")
    check_out(args.out, force=args.force)
    # every terminating signal (SIGINT, SIGTERM, SIGHUP, ...) ends the session as closing
    # the window does: the poses so far are in the file (rewritten at each), then exit
    # 128 + the signal's number (README, "Exit codes")
    with StopSignals(defer=True) as stop:
        session = PoseSession(args.robot, args.out, action=args.action, on_log=say)
        stop.attach(session)
        require_display("aer pose")  # after the robot loaded: its errors come first
        n = session.run()
    if stop.reason is not None:
        say(f"ended by {stop.reason}: {n} poses in {args.out}" if n else
            f"ended by {stop.reason}: no pose written")
        return stop.exit_code
    say(f"{n} poses in {args.out}" if n else "no pose written")
    return EXIT_OK
