"""Option checks of the hardware commands: bad values are refused before the bus opens.

Thesis 7.5 (perform on the robot): a command that switches torque on checks its options
first (exit 2) and arms the servos' bus watchdog; see docs/hardware.md, "Safety".
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from aer_robot.errors import InputError, SourceLocation

#: where a hardware command prints (``print`` with a flush; tests pass a list's append)
Out = Callable[[str], None]


def print_flush(s: str) -> None:
    print(s, flush=True)


class BadOption(Exception):
    """A bad option value, printed as ``error: OPTION VALUE: expected ...`` (exit 2)."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


def check(ok: bool, option: str, value: object, expected: str) -> None:
    if not ok:
        raise BadOption(f"{option} {value}: expected {expected}")


def positive(option: str, value: float | None, *, allow_none: bool = True,
              zero: bool = False) -> None:
    if value is None:
        check(allow_none, option, value, "a value")
        return
    good = math.isfinite(value) and (value >= 0 if zero else value > 0)
    check(good, option, value, "a number >= 0" if zero else "a number > 0")


def output_file(option: str, path: Path | None) -> None:
    if path is None:
        return
    check(not path.is_dir(), option, path, "a file name, not a folder")
    parent = path.parent if str(path.parent) else Path(".")
    check(parent.is_dir(), option, path, f"a file in an existing folder ({parent} does "
           "not exist)")


def input_file(option: str, path: Path | None) -> None:
    if path is not None:
        check(path.is_file(), option, path, "an existing file")


def check_watchdog(watchdog_s: float, rate_hz: float) -> None:
    """The bus watchdog must be armed (it is what stops the servos if this process
    stalls or dies), within the register's 20 ms x 1..127, and several control periods
    long (else it trips on an ordinary late cycle)."""
    lo = max(0.02, 3.0 / rate_hz)
    check(math.isfinite(watchdog_s) and lo - 1e-9 <= watchdog_s <= 2.54, "--watchdog",
           watchdog_s, f"{lo:g}..2.54 s (the servos' Bus Watchdog, 20 ms units, at least "
           f"3 control periods at {rate_hz:g} Hz; it cannot be switched off for a "
           "performance)")


def parse_ids(text: str | None) -> list[int] | None:
    """``1-30,40``: servo IDs 0-253; an InputError at --ids otherwise."""
    if not text:
        return None
    ids: list[int] = []
    for part in text.split(","):
        a, _, b = part.strip().partition("-")
        if not a.isdigit() or (b and not b.isdigit()) or not 0 <= int(a) <= int(b or a) <= 253:
            raise InputError(SourceLocation("--ids"), f"{part!r} in --ids {text!r}",
                             "IDs or ranges of IDs 0-253, e.g. 1-30,40")
        ids += list(range(int(a), int(b or a) + 1))
    return ids


def check_port_options(args: argparse.Namespace) -> None:
    """``scan`` and ``servo``: bad options are reported before the port is opened."""
    bauds = args.baud if isinstance(args.baud, list) else [args.baud]
    for b in bauds:
        if b is not None and not 9600 <= b <= 10_500_000:
            raise InputError(SourceLocation("--baud"), f"--baud {b}",
                             "a baud rate in bit/s, 9600-10500000")
    sid = getattr(args, "id", None)
    if sid is not None and not 0 <= sid <= (252 if args.protocol == 2 else 253):
        raise InputError(SourceLocation("--id"), f"--id {sid}",
                         f"a servo ID 0-{252 if args.protocol == 2 else 253}")


def port_args(p: argparse.ArgumentParser, *, robot: bool = True) -> None:
    if robot:
        p.add_argument("--robot", required=True, metavar="NAME_OR_TOML",
                       help="robot name (aer list robots) or config TOML: its servos, "
                            "protocol, baud and control rate")
    p.add_argument("--port", required=True, help="serial port: /dev/ttyUSB0, or the "
                   "emulator's pty / --link")
    p.add_argument("--baud", type=int, default=None, help="bit/s (default: the robot's)")
    p.add_argument("--lockstep", action="store_true", help="do not sleep between cycles "
                   "(with an emulated bus in lockstep mode)")


def no_watchdog(hw: Any) -> bool:
    """Whether a servo of the robot has no bus watchdog (Protocol 1): then a guardian."""
    from aer_robot.hardware.dynamixel.control_table import Family

    return any(j.model.family is not Family.X for j in hw.joints)
