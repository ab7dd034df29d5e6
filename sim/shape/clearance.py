"""Limbs clear of the body: a clearance penalty beside the shape penalties (thesis 5.4.4).

A robot may not pass through itself. MuJoCo's distance queries (``mj_geomDistance``) over
the geom pairs MuJoCo would collide give each arm's gap to the body; a one-sided penalty,
zero at :data:`CLEARANCE_M` and rising along a Fig 5.4 side, is traded by the arm solve
against the arm's free angle (:func:`clear_arm`), and the solver's plan filter moves a
shoulder of an action-held pose by the least angle that clears it
(:func:`clear_plan_poses`). docs/shape.md, "Clearance".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Final

import mujoco
import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.brep import Provenance
from aer_robot.sim.shape.arms import solve_arm
from aer_robot.sim.shape.body import ArmSpec, ShapeBody
from aer_robot.sim.shape.penalty import Penalty, Side
from aer_robot.sim.shape.track_column import TrackColumns

#: the gap, m, a limb keeps from the rest of the body in a solved pose (room for the
#: dynamic rehearsal's lag and sway around the plan)
CLEARANCE_M: Final = 0.025
#: the clearance penalty's side: flat within 5 mm of the wanted gap, then steep
CLEARANCE_SIDE: Final = Side(basin=0.005, basin_height=0.05, side=0.02, side_height=4.0)
#: a pair already closer than CLEARANCE_M in the model's zero pose (an upper arm beside the
#: chest) keeps this fraction of its zero-pose gap (room for the rehearsal's sway)
NEIGHBOUR_FRACTION: Final = 0.6
#: the plan filter checks the plan's poses this often, s (and at every arm move's end)
CHECK_STEP_S: Final = 0.05
#: bounding spheres farther apart than the clearance by this, m, are clear without a
#: distance query (far above the queries' error)
_SPHERE_MARGIN_M: Final = 0.01
#: the clearance penalty's weight against the arm-angle penalty
_CLEARANCE_WEIGHT: Final = 4.0
#: the arm-angle penalty: flat within 3 degrees of the wanted angle, rising over 40
_ARM_ANGLE_SIDE: Final = Side(math.radians(3.0), 0.02, math.radians(40.0), 1.0)
#: the clearance search: arm angles tried on each side of the wanted one
_ARM_ANGLE_STEP_RAD: Final = math.radians(2.0)
_ARM_ANGLE_STEPS: Final = 30
#: distances are not searched beyond this, m (a pair farther apart is clear)
_DISTMAX_M: Final = 0.2


def clearance_penalty(distance_m: float, clearance_m: float = CLEARANCE_M,
                      side: Side = CLEARANCE_SIDE) -> float:
    """Zero at or beyond ``clearance_m``; a Fig 5.4 side below it (negative distances,
    penetration, continue along the side's end slope)."""
    if distance_m >= clearance_m:
        return 0.0
    return side.value(clearance_m - distance_m)


def _subtree(model: Any, root: int) -> set[int]:
    out = {root}
    for b in range(root + 1, int(model.nbody)):
        if int(model.body_parentid[b]) in out:
            out.add(b)
    return out


def collision_pairs(model: Any) -> list[tuple[int, int]]:
    """The robot-robot geom pairs MuJoCo's collision filter lets collide (both bodies off
    the world; contype/conaffinity; not in one welded body; parent-child filtered unless
    disabled; excluded body pairs left out; explicit pairs added)."""
    ng = int(model.ngeom)
    body = np.asarray(model.geom_bodyid)
    weld = np.asarray(model.body_weldid)
    parent = np.asarray(model.body_parentid)
    contype = np.asarray(model.geom_contype)
    conaff = np.asarray(model.geom_conaffinity)
    filter_parent = not (int(model.opt.disableflags)
                         & int(mujoco.mjtDisableBit.mjDSBL_FILTERPARENT))
    excluded = {int(s) for s in np.asarray(model.exclude_signature)}
    pairs: set[tuple[int, int]] = set()
    for g1 in range(ng):
        b1 = int(body[g1])
        if b1 == 0:
            continue
        for g2 in range(g1 + 1, ng):
            b2 = int(body[g2])
            if b2 == 0 or weld[b1] == weld[b2]:
                continue
            if not (int(contype[g1]) & int(conaff[g2]) or int(contype[g2]) & int(conaff[g1])):
                continue
            w1, w2 = int(weld[b1]), int(weld[b2])
            if filter_parent and (int(weld[parent[w1]]) == w2 or int(weld[parent[w2]]) == w1):
                continue
            lo, hi = min(b1, b2), max(b1, b2)
            if (lo << 16) + hi in excluded:
                continue
            pairs.add((g1, g2))
    for k in range(int(model.npair)):
        g1, g2 = int(model.pair_geom1[k]), int(model.pair_geom2[k])
        pairs.add((min(g1, g2), max(g1, g2)))
    return sorted(pairs)


@dataclass(frozen=True)
class Gap:
    """The closest pair of a set: its distance (m, negative inside) and the two bodies."""

    distance_m: float
    body1: int
    body2: int


#: per pair (its geoms, its neighbour adjustment, m), the geoms' arrays and bounding radii summed
_PairArrays = tuple[list[tuple[int, int, float | None]], Any, Any, Any]


class Clearance:
    """The collision pairs of one model that involve a limb (a body subtree), and the
    closest of them in the pose held by a ``MjData`` (after ``mj_kinematics``)."""

    def __init__(self, model: Any) -> None:
        self.model = model
        # pairs already within the clearance in the model's zero pose are neighbours by
        # construction (an upper arm beside the chest at the shoulder): only their contact
        # counts, not their closeness
        data = mujoco.MjData(model)
        data.qpos[:] = model.qpos0
        mujoco.mj_kinematics(model, data)
        fromto = np.zeros(6)
        self.pairs: list[tuple[int, int]] = []
        self.neighbours: set[tuple[int, int]] = set()
        #: per neighbour, the gap it keeps: NEIGHBOUR_FRACTION of its zero-pose distance
        self.neighbour_gap_m: dict[tuple[int, int], float] = {}
        for a, b in collision_pairs(model):
            self.pairs.append((a, b))
            gap0 = float(mujoco.mj_geomDistance(model, data, a, b, _DISTMAX_M, fromto))
            if gap0 < CLEARANCE_M:
                self.neighbours.add((a, b))
                self.neighbour_gap_m[(a, b)] = NEIGHBOUR_FRACTION * max(gap0, 0.0)
        self._limb: dict[int, list[tuple[int, int]]] = {}
        self._adjust: dict[int, tuple[list[tuple[int, int]], _PairArrays]] = {}

    def limb_pairs(self, root_body: int) -> list[tuple[int, int]]:
        """Pairs of which exactly one geom lies in ``root_body``'s subtree."""
        hit = self._limb.get(root_body)
        if hit is None:
            sub = _subtree(self.model, root_body)
            body = self.model.geom_bodyid
            hit = [(a, b) for a, b in self.pairs
                   if (int(body[a]) in sub) != (int(body[b]) in sub)]
            self._limb[root_body] = hit
        return hit

    def closest(self, data: Any, pairs: list[tuple[int, int]]) -> Gap:
        """The smallest distance over ``pairs`` other than the neighbours
        (``_DISTMAX_M`` and no bodies when all are farther apart)."""
        best = Gap(_DISTMAX_M, -1, -1)
        fromto = np.zeros(6)
        body = self.model.geom_bodyid
        for a, b in pairs:
            if (a, b) in self.neighbours:
                continue
            d = float(mujoco.mj_geomDistance(self.model, data, a, b, _DISTMAX_M, fromto))
            if d < best.distance_m:
                best = Gap(d, int(body[a]), int(body[b]))
        return best

    def penalty(self, data: Any, pairs: list[tuple[int, int]]) -> float:
        """The clearance penalty summed over the pairs closer than :data:`CLEARANCE_M`."""
        fromto = np.zeros(6)
        total = 0.0
        for a, b in pairs:
            d = float(mujoco.mj_geomDistance(self.model, data, a, b, _DISTMAX_M, fromto))
            nb = self.neighbour_gap_m.get((a, b))
            if nb is not None:  # a neighbour keeps a part of its zero-pose gap only
                d += CLEARANCE_M - nb
            total += clearance_penalty(d)
        return total

    def clears(self, data: Any, pairs: list[tuple[int, int]]) -> bool:
        """``penalty(data, pairs) <= 0``: no pair within its clearance (each term is zero
        or positive), stopping at the first pair that is."""
        fromto = np.zeros(6)
        model = self.model
        distance = mujoco.mj_geomDistance
        adjusted, ga, gb, rsum_m = self._adjusted(pairs)
        # a pair whose bounding spheres are apart by more than the clearance (and a margin
        # far above the distance queries' error) is clear without a query
        xpos = data.geom_xpos
        gap_m = np.sqrt(np.square(xpos[ga] - xpos[gb]).sum(axis=1)) - rsum_m
        for k in np.flatnonzero(gap_m < CLEARANCE_M + _SPHERE_MARGIN_M).tolist():
            a, b, adjust_m = adjusted[k]
            d = float(distance(model, data, a, b, _DISTMAX_M, fromto))
            if adjust_m is not None:
                d += adjust_m
            if d < CLEARANCE_M and clearance_penalty(d) > 0.0:
                return False
        return True

    def _adjusted(self, pairs: list[tuple[int, int]]) -> _PairArrays:
        """The pairs with their neighbour's adjustment (``CLEARANCE_M`` less its gap), their
        geoms and bounding radii summed (infinite for a geom without a bounding sphere)."""
        key = id(pairs)
        hit = self._adjust.get(key)
        if hit is None or hit[0] is not pairs:
            out = []
            for a, b in pairs:
                nb = self.neighbour_gap_m.get((a, b))
                out.append((a, b, None if nb is None else CLEARANCE_M - nb))
            rb = np.asarray(self.model.geom_rbound, dtype=np.float64)
            ga = np.array([a for a, _ in pairs], dtype=np.intp)
            gb = np.array([b for _, b in pairs], dtype=np.intp)
            rsum = rb[ga] + rb[gb]
            rsum[(rb[ga] <= 0.0) | (rb[gb] <= 0.0)] = np.inf  # a plane, a height field
            hit = self._adjust[key] = (pairs, (out, ga, gb, rsum))
        return hit[1]


def clear_arm(body: ShapeBody, clear: Clearance, q: FloatArray, pelvis_pos: FloatArray,
              pelvis_rot: FloatArray, arm: ArmSpec, *, target: FloatArray | None,
              length_frac: float, angle_rad: float, vertical: bool) -> float:
    """Solve one arm into ``q`` with its limbs clear of the body: the arm's free angle
    (arm-out angle, or the elbow swivel with a target) moves off the wanted one by the least
    that clears it, weighing the clearance penalty against an angle penalty (Fig 5.4)
    around the wanted angle. Returns the chosen angle."""
    pairs = clear.limb_pairs(arm.upper_body)

    def place(a: float) -> float:
        res = solve_arm(body, arm, target=target, length_frac=length_frac, angle_rad=a,
                        vertical=vertical)
        for j, v in res.angles.items():
            q[j] = v
        if not pairs:
            return 0.0
        body.set_pose(q, pelvis_pos, pelvis_rot)
        return clear.penalty(body.data, pairs)

    pen = place(angle_rad)
    if pen <= 0.0:
        return angle_rad
    want = Penalty(angle_rad, _ARM_ANGLE_SIDE, _ARM_ANGLE_SIDE)
    best, best_obj = angle_rad, _CLEARANCE_WEIGHT * pen
    step = _ARM_ANGLE_STEP_RAD
    for k in range(1, _ARM_ANGLE_STEPS + 1):
        for a in (angle_rad + k * step, angle_rad - k * step):
            obj = want(a) + _CLEARANCE_WEIGHT * place(a)
            if obj < best_obj - 1e-12:
                best, best_obj = a, obj
    place(best)
    return best


class _Verdicts:
    """Whether an arm is clear in a pose (``Clearance.clears`` after ``set_pose``), each
    distinct pose queried once: a hold repeats its pose at every checked time."""

    def __init__(self, body: Any, clear: Clearance, pairs: list[tuple[int, int]]) -> None:
        self.body, self.clear, self.pairs = body, clear, pairs
        self._seen: dict[bytes, bool] = {}
        self._last: FloatArray | None = None  # the pose last asked for, when not set

    def clears(self, q: FloatArray) -> bool:
        key = q.tobytes()
        hit = self._seen.get(key)
        if hit is not None:
            self._last = q.copy()
            return hit
        self._last = None
        self.body.set_pose(q)
        hit = self._seen[key] = self.clear.clears(self.body.data, self.pairs)
        return hit

    def finish(self) -> None:
        """Leave the body in the pose last asked for, as if every query had set it."""
        if self._last is not None:
            self.body.set_pose(self._last)
            self._last = None


def clear_plan_poses(brep: Any, body: Any, clear: Clearance, *,
                     step_rad: float = math.radians(2.0), steps: int = 30) -> list[str]:
    """The plan filter for the poses the solver does not shape (an action's own joint
    values over the character's posture): at the end of every arm move and every
    :data:`CHECK_STEP_S` the whole plan's pose is checked; an arm closer to the body than
    :data:`CLEARANCE_M` gets one shoulder joint (roll, the arm-out angle, else pitch) moved
    by the least multiple of ``step_rad`` that clears it, within the joint's limits, on the
    element that holds or moves there (its change scaled by the move's progress). Returns
    one warning per moved element (``body``: a ShapeBody)."""
    sk = brep.skeleton
    names = list(sk.dof_names)
    warnings: list[str] = []
    for side, arm in sorted(body.arms.items()):
        pairs = clear.limb_pairs(arm.upper_body)
        if not pairs:
            continue
        arm_tracks = [names[j] for j in (*arm.shoulder, arm.elbow)]
        ends = {e.start_s + e.duration_s for n in arm_tracks for e in brep.tracks[n]}
        grid = np.arange(0.0, brep.duration_s, CHECK_STEP_S)
        times = np.array(sorted(ends | {float(x) for x in grid})) + 1e-6
        rows = brep.sample(times)
        cols = [rows.tracks.index(n) for n in names]
        values = rows.value[:, cols]  # the plan's poses, a row per checked time
        columns = TrackColumns(brep, times)
        verdicts = _Verdicts(body, clear, pairs)
        stuck: list[float] = []
        moved: dict[int, tuple[Any, int, float]] = {}
        for i, t in enumerate(times):
            q = np.array(values[i])
            if verdicts.clears(q):
                continue
            best: tuple[float, int, Any, float] | None = None
            for joint in (*arm.shoulder[1:2], arm.shoulder[0]):
                track = names[int(joint)]
                held = [e for e in brep.tracks[track] if e.start_s <= t + 1e-9]
                if not held or held[-1].value is None:
                    continue
                e = held[-1]
                if best is not None and step_rad >= best[0]:
                    continue  # its search would stop at its first step: nothing nearer
                lo, hi = sk.limits(track)
                trial = q.copy()
                # how much of a change of the element's value shows at t (1 after its move)
                u = (t - e.start_s) / e.duration_s if e.duration_s > 0 else 1.0
                frac = 1.0 if u >= 1.0 else float(e.curve.progress(np.array([max(u, 0.0)]))[0])
                if frac < 0.05:
                    continue
                for k in range(1, steps + 1):
                    if best is not None and k * step_rad >= best[0]:
                        break
                    hit = None
                    for v in (e.value + k * step_rad, e.value - k * step_rad):
                        if lo <= v <= hi:
                            trial[int(joint)] = q[int(joint)] + frac * (v - e.value)
                            if verdicts.clears(trial):
                                hit = v
                                break
                    if hit is not None:
                        best = (k * step_rad, int(joint), e, hit)
                        break
            if best is None:
                stuck.append(float(t))
                continue
            _, joint, e, found = best
            old = e.value
            e.value = found
            brep.touched()
            moved.setdefault(id(e), (e, joint, old))
            # only the element's track changed: its column again (else the plan sampled)
            column = columns.values(names[joint])
            if column is None:
                values = brep.sample(times).value[:, cols]
            else:
                values[:, joint] = column
        verdicts.finish()
        for e, joint, old in moved.values():
            e.note("value", Provenance("Clearance", "planner", str(e.label),
                                       f"{old:.4f} -> {e.value:.4f}: the arm clear of the body"))
            warnings.append(f"{e.label}: {names[joint]} {old:.3f} -> {e.value:.3f} rad so the "
                            f"{'left' if side == 'l' else 'right'} arm keeps "
                            f"{CLEARANCE_M * 1000:.0f} mm from the body")
        if stuck:
            warnings.append(f"the {'left' if side == 'l' else 'right'} arm comes within "
                            f"{CLEARANCE_M * 1000:.0f} mm of the body at {len(stuck)} checked "
                            f"times from {stuck[0]:.2f} s to {stuck[-1]:.2f} s, where no "
                            "shoulder angle within 60 degrees clears it")
    return warnings


__all__ = ["CLEARANCE_M", "CLEARANCE_SIDE", "Clearance", "Gap", "clear_arm", "clear_plan_poses",
           "clearance_penalty", "collision_pairs"]
