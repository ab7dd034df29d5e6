"""The body shape solver (thesis 5.2-5.5.3): shape data in, a balanced whole-body pose out.

The body is split as in mime (5.4): the lower body, torso, arms and head. The lower body, arms
and head are analytic (:mod:`~aer_robot.sim.shape.lower_body`, :mod:`~aer_robot.sim.shape.arms`);
the torso is
solved by optimisation over its amplitudes (5.4.4): the coronal, sagittal and transverse
spine amplitudes, the abdomen X offset and the two collar amplitudes. Each amplitude has a
Hermite penalty around its desired value (Fig 5.4); each active wrist target adds a penalty
on the shoulder-to-target distance around the desired arm length; joint limits add a third
kind. The weighted sum (eq 5.6) is minimised by a direction-set method over the amplitude
axes with Brent line minimisation (scipy's Powell, starting from the unit vectors) until the
objective stops improving.

Balance (5.3) is kept throughout: inside the objective by a linear model of how the
lower body's balance correction moves the shoulders (measured once per robot), and exactly
afterwards by the direct search for the root ankle offsets, alternated with the analytic arms
and gaze until the wrist and the centre of mass sit where they should (a few rounds).

Reading a pose's properties (:meth:`BodyShapeSolver.spec_from_request`): the action's shape
data (SetReach, SetPosture, CreateRecoil's SetPosture, AdjustBalance) fold in merge order;
the character sketch's default posture (SetCharShapeParam) blends in by Table 5.5 for the
analytic values and as base joint values for the torso (eqs 5.7-5.10); the pose's own signal
values (balance_x_m, knee bends, pelvis angles, ...) override what the shape data ask.

Output (5.5.3): joint angles for the DOFs of the body zones the pose's action controls (the
whole body when the pose has its own shape properties), and, when the lower body is among
them, the signal values that describe the solved lower body (balance point, knee bends,
pelvis angles, stance), so the rehearsal's balance controller keeps what the plan solved.
"""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Final

import numpy as np
from scipy.optimize import minimize

from aer_robot.brep import BRep
from aer_robot.mpi import ShapeRequest
from aer_robot.properties.base import Affine, Level, Property
from aer_robot.properties.shape import ShapeSetCall
from aer_robot.robot_config import RobotConfig
from aer_robot.sim.errors import SimError
from aer_robot.sim.models import RobotModel
from aer_robot.sim.shape.arms import head_joints, solve_gaze
from aer_robot.sim.shape.balance import balance_point, balance_search, stance_of, support_polygon
from aer_robot.sim.shape.body import FloatArray, ShapeBody, inside_margin_m, rx, ry, rz, shape_body
from aer_robot.sim.shape.clearance import Clearance, clear_arm
from aer_robot.sim.shape.lower_body import LowerBodyGoal, heading
from aer_robot.sim.shape.params import (
    BY_NAME,
    ShapeValues,
    amplitude_vector,
    blend,
    number,
    states,
)
from aer_robot.sim.shape.penalty import Penalty, Side
from aer_robot.sim.shape.plan_filter import filter_plan
from aer_robot.sim.shape.shapesets import Context, ShapeSet, load_shape_set
from aer_robot.sim.shape.spine import AMPLITUDES, TorsoMap, torso_map

#: the thesis's character, whose metres the ``thesis`` frame uses
THESIS_HEIGHT_M: Final = 1.8
#: a wrist this far from its target after solving is reported
REACH_TOL_M: Final = 0.01
#: keep the balance point this far inside the support polygon's edge (the +-1 of the
#: normalised CentreOfMass offsets)
SUPPORT_MARGIN_M: Final = 0.01
#: penalties of the amplitudes (sag, cor, tran, abx, collar Y, collar Z; amplitude units)
_AMP_SIDES: Final = (Side(0.25, 0.04, 1.5, 1.0), Side(0.25, 0.04, 1.5, 1.0),
                     Side(0.25, 0.04, 1.5, 1.0), Side(0.25, 0.04, 1.5, 1.0),
                     Side(0.3, 0.04, 2.0, 1.0), Side(0.3, 0.04, 2.0, 1.0))
_REACH_WEIGHT: Final = 6.0
_LIMIT_WEIGHT: Final = 10.0
_LIMIT_SCALE_RAD: Final = 0.05
#: full extension is not wanted: the reach penalty's desired length stops short of it
_MAX_ARM_FRACTION: Final = 0.97


