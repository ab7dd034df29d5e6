"""What the emulated servos move: :class:`SimplePlant` (1-DOF loads: inertia, pendulum
gravity, friction, hard stops) or :class:`MujocoPlant` (the robot's MJCF, back-EMF taken out of
the joint damping, a floating base on a stand or the floor). Torques in (N.m per joint),
angles (rad) and velocities (rad/s) out; ``push``/``hold``/``release`` serve the control
channel. docs/hardware.md, "The emulated bus", has the details."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Final, Protocol

import numpy as np
from numpy.typing import ArrayLike

from aer_robot.arrays import FloatArray
from aer_robot.hardware.errors import HardwareError

GRAVITY: Final = 9.81


class Plant(Protocol):
    """The interface the bus drives."""

    dt_s: float
    joint_names: tuple[str, ...]

    @property
    def n_joints(self) -> int: ...

    @property
    def time_s(self) -> float: ...

    def angles_rad(self) -> FloatArray: ...

    def velocities_rad_s(self) -> FloatArray: ...

    def step(self, torque_nm: FloatArray) -> None: ...

    def push(self, joint: int, torque_nm: float) -> None: ...

    def hold(self, joint: int, angle_rad: float) -> None: ...

    def release(self, joint: int) -> None: ...

    def set_angles(self, angles_rad: FloatArray) -> None: ...


class SimplePlant:
    """Independent 1-DOF loads (see the module docstring). Arrays are per joint."""

    def __init__(self, n: int, *, inertia_kg_m2: ArrayLike = 0.0045,
                 gravity_nm: ArrayLike = 0.196, damping_nm_s_per_rad: ArrayLike = 0.01,
                 friction_nm: ArrayLike = 0.005, lower_rad: ArrayLike = -np.pi,
                 upper_rad: ArrayLike = np.pi, angles_rad: ArrayLike = 0.0,
                 dt_s: float = 2e-3, joint_names: Sequence[str] | None = None) -> None:
        if n <= 0 or dt_s <= 0:
            raise HardwareError(f"SimplePlant: n = {n}, dt_s = {dt_s}: both must be > 0")
        self.dt_s = dt_s
        self.joint_names = tuple(joint_names or [f"joint{i}" for i in range(n)])
        self.inertia = np.broadcast_to(np.asarray(inertia_kg_m2, float), (n,)).copy()
        self.gravity_nm = np.broadcast_to(np.asarray(gravity_nm, float), (n,)).copy()
        self.damping = np.broadcast_to(np.asarray(damping_nm_s_per_rad, float), (n,)).copy()
        self.friction = np.broadcast_to(np.asarray(friction_nm, float), (n,)).copy()
        self.lower = np.broadcast_to(np.asarray(lower_rad, float), (n,)).copy()
        self.upper = np.broadcast_to(np.asarray(upper_rad, float), (n,)).copy()
        self.q = np.broadcast_to(np.asarray(angles_rad, float), (n,)).copy()
        self.v = np.zeros(n)
        self.external = np.zeros(n)
        self.held = np.full(n, np.nan)
        self._t = 0.0

    @property
    def n_joints(self) -> int:
        return int(self.q.size)

    @property
    def time_s(self) -> float:
        return self._t

    def angles_rad(self) -> FloatArray:
        return self.q.copy()

    def velocities_rad_s(self) -> FloatArray:
        return self.v.copy()

    def gravity_torque_nm(self, angles_rad: FloatArray | None = None) -> FloatArray:
        """The load's gravity torque at ``angles_rad`` (default: now): -m g r sin(q)."""
        q = self.q if angles_rad is None else angles_rad
        return -self.gravity_nm * np.sin(q)

    def step(self, torque_nm: FloatArray) -> None:
        dt = self.dt_s
        tau = torque_nm + self.external + self.gravity_torque_nm()
        # Coulomb friction: opposes motion, or the net torque up to its size at rest
        moving = np.abs(self.v) > 1e-4
        fric = np.where(moving, -np.sign(self.v) * self.friction,
                        -np.clip(tau, -self.friction, self.friction))
        v = (self.v + dt * (tau + fric) / self.inertia) / (1.0 + dt * self.damping / self.inertia)
        q = self.q + dt * v
        hit_lo, hit_hi = q < self.lower, q > self.upper
        q = np.clip(q, self.lower, self.upper)
        v = np.where((hit_lo & (v < 0)) | (hit_hi & (v > 0)), 0.0, v)
        held = ~np.isnan(self.held)
        self.q = np.where(held, self.held, q)
        self.v = np.where(held, 0.0, v)
        self._t += dt

    def push(self, joint: int, torque_nm: float) -> None:
        self.external[joint] = torque_nm

    def hold(self, joint: int, angle_rad: float) -> None:
        self.held[joint] = angle_rad

    def release(self, joint: int) -> None:
        self.held[joint] = np.nan

    def set_angles(self, angles_rad: FloatArray) -> None:
        self.q = np.asarray(angles_rad, dtype=np.float64).copy()
        self.v[:] = 0.0


