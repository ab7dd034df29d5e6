"""The simulation layer: rehearsing a movement plan on MuJoCo before a real robot runs it.

The thesis rehearses motion kinematically (7.5) or dynamically under the antagonistic
controller (6.2, 7.7); here both run on MuJoCo models of the servo robots, each MJCF
(``sim/models/*.xml``) joined to its robot config (:mod:`aer_robot.sim.models`). Installed as
``aer_robot.sim``; the planning core never imports it. Entry points: ``simulate.rehearse``,
``validate.validate``, ``render.write_report_dir``, ``validation_store`` (docs/rehearsal.md),
also reachable as ``aer_robot.sim.rehearse`` etc. on first use. This package sets
``MUJOCO_GL=egl`` unless the environment sets it (offscreen rendering needs it early).
"""

from __future__ import annotations

import importlib
import os
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

_EXPORTS = {
    "rehearse": "aer_robot.sim.simulate",
    "Rehearsal": "aer_robot.sim.rehearsal",
    "validate": "aer_robot.sim.validate",
    "ValidationReport": "aer_robot.sim.validate",
    "write_report_dir": "aer_robot.sim.render",
    "record_verdict": "aer_robot.sim.validation_store",
    "find_verdict": "aer_robot.sim.validation_store",
    "calibration_chart": "aer_robot.sim.calibrate",
}


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'aer_robot.sim' has no attribute {name!r}")
    return getattr(importlib.import_module(module), name)


__all__ = sorted(_EXPORTS)