@dataclass
class ShapeSpec:
    """One pose's shape data, read from its properties (or built directly)."""

    values: ShapeValues = field(default_factory=dict)     # the action's (canonical keys)
    default: ShapeValues = field(default_factory=dict)    # the character's default posture
    reach: dict[str, FloatArray] = field(default_factory=dict)  # "l"/"r" -> wrist target (m)
    look: FloatArray | None = None                        # point reacted to / looked at (m)
    signals: dict[str, float] = field(default_factory=dict)     # the pose's own signals
    balance_adjust: tuple[Affine, Affine] | None = None   # AdjustBalance (forward, left), m
    fixed: dict[str, float] = field(default_factory=dict)  # the pose's own joint values, rad
    notes: list[str] = field(default_factory=list)


@dataclass
class PoseSolution:
    """A solved pose with its diagnostics. Angles rad, lengths m, times s."""

    q_rad: FloatArray
    qpos: FloatArray
    signals: dict[str, float]
    amplitudes: FloatArray          # the solved action amplitudes (AMPLITUDES order)
    values: ShapeValues             # the final low-level vector (for refinement)
    iterations: int = 0             # direction-set iterations (0: no optimisation needed)
    evaluations: int = 0            # objective evaluations
    reach_error_m: dict[str, float] = field(default_factory=dict)
    com_m: FloatArray = field(default_factory=lambda: np.zeros(3))
    com_target_xy: FloatArray = field(default_factory=lambda: np.zeros(2))
    support: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    com_margin_m: float = 0.0       # distance of the COM projection inside the support
    feet_moved_m: float = 0.0       # largest displacement of a stance foot from its place
    warnings: list[str] = field(default_factory=list)
    solve_time_s: float = 0.0
    label: str = ""

    def angles(self, names: Sequence[str]) -> dict[str, float]:
        return {n: float(self.q_rad[i]) for i, n in enumerate(names)}


@dataclass(frozen=True)
class SolveStats:
    label: str
    solve_time_s: float
    iterations: int
    evaluations: int


def _crc(text: str) -> int:
    return zlib.crc32(text.encode("utf-8")) & 0x7FFFFFFF


