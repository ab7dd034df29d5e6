"""Errors of the hardware layer: one class per kind of failure, with the data on the exception.

Everything derives from :class:`aer_robot.errors.AerError` (the project's one root), through
:class:`HardwareError`. Communication failures carry the servo ids and the SDK's result code;
register errors carry the register and the value, so the command line can print one clear
line and a caller can react without parsing messages.
"""

from __future__ import annotations

from collections.abc import Sequence

from aer_robot.errors import AerError
from aer_robot.hardware.dynamixel import errors as device


class HardwareError(AerError):
    """Root of the hardware layer's errors."""


class ControlTableError(HardwareError, device.ControlTableError):
    """An unknown model or register, or a value outside a register's range, found by the
    hardware layer (the device layer raises its base, which catches both)."""


class CodecError(HardwareError, device.CodecError):
    """A packet that cannot be encoded or decoded (bad length, CRC, checksum, header), found
    by the hardware layer (the device layer raises its base, which catches both)."""


class CommError(HardwareError):
    """The bus did not deliver: no reply, a corrupt reply, or a port that cannot be opened.

    ``ids`` are the servos involved; ``result`` is the dynamixel-sdk COMM_* code (0 if none).
    """

    def __init__(self, message: str, *, ids: Sequence[int] = (), result: int = 0) -> None:
        self.ids = tuple(ids)
        self.result = result
        super().__init__(message)


class ServoError(HardwareError):
    """A servo answered with an error in its status packet (Protocol 2 error number or
    Protocol 1 error bits), or reports a hardware error (alert)."""

    def __init__(self, message: str, *, servo_id: int, error: int, register: str = "") -> None:
        self.servo_id = servo_id
        self.error = error
        self.register = register
        super().__init__(message)


class SetupError(HardwareError):
    """The servos on the bus do not match the robot config (missing IDs, wrong models)."""

    def __init__(self, message: str, *, missing: Sequence[int] = (),
                 wrong_model: Sequence[tuple[int, str, str]] = ()) -> None:
        self.missing = tuple(missing)
        self.wrong_model = tuple(wrong_model)
        super().__init__(message)


class SafetyStop(HardwareError):
    """The streamer stopped a performance on purpose (policy ``stop``); ``reason`` says why."""

    def __init__(self, reason: str, *, servo_ids: Sequence[int] = ()) -> None:
        self.reason = reason
        self.servo_ids = tuple(servo_ids)
        super().__init__(reason)


class ValidationRequired(HardwareError):
    """A plan without a passing rehearsal record was given to ``perform`` without --force."""


__all__ = [
    "CodecError", "CommError", "ControlTableError", "HardwareError", "SafetyStop",
    "ServoError", "SetupError", "ValidationRequired",
]
