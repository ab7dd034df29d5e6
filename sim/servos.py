"""Servo figures the rehearsal checks a plan against (thesis 6.2.2: torque limits of the body).

The thesis warns that large gains "exceed the torque producing capabilities of real humans";
on a robot the limits are the servos' published stall torque and no-load speed. This module
is a small table of those two figures per Dynamixel model, enough for the validation report
(``sim.validate``) and for the current-mode damping correction of the simulator. The hardware
layer owns the full control tables; this is deliberately only the motor figures.

Sources: ``shared/reference/dynamixel.md`` (ROBOTIS e-Manual) for XM430-W350, XL430-W250,
AX-12A and MX-28 at 12 V; the e-Manual page ``docs/en/dxl/x/xl330-m288`` for XL330-M288 at its
recommended 5 V (docs/robots.md). Speeds are converted from rpm to rad/s.
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from aer_robot.errors import did_you_mean
from sim.errors import SimError


def rpm_to_rad_s(rpm: float) -> float:
    """Revolutions per minute to rad/s."""
    return rpm * 2.0 * math.pi / 60.0


@dataclass(frozen=True)
class ServoSpec:
    """A servo model's motor figures at its rated supply voltage."""

    model: str
    stall_torque_nm: float
    no_load_speed_rad_s: float
    supply_v: float
    source: str

    def __post_init__(self) -> None:
        if self.stall_torque_nm <= 0 or self.no_load_speed_rad_s <= 0:
            raise SimError(f"servo {self.model}: stall torque and no-load speed must be > 0")

    @property
    def back_emf_damping_nm_s_per_rad(self) -> float:
        """Viscous damping of the motor's back-EMF in voltage (PWM/position) mode:
        stall torque / no-load speed (reference/dynamixel.md, derived)."""
        return self.stall_torque_nm / self.no_load_speed_rad_s


_EMANUAL: Final = "ROBOTIS e-Manual via shared/reference/dynamixel.md"

SERVOS: Final[Mapping[str, ServoSpec]] = {
    s.model: s
    for s in (
        ServoSpec("XM430-W350", 4.1, rpm_to_rad_s(46.0), 12.0, _EMANUAL),
        ServoSpec("XL430-W250", 1.5, rpm_to_rad_s(61.0), 12.0, _EMANUAL),
        ServoSpec("XL330-M288", 0.52, rpm_to_rad_s(103.0), 5.0,
                  "ROBOTIS e-Manual docs/en/dxl/x/xl330-m288 (docs/robots.md)"),
        ServoSpec("AX-12A", 1.5, rpm_to_rad_s(59.0), 12.0, _EMANUAL),
        ServoSpec("MX-28", 2.5, rpm_to_rad_s(55.0), 12.0, _EMANUAL),
    )
}


def servo_spec(model: str) -> ServoSpec:
    """The figures of a servo model; raises :class:`SimError` with a did-you-mean."""
    try:
        return SERVOS[model]
    except KeyError:
        hint = did_you_mean(model, SERVOS)
        raise SimError(
            f"unknown servo model {model!r}; known: {sorted(SERVOS)}"
            + (f" (did you mean {hint!r}?)" if hint else "")
        ) from None


def joint_servo_models(config_path: Path, joint_names: Sequence[str]) -> tuple[str | None, ...]:
    """Per joint (in ``joint_names`` order) the ``servo_model`` of the robot TOML, None where
    a joint names none (test rigs). A model name not in :data:`SERVOS` raises."""
    with config_path.open("rb") as f:
        data = tomllib.load(f)
    by_name: dict[str, str | None] = {}
    for j in data.get("joint", []):
        model = j.get("servo_model")
        if model is not None:
            servo_spec(str(model))
        by_name[str(j.get("name"))] = None if model is None else str(model)
    return tuple(by_name.get(n) for n in joint_names)


__all__ = ["SERVOS", "ServoSpec", "joint_servo_models", "rpm_to_rad_s", "servo_spec"]
