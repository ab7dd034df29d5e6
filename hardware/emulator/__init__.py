"""An emulated Dynamixel bus on a pseudo-terminal, driven by a plant, with faults (issue 6).

The unmodified dynamixel-sdk opens the pty's slave path like a serial port. Modules:
:mod:`.config` (servo lists), :mod:`.servo` (a servo's control table and rules),
:mod:`.plant`, :mod:`.faults`, :mod:`.persistence` (EEPROM between runs), :mod:`.observe`
(counters, packet log), :mod:`.core` (state, who hears, faults, watchdog), :mod:`.dispatch`
(Protocol 1/2), :mod:`.control` (control socket), :mod:`.transport` (pty, pacing:
:class:`Emulator`), :mod:`.harness` (:func:`emulated_bus`), :mod:`.cli` (``aer bus serve``).
docs/hardware.md, "The emulated bus", describes the whole.
"""

from aer_robot.hardware.emulator.config import (
    ServoConfig,
    baud_rates_text,
    baud_value_near,
    parse_servo_list,
    servos_from_robot,
)
from aer_robot.hardware.emulator.control import ControlClient
from aer_robot.hardware.emulator.faults import (
    FaultKind,
    FaultSpec,
    faults_from,
    load_faults,
    parse_fault,
)
from aer_robot.hardware.emulator.harness import (
    BusHandle,
    build_emulator,
    emulated_bus,
    emulated_port,
)
from aer_robot.hardware.emulator.observe import PacketLog, Stats
from aer_robot.hardware.emulator.plant import MujocoPlant, Plant, SimplePlant
from aer_robot.hardware.emulator.transport import Emulator

__all__ = [
    "BusHandle",
    "ControlClient",
    "Emulator",
    "FaultKind",
    "FaultSpec",
    "MujocoPlant",
    "PacketLog",
    "Plant",
    "ServoConfig",
    "SimplePlant",
    "Stats",
    "baud_rates_text",
    "baud_value_near",
    "build_emulator",
    "emulated_bus",
    "emulated_port",
    "faults_from",
    "load_faults",
    "parse_fault",
    "parse_servo_list",
    "servos_from_robot",
]
