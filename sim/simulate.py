"""Rehearsing a plan on MuJoCo, kinematically or dynamically (thesis 6.2.8, 7.5, 7.7).

:func:`rehearse` checks its arguments, builds (or copies) the robot's rehearsal model and
runs :func:`aer_robot.sim.kinematic.rehearse_kinematic` or
:class:`aer_robot.sim.dynamic.DynamicRehearsal`.
The parts: :mod:`aer_robot.sim.sim_model` (model build and cache), :mod:`aer_robot.sim.feet`
(planting,
stance), :mod:`aer_robot.sim.contacts` (contacts, hulls), :mod:`aer_robot.sim.rehearsal` (the
record, reactive
controllers). docs/rehearsal.md describes the simulators and the placeholder stance hold.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Final

from aer_robot.brep import BRep
from aer_robot.robot_config import RobotConfig
from aer_robot.sim.actuators import Compensation, GainSpace
from aer_robot.sim.dynamic import DynamicRehearsal
from aer_robot.sim.errors import SimError, bad_argument
from aer_robot.sim.kinematic import rehearse_kinematic
from aer_robot.sim.models import RobotModel
from aer_robot.sim.rehearsal import ReactiveController, Rehearsal
from aer_robot.sim.shove_response import rehearsal_end_s
from aer_robot.sim.sim_model import SimModel, build_sim_model

MODES: Final = ("dynamic", "kinematic")
GROUNDS: Final = ("sticky", "floor")
ACTUATORS: Final = ("antagonistic", "pd")
LOWER_BODY: Final = ("hold", "plan")


def rehearse(
    brep: BRep,
    robot: RobotConfig | str | Path | RobotModel | SimModel = "aer_humanoid",
    mode: str = "dynamic",
    *,
    ground: str = "sticky",
    actuator: str = "antagonistic",
    timestep_s: float = 0.002,
    control_rate_hz: float = 500.0,
    frame_rate_hz: float = 50.0,
    compensation: Mapping[str, Compensation | str] | None = None,
    sampling_rate_hz: float = 50.0,
    compensation_rate_hz: float = 50.0,
    servo_mode: str = "position",
    lower_body: str = "hold",
    stance_tension_nm_per_rad: float | None = None,
    controllers: Sequence[ReactiveController] = (),
    settle_s: float = 0.5,
    end_s: float | None = None,
    analyse_gains: bool | None = None,
    progress: bool = False,
) -> Rehearsal:
    """Rehearse a plan on a robot's MuJoCo model, kinematically or dynamically.

    Args:
        brep: the plan; its skeleton must be the robot's.
        robot: a shipped robot name, a robot TOML path, a RobotModel or a SimModel.
        mode: ``"dynamic"`` (antagonistic actuators, physics) or ``"kinematic"``.
        ground: ``"sticky"`` (stance feet welded where they stand, 7.7) or ``"floor"``.
        actuator: ``"antagonistic"`` or ``"pd"``: the space transitions interpolate in
            (6.2.5); the torque law is the same (6.2.4).
        timestep_s: physics step (s).
        control_rate_hz: control signal rate; its period must be a whole number of steps.
        frame_rate_hz: rate of frames (contacts, COM, support, rendering); kinematic
            mode samples the plan at this rate.
        compensation: per DOF / zone / "*" compensation method
        (aer_robot.sim.actuators.Compensation).
        sampling_rate_hz: how often the sampling method re-estimates external torques.
        compensation_rate_hz: rate of the planned-gravity estimate (interpolated between).
        servo_mode: ``"position"`` (joint damping includes the servo's back-EMF, as the
            MJCF is written) or ``"current"`` (back-EMF compensated by the current loop).
        lower_body: ``"hold"`` (placeholder stance hold, docs/rehearsal.md) or
            ``"plan"`` (the plan's own gains, e.g. when a balance controller is given).
        stance_tension_nm_per_rad: the stance hold's tension floor; None: M g h_com.
        controllers: reactive controllers called before every control step (7.5).
        settle_s: dynamic mode: time the robot settles at the initial pose before t = 0.
        end_s: rehearse up to this time (default: the plan's duration; dynamic mode: until
            every shove has ended plus SHOVE_RECOVERY_S, holding the plan's last pose).
        analyse_gains: run the low-gain scan (6.2.6); default on in dynamic mode, off in
            kinematic mode (it costs about as much as the kinematic rehearsal itself).
        progress: show a progress bar (tqdm).
    """
    if mode not in MODES:
        raise bad_argument("mode", mode, f"one of {MODES}")
    if ground not in GROUNDS:
        raise bad_argument("ground", ground, f"one of {GROUNDS}")
    if actuator not in ACTUATORS:
        raise bad_argument("actuator", actuator, f"one of {ACTUATORS}")
    if lower_body not in LOWER_BODY:
        raise bad_argument("lower_body", lower_body, f"one of {LOWER_BODY}")
    for name, val in (("timestep_s", timestep_s), ("control_rate_hz", control_rate_hz),
                      ("frame_rate_hz", frame_rate_hz), ("sampling_rate_hz", sampling_rate_hz),
                      ("compensation_rate_hz", compensation_rate_hz)):
        if not (math.isfinite(val) and val > 0):
            raise bad_argument(name, val, "a positive number")
    if settle_s < 0:
        raise bad_argument("settle_s", settle_s, "a number >= 0")
    wall0 = time.perf_counter()
    sim = robot.copy() if isinstance(robot, SimModel) else build_sim_model(
        robot, servo_mode=servo_mode)
    if brep.skeleton.dof_names != sim.robot.joint_names:
        raise SimError(f"plan is for robot {brep.skeleton.robot!r} "
                       f"({len(brep.skeleton.dof_names)} DOFs), the model is "
                       f"{sim.robot.name!r} ({sim.n_dofs} joints)")
    duration = float(end_s) if end_s is not None else (
        brep.duration_s if mode == "kinematic"
        else rehearsal_end_s(brep.duration_s, brep.meta.get("shoves")))
    if duration <= 0:
        raise bad_argument("end_s", end_s, "a positive end time (or a plan with a duration)")
    if mode == "kinematic":
        return rehearse_kinematic(brep, sim, duration, frame_rate_hz, wall0,
                                   analyse=bool(analyse_gains), control_rate_hz=control_rate_hz,
                                   controllers=tuple(controllers))
    return DynamicRehearsal(
        brep, sim, duration, ground=ground, space=GainSpace(actuator), timestep_s=timestep_s,
        control_rate_hz=control_rate_hz, frame_rate_hz=frame_rate_hz,
        compensation=compensation, sampling_rate_hz=sampling_rate_hz,
        compensation_rate_hz=compensation_rate_hz, lower_body=lower_body,
        stance_tension=stance_tension_nm_per_rad, controllers=tuple(controllers),
        settle_s=settle_s, analyse=True if analyse_gains is None else analyse_gains,
        progress=progress, wall0=wall0,
    ).run()


__all__ = [
    "ACTUATORS", "GROUNDS", "LOWER_BODY", "MODES", "rehearse",
]
