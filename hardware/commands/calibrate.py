"""``aer calibrate`` and ``aer capture``: measure the servos' stiffness, record poses by hand.

Thesis 6.3.5 on the servos (the calibrated tension scale) and 7.3's actions captured from
the robot. Both switch torque on: options are checked first (exit 2), a guardian stands in
for a missing bus watchdog, and a signal interrupts in place (torque off, exit 128 + N).
"""

from __future__ import annotations

import argparse
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import TYPE_CHECKING

from aer_robot.cli.common import (
    EXIT_CHECK,
    EXIT_INPUT,
    EXIT_OK,
    FORMATTER,
    SubParsers,
    add_out,
)
from aer_robot.hardware.commands.options import (
    BadOption,
    Out,
    check,
    no_watchdog,
    output_file,
    port_args,
    positive,
    print_flush,
)
from aer_robot.hardware.commands.report import reported
from aer_robot.stop_signals import Interrupted, StopSignals

if TYPE_CHECKING:
    from aer_robot.hardware.client import Bus
    from aer_robot.hardware.robot import RobotHardware


def register(sub: SubParsers) -> None:
    """Add ``calibrate`` and ``capture`` to ``aer``."""
    p = sub.add_parser("calibrate", help="measure stiffness per joint; write a calibration",
                       formatter_class=FORMATTER, epilog="example:\n  aer calibrate --robot "
                       "aer_torso --port /tmp/dxl -o torso.cal.toml")
    port_args(p)
    p.add_argument("--joints", default=None, metavar="J1,J2",
                   help="joints to measure (default: every joint)")
    p.add_argument("--gains", default="200,400,800", metavar="P1,P2",
                   help="P gains to measure each joint's stiffness at")
    p.add_argument("--settle", type=float, default=1.5, metavar="S",
                   help="seconds to let a joint settle before measuring")
    add_out(p, "calibration TOML to write (default: the robot's calibration file, which "
            "aer perform then uses)", old=("--output",), metavar="TOML")
    p.set_defaults(func=reported(cmd_calibrate))

    p = sub.add_parser("capture", help="record poses by hand into an action file",
                       formatter_class=FORMATTER, epilog="example:\n  aer capture --robot "
                       "aer_torso --port /tmp/dxl --joints r_elbow_pitch -o wave.act")
    port_args(p)
    p.add_argument("--joints", default=None, metavar="J1,J2",
                   help="joints to record; the others hold (default: every joint)")
    add_out(p, "action file to write", required=True, old=("--output",), metavar="FILE.act")
    p.add_argument("--name", default="captured", help="the action's name in the file")
    p.add_argument("--continuous", action="store_true",
                   help="record continuously at --rate instead of a pose per Enter")
    p.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="--continuous: samples per second (default: the robot's control "
                        "rate)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="--continuous: stop after S seconds (default: until q and Enter)")
    p.add_argument("--pose-duration", type=float, default=1.0, metavar="S",
                   help="each recorded pose's transition time in the action")
    p.set_defaults(func=reported(cmd_capture))


def cmd_calibrate(args: argparse.Namespace, out: Out = print_flush) -> int:
    from aer_robot.clocks import LockstepClock
    from aer_robot.hardware.robot import load_robot_hardware
    from aer_robot.hardware.stiffness import calibrate, default_calibration_path

    hw = load_robot_hardware(args.robot)
    try:
        try:
            gains = [int(g) for g in args.gains.split(",")]
        except ValueError:
            gains = []
        check(bool(gains) and all(0 < g <= 16383 for g in gains), "--gains", args.gains,
               "comma-separated P gains 1..16383, e.g. 200,400,800")
        positive("--settle", args.settle)
        check(args.baud is None or args.baud > 0, "--baud", args.baud, "bit/s > 0")
        output_file("-o", args.out)
    except BadOption as exc:
        out(f"error: {exc.message}")
        return EXIT_INPUT
    joints = args.joints.split(",") if args.joints else None
    with StopSignals() as guard:
        try:
            with _guarded_bus(args, hw) as bus:
                cal = calibrate(bus, hw, joints=joints, gains=gains, settle_s=args.settle,
                                clock=LockstepClock() if args.lockstep else None, out=out)
        except Interrupted as exc:  # calibrate's finally switched torque off
            out(f"interrupted ({exc}): no calibration written")
            return guard.exit_code
    path = args.out or default_calibration_path(hw.robot)
    cal.write(path)
    out(f"calibration of {len(cal.joints)} joints -> {path}")
    return EXIT_OK if cal.joints else EXIT_CHECK


def cmd_capture(args: argparse.Namespace, out: Out = print_flush) -> int:
    import queue

    from aer_robot.clocks import LockstepClock
    from aer_robot.hardware.capture import capture, write_action
    from aer_robot.hardware.robot import load_robot_hardware

    hw = load_robot_hardware(args.robot)
    try:
        positive("--rate", args.rate)
        positive("--duration", args.duration)
        positive("--pose-duration", args.pose_duration)
        check(args.baud is None or args.baud > 0, "--baud", args.baud, "bit/s > 0")
        output_file("-o", args.out)
    except BadOption as exc:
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
    with StopSignals() as guard:
        try:
            with _guarded_bus(args, hw) as bus:
                poses = capture(bus, hw, joints=joints, continuous=args.continuous,
                                rate_hz=args.rate, duration_s=args.duration,
                                poll=None if args.continuous else poll,
                                clock=LockstepClock() if args.lockstep else None, out=out)
        except Interrupted as exc:  # capture's finally switched torque off
            out(f"interrupted ({exc}): no action written")
            return guard.exit_code
    write_action(args.out, args.name, poses, continuous=args.continuous, robot=hw.robot,
                 pose_duration_s=args.pose_duration)
    out(f"{len(poses)} poses -> {args.out} (action {args.name!r})")
    return EXIT_OK if poses else EXIT_CHECK


@contextmanager
def _guarded_bus(args: argparse.Namespace, hw: RobotHardware) -> Iterator[Bus]:
    """The robot's bus at its protocol and baud (``--baud`` overrides), with the torque-off
    guardian where a servo has no bus watchdog (calibrate and capture enable torque)."""
    from aer_robot.hardware.client import Bus
    from aer_robot.hardware.guardian import guarded, off_table_ids

    with Bus(args.port, protocol=hw.bus.protocol,
             baud_bps=args.baud or hw.bus.baud_bps) as bus, \
            guarded(args.port, protocol=hw.bus.protocol, needed=no_watchdog(hw),
                    ids=off_table_ids(hw.bus.protocol,
                                      [(j.servo_id, j.model) for j in hw.joints])):
        yield bus
