"""``aer bus serve|budget``, ``aer scan``, ``aer servo get|set``: the bus and its servos.

Thesis 7.5 (the servo bus, on Dynamixel servos): ``bus serve`` is the emulated bus
(:func:`aer_robot.hardware.emulator.cli.serve`), ``bus budget`` the bytes per cycle and the fastest
loop, ``scan`` finds servos, ``servo`` reads or writes one register (docs/hardware.md).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from typing import Any

from aer_robot.cli.common import EXIT_CHECK, EXIT_INPUT, EXIT_OK, FORMATTER, SubParsers, suggest
from aer_robot.errors import InputError, SourceLocation
from aer_robot.hardware.commands.options import (
    BadOption,
    Out,
    check,
    check_port_options,
    parse_ids,
    print_flush,
)
from aer_robot.hardware.commands.report import reported
from aer_robot.hardware.emulator.cli import add_serve_arguments
from aer_robot.stop_signals import Interrupted, StopSignals


def register(sub: SubParsers) -> None:
    """Add ``bus``, ``scan`` and ``servo`` to ``aer``."""
    bus = sub.add_parser("bus", help="the emulated bus and bus budgets")
    bus_sub = bus.add_subparsers(dest="bus_command", required=True, metavar="BUS_COMMAND")
    p = bus_sub.add_parser("serve", help="serve an emulated Dynamixel bus on a pty",
                           formatter_class=FORMATTER, epilog="example:\n  aer bus serve --robot "
                           "aer_torso --plant mujoco --realtime --link /tmp/dxl")
    add_serve_arguments(p)
    p.set_defaults(func=reported(cmd_serve))
    p = bus_sub.add_parser("budget", help="bytes per cycle and the maximum loop rate",
                           formatter_class=FORMATTER, epilog="example:\n  aer bus budget --robot "
                           "aer_humanoid --baud 4000000")
    p.add_argument("--robot", required=True, metavar="NAME_OR_TOML",
                   help="robot name (aer list robots) or config TOML")
    p.add_argument("--baud", type=int, default=None, help="bit/s (default: the robot's)")
    p.add_argument("--return-delay-us", type=float, default=None, metavar="US",
                   help="the servos' return delay (default: the robot config's)")
    p.add_argument("--json", action="store_true", help="print the budget as JSON")
    p.set_defaults(func=reported(cmd_budget))

    p = sub.add_parser("scan", help="find the servos on a port", formatter_class=FORMATTER,
                       epilog="examples:\n  aer scan --port /dev/ttyUSB0 --robot aer_humanoid"
                              "\n  aer scan --port /dev/ttyUSB0 --baud 2000000\n"
                              "  aer scan --port /dev/ttyUSB0 --all-bauds")
    p.add_argument("--port", required=True, help=PORT_HELP)
    p.add_argument("--robot", default=None, metavar="NAME_OR_TOML",
                   help="scan with this robot's protocol and baud (aer list robots)")
    p.add_argument("--protocol", type=int, choices=(1, 2), default=None,
                   help="2 (broadcast ping) or 1 (each ID pinged: ~34 ms per missing ID) "
                        "(default: the robot's, else 2)")
    p.add_argument("--baud", type=int, action="append", default=None,
                   help=f"bit/s to try (repeatable; default: the robot's, else "
                        f"{DEFAULT_BAUD_BPS})")
    p.add_argument("--all-bauds", action="store_true",
                   help="try the common rates: " + ", ".join(map(str, COMMON_BAUDS_BPS)))
    p.add_argument("--ids", default=None,
                   help="ID range for Protocol 1, e.g. 1-30 (default: the robot's IDs, "
                        "else 0-253)")
    p.add_argument("--json", action="store_true",
                   help="print the servos found and the rates tried as JSON")
    p.set_defaults(func=reported(cmd_scan))

    p = sub.add_parser("servo", help="read or write one register of one servo",
                       formatter_class=FORMATTER, epilog="examples:\n  aer servo get --port P "
                       "--id 3 present_temperature\n  aer servo set --port P --id 3 led 1\n"
                       "  aer servo get --port P --id 3 table")
    p.add_argument("servo_command", choices=("get", "set"), help="read or write")
    p.add_argument("register", help="register name (e.g. goal_position), or 'table'")
    p.add_argument("value", nargs="?", default=None,
                   help="set: the raw value to write (512, 0x200, -100)")
    p.add_argument("--port", required=True, help=PORT_HELP)
    p.add_argument("--id", type=int, required=True, help="servo ID")
    p.add_argument("--robot", default=None, metavar="NAME_OR_TOML",
                   help="use this robot's protocol and baud (aer list robots)")
    p.add_argument("--protocol", type=int, choices=(1, 2), default=None,
                   help="the bus protocol (default: the robot's, else 2)")
    p.add_argument("--baud", type=int, default=None,
                   help=f"bit/s (default: the robot's, else {DEFAULT_BAUD_BPS})")
    p.add_argument("--model", default=None, help="skip the ping: the servo's model")
    p.set_defaults(func=reported(cmd_servo))


#: the rate a Dynamixel X servo ships at, and what scan and servo assume without --robot
DEFAULT_BAUD_BPS = 1_000_000
#: ``aer scan --all-bauds``: the rates Dynamixel servos are commonly set to
COMMON_BAUDS_BPS = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)
PORT_HELP = "serial port: /dev/ttyUSB0, or the emulator's pty / --link"


def bus_settings(args: argparse.Namespace) -> tuple[int, list[int], list[int] | None]:
    """Protocol, bauds and (Protocol 1) IDs of ``scan``/``servo``: the options', else the
    ``--robot``'s, else Protocol 2 at :data:`DEFAULT_BAUD_BPS`. ``args.protocol`` and
    ``args.baud`` are filled in."""
    protocol, baud, ids = 2, DEFAULT_BAUD_BPS, None
    if args.robot is not None:
        from aer_robot.hardware.robot import load_robot_hardware

        hw = load_robot_hardware(args.robot)
        protocol, baud, ids = hw.bus.protocol, hw.bus.baud_bps, [int(i) for i in hw.ids]
    if args.protocol is None:
        args.protocol = protocol
    bauds = args.baud if isinstance(args.baud, list) else [args.baud]
    bauds = [b for b in bauds if b is not None] or [baud]
    args.baud = bauds if hasattr(args, "all_bauds") else bauds[0]  # scan: a list
    return args.protocol, bauds, ids


def wrong_rate_hint(tried: Sequence[int], protocol: int, *, all_bauds: bool) -> str:
    """What to try when no servo answered: the rates tried, and how to try others."""
    rates = ", ".join(map(str, tried))
    if all_bauds:
        return (f"tried Protocol {protocol} at {rates} bit/s; check the power, the cable, "
                f"the port, or --protocol {3 - protocol}")
    return (f"tried Protocol {protocol} at {rates} bit/s; the servos may run at another "
            "rate: --robot NAME (its protocol and baud), --baud B, or --all-bauds (tries "
            + ", ".join(map(str, COMMON_BAUDS_BPS)) + ")")


def cmd_serve(args: argparse.Namespace) -> int:
    from aer_robot.hardware.emulator.cli import serve

    return serve(args)


def budget_report(robot: str, baud_bps: int | None = None,
                  return_delay_us: float | None = None) -> dict[str, Any]:
    """Bytes per cycle and the maximum loop rate of a robot's streaming layout."""
    from aer_robot.hardware.dynamixel.layout import budget, plan_groups
    from aer_robot.hardware.robot import load_robot_hardware

    hw = load_robot_hardware(robot)
    groups = plan_groups([j.model for j in hw.joints], hw.ids)
    baud = baud_bps or hw.bus.baud_bps
    rd = hw.bus.return_delay_us if return_delay_us is None else return_delay_us
    b = budget(groups, baud, rd)
    out = b.to_json()
    out["robot"] = hw.robot
    out["servos"] = hw.n
    out["control_rate_hz"] = hw.bus.control_rate_hz
    out["fits"] = b.max_rate_hz >= hw.bus.control_rate_hz
    out["at_bauds"] = {str(bd): budget(groups, bd, rd).max_rate_hz
                       for bd in (1_000_000, 2_000_000, 3_000_000, 4_000_000)}
    return out


