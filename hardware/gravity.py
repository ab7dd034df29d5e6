"""Gravity torque on the joints at a pose, for the servo path (thesis 6.2.2: the external
torque the antagonistic set points compensate), from the robot's MuJoCo model.

Used by the streamer's preparation (:mod:`aer_robot.hardware.perform.prepare`) and the
stiffness measurement (:mod:`aer_robot.hardware.stiffness`); here, outside the perform
package, so that the measurement does not import the streamer.
"""

from __future__ import annotations

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.errors import AerError
from aer_robot.hardware.robot import RobotHardware


class GravityModel:
    """Gravity torque on each joint at a pose, from the robot's MuJoCo model: the rehearsal's
    predictive estimate :func:`aer_robot.sim.actuators.external_torque_rne` (``mj_rne`` at
    qdot = 0), the base where the model's qpos0 has it. None of this for a robot without a
    model: then zero."""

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


__all__ = ["GravityModel"]
