"""Finding the thesis skeleton in a user's robot model (thesis 1.6.2, 5.2, 7.2).

:func:`analyse` decides from the kinematic chain, the axes and the names which model joint
plays which role, with the sign and zero that turn its angle into the project's (``role
angle = sign * (model angle - zero)``; x forward, y left, z up; zero upright, arms hanging),
so T-pose or mirrored models need no editing. Steps: floating base, limbs, body frame, zero
offsets per limb, each joint's role; each decision carries a confidence in [0, 1].
docs/robots.md, "sim/robot_import/analyse.py".
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.errors import InputError, SourceLocation
from aer_robot.sim.robot_import.roles import roles
from aer_robot.sim.robot_import.source import LoadedSpec, open_model

QUARTERS: Final = (0.0, math.pi / 2, -math.pi / 2, math.pi)
AXIS_WORD: Final = {0: "roll", 1: "pitch", 2: "yaw"}
#: the most proximal joints of a limb that the zero search turns (4**n poses)
SEARCH_JOINTS: Final = 4


@dataclass
class JointDecision:
    """What the importer decided for one model joint."""

    model_joint: str
    role: str | None
    limb: str
    sign: int = 1
    zero_rad: float = 0.0
    confidence: float = 1.0
    lower_rad: float | None = None
    upper_rad: float | None = None
    limit_source: str = "model"
    note: str = ""
    model_order: int = 0
    #: the model's range is taken mirrored (its axis and range disagree: see _assign)
    mirror_range: bool = False


@dataclass
class SiteDecision:
    name: str
    body: str
    pos: FloatArray
    quat: FloatArray
    found: bool
    sole_half_m: FloatArray | None = None


@dataclass
class Analysis:
    """The importer's decisions about one model."""

    path: Path
    loaded: LoadedSpec
    floating_base: bool
    add_free_joint: bool
    root_body: str
    root_quat: FloatArray
    root_pos: FloatArray
    joints: list[JointDecision]
    sites: list[SiteDecision]
    frame_confidence: float
    warnings: list[str] = field(default_factory=list)

    @property
    def roles_found(self) -> set[str]:
        return {j.role for j in self.joints if j.role}


def _tokens(name: str) -> list[str]:
    spaced = re.sub(r"([a-z])([A-Z])", r"\1_\2", name)
    return [t for t in re.split(r"[^A-Za-z0-9]+", spaced.lower()) if t]


def name_side(name: str) -> str:
    """'l', 'r' or '' from a joint or body name."""
    toks = _tokens(name)
    for t in toks:
        if t in ("l", "left", "lft") or (t.startswith("left")):
            return "l"
        if t in ("r", "right", "rgt") or (t.startswith("right")):
            return "r"
    low = name.lower()
    if low.startswith(("l", )) and len(name) > 1 and name[1].isupper():
        return "l"
    if low.startswith(("r", )) and len(name) > 1 and name[1].isupper():
        return "r"
    return ""


def _quat_from_mat(mat: FloatArray) -> FloatArray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat, dtype=np.float64).reshape(9))
    return q


def _mul_quat(a: FloatArray, b: FloatArray) -> FloatArray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return out


class _Kin:
    """The compiled model and its kinematics at a given model pose."""

    def __init__(self, model: Any) -> None:
        self.m = model
        self.d = mujoco.MjData(model)
        self.hinges = [j for j in range(model.njnt)
                       if int(model.jnt_type[j]) == int(mujoco.mjtJoint.mjJNT_HINGE)]

    def pose(self, offsets: dict[int, float]) -> None:
        self.d.qpos[:] = self.m.qpos0
        for j, a in offsets.items():
            self.d.qpos[self.m.jnt_qposadr[j]] = self.m.qpos0[self.m.jnt_qposadr[j]] + a
        mujoco.mj_kinematics(self.m, self.d)

    def anchor(self, j: int) -> FloatArray:
        return np.array(self.d.xanchor[j])

    def axis(self, j: int) -> FloatArray:
        return np.array(self.d.xaxis[j])

    def body_end(self, b: int) -> FloatArray:
        """The far end of a body: its origin mirrored through its centre of mass."""
        return np.array(2 * self.d.xipos[b] - self.d.xpos[b])


