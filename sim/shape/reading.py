"""Reading a pose's shape properties into a :class:`ShapeSpec` (thesis 5.5.1-5.5.2, 7.4.2).

The action's shape data (SetReach, SetPosture, CreateRecoil's SetPosture, AdjustBalance)
fold in merge order; the sketch's default posture (SetCharShapeParam) is kept apart for the
blend of Table 5.5; a shape set call is evaluated at its point, which is mapped from the
thesis's or the robot's frame into the robot's world (m).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.properties.base import Affine, Property
from aer_robot.properties.shape import ShapeSetCall
from aer_robot.sim.errors import SimError
from aer_robot.sim.shape.balance import balance_point
from aer_robot.sim.shape.body import ShapeBody
from aer_robot.sim.shape.lower_body import heading
from aer_robot.sim.shape.shapesets import Context, ShapeSet, load_shape_set
from aer_robot.sim.shape.solution import THESIS_HEIGHT_M, ShapeSpec, crc, weighted


class ShapeReader:
    """The property-reading half of :class:`~aer_robot.sim.shape.solver.BodyShapeSolver`."""

    body: ShapeBody

    @property
    def centre_xy(self) -> FloatArray:
        b = self.body
        if not b.has_legs:
            return np.array(b.stand_pelvis_pos[:2])
        out: FloatArray = balance_point(b, b.stand_feet, ("l", "r"), 0.0, 0.0)
        return out

    def target_to_world(self, call: ShapeSetCall, world: Mapping[str, Sequence[float]]
                        ) -> FloatArray | None:
        """The call's point in the robot's world frame (m), None without one."""
        if call.target_object:
            if call.target_object not in world:
                raise SimError(f"no world object {call.target_object!r} in the scene "
                               f"(objects: {sorted(world) or 'none'})")
            return np.array(world[call.target_object], dtype=np.float64)
        if call.target is None:
            return None
        x, y, z = call.target
        if call.frame == "robot":
            return np.array([x, y, z], dtype=np.float64)
        s = self.body.height_m / THESIS_HEIGHT_M
        c = self.centre_xy
        root_z = float(self.body.stand_pelvis_pos[2])
        return np.array([c[0] + z * s, c[1] + x * s, root_z + y * s])

    def context(self, shape_set: ShapeSet, intensity: float, point: FloatArray | None,
                arm: str = "") -> Context:
        """The formulas' inputs for a point (robot world, m): angle, height, distances."""
        if point is None:
            return Context(intensity)
        b = self.body
        c = self.centre_xy
        yaw = heading(dict(b.stand_feet)) if b.has_legs else 0.0
        d = point[:2] - c
        theta = math.atan2(float(d[1]), float(d[0])) - yaw
        theta = (theta + math.pi) % (2 * math.pi) - math.pi
        h = b.height_m
        side = (arm or shape_set.arm)[0]
        reach = 0.0
        if side in b.arms:
            b.set_pose(np.zeros(b.n_dofs), b.stand_pelvis_pos, b.stand_pelvis_rot)
            reach = float(np.linalg.norm(point - b.shoulder_pos(b.arms[side]))) / h
        return Context(intensity, theta, float(point[2]) / h, float(np.linalg.norm(d)) / h,
                       True, reach)

    # ----- reading properties ---------------------------------------------------------
    def spec_from_properties(self, props: Iterable[Property], *,
                             world: Mapping[str, Sequence[float]] | None = None,
                             signals: Mapping[str, float] | None = None,
                             label: str = "") -> ShapeSpec:
        """A :class:`ShapeSpec` from shape-solver properties (merged ones or instances)."""
        world = world or {}
        spec = ShapeSpec(signals=dict(signals or {}))
        flat: list[Property] = []
        for p in props:
            flat.extend(p.sources or [p])
        flat.sort(key=lambda p: p.origin.sort_key())
        adjust: list[Property] = []
        for p in flat:
            if p.name == "SetCharShapeParam":
                w = float(p.values.get("weight", 1.0))
                for k, v in p.values.get("params", {}).items():
                    spec.default[k] = weighted(k, v, w)
            elif p.name == "AdjustBalance":
                adjust.append(p)
            elif "call" in p.values:
                self._apply_call(spec, p.values["call"], world, label, p)
            elif "params" in p.values:
                spec.values.update(p.values["params"])
        if adjust:
            merged = type(adjust[0]).combine_all(adjust)
            spec.balance_adjust = (merged.merged.get("forward_m", Affine()),
                                   merged.merged.get("left_m", Affine()))
            dom = [str(a.values["dominant"]) for a in adjust
                   if a.values.get("dominant") not in (None, "keep")]
            if dom:
                spec.values["DominantFoot"] = {"both": 0.0, "left": 1.0, "right": -1.0}[dom[-1]]
        return spec

    def _apply_call(self, spec: ShapeSpec, call: ShapeSetCall,
                    world: Mapping[str, Sequence[float]], label: str, prop: Property) -> None:
        sset = load_shape_set(call.shape_set)
        try:
            point = self.target_to_world(call, world)
        except SimError as exc:
            spec.notes.append(f"{prop.origin.loc}: {exc}")
            point = None
        ctx = self.context(sset, call.intensity, point, call.arm)
        seed = call.seed + (crc(label) if call.vary > 0 else 0)
        spec.values.update(sset.evaluate(ctx, vary=call.vary, seed=seed,
                                         anticipate=call.anticipate))
        if point is not None:
            problems = sset.working_range.problems(ctx)
            if problems:
                spec.notes.append(f"{prop.origin.loc}: target {np.round(point, 3).tolist()} is "
                                  f"outside shape set {sset.name}'s working range ("
                                  + "; ".join(problems) + "): the pose may look wrong")
            spec.look = point
            if prop.name == "SetReach" or (sset.target == "reach" and prop.name != "SetPosture"):
                arm = call.arm or sset.arm
                spec.reach[arm[0]] = point


__all__ = ["ShapeReader"]
