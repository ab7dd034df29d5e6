"""Servo motor figures the rehearsal checks a plan against (thesis 6.2.2: the body's torque limits).

Stall torque and no-load speed per servo model, for the validation report
(``aer_robot.sim.validate``)
and the current-mode damping correction of the simulator. The figures are the device
layer's (:class:`aer_robot.hardware.dynamixel.control_table.MotorSpec`, e-Manual sources there);
this module only says which models a rehearsal accepts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Final

from aer_robot.errors import did_you_mean
from aer_robot.hardware.dynamixel.control_table import MotorSpec
from aer_robot.hardware.dynamixel.models import MODELS
from aer_robot.robot_config import RobotConfig, load_robot_config
from aer_robot.sim.errors import SimError

#: the servo models a robot TOML may name for a rehearsal
REHEARSED_MODELS: Final = ("XM430-W350", "XL430-W250", "XL330-M288", "AX-12A", "MX-28",
                           # the humanoids' servos of issue 12
                           "XM540-W270", "XM540-W150", "XH430-W350", "XH430-W210",
                           "XH540-W270", "MX-64", "MX-64(2.0)", "MX-106", "MX-106(2.0)",
                           "AX-18A", "XL-320")
#: their motor figures at the rated supply voltage (the device layer's objects)
SERVOS: Final[Mapping[str, MotorSpec]] = {name: MODELS[name].motor for name in REHEARSED_MODELS}


def servo_spec(model: str) -> MotorSpec:
    """The figures of a servo model; raises :class:`SimError` with a did-you-mean."""
    try:
        return SERVOS[model]
    except KeyError:
        hint = did_you_mean(model, SERVOS)
        raise SimError(
            f"unknown servo model {model!r}; known: {sorted(SERVOS)}"
            + (f" (did you mean {hint!r}?)" if hint else "")
        ) from None


def joint_servo_models(config: RobotConfig | Path, joint_names: Sequence[str]
                       ) -> tuple[str | None, ...]:
    """Per joint (in ``joint_names`` order) the ``servo_model`` of the robot config (a path
    is read once, :func:`~aer_robot.robot_config.load_robot_config`), None where a joint
    names none (test rigs). A model name not in :data:`SERVOS` raises."""
    by_name: dict[str, str | None] = {}
    for name, j in load_robot_config(config).joint_tables.items():
        model = j.get("servo_model")
        if model is not None:
            servo_spec(str(model))
        by_name[name] = None if model is None else str(model)
    return tuple(by_name.get(n) for n in joint_names)


__all__ = ["REHEARSED_MODELS", "SERVOS", "joint_servo_models", "servo_spec"]
