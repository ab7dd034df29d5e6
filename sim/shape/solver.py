"""The body shape solver (thesis 5.2-5.5.3): shape data in, a balanced whole-body pose out.

The body is split as in mime (5.4): lower body, torso, arms and head. Legs, arms and head are
solved from the model's kinematics (lower_body, arms), the torso by the direction-set search
of 5.4.4 (torso_search), balance (5.3) inside it by a linear model and exactly afterwards by
the ankle search (lower_goal), alternated with the arms and gaze for a few rounds. Properties
are read by reading.ShapeReader; the pose's own signals override what its shape data ask.
Output (5.5.3): joint angles of the zones the pose's action controls (the whole body when
the pose has shape properties of its own) and the signals describing the solved lower body.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.brep import BRep
from aer_robot.mpi import ShapeRequest
from aer_robot.properties.base import Level
from aer_robot.properties.shape import ShapeSetCall
from aer_robot.robot_config import RobotConfig
from aer_robot.sim.errors import SimError
from aer_robot.sim.models import RobotModel
from aer_robot.sim.shape.arms import head_joints, solve_gaze
from aer_robot.sim.shape.balance import balance_point, balance_search, support_polygon
from aer_robot.sim.shape.body import ShapeBody, inside_margin_m, shape_body
from aer_robot.sim.shape.clearance import Clearance, clear_arm
from aer_robot.sim.shape.lower_body import LowerBodyGoal, heading
from aer_robot.sim.shape.lower_goal import LowerGoal
from aer_robot.sim.shape.params import ShapeValues, amplitude_vector, blend, number, states
from aer_robot.sim.shape.plan_filter import filter_plan
from aer_robot.sim.shape.reading import ShapeReader
from aer_robot.sim.shape.shapesets import load_shape_set
from aer_robot.sim.shape.solution import (
    REACH_TOL_M,
    SUPPORT_MARGIN_M,
    THESIS_HEIGHT_M,
    PoseSolution,
    ShapeSpec,
    SolveStats,
    fingerprint,
)
from aer_robot.sim.shape.spine import AMPLITUDES, TorsoMap, torso_map
from aer_robot.sim.shape.torso_search import TorsoSearch


class BodyShapeSolver(ShapeReader, LowerGoal, TorsoSearch):
    """The body shape solver for one robot; a ``ShapeSolver`` for ``Planner(solver=...)``.

    Args:
        robot: a shipped robot name, a robot config path or a
        :class:`~aer_robot.sim.models.RobotModel`.
        script: the plan's script (``PlanInputs.script``), used to find which DOFs each pose's
            action controls when the request does not say (see :meth:`owned_tracks`).
        max_iterations: direction-set iterations at most per pose.
        cache_size: solutions kept for poses with identical shape data (0: none).
    """

    def __init__(self, robot: RobotConfig | str | Path | RobotModel = "aer_humanoid", *,
                 script: Any = None, max_iterations: int = 12, cache_size: int = 256) -> None:
        self.body: ShapeBody = shape_body(robot)
        self.skeleton = self.body.skeleton
        self.max_iterations = max_iterations
        #: direction-set tolerances: amplitude step (in penalty widths) and relative objective
        #: improvement below which the search stops (5.4.4: "stops improving")
        self.xtol = 1e-2
        self.ftol = 1e-2
        self.script = script
        self.warnings: list[str] = []
        self._reported = 0
        self.stats: list[SolveStats] = []
        self._library: dict[str, tuple[str, ...]] | None = None
        self._torso_maps: dict[tuple[str, str, str, str], TorsoMap] = {}
        b = self.body
        self._head = head_joints(b)
        self._torso_idx: dict[tuple[str, ...], np.ndarray] = {}
        self._last_goal: LowerBodyGoal | None = None
        self._cache: dict[str, PoseSolution] = {}
        self.cache_size = cache_size
        self._kappa = self._balance_lever() if b.has_legs else 1.0
        self._clear = Clearance(b.model)

    # ----- geometry helpers ----------------------------------------------------------
    def _tmap(self, st: tuple[str, str, str, str]) -> TorsoMap:
        tm = self._torso_maps.get(st)
        if tm is None:
            tm = self._torso_maps[st] = torso_map(self.skeleton, *st)
        return tm

    def _idx(self, joints: tuple[str, ...]) -> np.ndarray:
        out = self._torso_idx.get(joints)
        if out is None:
            out = self._torso_idx[joints] = np.array([self.body.index[j] for j in joints],
                                                     dtype=np.intp)
        return out

    def _balance_lever(self) -> float:
        """Horizontal COM motion per unit of pelvis motion when the balance moves the hips
        (kappa < 1: the feet and shanks stay behind), measured at the standing pose."""
        b = self.body
        q = np.zeros(b.n_dofs)
        goal = LowerBodyGoal(feet=dict(b.stand_feet))
        c0 = balance_point(b, b.stand_feet, ("l", "r"), 0.0, 0.0)
        r0 = balance_search(b, q.copy(), goal, c0)
        r1 = balance_search(b, q.copy(), goal, c0 + np.array([0.01, 0.0]))
        dp = float(r1.lower.pelvis_pos[0] - r0.lower.pelvis_pos[0])
        return 0.01 / dp if abs(dp) > 1e-6 else 0.85


    # ----- the solve ------------------------------------------------------------------
    def solve(self, spec: ShapeSpec, *, label: str = "") -> PoseSolution:
        """Solve one pose (module doc). Poses with the same shape data (every pose of a
        sketch's default posture) are solved once: the solution is deterministic."""
        key = fingerprint(spec)
        hit = self._cache.get(key)
        if hit is not None:
            self.stats.append(SolveStats(label, 0.0, 0, 0))
            return replace(hit, q_rad=hit.q_rad.copy(), qpos=hit.qpos.copy(),
                           signals=dict(hit.signals), values=dict(hit.values),
                           warnings=[w.replace(hit.label, label) if hit.label else w
                                     for w in hit.warnings], label=label)
        sol = self._solve(spec, label=label)
        if self.cache_size > 0:
            if len(self._cache) >= self.cache_size:
                self._cache.pop(next(iter(self._cache)))
            self._cache[key] = sol
        return sol

    def _solve(self, spec: ShapeSpec, *, label: str = "") -> PoseSolution:
        t0 = time.perf_counter()
        b = self.body
        warnings = list(spec.notes)
        vals = blend(spec.default, spec.values)
        st = states(spec.values)
        tmap = self._tmap(st)
        x_des = amplitude_vector(spec.values)
        base_st = states(spec.default)
        base_map = self._tmap(base_st)
        base_amp = amplitude_vector(spec.default)
        tidx = self._idx(tmap.joints)
        base_t = np.zeros(len(tmap.joints))
        bidx = {j: k for k, j in enumerate(tmap.joints)}
        for j, v in zip(base_map.joints, base_map.angles(base_amp), strict=True):
            base_t[bidx[j]] += v
        base_pelvis = base_map.pelvis @ base_amp
        lo, hi = b.lower_rad[tidx], b.upper_rad[tidx]

        q = np.zeros(b.n_dofs)
        q[tidx] = np.clip(base_t + tmap.angles(x_des), lo, hi)

        # lower-body goal
        sig = spec.signals
        goal, stance, com_target = self._lower_goal(vals, sig, spec, tmap.pelvis @ x_des
                                                    + base_pelvis)
        arms = self._arm_requests(vals, spec)
        gaze = self._gaze_request(vals, spec)

        # the pose's own upper-body joint values hold: the shape is solved around them
        legs = {j for leg in b.legs.values() for j in leg.joints}
        fixed = {b.index[n]: v for n, v in spec.fixed.items()
                 if n in b.index and b.index[n] not in legs}
        fix_idx = np.array(sorted(fixed), dtype=np.intp)
        fix_val = np.array([fixed[j] for j in sorted(fixed)])
        q[fix_idx] = fix_val

        def place_arms_and_head(pelvis_pos: FloatArray, pelvis_rot: FloatArray) -> None:
            b.set_pose(q, pelvis_pos, pelvis_rot)
            for side, (target, length, angle, vertical) in arms.items():
                clear_arm(b, self._clear, q, pelvis_pos, pelvis_rot, b.arms[side],
                          target=target, length_frac=length, angle_rad=angle,
                          vertical=vertical)
            if gaze is not None and self._head is not None:
                solve_gaze(b, self._head, q, gaze[0], gaze[1], pelvis_pos, pelvis_rot)
            q[fix_idx] = fix_val

        # first pass: balance with the desired torso
        self._last_goal = None
        pose = self._balance(q, goal, com_target)
        place_arms_and_head(*pose)
        pose = self._balance(q, goal, com_target)

        x_sol = x_des.copy()
        nit = nfev = 0
        reach_targets: dict[str, FloatArray] = {}
        for side, req in arms.items():
            if req[0] is not None:
                reach_targets[side] = req[0]
        active = [k for k in tmap.active_axes()]
        unclamped = base_t + tmap.angles(x_des)
        needs_opt = bool(reach_targets) or bool(np.any((unclamped < lo) | (unclamped > hi)))
        for _outer in range(3):
            if needs_opt and active:
                x_sol, it, fe = self._optimise(q, tmap, tidx, base_t, x_des, x_sol, active,
                                               pose, com_target, reach_targets, vals,
                                               base_pelvis, goal, (fix_idx, fix_val))
                nit, nfev = nit + it, nfev + fe
                q[tidx] = np.clip(base_t + tmap.angles(x_sol), lo, hi)
                q[fix_idx] = fix_val
                goal = self._with_pelvis(goal, vals, sig, tmap.pelvis @ x_sol + base_pelvis)
            # exact rounds: balance, arms, gaze until the wrists and the COM settle
            for _ in range(6):
                pose = self._balance(q, goal, com_target)
                place_arms_and_head(*pose)
                errs = self._reach_errors(reach_targets)
                b.set_pose(q, *pose)
                com_err = (float(np.linalg.norm(b.com()[:2] - com_target))
                           if com_target is not None else 0.0)
                if max(errs.values(), default=0.0) < 5e-4 and com_err < 5e-4:
                    break
            # the optimiser's balance model is linear: when the exact balance moved the
            # shoulders too far, search again from here with the balanced pose
            if (not (needs_opt and active)
                    or max(errs.values(), default=0.0) <= 0.5 * REACH_TOL_M):
                break
        pose = self._balance(q, goal, com_target)
        b.set_pose(q, *pose)
        errs = self._reach_errors(reach_targets)
        for side, e in errs.items():
            if e > REACH_TOL_M:
                warnings.append(f"{label}: the {'left' if side == 'l' else 'right'} wrist "
                                f"stops {e * 100:.1f} cm from its target "
                                f"{np.round(reach_targets[side], 3).tolist()}: out of reach for "
                                "this shape")
        sol = self._finish(q, pose, goal, stance, com_target, tmap, x_sol, vals, spec,
                           errs, warnings)
        sol.iterations, sol.evaluations = nit, nfev
        sol.label = label
        sol.solve_time_s = time.perf_counter() - t0
        self.stats.append(SolveStats(label, sol.solve_time_s, nit, nfev))
        for w in sol.warnings:
            if w not in self.warnings:
                self.warnings.append(w)
        return sol

    def _arm_requests(self, vals: ShapeValues, spec: ShapeSpec
                      ) -> dict[str, tuple[FloatArray | None, float, float, bool]]:
        out = {}
        vertical = bool(vals.get("ArmsVertical", False))
        for side in self.body.arms:
            p = "R" if side == "r" else "L"
            out[side] = (spec.reach.get(side), number(vals, f"{p}ArmLen"),
                         math.radians(number(vals, f"{p}ArmAngle")), vertical)
        return out

    def _gaze_request(self, vals: ShapeValues, spec: ShapeSpec
                      ) -> tuple[FloatArray, float] | None:
        g = number(vals, "GazeFactor")
        if g <= 0 or spec.look is None:
            return None
        return spec.look, g

    def _reach_errors(self, targets: Mapping[str, FloatArray]) -> dict[str, float]:
        b = self.body
        return {s: float(np.linalg.norm(b.wrist_pos(b.arms[s]) - t)) for s, t in targets.items()}

    def _finish(self, q: FloatArray, pose: tuple[FloatArray, FloatArray],
                goal: LowerBodyGoal | None, stance: tuple[str, ...],
                com_target: FloatArray | None, tmap: TorsoMap, x_sol: FloatArray,
                vals: ShapeValues, spec: ShapeSpec, errs: dict[str, float],
                warnings: list[str]) -> PoseSolution:
        b = self.body
        clamped = b.clamp(q)
        over = np.abs(clamped - q)
        if float(over.max(initial=0.0)) > 1e-6:
            names = [b.skeleton.dof_names[i] for i in np.flatnonzero(over > 1e-6)]
            warnings.append(f"joint limits hold {', '.join(names)} short of the solved pose")
        q_out = clamped
        b.set_pose(q_out, *pose)
        com = b.com()
        signals: dict[str, float] = {}
        poly = np.zeros((0, 2))
        margin = 0.0
        feet_moved = 0.0
        target_xy = com_target if com_target is not None else com[:2]
        if goal is not None:
            lg = self._last_goal or goal
            poly = support_polygon(b, goal.feet, stance)
            margin = inside_margin_m(poly, com[:2])
            if margin < 0:
                warnings.append(f"the centre of mass projects {-margin * 1000:.0f} mm outside "
                                "the support polygon")
            for s in stance:
                leg = b.legs[s]
                feet_moved = max(feet_moved, float(np.linalg.norm(
                    b.body_pos(leg.foot_body) - goal.feet[s][0])))
            yaw = heading(dict(goal.feet))
            centre = balance_point(b, goal.feet, stance, 0.0, 0.0)
            d = target_xy - centre
            fwd = math.cos(yaw) * d[0] + math.sin(yaw) * d[1]
            left = -math.sin(yaw) * d[0] + math.cos(yaw) * d[1]
            dom = 0.0 if len(stance) == 2 else (1.0 if stance[0] == "l" else -1.0)
            cand = {"balance_x_m": fwd, "balance_y_m": left,
                    "pelvis_twist_rad": lg.pelvis_y_rad, "pelvis_pitch_rad": lg.pelvis_x_rad,
                    "pelvis_roll_rad": lg.pelvis_z_rad,
                    "l_knee_bend_rad": float(q_out[b.legs["l"].knee_dof]),
                    "r_knee_bend_rad": float(q_out[b.legs["r"].knee_dof]),
                    "stance_width_m": float(spec.signals.get(
                        "stance_width_m", number(vals, "StanceWidth"))),
                    "dominant_foot": dom}
            for k, v in cand.items():
                if k in b.skeleton.signal_names:
                    lo_s, hi_s = b.skeleton.limits(k)
                    signals[k] = min(max(float(v), lo_s), hi_s)
        final = dict(vals)
        for axis, name in enumerate(AMPLITUDES):
            if abs(x_sol[axis]) > 1e-9 or name in final:
                final[name] = float(x_sol[axis])
        return PoseSolution(q_rad=q_out, qpos=b.qpos(), signals=signals, amplitudes=x_sol,
                            values=final, reach_error_m=errs, com_m=com,
                            com_target_xy=np.array(target_xy), support=poly,
                            com_margin_m=margin, feet_moved_m=feet_moved, warnings=warnings)

    # ----- convenience: a shape set directly ----------------------------------------
    def solve_shape_set(self, name: str, intensity: float,
                        target: Sequence[float] | FloatArray | None = None,
                        *, frame: str = "robot", arm: str = "", vary: float = 0.0,
                        seed: int = 0, anticipate: float = 0.0, reach: bool | None = None,
                        default: ShapeValues | None = None, extra: ShapeValues | None = None,
                        label: str = "") -> PoseSolution:
        """Solve a shape set at an intensity (and a point) without a plan: the exploration
        and refinement path (5.5.1, 9). ``reach`` None: the point is a wrist target when the
        set says ``target = "reach"``. ``extra`` low-level keys override the set's."""
        sset = load_shape_set(name)
        point3: tuple[float, float, float] | None = None
        if target is not None:
            tx, ty, tz = (float(v) for v in target)
            point3 = (tx, ty, tz)
        call = ShapeSetCall(name, intensity, point3, "", frame, arm, vary, seed, anticipate)
        spec = ShapeSpec(default=dict(default or {}))
        point = self.target_to_world(call, {})
        ctx = self.context(sset, intensity, point, arm)
        spec.values.update(sset.evaluate(ctx, vary=vary, seed=seed, anticipate=anticipate))
        if extra:
            spec.values.update(extra)
        if point is not None:
            problems = sset.working_range.problems(ctx)
            if problems:
                spec.notes.append(f"target {np.round(point, 3).tolist()} is outside shape set "
                                  f"{sset.name}'s working range (" + "; ".join(problems) + ")")
            spec.look = point
            if reach if reach is not None else sset.target == "reach":
                spec.reach[(arm or sset.arm)[0]] = point
        return self.solve(spec, label=label or f"{name} i={intensity:g}")

    # ----- the ShapeSolver protocol (M2) ---------------------------------------------
    def owned_tracks(self, request: ShapeRequest) -> tuple[str, ...]:
        """The tracks this pose's solution is written to (module doc).

        The zones (lower body, torso, arms, head) of the tracks the pose's action controls;
        the whole body when the pose carries shape data of its own beyond the character's
        default posture (a reach or a posture is a whole-body shape). The action's tracks
        come from ``request.action_tracks`` when the planner provides it, else from the
        script given to the solver, else from the shipped action library by name.
        """
        sk = self.skeleton
        zones: set[str] = set()
        for t in self._action_tracks(request):
            if t in sk.signal_names:
                zones.add("lower_body")
            elif t in sk.dof_index_map:
                zones.add(sk.dof(t).zone)
        for p in request.properties:
            for s in p.sources or [p]:
                if s.origin.level < Level.POSE:
                    continue  # action-wide data (a sketch's posture) shapes the action's zones
                if s.name == "AdjustBalance":
                    zones.add("lower_body")
                elif s.name != "SetCharShapeParam":
                    zones.update(("lower_body", "torso", "arms", "head"))
        out = [d.name for d in sk.dofs if d.zone in zones]
        if "lower_body" in zones:
            out.extend(sk.signal_names)
        return tuple(out)

    def _action_tracks(self, request: ShapeRequest) -> tuple[str, ...]:
        given = getattr(request, "action_tracks", None)
        if given is not None:
            return tuple(given)
        name = request.label.action
        if self.script is not None:
            for e in self.script.entries():
                if e.name == name:
                    return tuple(e.action.tracks())
        if self._library is None:
            from aer_robot.scene import load_action_library

            lib = load_action_library([], self.skeleton)
            self._library = {k: tuple(a.tracks()) for k, a in lib.actions.items()}
        return self._library.get(name, ())

    def spec_from_request(self, request: ShapeRequest) -> ShapeSpec:
        world = {k: tuple(v) for k, v in request.world.items()}
        spec = self.spec_from_properties(request.properties, world=world,
                                         signals=request.signals, label=str(request.label))
        # the pose's own joint values, when the planner passes them (ShapeRequest.dof_values)
        given = getattr(request, "dof_values", None) or {}
        spec.fixed = {k: float(v) for k, v in given.items() if k in self.body.index}
        return spec

    def take_warnings(self) -> list[str]:
        """The warnings of the solves since the last call (for the planner to report)."""
        out = self.warnings[self._reported:]
        self._reported = len(self.warnings)
        return list(out)

    def _check_robot(self, request: ShapeRequest) -> None:
        if request.skeleton.robot != self.skeleton.robot:
            raise SimError(f"shape solver built for robot {self.skeleton.robot}, asked to "
                           f"solve a pose of {request.skeleton.robot}")

    def export_solution(self, request: ShapeRequest) -> tuple[str, PoseSolution]:
        """Solve a request's pose (or find it solved) and return the key of its shape data
        with the solution, for :meth:`import_solution` of another solver of the same robot
        (``aer live`` solves ahead with a copy of the solver in a separate process)."""
        self._check_robot(request)
        spec = self.spec_from_request(request)
        key = fingerprint(spec)
        sol = self.solve(spec, label=str(request.label))
        return key, self._cache.get(key, sol)

    def import_solution(self, key: str, solution: PoseSolution) -> None:
        """Keep a solution :meth:`export_solution` of a copy of this solver made: a pose with
        the same shape data is then not solved again (the solve is deterministic)."""
        if self.cache_size <= 0 or key in self._cache:
            return
        if len(self._cache) >= self.cache_size:
            self._cache.pop(next(iter(self._cache)))
        self._cache[key] = solution

    def filter_plan(self, brep: BRep) -> list[str]:
        """The solver's plan filter (F, after timing; :mod:`aer_robot.sim.shape.plan_filter`):
        arms clear of the body, moves within the servos' torque. Returns its warnings."""
        return filter_plan(brep, self.body, self._clear)

    def solve_pose(self, request: ShapeRequest) -> dict[str, float]:
        """M2 (7.4.2): the pose's solved DOF and signal values for its owned tracks."""
        self._check_robot(request)
        spec = self.spec_from_request(request)
        sol = self.solve(spec, label=str(request.label))
        owned = set(self.owned_tracks(request))
        out: dict[str, float] = {}
        for i, n in enumerate(self.skeleton.dof_names):
            if n in owned:
                out[n] = float(sol.q_rad[i])
        for k, v in sol.signals.items():
            if k in owned and k not in request.signals:
                out[k] = v
        return out


__all__ = ["REACH_TOL_M", "SUPPORT_MARGIN_M", "THESIS_HEIGHT_M", "BodyShapeSolver",
           "PoseSolution", "ShapeSpec", "SolveStats"]
