"""Load-time edits of an imported robot model (thesis 7.5: the rehearsal body in our terms).

:func:`edited_spec` reads the model where it lies and edits the ``MjSpec``, never the file:
joints renamed to their roles, mirrored axes negated, zero offsets applied, ranges dropped
(the TOML's limits apply after compiling); the root turned and lifted into the project frame;
the sites the project expects added; the model's actuators, sensors and keyframes removed and
a floor added if missing. docs/robots.md, "sim/robot_import/edit.py".
"""

from __future__ import annotations

import math
from typing import Any, Final

import mujoco
import numpy as np

from aer_robot.errors import InputError, SourceLocation
from aer_robot.sim.robot_import.source import LoadedSpec, open_model
from aer_robot.skeleton import ModelBinding

#: a servo joint's armature where the model has none (kg m^2; :func:`_servo_joint`)
ARMATURE_FLOOR_KG_M2: Final = 0.0025


def _axis_quat(axis: np.ndarray, angle_rad: float) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_axisAngle2Quat(q, np.asarray(axis, dtype=float), float(angle_rad))
    return q


def _mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return out


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    mujoco.mju_rotVecQuat(out, np.asarray(v, dtype=float), np.asarray(q, dtype=float))
    return out


def _unit(v: Any) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(a))
    return a / n if n > 0 else a


def _neutral_actuator_default(spec: Any) -> None:
    """The main default class's actuator made neutral: the project's actuators are added
    in that class, and a model's ``<default><position kp=.../>`` would otherwise give each
    of them the position servo's bias (-kp q), a hidden spring that holds the joints (the
    OP3's elbows stalled at 0.19 rad) and its control and force ranges."""
    act = spec.default.actuator
    fresh = mujoco.MjSpec().default.actuator
    for key in ("gaintype", "gainprm", "biastype", "biasprm", "dyntype", "dynprm", "gear",
                "ctrllimited", "ctrlrange", "forcelimited", "forcerange", "actlimited",
                "actrange", "damping", "armature"):
        setattr(act, key, getattr(fresh, key))


def _servo_joint(joint: Any, back_emf_nm_s_per_rad: float) -> None:
    """What a servo joint always has, where the model leaves it out (a URDF has no such
    fields; an MJCF may omit them); the model's own figures are kept as they are.

    - damping: the servo's back-EMF, the viscous term of position mode (stall torque /
      no-load speed, docs/robots.md), as every shipped robot's joints have;
    - armature: ARMATURE_FLOOR_KG_M2, the smallest reflected rotor inertia of the project's
      identified servos (ToddlerBot's XM430-W350) and the floor reference/mujoco.md found
      stable for torques computed at the control rate (with none, light URDF links made
      the feet chatter and creep: foot_slip on the camel's and Poppy's greetings).
    """
    damping = np.asarray(joint.damping, dtype=float)
    if float(damping[0]) == 0.0:
        damping[0] = back_emf_nm_s_per_rad
        joint.damping = damping
    if float(joint.armature) == 0.0:
        joint.armature = ARMATURE_FLOOR_KG_M2


