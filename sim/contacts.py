"""Contacts and support polygons of a rehearsal (thesis 7.7's ground, 5.3's support).

Every contact of every frame as one :class:`ContactLog` (self-contacts, floor support with
normal forces in dynamic mode), the support polygon as a convex hull (cached while the
points do not move), and the planted soles' polygon of the kinematic simulator.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray, IndexArray
from aer_robot.sim.feet import chain_dofs
from aer_robot.sim.sim_model import SimModel

#: a contact closer than this counts as touching (support polygon, feet in contact), m
CONTACT_DIST_M: Final = 1e-3


def convex_hull_2d(points: FloatArray) -> FloatArray:
    """Convex hull of 2-D points (Andrew's monotone chain), counter-clockwise, (k, 2)."""
    pts = np.unique(np.round(np.asarray(points, dtype=np.float64).reshape(-1, 2), 9), axis=0)
    if len(pts) <= 2:
        return pts

    def cross(o: FloatArray, a: FloatArray, b: FloatArray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[FloatArray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[FloatArray] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


@dataclass(frozen=True)
class ContactLog:
    """Every contact at every frame, one row each: ``frame`` index, the two geoms and their
    bodies, position (m, world), penetration ``dist`` (m, negative inside), normal force (N;
    NaN in kinematic mode), ``self_contact`` (both geoms on the robot), ``support`` (a robot
    geom on the floor within 1 mm)."""

    frame: IndexArray
    geom: IndexArray
    body: IndexArray
    pos_m: FloatArray
    dist_m: FloatArray
    normal_force_n: FloatArray
    self_contact: NDArray[np.bool_]
    support: NDArray[np.bool_]

    @staticmethod
    def empty() -> ContactLog:
        return ContactLog(np.zeros(0, np.intp), np.zeros((0, 2), np.intp),
                          np.zeros((0, 2), np.intp), np.zeros((0, 3)), np.zeros(0), np.zeros(0),
                          np.zeros(0, bool), np.zeros(0, bool))

    @staticmethod
    def concat(parts: Sequence[ContactLog]) -> ContactLog:
        if not parts:
            return ContactLog.empty()
        return ContactLog(*(np.concatenate([getattr(p, f) for p in parts])
                            for f in ContactLog.__dataclass_fields__))


RawContacts = tuple[int, FloatArray, FloatArray, FloatArray, FloatArray]


def raw_contacts(m: Any, d: Any, frame: int, *, forces: bool,
                 elliptic: bool | None = None) -> RawContacts | None:
    """(frame, geom pairs, dist, pos, normal force) of the contacts in ``d``, copied;
    ``elliptic``: whether ``m``'s friction cones are elliptic (None: read from ``m``)."""
    ncon = int(d.ncon)
    if ncon == 0:
        return None
    c = d.contact
    # (the contact list's arrays have ncon rows; np.array copies them)
    geom = np.array(c.geom)
    dist = np.array(c.dist)
    pos = np.array(c.pos)
    if elliptic is None:
        elliptic = int(m.opt.cone) == int(mujoco.mjtCone.mjCONE_ELLIPTIC)
    if not forces:
        normal = np.full(ncon, np.nan)
    elif elliptic:
        # elliptic cones: a contact's first constraint row is its normal force
        adr = c.efc_address
        normal = d.efc_force.take(adr) if adr.min() >= 0 else np.where(
            adr >= 0, d.efc_force.take(np.maximum(adr, 0)), 0.0)
    else:
        normal = np.zeros(ncon)
        f6 = np.zeros(6)
        for i in range(ncon):
            mujoco.mj_contactForce(m, d, i, f6)
            normal[i] = f6[0]
    return frame, geom, dist, pos, normal


def contact_log(m: Any, is_floor: NDArray[np.bool_], raw: Sequence[RawContacts]
                 ) -> ContactLog:
    if not raw:
        return ContactLog.empty()
    frame = np.concatenate([np.full(r[2].size, r[0], dtype=np.intp) for r in raw])
    geom = np.concatenate([r[1] for r in raw]).astype(np.intp).reshape(-1, 2)
    dist = np.concatenate([r[2] for r in raw])
    pos = np.concatenate([r[3] for r in raw]).reshape(-1, 3)
    normal = np.concatenate([r[4] for r in raw])
    body = np.asarray(m.geom_bodyid[geom], dtype=np.intp)
    robot = body != 0
    return ContactLog(
        frame=frame, geom=geom, body=body, pos_m=pos, dist_m=dist, normal_force_n=normal,
        self_contact=robot.all(axis=1),
        support=is_floor[geom].any(axis=1) & robot.any(axis=1) & (dist <= CONTACT_DIST_M),
    )


def _foot_support_geoms(sim: SimModel) -> tuple[IndexArray, IndexArray]:
    """Collidable box geoms of the foot bodies and the foot each belongs to."""
    m = sim.model
    geoms, owner = [], []
    for k, b in enumerate(sim.foot_bodies):
        for g in range(m.ngeom):
            if (m.geom_bodyid[g] == b and (m.geom_contype[g] or m.geom_conaffinity[g])
                    and m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX):
                geoms.append(g)
                owner.append(k)
    return np.array(geoms, dtype=np.intp), np.array(owner, dtype=np.intp)


_CORNERS: Final = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)],
                           dtype=np.float64)


