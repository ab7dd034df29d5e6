"""The hardware layer's ``aer`` commands (thesis 7.5: perform on the servos; 10.2.6: live).

:func:`register` is this layer's ``aer_robot.commands`` entry point (pyproject.toml):
``live`` (:mod:`~aer_robot.hardware.commands.live`: it needs sim and hardware), ``bus
serve|budget``,
``scan``, ``servo`` (:mod:`~aer_robot.hardware.commands.bus`), ``perform``, ``telemetry``
(:mod:`~aer_robot.hardware.commands.perform`), ``calibrate``, ``capture``
(:mod:`~aer_robot.hardware.commands.calibrate`). ``aer rehearse --mode servo`` is
:mod:`~aer_robot.hardware.commands.rehearse_servo` (entry point ``aer_robot.rehearsal_modes``).
"""

from __future__ import annotations

from aer_robot.cli.common import SubParsers
from aer_robot.hardware.commands import bus, calibrate, live, perform


def register(sub: SubParsers) -> None:
    """Add the hardware layer's commands to ``aer``."""
    live.register(sub)
    bus.register(sub)
    perform.register(sub)
    calibrate.register(sub)


__all__ = ["register"]
