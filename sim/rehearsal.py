"""The rehearsal record and the reactive-controller interface (thesis 7.5).

:class:`Rehearsal` holds the time series of one kinematic or dynamic rehearsal (what
validation, plots and rendering read); :class:`SimState` is what a reactive controller
sees before a control step and :class:`ReactiveController` what it implements (7.5, the
balance controller of 7.5.1 is one); :class:`FunctionController` wraps a plain function.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray, IndexArray
from aer_robot.brep import ControlParam
from aer_robot.sim.actuators import Compensation, LowGainWarning
from aer_robot.sim.contacts import ContactLog
from aer_robot.sim.sim_model import SimModel


@dataclass(frozen=True)
class SimState:
    """The state a reactive controller sees at the start of a control step (7.5).

    ``q_rad``/``qdot_rad_s`` are per DOF (DOF order); ``qpos``/``qvel`` the full MuJoCo
    vectors; ``data`` the live ``MjData`` (read it, do not write it); ``step`` the control
    step index (the key of a ControlParam).
    """

    t_s: float
    step: int
    q_rad: FloatArray
    qdot_rad_s: FloatArray
    qpos: FloatArray
    qvel: FloatArray
    data: Any
    #: dynamic mode: this step's planned actuator controls per DOF, (u0, -K, -kd) blocks of
    #: n_dofs each (u0 = kL thL + kH thH including gravity compensation); None kinematic
    planned_ctrl: FloatArray | None = None


def sim_state(t_s: float, step: int, q_rad: FloatArray, qdot_rad_s: FloatArray,
              qpos: FloatArray, qvel: FloatArray, data: Any,
              planned_ctrl: FloatArray | None) -> SimState:
    """``SimState(t_s, step, ...)`` built without the frozen dataclass's per-field
    ``object.__setattr__`` (the dynamic rehearsal makes one at every controller call)."""
    state = object.__new__(SimState)
    state.__dict__.update(t_s=t_s, step=step, q_rad=q_rad, qdot_rad_s=qdot_rad_s, qpos=qpos,
                          qvel=qvel, data=data, planned_ctrl=planned_ctrl)
    return state


class ReactiveController(Protocol):
    """Adjusts the plan for one control step from the state (7.5): returns ControlParam
    overrides keyed by DOF name, or None. The balance controller of 7.5.1 is one."""

    def before_step(self, t_s: float, state: SimState) -> Mapping[str, ControlParam] | None:
        ...


@dataclass(frozen=True, eq=False)
class Rehearsal:
    """Time series of one rehearsal. Series arrays are (n, n_dofs) at ``t_s`` (the control
    rate in dynamic mode, the frame rate in kinematic mode); frame arrays are at
    ``frame_t_s`` (``frame_index`` into ``t_s``). Angles rad, speeds rad/s, torques N.m,
    gains N.m/rad and N.m.s/rad, positions m (world). ``torque_nm`` is the actuator torque
    commanded (before the stall clamp), ``torque_applied_nm`` after it (NaN in kinematic
    mode). ``support_polygons[f]`` is the convex hull (k, 2) of the robot's floor contacts
    at frame f. ``sim.model`` with ``frame_qpos`` renders the rehearsal."""

    robot: str
    mode: str
    ground: str
    actuator: str
    servo_mode: str
    dof_names: tuple[str, ...]
    timestep_s: float
    control_rate_hz: float
    frame_rate_hz: float
    t_s: FloatArray
    q_plan_rad: FloatArray
    q_rad: FloatArray
    qdot_rad_s: FloatArray
    torque_nm: FloatArray
    torque_applied_nm: FloatArray
    k_low: FloatArray
    k_high: FloatArray
    k_damping: FloatArray
    compensation: tuple[Compensation, ...]
    frame_index: IndexArray
    frame_t_s: FloatArray
    frame_qpos: FloatArray
    com_m: FloatArray
    support_polygons: tuple[FloatArray, ...]
    contacts: ContactLog
    foot_pos_m: FloatArray
    foot_in_contact: NDArray[np.bool_]
    base_pos_m: FloatArray
    base_up: FloatArray
    low_gain: tuple[LowGainWarning, ...]
    warnings: tuple[str, ...]
    sim: SimModel
    plan_hash: str
    wall_time_s: float
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def tension(self) -> FloatArray:
        """T = kL + kH per step and DOF (N.m/rad)."""
        return np.asarray(self.k_low + self.k_high)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def _rate(self) -> float:
        return self.control_rate_hz if self.mode == "dynamic" else self.frame_rate_hz

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second (the rehearsal call, planning excluded)."""
        return self.duration_s / self.wall_time_s if self.wall_time_s > 0 else math.inf

    @property
    def robot_hash(self) -> str:
        return self.sim.robot_hash

    @property
    def model(self) -> Any:
        return self.sim.model


def n_samples(duration_s: float, rate_hz: float) -> int:
    return math.floor(duration_s * rate_hz + 1e-9) + 1


Hook = Callable[[float, SimState], Mapping[str, ControlParam] | None]


@dataclass(frozen=True)
class FunctionController:
    """Wraps a plain function ``f(t_s, state) -> overrides`` as a ReactiveController."""

    fn: Hook

    def before_step(self, t_s: float, state: SimState) -> Mapping[str, ControlParam] | None:
        return self.fn(t_s, state)


def moving_dofs(rehearsal: Rehearsal, *, plan_range_rad: float = 1e-3,
                sim_range_rad: float = 0.02) -> list[int]:
    """DOFs the plan moves (range above ``plan_range_rad``) or that the simulation moves
    noticeably (above ``sim_range_rad``: force transference, sway)."""
    moved = ((np.ptp(rehearsal.q_plan_rad, axis=0) > plan_range_rad)
             | (np.ptp(rehearsal.q_rad, axis=0) > sim_range_rad))
    return [int(j) for j in np.flatnonzero(moved)]


__all__ = [
    "FunctionController",
    "Hook",
    "ReactiveController",
    "Rehearsal",
    "SimState",
    "moving_dofs",
    "n_samples",
    "sim_state",
]
