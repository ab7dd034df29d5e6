"""The body shape solver's plan filter (thesis 7.4.3's F filters, issue 13.3): after the
time planner, the arms of the poses the solver did not shape are kept clear of the body
(:func:`~aer_robot.sim.shape.clearance.clear_plan_poses`), the legs' poses balanced over the
rest of the plan (:func:`~aer_robot.sim.shape.plan_balance.balance_plan_poses`), tensions too
low to hold against gravity raised
(:func:`~aer_robot.sim.shape.tension_floor.raise_tension_floors`, 6.2.6), then the
moves whose predicted torque the robot's servos cannot deliver are slowed
(:func:`~aer_robot.sim.shape.servo_plan.limit_to_servos`). The MPI runs it on every plan it
makes, a scene's and each action of a live take's alike."""

from __future__ import annotations

import numpy as np

from aer_robot.brep import BRep
from aer_robot.sim.servos import servo_spec
from aer_robot.sim.shape.body import ShapeBody
from aer_robot.sim.shape.clearance import Clearance, clear_plan_poses
from aer_robot.sim.shape.plan_balance import balance_plan_poses
from aer_robot.sim.shape.servo_plan import limit_to_servos
from aer_robot.sim.shape.tension_floor import raise_tension_floors


def filter_plan(brep: BRep, body: ShapeBody, clear: Clearance) -> list[str]:
    """Run the filter on ``brep`` in place; returns its warnings."""
    warnings = clear_plan_poses(brep, body, clear) + balance_plan_poses(brep, body)
    robot = body.robot
    cfg = robot.config
    if cfg is None:
        return warnings
    specs = {n: servo_spec(m) for n, m in zip(brep.skeleton.dof_names, cfg.servo_models,
                                               strict=False) if m is not None}
    qpos_adr, dof_adr = np.asarray(robot.qpos_adr), np.asarray(robot.dof_adr)
    warnings += raise_tension_floors(brep, robot.model, qpos_adr, dof_adr)
    return warnings + limit_to_servos(brep, robot.model, qpos_adr, dof_adr, specs)


__all__ = ["filter_plan"]
