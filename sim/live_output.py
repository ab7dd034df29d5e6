"""A live output on the MuJoCo plant: the dynamic simulator stepped as commands arrive.

Implements ``aer_robot.live.session.Output`` with the dynamic rehearsal's control (thesis
6.2-6.3, 7.5, 7.7): antagonistic actuators (eq 6.8) whose gains are solved each step on the
isoangle line (eqs 6.10-6.11) with gravity at the commanded pose (6.2.7, re-solved each step)
and the sampling method for the stance legs, sticky ground as in the rehearsal.
``lockstep=True`` advances one control period per push; else a thread steps at wall-clock
pace. ``view=True`` shows MuJoCo's passive viewer (it needs a display). docs/live.md,
"Outputs" and "sim/live_output.py".
"""

from __future__ import annotations

import os
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from aer_robot.actuator import isoangle_gains
from aer_robot.arrays import FloatArray
from aer_robot.errors import InputError, SourceLocation
from aer_robot.live.session import CommandBlock, Measured
from aer_robot.robot_config import RobotConfig
from aer_robot.sim.actuators import external_torque_inverse, external_torque_rne
from aer_robot.sim.errors import SimError
from aer_robot.sim.feet import chain_dofs, plant_feet, stance_tension_floor
from aer_robot.sim.sim_model import SimModel, build_sim_model

_VIEW_EXPECTED = ("a desktop session for the MuJoCo viewer; run without --view here (the "
                  "take is recorded all the same)")


def require_display(option: str = "--view") -> None:
    """Raise an :class:`~aer_robot.errors.InputError` naming ``option`` unless a display
    (``DISPLAY`` or ``WAYLAND_DISPLAY``) is set and can be opened for the MuJoCo viewer
    (checked here: a display GLFW cannot open would otherwise end the process from the
    viewer's thread)."""
    where = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    if not where:
        raise InputError(SourceLocation(option), "no display (neither DISPLAY nor "
                         "WAYLAND_DISPLAY is set)", _VIEW_EXPECTED)
    if not _display_opens():
        raise InputError(SourceLocation(option), f"a display that cannot be opened "
                         f"({where!r})", _VIEW_EXPECTED)


def _display_opens() -> bool:
    """Whether GLFW (the viewer's window library) can open the display. GLFW is left
    initialised: the viewer initialises it once per process and never terminates it, so
    terminating it here would break the next viewer (glfwInit is idempotent)."""
    import glfw

    saved = glfw.ERROR_REPORTING
    glfw.ERROR_REPORTING = "ignore"
    try:
        return bool(glfw.init())
    finally:
        glfw.ERROR_REPORTING = saved


class LiveViewer:
    """MuJoCo's passive viewer (``mujoco.viewer.launch_passive``) on a live model and data:
    :meth:`sync` after each control step shows the new state; :meth:`close` closes the
    window and waits for the viewer's thread to end (so nothing of GLFW is left running
    when the interpreter exits). Closing the window by hand ends the syncing, not the
    session."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, *,
                 option: str = "--view") -> None:
        require_display(option)
        import mujoco.viewer

        before = set(threading.enumerate())
        self.handle: Any = mujoco.viewer.launch_passive(model, data, show_left_ui=False,
                                                        show_right_ui=False)
        self._threads = [t for t in threading.enumerate() if t not in before]
        self.syncs = 0
        self.closed = False

    @property
    def running(self) -> bool:
        return not self.closed and bool(self.handle.is_running())

    def sync(self) -> bool:
        """Show the data's present state; False once the window is closed."""
        if not self.running:
            return False
        self.handle.sync()
        self.syncs += 1
        return True

    def close(self, timeout_s: float = 5.0) -> None:
        if self.closed:
            return
        self.closed = True
        self.handle.close()
        for t in self._threads:
            t.join(timeout=timeout_s)


