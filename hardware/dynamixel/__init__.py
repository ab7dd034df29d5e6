"""The Dynamixel device layer: control tables, units, packet codec, wire layout, firmware model.

Plain data and numpy, no AER import: ``sim`` (motor figures) and the rest of ``hardware``
build on it. Modules, bottom up: :mod:`~hardware.dynamixel.errors`,
:mod:`~hardware.dynamixel.control_table` (the types) and :mod:`~hardware.dynamixel.models`
(the rows); docs/hardware.md, "The device layer", is the guide.
"""

from hardware.dynamixel.control_table import (
    HW_ELECTRICAL_SHOCK,
    HW_ENCODER,
    HW_INPUT_VOLTAGE,
    HW_OVERHEATING,
    HW_OVERLOAD,
    MODE_CURRENT,
    MODE_CURRENT_BASED_POSITION,
    MODE_EXTENDED_POSITION,
    MODE_POSITION,
    MODE_PWM,
    MODE_VELOCITY,
    P1_ANGLE_LIMIT,
    P1_CHECKSUM,
    P1_INPUT_VOLTAGE,
    P1_INSTRUCTION,
    P1_OVERHEATING,
    P1_OVERLOAD,
    P1_RANGE,
    RPM_TO_RAD_S,
    TWO_PI,
    Access,
    Area,
    Family,
    IndirectBank,
    MotorSpec,
    Reg,
    Register,
    ServoModel,
    ThermalSpec,
)
from hardware.dynamixel.errors import CodecError, ControlTableError, DeviceError, did_you_mean
from hardware.dynamixel.models import MODELS, MODELS_BY_NUMBER, model_by_number, servo_model

__all__ = [
    "HW_ELECTRICAL_SHOCK", "HW_ENCODER", "HW_INPUT_VOLTAGE", "HW_OVERHEATING", "HW_OVERLOAD",
    "MODELS", "MODELS_BY_NUMBER", "MODE_CURRENT", "MODE_CURRENT_BASED_POSITION",
    "MODE_EXTENDED_POSITION", "MODE_POSITION", "MODE_PWM", "MODE_VELOCITY", "P1_ANGLE_LIMIT",
    "P1_CHECKSUM", "P1_INPUT_VOLTAGE", "P1_INSTRUCTION", "P1_OVERHEATING", "P1_OVERLOAD",
    "P1_RANGE", "RPM_TO_RAD_S", "TWO_PI", "Access", "Area", "CodecError", "ControlTableError",
    "DeviceError", "Family", "IndirectBank", "MotorSpec", "Reg", "Register", "ServoModel",
    "ThermalSpec", "did_you_mean", "model_by_number", "servo_model",
]
