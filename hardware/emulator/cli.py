"""The emulated bus's command line: ``aer bus serve`` and ``python -m aer_robot.hardware.emulator``
(its arguments, their checks before anything is opened, and the serving until SIGINT/SIGTERM;
docs/hardware.md, "The emulated bus")."""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from aer_robot.errors import AerError, InputError, SourceLocation
from aer_robot.hardware.dynamixel.errors import DeviceError
from aer_robot.hardware.dynamixel.models import servo_model
from aer_robot.hardware.emulator.config import (
    baud_rates_text,
    baud_value_near,
    parse_servo_list,
    servos_from_robot,
)
from aer_robot.hardware.emulator.faults import faults_from
from aer_robot.hardware.emulator.harness import build_emulator

#: exit codes (README): 0 ok, 2 bad input, 4 another error
EXIT_OK, EXIT_INPUT, EXIT_ERROR = 0, 2, 4

Out = Callable[[str], None]


def _print(s: str) -> None:
    print(s, flush=True)


def add_serve_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--robot", default=None, help="robot name or config TOML (its servos, "
                   "protocol and baud)")
    p.add_argument("--servos", default=None, metavar="ID:MODEL,...",
                   help="an explicit servo list instead of a robot, e.g. 1:AX-12A,2:MX-28")
    p.add_argument("--plant", choices=("simple", "mujoco"), default="simple",
                   help="what the servos move: 1-DOF loads or the robot's MuJoCo model")
    p.add_argument("--base", choices=("stand", "floor"), default="stand",
                   help="MuJoCo plant: a floating-base robot on a stand or on the floor")
    p.add_argument("--realtime", action="store_true",
                   help="plant time follows the wall clock (default: lockstep, each Sync "
                        "Write advances one control period)")
    p.add_argument("--lockstep-step", type=float, default=None, metavar="S",
                   help="plant seconds per Sync Write in lockstep (default 1/control rate)")
    p.add_argument("--watchdog-clock", choices=("wall", "plant"), default="wall",
                   help="what the bus watchdog (Protocol 2) runs on: the wall clock, as on a "
                        "real servo (default), or the plant's time (in lockstep only the "
                        "host's cycles advance it, so no stall of a loaded machine trips it)")
    p.add_argument("--pace-baud", type=int, default=None, metavar="B",
                   help="hold each byte for its wire time at B bit/s and honour return delay")
    p.add_argument("--baud", type=int, default=None, help="the servos' baud rate (default: "
                   "the robot config's)")
    p.add_argument("--faults", type=Path, action="append", default=[], metavar="FILE",
                   help="faults file (TOML [[fault]] tables or one fault per line)")
    p.add_argument("--fault", action="append", default=[], metavar="SPEC",
                   help="a fault, e.g. drop_reply:servo=3,at=1,for=2,p=0.5 (repeatable)")
    p.add_argument("--link", type=Path, default=None, help="a stable symlink to the pty")
    p.add_argument("--control", type=Path, default=None,
                   help="Unix socket of the control channel (default: <pty link>.ctl or "
                        "/tmp/aer-bus-<pid>.ctl)")
    p.add_argument("--log", type=Path, default=None, help="packet log file ('-': stdout)")
    p.add_argument("--state", type=Path, default=None,
                   help="JSON file keeping the servos' EEPROM between runs")
    p.add_argument("--seed", type=int, default=0, help="seed of probabilistic faults")


def serve_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aer bus serve", description="Serve an emulated "
                                "Dynamixel bus on a pseudo-terminal.")
    add_serve_arguments(p)
    return p