class HullCache:
    """Convex hulls of support points, reused while the (rounded) points do not change."""

    def __init__(self, resolution_m: float = 5e-4) -> None:
        self.res = resolution_m
        self.key: bytes | None = None
        self.hull = np.zeros((0, 2))

    def __call__(self, points_xy: FloatArray) -> FloatArray:
        if len(points_xy) == 0:
            return np.zeros((0, 2))
        return self.of_rounded(self.rounded(points_xy))

    def rounded(self, points_xy: FloatArray) -> NDArray[np.int64]:
        """Points in units of the resolution, rounded (elementwise: a run's at once)."""
        return np.round(points_xy / self.res).astype(np.int64)

    def of_rounded(self, rounded: NDArray[np.int64]) -> FloatArray:
        """The hull of points given by :meth:`rounded` (non-empty, C-contiguous)."""
        key = rounded.tobytes()
        if key != self.key:
            self.key = key
            self.hull = convex_hull_2d(np.asarray(rounded * self.res, dtype=np.float64))
        return self.hull


def planted_support(sim: SimModel, qpos: FloatArray, stance: NDArray[np.bool_], d: Any
                     ) -> tuple[FloatArray, ...]:
    """Support polygons of planted feet: the bottom corners of the stance soles (box geoms of
    the foot bodies), recomputed only where the placement changes."""
    m = sim.model
    n = qpos.shape[0]
    sole, owner = _foot_support_geoms(sim)
    if sole.size == 0:
        return tuple(np.zeros((0, 2)) for _ in range(n))
    half = m.geom_size[sole][:, None, :] * _CORNERS[None, :, :]
    adr = np.asarray(sim.robot.qpos_adr)[chain_dofs(sim)]
    if sim.robot.floating_base:
        root = int(m.jnt_qposadr[sim.robot.root_joint_id])
        adr = np.concatenate((np.arange(root, root + 7), adr))
    feet_q = qpos[:, adr]
    changed = np.ones(n, dtype=bool)
    if n > 1:
        changed[1:] = (np.any(feet_q[1:] != feet_q[:-1], axis=1)
                       | np.any(stance[1:] != stance[:-1], axis=1))
    hulls = HullCache()
    out: list[FloatArray] = []
    hull = np.zeros((0, 2))
    for i in range(n):
        if changed[i]:
            d.qpos[:] = qpos[i]
            mujoco.mj_kinematics(m, d)
            mats = np.asarray(d.geom_xmat[sole]).reshape(-1, 3, 3)
            corners = np.einsum("gij,gcj->gci", mats, half) + np.asarray(d.geom_xpos[sole])[:, None]
            pts = corners[stance[i][owner]].reshape(-1, 3)
            if len(pts):
                pts = pts[pts[:, 2] <= pts[:, 2].min() + CONTACT_DIST_M]
            hull = hulls(pts[:, :2])
        out.append(hull)
    return tuple(out)


__all__ = [
    "CONTACT_DIST_M", "ContactLog", "HullCache", "RawContacts", "contact_log", "convex_hull_2d",
    "planted_support", "raw_contacts",
]
