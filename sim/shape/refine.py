"""From exploration to refinement (thesis 5.5.1, 5.8.1, 9): a shape set's solved pose as the
low-level parameters of a posture file.

:func:`posture_text` solves a shape set at an intensity (and a target) and writes the solved
low-level vector as ``.shp`` text that ``SetPosture load FILE`` or ``SetCharShapeParam 1 load
FILE`` read back; ``aer shape SET --intensity I [--target X Y Z] --robot R`` prints it. A
reach's wrist target is written as a comment. Notes: docs/shape.md, "sim/shape/refine.py".
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from aer_robot.posture import KEYS as POSTURE_KEYS
from aer_robot.robot_config import RobotConfig
from aer_robot.sim.models import RobotModel
from aer_robot.sim.shape.params import BY_NAME, ShapeValues
from aer_robot.sim.shape.solver import BodyShapeSolver, PoseSolution
from aer_robot.sim.shape.spine import AMPLITUDES

#: canonical key -> the posture file's spelling (Tables 9.2, 9.4, 9.6 use ...Centre)
_WRITE_AS = {"SagAmp": "SagCentre", "CorAmp": "CorCentre", "TranAmp": "TranCentre",
             "ColYAmp": "ColYCentre", "ColZAmp": "ColZCentre"}
_ORDER = ("SagClass", "SagAmp", "CorClass", "CorAmp", "TranAmp", "AbXAmp", "ColYState",
          "ColYAmp", "ColZState", "ColZAmp", "RArmLen", "LArmLen", "RArmAngle", "LArmAngle",
          "ArmsVertical", "rKnee", "lKnee", "PelvisX", "PelvisY", "PelvisZ", "BalanceX",
          "BalanceZ", "GazeFactor")


def _fmt(v: float | str | bool) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return v
    return f"{v:.4g}"


def solution_posture(sol: PoseSolution) -> ShapeValues:
    """The low-level vector of a solved pose in posture-file keys (canonical names)."""
    vals = dict(sol.values)
    for axis, name in enumerate(AMPLITUDES):
        vals[name] = float(sol.amplitudes[axis])
    for key in ("CentreOfMassX", "CentreOfMassZ"):
        vals.pop(key, None)
    if sol.signals:
        vals["BalanceX"] = float(sol.signals.get("balance_x_m", 0.0))
        vals["BalanceZ"] = float(sol.signals.get("balance_y_m", 0.0))
        vals["rKnee"] = float(sol.signals.get("r_knee_bend_rad", vals.get("rKnee", 0.0)))
        vals["lKnee"] = float(sol.signals.get("l_knee_bend_rad", vals.get("lKnee", 0.0)))
        vals["PelvisY"] = float(sol.signals.get("pelvis_twist_rad", vals.get("PelvisY", 0.0)))
    return vals


def posture_text(shape_set: str, intensity: float,
                 target: Sequence[float] | np.ndarray | None = None,
                 *, robot: RobotConfig | str | Path | RobotModel = "aer_humanoid",
                 frame: str = "robot",
                 solver: BodyShapeSolver | None = None) -> str:
    """Solve ``shape_set`` at ``intensity`` (and ``target``: metres in the robot's world
    frame, or the thesis frame with ``frame="thesis"``) and return the solved low-level
    parameters as posture-file text (module doc)."""
    s = solver or BodyShapeSolver(robot)
    sol = s.solve_shape_set(shape_set, intensity, target, frame=frame)
    vals = solution_posture(sol)
    allowed = {k.name for k in POSTURE_KEYS}
    lines = [f"# {shape_set} at intensity {intensity:g} on {s.skeleton.robot}, solved by the "
             "body shape solver (aer shape)",
             f"# {sol.iterations} direction-set iterations, {sol.evaluations} evaluations"]
    if target is not None:
        t = np.round(np.asarray(target, dtype=np.float64), 4).tolist()
        errs = ", ".join(f"{k} {v * 1000:.1f} mm" for k, v in sol.reach_error_m.items())
        lines.append(f"# reach target {t} ({frame} frame): not a posture key; wrist error "
                     f"{errs or 'n/a'}")
    for w in sol.warnings:
        lines.append(f"# warning: {w}")
    for key in _ORDER:
        if key not in vals:
            continue
        v = vals[key]
        neutral = BY_NAME[key].neutral
        if key not in ("SagClass", "CorClass") and v == neutral and key not in sol.values:
            continue
        name = _WRITE_AS.get(key, key)
        if name not in allowed:
            lines.append(f"# {name} {_fmt(v)}  (no posture-file key yet)")
            continue
        lines.append(f"{name} {_fmt(v)}")
    for key in ("StanceWidth", "DominantFoot"):
        if key in vals and vals[key] != BY_NAME[key].neutral:
            lines.append(f"# {key} {_fmt(vals[key])}  (no posture-file key yet)")
    return "\n".join(lines) + "\n"


__all__ = ["posture_text", "solution_posture"]
