"""Tension floors against gravity (issue 13.3; thesis 6.2.2 and 6.2.6): a plan filter.

The gravity on each joint along the plan is known at plan time (base held, ``mj_rne``).
A tension that is below :data:`GRAVITY_MARGIN` times the joint's gravity stiffness (the rate
at which gravity's torque grows as the joint sags, 6.2.6) lets the joint fold; one too low for
the isoangle gains to hold the gravity torque between the set points (eq 6.11) lets it sag
at the gains' clamp. An element whose tension is under either floor (at most the joint's
``very_tense`` level) anywhere in its span is raised to it (start and end), with a
provenance note and a warning; others keep theirs.
"""

from __future__ import annotations

from typing import Any, Final

import mujoco
import numpy as np

from aer_robot.arrays import FloatArray, IndexArray
from aer_robot.brep import BRep, Provenance
from aer_robot.brep_elements import track_gains

#: the tension floor, as a multiple of what gravity needs
GRAVITY_MARGIN: Final = 2.0
#: the sampling step of the plan's gravity, s
FLOOR_STEP_S: Final = 0.05
#: the least room between the planned angle and the set point gravity pulls away from, rad
_MIN_ROOM_RAD: Final = 0.05
#: the finite-difference step of the gravity stiffness, rad
_DQ_RAD: Final = 0.01


def gravity_tension_floor(brep: BRep, model: Any, qpos_adr: IndexArray, dof_adr: IndexArray,
                          margin: float = GRAVITY_MARGIN, step_s: float = FLOOR_STEP_S
                          ) -> tuple[FloatArray, FloatArray]:
    """(times, floor): per sample (rows) and DOF (skeleton order) the least tension
    (N.m/rad) that holds the planned pose against gravity with ``margin``, at most the
    joint's ``very_tense`` level (module doc)."""
    m = model
    data = mujoco.MjData(m)
    sk = brep.skeleton
    nd = len(sk.dof_names)
    n = int(np.floor(brep.duration_s / step_s)) + 2
    t = np.arange(n, dtype=np.float64) * step_s
    q_plan = brep.sample(t).value[:, :nd]
    lo = sk.theta_low_rad
    hi = sk.theta_high_rad
    top = np.array([sk.tension_level(name, "very_tense") for name in sk.dof_names])

    def gravity(qpos: FloatArray) -> FloatArray:
        data.qpos[:] = m.qpos0
        data.qpos[qpos_adr] = qpos
        data.qvel[:] = 0.0
        mujoco.mj_kinematics(m, data)
        mujoco.mj_comPos(m, data)
        mujoco.mj_rne(m, data, 0, data.qfrc_bias)
        return np.asarray(-data.qfrc_bias[dof_adr], dtype=np.float64)  # gravity's torque

    floor = np.zeros((n, nd))
    for i in range(n):
        tau = gravity(q_plan[i])
        stiffness = np.empty(nd)
        for j in range(nd):
            q = q_plan[i].copy()
            q[j] += _DQ_RAD
            stiffness[j] = (gravity(q)[j] - tau[j]) / _DQ_RAD
        room = np.where(tau > 0.0, q_plan[i] - lo, hi - q_plan[i])
        # within _MIN_ROOM_RAD of a set point (or past it: an overshooting curve) no tension
        # holds the pose; the gains saturate whatever the floor
        hold = np.where(room > _MIN_ROOM_RAD, np.abs(tau) / np.maximum(room, _MIN_ROOM_RAD),
                        0.0)
        floor[i] = margin * np.maximum(np.maximum(stiffness, 0.0), hold)
    return t, np.minimum(floor, top[None, :])


def raise_tension_floors(brep: BRep, model: Any, qpos_adr: IndexArray, dof_adr: IndexArray,
                         margin: float = GRAVITY_MARGIN) -> list[str]:
    """Raise, in place, the tension of every element under its gravity floor over its span
    (module doc); returns one warning per raised element."""
    t, floor = gravity_tension_floor(brep, model, qpos_adr, dof_adr, margin)
    warnings: list[str] = []
    raised = False
    for j, name in enumerate(brep.skeleton.dof_names):
        elements = brep.tracks[name]
        gains = track_gains(brep, name)
        for k, (e, g) in enumerate(zip(elements, gains, strict=True)):
            end = elements[k + 1].start_s if k + 1 < len(elements) else t[-1]
            win = (t >= e.start_s) & (t <= max(end, e.start_s + e.span_s))
            if not win.any():
                continue
            need = float(floor[win, j].max())
            if min(g.tension_start_nm_per_rad, g.tension_end_nm_per_rad) >= need:
                continue
            old = (g.tension_start_nm_per_rad, g.tension_end_nm_per_rad)
            e.start_tension = max(g.tension_start_nm_per_rad, need)
            e.end_tension = max(g.tension_end_nm_per_rad, need)
            raised = True
            if k + 1 < len(elements):  # the next element keeps its own tension
                nxt, ng = elements[k + 1], gains[k + 1]
                if nxt.start_tension is None:
                    nxt.start_tension = ng.tension_start_nm_per_rad
                if nxt.end_tension is None:
                    nxt.end_tension = ng.tension_end_nm_per_rad
            e.note("tension", Provenance(
                "GravityFloor", "planner", str(e.label),
                f"gravity needs {need / margin:.2f} N.m/rad: tension {old[0]:.2f}, "
                f"{old[1]:.2f} -> {e.start_tension:.2f}, {e.end_tension:.2f}"))
            warnings.append(f"{e.label}: {name} tension {old[0]:.2f}, {old[1]:.2f} -> "
                            f"{e.start_tension:.2f}, {e.end_tension:.2f} N.m/rad so that it "
                            f"holds against gravity ({margin:g} x {need / margin:.2f})")
    if raised:
        brep.touched()
    return warnings


__all__ = ["FLOOR_STEP_S", "GRAVITY_MARGIN", "gravity_tension_floor", "raise_tension_floors"]
