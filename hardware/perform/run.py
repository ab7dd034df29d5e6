"""``perform``: check, prepare, connect and stream a plan (thesis 7.5 on a bus; the
entry of ``aer perform``)."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from aer_robot.brep import BRep
from aer_robot.clocks import Clock
from aer_robot.hardware.dynamixel.control_table import Family
from aer_robot.hardware.perform.performer import Out, Performer, PerformOptions
from aer_robot.hardware.perform.prepare import check_validation, prepare
from aer_robot.hardware.perform.summary import PerformResult
from aer_robot.hardware.robot import RobotHardware
from aer_robot.hardware.stiffness import load_calibration
from aer_robot.hardware.stream_bus import StreamBus
from aer_robot.hardware.telemetry import TelemetryWriter


def perform(brep: BRep, hw: RobotHardware, port: str, *, baud_bps: int | None = None,
            rate_hz: float | None = None, options: PerformOptions | None = None,
            clock: Clock | None = None, telemetry: Path | None = None, force: bool = False,
            calibration: Path | None = None, out: Out = print,
            on_performer: Callable[[Performer], None] | None = None,
            validation_dir: Path | None = None, guardian: bool | None = None
            ) -> PerformResult:
    """Check the validation record, prepare, connect and perform (see the module doc).

    ``guardian``: run :class:`aer_robot.hardware.guardian.Guardian` (torque off by broadcast if this
    process dies, ``kill -9`` included); None: where a servo has no bus watchdog (the
    Protocol 1 models)."""
    from aer_robot.hardware.client import Bus
    from aer_robot.hardware.guardian import guarded, off_table_ids

    out(check_validation(brep, hw, force=force, directory=validation_dir))
    prepared = prepare(brep, hw, rate_hz=rate_hz, calibration=load_calibration(calibration))
    bus = Bus(port, protocol=hw.bus.protocol, baud_bps=baud_bps or hw.bus.baud_bps,
              reply_timeout_s=options.reply_timeout_s if options is not None else None).open()
    writer = None
    if guardian is None:
        guardian = any(j.model.family is not Family.X for j in hw.joints)
    try:
        guard = guarded(port, protocol=hw.bus.protocol, needed=guardian,
                        ids=off_table_ids(hw.bus.protocol,
                                          [(j.servo_id, j.model) for j in hw.joints]))
        guard.__enter__()
    except BaseException:
        bus.close()
        raise
    try:
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids, direction=hw.direction,
                           zero_offset_rad=hw.zero_offset_rad)
        if telemetry is not None:
            writer = TelemetryWriter(telemetry, robot=hw.robot, joints=hw.skeleton.dof_names,
                                     ids=hw.ids, rate_hz=prepared.rate_hz,
                                     plan_hash=prepared.plan_hash)
        performer = Performer(prepared, stream, options=options, clock=clock, writer=writer,
                              out=out)
        if on_performer is not None:
            on_performer(performer)
        result = performer.run()
    finally:
        try:
            if writer is not None:
                writer.close()
            bus.close()
        finally:
            guard.__exit__(None, None, None)
    return result


__all__ = ["perform"]
