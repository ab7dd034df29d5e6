"""The rehearsal model of a robot: its MJCF with gains-as-controls actuators (thesis 6.2.3, 7.7).

Three MuJoCo actuators per joint whose controls are the antagonistic actuator's PD terms
(u0 = kL thL + kH thH, -K, -kd; eq 6.8 in the form of 6.23-6.28), the servo stall torque
as the joint's force range, and one inactive weld per foot for the sticky ground (7.7).
Named robots are compiled once per process and copied per use (docs/rehearsal.md).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray, IndexArray
from aer_robot.robot_config import RobotConfig, load_robot_config
from aer_robot.sim.errors import SimError, bad_argument
from aer_robot.sim.models import RobotModel, apply_joint_limits, load_robot_model, robot_spec
from aer_robot.sim.servos import joint_servo_models, servo_spec
from aer_robot.sim.validation_store import robot_config_hash

SERVO_MODES: Final = ("position", "current")
#: the robot TOML's table and key of the floor's sliding friction (7.7 PlaneGround)
FRICTION_KEY: Final = ("ground", "friction")
FOOT_SITES: Final = ("l_foot", "r_foot")


@dataclass(frozen=True, eq=False)
class SimModel:
    """A robot's MuJoCo model rebuilt for rehearsal.

    Every joint gets three actuators (controls in ``ctrl`` order ``[u0 | -K | -kd]``, each
    block in DOF order): a unit-gain motor with control ``u0 = kL thL + kH thH`` (N.m), an
    affine-gain actuator with gain ``q`` and control ``-K`` (force ``-K q``), and one with
    gain ``qdot`` and control ``-kd`` (force ``-kd qdot``): tau = u0 - K q - kd qdot, eq 6.8
    in its PD form (6.23-6.28). The velocity term is integrated implicitly by
    ``implicitfast``. The joints' ``actuatorfrcrange`` (the servo stall torque) clamps the sum.
    For each foot site (``l_foot``, ``r_foot``) a weld to a site on a mocap body (its pose is
    run-time state), inactive until the
    sticky ground switches it on. ``servo_mode="current"`` removes the back-EMF share from the
    joint damping (docs/robots.md: the model's damping is for position/PWM mode).
    """

    robot: RobotModel
    model: Any
    servo_mode: str
    act_bias: IndexArray
    act_stiffness: IndexArray
    act_damping: IndexArray
    foot_sites: IndexArray
    foot_bodies: IndexArray
    sticky_eq: IndexArray
    sticky_sites: IndexArray
    floor_geoms: IndexArray
    geom_is_floor: NDArray[np.bool_]
    root_body: int
    stall_torque_nm: FloatArray
    servo_models: tuple[str | None, ...]
    robot_hash: str

    @property
    def n_dofs(self) -> int:
        return self.robot.n_joints

    @property
    def floating_base(self) -> bool:
        return self.robot.floating_base

    @property
    def has_feet(self) -> bool:
        return self.foot_sites.size > 0

    def copy(self) -> SimModel:
        """A copy with its own MjModel (runs edit weld anchors and the floor flags)."""
        return SimModel(**{**self.__dict__, "model": _copy_model(self.model)})


def _copy_model(model: Any) -> Any:
    return copy.copy(model)


_CACHE: dict[tuple[str, str], tuple[tuple[float, ...], SimModel]] = {}


def _stamps(config: Path, rm: RobotModel) -> tuple[float, ...]:
    """Modification times of the TOML and every model file (an edited include rebuilds)."""
    files = [config, rm.mjcf_path, *rm.model_files]
    return tuple(p.stat().st_mtime if p.exists() else -1.0 for p in files)


def build_sim_model(robot: RobotConfig | str | Path | RobotModel, *,
                    servo_mode: str = "position") -> SimModel:
    """The rehearsal model of a robot (its RobotConfig, a shipped name, a TOML path or a
    loaded RobotModel).

    Named robots are compiled once per process (rebuilt when the TOML or MJCF changes) and
    copied per call.
    """
    if servo_mode not in SERVO_MODES:
        raise bad_argument("servo_mode", servo_mode, f"one of {SERVO_MODES}")
    if isinstance(robot, RobotModel):
        return _build(robot, servo_mode)
    rc = load_robot_config(robot)
    config = rc.path.resolve()
    key = (str(config), servo_mode)
    hit = _CACHE.get(key)
    if hit is not None:
        stamps, sim = hit
        if stamps == _stamps(config, sim.robot):
            return sim.copy()
    sim = _build(load_robot_model(rc), servo_mode)
    _CACHE[key] = (_stamps(config, sim.robot), sim)
    return sim.copy()


def floor_friction(config: RobotConfig | Path) -> float | None:
    """The robot config's ``[ground] friction`` (sliding coefficient of foot on floor), or
    None when it has none (the MJCF's floor friction stays). Not finite or not > 0: an
    :class:`~aer_robot.errors.InputError` naming the file, line and key
    (:meth:`~aer_robot.robot_config.RobotConfig.ground_friction`)."""
    return load_robot_config(config).ground_friction()


def _build(rm: RobotModel, servo_mode: str, spec: Any | None = None) -> SimModel:
    """``spec``: the model's MjSpec when the caller edited it (calibration's pinned base,
    ``rm`` bound to its compiled form); default a fresh one of ``rm``."""
    spec = robot_spec(rm) if spec is None else spec
    for act in list(spec.actuators):
        spec.delete(act)
    names = rm.joint_names
    off = mujoco.mjtLimited.mjLIMITED_FALSE
    joint = mujoco.mjtTrn.mjTRN_JOINT
    for suffix, gaintype, gain in (
        ("u0", mujoco.mjtGain.mjGAIN_FIXED, [1.0]),
        ("K", mujoco.mjtGain.mjGAIN_AFFINE, [0.0, 1.0]),
        ("kd", mujoco.mjtGain.mjGAIN_AFFINE, [0.0, 0.0, 1.0]),
    ):
        for n in names:
            spec.add_actuator(name=f"{n}:{suffix}", target=n, trntype=joint, gaintype=gaintype,
                              gainprm=gain + [0.0] * (10 - len(gain)), ctrllimited=off,
                              forcelimited=off)
    present_feet = [f for f in FOOT_SITES if any(s.name == f for s in spec.sites)]
    for foot in present_feet:
        # the anchor is a mocap body: its pose is state (d.mocap_pos/quat), set at run time
        anchor = spec.worldbody.add_body(name=f"sticky:{foot}", mocap=True)
        anchor.add_site(name=f"sticky:{foot}", group=5)
        spec.add_equality(name=f"sticky:{foot}", type=mujoco.mjtEq.mjEQ_WELD,
                          objtype=mujoco.mjtObj.mjOBJ_SITE, name1=foot, name2=f"sticky:{foot}",
                          active=False)
    try:
        model = spec.compile()
    except ValueError as exc:
        raise SimError(f"{rm.mjcf_path}: rehearsal model does not compile ({exc})") from None
    ids = np.array([model.joint(n).id for n in names], dtype=np.intp)
    if not np.array_equal(ids, rm.joint_ids):
        raise SimError(f"{rm.mjcf_path}: joint ids changed when the actuators were replaced")
    apply_joint_limits(model, ids, rm.skeleton.lower_rad, rm.skeleton.upper_rad)
    n_joints = len(names)
    rc = rm.config or load_robot_config(rm.config_path)
    servo_models = joint_servo_models(rc, names)
    dof_adr = np.asarray(rm.dof_adr)
    if servo_mode == "current":
        for j, sm in enumerate(servo_models):
            if sm is not None:
                emf = servo_spec(sm).back_emf_damping_nm_s_per_rad
                model.dof_damping[dof_adr[j]] = max(0.0, model.dof_damping[dof_adr[j]] - emf)
    limited = model.jnt_actfrclimited[ids].astype(bool)
    stall = np.where(limited, model.jnt_actfrcrange[ids, 1], np.inf)
    foot_sites = np.array([model.site(f).id for f in present_feet], dtype=np.intp)
    floor = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0
             and (model.geom_contype[g] or model.geom_conaffinity[g])]
    friction = floor_friction(rc)
    if friction is not None and floor:
        # the floor's friction decides every foot-floor contact (a higher geom priority wins
        # MuJoCo's friction mixing, which otherwise takes the larger of the two)
        top = int(np.max(model.geom_priority)) + 1
        for g in floor:
            model.geom_friction[g, 0] = friction
            model.geom_priority[g] = top
    root = int(model.jnt_bodyid[rm.root_joint_id]) if rm.floating_base else -1
    return SimModel(
        robot=rm, model=model, servo_mode=servo_mode,
        act_bias=np.arange(n_joints, dtype=np.intp),
        act_stiffness=np.arange(n_joints, 2 * n_joints, dtype=np.intp),
        act_damping=np.arange(2 * n_joints, 3 * n_joints, dtype=np.intp), foot_sites=foot_sites,
        foot_bodies=np.asarray(model.site_bodyid[foot_sites], dtype=np.intp),
        sticky_eq=np.array([model.equality(f"sticky:{f}").id for f in present_feet],
                           dtype=np.intp),
        sticky_sites=np.array([model.site(f"sticky:{f}").id for f in present_feet],
                              dtype=np.intp),
        floor_geoms=np.array(floor, dtype=np.intp),
        geom_is_floor=np.isin(np.arange(model.ngeom), floor), root_body=root,
        stall_torque_nm=np.asarray(stall, dtype=np.float64), servo_models=servo_models,
        robot_hash=robot_config_hash(rc, rm.mjcf_path, rm.model_files),
    )


__all__ = [
    "FOOT_SITES", "FRICTION_KEY", "SERVO_MODES", "SimModel", "build_sim_model", "floor_friction",
]