class BodyShapeSolver:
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
                    spec.default[k] = _weighted(k, v, w)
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
        seed = call.seed + (_crc(label) if call.vary > 0 else 0)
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

    # ----- the solve ------------------------------------------------------------------
    def solve(self, spec: ShapeSpec, *, label: str = "") -> PoseSolution:
        """Solve one pose (module doc). Poses with the same shape data (every pose of a
        sketch's default posture) are solved once: the solution is deterministic."""
        key = _fingerprint(spec)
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

    def _lower_goal(self, vals: ShapeValues, sig: Mapping[str, float], spec: ShapeSpec,
                    pelvis_extra: FloatArray
                    ) -> tuple[LowerBodyGoal | None, tuple[str, ...], FloatArray | None]:
        b = self.body
        if not b.has_legs:
            return None, (), None
        dom = float(sig.get("dominant_foot", number(vals, "DominantFoot")))
        root, stance = stance_of(dom)
        width = float(sig.get("stance_width_m", number(vals, "StanceWidth")))
        lift = max(0.0, number(vals, "LiftFoot")) if len(stance) == 1 else 0.0
        feet = {}
        yaw = heading(dict(b.stand_feet))
        lateral = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        for s, (p, r) in b.stand_feet.items():
            up = np.array([0.0, 0.0, lift if s not in stance else 0.0])
            feet[s] = (p + (0.5 if s == "l" else -0.5) * width * lateral + up, r)
        knees = {"l": float(sig.get("l_knee_bend_rad", number(vals, "lKnee"))),
                 "r": float(sig.get("r_knee_bend_rad", number(vals, "rKnee")))}
        knees = {k: max(0.0, v) for k, v in knees.items()}
        goal: LowerBodyGoal | None = LowerBodyGoal(feet=feet, root=root, knee_rad=knees)
        goal = self._with_pelvis(goal, vals, sig, pelvis_extra)
        # balance point
        poly = support_polygon(b, feet, stance)
        centre = balance_point(b, feet, stance, 0.0, 0.0)
        fwd_m = number(vals, "BalanceX")
        left_m = number(vals, "BalanceZ")
        cz, cx = number(vals, "CentreOfMassZ"), number(vals, "CentreOfMassX")
        if cz or cx:
            fwd_m += cz * self._extent(poly, centre, yaw, 1.0 if cz > 0 else -1.0, 0.0,
                                       "balance_x_m")
            left_m += cx * self._extent(poly, centre, yaw, 0.0, 1.0 if cx > 0 else -1.0,
                                        "balance_y_m")
        if spec.balance_adjust is not None:
            fwd_m = spec.balance_adjust[0](fwd_m)
            left_m = spec.balance_adjust[1](left_m)
        fwd_m = float(sig.get("balance_x_m", fwd_m))
        left_m = float(sig.get("balance_y_m", left_m))
        target = balance_point(b, feet, stance, fwd_m, left_m)
        margin = inside_margin_m(poly, target)
        if margin < 0:
            spec.notes.append(f"balance point ({fwd_m:.3f}, {left_m:.3f}) m is outside the "
                              "support polygon: the robot would fall")
        return goal, stance, target

    def _extent(self, poly: FloatArray, centre: FloatArray, yaw: float, fx: float, fy: float,
                signal: str) -> float:
        """Usable distance (m) from the support centre to the polygon edge along a stance
        direction, less the margin and within the robot's balance signal limits."""
        d = np.array([math.cos(yaw) * fx - math.sin(yaw) * fy,
                      math.sin(yaw) * fx + math.cos(yaw) * fy])
        lo_t, hi_t = 0.0, 1.0
        while hi_t - lo_t > 1e-4:
            mid = 0.5 * (lo_t + hi_t)
            if inside_margin_m(poly, centre + mid * d) > SUPPORT_MARGIN_M:
                lo_t = mid
            else:
                hi_t = mid
        ext = lo_t
        if signal in self.skeleton.signal_names:
            s_lo, s_hi = self.skeleton.limits(signal)
            ext = min(ext, s_hi if (fx + fy) > 0 else -s_lo)
        return ext

    def _with_pelvis(self, goal: LowerBodyGoal | None, vals: ShapeValues,
                     sig: Mapping[str, float], extra: FloatArray) -> LowerBodyGoal | None:
        if goal is None:
            return None
        return replace(
            goal,
            pelvis_x_rad=float(sig.get("pelvis_pitch_rad", number(vals, "PelvisX") + extra[0])),
            pelvis_y_rad=float(sig.get("pelvis_twist_rad", number(vals, "PelvisY") + extra[1])),
            pelvis_z_rad=float(sig.get("pelvis_roll_rad", number(vals, "PelvisZ") + extra[2])))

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

    def _balance(self, q: FloatArray, goal: LowerBodyGoal | None,
                 target: FloatArray | None) -> tuple[FloatArray, FloatArray]:
        b = self.body
        if goal is None or target is None:
            return np.array(b.stand_pelvis_pos), np.array(b.stand_pelvis_rot)
        warm = self._last_goal
        if warm is not None and warm.feet is goal.feet and warm.root == goal.root:
            goal = replace(goal, ankle_offset_rad=warm.ankle_offset_rad)
        res = balance_search(b, q, goal, target)
        self._last_goal = res.goal
        return res.lower.pelvis_pos, res.lower.pelvis_rot

    def _reach_errors(self, targets: Mapping[str, FloatArray]) -> dict[str, float]:
        b = self.body
        return {s: float(np.linalg.norm(b.wrist_pos(b.arms[s]) - t)) for s, t in targets.items()}

    def _optimise(self, q: FloatArray, tmap: TorsoMap, tidx: np.ndarray, base_t: FloatArray,
                  x_des: FloatArray, x_start: FloatArray, active: list[int],
                  pose: tuple[FloatArray, FloatArray],
                  com_target: FloatArray | None, reach: Mapping[str, FloatArray],
                  vals: ShapeValues, base_pelvis: FloatArray, goal: LowerBodyGoal | None,
                  fixed: tuple[np.ndarray, FloatArray]) -> tuple[FloatArray, int, int]:
        """The direction-set search of 5.4.4 over the active amplitude axes."""
        b = self.body
        lo, hi = b.lower_rad[tidx], b.upper_rad[tidx]
        mat = tmap.matrix
        pmat = tmap.pelvis
        pens = [Penalty(float(x_des[k]), _AMP_SIDES[k], _AMP_SIDES[k]) for k in range(6)]
        active_pens = [pens[k] for k in active]
        arms = [(b.arms[s].shoulder_joint, t, self._reach_penalty(vals, s), b.arms[s].reach_m)
                for s, t in reach.items()]
        xanchor = b.data.xanchor  # the shoulder centres: first shoulder joints' anchors
        qq = q.copy()
        p0, r0 = pose
        kappa = self._kappa
        hips = 0.5 * (p0 + r0 @ b.legs["l"].hip_offset_m + p0 + r0 @ b.legs["r"].hip_offset_m
                      ) if b.has_legs else p0
        use_pelvis = bool(np.any(pmat != 0)) and goal is not None
        x = x_des.copy()
        xa = np.array(active)
        # search in units of each penalty's width, so one unit step is alike on every axis
        scale = np.array([_AMP_SIDES[k].basin + _AMP_SIDES[k].side for k in active])

        def objective(zs: FloatArray) -> float:
            x[xa] = x_des[xa] + zs * scale
            t = base_t + mat @ x
            tc = np.minimum(np.maximum(t, lo), hi)
            over = t - tc
            obj = _LIMIT_WEIGHT * float(over @ over) / (_LIMIT_SCALE_RAD ** 2)
            for pen, xk in zip(active_pens, x[xa].tolist(), strict=True):
                obj += pen(xk)
            if not arms:  # only limits and shape: no kinematics needed
                return obj
            qq[tidx] = tc
            qq[fixed[0]] = fixed[1]
            if use_pelvis:
                dp = pmat @ (x - x_des)
                rot = r0 @ rz(float(dp[1])) @ rx(float(dp[2])) @ ry(float(dp[0]))
                pos = hips - rot @ (r0.T @ (hips - p0))
            else:
                pos, rot = p0, r0
            b.set_pose(qq, pos, rot)
            sx = sy = 0.0
            if com_target is not None:
                c = b.com()
                sx = (com_target[0] - c[0]) / kappa
                sy = (com_target[1] - c[1]) / kappa
            for jnt_id, target, pen, reach_m in arms:
                s = xanchor[jnt_id]
                dx, dy, dz = target[0] - s[0] - sx, target[1] - s[1] - sy, target[2] - s[2]
                obj += _REACH_WEIGHT * pen(math.sqrt(dx * dx + dy * dy + dz * dz) / reach_m)
            return obj

        z0 = (x_start[xa] - x_des[xa]) / scale
        res = minimize(objective, z0, method="Powell",
                       options={"xtol": self.xtol, "ftol": self.ftol,
                                "maxiter": self.max_iterations})
        x[xa] = x_des[xa] + res.x * scale
        return x.copy(), int(res.nit), int(res.nfev)

    def _reach_penalty(self, vals: ShapeValues, side: str) -> Penalty:
        want = min(number(vals, "RArmLen" if side == "r" else "LArmLen"), _MAX_ARM_FRACTION)
        want = max(want, 0.3)
        room = max(0.995 - want - 0.02, 0.005)
        return Penalty(want, below=Side(0.05, 0.02, 0.4, 2.0),
                       above=Side(0.02, 0.02, room, 8.0))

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
                    "l_knee_bend_rad": float(q_out[b.legs["l"].joints[3]]),
                    "r_knee_bend_rad": float(q_out[b.legs["r"].joints[3]]),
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
        key = _fingerprint(spec)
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