def _check_serve_args(args: argparse.Namespace) -> tuple[list[Any], list[Any], dict[str, Any]]:
    """Validate ``aer bus serve``'s arguments before anything is opened or created: the
    faults, the servo list and the emulator keywords; bad input raises
    :class:`~aer_robot.errors.InputError` naming the option (and file and line)."""
    from aer_robot.hardware.robot import load_robot_hardware

    if args.robot is None and args.servos is None:
        raise InputError(SourceLocation("aer bus serve"), "neither --robot nor --servos",
                         "--robot NAME or --servos ID:MODEL,...")
    if args.plant == "mujoco" and args.robot is None:
        raise InputError(SourceLocation("--plant"), "mujoco without --robot",
                         "--robot (the MuJoCo model to drive)")
    faults = faults_from(args.fault, args.faults)
    servos = parse_servo_list(args.servos) if args.servos is not None else []
    kw: dict[str, Any] = {}
    rate = 100.0
    if args.robot is not None:
        rate = load_robot_hardware(args.robot).bus.control_rate_hz
    if args.lockstep_step is not None and not 0 < args.lockstep_step < math.inf:
        raise InputError(SourceLocation("--lockstep-step"), f"{args.lockstep_step:g}",
                         "plant seconds per cycle > 0")
    kw["lockstep_step_s"] = args.lockstep_step if args.lockstep_step else 1.0 / rate
    kw["watchdog_clock"] = args.watchdog_clock
    if args.pace_baud is not None and args.pace_baud <= 0:
        raise InputError(SourceLocation("--pace-baud"), str(args.pace_baud), "bit/s > 0")
    bus = servos or (servos_from_robot(args.robot)[0] if args.robot is not None else [])
    if args.baud is not None:
        for c in bus:
            m = servo_model(c.model)
            if args.baud <= 0 or baud_value_near(m, args.baud) is None:
                raise InputError(SourceLocation("--baud"), f"{args.baud} bit/s, which "
                                 f"{m.name} (ID {c.servo_id}) cannot run at",
                                 baud_rates_text(m))
        kw["baud_bps"] = args.baud
    ids = {c.servo_id for c in bus}
    for f in faults:
        if f.servo_id is not None and f.servo_id not in ids:
            raise InputError(SourceLocation("--fault/--faults"), f"fault {f.to_text()!r} on "
                             f"servo {f.servo_id}, which is not on the bus",
                             f"one of the bus's IDs {sorted(ids)}")
    for path, option in ((args.log, "--log"), (args.state, "--state")):
        if path is None or str(path) == "-":
            continue
        if path.is_dir():
            raise InputError(SourceLocation(option), f"{str(path)!r}, a folder", "a file path")
        if not path.parent.is_dir():
            raise InputError(SourceLocation(option), f"{str(path)!r}, whose folder "
                             f"{str(path.parent)!r} does not exist",
                             "a path in an existing folder")
    return faults, servos, kw


def serve(args: argparse.Namespace, out: Out = _print) -> int:
    """``aer bus serve``: print the pty path (and link, control socket), then serve until
    SIGINT/SIGTERM or a ``quit`` on the control channel."""
    faults, servos, kw = _check_serve_args(args)
    control = args.control
    if control is None:
        control = Path(f"{args.link}.ctl") if args.link else Path(f"/tmp/aer-bus-{os.getpid()}.ctl")
    log_stream = None
    if args.log is not None:
        log_stream = sys.stdout if str(args.log) == "-" else args.log.open("w", encoding="utf-8")
    try:
        emu = build_emulator(args.robot, servos=servos, plant=args.plant,
                             realtime=args.realtime, pace_baud=args.pace_baud, faults=faults,
                             log=log_stream, state_path=args.state, seed=args.seed,
                             plant_base=args.base, **kw)
        port = emu.open(link=args.link, control=control)
    except BaseException:
        if log_stream is not None and log_stream is not sys.stdout:
            log_stream.close()
        raise
    out(f"PORT {port}")
    if args.link:
        out(f"LINK {args.link}")
    out(f"CONTROL {control}")
    ids = ", ".join(f"{s.servo_id}:{s.model.name}" for s in emu.servos)
    mode = "real time" if args.realtime else f"lockstep {kw['lockstep_step_s']:g} s/cycle"
    out(f"SERVOS {ids}")
    out(f"MODE plant={args.plant} {mode}" + (f" paced at {args.pace_baud} bit/s"
                                            if args.pace_baud else ""))
    out(f"WATCHDOG on the {args.watchdog_clock} clock")
    out("READY")
    stop = threading.Event()

    def _stop(*_: object) -> None:
        stop.set()

    old = {s: signal.signal(s, _stop) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        emu._stop = stop  # the control channel's quit sets it too
        emu.serve(stop)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        emu.close()
        if log_stream is not None and log_stream is not sys.stdout:
            log_stream.close()
    out(flush_report(emu.stats.host_output_flushes, emu.stats.flushes_after_silence))
    return EXIT_OK


def flush_report(flushes: int, after_silence: int) -> str:
    """The closing line on the host's output flushes (docs/hardware.md, "pypot")."""
    text = f"FLUSHES the host flushed its output {flushes} times"
    if after_silence:
        text += (f"; {after_silence} of them with nothing received since the one before: "
                 "most likely packets the flush discarded in the pty before the emulator "
                 "read them (an estimate; a real adapter would have sent them)")
    return text


def main(argv: Sequence[str] | None = None, out: Out = _print) -> int:
    """``python -m aer_robot.hardware.emulator``: :func:`serve` with its own parser; a bad input is
    an error line and exit 2, another error of ours exit 4."""
    args = serve_parser().parse_args(argv)
    try:
        return serve(args, out=out)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except (AerError, DeviceError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_ERROR


__all__ = ["add_serve_arguments", "flush_report", "main", "serve", "serve_parser"]
