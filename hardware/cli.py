"""The hardware commands of ``aer``: functions taking parsed arguments, and their parsers.

``aer_robot/cli.py`` wires them (the lead owns that file): :func:`add_commands` adds the
subcommands ``bus serve``, ``bus budget``, ``scan``, ``servo get|set``, ``calibrate``,
``perform``, ``telemetry`` and ``capture`` to an ``argparse`` sub-parser set, and each sets
``args.func`` to one of the ``cmd_*`` functions below, which return an exit code
(0 ok, 1 a check failed, 2 bad input, 4 another error). ``bus serve`` is
:func:`hardware.emulator.cli.serve`, also what ``python -m hardware.emulator`` runs.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

EXIT_OK, EXIT_CHECK, EXIT_INPUT, EXIT_ERROR = 0, 1, 2, 4

Out = Callable[[str], None]


def _print(s: str) -> None:
    print(s, flush=True)


# ---------------------------------------------------------------------------------------
# Signals and option checks of the commands that switch torque on
# ---------------------------------------------------------------------------------------

#: every signal that ends a process by default and can be caught (SIGPIPE and SIGXFSZ
#: Python already ignores: they come back as OSError on the write, an exception path)
TERMINATING_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, n) for n in ("SIGHUP", "SIGINT", "SIGQUIT", "SIGTERM", "SIGUSR1",
                                 "SIGUSR2", "SIGALRM", "SIGXCPU", "SIGVTALRM", "SIGPROF")
    if hasattr(signal, n))


class Interrupted(KeyboardInterrupt):
    """A terminating signal, raised where the command was (its ``finally`` blocks switch
    torque off); the command then exits 128 + the signal's number."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _SignalGuard:
    """While a hardware command runs, every catchable terminating signal either asks for
    a controlled stop (``on_signal`` returns True: the streamer's soft stop) or raises
    :class:`Interrupted` in the main thread. Only the first signal acts; later ones (a
    second Ctrl-C during the soft stop or the torque off) are noted and ignored."""

    def __init__(self, on_signal: Callable[[int], bool] | None = None) -> None:
        self.on_signal = on_signal
        self.signum: int | None = None
        self._old: dict[int, Any] = {}

    def _handle(self, signum: int, _frame: object) -> None:
        if self.signum is not None:
            return
        self.signum = signum
        if self.on_signal is not None and self.on_signal(signum):
            return
        raise Interrupted(signum)

    @property
    def exit_code(self) -> int:
        return 128 + (self.signum or 0)

    def __enter__(self) -> _SignalGuard:
        for s in TERMINATING_SIGNALS:
            self._old[s] = signal.signal(s, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


class _BadOption(Exception):
    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


def _check(ok: bool, option: str, value: object, expected: str) -> None:
    if not ok:
        raise _BadOption(f"{option} {value}: expected {expected}")


def _positive(option: str, value: float | None, *, allow_none: bool = True,
              zero: bool = False) -> None:
    import math

    if value is None:
        _check(allow_none, option, value, "a value")
        return
    good = math.isfinite(value) and (value >= 0 if zero else value > 0)
    _check(good, option, value, "a number >= 0" if zero else "a number > 0")


def _output_file(option: str, path: Path | None) -> None:
    if path is None:
        return
    _check(not path.is_dir(), option, path, "a file name, not a folder")
    parent = path.parent if str(path.parent) else Path(".")
    _check(parent.is_dir(), option, path, f"a file in an existing folder ({parent} does "
           "not exist)")


def _input_file(option: str, path: Path | None) -> None:
    if path is not None:
        _check(path.is_file(), option, path, "an existing file")


def _check_watchdog(watchdog_s: float, rate_hz: float) -> None:
    """The bus watchdog must be armed (it is what stops the servos if this process
    stalls or dies), within the register's 20 ms x 1..127, and several control periods
    long (else it trips on an ordinary late cycle)."""
    import math

    lo = max(0.02, 3.0 / rate_hz)
    _check(math.isfinite(watchdog_s) and lo - 1e-9 <= watchdog_s <= 2.54, "--watchdog",
           watchdog_s, f"{lo:g}..2.54 s (the servos' Bus Watchdog, 20 ms units, at least "
           f"3 control periods at {rate_hz:g} Hz; it cannot be switched off for a "
           "performance)")


def cmd_serve(args: argparse.Namespace) -> int:
    from hardware.emulator.cli import serve

    return serve(args)


# ---------------------------------------------------------------------------------------
# aer bus budget
# ---------------------------------------------------------------------------------------

def budget_report(robot: str, baud_bps: int | None = None,
                  return_delay_us: float | None = None) -> dict[str, Any]:
    """Bytes per cycle and the maximum loop rate of a robot's streaming layout."""
    from hardware.dynamixel.layout import budget, plan_groups
    from hardware.robot import load_robot_hardware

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


def cmd_budget(args: argparse.Namespace, out: Out = _print) -> int:
    import json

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


# ---------------------------------------------------------------------------------------
# aer scan, aer servo get|set
# ---------------------------------------------------------------------------------------

def _parse_ids(text: str | None) -> list[int] | None:
    """``1-30,40``: servo IDs 0-253; an InputError at --ids otherwise."""
    from aer_robot.errors import InputError, SourceLocation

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


def _check_port_options(args: argparse.Namespace) -> None:
    """``scan`` and ``servo``: bad options are reported before the port is opened."""
    from aer_robot.errors import InputError, SourceLocation

    bauds = args.baud if isinstance(args.baud, list) else [args.baud]
    for b in bauds:
        if b is not None and not 9600 <= b <= 10_500_000:
            raise InputError(SourceLocation("--baud"), f"--baud {b}",
                             "a baud rate in bit/s, 9600-10500000")
    sid = getattr(args, "id", None)
    if sid is not None and not 0 <= sid <= (252 if args.protocol == 2 else 253):
        raise InputError(SourceLocation("--id"), f"--id {sid}",
                         f"a servo ID 0-{252 if args.protocol == 2 else 253}")


def cmd_scan(args: argparse.Namespace, out: Out = _print) -> int:
    from hardware.client import Bus

    _check_port_options(args)
    ids: Sequence[int] | None = _parse_ids(args.ids)
    bauds = args.baud or [1_000_000]
    if args.all_bauds:
        bauds = [9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000]
    total = 0
    for protocol in [args.protocol or 2]:
        for baud in bauds:
            with Bus(args.port, protocol=protocol, baud_bps=baud) as bus:
                if protocol == 1 and ids is None:
                    ids = range(0, 254)
                found = bus.scan(ids)
                for s in found:
                    out(f"Protocol {protocol} {baud} bit/s: ID {s.servo_id:3d} "
                        f"{s.model_name} (model {s.model_number}, firmware {s.firmware})")
                total += len(found)
                if protocol == 2:
                    rep = bus.check_latency()
                    if not rep.ok:
                        out(rep.advice())
    if not total:
        out(f"no servos found on {args.port}")
        return EXIT_CHECK
    return EXIT_OK


def cmd_servo(args: argparse.Namespace, out: Out = _print) -> int:
    try:
        _check(0 <= args.id <= 253, "--id", args.id, "a servo ID 0..253")
        _check(args.baud > 0, "--baud", args.baud, "bit/s > 0")
        if args.value is not None:
            try:
                int(args.value, 0)
            except ValueError:
                _check(False, "VALUE", args.value, "an integer (e.g. 1, -20, 0x1F)")
    except _BadOption as exc:
        out(f"error: {exc.message}")
        return EXIT_INPUT
    with _SignalGuard() as guard:
        try:
            return _servo(args, out)
        except Interrupted as exc:
            if args.servo_command == "set" and "torque" in args.register:
                # a torque write cut short must not leave torque on
                from hardware.client import Bus

                with Bus(args.port, protocol=args.protocol, baud_bps=args.baud) as bus:
                    bus.torque_off_best_effort([args.id])
            out(f"interrupted ({exc})")
            return guard.exit_code


def _servo(args: argparse.Namespace, out: Out) -> int:
    from aer_robot.errors import InputError, SourceLocation
    from hardware.client import Bus
    from hardware.dynamixel.errors import ControlTableError
    from hardware.dynamixel.models import servo_model

    _check_port_options(args)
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
        model = bus.model_of(args.id)
        if args.register in ("table", "all"):
            for r in model.registers:
                if r.name.startswith("indirect_"):
                    continue
                value = bus.read(args.id, r.name)
                unit = f" ({value * r.scale:.4g} {r.unit})" if r.scale and r.unit else ""
                out(f"{r.address:4d} {r.name:<26} {r.access.value:<2} {value}{unit}")
            return EXIT_OK
        reg = model.register(args.register)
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


# ---------------------------------------------------------------------------------------
# aer perform, aer telemetry
# ---------------------------------------------------------------------------------------

def load_plan_or_scene(target: str, robot: str | None, sketches: list[str] | None = None,
                       edits: list[str] | None = None) -> Any:
    """A plan JSON (``*.json``) or a scene planned now."""
    from aer_robot.cli import load_plan, plan_scene
    from hardware.perform import has_mjcf, plan_without_solver

    if target.endswith(".json") and Path(target).is_file():
        return load_plan(Path(target))
    if robot is not None and not has_mjcf(robot) and not sketches and not edits:
        return plan_without_solver(target, robot)  # a bench rig: no body to solve shapes on
    return plan_scene(target, sketches or [], edits or [], robot)


def cmd_perform(args: argparse.Namespace, out: Out = _print) -> int:
    from hardware.perform import Performer
    from hardware.robot import load_robot_hardware

    hw = load_robot_hardware(args.robot)
    try:
        _positive("--rate", args.rate)
        _check(args.rate is None or args.rate <= 1000, "--rate", args.rate, "at most 1000 Hz")
        _check_watchdog(args.watchdog, args.rate or hw.bus.control_rate_hz)
        _positive("--start", args.start, zero=True)
        _positive("--end", args.end)
        _check(args.end is None or args.end > args.start, "--end", args.end,
               f"a time after --start ({args.start:g} s)")
        _check(args.loops >= 1, "--loops", args.loops, "an integer >= 1")
        _positive("--soft-start", args.soft_start, zero=True)
        _positive("--soft-stop", args.soft_stop, zero=True)
        _check(args.max_comm_failures >= 1, "--max-comm-failures", args.max_comm_failures,
               "an integer >= 1")
        _check(args.baud is None or args.baud > 0, "--baud", args.baud, "bit/s > 0")
        _positive("--reply-timeout", args.reply_timeout)
        _output_file("--telemetry", args.telemetry)
        _input_file("--calibration", args.calibration)
    except _BadOption as exc:
        out(f"error: {exc.message}")
        return EXIT_INPUT
    holder: list[Performer] = []

    def stop(signum: int) -> bool:
        if not holder:
            return False  # nothing on the bus yet: end here (Interrupted)
        out(f"stop requested ({signal.Signals(signum).name}): soft stop")
        for p in holder:
            p.request_stop("interrupted")
        return True

    guard = _SignalGuard(stop)
    guard.__enter__()
    try:
        return _perform(args, hw, holder, guard, out)
    except Interrupted as exc:
        out(f"interrupted ({exc}) before the performance started")
        return 128 + exc.signum
    finally:
        guard.__exit__()


def _perform(args: argparse.Namespace, hw: Any, holder: list[Any], guard: _SignalGuard,
             out: Out) -> int:
    from hardware.perform import (
        PerformOptions,
        SteppedClock,
        WatchLimits,
        perform,
        summarize,
    )

    brep = load_plan_or_scene(args.plan, args.robot, args.sketch, args.edits)
    opts = PerformOptions(start_s=args.start, end_s=args.end, loops=args.loops,
                          soft_start_s=args.soft_start, soft_stop_s=args.soft_stop,
                          keep_torque=args.keep_torque, watchdog_s=args.watchdog,
                          reply_timeout_s=args.reply_timeout,
                          limits=WatchLimits(max_comm_failures=args.max_comm_failures))
    from hardware.errors import ValidationRequired

    try:
        result = perform(brep, hw, args.port, baud_bps=args.baud, rate_hz=args.rate,
                         options=opts, clock=SteppedClock() if args.lockstep else None,
                         telemetry=args.telemetry, force=args.force,
                         calibration=args.calibration, out=out, on_performer=holder.append)
    except ValidationRequired as exc:
        out(f"refused: {exc}")
        return EXIT_CHECK
    summary = summarize(result, args.rate or hw.bus.control_rate_hz)
    out(f"performed {summary['plan_cycles']} plan cycles ({summary['cycles']} in all), "
        f"{summary['missed_deadlines']} missed deadlines, late p99 "
        f"{summary['late_ms_p99']:.2f} ms, host CPU {summary['cpu_ms_mean']:.2f} ms/cycle")
    if result.stopped:
        out(f"stopped: {result.stopped}")
        if result.stopped == "interrupted" and guard.signum is not None:
            return guard.exit_code
        return 130 if result.stopped == "interrupted" else EXIT_CHECK
    if guard.signum is not None:  # a signal in the soft stop of a run that had ended
        return guard.exit_code
    return EXIT_OK


def cmd_telemetry(args: argparse.Namespace, out: Out = _print) -> int:
    import json

    from aer_robot.errors import InputError, SourceLocation
    from hardware.telemetry import plot_log, read_log

    if args.plot is not None and not args.plot.parent.is_dir():
        raise InputError(SourceLocation("--plot"), f"{str(args.plot)!r}, whose folder "
                         f"{str(args.plot.parent)!r} does not exist",
                         "a PNG path in an existing folder")
    log = read_log(args.log)
    if args.joints:
        unknown = [j for j in args.joints.split(",") if j not in log.joints]
        if unknown:
            raise InputError(SourceLocation("--joints"), f"joint {unknown[0]!r}",
                             f"joints of the log: {', '.join(log.joints)}")
    s = log.summary()
    agree = None
    if args.compare_servo_rehearsal:
        from hardware.telemetry import compare_servo_rehearsal

        robot = args.robot or str(log.header.get("robot") or "") or None
        brep = load_plan_or_scene(args.compare_servo_rehearsal, robot)
        agree = compare_servo_rehearsal(log, brep, robot, calibration=args.calibration)
        s["servo_rehearsal"] = agree.to_json()
    if args.json:
        out(json.dumps(s, indent=1))
    else:
        out(f"{args.log}: {s['records']} cycles of {s.get('robot')} at {s.get('rate_hz')} Hz")
        if s["records"]:
            out(f"  phases {s['phases']}, late p99 {s['late_ms']['p99']:.2f} ms, host CPU "
                f"{s['cpu_ms']['mean']:.2f} ms/cycle, missing telemetry {s['missing_telemetry']}")
            rms = s.get("tracking_rms_rad", {})
            worst = sorted(rms.items(), key=lambda kv: -kv[1] if kv[1] == kv[1] else 0)[:5]
            out("  tracking RMS (rad): " + ", ".join(f"{k} {v:.3f}" for k, v in worst))
            out(f"  max temperature {s['max_temperature_c']:.1f} degC, clamped cycles "
                f"{s['clamped_cycles']}, events {sorted(set(s['events']))}")
    if agree is not None and not args.json:
        out("  " + agree.summary())
    if args.plot:
        joints = args.joints.split(",") if args.joints else None
        plot_log(log, args.plot, joints)
        out(f"plot -> {args.plot}")
    return EXIT_OK


# ---------------------------------------------------------------------------------------
# aer calibrate, aer capture
# ---------------------------------------------------------------------------------------

def _no_watchdog(hw: Any) -> bool:
    """Whether a servo of the robot has no bus watchdog (Protocol 1): then a guardian."""
    from hardware.dynamixel.control_table import Family

    return any(j.model.family is not Family.X for j in hw.joints)


def cmd_calibrate(args: argparse.Namespace, out: Out = _print) -> int:
    from hardware.client import Bus
    from hardware.guardian import guarded
    from hardware.perform import SteppedClock
    from hardware.robot import load_robot_hardware
    from hardware.stiffness import calibrate, default_calibration_path

    hw = load_robot_hardware(args.robot)
    try:
        try:
            gains = [int(g) for g in args.gains.split(",")]
        except ValueError:
            gains = []
        _check(bool(gains) and all(0 < g <= 16383 for g in gains), "--gains", args.gains,
               "comma-separated P gains 1..16383, e.g. 200,400,800")
        _positive("--settle", args.settle)
        _check(args.baud is None or args.baud > 0, "--baud", args.baud, "bit/s > 0")
        _output_file("--output", args.output)
    except _BadOption as exc:
        out(f"error: {exc.message}")
        return EXIT_INPUT
    joints = args.joints.split(",") if args.joints else None
    with _SignalGuard() as guard:
        try:
            with Bus(args.port, protocol=hw.bus.protocol,
                     baud_bps=args.baud or hw.bus.baud_bps) as bus, \
                    guarded(args.port, protocol=hw.bus.protocol, needed=_no_watchdog(hw)):
                cal = calibrate(bus, hw, joints=joints, gains=gains, settle_s=args.settle,
                                clock=SteppedClock() if args.lockstep else None, out=out)
        except Interrupted as exc:  # calibrate's finally switched torque off
            out(f"interrupted ({exc}): no calibration written")
            return guard.exit_code
    path = args.output or default_calibration_path(hw.robot)
    cal.write(path)
    out(f"calibration of {len(cal.joints)} joints -> {path}")
    return EXIT_OK if cal.joints else EXIT_CHECK


def cmd_capture(args: argparse.Namespace, out: Out = _print) -> int:
    import queue

    from hardware.capture import capture, write_action
    from hardware.client import Bus
    from hardware.guardian import guarded
    from hardware.perform import SteppedClock
    from hardware.robot import load_robot_hardware

    hw = load_robot_hardware(args.robot)
    try:
        _positive("--rate", args.rate)
        _positive("--duration", args.duration)
        _positive("--pose-duration", args.pose_duration)
        _check(args.baud is None or args.baud > 0, "--baud", args.baud, "bit/s > 0")
        _output_file("--output", args.output)
    except _BadOption as exc:
        out(f"error: {exc.message}")
        return EXIT_INPUT
    joints = args.joints.split(",") if args.joints else None
    keys: queue.Queue[str] = queue.Queue()

    def reader() -> None:
        while True:
            try:
                line = input()
            except EOFError:
                keys.put("q")
                return
            keys.put(line.strip())
            if line.strip().lower().startswith("q"):
                return

    def poll() -> str | None:
        try:
            return keys.get_nowait()
        except queue.Empty:
            return None

    if not args.continuous:
        out("Enter records a pose; q then Enter finishes")
        threading.Thread(target=reader, daemon=True).start()
    with _SignalGuard() as guard:
        try:
            with Bus(args.port, protocol=hw.bus.protocol,
                     baud_bps=args.baud or hw.bus.baud_bps) as bus, \
                    guarded(args.port, protocol=hw.bus.protocol, needed=_no_watchdog(hw)):
                poses = capture(bus, hw, joints=joints, continuous=args.continuous,
                                rate_hz=args.rate, duration_s=args.duration,
                                poll=None if args.continuous else poll,
                                clock=SteppedClock() if args.lockstep else None, out=out)
        except Interrupted as exc:  # capture's finally switched torque off
            out(f"interrupted ({exc}): no action written")
            return guard.exit_code
    write_action(args.output, args.name, poses, continuous=args.continuous, robot=hw.robot,
                 pose_duration_s=args.pose_duration)
    out(f"{len(poses)} poses -> {args.output} (action {args.name!r})")
    return EXIT_OK if poses else EXIT_CHECK


# ---------------------------------------------------------------------------------------
# registration into the aer parser (the lead calls this from aer_robot/cli.py)
# ---------------------------------------------------------------------------------------

def _port_args(p: argparse.ArgumentParser, *, robot: bool = True) -> None:
    if robot:
        p.add_argument("--robot", required=True, help="robot name or config TOML")
    p.add_argument("--port", required=True, help="serial port: /dev/ttyUSB0, or the "
                   "emulator's pty / --link")
    p.add_argument("--baud", type=int, default=None, help="bit/s (default: the robot's)")
    p.add_argument("--lockstep", action="store_true", help="do not sleep between cycles "
                   "(with an emulated bus in lockstep mode)")


def add_commands(sub: Any) -> None:
    """Add the hardware subcommands to ``sub`` (an ``add_subparsers()`` result); each sets
    ``func`` (Namespace -> exit code)."""
    fmt = argparse.RawDescriptionHelpFormatter
    bus = sub.add_parser("bus", help="the emulated bus and bus budgets")
    bus_sub = bus.add_subparsers(dest="bus_command", required=True, metavar="BUS_COMMAND")
    p = bus_sub.add_parser("serve", help="serve an emulated Dynamixel bus on a pty",
                           formatter_class=fmt, epilog="example:\n  aer bus serve --robot "
                           "aer_torso --plant mujoco --realtime --link /tmp/dxl")
    from hardware.emulator.cli import add_serve_arguments

    add_serve_arguments(p)
    p.set_defaults(func=cmd_serve)
    p = bus_sub.add_parser("budget", help="bytes per cycle and the maximum loop rate",
                           formatter_class=fmt, epilog="example:\n  aer bus budget --robot "
                           "aer_humanoid --baud 4000000")
    p.add_argument("--robot", required=True)
    p.add_argument("--baud", type=int, default=None)
    p.add_argument("--return-delay-us", type=float, default=None)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_budget)

    p = sub.add_parser("scan", help="find the servos on a port", formatter_class=fmt,
                       epilog="example:\n  aer scan --port /dev/ttyUSB0 --baud 2000000")
    p.add_argument("--port", required=True)
    p.add_argument("--protocol", type=int, choices=(1, 2), default=2,
                   help="2 (broadcast ping) or 1 (each ID pinged: ~34 ms per missing ID)")
    p.add_argument("--baud", type=int, action="append", default=None,
                   help="bit/s to try (repeatable; default 1000000)")
    p.add_argument("--all-bauds", action="store_true")
    p.add_argument("--ids", default=None, help="ID range for Protocol 1 (e.g. 1-30)")
    p.set_defaults(func=cmd_scan)

    p = sub.add_parser("servo", help="read or write one register of one servo",
                       formatter_class=fmt, epilog="examples:\n  aer servo get --port P "
                       "--id 3 present_temperature\n  aer servo set --port P --id 3 led 1\n"
                       "  aer servo get --port P --id 3 table")
    p.add_argument("servo_command", choices=("get", "set"))
    p.add_argument("register", help="register name (e.g. goal_position), or 'table'")
    p.add_argument("value", nargs="?", default=None)
    p.add_argument("--port", required=True)
    p.add_argument("--id", type=int, required=True)
    p.add_argument("--protocol", type=int, choices=(1, 2), default=2)
    p.add_argument("--baud", type=int, default=1_000_000)
    p.add_argument("--model", default=None, help="skip the ping: the servo's model")
    p.set_defaults(func=cmd_servo)

    p = sub.add_parser("perform", help="perform a plan or scene on the servos",
                       formatter_class=fmt, epilog="example:\n  aer perform greeting --robot "
                       "aer_torso --port /tmp/dxl --telemetry run.tel")
    p.add_argument("plan", help="a plan JSON or a scene")
    p.add_argument("--sketch", action="append", default=[])
    p.add_argument("--edits", action="append", default=[])
    _port_args(p)
    p.add_argument("--rate", type=float, default=None, metavar="HZ")
    p.add_argument("--start", type=float, default=0.0, metavar="S", help="start time code")
    p.add_argument("--end", type=float, default=None, metavar="S")
    p.add_argument("--loops", type=int, default=1)
    p.add_argument("--soft-start", type=float, default=2.0, metavar="S")
    p.add_argument("--soft-stop", type=float, default=1.0, metavar="S")
    p.add_argument("--watchdog", type=float, default=0.1, metavar="S")
    p.add_argument("--reply-timeout", type=float, default=None, metavar="S",
                   help="how long past its wire time a reply may come (default: the SDK's "
                   "34 ms; an emulated bus on a busy machine: a few seconds)")
    p.add_argument("--max-comm-failures", type=int, default=10)
    p.add_argument("--keep-torque", action="store_true")
    p.add_argument("--force", action="store_true",
                   help="perform without a passing validation record")
    p.add_argument("--telemetry", type=Path, default=None, metavar="LOG")
    p.add_argument("--calibration", type=Path, default=None)
    p.set_defaults(func=cmd_perform)

    p = sub.add_parser("telemetry", help="summarise and plot a performance log",
                       formatter_class=fmt, epilog="example:\n  aer telemetry run.tel "
                       "--plot run.png")
    p.add_argument("log", type=Path)
    p.add_argument("--plot", type=Path, default=None)
    p.add_argument("--joints", default=None)
    p.add_argument("--json", action="store_true")
    p.add_argument("--compare-servo-rehearsal", default=None, metavar="PLAN_OR_SCENE",
                   help="rehearse the log's plan in servo mode (aer rehearse --mode servo) "
                   "and print how far the measured angles are from it, per joint")
    p.add_argument("--robot", default=None, help="robot of the comparison (default: the "
                   "log's)")
    p.add_argument("--calibration", type=Path, default=None,
                   help="the calibration the performance used")
    p.set_defaults(func=cmd_telemetry)

    p = sub.add_parser("calibrate", help="measure stiffness per joint; write a calibration",
                       formatter_class=fmt, epilog="example:\n  aer calibrate --robot "
                       "aer_torso --port /tmp/dxl -o torso.cal.toml")
    _port_args(p)
    p.add_argument("--joints", default=None)
    p.add_argument("--gains", default="200,400,800")
    p.add_argument("--settle", type=float, default=1.5, metavar="S")
    p.add_argument("-o", "--output", type=Path, default=None)
    p.set_defaults(func=cmd_calibrate)

    p = sub.add_parser("capture", help="record poses by hand into an action file",
                       formatter_class=fmt, epilog="example:\n  aer capture --robot "
                       "aer_torso --port /tmp/dxl --joints r_elbow_pitch -o wave.act")
    _port_args(p)
    p.add_argument("--joints", default=None)
    p.add_argument("-o", "--output", type=Path, required=True)
    p.add_argument("--name", default="captured")
    p.add_argument("--continuous", action="store_true")
    p.add_argument("--rate", type=float, default=None)
    p.add_argument("--duration", type=float, default=None)
    p.add_argument("--pose-duration", type=float, default=1.0)
    p.set_defaults(func=cmd_capture)


def main(argv: Sequence[str] | None = None) -> int:
    """A stand-alone entry point with the hardware commands only (``python -m
    hardware.cli``), mirroring how ``aer`` dispatches them."""
    from aer_robot.errors import AerError, InputError
    from hardware.dynamixel.errors import DeviceError

    ap = argparse.ArgumentParser(prog="aer-hw")
    sub = ap.add_subparsers(dest="command", required=True)
    add_commands(sub)
    args = ap.parse_args(argv)
    try:
        result: int = args.func(args)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except (AerError, DeviceError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    return result


if __name__ == "__main__":
    sys.exit(main())