def _joint_parent(m: Any, hinges: list[int]) -> dict[int, int]:
    """Each hinge's nearest ancestor hinge (-1 at the root)."""
    body_joints: dict[int, list[int]] = {}
    for j in hinges:
        body_joints.setdefault(int(m.jnt_bodyid[j]), []).append(j)
    out: dict[int, int] = {}
    for j in hinges:
        b = int(m.jnt_bodyid[j])
        same = [k for k in body_joints[b] if k < j]
        if same:
            out[j] = same[-1]
            continue
        p, parent = int(m.body_parentid[b]), -1
        while p > 0:
            if p in body_joints:
                parent = body_joints[p][-1]
                break
            p = int(m.body_parentid[p])
        out[j] = parent
    return out


def analyse(path: Path, *, servo_limits: dict[str, tuple[float, float]] | None = None
            ) -> Analysis:
    """Decide the roles, signs, zeros, limits and sites of the robot model at ``path``."""
    loaded = open_model(path)
    spec = loaded.spec
    warnings = list(loaded.warnings)
    free = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    root_spec = spec.worldbody.first_body()
    if root_spec is None:
        raise InputError(SourceLocation(str(path)), "a model without bodies",
                         "a robot model with a body tree")
    for j in spec.joints:
        if j.type not in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_HINGE):
            raise InputError(SourceLocation(str(path)),
                             f"joint {j.name!r} of type {j.type.name}",
                             "hinge joints (one per servo) and at most one free joint")
    for a in list(spec.actuators):
        spec.delete(a)
    for s in list(spec.sensors):
        spec.delete(s)
    for k in list(spec.keys):
        spec.delete(k)
    temp_free = False
    if free:
        root_spec = free[0].parent
    elif not list(root_spec.joints):
        # a URDF's root link: free while analysed (a fixed root would be fused into the world)
        root_spec.add_freejoint()
        temp_free = True
    try:
        model = spec.compile()
    except ValueError as exc:
        raise InputError(SourceLocation(str(path)), f"a model MuJoCo does not compile ({exc})",
                         "a model that compiles") from None
    kin = _Kin(model)
    m = model
    hinges = kin.hinges
    if not hinges:
        raise InputError(SourceLocation(str(path)), "a model without hinge joints",
                         "a robot with one hinge joint per servo")
    names = {j: m.joint(j).name or f"joint{j}" for j in hinges}
    parent = _joint_parent(m, hinges)
    children: dict[int, list[int]] = {j: [] for j in hinges}
    for j, p in parent.items():
        if p >= 0:
            children[p].append(j)
    leaves = [j for j in hinges if not children[j]]
    kin.pose({})
    root_body = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, root_spec.name)) \
        if root_spec.name else 1

    def deepest_body(j: int) -> int:
        b = int(m.jnt_bodyid[j])
        while True:
            kids = [c for c in range(m.nbody) if int(m.body_parentid[c]) == b and c != b]
            if not kids:
                return b
            b = kids[0]

    ends = {j: kin.body_end(deepest_body(j)) for j in leaves}
    # the body frame: up from the feet to the head
    up = np.array([0.0, 0.0, 1.0])
    by_height = sorted(leaves, key=lambda j: float(ends[j] @ up))
    feet = by_height[:2] if len(leaves) >= 4 else []
    if feet and float(max(ends[f][2] for f in feet)) > float(kin.d.xpos[root_body][2]):
        feet = []   # nothing hangs below the root: no legs
    rest = [j for j in leaves if j not in feet]
    head = max(rest, key=lambda j: float(ends[j] @ up)) if rest else None

    side_of: dict[int, str] = {j: name_side(names[j]) or name_side(
        m.body(int(m.jnt_bodyid[j])).name) for j in hinges}
    # left: from the right limbs to the left ones (names), else the model's +y
    lefts = [kin.anchor(j) for j in hinges if side_of[j] == "l"]
    rights = [kin.anchor(j) for j in hinges if side_of[j] == "r"]
    frame_conf = 0.5
    if lefts and rights:
        left = np.mean(lefts, axis=0) - np.mean(rights, axis=0)
        left -= (left @ up) * up
        if np.linalg.norm(left) > 1e-6:
            left /= np.linalg.norm(left)
            frame_conf = 1.0
        else:
            left = np.array([0.0, 1.0, 0.0])
    else:
        left = np.array([0.0, 1.0, 0.0])
        warnings.append(f"{path}: no joint names say left or right: the model's +y is taken "
                        "as the robot's left")
    fwd = np.cross(left, up)
    rot = np.column_stack([fwd, left, up])   # project axes in model world coordinates

    def proj(v: FloatArray) -> FloatArray:
        return np.asarray(rot.T @ v)

    # limbs: the chain ends below each joint
    def end_class(leaf: int) -> str:
        if leaf in feet:
            return ("l" if proj(ends[leaf] - kin.d.xpos[root_body])[1] > 0 else "r") + "_leg" \
                if not side_of[leaf] else f"{side_of[leaf]}_leg"
        if leaf == head:
            return "head"
        s = side_of[leaf] or ("l" if proj(ends[leaf] - kin.d.xpos[root_body])[1] > 0 else "r")
        return f"{s}_arm"

    leaf_class = {j: end_class(j) for j in leaves}
    if feet and leaf_class[feet[0]] == leaf_class[feet[1]]:
        a, b = feet
        la = proj(ends[a])[1] > proj(ends[b])[1]
        leaf_class[a], leaf_class[b] = ("l_leg", "r_leg") if la else ("r_leg", "l_leg")

    def below(j: int) -> set[str]:
        out: set[str] = set()
        stack = [j]
        while stack:
            k = stack.pop()
            if not children[k]:
                out.add(leaf_class[k])
            stack += children[k]
        return out

    limb_of: dict[int, str] = {}
    for j in hinges:
        cls = below(j)
        limb_of[j] = next(iter(cls)) if len(cls) == 1 else "trunk"
    floating = (bool(free) and not temp_free) or len(feet) == 2
    add_free = floating and not (free and not temp_free)

    decisions: dict[int, JointDecision] = {
        j: JointDecision(model_joint=names[j], role=None, limb=limb_of[j], model_order=i)
        for i, j in enumerate(hinges)}
    offsets: dict[int, float] = {}
    # zero offsets: limbs that do not hang straight (a T-pose) are turned by quarter turns
    for limb in ("l_arm", "r_arm", "l_leg", "r_leg"):
        chain = [j for j in hinges if limb_of[j] == limb]
        if not chain:
            continue
        best = _zero_search(kin, chain, limb, proj, children)
        offsets.update({j: a for j, a in best.items() if a != 0.0})
    kin.pose(offsets)

    for limb in ("l_arm", "r_arm", "l_leg", "r_leg", "head", "trunk"):
        chain = [j for j in hinges if limb_of[j] == limb]
        _assign(kin, chain, limb, proj, decisions, offsets)
    # duplicates: keep the most confident
    seen: dict[str, JointDecision] = {}
    for d in decisions.values():
        if d.role is None:
            continue
        other = seen.get(d.role)
        if other is not None:
            loser = d if d.confidence <= other.confidence else other
            warnings.append(f"{path}: joints {other.model_joint!r} and {d.model_joint!r} both "
                            f"look like {d.role}; {loser.model_joint!r} is left without a role")
            loser.note = f"also looked like {loser.role}"
            loser.role = None
            if loser is other:
                seen[d.role] = d
        else:
            seen[d.role] = d
    _limits(m, decisions, servo_limits or {})
    root_quat, root_pos, sites = _sites(kin, m, spec, decisions, hinges, limb_of, feet, head,
                                        rot, root_body, leaf_class, deepest_body)
    return Analysis(path=Path(path), loaded=loaded, floating_base=floating,
                    add_free_joint=add_free, root_body=m.body(root_body).name,
                    root_quat=root_quat, root_pos=root_pos,
                    joints=[decisions[j] for j in hinges], sites=sites,
                    frame_confidence=frame_conf, warnings=warnings)