def edited_spec(binding: ModelBinding, config: str) -> tuple[Any, LoadedSpec]:
    """The imported model's spec with the project's names, signs, zeros, sites and floor."""
    loaded = open_model(binding.path)
    spec = loaded.spec
    where = SourceLocation(config)
    for a in list(spec.actuators):
        spec.delete(a)
    _neutral_actuator_default(spec)
    for s in list(spec.sensors):
        spec.delete(s)
    for k in list(spec.keys):
        spec.delete(k)
    by_name = {j.name: j for j in spec.joints}
    bodies = {b.name: b for b in spec.bodies}
    # the root: turned into the project frame, on the floor, free
    root = bodies.get(binding.root_body) if binding.root_body else spec.worldbody.first_body()
    if root is None:
        raise InputError(where, f"[model] root_body = {binding.root_body!r}, which "
                         f"{binding.path.name} lacks", f"a body of {binding.path.name}")
    if binding.add_free_joint and not any(
            j.type == mujoco.mjtJoint.mjJNT_FREE for j in root.joints):
        root.add_freejoint(name="root")
    root.quat = _unit(binding.root_quat)
    root.pos = np.asarray(binding.root_pos, dtype=float)
    missing = [mj.model_joint for mj in binding.joints if mj.model_joint not in by_name]
    if missing:
        raise InputError(where, f"model_joint(s) {missing} that {binding.path.name} lacks",
                         f"joint names of {binding.path.name}: {sorted(by_name)[:12]} ...")
    for mj in binding.joints:
        joint = by_name[mj.model_joint]
        axis = _unit(joint.axis)
        body = joint.parent
        if mj.model_zero_rad != 0.0:
            hinges = [j for j in body.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE]
            if len(hinges) == 1:
                # turn the link about the joint axis through the joint: its zero is ours
                r = _axis_quat(axis, mj.model_zero_rad)
                p = np.asarray(joint.pos, dtype=float)
                body.pos = np.asarray(body.pos, dtype=float) + _rotate(
                    np.asarray(body.quat, dtype=float), p - _rotate(r, p))
                body.quat = _mul(np.asarray(body.quat, dtype=float), r)
            else:
                joint.ref = mj.model_zero_rad
        if mj.model_sign < 0:
            joint.axis = -axis
            if joint.ref != 0.0:
                joint.ref = -joint.ref
        joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        joint.range = np.zeros(2)
        joint.springref = 0.0
        joint.name = mj.name
    # the servo's stall torque clamps the joint's summed actuator torque (docs/robots.md)
    from pathlib import Path

    from aer_robot.sim.servos import joint_servo_models, servo_spec

    roles = [mj.name for mj in binding.joints]
    renamed = {j.name: j for j in spec.joints}
    for role, model_name in zip(roles, joint_servo_models(Path(config), roles), strict=True):
        if model_name is not None and role in renamed:
            stall = servo_spec(model_name).stall_torque_nm
            renamed[role].actfrclimited = mujoco.mjtLimited.mjLIMITED_TRUE
            renamed[role].actfrcrange = np.array([-stall, stall])
            _servo_joint(renamed[role], servo_spec(model_name).back_emf_damping_nm_s_per_rad)
    names = {b.name for b in spec.bodies}
    present = {s.name for s in spec.sites}
    for site in binding.sites:
        if site.name in present:
            continue
        if site.body not in names:
            raise InputError(where, f"[[site]] {site.name!r} on body {site.body!r}, which "
                             f"{binding.path.name} lacks", "a body of the model")
        body = next(b for b in spec.bodies if b.name == site.body)
        body.add_site(name=site.name, pos=list(site.pos), quat=list(_unit(site.quat)),
                      group=4, size=[0.006, 0.006, 0.006])
        if site.sole_half_m is not None:
            half = np.asarray(site.sole_half_m, dtype=float)
            centre = np.asarray(site.pos) + _rotate(_unit(site.quat),
                                                    np.array([0.0, 0.0, half[2]]))
            body.add_geom(name=f"sole:{site.name}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          size=list(half), pos=list(centre), quat=list(_unit(site.quat)),
                          mass=0.0, rgba=[0.2, 0.2, 0.22, 1.0], friction=[1.0, 0.005, 0.0001])
    floor = [g for g in spec.worldbody.geoms if g.contype or g.conaffinity]
    if not floor:
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[5.0, 5.0, 0.1], rgba=[0.4, 0.42, 0.44, 1.0])
        spec.worldbody.add_light(name="sun", pos=[0.0, 0.0, 3.0], dir=[0.0, 0.0, -1.0],
                                 type=int(mujoco.mjtLightType.mjLIGHT_DIRECTIONAL))
    spec.option.timestep = min(float(spec.option.timestep), 0.002)
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    # the shipped robots' contact model: elliptic friction cones with impratio 10 (MuJoCo's
    # default pyramidal cones at impratio 1 let a foot under a steady sideways load creep:
    # Poppy's splayed feet crept 6 mm in a greeting)
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = max(float(spec.option.impratio), 10.0)
    if math.isclose(float(spec.visual.global_.offwidth), 640.0):
        spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960
    return spec, loaded


__all__ = ["edited_spec"]
