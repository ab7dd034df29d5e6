"""What every layer's commands share: exit codes, printing, option helpers.

The exit codes (README, "Exit codes"): 0 ok, 1 a check failed, 2 bad input, 3 the planner
cannot honour a request, 4 another error, 128 + N ended by signal N (130 for Ctrl-C).
Commands return one of the first two; :func:`aer_robot.cli.main` maps errors to the rest.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from aer_robot.errors import did_you_mean

EXIT_OK, EXIT_CHECK, EXIT_INPUT, EXIT_PLAN, EXIT_ERROR = 0, 1, 2, 3, 4
#: a parsed command line -> its exit code (``args.func``)
Command = Callable[[argparse.Namespace], int]
#: the subparser set of ``aer`` (``ArgumentParser.add_subparsers()``)
SubParsers = Any
#: what an ``aer_robot.commands`` entry point names: adds commands to ``aer``'s subparsers
Register = Callable[[SubParsers], None]

#: the name an output option had before the one naming (``-o/--out``), kept for one
#: release and hidden from ``--help`` (README, "Output options")
HIDDEN_ALIASES = "aer_hidden_aliases"


class Formatter(argparse.RawDescriptionHelpFormatter):
    """``aer``'s help: descriptions and epilogs as written, every option's default shown
    (``(default: X)`` unless its help already says what the default is), and the old names
    of renamed options left out of the listing (they still parse)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        if (text and text is not argparse.SUPPRESS and "default" not in text.lower()
                and action.option_strings and default not in (None, False, [], "")
                and default is not argparse.SUPPRESS
                and not isinstance(action, argparse._VersionAction)):
            shown = default if not isinstance(default, list) else " ".join(map(str, default))
            text += f" (default: {shown})".replace("%", "%%")
        return text

    def _format_action_invocation(self, action: argparse.Action) -> str:
        hidden = getattr(action, HIDDEN_ALIASES, ())
        if not hidden:
            return super()._format_action_invocation(action)
        shown = [s for s in action.option_strings if s not in hidden]
        copy = argparse.Action(shown, action.dest, nargs=action.nargs, metavar=action.metavar)
        return super()._format_action_invocation(copy)


FORMATTER = Formatter


class Parser(argparse.ArgumentParser):
    """Every ``aer`` parser and subparser: :class:`Formatter` whatever formatter a layer
    passes (so each command shows its defaults)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs["formatter_class"] = Formatter
        super().__init__(*args, **kwargs)


#: ``-o -``: the output goes to standard output (where it is text)
STDOUT = "-"


def add_out(p: argparse.ArgumentParser, help: str, *, required: bool = False,
            old: Sequence[str] = (), metavar: str = "FILE", default: Any = None,
            stdout: bool = False, dest: str = "out") -> argparse.Action:
    """The command's output file or folder, ``-o/--out`` on every command. ``old`` are the
    names it had (``--output``, ``--report``, ...), still accepted for one release but not
    listed; ``stdout``: ``-o -`` writes the (text) output to standard output; ``dest``: the
    attribute it sets (``out``)."""
    text = help + (" ('-': standard output)" if stdout else "")
    if old:
        text += f"; formerly {'/'.join(old)}, still accepted until the next release"
    a = p.add_argument("-o", "--out", *old, dest=dest, required=required, metavar=metavar,
                       default=default, help=text, type=str if stdout else Path)
    setattr(a, HIDDEN_ALIASES, tuple(old))
    return a


def is_stdout(out: object) -> bool:
    """Whether an ``-o`` value is ``-`` (standard output)."""
    return str(out) == STDOUT


def write_text_out(out: str | Path, text: str) -> str:
    """Write ``text`` to the ``-o`` file, or to standard output for ``-``; where it went
    (for the summary line, which then goes to standard error)."""
    if is_stdout(out):
        sys.stdout.write(text)
        sys.stdout.flush()
        return "standard output"
    Path(out).write_text(text, encoding="utf-8")
    return str(out)


def wrote(path: object, what: str = "wrote", *, err: bool = False) -> None:
    """One written file's path, printed as it is written (``wrote plot.png``)."""
    say(f"{what} {path}", err=err)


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
    p.add_argument("scene", help="scene file, or the name of a shipped scene (e.g. greeting; "
                   "aer list scenes)")
    p.add_argument("--sketch", action="append", default=[], metavar="NAME_OR_PATH",
                   help="character sketch to layer (repeatable; aer list sketches): "
                        "old_man, energetic, dejected or a .sketch file (default: none)")
    p.add_argument("--edits", action="append", default=[], metavar="PATH",
                   help="animator edits file to layer last (repeatable; default: none)")
    p.add_argument("--robot", default=None, metavar="NAME_OR_TOML",
                   help="robot name (aer list robots) or config TOML (default: the scene's, "
                        "else aer_humanoid)")
    p.add_argument("--allow-missing", action="store_true",
                   help="plan even if the robot performs less than half of the scene's DOF "
                        "entries (else exit 2 naming the DOFs it lacks)")


__all__ = ["EXIT_CHECK", "EXIT_ERROR", "EXIT_INPUT", "EXIT_OK", "EXIT_PLAN", "FORMATTER",
           "HIDDEN_ALIASES", "STDOUT", "Command", "Formatter", "Parser", "Register",
           "SubParsers", "add_out", "add_plan_inputs", "is_stdout", "say", "suggest",
           "write_text_out", "wrote"]