def _limb_points(kin: _Kin, chain: list[int], children: dict[int, list[int]]) -> FloatArray:
    pts = [kin.anchor(j) for j in chain]
    last = chain[-1]
    pts.append(kin.body_end(int(kin.m.jnt_bodyid[last])))
    return np.array(pts)


def _mid_joint(kin: _Kin, chain: list[int], proj: Any) -> int | None:
    """The elbow or knee: the first non-twist joint a quarter of the limb's length or more
    from its first joint."""
    pts = np.array([kin.anchor(j) for j in chain])
    end = kin.body_end(int(kin.m.jnt_bodyid[chain[-1]]))
    length = float(np.linalg.norm(end - pts[0]))
    if length < 1e-6:
        return None
    seg = (end - pts[0]) / length
    for j, p in zip(chain, pts, strict=True):
        twist = abs(float(kin.axis(j) @ seg))
        if float(np.linalg.norm(p - pts[0])) >= 0.25 * length and twist < 0.7:
            return j
    return None


def _flex_side(m: Any, j: int) -> float:
    """+1 or -1: the side of zero where the model's range is larger (0 if no range)."""
    if not m.jnt_limited[j]:
        return 0.0
    lo, hi = (float(x) - float(m.qpos0[m.jnt_qposadr[j]]) for x in m.jnt_range[j])
    return 1.0 if hi > -lo else -1.0


