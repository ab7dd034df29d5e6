"""The Dynamixel device layer: control tables, units, packet codec, wire layout, firmware model.

Plain data and numpy, no AER import: ``sim`` (motor figures) and the rest of ``hardware``
build on it. Modules, bottom up: ``errors``; ``control_table`` (the types) and ``models``
(the rows, motor figures included); ``units``; ``protocol`` (the codec); ``layout`` (the
streamed blocks, sync groups, the cycle's packets, the bus budget); ``firmware`` (the servo
firmware, motor and thermal model). docs/hardware.md, "The device layer", is the guide.
"""

from aer_robot.hardware.dynamixel import firmware, layout, protocol, units
from aer_robot.hardware.dynamixel.control_table import (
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
from aer_robot.hardware.dynamixel.errors import (
    CodecError,
    ControlTableError,
    DeviceError,
    did_you_mean,
)
from aer_robot.hardware.dynamixel.firmware import FirmwareBank
from aer_robot.hardware.dynamixel.layout import (
    GroupPackets,
    PacketTable,
    ServoLayout,
    SyncGroup,
    budget,
    command_dtype,
    plan_groups,
    servo_layout,
    telemetry_dtype,
)
from aer_robot.hardware.dynamixel.models import (
    MODELS,
    MODELS_BY_NUMBER,
    model_by_number,
    servo_model,
)
from aer_robot.hardware.dynamixel.units import JointPulses, pulses_to_rad, rad_to_pulses

__all__ = [
    "HW_ELECTRICAL_SHOCK", "HW_ENCODER", "HW_INPUT_VOLTAGE", "HW_OVERHEATING", "HW_OVERLOAD",
    "MODELS", "MODELS_BY_NUMBER", "MODE_CURRENT", "MODE_CURRENT_BASED_POSITION",
    "MODE_EXTENDED_POSITION", "MODE_POSITION", "MODE_PWM", "MODE_VELOCITY", "P1_ANGLE_LIMIT",
    "P1_CHECKSUM", "P1_INPUT_VOLTAGE", "P1_INSTRUCTION", "P1_OVERHEATING", "P1_OVERLOAD",
    "P1_RANGE", "RPM_TO_RAD_S", "TWO_PI", "Access", "Area", "CodecError", "ControlTableError",
    "DeviceError", "Family", "FirmwareBank", "GroupPackets", "IndirectBank", "JointPulses",
    "MotorSpec", "PacketTable", "Reg", "Register", "ServoLayout", "ServoModel", "SyncGroup",
    "ThermalSpec", "budget", "command_dtype", "did_you_mean", "firmware", "layout",
    "model_by_number", "plan_groups", "protocol", "pulses_to_rad", "rad_to_pulses",
    "servo_layout", "servo_model", "telemetry_dtype", "units",
]
