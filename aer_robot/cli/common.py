"""What every layer's commands share: exit codes, printing, option helpers.

The exit codes (README, "Exit codes"): 0 ok, 1 a check failed, 2 bad input, 3 the planner
cannot honour a request, 4 another error, 128 + N ended by signal N (130 for Ctrl-C).
Commands return one of the first two; :func:`aer_robot.cli.main` maps errors to the rest.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterable
from typing import Any

from aer_robot.errors import did_you_mean

EXIT_OK, EXIT_CHECK, EXIT_INPUT, EXIT_PLAN, EXIT_ERROR = 0, 1, 2, 3, 4
#: a parsed command line -> its exit code (``args.func``)
Command = Callable[[argparse.Namespace], int]
#: the subparser set of ``aer`` (``ArgumentParser.add_subparsers()``)
SubParsers = Any
#: what an ``aer_robot.commands`` entry point names: adds commands to ``aer``'s subparsers
Register = Callable[[SubParsers], None]

FORMATTER = argparse.RawDescriptionHelpFormatter


def suggest(word: str, choices: Iterable[str]) -> str | None:
    """The did-you-mean of ``word`` among ``choices``."""
    return did_you_mean(word, list(choices))


def say(text: str, *, err: bool = False) -> None:
    """Print, never raising: after a SIGHUP the terminal may be gone, and the clean-up
    (soft stop, torque off, the take) must not fail on a print."""
    with contextlib.suppress(OSError, ValueError):
        if sys.stdout.isatty():  # over the status line, not after it
            sys.stdout.write("\r\x1b[K")
        print(text, file=sys.stderr if err else sys.stdout, flush=True)


def add_plan_inputs(p: argparse.ArgumentParser) -> None:
    """The scene, sketches, edits and robot that ``aer plan`` takes."""
    p.add_argument("scene", help="scene file, or the name of a shipped scene (e.g. greeting)")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH",
                   help="character sketch to layer (repeatable): old_man, energetic, "
                        "dejected or a .sketch file")
    p.add_argument("--edits", action="append", default=[], metavar="PATH",
                   help="animator edits file to layer last (repeatable)")
    p.add_argument("--robot", default=None,
                   help="robot name or config TOML (default: the scene's, else aer_humanoid)")
    p.add_argument("--allow-missing", action="store_true",
                   help="plan even if the robot performs less than half of the scene's DOF "
                        "entries (else exit 2 naming the DOFs it lacks)")


__all__ = ["EXIT_CHECK", "EXIT_ERROR", "EXIT_INPUT", "EXIT_OK", "EXIT_PLAN", "FORMATTER",
           "Command", "Register", "SubParsers", "add_plan_inputs", "say", "suggest"]