def _limb_score(kin: _Kin, chain: list[int], limb: str, proj: Any,
                offsets: dict[int, float]) -> float:
    kin.pose(offsets)
    pts = np.array([proj(p) for p in [kin.anchor(j) for j in chain]])
    end = proj(kin.body_end(int(kin.m.jnt_bodyid[chain[-1]])))
    down = np.array([0.0, 0.0, -1.0])
    seg = end - pts[0]
    score = 0.0
    if np.linalg.norm(seg) > 1e-6:
        score += 2.0 * float(seg / np.linalg.norm(seg) @ down)
    axes = [proj(kin.axis(j)) for j in chain]
    score += float(np.mean([np.max(np.abs(a)) for a in axes]))
    mid = _mid_joint(kin, chain, proj)
    if mid is not None:
        k = chain.index(mid)
        upper = pts[k] - pts[0]
        if np.linalg.norm(upper) > 1e-6:
            score += float(upper / np.linalg.norm(upper) @ down)
        side = _flex_side(kin.m, mid)
        if side != 0.0:
            # bending the elbow moves the hand forward, bending the knee the foot backward
            before = end.copy()
            kin.pose({**offsets, mid: offsets.get(mid, 0.0) + 0.3 * side})
            after = proj(kin.body_end(int(kin.m.jnt_bodyid[chain[-1]])))
            moved = float((after - before)[0])
            want = 1.0 if limb.endswith("arm") else -1.0
            score += 0.5 * float(np.sign(moved * want))
            kin.pose(offsets)
    return score - 0.05 * sum(1 for a in offsets.values() if a != 0.0)


def _zero_search(kin: _Kin, chain: list[int], limb: str, proj: Any,
                 children: dict[int, list[int]]) -> dict[int, float]:
    base = _limb_score(kin, chain, limb, proj, {})
    kin.pose({})
    pts = [proj(kin.anchor(j)) for j in chain]
    end = proj(kin.body_end(int(kin.m.jnt_bodyid[chain[-1]])))
    seg = end - pts[0]
    hanging = float(np.linalg.norm(seg)) > 1e-6 and float(seg[2] / np.linalg.norm(seg)) < -0.95
    aligned = all(_axis_class(proj(kin.axis(j)))[2] > 0.9 for j in chain)
    if hanging and aligned:
        return {}
    turn = chain[:SEARCH_JOINTS]
    mid = _mid_joint(kin, chain, proj)
    if mid is not None and mid not in turn:
        turn.append(mid)
    best, best_offsets = base, {}
    for combo in itertools.product(QUARTERS, repeat=len(turn)):
        offs = {j: a for j, a in zip(turn, combo, strict=True) if a != 0.0}
        if not offs:
            continue
        s = _limb_score(kin, chain, limb, proj, offs)
        if s > best + 1e-9:
            best, best_offsets = s, offs
    return best_offsets if best > base + 0.1 else {}


def _axis_class(a: FloatArray) -> tuple[int, int, float]:
    """(0 roll, 1 pitch, 2 yaw; sign; confidence) of a unit axis in the project frame."""
    k = int(np.argmax(np.abs(a)))
    return k, 1 if a[k] > 0 else -1, float(abs(a[k]))


