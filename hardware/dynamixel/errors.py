"""Errors of the Dynamixel device layer, and its did-you-mean helper.

The device package imports nothing of AER, so its errors have their own root,
:class:`DeviceError`. :mod:`aer_robot.hardware.errors` derives the hardware layer's
``ControlTableError`` and ``CodecError`` from these, so catching a device error also catches
the hardware layer's error of the same kind.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class DeviceError(Exception):
    """Root of the device layer's errors."""


class ControlTableError(DeviceError):
    """An unknown model or register, or a value outside a register's range."""


class CodecError(DeviceError):
    """A packet that cannot be encoded or decoded (bad length, CRC, checksum, header)."""


def did_you_mean(word: str, choices: Iterable[str]) -> str | None:
    """The closest of ``choices`` to ``word`` (or the one equal to it ignoring case), None
    when nothing is close; a plain ``str`` (a :class:`~enum.StrEnum` member's value), so a
    message quoting it with ``!r`` shows the name, not the enum's repr."""
    names = [str(c) for c in choices]
    close = difflib.get_close_matches(word, names, n=1, cutoff=0.6)
    if close:
        return close[0]
    by_lower = {n.lower(): n for n in names}
    return by_lower.get(word.lower())


__all__ = ["CodecError", "ControlTableError", "DeviceError", "did_you_mean"]
