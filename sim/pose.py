"""Posing by hand in simulation (``aer pose``, issue 15.3; thesis 7.3.2's key poses).

The robot's MuJoCo model is held so a limb stays where it is left (gravity off, a floating
base pinned, viscous damping on every joint, motors off); the user drags bodies with the
viewer's perturbation (the code path :meth:`PoseSession.drag` uses). Key ``P`` appends the
present pose as a ``<Pose>`` of ``dof NAME VALUE`` lines (rad, 3 decimals, within limits) and
rewrites the action file whole, so it always parses and plans. Closing the window and every
terminating signal end it alike (:meth:`PoseSession.request_stop`). docs/rehearsal.md.
"""

from __future__ import annotations

import copy
import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.errors import InputError, SourceLocation
from aer_robot.sim.models import load_robot_model

FloatArray = NDArray[np.float64]

#: GLFW key codes (the viewer's key_callback gets these)
KEY_P: Final = 80
#: decimals of the written values (rad): a thousandth of a radian is below what a servo
#: holds (an XM430's step is 0.0015 rad)
DECIMALS: Final = 3


@dataclass(frozen=True)
class Drag:
    """A perturbation: pull ``body`` by its point ``local_m`` (body frame) toward the world
    point ``target_m``, as the viewer's Ctrl + right drag does."""

    body: int
    target_m: tuple[float, float, float]
    local_m: tuple[float, float, float] = (0.0, 0.0, 0.0)


