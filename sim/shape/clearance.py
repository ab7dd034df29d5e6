"""Limbs clear of the body: a clearance penalty beside the shape penalties (thesis 5.4.4).

The thesis's character is a graphical body that may pass through itself; a robot may not.
The shape solver therefore measures, with MuJoCo's distance queries (``mj_geomDistance``),
how close each arm's geoms come to the rest of the robot's collision geometry (exactly the
geom pairs MuJoCo would collide: contype/conaffinity, parent filtering, excluded pairs),
and adds a one-sided penalty that is zero at or beyond :data:`CLEARANCE_M` and rises along
a Fig 5.4 side (basin, then a steep side) as the gap closes. The analytic arm solve then
trades the arm's free angle (the arm-out angle of a hanging arm, the elbow swivel of a
reaching one) against it: the arm moves off the body by the least angle that clears it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from sim.shape.penalty import Side

IntArray = NDArray[np.intp]

#: the gap, m, a limb keeps from the rest of the body in a solved pose (room for the
#: dynamic rehearsal's lag and sway around the plan)
CLEARANCE_M: Final = 0.025
#: the clearance penalty's side: flat within 5 mm of the wanted gap, then steep
CLEARANCE_SIDE: Final = Side(basin=0.005, basin_height=0.05, side=0.02, side_height=4.0)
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


class Clearance:
    """The collision pairs of one model that involve a limb (a body subtree), and the
    closest of them in the pose held by a ``MjData`` (after ``mj_kinematics``)."""

    def __init__(self, model: Any) -> None:
        self.model = model
        self.pairs = collision_pairs(model)
        self._limb: dict[int, list[tuple[int, int]]] = {}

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
        """The smallest distance over ``pairs`` (``_DISTMAX_M`` and no bodies when all are
        farther apart)."""
        best = Gap(_DISTMAX_M, -1, -1)
        fromto = np.zeros(6)
        body = self.model.geom_bodyid
        for a, b in pairs:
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
            total += clearance_penalty(d)
        return total


__all__ = ["CLEARANCE_M", "CLEARANCE_SIDE", "Clearance", "Gap", "clearance_penalty",
           "collision_pairs"]