def _assign(kin: _Kin, chain: list[int], limb: str, proj: Any,
            decisions: dict[int, JointDecision], offsets: dict[int, float]) -> None:
    if not chain:
        return
    table = roles()
    for j in chain:
        decisions[j].zero_rad = float(offsets.get(j, 0.0))
    if limb in ("head", "trunk"):
        per_axis: dict[int, list[int]] = {0: [], 1: [], 2: []}
        for j in chain:
            k, s, c = _axis_class(proj(kin.axis(j)))
            per_axis[k].append(j)
            decisions[j].sign, decisions[j].confidence = s, c
        if limb == "head":
            names = {2: ["neck_yaw"], 1: ["head_pitch"] if len(per_axis[1]) == 1
                     else ["neck_pitch", "head_pitch"], 0: ["head_roll"]}
        else:
            names = {1: ["abdomen_pitch", "chest_pitch"], 0: ["abdomen_roll", "chest_roll"],
                     2: ["abdomen_yaw"]}
        for k, js in per_axis.items():
            for j, role in zip(js, names[k], strict=False):
                decisions[j].role = role
        return
    side = limb[0]
    arm = limb.endswith("arm")
    mid = _mid_joint(kin, chain, proj)
    seen_mid = False
    before: list[int] = []
    after: list[int] = []
    for j in chain:
        if j == mid:
            seen_mid = True
            continue
        (after if seen_mid else before).append(j)
    if mid is not None:
        a = proj(kin.axis(mid))
        k, s, c = _axis_class(a)
        d = decisions[mid]
        d.role = f"{side}_{'elbow' if arm else 'knee'}_pitch"
        if k == 0:   # a sideways elbow: bending inward is the negative direction
            d.sign = s if side == "l" else -s
            d.note = "sideways elbow (axis along x)"
            d.confidence = 0.6 * c
        else:
            d.sign, d.confidence = s, c
        side_range = _flex_side(kin.m, mid)
        want = -1.0 if arm else 1.0   # the role's flexion side: elbow negative, knee positive
        if side_range != 0.0 and side_range * d.sign != want:
            # the simulation bends the joint the way its axis says: the axis keeps the sign
            # (so the role's flexion is the model's, in MuJoCo as on the check's sheet) and
            # the range is mirrored onto the flexion side (Poppy's left knee: its range
            # would otherwise let it bend forward only)
            d.mirror_range = True
            d.confidence = min(d.confidence, 0.5)
            d.note = ("the model's axis and range disagree: the axis decides the sign, the "
                      "range is mirrored onto the flexion side; check the servo's limits")
    if arm:
        slot_before = {1: ["shoulder_pitch"], 0: ["shoulder_roll"], 2: ["shoulder_yaw"]}
        if sum(1 for j in before if _axis_class(proj(kin.axis(j)))[0] == 0) > 1:
            slot_before[0] = ["collar_roll", "shoulder_roll"]
        if sum(1 for j in before if _axis_class(proj(kin.axis(j)))[0] == 2) > 1:
            slot_before[2] = ["collar_yaw", "shoulder_yaw"]
        slot_after = {2: ["forearm_yaw"], 1: ["wrist_pitch"], 0: ["wrist_roll"]}
    else:
        slot_before = {2: ["hip_yaw"], 0: ["hip_roll"], 1: ["hip_pitch"]}
        slot_after = {1: ["ankle_pitch"], 0: ["ankle_roll"], 2: []}
    for group, slots in ((before, slot_before), (after, slot_after)):
        used: dict[int, int] = {}
        for j in group:
            k, s, c = _axis_class(proj(kin.axis(j)))
            n = used.get(k, 0)
            used[k] = n + 1
            d = decisions[j]
            d.sign, d.confidence = s, c
            if n < len(slots[k]):
                role = f"{side}_{slots[k][n]}"
                if role in table:
                    d.role = role
            else:
                d.note = f"a further {AXIS_WORD[k]} joint"


def _limits(m: Any, decisions: dict[int, JointDecision],
            servo_limits: dict[str, tuple[float, float]]) -> None:
    table = roles()
    for j, d in decisions.items():
        lo_hi: tuple[float, float] | None = None
        if m.jnt_limited[j]:
            q0 = float(m.qpos0[m.jnt_qposadr[j]])
            lo_hi = (float(m.jnt_range[j][0]) - q0, float(m.jnt_range[j][1]) - q0)
            d.limit_source = "model"
        elif d.model_joint in servo_limits:
            lo_hi = servo_limits[d.model_joint]
            d.limit_source = "servo"
        if lo_hi is not None:
            if d.mirror_range:
                lo_hi = (-lo_hi[1], -lo_hi[0])
            a, b = (d.sign * (x - d.zero_rad) for x in lo_hi)
            d.lower_rad, d.upper_rad = min(a, b), max(a, b)
        elif d.role is not None:
            d.lower_rad, d.upper_rad = table[d.role].lower_rad, table[d.role].upper_rad
            d.limit_source = "role default"
        else:
            d.lower_rad, d.upper_rad = -1.0, 1.0
            d.limit_source = "guess"
        if d.upper_rad - d.lower_rad < 1e-3:
            d.upper_rad = d.lower_rad + 1e-3


