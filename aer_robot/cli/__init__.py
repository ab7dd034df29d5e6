"""The ``aer`` command line on top of every layer: one parser, one error-to-exit-code map.

The core adds its commands (plan, sample, explain, properties); ``sim`` and ``hardware``
add theirs through the ``aer_robot.commands`` entry points (pyproject.toml), so no layer
below imports the command line and the core imports neither. Every project error derives
from :class:`~aer_robot.errors.AerError`, so :func:`main` maps them all without knowing
the layers: 0 ok, 1 a check failed, 2 bad input, 3 the planner cannot honour a request,
4 another error, 128 + N ended by signal N (130 Ctrl-C). README, "Exit codes".
"""

from __future__ import annotations

import argparse
import io
import os
import signal
import sys
from collections.abc import Sequence
from importlib.metadata import EntryPoint, entry_points

from aer_robot import __version__
from aer_robot.cli import listing as listing_commands
from aer_robot.cli import plan as plan_commands
from aer_robot.cli import properties as properties_commands
from aer_robot.cli.common import (
    EXIT_ERROR,
    EXIT_INPUT,
    EXIT_OK,
    EXIT_PLAN,
    Formatter,
    Parser,
    Register,
)
from aer_robot.errors import AerError, InputError, PlanError
from aer_robot.stop_signals import Interrupted, signal_exit_code

#: the entry-point group of command registrations: ``name = "module:register"``
COMMANDS_GROUP = "aer_robot.commands"
#: the layers' registrations come in this order (their commands in ``aer --help``), then
#: any other in name order
LAYER_ORDER = ("sim", "hardware")

EPILOG = """examples:
  aer plan greeting -o plan.json                 plan a shipped demo scene
  aer plan my.scene --sketch old_man --edits refine.edits -o plan.json
  aer sample plan.json --rate 100 -o traj.csv    joint angles (rad) at 100 Hz
  aer explain plan.json --dof r_elbow_pitch --at 2.5
  aer properties                                 every property with its parameters
  aer properties SetShake                        one property: parameters, defaults, meaning
  aer list scenes                                shipped scenes (actions, sketches, robots,
                                                 shapesets likewise)
  aer rehearse greeting -o out/                  simulate, validate, plots and video
  aer demo                                       the built-in demo, end to end
"""


def registrations() -> list[EntryPoint]:
    """The installed ``aer_robot.commands`` entry points, in :data:`LAYER_ORDER`."""
    def key(ep: EntryPoint) -> tuple[int, str]:
        rank = LAYER_ORDER.index(ep.name) if ep.name in LAYER_ORDER else len(LAYER_ORDER)
        return rank, ep.name

    unique = {ep.name: ep for ep in entry_points(group=COMMANDS_GROUP)}
    return sorted(unique.values(), key=key)


def build_parser() -> argparse.ArgumentParser:
    """``aer``'s parser: the core's commands and every installed layer's."""
    ap = Parser(
        prog="aer", description="Expressive, character-driven movement for servo robots "
        "(Neff's AER system): plan, rehearse and perform.",
        formatter_class=Formatter, epilog=EPILOG)
    ap.add_argument("--version", action="version", version=f"aer {__version__}",
                    help="print the version and exit")
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND",
                            parser_class=Parser)
    plan_commands.register(sub)
    for ep in registrations():
        register: Register = ep.load()
        register(sub)
    properties_commands.register(sub)  # the registry reference last, as before
    listing_commands.register(sub)
    return ap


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
    """Run one ``aer`` command; its exit code (README, "Exit codes")."""
    args = build_parser().parse_args(argv)
    try:
        result = int(args.func(args))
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
    except Interrupted as exc:
        print(f"interrupted ({exc})", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return signal_exit_code(signal.SIGINT)


__all__ = ["COMMANDS_GROUP", "EPILOG", "LAYER_ORDER", "build_parser", "main",
           "registrations"]