class SimOutput:
    """The MuJoCo plant as a live output (see the module docstring)."""

    def __init__(self, robot: RobotConfig | str | Path | SimModel = "aer_humanoid", *,
                 rate_hz: float = 100.0,
                 timestep_s: float = 0.002, lockstep: bool = True, settle_s: float = 0.3,
                 sampling_every: int = 5, record: bool = True, view: bool = False) -> None:
        if view:
            require_display()  # before anything is built: the error comes at once
        self.sim = robot.copy() if isinstance(robot, SimModel) else build_sim_model(robot)
        self.m = self.sim.model
        self.m.opt.timestep = timestep_s
        sub = 1.0 / (rate_hz * timestep_s)
        if abs(sub - round(sub)) > 1e-6 or round(sub) < 1:
            raise SimError(f"control rate {rate_hz} Hz is not a whole number of "
                           f"{timestep_s} s physics steps")
        self.n_sub = round(sub)
        self.rate = rate_hz
        self.lockstep = lockstep
        self.settle_s = settle_s
        self.sampling_every = max(1, sampling_every)
        self.d = mujoco.MjData(self.m)
        self.scratch = mujoco.MjData(self.m)
        rm = self.sim.robot
        self.sk = rm.skeleton
        self.n = self.sim.n_dofs
        self.qadr = np.asarray(rm.qpos_adr)
        self.vadr = np.asarray(rm.dof_adr)
        self.legs = chain_dofs(self.sim) if (self.sim.floating_base and self.sim.has_feet) \
            else np.zeros(0, dtype=np.intp)
        self.floor = np.zeros(self.n)
        self.k = 0
        self.tau_legs = np.zeros(self.n)
        self.record = record
        self.log_t: list[float] = []
        self.log_q: list[FloatArray] = []
        self.log_qdot: list[FloatArray] = []
        self.log_cmd: list[FloatArray] = []
        self.log_tension: list[FloatArray] = []
        self._lock = threading.RLock()
        self._queue: deque[tuple[float, FloatArray, FloatArray, FloatArray]] = deque()
        self._last: tuple[float, FloatArray, FloatArray, FloatArray] | None = None
        self._thread: threading.Thread | None = None
        self._running = False
        self.stopped = False
        self.view = view
        self.viewer: LiveViewer | None = None

    # ----- Output protocol ---------------------------------------------------------------
    def start(self, first: CommandBlock) -> None:
        q0 = first.q_rad[0]
        placed = plant_feet(self.sim, q0[None, :]).qpos[0]
        self.d.qpos[:] = placed
        mujoco.mj_forward(self.m, self.d)
        if self.legs.size:
            self.floor[self.legs] = stance_tension_floor(self.sim, placed)
        row = (0.0, q0.copy(), first.tension[0].copy(), first.damping[0].copy())
        for k in range(round(self.settle_s * self.rate)):
            self._control(*row[1:], resample=k % self.sampling_every == 0)
            mujoco.mj_step(self.m, self.d, self.n_sub)
        self.d.time = 0.0
        for i in range(self.sim.foot_sites.size):  # sticky ground: weld the feet here
            site = self.sim.foot_sites[i]
            mocap = int(self.m.body_mocapid[self.m.site_bodyid[self.sim.sticky_sites[i]]])
            self.d.mocap_pos[mocap] = self.d.site_xpos[site]
            quat = np.empty(4)
            mujoco.mju_mat2Quat(quat, np.array(self.d.site_xmat[site]))
            self.d.mocap_quat[mocap] = quat
            self.d.eq_active[self.sim.sticky_eq[i]] = 1
        self._last = row
        if self.view:
            self.viewer = LiveViewer(self.m, self.d)
            self.viewer.sync()
        if not self.lockstep:
            self._running = True
            self._thread = threading.Thread(target=self._realtime, name="sim-live", daemon=True)
            self._thread.start()

    def push(self, block: CommandBlock) -> None:
        if self.stopped:
            return
        if self.lockstep:
            for i in range(block.n):
                self._step(block.q_rad[i], block.tension[i], block.damping[i])
            return
        with self._lock:
            for i in range(block.n):
                self._queue.append((float(block.times_s[i]), block.q_rad[i].copy(),
                                    block.tension[i].copy(), block.damping[i].copy()))

    def measured(self) -> Measured | None:
        with self._lock:
            return Measured(float(self.d.time), np.array(self.d.qpos[self.qadr]),
                            np.array(self.d.qvel[self.vadr]))

    def stop(self) -> None:
        self._running = False
        try:
            if self._thread is not None:
                self._thread.join(timeout=2.0)
                self._thread = None
        finally:
            self.stopped = True
            if self.viewer is not None:
                self.viewer.close()

    # ----- physics -----------------------------------------------------------------------
    def _control(self, q: FloatArray, tension: FloatArray, damping: FloatArray, *,
                 resample: bool) -> None:
        m, d, n = self.m, self.d, self.n
        qpos = np.array(d.qpos)
        qpos[self.qadr] = q
        tau = external_torque_rne(m, self.scratch, qpos)[self.vadr]
        if self.legs.size:
            if resample:
                ext = external_torque_inverse(m, d, self.scratch,
                                              ignore_equality=self.sim.sticky_eq)
                self.tau_legs[self.legs] = ext[self.vadr][self.legs]
            tau[self.legs] = self.tau_legs[self.legs]
        big_t = np.maximum(tension, self.floor)
        kd = np.where(big_t > tension, damping * big_t / np.maximum(tension, 1e-9), damping)
        kl, kh = isoangle_gains(q, big_t, self.sk.theta_low_rad, self.sk.theta_high_rad,
                                    tau)
        d.ctrl[:n] = kl * self.sk.theta_low_rad + kh * self.sk.theta_high_rad
        d.ctrl[n:2 * n] = -(kl + kh)
        d.ctrl[2 * n:] = -kd

    def _step(self, q: FloatArray, tension: FloatArray, damping: FloatArray) -> None:
        with self._lock:
            self._control(q, tension, damping, resample=self.k % self.sampling_every == 0)
            mujoco.mj_step(self.m, self.d, self.n_sub)
            self.k += 1
            for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL):
                if self.d.warning[int(w)].number > 0:
                    raise SimError(f"live plant diverged at t = {self.d.time:.3f} s")
            if self.record:
                self.log_t.append(float(self.d.time))
                self.log_q.append(np.array(self.d.qpos[self.qadr]))
                self.log_qdot.append(np.array(self.d.qvel[self.vadr]))
                self.log_cmd.append(np.array(q))
                self.log_tension.append(np.array(tension))
            if self.viewer is not None:
                self.viewer.sync()

    def _realtime(self) -> None:
        t0 = time.monotonic()
        period = 1.0 / self.rate
        while self._running:
            t = self.k * period
            with self._lock:
                while self._queue and self._queue[0][0] <= t + 1e-9:
                    self._last = self._queue.popleft()
            if self._last is not None:
                self._step(*self._last[1:])
            left = t0 + (self.k) * period - time.monotonic()
            if left > 0:
                time.sleep(left)

    # ----- records -----------------------------------------------------------------------
    def log(self) -> dict[str, Any]:
        """The run so far: times, measured q and qdot, commanded q and tension per step."""
        with self._lock:
            return {"t_s": np.array(self.log_t), "q_rad": np.array(self.log_q),
                    "qdot_rad_s": np.array(self.log_qdot), "q_cmd_rad": np.array(self.log_cmd),
                    "tension": np.array(self.log_tension)}


__all__ = ["LiveViewer", "SimOutput", "require_display"]