def _sites(kin: _Kin, m: Any, spec: Any, decisions: dict[int, JointDecision],
           hinges: list[int], limb_of: dict[int, str], feet: list[int], head: int | None,
           rot: FloatArray, root_body: int, leaf_class: dict[int, str], deepest_body: Any
           ) -> tuple[FloatArray, FloatArray, list[SiteDecision]]:
    d = kin.d
    world_quat = _quat_from_mat(rot)  # project frame in model-world coordinates

    def local(body: int, world_pos: FloatArray, world_rot: FloatArray
              ) -> tuple[FloatArray, FloatArray]:
        rb = np.array(d.xmat[body]).reshape(3, 3)
        return rb.T @ (world_pos - d.xpos[body]), _quat_from_mat(rb.T @ world_rot)

    existing = {m.site(i).name for i in range(m.nsite)}
    sites: list[SiteDecision] = []

    def add(name: str, body: int, world_pos: FloatArray, world_rot: FloatArray,
            sole: FloatArray | None = None) -> None:
        if name in existing:
            sid = m.site(name).id
            sites.append(SiteDecision(name, m.body(int(m.site_bodyid[sid])).name,
                                      np.array(m.site_pos[sid]), np.array(m.site_quat[sid]),
                                      True))
            return
        pos, quat = local(body, world_pos, world_rot)
        sites.append(SiteDecision(name, m.body(body).name, pos, quat, False, sole))

    sole_z = 0.0
    for leaf in feet:
        side = leaf_class[leaf][0]
        foot = deepest_body(leaf)
        chain_bodies = {int(m.jnt_bodyid[j]) for j in hinges if limb_of[j] == f"{side}_leg"}
        geoms = [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in chain_bodies | {foot}]
        boxes = [g for g in geoms if int(m.geom_bodyid[g]) == foot
                 and int(m.geom_type[g]) == int(mujoco.mjtGeom.mjGEOM_BOX)
                 and (m.geom_contype[g] or m.geom_conaffinity[g])]
        sole: FloatArray | None = None
        if boxes:
            low = min(boxes, key=lambda g: float(d.geom_xpos[g][2]))
            r = np.array(d.geom_xmat[low]).reshape(3, 3)
            ext = np.abs(r) @ np.array(m.geom_size[low])
            centre = np.array(d.geom_xpos[low]) - np.array([0.0, 0.0, ext[2]])
        else:
            ankle = max((j for j in hinges if limb_of[j] == f"{side}_leg"),
                        key=lambda j: -float(d.xanchor[j][2]))
            lows = [float(d.geom_xpos[g][2] - m.geom_rbound[g] * 0.5) for g in geoms] or [
                float(d.xanchor[ankle][2]) - 0.02]
            bottom = min(min(lows), float(d.xanchor[ankle][2]) - 0.01)
            centre = np.array(d.xanchor[ankle], dtype=float)
            centre[2] = bottom
            leg_len = float(np.linalg.norm(d.xpos[root_body] - centre))
            sole = np.array([0.12 * leg_len + 0.01, 0.06 * leg_len + 0.005, 0.004])
            centre = centre + rot @ np.array([0.03 * leg_len, 0.0, 0.0])
        sole_z = min(sole_z, float((rot.T @ centre)[2])) if sites else float(
            (rot.T @ centre)[2])
        add(f"{side}_foot", foot, centre, rot, sole)
    for limb in ("l_arm", "r_arm"):
        chain = [j for j in hinges if limb_of[j] == limb]
        if not chain:
            continue
        side = limb[0]
        last = int(m.jnt_bodyid[chain[-1]])
        hand = kin.body_end(last)
        palm = rot @ np.array([[1, 0, 0], [0, 0, -1 if side == "l" else 1],
                               [0, 1 if side == "l" else -1, 0]], dtype=float).T
        add(f"{side}_hand", last, hand, palm)
        first = next((j for j in chain if decisions[j].role and "shoulder" in
                      str(decisions[j].role)), chain[0])
        add(f"{side}_shoulder", int(m.jnt_bodyid[first]), kin.anchor(first), rot)
    if head is not None:
        hb = deepest_body(head)
        gaze = np.array(d.xipos[hb]) + rot @ np.array([0.04, 0.0, 0.0])
        add("head_gaze", hb, gaze, rot)
    add("torso", root_body, np.array(d.xipos[root_body]), rot)
    # the root turned so the robot stands in the project frame, feet on the floor
    root_model = m.body(root_body)
    q0 = np.array(root_model.quat)
    inv = np.zeros(4)
    mujoco.mju_negQuat(inv, world_quat)
    root_quat = _mul_quat(inv, q0)
    root_pos = rot.T @ np.array(root_model.pos)
    if feet:
        root_pos[2] += -sole_z + 0.001
    return root_quat, root_pos, sites


__all__ = ["Analysis", "JointDecision", "SiteDecision", "analyse", "name_side"]