class MujocoPlant:
    """The robot's MuJoCo model driven by servo torques (see the module docstring)."""

    def __init__(self, robot: str, *, base: str = "stand", timestep_s: float | None = None,
                 back_emf_damping: Sequence[float] | None = None) -> None:
        import mujoco

        from aer_robot.sim.models import apply_joint_limits, load_robot_model, robot_spec

        if base not in ("stand", "floor"):
            raise HardwareError(f"MujocoPlant base {base!r}: expected 'stand' or 'floor'")
        rm = load_robot_model(robot)
        self.robot = rm
        if rm.floating_base and base == "stand":
            spec = robot_spec(rm)  # an imported model with its load-time edits
            root = rm.model.body(int(rm.model.jnt_bodyid[rm.root_joint_id])).name
            spec.add_equality(type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                              name1=root)
            model = spec.compile()
            apply_joint_limits(model, rm.joint_ids, rm.skeleton.lower_rad,
                               rm.skeleton.upper_rad)
        else:
            import copy

            model = copy.copy(rm.model)
        if timestep_s is not None:
            model.opt.timestep = timestep_s
        self.model: Any = model
        self.data: Any = mujoco.MjData(model)
        self._mj = mujoco
        self.dt_s = float(model.opt.timestep)
        self.joint_names = rm.joint_names
        self.qpos_adr = np.asarray(rm.qpos_adr)
        self.dof_adr = np.asarray(rm.dof_adr)
        self.act = None if rm.actuator_ids is None else np.asarray(rm.actuator_ids)
        if back_emf_damping is not None:
            emf = np.asarray(back_emf_damping, dtype=np.float64)
            d = model.dof_damping[self.dof_adr]
            model.dof_damping[self.dof_adr] = np.maximum(d - emf, 0.0)
        n = len(self.joint_names)
        self.external = np.zeros(n)
        self.held = np.full(n, np.nan)
        rest = np.array([dof.rest_rad for dof in rm.skeleton.dofs])
        self.set_angles(rest)

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def angles_rad(self) -> FloatArray:
        return np.array(self.data.qpos[self.qpos_adr], dtype=np.float64)

    def velocities_rad_s(self) -> FloatArray:
        return np.array(self.data.qvel[self.dof_adr], dtype=np.float64)

    def gravity_torque_nm(self, angles_rad: FloatArray | None = None) -> FloatArray:
        """Gravity on each joint (N.m) at ``angles_rad`` (default now), qdot = 0 (mj_rne)."""
        mj = self._mj
        d = mj.MjData(self.model)
        d.qpos[:] = self.data.qpos
        if angles_rad is not None:
            d.qpos[self.qpos_adr] = angles_rad
        mj.mj_kinematics(self.model, d)
        mj.mj_comPos(self.model, d)
        out = np.empty(self.model.nv)
        mj.mj_rne(self.model, d, 0, out)
        return -out[self.dof_adr]

    def step(self, torque_nm: FloatArray) -> None:
        d = self.data
        if self.act is not None:
            d.ctrl[self.act] = torque_nm
            d.qfrc_applied[self.dof_adr] = self.external
        else:
            d.qfrc_applied[self.dof_adr] = torque_nm + self.external
        held = ~np.isnan(self.held)
        any_held = bool(np.count_nonzero(held))  # np.any's answer without its Python layers
        if any_held:
            d.qpos[self.qpos_adr[held]] = self.held[held]
            d.qvel[self.dof_adr[held]] = 0.0
        self._mj.mj_step(self.model, d)
        if any_held:
            d.qpos[self.qpos_adr[held]] = self.held[held]
            d.qvel[self.dof_adr[held]] = 0.0

    def push(self, joint: int, torque_nm: float) -> None:
        self.external[joint] = torque_nm

    def hold(self, joint: int, angle_rad: float) -> None:
        self.held[joint] = angle_rad

    def release(self, joint: int) -> None:
        self.held[joint] = np.nan

    def set_angles(self, angles_rad: FloatArray) -> None:
        self.data.qpos[self.qpos_adr] = angles_rad
        self.data.qvel[:] = 0.0
        self._mj.mj_forward(self.model, self.data)


__all__ = ["MujocoPlant", "Plant", "SimplePlant"]