def _fingerprint(spec: ShapeSpec) -> str:
    """A key identifying a spec's content (numbers rounded to 1e-9)."""
    def norm(v: object) -> object:
        if isinstance(v, float):
            return round(v, 9)
        if isinstance(v, np.ndarray):
            return tuple(round(float(x), 9) for x in v.ravel())
        if isinstance(v, dict):
            return tuple(sorted((k, norm(x)) for k, x in v.items()))
        if isinstance(v, Affine):
            return (round(v.scale, 9), round(v.offset, 9))
        if isinstance(v, (tuple, list)):
            return tuple(norm(x) for x in v)
        return v
    return repr((norm(spec.values), norm(spec.default), norm(spec.reach), norm(spec.look),
                 norm(spec.signals), norm(spec.balance_adjust), norm(spec.fixed),
                 tuple(spec.notes)))


def _weighted(key: str, value: object, weight: float) -> Any:
    """A default-posture value at a blend weight: its deviation from neutral times weight."""
    k = BY_NAME[key]
    if k.kind != "number" or weight == 1.0:
        return value
    n = float(k.neutral)
    return n + weight * (float(value) - n)  # type: ignore[arg-type]


__all__ = ["THESIS_HEIGHT_M", "BodyShapeSolver", "PoseSolution", "ShapeSpec", "SolveStats"]