def cmd_budget(args: argparse.Namespace, out: Out = print_flush) -> int:
    rep = budget_report(args.robot, args.baud, args.return_delay_us)
    if args.json:
        out(json.dumps(rep, indent=1))
        return EXIT_OK
    out(f"{rep['robot']}: {rep['servos']} servos at {rep['baud_bps']} bit/s, return delay "
        f"{rep['return_delay_us']:g} us")
    for g in rep["groups"]:
        out(f"  group of {len(g['ids'])} ({g['read']}): write {g['write_bytes']} B, read "
            f"request {g['read_request_bytes']} B, replies {g['read_reply_bytes']} B")
    out(f"  {rep['bytes_per_cycle']} bytes per cycle = {rep['wire_time_ms']:.2f} ms on the "
        f"wire -> at most {rep['max_rate_hz']:.0f} Hz (config asks {rep['control_rate_hz']:g} "
        f"Hz: {'fits' if rep['fits'] else 'does NOT fit'})")
    out("  max rate at " + ", ".join(f"{int(b) // 1_000_000} Mbps {r:.0f} Hz"
                                     for b, r in rep["at_bauds"].items()))
    return EXIT_OK if rep["fits"] else EXIT_CHECK


def cmd_scan(args: argparse.Namespace, out: Out = print_flush) -> int:
    from aer_robot.hardware.client import Bus

    given_ids = parse_ids(args.ids)
    protocol, bauds, robot_ids = bus_settings(args)
    check_port_options(args)
    if args.all_bauds:
        bauds = [*COMMON_BAUDS_BPS, *(b for b in bauds if b not in COMMON_BAUDS_BPS)]
    ids: Sequence[int] | None = given_ids
    if protocol == 1 and ids is None:
        ids = robot_ids or range(0, 254)
    rows: list[dict[str, Any]] = []
    advice: list[str] = []
    for baud in bauds:
        with Bus(args.port, protocol=protocol, baud_bps=baud) as bus:
            found = bus.scan(ids)
            for s in found:
                rows.append({"protocol": protocol, "baud_bps": baud, "id": s.servo_id,
                             "model": s.model_name, "model_number": s.model_number,
                             "firmware": s.firmware})
                if not args.json:
                    out(f"Protocol {protocol} {baud} bit/s: ID {s.servo_id:3d} "
                        f"{s.model_name} (model {s.model_number}, firmware {s.firmware})")
            if protocol == 2:
                rep = bus.check_latency()
                if not rep.ok:
                    advice.append(rep.advice())
                    if not args.json:
                        out(rep.advice())
    hint = None if rows else wrong_rate_hint(bauds, protocol, all_bauds=args.all_bauds)
    if args.json:
        out(json.dumps({"port": str(args.port), "protocol": protocol, "bauds_tried": bauds,
                        "servos": rows, "advice": advice, "hint": hint}, indent=1))
    elif hint is not None:
        out(f"no servos found on {args.port}: {hint}")
    return EXIT_OK if rows else EXIT_CHECK


