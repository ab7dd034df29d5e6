"""The simulation layer's ``aer`` commands (thesis 7.5: rehearse; 5.5, 6.3.5: shape, tension).

:func:`register` is this layer's ``aer_robot.commands`` entry point (pyproject.toml):
``rehearse``, ``demo``, ``compare`` (:mod:`aer_robot.sim.commands.rehearse`), ``tension-scale`` and
``shape`` (:mod:`aer_robot.sim.commands.shape`), ``explore``
(:mod:`aer_robot.sim.commands.explore`). ``aer
robot import|check`` registers the same way, as the entry point ``robot``
(:func:`aer_robot.sim.robot_import.cli.add_commands`).
"""

from __future__ import annotations

from aer_robot.cli.common import SubParsers
from aer_robot.sim.commands import explore as explore_command
from aer_robot.sim.commands import rehearse, shape


def register(sub: SubParsers) -> None:
    """Add the simulation layer's commands to ``aer``."""
    rehearse.register(sub)
    shape.register(sub)
    explore_command.register(sub)


__all__ = ["register"]