class PoseSession:
    """A robot held in place for posing (module docstring). ``out``: the action file
    written at each :meth:`capture`; ``action``: the action's name."""

    def __init__(self, robot: str | Path, out: Path, *, action: str = "posed",
                 damping_nms_per_rad: float = 0.5, on_log: Callable[[str], None] | None = None
                 ) -> None:
        rm = load_robot_model(robot)
        self.robot = rm
        self.skeleton = rm.skeleton
        self.out = out
        self.action = action
        self.log = on_log or (lambda s: None)
        self.m: Any = copy.copy(rm.model)  # the shared model is not to be edited
        m = self.m
        m.opt.gravity[:] = 0.0
        self.dof_adr = np.asarray(rm.dof_adr)
        self.qpos_adr = np.asarray(rm.qpos_adr)
        m.dof_damping[self.dof_adr] = np.maximum(m.dof_damping[self.dof_adr],
                                                 damping_nms_per_rad)
        if getattr(rm, "actuator_ids", None) is not None:
            m.actuator_ctrlrange[:] = 0.0  # the model's motors stay off: nothing but the
            m.actuator_ctrllimited[:] = 1  # drag moves a joint
        self.d: Any = mujoco.MjData(m)
        self.rest_rad = np.array([d.rest_rad for d in self.skeleton.dofs])
        self.lower_rad = np.array([d.lower_rad for d in self.skeleton.dofs])
        self.upper_rad = np.array([d.upper_rad for d in self.skeleton.dofs])
        self.d.qpos[self.qpos_adr] = self.rest_rad
        self._base_q: FloatArray | None = None
        self._base_v = np.zeros(0, dtype=np.intp)
        if rm.root_joint_id >= 0:
            qa = int(m.jnt_qposadr[rm.root_joint_id])
            va = int(m.jnt_dofadr[rm.root_joint_id])
            self._base_qadr = np.arange(qa, qa + 7)
            self._base_v = np.arange(va, va + 6)
            self._base_q = self.d.qpos[self._base_qadr].copy()
        mujoco.mj_forward(m, self.d)
        self.poses: list[dict[str, float]] = []
        self.written: list[str] = []  # joints any pose wrote, in skeleton order
        self.drag_: Drag | None = None
        self._capture_asked = False
        self.stop_reason: str | None = None  # a signal's name, once one asked to stop
        self.lock = threading.RLock()
        self.viewer: Any = None

    # ----- holding and dragging --------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance the physics ``n`` steps with the drag (if any) applied, the base pinned."""
        m, d = self.m, self.d
        with self.lock:
            for _ in range(n):
                if self.drag_ is not None:
                    d.xfrc_applied[:] = 0.0
                    self._apply(self.drag_)
                mujoco.mj_step(m, d)
                self._pin()

    def _apply(self, drag: Drag) -> None:
        """The drag as a perturbation force (what the viewer's sync does for a mouse drag)."""
        pert = mujoco.MjvPerturb()
        pert.select = drag.body
        pert.active = int(mujoco.mjtPertBit.mjPERT_TRANSLATE)
        pert.localpos[:] = drag.local_m
        pert.refpos[:] = drag.target_m
        pert.scale = 1.0
        # what mjv_initPerturb sets when the viewer selects a body: the pull's mass scale
        pert.localmass = max(float(self.m.body_subtreemass[drag.body]), 1e-3)
        mujoco.mjv_applyPerturbForce(self.m, self.d, pert)

    def _pin(self) -> None:
        if self._base_q is not None:
            self.d.qpos[self._base_qadr] = self._base_q
            self.d.qvel[self._base_v] = 0.0
            mujoco.mj_kinematics(self.m, self.d)

    def body(self, name: str) -> int:
        i = int(mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, name))
        if i < 0:
            raise KeyError(f"no body {name!r} in {self.robot.name}")
        return i

    def drag(self, body: str, target_m: tuple[float, float, float]) -> None:
        """Pull ``body`` toward the world point ``target_m`` (m) until :meth:`release`."""
        with self.lock:
            self.drag_ = Drag(self.body(body), target_m)

    def release(self) -> None:
        with self.lock:
            self.drag_ = None
            self.d.xfrc_applied[:] = 0.0

    def set_joint(self, name: str, value_rad: float) -> None:
        """Put a joint at a value (rad; clamped to its limits) and hold it still there."""
        i = self.skeleton.dof_names.index(name)
        with self.lock:
            self.d.qpos[self.qpos_adr[i]] = min(max(value_rad, self.lower_rad[i]),
                                                self.upper_rad[i])
            self.d.qvel[self.dof_adr[i]] = 0.0
            mujoco.mj_forward(self.m, self.d)

    def joint_values(self) -> dict[str, float]:
        """Every joint's present value (rad), in skeleton order."""
        with self.lock:
            q = self.d.qpos[self.qpos_adr].copy()
        return dict(zip(self.skeleton.dof_names, (float(v) for v in q), strict=True))

    # ----- poses -------------------------------------------------------------------------
    def pose_values(self) -> dict[str, float]:
        """The pose to write (module docstring): rounded, clamped, only moved joints and
        those earlier poses wrote."""
        values = self.joint_values()
        out: dict[str, float] = {}
        for i, name in enumerate(self.skeleton.dof_names):
            lo, hi = self.lower_rad[i], self.upper_rad[i]
            # round, then pull a rounded value back inside the limits
            v = round(min(max(values[name], lo), hi), DECIMALS)
            if v < lo:
                v = math.ceil(lo * 10**DECIMALS) / 10**DECIMALS
            elif v > hi:
                v = math.floor(hi * 10**DECIMALS) / 10**DECIMALS
            v = v + 0.0  # no "-0.0" in the file
            if v != round(float(self.rest_rad[i]), DECIMALS) or name in self.written:
                out[name] = v
        return out

    def capture(self) -> dict[str, float] | None:
        """Append the present pose and rewrite the file; None (nothing written) when no
        joint has left its rest and no earlier pose wrote any."""
        pose = self.pose_values()
        if not pose:
            self.log("no joint has left its rest pose: nothing written")
            return None
        self.poses.append(pose)
        for name in self.skeleton.dof_names:
            if name in pose and name not in self.written:
                self.written.append(name)
        write_action(self.out, self.action, self.poses, robot=self.robot.name)
        self.log(f"pose {len(self.poses)} ({len(pose)} joints) written to {self.out}")
        return pose

    # ----- the viewer --------------------------------------------------------------------
    def key_callback(self, keycode: int) -> None:
        """The viewer's key handler (its thread): ``P`` asks for a capture, which the
        physics loop does between steps."""
        if keycode == KEY_P:
            self._capture_asked = True

    def request_stop(self, reason: str) -> None:
        """End :meth:`run` as closing the window does (a signal's handler calls it: the
        :class:`~aer_robot.stop_signals.Stoppable` of ``aer pose``)."""
        self.stop_reason = reason

    def run(self, *, until: Callable[[], bool] | None = None, rate_hz: float = 60.0) -> int:
        """Open the viewer and hold the robot until the window closes, ``until()`` is true
        or :meth:`request_stop` is called; a P pressed just before is still written;
        returns the number of poses written."""
        import mujoco.viewer

        if self.stop_reason is not None:  # stopped before the window opened
            return len(self.poses)
        steps = max(1, round(1.0 / (rate_hz * self.m.opt.timestep)))
        before = set(threading.enumerate())
        viewer = mujoco.viewer.launch_passive(self.m, self.d, key_callback=self.key_callback,
                                              show_left_ui=False, show_right_ui=False)
        self.viewer = viewer
        try:
            self.log("drag a limb: double-click it, then Ctrl + right drag; P appends the "
                     f"pose to {self.out}; close the window to end")
            next_t = time.monotonic()
            while viewer.is_running() and self.stop_reason is None and not (
                    until is not None and until()):
                with viewer.lock():
                    self.step(steps)
                    if self._capture_asked:
                        self._capture_asked = False
                        self.capture()
                viewer.sync()  # applies the mouse drag (the viewer's perturbation) too
                next_t += 1.0 / rate_hz
                time.sleep(max(0.0, next_t - time.monotonic()))
            if self._capture_asked:  # P pressed as the session ended
                self._capture_asked = False
                with viewer.lock():
                    self.capture()
        finally:
            viewer.close()
            for t in set(threading.enumerate()) - before:
                t.join(timeout=5.0)
            self.viewer = None
        return len(self.poses)


