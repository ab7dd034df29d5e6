"""The device layer's errors reach ``aer``'s one error map as hardware errors (exit 4).

``aer_robot.hardware.dynamixel`` imports nothing of AER, so its :class:`DeviceError` is no
``AerError``; :func:`reported` wraps a hardware command so one that escapes becomes a
:class:`~aer_robot.hardware.errors.HardwareError` and :func:`aer_robot.cli.main` maps it without
importing any layer (thesis 7.5: stop cleanly, say why).
"""

from __future__ import annotations

import argparse
import functools
from collections.abc import Callable

from aer_robot.errors import AerError
from aer_robot.hardware.dynamixel.errors import DeviceError
from aer_robot.hardware.errors import HardwareError


def reported(func: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
    """``func``, raising a :class:`HardwareError` for a device error that is no AerError."""

    @functools.wraps(func)
    def run(args: argparse.Namespace) -> int:
        try:
            return func(args)
        except DeviceError as exc:
            if isinstance(exc, AerError):  # the hardware layer's ControlTableError, ...
                raise
            raise HardwareError(str(exc)) from exc

    return run


__all__ = ["reported"]
