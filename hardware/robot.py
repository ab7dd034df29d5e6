"""The hardware half of a robot config: servo IDs, models, mounting and bus settings.

From the :class:`~aer_robot.robot_config.RobotConfig` read once, this module validates per
``[[joint]]`` ``servo_id``, ``servo_model``, ``direction`` (+1/-1) and ``zero_offset_rad``
(the servo's angle from its centre pulse at joint zero), and the ``[bus]`` table
(``protocol``, ``baud_bps``, ``return_delay_us``, ``control_rate_hz``); errors carry file,
line and column (``InputError``). docs/formats.md, "Robot configs".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.hardware.dynamixel import errors as device
from aer_robot.hardware.dynamixel.control_table import ServoModel
from aer_robot.hardware.dynamixel.models import servo_model
from aer_robot.hardware.errors import ControlTableError
from aer_robot.robot_config import RobotConfig, load_robot_config
from aer_robot.skeleton import Skeleton, config_number, locate

#: ``[bus]`` bounds (docs/formats.md "Limits"): the Dynamixel baud rates span 9600 bit/s to
#: 10.5 Mbit/s; the Return Delay Time register holds at most 254 x 2 us; a host loop faster
#: than 1 kHz is beyond any bus of servos
MIN_BAUD_BPS: Final = 9600
MAX_BAUD_BPS: Final = 10_500_000
MAX_RETURN_DELAY_US: Final = 508.0
MAX_CONTROL_RATE_HZ: Final = 1000.0


@dataclass(frozen=True)
class JointServo:
    """One joint's servo: ``index`` is the joint's DOF index in the skeleton."""

    index: int
    name: str
    servo_id: int
    model: ServoModel
    direction: int
    zero_offset_rad: float
    lower_rad: float
    upper_rad: float
    rest_rad: float


@dataclass(frozen=True)
class BusSettings:
    protocol: int = 2
    baud_bps: int = 1_000_000
    return_delay_us: float = 0.0
    control_rate_hz: float = 100.0


@dataclass(frozen=True)
class RobotHardware:
    """The servos of a robot in skeleton DOF order, and its bus settings."""

    robot: str
    config_path: Path
    skeleton: Skeleton
    joints: tuple[JointServo, ...]
    bus: BusSettings
    #: the robot config it was read from (the one object every layer is passed)
    config: RobotConfig

    @property
    def ids(self) -> tuple[int, ...]:
        return tuple(j.servo_id for j in self.joints)

    @property
    def n(self) -> int:
        return len(self.joints)

    def by_id(self, servo_id: int) -> JointServo:
        for j in self.joints:
            if j.servo_id == servo_id:
                return j
        raise ControlTableError(f"robot {self.robot} has no servo with ID {servo_id}")

    def by_name(self, name: str) -> JointServo:
        for j in self.joints:
            if j.name == name:
                return j
        raise ControlTableError(self.skeleton.unknown_track_message(name))

    @property
    def direction(self) -> NDArray[np.float64]:
        return np.array([float(j.direction) for j in self.joints])

    @property
    def zero_offset_rad(self) -> NDArray[np.float64]:
        return np.array([j.zero_offset_rad for j in self.joints])


def load_robot_hardware(robot: RobotConfig | str | Path) -> RobotHardware:
    """The servos and bus of a robot config (a :class:`RobotConfig`; a shipped robot name or
    a TOML path is read once through :func:`~aer_robot.robot_config.load_robot_config`)."""
    config = load_robot_config(robot)
    skeleton = config.skeleton
    fail = config.fail

    bus_raw = config.bus_table
    if not isinstance(bus_raw, dict):
        raise fail("[bus]", "a bus entry that is not a table", "[bus] protocol = 2 ...")
    protocol = bus_raw.get("protocol", 2)
    if isinstance(protocol, bool) or protocol not in (1, 2):
        raise fail("protocol", f"protocol = {protocol!r}", "1 or 2")
    bus = BusSettings(
        protocol=int(protocol),
        baud_bps=int(config_number(bus_raw, "baud_bps", fail, default=1_000_000,
                                   low=MIN_BAUD_BPS, high=MAX_BAUD_BPS, integer=True,
                                   what="a whole number of bit/s")),
        return_delay_us=config_number(bus_raw, "return_delay_us", fail, default=0.0, low=0.0,
                                      high=MAX_RETURN_DELAY_US, what="microseconds"),
        control_rate_hz=config_number(bus_raw, "control_rate_hz", fail, default=100.0,
                                      low=0.0, high=MAX_CONTROL_RATE_HZ, low_open=True,
                                      what="a loop rate in Hz"))
    joints: list[JointServo] = []
    seen: dict[int, str] = {}
    for k, (dof, j) in enumerate(zip(skeleton.dofs, config.joints, strict=True)):
        anchor, _ = locate(config.text, f'"{dof.name}"')
        sid = j.get("servo_id")
        if isinstance(sid, bool) or not isinstance(sid, int) or not 0 <= sid <= (
                252 if bus.protocol == 2 else 253):
            raise fail("servo_id", f"servo_id = {sid!r} for joint {dof.name!r}",
                       "an integer servo ID (0-252 on Protocol 2)", anchor)
        if sid in seen:
            raise fail("servo_id", f"servo_id {sid} on {dof.name!r} and {seen[sid]!r}",
                       "one ID per servo", anchor)
        seen[sid] = dof.name
        try:
            model = servo_model(str(j.get("servo_model", "")))
        except device.ControlTableError as exc:
            raise fail("servo_model", str(exc), "a known servo model", anchor) from None
        if model.protocol != bus.protocol:
            raise fail("servo_model", f"{model.name} (Protocol {model.protocol}) on a "
                       f"Protocol {bus.protocol} bus", "servos of the bus's protocol", anchor)
        direction = j.get("direction", 1)
        if isinstance(direction, bool) or direction not in (1, -1):
            raise fail("direction", f"direction = {direction!r}", "1 or -1", anchor)
        zero = config_number(j, "zero_offset_rad", fail, default=0.0, low=-math.pi,
                             high=math.pi, anchor=anchor,
                             what="the servo's angle at joint zero, in radians")
        joints.append(JointServo(index=k, name=dof.name, servo_id=sid, model=model,
                                 direction=int(direction), zero_offset_rad=zero,
                                 lower_rad=dof.lower_rad, upper_rad=dof.upper_rad,
                                 rest_rad=dof.rest_rad))
    return RobotHardware(robot=skeleton.robot, config_path=config.path, skeleton=skeleton,
                         joints=tuple(joints), bus=bus, config=config)


__all__ = ["BusSettings", "JointServo", "RobotHardware", "load_robot_hardware"]
