"""Small test rigs for the rehearsal simulators: the thesis's single limb (6.2.2, 6.2.5, 6.3).

The thesis argues with a 5 kg solid cylinder, 60 cm long, on a pin joint at one end.
:func:`limb_robot` writes it as a one-joint robot (a robot TOML and an MJCF, as in
``configs/robots``) and loads it, so every simulator and check runs on it unchanged;
:func:`limb_plan` builds a BRep of moves for it. Its joint is ``shoulder`` about y; ``zero``
says where the limb points at angle 0 (``"up"``, as Figs 6.12-6.13; ``"horizontal"``;
``"down"``). Tests, the calibration and the docs use it; shipped robots never do.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from aer_robot.brep import BRep, TransitionElement
from aer_robot.curves import Hermite2D
from aer_robot.labels import Label
from aer_robot.sim.errors import bad_argument
from aer_robot.sim.models import RobotModel, load_robot_model

GRAVITY_M_S2: Final = 9.81
#: the linear transition function p = t (tangents along the diagonal)
LINEAR: Final = Hermite2D(1.0, 1.0, 1.0, 1.0)
_DIRECTION: Final = {"up": (0.0, 0.0, 1.0), "horizontal": (1.0, 0.0, 0.0), "down": (0.0, 0.0, -1.0)}


def limb_robot(directory: Path, *, mass_kg: float = 5.0, length_m: float = 0.6,
               radius_m: float = 0.03, zero: str = "horizontal", lower_rad: float = -3.0,
               upper_rad: float = 3.0, setpoint_margin_rad: float = 0.1,
               damping_nm_s_per_rad: float = 0.0, armature_kg_m2: float = 0.0,
               gravity: bool = True, name: str = "limb") -> RobotModel:
    """Write and load the single-limb robot (a solid cylinder on a hinge at one end)."""
    if zero not in _DIRECTION:
        raise bad_argument("zero", zero, f"one of {sorted(_DIRECTION)}")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    dx, dy, dz = (length_m * c for c in _DIRECTION[zero])
    g = f"0 0 -{GRAVITY_M_S2}" if gravity else "0 0 0"
    mjcf = f"""<mujoco model="{name}">
  <compiler angle="radian"/>
  <option timestep="0.002" integrator="implicitfast" gravity="{g}"/>
  <worldbody>
    <body name="limb" pos="0 0 1">
      <joint name="shoulder" type="hinge" axis="0 1 0" damping="{damping_nm_s_per_rad}"
             armature="{armature_kg_m2}"/>
      <geom name="limb" type="cylinder" fromto="0 0 0 {dx} {dy} {dz}" size="{radius_m}"
            mass="{mass_kg}" contype="0" conaffinity="0"/>
      <site name="tip" pos="{dx} {dy} {dz}"/>
    </body>
  </worldbody>
</mujoco>
"""
    toml = f"""[robot]
name = "{name}"
mjcf = "{name}.xml"
floating_base = false
setpoint_margin_rad = {setpoint_margin_rad}

[segments]
limb = ""

[[joint]]
name = "shoulder"
segment = "limb"
zone = "arms"
lower_rad = {lower_rad}
upper_rad = {upper_rad}
rest_rad = 0.0
"""
    (directory / f"{name}.xml").write_text(mjcf, encoding="utf-8")
    config = directory / f"{name}.toml"
    config.write_text(toml, encoding="utf-8")
    return load_robot_model(config, mjcf_dir=directory)


@dataclass(frozen=True)
class Move:
    """One transition of a limb plan: to ``value_rad`` over ``duration_s`` from
    ``start_s``, tension from ``start_tension`` to ``end_tension`` (N.m/rad; None keeps the
    current), then held ``hold_s``."""

    start_s: float
    duration_s: float
    value_rad: float
    start_tension: float | None = None
    end_tension: float | None = None
    hold_s: float = 0.0
    curve: Hermite2D = LINEAR
    damping: float | None = None


def limb_plan(robot: RobotModel, moves: Sequence[Move], *, dof: str = "shoulder") -> BRep:
    """A BRep with the given moves on one DOF of a robot (default the limb's shoulder)."""
    brep = BRep(robot.skeleton)
    for k, mv in enumerate(moves):
        brep.add_transition_element(TransitionElement(
            track=dof, label=Label("test", 0, k, dof), action_id=0, start_s=mv.start_s,
            duration_s=mv.duration_s, hold_s=mv.hold_s, value=mv.value_rad, curve=mv.curve,
            start_tension=mv.start_tension, end_tension=mv.end_tension,
            start_damping=mv.damping, end_damping=mv.damping,
        ))
    brep.validate()
    return brep


__all__ = ["GRAVITY_M_S2", "LINEAR", "Move", "limb_plan", "limb_robot"]
