"""The simulation layer: rehearsing a movement plan on MuJoCo before a real robot runs it.

The thesis rehearses its motion either kinematically (joint angles played back, 7.5) or
through a dynamic simulation driven by the antagonistic controller (6.2, 7.7). Here both run
on MuJoCo models of our servo robots: ``aer_robot.sim.models`` loads a robot's MJCF
(``sim/models/*.xml``)
together with its robot config TOML, which is the one source of truth for joint names,
order and limits. ``aer_robot`` (the planning core) never imports this package.

The entry points (docs/rehearsal.md)::

    from aer_robot.sim.simulate import rehearse            # BRep -> Rehearsal (kinematic | dynamic)
    from aer_robot.sim.validate import validate            # Rehearsal -> ValidationReport
    from aer_robot.sim.render import write_report_dir      # report.json, summary, plots, video
    from aer_robot.sim.validation_store import record_verdict, find_verdict

They are also reachable as ``sim.rehearse`` etc., imported on first use. Offscreen
rendering needs a GL backend chosen before ``mujoco`` is imported: this package sets
``MUJOCO_GL=egl`` unless the environment already sets it (there is no display here).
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
