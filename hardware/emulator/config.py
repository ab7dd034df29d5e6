"""The emulated bus's servo list: one :class:`ServoConfig` per servo, from a robot config
(:func:`servos_from_robot`) or ``ID:MODEL`` text (:func:`parse_servo_list`), and the baud
rates a model runs at (issue 6; docs/hardware.md, "The emulated bus")."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from aer_robot.errors import InputError, SourceLocation, did_you_mean
from aer_robot.hardware.dynamixel.control_table import ServoModel
from aer_robot.hardware.dynamixel.errors import DeviceError
from aer_robot.hardware.dynamixel.models import servo_model

P2_MAX_ID: Final = 252  # Protocol 2.0 IDs 0-252 (253 reserved, 254 broadcast)
P1_MAX_ID: Final = 253  # Protocol 1.0 IDs 0-253 (254 broadcast)

#: how far a servo's baud rate may be from the host's and still be heard (UART framing
#: tolerates a few percent: Protocol 1 value 34 is 57143 bit/s, which hears a 57600 host)
BAUD_TOLERANCE: Final = 0.03


def baud_value_near(model: ServoModel, bps: int) -> int | None:
    """The model's Baud Rate register value nearest ``bps`` within :data:`BAUD_TOLERANCE`
    (None: the model cannot run at that rate)."""
    best = min(model.baud_table.items(), key=lambda vb: abs(vb[1] - bps))
    return best[0] if abs(best[1] - bps) <= BAUD_TOLERANCE * bps else None


def bauds_match(servo_bps: int, host_bps: int) -> bool:
    return abs(servo_bps - host_bps) <= BAUD_TOLERANCE * host_bps


def baud_rates_text(model: ServoModel) -> str:
    """The rates a model runs at, short enough for an error message."""
    rates = sorted(set(model.baud_table.values()))
    if len(rates) <= 12:
        return f"one of {rates}"
    return (f"2000000/(value+1) bit/s, {rates[0]}-{rates[-1]} (within "
            f"{BAUD_TOLERANCE:.0%}: 57600, 115200, 1000000 work)")


@dataclass(frozen=True)
class ServoConfig:
    """One emulated servo and the plant joint it drives (``joint`` index into the plant)."""

    servo_id: int
    model: str
    joint: int = -1
    name: str = ""
    direction: int = 1
    zero_offset_rad: float = 0.0
    lower_rad: float = -math.pi
    upper_rad: float = math.pi
    rest_rad: float = 0.0
    firmware_version: int | None = None
    baud_bps: int | None = None
    return_delay_us: float | None = None



def servos_from_robot(robot: str | Path) -> tuple[list[ServoConfig], int, int]:
    """The servo list, protocol and baud of a robot config (joint i drives plant joint i)."""
    from aer_robot.hardware.robot import load_robot_hardware

    hw = load_robot_hardware(robot)
    servos = [ServoConfig(servo_id=j.servo_id, model=j.model.name, joint=j.index, name=j.name,
                          direction=j.direction, zero_offset_rad=j.zero_offset_rad,
                          lower_rad=j.lower_rad, upper_rad=j.upper_rad, rest_rad=j.rest_rad)
              for j in hw.joints]
    return servos, hw.bus.protocol, hw.bus.baud_bps


def parse_servo_list(text: str, where: SourceLocation | None = None) -> list[ServoConfig]:
    """``1:XM430-W350,2:AX-12A`` (id:model, comma separated) -> servo configs; bad input
    raises :class:`~aer_robot.errors.InputError` at ``where`` (default ``--servos``)."""
    from aer_robot.hardware.dynamixel.models import MODELS

    where = where or SourceLocation("--servos")
    out: list[ServoConfig] = []
    for k, part in enumerate(filter(None, (p.strip() for p in text.split(",")))):
        sid_text, colon, model_name = (x.strip() for x in part.partition(":"))
        if not colon or not sid_text or not model_name:
            raise InputError(where, repr(part), "ID:MODEL (e.g. 1:XM430-W350), comma "
                             "separated")
        try:
            model = servo_model(model_name)
        except DeviceError:
            raise InputError(where, f"servo model {model_name!r}", f"one of {sorted(MODELS)}",
                             suggestion=did_you_mean(model_name, MODELS)) from None
        top = P2_MAX_ID if model.protocol == 2 else P1_MAX_ID
        try:
            sid = int(sid_text)
        except ValueError:
            sid = -1
        if not 0 <= sid <= top:
            raise InputError(where, f"servo ID {sid_text!r} in {part!r}",
                             f"an ID 0-{top} (Protocol {model.protocol})")
        if any(c.servo_id == sid for c in out):
            raise InputError(where, f"servo ID {sid} twice", "each ID once")
        out.append(ServoConfig(servo_id=sid, model=model.name, joint=k))
    if not out:
        raise InputError(where, repr(text), "at least one ID:MODEL")
    return out


__all__ = ["BAUD_TOLERANCE", "P1_MAX_ID", "P2_MAX_ID", "ServoConfig", "baud_rates_text",
           "baud_value_near", "bauds_match", "parse_servo_list", "servos_from_robot"]
