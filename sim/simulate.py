"""Kinematic and dynamic rehearsal of a plan on MuJoCo (thesis 6.2.8, 7.5, 7.7).

The thesis executes a BRep one time step at a time (Fig 7.3): reactive controllers adjust
it, the control signal generator turns it into per-DOF commands, and a simulator advances
the character. Its DANCE integration (7.7) has a kinematic simulator (DOF values set
directly), a dynamic one (SD/FAST with an antagonistic or PD actuator at every DOF), a plane
ground and a "sticky ground", and force actuators that shove the character. Here:

- :func:`rehearse` with ``mode="kinematic"``: joint angles from the plan, the floating base
  placed so the stance feet stay where they stood (:func:`plant_feet`), ``mj_kinematics`` and
  collision detection per frame for self-contacts and the support polygon.
- ``mode="dynamic"``: every DOF driven by the antagonistic actuator (eq 6.8) through three
  MuJoCo actuators per joint whose *controls* are the gains (module :mod:`sim.actuators`,
  docs/rehearsal.md explains the choice), integrated by ``implicitfast``; the servo's stall
  torque clamps the summed torque (``jnt_actfrcrange``); ``ground="floor"`` is the plain floor
  with friction, ``ground="sticky"`` welds each stance foot where it stands (7.7's
  StickyGround, a rehearsal shortcut, not physics); shoves from ``brep.meta["shoves"]`` push
  a named body or site through ``xfrc_applied``.

All commands are precomputed for the whole plan (:mod:`sim.control`); the physics loop
copies one control row per step and records the state. The loop only does Python work at
events: sampled external torques for the sampling method (6.2.7), frames, shoves, weld
toggles, and reactive controllers (``before_step(t, state)`` returning ControlParam
overrides, 7.5) when any are given.

Lower body: there is no balance controller yet (5.3 / 7.5.1 is another module's work).
Until it exists the legs of a floating-base robot hold their planned angles with the same
antagonistic control (the sampling method, 6.2.7), the stance joints' tension raised to at
least the whole body's gravity stiffness ``M g h_com`` (:func:`stance_tension_floor`: a
margin against the low-gain instability of 6.2.6 that does not rely on the sampled
estimate), and the ground is sticky by default. The balance
controller plugs in as a reactive controller that writes ControlParams for the lower-body
DOFs each step, with ``lower_body="plan"`` to switch the placeholder off.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Protocol

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.brep import BRep, ControlParam
from aer_robot.skeleton import find_robot_config
from sim.actuators import (
    Compensation,
    GainSpace,
    GravityLever,
    LowGainWarning,
    external_torque_inverse,
    gravity_lever_from,
    isoangle_gains,
    low_gain_scan,
)
from sim.control import (
    Commands,
    PlanSchedule,
    generate_commands,
    plan_schedule,
    resolve_compensation,
)
from sim.errors import SimError, bad_argument
from sim.models import RobotModel, apply_joint_limits, load_robot_model
from sim.servos import joint_servo_models, servo_spec
from sim.validation_store import robot_config_hash

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

MODES: Final = ("dynamic", "kinematic")
GROUNDS: Final = ("sticky", "floor")
ACTUATORS: Final = ("antagonistic", "pd")
SERVO_MODES: Final = ("position", "current")
LOWER_BODY: Final = ("hold", "plan")
FOOT_SITES: Final = ("l_foot", "r_foot")
#: a contact closer than this counts as touching (support polygon, feet in contact), m
CONTACT_DIST_M: Final = 1e-3
#: a foot whose sole is this much above the lowest stance foot is lifted (kinematic), m
LIFT_HEIGHT_M: Final = 5e-3


# ---------------------------------------------------------------------------------------
# The simulation model: the robot's MJCF with gains-as-controls actuators and sticky welds
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SimModel:
    """A robot's MuJoCo model rebuilt for rehearsal.

    Every joint gets three actuators (controls in ``ctrl`` order ``[u0 | -K | -kd]``, each
    block in DOF order): a unit-gain motor with control ``u0 = kL thL + kH thH`` (N.m), an
    affine-gain actuator with gain ``q`` and control ``-K`` (force ``-K q``), and one with
    gain ``qdot`` and control ``-kd`` (force ``-kd qdot``): tau = u0 - K q - kd qdot, eq 6.8
    in its PD form (6.23-6.28). The velocity term is integrated implicitly by
    ``implicitfast``. The joints' ``actuatorfrcrange`` (the servo stall torque) clamps the sum.
    For each foot site (``l_foot``, ``r_foot``) a weld to a site on a mocap body (its pose is
    run-time state), inactive until the
    sticky ground switches it on. ``servo_mode="current"`` removes the back-EMF share from the
    joint damping (docs/robots.md: the model's damping is for position/PWM mode).
    """

    robot: RobotModel
    model: Any
    servo_mode: str
    act_bias: IntArray
    act_stiffness: IntArray
    act_damping: IntArray
    foot_sites: IntArray
    foot_bodies: IntArray
    sticky_eq: IntArray
    sticky_sites: IntArray
    floor_geoms: IntArray
    geom_is_floor: NDArray[np.bool_]
    root_body: int
    stall_torque_nm: FloatArray
    servo_models: tuple[str | None, ...]
    robot_hash: str

    @property
    def n_dofs(self) -> int:
        return self.robot.n_joints

    @property
    def floating_base(self) -> bool:
        return self.robot.floating_base

    @property
    def has_feet(self) -> bool:
        return self.foot_sites.size > 0

    def copy(self) -> SimModel:
        """A copy with its own MjModel (runs edit weld anchors and the floor flags)."""
        return SimModel(**{**self.__dict__, "model": _copy_model(self.model)})


def _copy_model(model: Any) -> Any:
    return copy.copy(model)


_CACHE: dict[tuple[str, str], tuple[tuple[float, float], SimModel]] = {}


def build_sim_model(robot: str | Path | RobotModel, *, servo_mode: str = "position") -> SimModel:
    """The rehearsal model of a robot (a shipped name, a TOML path or a loaded RobotModel).

    Named robots are compiled once per process (rebuilt when the TOML or MJCF changes) and
    copied per call.
    """
    if servo_mode not in SERVO_MODES:
        raise bad_argument("servo_mode", servo_mode, f"one of {SERVO_MODES}")
    if isinstance(robot, RobotModel):
        return _build(robot, servo_mode)
    config = find_robot_config(str(robot)).resolve()
    key = (str(config), servo_mode)
    hit = _CACHE.get(key)
    if hit is not None:
        stamps, sim = hit
        if stamps == (config.stat().st_mtime, sim.robot.mjcf_path.stat().st_mtime):
            return sim.copy()
    sim = _build(load_robot_model(config), servo_mode)
    _CACHE[key] = ((config.stat().st_mtime, sim.robot.mjcf_path.stat().st_mtime), sim)
    return sim.copy()


def _build(rm: RobotModel, servo_mode: str) -> SimModel:
    spec = mujoco.MjSpec.from_file(str(rm.mjcf_path))
    for act in list(spec.actuators):
        spec.delete(act)
    names = rm.joint_names
    off = mujoco.mjtLimited.mjLIMITED_FALSE
    joint = mujoco.mjtTrn.mjTRN_JOINT
    for suffix, gaintype, gain in (
        ("u0", mujoco.mjtGain.mjGAIN_FIXED, [1.0]),
        ("K", mujoco.mjtGain.mjGAIN_AFFINE, [0.0, 1.0]),
        ("kd", mujoco.mjtGain.mjGAIN_AFFINE, [0.0, 0.0, 1.0]),
    ):
        for n in names:
            spec.add_actuator(name=f"{n}:{suffix}", target=n, trntype=joint, gaintype=gaintype,
                              gainprm=gain + [0.0] * (10 - len(gain)), ctrllimited=off,
                              forcelimited=off)
    present_feet = [f for f in FOOT_SITES if any(s.name == f for s in spec.sites)]
    for foot in present_feet:
        # the anchor is a mocap body: its pose is state (d.mocap_pos/quat), set at run time
        anchor = spec.worldbody.add_body(name=f"sticky:{foot}", mocap=True)
        anchor.add_site(name=f"sticky:{foot}", group=5)
        spec.add_equality(name=f"sticky:{foot}", type=mujoco.mjtEq.mjEQ_WELD,
                          objtype=mujoco.mjtObj.mjOBJ_SITE, name1=foot, name2=f"sticky:{foot}",
                          active=False)
    try:
        model = spec.compile()
    except ValueError as exc:
        raise SimError(f"{rm.mjcf_path}: rehearsal model does not compile ({exc})") from None
    ids = np.array([model.joint(n).id for n in names], dtype=np.intp)
    if not np.array_equal(ids, rm.joint_ids):
        raise SimError(f"{rm.mjcf_path}: joint ids changed when the actuators were replaced")
    apply_joint_limits(model, ids, rm.skeleton.lower_rad, rm.skeleton.upper_rad)
    n_joints = len(names)
    servo_models = joint_servo_models(rm.config_path, names)
    dof_adr = np.asarray(rm.dof_adr)
    if servo_mode == "current":
        for j, sm in enumerate(servo_models):
            if sm is not None:
                emf = servo_spec(sm).back_emf_damping_nm_s_per_rad
                model.dof_damping[dof_adr[j]] = max(0.0, model.dof_damping[dof_adr[j]] - emf)
    limited = model.jnt_actfrclimited[ids].astype(bool)
    stall = np.where(limited, model.jnt_actfrcrange[ids, 1], np.inf)
    foot_sites = np.array([model.site(f).id for f in present_feet], dtype=np.intp)
    floor = [g for g in range(model.ngeom) if model.geom_bodyid[g] == 0
             and (model.geom_contype[g] or model.geom_conaffinity[g])]
    root = int(model.jnt_bodyid[rm.root_joint_id]) if rm.floating_base else -1
    return SimModel(
        robot=rm, model=model, servo_mode=servo_mode,
        act_bias=np.arange(n_joints, dtype=np.intp),
        act_stiffness=np.arange(n_joints, 2 * n_joints, dtype=np.intp),
        act_damping=np.arange(2 * n_joints, 3 * n_joints, dtype=np.intp), foot_sites=foot_sites,
        foot_bodies=np.asarray(model.site_bodyid[foot_sites], dtype=np.intp),
        sticky_eq=np.array([model.equality(f"sticky:{f}").id for f in present_feet],
                           dtype=np.intp),
        sticky_sites=np.array([model.site(f"sticky:{f}").id for f in present_feet],
                              dtype=np.intp),
        floor_geoms=np.array(floor, dtype=np.intp),
        geom_is_floor=np.isin(np.arange(model.ngeom), floor), root_body=root,
        stall_torque_nm=np.asarray(stall, dtype=np.float64), servo_models=servo_models,
        robot_hash=robot_config_hash(rm.config_path, rm.mjcf_path),
    )


# ---------------------------------------------------------------------------------------
# Kinematic placement: keep the stance feet where they stood
# ---------------------------------------------------------------------------------------


def _mat2quat(mat: FloatArray) -> FloatArray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(mat).ravel())
    return q


def _quat2mat(q: FloatArray) -> FloatArray:
    m = np.empty(9)
    mujoco.mju_quat2Mat(m, q)
    return m.reshape(3, 3)


def _anchor(pos: FloatArray, mats: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Mean frame of the stance feet: mean position, normalised mean quaternion."""
    quats = [_mat2quat(r) for r in mats]
    q = quats[0].copy()
    for other in quats[1:]:
        q += other if float(np.dot(other, quats[0])) >= 0 else -other
    q /= np.linalg.norm(q)
    return pos.mean(axis=0), _quat2mat(q)


@dataclass(frozen=True)
class Placement:
    """Full ``qpos`` rows (n, nq) for joint angles with the stance feet planted, which feet
    are in stance (n, n_feet) and the world positions of the foot sites (n, n_feet, 3)."""

    qpos: FloatArray
    stance: NDArray[np.bool_]
    foot_pos_m: FloatArray


def plant_feet(sim: SimModel, joint_q_rad: FloatArray, data: Any | None = None) -> Placement:
    """Place the robot for joint angles (n, n_dofs) so the stance feet stay where they stood.

    Fixed base: the joints written into ``qpos0``. Floating base with feet: at the first
    row the base is placed so that the mean frame of the feet is flat on the floor (z = 0);
    after that the base moves so that the stance feet keep their world pose. A foot is lifted
    when its sole is more than 5 mm above the lowest foot; when the stance set changes the
    new stance frame is taken where it is (no jump). Kinematics run only at rows where a
    joint between the base and a foot changed.
    """
    m = sim.model
    rm = sim.robot
    q = np.asarray(joint_q_rad, dtype=np.float64)
    n = q.shape[0]
    qpos = np.tile(np.asarray(m.qpos0), (n, 1))
    qpos[:, rm.qpos_adr] = q
    n_feet = int(sim.foot_sites.size)
    stance = np.ones((n, n_feet), dtype=bool)
    feet_world = np.zeros((n, n_feet, 3))
    if n_feet == 0:
        return Placement(qpos, stance, feet_world)
    d = mujoco.MjData(m) if data is None else data
    if not rm.floating_base:
        d.qpos[:] = qpos[0]
        mujoco.mj_kinematics(m, d)
        feet_world[:] = np.asarray(d.site_xpos[sim.foot_sites])
        return Placement(qpos, stance, feet_world)
    adr = int(m.jnt_qposadr[rm.root_joint_id])
    legs = q[:, _chain_dofs(sim)]
    changed = np.ones(n, dtype=bool)
    if n > 1:
        changed[1:] = np.any(legs[1:] != legs[:-1], axis=1)
    rows = np.flatnonzero(changed)
    world_anchor: tuple[FloatArray, FloatArray] | None = None
    r_wb = np.eye(3)
    p_wb = np.zeros(3)
    prev_set: tuple[bool, ...] = ()
    base_rows = np.empty((rows.size, 7))
    stance_rows = np.empty((rows.size, n_feet), dtype=bool)
    feet_rows = np.empty((rows.size, n_feet, 3))
    for k, i in enumerate(rows):
        d.qpos[:] = qpos[i]
        d.qpos[adr:adr + 7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(m, d)
        feet_pos = np.array(d.site_xpos[sim.foot_sites])
        feet_mat = np.array(d.site_xmat[sim.foot_sites]).reshape(n_feet, 3, 3)
        heights = (feet_pos @ r_wb.T)[:, 2]
        on = heights <= heights.min() + LIFT_HEIGHT_M
        cur_set = tuple(bool(x) for x in on)
        p_ba, r_ba = _anchor(feet_pos[on], feet_mat[on])
        if world_anchor is None:
            world_anchor = (np.array([p_ba[0], p_ba[1], 0.0]), np.eye(3))
        elif cur_set != prev_set:
            world_anchor = (p_wb + r_wb @ p_ba, r_wb @ r_ba)
        p_wa, r_wa = world_anchor
        r_wb = r_wa @ r_ba.T
        p_wb = p_wa - r_wb @ p_ba
        prev_set = cur_set
        base_rows[k, :3] = p_wb
        base_rows[k, 3:] = _mat2quat(r_wb)
        stance_rows[k] = on
        feet_rows[k] = feet_pos @ r_wb.T + p_wb
    which = np.cumsum(changed) - 1
    qpos[:, adr:adr + 7] = base_rows[which]
    return Placement(qpos, stance_rows[which], feet_rows[which])


def _chain_dofs(sim: SimModel) -> IntArray:
    """DOFs on the kinematic path from the base to a foot (their change moves the base)."""
    m = sim.model
    ancestors: set[int] = set()
    for b in sim.foot_bodies:
        body = int(b)
        while body > 0:
            ancestors.add(body)
            body = int(m.body_parentid[body])
    return np.array([j for j, jid in enumerate(sim.robot.joint_ids)
                     if int(m.jnt_bodyid[jid]) in ancestors], dtype=np.intp)


# ---------------------------------------------------------------------------------------
# Contacts, support polygon
# ---------------------------------------------------------------------------------------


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

    frame: IntArray
    geom: IntArray
    body: IntArray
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



_RawContacts = tuple[int, FloatArray, FloatArray, FloatArray, FloatArray]


def _raw_contacts(m: Any, d: Any, frame: int, *, forces: bool) -> _RawContacts | None:
    """(frame, geom pairs, dist, pos, normal force) of the contacts in ``d``, copied."""
    ncon = int(d.ncon)
    if ncon == 0:
        return None
    c = d.contact
    geom = np.array(c.geom[:ncon])
    dist = np.array(c.dist[:ncon])
    pos = np.array(c.pos[:ncon])
    if not forces:
        normal = np.full(ncon, np.nan)
    elif int(m.opt.cone) == int(mujoco.mjtCone.mjCONE_ELLIPTIC):
        # elliptic cones: a contact's first constraint row is its normal force
        adr = np.array(c.efc_address[:ncon])
        normal = np.where(adr >= 0, np.asarray(d.efc_force)[np.maximum(adr, 0)], 0.0)
    else:
        normal = np.zeros(ncon)
        f6 = np.zeros(6)
        for i in range(ncon):
            mujoco.mj_contactForce(m, d, i, f6)
            normal[i] = f6[0]
    return frame, geom, dist, pos, normal


def _contact_log(m: Any, is_floor: NDArray[np.bool_], raw: Sequence[_RawContacts]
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


# ---------------------------------------------------------------------------------------
# Reactive controllers (7.5)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SimState:
    """The state a reactive controller sees at the start of a control step (7.5).

    ``q_rad``/``qdot_rad_s`` are per DOF (DOF order); ``qpos``/``qvel`` the full MuJoCo
    vectors; ``data`` the live ``MjData`` (read it, do not write it); ``step`` the control
    step index (the key of a ControlParam).
    """

    t_s: float
    step: int
    q_rad: FloatArray
    qdot_rad_s: FloatArray
    qpos: FloatArray
    qvel: FloatArray
    data: Any
    #: dynamic mode: this step's planned actuator controls per DOF, (u0, -K, -kd) blocks of
    #: n_dofs each (u0 = kL thL + kH thH including gravity compensation); None kinematic
    planned_ctrl: FloatArray | None = None


class ReactiveController(Protocol):
    """Adjusts the plan for one control step from the state (7.5): returns ControlParam
    overrides keyed by DOF name, or None. The balance controller of 7.5.1 is one."""

    def before_step(self, t_s: float, state: SimState) -> Mapping[str, ControlParam] | None:
        ...


# ---------------------------------------------------------------------------------------
# The rehearsal record
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Rehearsal:
    """Time series of one rehearsal. Series arrays are (n, n_dofs) at ``t_s`` (the control
    rate in dynamic mode, the frame rate in kinematic mode); frame arrays are at
    ``frame_t_s`` (``frame_index`` into ``t_s``). Angles rad, speeds rad/s, torques N.m,
    gains N.m/rad and N.m.s/rad, positions m (world). ``torque_nm`` is the actuator torque
    commanded (before the stall clamp), ``torque_applied_nm`` after it (NaN in kinematic
    mode). ``support_polygons[f]`` is the convex hull (k, 2) of the robot's floor contacts
    at frame f. ``sim.model`` with ``frame_qpos`` renders the rehearsal."""

    robot: str
    mode: str
    ground: str
    actuator: str
    servo_mode: str
    dof_names: tuple[str, ...]
    timestep_s: float
    control_rate_hz: float
    frame_rate_hz: float
    t_s: FloatArray
    q_plan_rad: FloatArray
    q_rad: FloatArray
    qdot_rad_s: FloatArray
    torque_nm: FloatArray
    torque_applied_nm: FloatArray
    k_low: FloatArray
    k_high: FloatArray
    k_damping: FloatArray
    compensation: tuple[Compensation, ...]
    frame_index: IntArray
    frame_t_s: FloatArray
    frame_qpos: FloatArray
    com_m: FloatArray
    support_polygons: tuple[FloatArray, ...]
    contacts: ContactLog
    foot_pos_m: FloatArray
    foot_in_contact: NDArray[np.bool_]
    base_pos_m: FloatArray
    base_up: FloatArray
    low_gain: tuple[LowGainWarning, ...]
    warnings: tuple[str, ...]
    sim: SimModel
    plan_hash: str
    wall_time_s: float
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def tension(self) -> FloatArray:
        """T = kL + kH per step and DOF (N.m/rad)."""
        return np.asarray(self.k_low + self.k_high)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def _rate(self) -> float:
        return self.control_rate_hz if self.mode == "dynamic" else self.frame_rate_hz

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second (the rehearsal call, planning excluded)."""
        return self.duration_s / self.wall_time_s if self.wall_time_s > 0 else math.inf

    @property
    def robot_hash(self) -> str:
        return self.sim.robot_hash

    @property
    def model(self) -> Any:
        return self.sim.model


# ---------------------------------------------------------------------------------------
# rehearse
# ---------------------------------------------------------------------------------------


def stance_tension_floor(sim: SimModel, qpos: FloatArray) -> float:
    """The whole body's gravity stiffness about its feet, M g h_com (N.m/rad) at ``qpos``.

    A stance joint with less tension than this cannot hold the body's tilt alone; two legs
    share it, and below half of it the low-gain check warns. The placeholder stance hold
    raises the lower-body tension to this value (13.3 N.m/rad on aer_humanoid). Measured on
    the greeting with the stance estimated *predictively* (``mj_rne``, legs' own weight
    only): tensions 4-10 fall within 3-7 s, 13.3 stands on sticky ground (falls at 11.6 s
    on the plain floor), 20 stands on both. With the default *sampling* estimate even 4
    stands: in the closed stance chain the sampled "external" torque contains the ground's
    reaction to the actuators, so re-solving the gains on it integrates the angle error
    (docs/rehearsal.md). A real robot has that only with foot-force or current sensing,
    hence the floor.
    """
    m = sim.model
    d = mujoco.MjData(m)
    d.qpos[:] = qpos
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    feet_z = float(np.min(d.site_xpos[sim.foot_sites][:, 2])) if sim.has_feet else 0.0
    h = float(d.subtree_com[0][2]) - feet_z
    mass = float(np.sum(m.body_mass))
    return mass * float(-m.opt.gravity[2]) * max(h, 0.0)


def rehearse(
    brep: BRep,
    robot: str | Path | RobotModel | SimModel = "aer_humanoid",
    mode: str = "dynamic",
    *,
    ground: str = "sticky",
    actuator: str = "antagonistic",
    timestep_s: float = 0.002,
    control_rate_hz: float = 500.0,
    frame_rate_hz: float = 50.0,
    compensation: Mapping[str, Compensation | str] | None = None,
    sampling_rate_hz: float = 50.0,
    compensation_rate_hz: float = 50.0,
    servo_mode: str = "position",
    lower_body: str = "hold",
    stance_tension_nm_per_rad: float | None = None,
    controllers: Sequence[ReactiveController] = (),
    settle_s: float = 0.5,
    end_s: float | None = None,
    analyse_gains: bool | None = None,
    progress: bool = False,
) -> Rehearsal:
    """Rehearse a plan on a robot's MuJoCo model, kinematically or dynamically.

    Args:
        brep: the plan; its skeleton must be the robot's.
        robot: a shipped robot name, a robot TOML path, a RobotModel or a SimModel.
        mode: ``"dynamic"`` (antagonistic actuators, physics) or ``"kinematic"``.
        ground: ``"sticky"`` (stance feet welded where they stand, 7.7) or ``"floor"``.
        actuator: ``"antagonistic"`` or ``"pd"``: the space transitions interpolate in
            (6.2.5); the torque law is the same (6.2.4).
        timestep_s: physics step (s).
        control_rate_hz: control signal rate; its period must be a whole number of steps.
        frame_rate_hz: rate of frames (contacts, COM, support, rendering); kinematic
            mode samples the plan at this rate.
        compensation: per DOF / zone / "*" compensation method (sim.actuators.Compensation).
        sampling_rate_hz: how often the sampling method re-estimates external torques.
        compensation_rate_hz: rate of the planned-gravity estimate (interpolated between).
        servo_mode: ``"position"`` (joint damping includes the servo's back-EMF, as the
            MJCF is written) or ``"current"`` (back-EMF compensated by the current loop).
        lower_body: ``"hold"`` (placeholder stance hold, see the module docstring) or
            ``"plan"`` (the plan's own gains, e.g. when a balance controller is given).
        stance_tension_nm_per_rad: the stance hold's tension floor; None: M g h_com.
        controllers: reactive controllers called before every control step (7.5).
        settle_s: dynamic mode: time the robot settles at the initial pose before t = 0.
        end_s: rehearse up to this time (default: the plan's duration).
        analyse_gains: run the low-gain scan (6.2.6); default on in dynamic mode, off in
            kinematic mode (it costs about as much as the kinematic rehearsal itself).
        progress: show a progress bar (tqdm).
    """
    if mode not in MODES:
        raise bad_argument("mode", mode, f"one of {MODES}")
    if ground not in GROUNDS:
        raise bad_argument("ground", ground, f"one of {GROUNDS}")
    if actuator not in ACTUATORS:
        raise bad_argument("actuator", actuator, f"one of {ACTUATORS}")
    if lower_body not in LOWER_BODY:
        raise bad_argument("lower_body", lower_body, f"one of {LOWER_BODY}")
    for name, val in (("timestep_s", timestep_s), ("control_rate_hz", control_rate_hz),
                      ("frame_rate_hz", frame_rate_hz), ("sampling_rate_hz", sampling_rate_hz),
                      ("compensation_rate_hz", compensation_rate_hz)):
        if not (math.isfinite(val) and val > 0):
            raise bad_argument(name, val, "a positive number")
    if settle_s < 0:
        raise bad_argument("settle_s", settle_s, "a number >= 0")
    wall0 = time.perf_counter()
    sim = robot.copy() if isinstance(robot, SimModel) else build_sim_model(
        robot, servo_mode=servo_mode)
    if brep.skeleton.dof_names != sim.robot.joint_names:
        raise SimError(f"plan is for robot {brep.skeleton.robot!r} "
                       f"({len(brep.skeleton.dof_names)} DOFs), the model is "
                       f"{sim.robot.name!r} ({sim.n_dofs} joints)")
    duration = brep.duration_s if end_s is None else float(end_s)
    if duration <= 0:
        raise bad_argument("end_s", end_s, "a positive end time (or a plan with a duration)")
    if mode == "kinematic":
        return _rehearse_kinematic(brep, sim, duration, frame_rate_hz, wall0,
                                   analyse=bool(analyse_gains), control_rate_hz=control_rate_hz,
                                   controllers=tuple(controllers))
    return _Dynamic(
        brep, sim, duration, ground=ground, space=GainSpace(actuator), timestep_s=timestep_s,
        control_rate_hz=control_rate_hz, frame_rate_hz=frame_rate_hz,
        compensation=compensation, sampling_rate_hz=sampling_rate_hz,
        compensation_rate_hz=compensation_rate_hz, lower_body=lower_body,
        stance_tension=stance_tension_nm_per_rad, controllers=tuple(controllers),
        settle_s=settle_s, analyse=True if analyse_gains is None else analyse_gains,
        progress=progress, wall0=wall0,
    ).run()


# ---------------------------------------------------------------------------------------
# Kinematic rehearsal
# ---------------------------------------------------------------------------------------


def _n_samples(duration_s: float, rate_hz: float) -> int:
    return math.floor(duration_s * rate_hz + 1e-9) + 1


def _foot_support_geoms(sim: SimModel) -> tuple[IntArray, IntArray]:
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


def _quat_up(quat: FloatArray) -> FloatArray:
    """World z axis of frames given as quaternions (n, 4) (w, x, y, z)."""
    w, x, y, z = quat[:, 0], quat[:, 1], quat[:, 2], quat[:, 3]
    return np.stack((2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)), axis=1)


class _HullCache:
    """Convex hulls of support points, reused while the (rounded) points do not change."""

    def __init__(self, resolution_m: float = 5e-4) -> None:
        self.res = resolution_m
        self.key: bytes | None = None
        self.hull = np.zeros((0, 2))

    def __call__(self, points_xy: FloatArray) -> FloatArray:
        if len(points_xy) == 0:
            return np.zeros((0, 2))
        rounded = np.round(points_xy / self.res).astype(np.int64)
        key = rounded.tobytes()
        if key != self.key:
            self.key = key
            self.hull = convex_hull_2d(np.asarray(rounded * self.res, dtype=np.float64))
        return self.hull


def _kinematic_overrides(brep: BRep, sim: SimModel, t: FloatArray, q: FloatArray,
                         control_rate_hz: float,
                         controllers: tuple[ReactiveController, ...]) -> FloatArray:
    """The DOF values the kinematic simulator receives (7.5): the plan's, replaced by the
    ``value`` of ControlParams (keyed by control step = round(t x control rate)) and of
    reactive controllers, which are called once per frame with the planned state."""
    if not brep.control_params and not controllers:
        return q
    out = q.copy()
    steps = np.round(t * control_rate_hz).astype(np.int64)
    frame_of = {int(k): i for i, k in enumerate(steps)}
    index = brep.skeleton.dof_index_map
    for (track, step), cp in brep.control_params.items():
        i = frame_of.get(step)
        if i is not None and track in index:
            out[i, index[track]] = cp.value
    if controllers:
        m = sim.model
        d = mujoco.MjData(m)
        qdot = np.gradient(q, t, axis=0) if t.size > 1 else np.zeros_like(q)
        placed = plant_feet(sim, out, d).qpos
        for i in range(t.size):
            d.qpos[:] = placed[i]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            state = SimState(t_s=float(t[i]), step=int(steps[i]), q_rad=out[i].copy(),
                             qdot_rad_s=qdot[i], qpos=placed[i].copy(),
                             qvel=np.zeros(m.nv), data=d)
            for c in controllers:
                for name, cp in (c.before_step(state.t_s, state) or {}).items():
                    if name not in index:
                        raise SimError(brep.skeleton.unknown_track_message(name))
                    out[i, index[name]] = cp.value
    return out


def _rehearse_kinematic(brep: BRep, sim: SimModel, duration: float, rate_hz: float,
                        wall0: float, *, analyse: bool, control_rate_hz: float,
                        controllers: tuple[ReactiveController, ...]) -> Rehearsal:
    m = sim.model
    rm = sim.robot
    n = _n_samples(duration, rate_hz)
    t = np.arange(n) / rate_hz
    samples = brep.sample(t)
    n_d = sim.n_dofs
    q_plan = np.ascontiguousarray(samples.value[:, :n_d])
    q = _kinematic_overrides(brep, sim, t, q_plan, control_rate_hz, controllers)
    d = mujoco.MjData(m)
    placed = plant_feet(sim, q, d)
    qpos, stance = placed.qpos, placed.stance
    # self-contacts only: the floor is switched off (the support comes from the planted soles)
    saved = (m.geom_contype[sim.floor_geoms].copy(), m.geom_conaffinity[sim.floor_geoms].copy())
    m.geom_contype[sim.floor_geoms] = 0
    m.geom_conaffinity[sim.floor_geoms] = 0
    com = np.empty((n, 3))
    logs: list[_RawContacts] = []
    joint_body = np.asarray(m.jnt_bodyid[rm.joint_ids])
    jid = rm.joint_ids
    axes = np.empty((n if analyse else 0, n_d, 3))
    anchors = np.empty_like(axes)
    sub_com = np.empty_like(axes)
    try:
        for i in range(n):
            d.qpos[:] = qpos[i]
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            mujoco.mj_collision(m, d)
            com[i] = d.subtree_com[0]
            if d.ncon:
                raw = _raw_contacts(m, d, i, forces=False)
                if raw is not None:
                    logs.append(raw)
            if analyse:
                axes[i] = d.xaxis[jid]
                anchors[i] = d.xanchor[jid]
                sub_com[i] = d.subtree_com[joint_body]
    finally:
        m.geom_contype[sim.floor_geoms] = saved[0]
        m.geom_conaffinity[sim.floor_geoms] = saved[1]
    polys = _planted_support(sim, qpos, stance, d)
    if rm.floating_base:
        adr = int(m.jnt_qposadr[rm.root_joint_id])
        base_pos = qpos[:, adr:adr + 3].copy()
        base_up = _quat_up(qpos[:, adr + 3:adr + 7])
    else:
        base_pos = np.zeros((n, 3))
        base_up = np.tile([0.0, 0.0, 1.0], (n, 1))
    qdot = np.gradient(q, t, axis=0) if n > 1 else np.zeros_like(q)
    nan = np.full_like(q, np.nan)
    tension = np.ascontiguousarray(samples.tension)
    low: list[LowGainWarning] = []
    if analyse:
        force = m.body_subtreemass[joint_body][:, None] * np.asarray(m.opt.gravity)[None, :]
        r = sub_com - anchors
        lever = gravity_lever_from(axes, r, np.broadcast_to(force, r.shape))
        tau = lever.torque_nm
        kl, kh = isoangle_gains(q, tension, rm.skeleton.theta_low_rad,
                                rm.skeleton.theta_high_rad, tau)
        low = _scan(sim, t, q, kl, kh, tau, lever, brep)
    wall = time.perf_counter() - wall0
    return Rehearsal(
        robot=rm.name, mode="kinematic", ground="planted", actuator="none",
        servo_mode=sim.servo_mode, dof_names=rm.joint_names, timestep_s=1.0 / rate_hz,
        control_rate_hz=rate_hz, frame_rate_hz=rate_hz, t_s=t, q_plan_rad=q_plan, q_rad=q,
        qdot_rad_s=qdot, torque_nm=nan, torque_applied_nm=nan.copy(), k_low=samples.k_low,
        k_high=samples.k_high, k_damping=np.ascontiguousarray(samples.damping),
        compensation=(), frame_index=np.arange(n, dtype=np.intp), frame_t_s=t,
        frame_qpos=qpos, com_m=com,
        support_polygons=polys, contacts=_contact_log(m, sim.geom_is_floor, logs),
        foot_pos_m=placed.foot_pos_m, foot_in_contact=stance, base_pos_m=base_pos,
        base_up=base_up, low_gain=tuple(low), warnings=tuple(w.message() for w in low),
        sim=sim, plan_hash=brep.plan_hash(), wall_time_s=wall,
        meta={"stance_hold": False, "planned_contacts": True},
    )


def _planted_support(sim: SimModel, qpos: FloatArray, stance: NDArray[np.bool_], d: Any
                     ) -> tuple[FloatArray, ...]:
    """Support polygons of planted feet: the bottom corners of the stance soles (box geoms of
    the foot bodies), recomputed only where the placement changes."""
    m = sim.model
    n = qpos.shape[0]
    sole, owner = _foot_support_geoms(sim)
    if sole.size == 0:
        return tuple(np.zeros((0, 2)) for _ in range(n))
    half = m.geom_size[sole][:, None, :] * _CORNERS[None, :, :]
    adr = np.asarray(sim.robot.qpos_adr)[_chain_dofs(sim)]
    if sim.robot.floating_base:
        root = int(m.jnt_qposadr[sim.robot.root_joint_id])
        adr = np.concatenate((np.arange(root, root + 7), adr))
    feet_q = qpos[:, adr]
    changed = np.ones(n, dtype=bool)
    if n > 1:
        changed[1:] = (np.any(feet_q[1:] != feet_q[:-1], axis=1)
                       | np.any(stance[1:] != stance[:-1], axis=1))
    hulls = _HullCache()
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


def _scan(sim: SimModel, times: FloatArray, q: FloatArray, k_low: FloatArray,
          k_high: FloatArray, tau: FloatArray, lever: GravityLever, brep: BRep
          ) -> list[LowGainWarning]:
    """Low-gain scan (6.2.6) over all DOFs but the stance legs of a floating base, whose
    subtree gravity is not their load (they are checked against the stance floor)."""
    sk = brep.skeleton
    checked = np.ones(sim.n_dofs, dtype=bool)
    if sim.floating_base and sim.has_feet:
        checked[_chain_dofs(sim)] = False
    return low_gain_scan(sk.dof_names, times, q, k_low, k_high, sk.theta_low_rad,
                         sk.theta_high_rad, tau, lever, sk.lower_rad, sk.upper_rad,
                         checked=checked)


# ---------------------------------------------------------------------------------------
# Dynamic rehearsal
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Shove:
    body: int
    site: int
    force_n: FloatArray
    start_step: int
    stop_step: int


class _Dynamic:
    """One dynamic rehearsal: precompute, settle, step, assemble."""

    def __init__(self, brep: BRep, sim: SimModel, duration: float, *, ground: str,
                 space: GainSpace, timestep_s: float, control_rate_hz: float,
                 frame_rate_hz: float, compensation: Mapping[str, Compensation | str] | None,
                 sampling_rate_hz: float, compensation_rate_hz: float, lower_body: str,
                 stance_tension: float | None, controllers: tuple[ReactiveController, ...],
                 settle_s: float, analyse: bool, progress: bool, wall0: float) -> None:
        self.brep, self.sim, self.ground, self.space = brep, sim, ground, space
        self.m = sim.model
        self.m.opt.timestep = timestep_s
        sub = 1.0 / (control_rate_hz * timestep_s)
        if abs(sub - round(sub)) > 1e-6 or round(sub) < 1:
            raise bad_argument("control_rate_hz", control_rate_hz,
                               f"a rate whose period is a whole number of {timestep_s} s steps")
        self.n_sub = round(sub)
        self.rate = control_rate_hz
        self.n = _n_samples(duration, control_rate_hz)
        self.t = np.arange(self.n) / control_rate_hz
        self.frame_every = max(1, round(control_rate_hz / frame_rate_hz))
        self.sample_every = max(1, round(control_rate_hz / sampling_rate_hz))
        self.grid_every = max(1, round(control_rate_hz / compensation_rate_hz))
        self.compensation = compensation
        self.lower_body = lower_body
        self.stance_tension = stance_tension
        self.controllers = controllers
        self.settle_steps = round(settle_s * control_rate_hz)
        self.analyse = analyse
        self.progress = progress
        self.wall0 = wall0
        self.warnings: list[str] = []

    # ----- precompute ------------------------------------------------------------------
    def _plan(self) -> tuple[PlanSchedule, Commands, FloatArray, NDArray[np.bool_],
                             list[LowGainWarning]]:
        sim, m, rm = self.sim, self.m, self.sim.robot
        sk = self.brep.skeleton
        sched = plan_schedule(self.brep, self.t)
        methods = resolve_compensation(sk, self.compensation,
                                       floating_base=sim.floating_base and sim.has_feet)
        self.methods = methods
        grid_idx = np.unique(np.append(np.arange(0, self.n, self.grid_every), self.n - 1))
        placed = plant_feet(sim, sched.value_rad[grid_idx])
        qpos_grid, stance_grid = placed.qpos, placed.stance
        scratch = mujoco.MjData(m)
        n_g, n_d = grid_idx.size, sim.n_dofs
        tau_grid = np.empty((n_g, n_d))
        axes = np.empty((n_g, n_d, 3))
        r = np.empty((n_g, n_d, 3))
        body = np.asarray(m.jnt_bodyid[rm.joint_ids])
        dof_adr = np.asarray(rm.dof_adr)
        bias = np.empty(m.nv)
        for g in range(n_g):
            scratch.qpos[:] = qpos_grid[g]
            scratch.qvel[:] = 0.0
            mujoco.mj_kinematics(m, scratch)
            mujoco.mj_comPos(m, scratch)
            mujoco.mj_rne(m, scratch, 0, bias)
            tau_grid[g] = -bias[dof_adr]
            axes[g] = scratch.xaxis[rm.joint_ids]
            r[g] = scratch.subtree_com[body] - scratch.xanchor[rm.joint_ids]
        grid_t = self.t[grid_idx]

        def torque_at(times: FloatArray) -> FloatArray:
            return _interp_rows(grid_t, tau_grid, np.asarray(times))

        tau_steps = torque_at(self.t)
        floor_t: FloatArray | None = None
        self.stance_floor = 0.0
        if self.lower_body == "hold" and sim.floating_base and sim.has_feet:
            level = (stance_tension_floor(sim, qpos_grid[0]) if self.stance_tension is None
                     else float(self.stance_tension))
            self.stance_floor = level
            floor_t = np.zeros(n_d)
            floor_t[_chain_dofs(sim)] = level
        cmd = generate_commands(sched, sk, methods, tau_steps, torque_at, space=self.space,
                                control_params=self.brep.control_params,
                                tension_floor=floor_t)
        low: list[LowGainWarning] = []
        if self.analyse:
            force = m.body_subtreemass[body][:, None] * np.asarray(m.opt.gravity)[None, :]
            lever = gravity_lever_from(axes, r, np.broadcast_to(force, r.shape))
            low = _scan(sim, grid_t, sched.value_rad[grid_idx], cmd.k_low[grid_idx],
                        cmd.k_high[grid_idx], tau_grid, lever, self.brep)
            if sim.floating_base and sim.has_feet:
                level = stance_tension_floor(sim, qpos_grid[0])
                low += self._stance_check(grid_t, cmd, grid_idx, axes, level)
        # weld schedule (per foot, per step) from the planted stance
        stance_steps = stance_grid[np.searchsorted(grid_idx, np.arange(self.n), side="right") - 1]
        return sched, cmd, qpos_grid[0], stance_steps, low

    def _stance_check(self, grid_t: FloatArray, cmd: Commands, grid_idx: IntArray,
                      axes: FloatArray, level: float) -> list[LowGainWarning]:
        """Stance-leg joints about horizontal axes below half the body's gravity stiffness
        ``level`` = M g h_com: the stance folds (6.2.6 for the whole body)."""
        sim = self.sim
        chain = _chain_dofs(sim)
        out = []
        tension = cmd.stiffness[grid_idx]
        for j in chain:
            horizontal = np.abs(axes[:, j, 2]) < 0.5
            low = horizontal & (tension[:, j] < 0.5 * level)
            if low.any():
                i = int(np.flatnonzero(low)[0])
                out.append(LowGainWarning(
                    dof=sim.robot.joint_names[j], time_s=float(grid_t[i]), kind="unstable",
                    tension_nm_per_rad=float(tension[i, j]),
                    gravity_stiffness_nm_per_rad=0.5 * level, n_equilibria=0))
        return out

    def _shoves(self) -> list[_Shove]:
        m = self.m
        out = []
        for k, s in enumerate(self.brep.meta.get("shoves", []) or []):
            name = str(s["body"])
            body = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name))
            site = -1
            if body < 0:
                site = int(mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name))
                if site < 0:
                    bodies = [m.body(i).name for i in range(1, m.nbody)]
                    sites = [m.site(i).name for i in range(m.nsite)]
                    raise SimError(f"shove {k}: {name!r} is neither a body nor a site of "
                                   f"{self.sim.robot.name}; bodies {bodies}, sites {sites}")
                body = int(m.site_bodyid[site])
            force = np.asarray(s["force_n"], dtype=np.float64).reshape(3)
            a = math.floor(float(s["start_s"]) * self.rate + 0.5)
            z = math.floor((float(s["start_s"]) + float(s["duration_s"])) * self.rate + 0.5)
            out.append(_Shove(body, site, force, a, max(z, a + 1)))
        return out

    # ----- run -------------------------------------------------------------------------
    def run(self) -> Rehearsal:
        sim, m, rm = self.sim, self.m, self.sim.robot
        sched, cmd, qpos0, stance_steps, low = self._plan()
        self.warnings += [w.message() for w in low]
        n, n_d = self.n, sim.n_dofs
        bias = cmd.bias_nm
        stiff = cmd.stiffness
        ctrl = np.empty((n, 3 * n_d))
        ctrl[:, :n_d] = bias
        ctrl[:, n_d:2 * n_d] = -stiff
        ctrl[:, 2 * n_d:] = -cmd.k_damping
        sampled = np.array([c == Compensation.SAMPLING for c in self.methods])
        s_idx = np.flatnonzero(sampled)
        s_dof = np.asarray(rm.dof_adr)[s_idx]
        cols: slice | IntArray = s_idx
        cols_k: slice | IntArray = n_d + s_idx
        if s_idx.size and np.array_equal(s_idx, np.arange(s_idx[0], s_idx[-1] + 1)):
            cols = slice(int(s_idx[0]), int(s_idx[-1]) + 1)
            cols_k = slice(n_d + int(s_idx[0]), n_d + int(s_idx[-1]) + 1)
        tension_cmd = stiff[:, cols].copy()
        value_s = np.ascontiguousarray(sched.value_rad[:, cols])
        thl_s = np.ascontiguousarray(cmd.theta_low_rad[:, cols])
        thh_s = np.ascontiguousarray(cmd.theta_high_rad[:, cols])
        lo_s = rm.skeleton.theta_low_rad[s_idx]
        hi_s = rm.skeleton.theta_high_rad[s_idx]
        overrides = bool(cmd.overridden[:, cols].any())
        d = mujoco.MjData(m)
        scratch = mujoco.MjData(m)
        d.qpos[:] = qpos0
        mujoco.mj_forward(m, d)
        every = self.sample_every

        def resample(k: int, row_ctrl: FloatArray | None = None) -> None:
            """The sampling method (6.2.7): external torque from the simulated state, gains
            re-solved for the planned angle until the next sample."""
            if not s_idx.size:
                return
            tau = external_torque_inverse(m, d, scratch, ignore_equality=sim.sticky_eq)[s_dof]
            a, z = k, min(k + every, n)
            kl, kh = isoangle_gains(value_s[a:z], tension_cmd[a:z], lo_s, hi_s, tau)
            if overrides:
                keep = cmd.overridden[a:z, cols]
                kl = np.where(keep, cmd.k_low[a:z, cols], kl)
                kh = np.where(keep, cmd.k_high[a:z, cols], kh)
            cmd.k_low[a:z, cols] = kl
            cmd.k_high[a:z, cols] = kh
            u0 = kl * thl_s[a:z] + kh * thh_s[a:z]
            ctrl[a:z, cols] = u0
            ctrl[a:z, cols_k] = -(kl + kh)
            if row_ctrl is not None:
                row_ctrl[cols] = u0[0]
                row_ctrl[cols_k] = -(kl[0] + kh[0])

        # settle at the initial pose (floor only), then weld the stance feet where they are
        row0 = ctrl[0].copy()
        for k in range(self.settle_steps):
            if k % self.sample_every == 0:
                resample(0, row0)
            d.ctrl[:] = row0
            mujoco.mj_step(m, d, self.n_sub)
        self._check_warnings(d, -self.settle_steps / self.rate)
        d.time = 0.0
        welds_on = np.zeros(sim.foot_sites.size, dtype=bool)
        weld_events: dict[int, NDArray[np.bool_]] = {}
        if self.ground == "sticky" and sim.has_feet:
            weld_events[0] = stance_steps[0]
            changes = np.flatnonzero(np.any(stance_steps[1:] != stance_steps[:-1], axis=1)) + 1
            for step in changes:
                weld_events[int(step)] = stance_steps[step]
        shoves = self._shoves()
        shove_start: dict[int, list[_Shove]] = {}
        shove_stop: dict[int, list[_Shove]] = {}
        for s in shoves:
            shove_start.setdefault(s.start_step, []).append(s)
            shove_stop.setdefault(min(s.stop_step, n), []).append(s)
        active: list[_Shove] = []

        event = [False] * n
        for k in range(0, n, self.sample_every):
            event[k] = True
        for k in (*weld_events, *shove_start, *shove_stop):
            if 0 <= k < n:
                event[k] = True
        if self.controllers:
            event = [True] * n
        frame = [False] * n
        frame_steps = list(range(0, n, self.frame_every))
        for k in frame_steps:
            frame[k] = True
        n_f = len(frame_steps)
        self.frame_steps = np.array(frame_steps, dtype=np.intp)
        qpos_rec = np.empty((n, m.nq))
        qvel_rec = np.empty((n, m.nv))
        com = np.empty((n_f, 3))
        foot_pos = np.empty((n_f, sim.foot_sites.size, 3))
        base_pos = np.empty((n_f, 3))
        base_up = np.empty((n_f, 3))
        root = max(sim.root_body, 0)
        logs: list[_RawContacts] = []
        bar = _progress_bar(n, self.progress)
        qadr, vadr = np.asarray(rm.qpos_adr), np.asarray(rm.dof_adr)
        f = 0
        # the hot loop: views bound once (MjData arrays are views of its C buffers)
        step, qpos_v, qvel_v, ctrl_v = mujoco.mj_step, d.qpos, d.qvel, d.ctrl
        subtree_com, site_xpos, xpos, xmat = d.subtree_com, d.site_xpos, d.xpos, d.xmat
        feet, n_sub, sample_every = sim.foot_sites, self.n_sub, self.sample_every
        for k in range(n):
            if event[k]:
                if k in weld_events:
                    welds_on = self._set_welds(d, weld_events[k], welds_on)
                if k % sample_every == 0:
                    resample(k)
                for s in shove_stop.get(k, ()):
                    active.remove(s)
                    d.xfrc_applied[s.body] = 0.0
                active.extend(shove_start.get(k, ()))
                if self.controllers:
                    self._react(k, d, cmd, ctrl, qadr, vadr)
            qpos_rec[k] = qpos_v
            qvel_rec[k] = qvel_v
            ctrl_v[:] = ctrl[k]
            for s in active:
                self._push(d, s)
            step(m, d, n_sub)
            if frame[k]:
                com[f] = subtree_com[0]
                foot_pos[f] = site_xpos[feet]
                base_pos[f] = xpos[root]
                base_up[f] = xmat[root, [2, 5, 8]]
                raw = _raw_contacts(m, d, f, forces=True)
                if raw is not None:
                    logs.append(raw)
                f += 1
                if bar is not None:
                    bar.update(k + 1 - bar.n)
                if f % 25 == 0:
                    self._check_warnings(d, float(self.t[k]))
        self._check_warnings(d, float(self.t[-1]))
        if bar is not None:
            bar.update(n - bar.n)
            bar.close()
        return self._assemble(sched, cmd, qpos_rec, qvel_rec, com, foot_pos, base_pos,
                              base_up, _contact_log(m, sim.geom_is_floor, logs), low)

    def _set_welds(self, d: Any, want: NDArray[np.bool_], on: NDArray[np.bool_]
                   ) -> NDArray[np.bool_]:
        sim, m = self.sim, self.m
        for i in range(sim.foot_sites.size):
            if want[i] and not on[i]:
                site = sim.foot_sites[i]
                mocap = int(m.body_mocapid[m.site_bodyid[sim.sticky_sites[i]]])
                d.mocap_pos[mocap] = d.site_xpos[site]
                d.mocap_quat[mocap] = _mat2quat(np.array(d.site_xmat[site]))
            d.eq_active[sim.sticky_eq[i]] = bool(want[i])
        return want.copy()

    @staticmethod
    def _push(d: Any, s: _Shove) -> None:
        d.xfrc_applied[s.body, :3] = s.force_n
        if s.site >= 0:
            lever = np.asarray(d.site_xpos[s.site]) - np.asarray(d.xipos[s.body])
            d.xfrc_applied[s.body, 3:] = np.cross(lever, s.force_n)

    def _react(self, k: int, d: Any, cmd: Commands, ctrl: FloatArray, qadr: IntArray,
               vadr: IntArray) -> None:
        n_d = self.sim.n_dofs
        state = SimState(t_s=float(self.t[k]), step=k, q_rad=np.array(d.qpos[qadr]),
                         qdot_rad_s=np.array(d.qvel[vadr]), qpos=np.array(d.qpos),
                         qvel=np.array(d.qvel), data=d, planned_ctrl=np.array(ctrl[k]))
        index = self.brep.skeleton.dof_index_map
        for c in self.controllers:
            overrides = c.before_step(state.t_s, state)
            for name, cp in (overrides or {}).items():
                if name not in index:
                    raise SimError(self.brep.skeleton.unknown_track_message(name))
                j = index[name]
                cmd.set_override(k, j, cp)
                ctrl[k, j] = cp.k_low * cp.theta_low + cp.k_high * cp.theta_high
                ctrl[k, n_d + j] = -(cp.k_low + cp.k_high)
                ctrl[k, 2 * n_d + j] = -cp.k_damping

    @staticmethod
    def _check_warnings(d: Any, t_s: float) -> None:
        for w in (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQVEL,
                  mujoco.mjtWarning.mjWARN_BADQPOS):
            if d.warning[int(w)].number > 0:
                raise SimError(f"physics diverged at t = {t_s:.3f} s ({w.name}); lower the "
                               "timestep or raise joint armature/damping")

    def _assemble(self, sched: PlanSchedule, cmd: Commands, qpos_rec: FloatArray,
                  qvel_rec: FloatArray, com: FloatArray, foot_pos: FloatArray,
                  base_pos: FloatArray, base_up: FloatArray, contacts: ContactLog,
                  low: list[LowGainWarning]) -> Rehearsal:
        sim, rm = self.sim, self.sim.robot
        q = np.ascontiguousarray(qpos_rec[:, rm.qpos_adr])
        qd = np.ascontiguousarray(qvel_rec[:, rm.dof_adr])
        torque = cmd.bias_nm - cmd.stiffness * q - cmd.k_damping * qd
        applied = np.clip(torque, -sim.stall_torque_nm, sim.stall_torque_nm)
        frames = self.frame_steps
        n_f = frames.size
        polys: list[FloatArray] = [np.zeros((0, 2))] * n_f
        in_contact = np.zeros((n_f, sim.foot_sites.size), dtype=bool)
        sup = np.flatnonzero(contacts.support)
        if sup.size:
            hulls = _HullCache()
            frames_sup = contacts.frame[sup]
            edges = np.flatnonzero(np.diff(frames_sup)) + 1
            for rows in np.split(sup, edges):
                f = int(contacts.frame[rows[0]])
                polys[f] = hulls(contacts.pos_m[rows, :2])
            for i, b in enumerate(sim.foot_bodies):
                hit = sup[(contacts.body[sup] == b).any(axis=1)]
                in_contact[contacts.frame[hit], i] = True
        wall = time.perf_counter() - self.wall0
        return Rehearsal(
            robot=rm.name, mode="dynamic", ground=self.ground, actuator=str(self.space),
            servo_mode=sim.servo_mode, dof_names=rm.joint_names,
            timestep_s=float(self.m.opt.timestep), control_rate_hz=self.rate,
            frame_rate_hz=self.rate / self.frame_every, t_s=self.t,
            q_plan_rad=sched.value_rad, q_rad=q, qdot_rad_s=qd, torque_nm=torque,
            torque_applied_nm=applied, k_low=cmd.k_low, k_high=cmd.k_high,
            k_damping=cmd.k_damping, compensation=self.methods, frame_index=frames,
            frame_t_s=self.t[frames], frame_qpos=qpos_rec[frames], com_m=com,
            support_polygons=tuple(polys), contacts=contacts, foot_pos_m=foot_pos,
            foot_in_contact=in_contact, base_pos_m=base_pos, base_up=base_up,
            low_gain=tuple(low), warnings=tuple(self.warnings), sim=sim,
            plan_hash=self.brep.plan_hash(), wall_time_s=wall,
            meta={"stance_hold": self.stance_floor > 0,
                  "stance_tension_nm_per_rad": self.stance_floor,
                  "settle_s": self.settle_steps / self.rate,
                  "sampling_rate_hz": self.rate / self.sample_every,
                  "compensation_rate_hz": self.rate / self.grid_every,
                  "shoves": list(self.brep.meta.get("shoves", []) or [])},
        )


def _interp_rows(xp: FloatArray, fp: FloatArray, x: FloatArray) -> FloatArray:
    """Row-wise linear interpolation of fp (len(xp), k) at x (m,), clamped at the ends."""
    if xp.size == 1:
        return np.repeat(fp, x.size, axis=0)
    i = np.clip(np.searchsorted(xp, x, side="right") - 1, 0, xp.size - 2)
    w = np.clip((x - xp[i]) / (xp[i + 1] - xp[i]), 0.0, 1.0)[:, None]
    return np.asarray(fp[i] * (1.0 - w) + fp[i + 1] * w)


def _progress_bar(total: int, enabled: bool) -> Any:
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", desc="rehearsal")


Hook = Callable[[float, SimState], Mapping[str, ControlParam] | None]


@dataclass(frozen=True)
class FunctionController:
    """Wraps a plain function ``f(t_s, state) -> overrides`` as a ReactiveController."""

    fn: Hook

    def before_step(self, t_s: float, state: SimState) -> Mapping[str, ControlParam] | None:
        return self.fn(t_s, state)


__all__ = [
    "ACTUATORS", "GROUNDS", "MODES", "SERVO_MODES", "ContactLog", "FunctionController",
    "ReactiveController", "Rehearsal", "SimModel", "SimState", "build_sim_model",
    "convex_hull_2d", "plant_feet", "rehearse", "stance_tension_floor",
]