def cmd_servo(args: argparse.Namespace, out: Out = print_flush) -> int:
    bus_settings(args)
    try:
        check(0 <= args.id <= 253, "--id", args.id, "a servo ID 0..253")
        check(args.baud > 0, "--baud", args.baud, "bit/s > 0")
        if args.value is not None:
            try:
                int(args.value, 0)
            except ValueError:
                check(False, "VALUE", args.value, "an integer (e.g. 1, -20, 0x1F)")
    except BadOption as exc:
        out(f"error: {exc.message}")
        return EXIT_INPUT
    with StopSignals() as guard:
        try:
            return _servo(args, out)
        except Interrupted as exc:
            if args.servo_command == "set" and "torque" in args.register:
                # a torque write cut short must not leave torque on
                from aer_robot.hardware.client import Bus

                with Bus(args.port, protocol=args.protocol, baud_bps=args.baud) as bus:
                    bus.torque_off_best_effort([args.id])
            out(f"interrupted ({exc})")
            return guard.exit_code


def _servo(args: argparse.Namespace, out: Out) -> int:
    from aer_robot.hardware.client import Bus
    from aer_robot.hardware.dynamixel.errors import ControlTableError
    from aer_robot.hardware.dynamixel.models import servo_model
    from aer_robot.hardware.errors import CommError

    check_port_options(args)
    value: int | None = None
    if args.servo_command == "set":
        if args.value is None:
            raise InputError(SourceLocation("aer servo set"), "no VALUE",
                             "aer servo set REGISTER VALUE (a whole number: 512, 0x200)")
        try:
            value = int(args.value, 0)
        except ValueError:
            raise InputError(SourceLocation("VALUE"), f"{args.value!r}",
                             "a whole number for the register (512, 0x200, -100)") from None
    preset = None
    if args.model:
        try:
            preset = servo_model(args.model)
        except ControlTableError as exc:
            raise InputError(SourceLocation("--model"), str(exc), "a known servo model"
                             ) from None
    with Bus(args.port, protocol=args.protocol, baud_bps=args.baud) as bus:
        if preset is not None:
            bus.models[args.id] = preset
        try:
            model = bus.model_of(args.id)
        except CommError as exc:  # no answer: most often the wrong rate or protocol
            raise CommError(f"ID {args.id} on {args.port}: {exc}; "
                            + wrong_rate_hint([args.baud], args.protocol, all_bauds=False)
                            .replace("--all-bauds", "aer scan --all-bauds"),
                            result=exc.result) from exc
        if args.register in ("table", "all"):
            for r in model.registers:
                if r.name.startswith("indirect_"):
                    continue
                value = bus.read(args.id, r.name)
                unit = f" ({value * r.scale:.4g} {r.unit})" if r.scale and r.unit else ""
                out(f"{r.address:4d} {r.name:<26} {r.access.value:<2} {value}{unit}")
            return EXIT_OK
        reg = _register(model, args.register)
        if args.servo_command == "get":
            value = bus.read(args.id, reg.name)
            si = f" = {value * reg.scale:.6g} (SI)" if reg.scale else ""
            out(f"ID {args.id} {model.name} {reg.name} @ {reg.address}: {value}"
                f"{' ' + reg.unit if reg.unit else ''}{si}")
            return EXIT_OK
        assert value is not None
        try:
            bus.write(args.id, reg.name, value)
        except ControlTableError as exc:  # read-only, or outside the register's range
            raise InputError(SourceLocation("VALUE"), str(exc),
                             f"a value {model.name}'s {reg.name} accepts") from None
        out(f"ID {args.id} {reg.name} := {bus.read(args.id, reg.name)}")
    return EXIT_OK


def _register(model: Any, name: str) -> Any:
    """The register ``name`` of ``model``; a misspelt name is bad input (exit 2), with the
    closest register's name as the did-you-mean."""
    from aer_robot.hardware.dynamixel.errors import ControlTableError

    try:
        return model.register(name)
    except ControlTableError:
        names = [str(r.name) for r in model.registers]
        raise InputError(SourceLocation("REGISTER"), f"register {name!r}",
                         f"a register of {model.name}, or 'table'",
                         suggestion=suggest(name, names)) from None
