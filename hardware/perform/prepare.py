"""Preparing a plan for the servos (thesis 6.2.2, 6.26-6.28 on a bus): every control cycle's
registers at once, the gravity model, and the validation check (docs/hardware.md,
"Performing")."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.brep import BRep
from aer_robot.errors import AerError
from aer_robot.hardware.dynamixel.layout import servo_layout
from aer_robot.hardware.errors import HardwareError, ValidationRequired
from aer_robot.hardware.mapping import (
    JointDrive,
    RegisterPlan,
    cannot_follow,
    drives_for,
    map_to_registers,
    rehearsal_pd_path,
)
from aer_robot.hardware.robot import RobotHardware
from aer_robot.robot_config import RobotConfig, load_robot_config


@dataclass
class Prepared:
    """Everything the loop streams, per control cycle: arrays (n_t, n_joints)."""

    hw: RobotHardware
    rate_hz: float
    times_s: FloatArray
    plan_rad: FloatArray
    tension: FloatArray
    damping: FloatArray
    external_torque_nm: FloatArray
    registers: RegisterPlan
    drives: list[JointDrive]
    plan_hash: str
    warnings: list[str] = field(default_factory=list)
    #: per joint, why its servo cannot follow the rehearsed gain path
    #: (:func:`aer_robot.hardware.mapping.cannot_follow`); absent joints can
    cannot_follow: dict[str, list[str]] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        return int(self.times_s.size)


class GravityModel:
    """Gravity torque on each joint at a pose, from the robot's MuJoCo model: the rehearsal's
    predictive estimate :func:`aer_robot.sim.actuators.external_torque_rne` (``mj_rne`` at qdot =
    0),
    the base where the model's qpos0 has it. None of this for a robot without a model: then
    zero."""

    def __init__(self, hw: RobotHardware) -> None:
        self.ok = False
        try:
            import mujoco

            from aer_robot.sim.actuators import external_torque_rne
            from aer_robot.sim.models import load_robot_model

            rm = load_robot_model(hw.config)  # the config's one RobotModel
        except (ImportError, AerError, OSError):
            # no MuJoCo, or a robot config without a (loadable) model: zero gravity
            return
        self._mj = mujoco
        self._rne = external_torque_rne
        self.model = rm.model
        self.data = mujoco.MjData(rm.model)
        self.qpos0 = np.array(rm.model.qpos0)
        self.qadr = np.asarray(rm.qpos_adr)
        self.dadr = np.asarray(rm.dof_adr)
        self.mjcf_path = rm.mjcf_path
        self.ok = True

    def torque(self, q_rad: FloatArray) -> FloatArray:
        """(n_t, n) joint angles -> (n_t, n) gravity torques (N.m, the external torque)."""
        q = np.atleast_2d(q_rad)
        if not self.ok:
            return np.zeros_like(q)
        out = np.empty(q.shape)
        qpos = self.qpos0.copy()
        for k in range(q.shape[0]):
            qpos[self.qadr] = q[k]
            out[k] = self._rne(self.model, self.data, qpos)[self.dadr]
        return out



def prepare(brep: BRep, hw: RobotHardware, *, rate_hz: float | None = None,
            calibration: dict[str, tuple[float, float]] | None = None, gravity: bool = True,
            gravity_model: GravityModel | None = None) -> Prepared:
    """Registers for the whole plan at the control rate (see the module docstring)."""
    if brep.skeleton.dof_names != hw.skeleton.dof_names:
        raise HardwareError(f"the plan is for robot {brep.skeleton.robot!r}, the bus for "
                            f"{hw.robot!r}")
    rate = float(rate_hz or hw.bus.control_rate_hz)
    n_t = math.floor(brep.duration_s * rate + 1e-9) + 1
    times = np.arange(n_t) / rate
    s = brep.sample(times)
    n = hw.n
    value = np.array(s.value[:, :n])
    sk = hw.skeleton
    warnings: list[str] = []
    clipped = (value < sk.lower_rad) | (value > sk.upper_rad)
    if np.any(clipped):
        bad = sorted({sk.dof_names[j] for j in np.nonzero(clipped)[1]})
        warnings.append(f"planned angles outside the joint limits were clipped: {bad}")
        value = np.clip(value, sk.lower_rad, sk.upper_rad)
    speed = np.abs(np.diff(value, axis=0)) * rate if n_t > 1 else np.zeros((0, n))
    limit = np.array([j.model.motor.no_load_speed_rad_s for j in hw.joints])
    fast = np.any(speed > limit, axis=0)
    if np.any(fast):
        names = [hw.joints[j].name for j in np.nonzero(fast)[0]]
        warnings.append(f"the plan moves faster than the servos' no-load speed: {names}")
    g = gravity_model if gravity_model is not None else (GravityModel(hw) if gravity else None)
    tau = g.torque(value) if g is not None else np.zeros_like(value)
    layouts = [servo_layout(j.model) for j in hw.joints]
    drives = drives_for([j.model for j in hw.joints], layouts, hw.direction, hw.zero_offset_rad,
                        calibration=calibration, names=[j.name for j in hw.joints])
    # the goals and gains of the rehearsal that validated (its gain path, as a PD law)
    path = rehearsal_pd_path(brep, times, tau, g.torque if g is not None else np.zeros_like)
    regs = map_to_registers(value, path.stiffness_nm_per_rad, path.damping_nm_s_per_rad,
                            drives, sk.theta_low_rad, sk.theta_high_rad, external_torque_nm=tau,
                            setpoint_rad=path.setpoint_rad, damping_over_back_emf=True,
                            path_rate_hz=rate)
    follow = cannot_follow(regs, path, drives, [j.name for j in hw.joints], rate,
                           external_torque_nm=tau)
    warnings += [f"{name} cannot follow the rehearsed motion: {'; '.join(why)}"
                 for name, why in follow.items()]
    return Prepared(hw=hw, rate_hz=rate, times_s=times, plan_rad=value,
                    tension=np.array(s.tension), damping=np.array(s.damping),
                    external_torque_nm=tau, registers=regs, drives=drives,
                    plan_hash=brep.plan_hash(), warnings=warnings, cannot_follow=follow)


def check_validation(brep: BRep, hw: RobotHardware, *, force: bool = False,
                     directory: Path | None = None) -> str:
    """Refuse a plan without a passing validation record (unless ``force``); returns a line
    saying what was found."""
    from aer_robot.sim.validation_store import find_verdict, robot_config_hash

    g = GravityModel(hw)
    if not g.ok:
        if force:
            return "no MuJoCo model for this robot: no validation possible (--force given)"
        raise ValidationRequired(f"robot {hw.robot} has no MuJoCo model, so no plan can be "
                                 "validated for it; use --force to perform anyway")
    rh = robot_config_hash(hw.config, g.mjcf_path)
    record = find_verdict(brep.plan_hash(), rh, directory=directory)
    # the dynamic rehearsal must have passed, and no other stored mode (servo) failed
    failed_modes = sorted(mode for mode, rep in (record or {}).get("reports", {}).items()
                          if isinstance(rep, dict) and not rep.get("validated"))
    # and on the plain floor: a sticky-ground rehearsal welds the feet (7.7), no verdict
    floor = record is not None and record.get("ground") == "floor"
    if record is not None and record.get("validated") and floor and not failed_modes:
        modes = "+".join(sorted(record.get("reports", {})))
        return (f"validation record found: plan {brep.plan_hash()[:12]} passed on this robot "
                f"({modes})")
    what = "no validation record" if record is None else (
        f"the validation record failed ({', '.join(failed_modes) or 'dynamic'} rehearsal)"
        if floor or failed_modes else "no plain-floor dynamic rehearsal in the validation "
        "record (sticky ground is for exploration; rehearse with --ground floor)")
    if force:
        return f"{what} for this plan on this robot configuration (--force given)"
    raise ValidationRequired(
        f"{what} for plan {brep.plan_hash()[:12]} on robot {hw.robot} (config hash "
        f"{rh[:12]}): rehearse it first (aer rehearse PLAN --robot {hw.robot}) or use --force")


def plan_without_solver(scene: str | Path, robot: RobotConfig | str | Path | None = None
                        ) -> BRep:
    """Plan a scene with the MPI alone (no body shape solver: a rig has no MuJoCo model)."""
    from aer_robot.live.takes import plan_inputs
    from aer_robot.scene import load_scene

    config = None if robot is None else load_robot_config(robot)
    inputs = load_scene(str(scene), sketches=(), edits=(), robot=config)
    if robot is not None:
        where = robot.path if isinstance(robot, RobotConfig) else Path(robot)
        inputs.meta["robot_config"] = str(where.resolve())
    return plan_inputs(inputs)


def has_mjcf(robot: RobotConfig | str | Path) -> bool:
    """Whether a robot config names a MuJoCo model (``[robot] mjcf``)."""
    return load_robot_config(robot).has_mjcf


__all__ = ["GravityModel", "Prepared", "check_validation", "has_mjcf", "plan_without_solver",
           "prepare"]