def pose_text(action: str, poses: list[dict[str, float]], *, robot: str) -> str:
    """An action file of one action whose poses are ``dof`` lines (docs/formats.md)."""
    lines = [f"# Posed by hand with `aer pose {robot}` (values in rad, 3 decimals, within "
             "the joint limits).", "# Add SetDuration, SetTension, ... lines to each pose "
             "as for any action.", "", f"<Action> {action}"]
    for pose in poses:
        lines.append("<Pose>")
        lines.extend(f"dof {name} {value:.{DECIMALS}f}" for name, value in pose.items())
        lines.append("</Pose>")
    lines.append("</Action>")
    return "\n".join(lines) + "\n"


def write_action(path: Path, action: str, poses: list[dict[str, float]], *,
                 robot: str) -> None:
    """Write the file whole (through a temporary file, so a reader never sees half)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(pose_text(action, poses, robot=robot), encoding="utf-8")
    os.replace(tmp, path)


def check_out(path: Path, *, force: bool) -> None:
    """``-o FILE.act``: a new file (or ``--force``) in an existing directory."""
    if path.suffix != ".act":
        raise InputError(SourceLocation("-o"), f"{str(path)!r}", "a file name ending .act")
    if path.exists() and not force:
        raise InputError(SourceLocation("-o"), f"{str(path)!r}, which exists",
                         "a new file (or --force to replace it)")
    if not path.parent.is_dir():
        raise InputError(SourceLocation("-o"), f"{str(path)!r} in a missing directory",
                         "a file in an existing directory")


__all__ = ["DECIMALS", "KEY_P", "Drag", "PoseSession", "check_out", "pose_text",
           "write_action"]
