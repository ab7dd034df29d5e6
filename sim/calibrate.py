"""Calibration charts and a normalised tension scale per joint (thesis 6.3.5, chapter 10).

As the thesis's charts (Fig 6.21), every joint but one held stiff, the robot is pushed at an
end effector with the largest lever about the joint and the joint's maximum deflection is
plotted against its tension: :func:`calibration_chart` measures these on a robot's MuJoCo
model, :func:`tension_scale` reads off the levels very loose ... very tense (deflections of
0.40 ... 0.025 rad) that the thesis's future work asks for. The push (2.5 N for 0.3 s, the
thesis's 45 N scaled by weight), pose, servo mode and levels, and why: docs/rehearsal.md,
"Calibration charts and the tension scale" and "sim/calibrate.py".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.actuator import isoangle_gains
from aer_robot.arrays import FloatArray
from aer_robot.robot_config import RobotConfig
from aer_robot.sim.actuators import external_torque_rne, gravity_lever
from aer_robot.sim.errors import SimError, bad_argument
from aer_robot.sim.models import apply_joint_limits, robot_spec
from aer_robot.sim.sim_model import SimModel, _build, build_sim_model

DEFAULT_FORCE_N: Final = 2.5
DEFAULT_TENSIONS: Final = (0.5, 1.0, 2.0, 4.0, 8.0, 16.0)
STIFF_TENSION: Final = 30.0
LEVELS: Final[Mapping[str, float]] = {
    "very_loose": 0.40, "loose": 0.20, "medium": 0.10, "tense": 0.05, "very_tense": 0.025,
}
CALIBRATION_POSE: Final[Mapping[str, float]] = {"l_elbow_pitch": -1.2, "r_elbow_pitch": -1.2}


@dataclass(frozen=True)
class CalibrationChart:
    """Deflection (rad) of each joint under the push at each tension (N.m/rad).

    Arrays (n_joints, n_tensions): ``deflection_rad`` is the largest change of the joint's
    angle during the push and the 0.4 s after it; ``unstable`` marks tensions below the
    joint's gravity stiffness at the pose (6.2.6), ``saturated`` those where the servo's
    stall torque clamped the joint.
    """

    robot: str
    joints: tuple[str, ...]
    tensions: FloatArray
    deflection_rad: FloatArray
    unstable: NDArray[np.bool_]
    saturated: NDArray[np.bool_]
    end_effector: tuple[str, ...]
    lever_m: FloatArray
    force_n: float
    push_s: float
    #: a floating base held fixed at the model's standing pose for the measurement
    #: (:func:`pinned_base`): the root body, and how far it moved (m; 0 on a pinned base)
    base_pinned: bool = False
    root_body: str = ""
    base_drift_m: float = 0.0


def pinned_base(sim: SimModel) -> tuple[SimModel, str]:
    """A floating-base robot's rehearsal model with its free joint deleted (MjSpec model
    editing of a fresh spec; the robot's files are not touched): the root body stays at its
    pose in ``qpos0``, the model's standing pose, as on a torso stand. The model's keyframes
    go with it (their qpos includes the free joint). Returns the model and the root body's
    name."""
    rm = sim.robot
    root = str(rm.model.body(int(rm.model.jnt_bodyid[rm.root_joint_id])).name)
    spec = robot_spec(rm)
    free = [j for j in spec.joints if j.type == mujoco.mjtJoint.mjJNT_FREE]
    if len(free) != 1:
        raise SimError(f"robot {rm.name}: expected one free joint to pin, found {len(free)}")
    spec.delete(free[0])
    for key in list(spec.keys):
        spec.delete(key)
    # a URDF's compiler fuses static bodies: without its free joint the root would be fused
    # into the world (its geoms taken for the floor); the other bodies fuse as before
    spec.compiler.fusestatic = False
    try:
        model = spec.compile()
    except ValueError as exc:
        raise SimError(f"{rm.mjcf_path}: the model with its base pinned does not compile "
                       f"({exc})") from None
    ids = np.array([model.joint(n).id for n in rm.joint_names], dtype=np.intp)
    apply_joint_limits(model, ids, rm.skeleton.lower_rad, rm.skeleton.upper_rad)
    frozen = [np.asarray(a, dtype=np.intp) for a in (
        ids, model.jnt_qposadr[ids], model.jnt_dofadr[ids])]
    for a in frozen:
        a.setflags(write=False)
    pinned = replace(rm, model=model, joint_ids=frozen[0], qpos_adr=frozen[1],
                     dof_adr=frozen[2], root_joint_id=-1)
    return _build(pinned, sim.servo_mode, spec), root


#: sites a push may be applied at, and the handle length for twist joints (m)
PUSH_SITES: Final = ("head_gaze", "l_hand", "r_hand")
HANDLE_M: Final = 0.05
MIN_LEVER_M: Final = 0.03


@dataclass(frozen=True)
class _Push:
    site: str
    body: int
    point_local: FloatArray  # on the body, body frame
    lever_m: float


def _push_point(sim: SimModel, d: Any, joint: str) -> _Push:
    """The end effector with the longest lever about the joint axis among the sites in the
    joint's subtree (arm joints: the hand of their side); a twist joint whose best lever is
    under 3 cm is pushed on a 5 cm handle off its axis (as if twisting the hand)."""
    m = sim.model
    rm = sim.robot
    j = rm.skeleton.dof_index_map[joint]
    jid = int(rm.joint_ids[j])
    jbody = int(m.jnt_bodyid[jid])
    axis = np.array(d.xaxis[jid])
    anchor = np.array(d.xanchor[jid])
    dof = rm.skeleton.dofs[j]
    names = [s for s in PUSH_SITES if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) >= 0]
    if dof.zone == "arms":
        side = "l_" if joint.startswith("l_") or dof.side == "left" else "r_"
        names = [s for s in names if s.startswith(side)]
    best: _Push | None = None
    for name in names:
        site = m.site(name).id
        body = int(m.site_bodyid[site])
        b = body
        while b > 0 and b != jbody:
            b = int(m.body_parentid[b])
        if b != jbody:
            continue
        p = np.array(d.site_xpos[site])
        lever = float(np.linalg.norm(np.cross(axis, p - anchor)))
        if best is None or lever > best.lever_m:
            rot = np.array(d.xmat[body]).reshape(3, 3)
            best = _Push(name, body, rot.T @ (p - np.array(d.xpos[body])), lever)
    if best is None:
        raise SimError(f"robot {rm.name} has no site among {PUSH_SITES} beyond {joint}")
    if best.lever_m < MIN_LEVER_M:
        rot = np.array(d.xmat[best.body]).reshape(3, 3)
        p = np.array(d.xpos[best.body]) + rot @ best.point_local
        radial = p - anchor - axis * float(np.dot(p - anchor, axis))
        helper = np.array([1.0, 0.0, 0.0]) if abs(axis[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = radial if np.linalg.norm(radial) > 1e-6 else np.cross(axis, helper)
        u = u / np.linalg.norm(u)
        p = p + HANDLE_M * u
        best = _Push(best.site + "+handle", best.body, rot.T @ (p - np.array(d.xpos[best.body])),
                     float(np.linalg.norm(np.cross(axis, p - anchor))))
    return best


def calibration_chart(
    robot: RobotConfig | str | Path | SimModel = "aer_torso", *,
    joints: Sequence[str] | None = None,
    tensions: Sequence[float] = DEFAULT_TENSIONS, force_n: float = DEFAULT_FORCE_N,
    push_s: float = 0.3, settle_s: float = 0.3, after_s: float = 0.4,
    stiff_tension: float = STIFF_TENSION, timestep_s: float = 0.002,
    servo_mode: str = "current",
) -> CalibrationChart:
    """Measure the calibration chart of each joint (default: every joint not in the lower
    body) at each tension; see the module docstring for the protocol. A floating base is
    pinned at the model's standing pose first (:func:`pinned_base`), as on a torso stand."""
    sim = robot.copy() if isinstance(robot, SimModel) else build_sim_model(
        robot, servo_mode=servo_mode)
    root_name = ""
    if sim.floating_base:  # the thesis calibrates its torso skeleton: pin the base
        sim, root_name = pinned_base(sim)
    root = sim.model.body(root_name).id if root_name else 0
    rm = sim.robot
    sk = rm.skeleton
    chosen = [d.name for d in sk.dofs if d.zone != "lower_body"] if joints is None else list(
        joints)
    for joint in chosen:
        sk.dof(joint)
    if not chosen:
        raise bad_argument("joints", joints, "at least one joint to calibrate")
    tens = np.asarray(tensions, dtype=np.float64)
    if tens.ndim != 1 or tens.size == 0 or np.any(tens <= 0):
        raise bad_argument("tensions", tensions, "positive tensions in N.m/rad")
    m = sim.model
    m.opt.timestep = timestep_s
    n_d = sim.n_dofs
    pose = np.array([d.rest_rad for d in sk.dofs])
    for name, val in CALIBRATION_POSE.items():
        if name in sk.dof_index_map:
            pose[sk.dof_index_map[name]] = val
    d = mujoco.MjData(m)
    qpos0 = np.array(m.qpos0)
    qpos0[rm.qpos_adr] = pose
    tau = external_torque_rne(m, d, qpos0)[rm.dof_adr]
    mujoco.mj_kinematics(m, d)
    mujoco.mj_comPos(m, d)
    lever_g = gravity_lever(m, d, rm.joint_ids)
    root_xpos = np.array(d.xpos[root])
    lo, hi = sk.theta_low_rad, sk.theta_high_rad
    deflection = np.full((len(chosen), tens.size), np.nan)
    unstable = np.zeros((len(chosen), tens.size), dtype=bool)
    saturated = np.zeros_like(unstable)
    effectors: list[str] = []
    levers = np.zeros(len(chosen))
    n_settle = round(settle_s / timestep_s)
    n_push = round(push_s / timestep_s)
    n_after = round(after_s / timestep_s)
    stall = sim.stall_torque_nm
    drift_m = 0.0
    for a, name in enumerate(chosen):
        j = sk.dof_index_map[name]
        d.qpos[:] = qpos0
        mujoco.mj_kinematics(m, d)
        push = _push_point(sim, d, name)
        body = push.body
        axis = np.array(d.xaxis[rm.joint_ids[j]])
        rot = np.array(d.xmat[body]).reshape(3, 3)
        point = np.array(d.xpos[body]) + rot @ push.point_local
        perp = np.cross(axis, point - np.array(d.xanchor[rm.joint_ids[j]]))
        centre = 0.5 * (sk.dofs[j].lower_rad + sk.dofs[j].upper_rad)
        sign = 1.0 if pose[j] <= centre else -1.0
        force = sign * force_n * perp / float(np.linalg.norm(perp))
        effectors.append(push.site)
        levers[a] = push.lever_m
        for b, t_j in enumerate(tens):
            tension = np.full(n_d, stiff_tension)
            tension[j] = t_j
            kl, kh = isoangle_gains(pose, tension, lo, hi, tau)
            ctrl = np.concatenate((kl * lo + kh * hi, -tension, -0.1 * tension))
            unstable[a, b] = bool(lever_g.stiffness_nm_per_rad[j] >= t_j)
            mujoco.mj_resetData(m, d)
            d.qpos[:] = qpos0
            d.ctrl[:] = ctrl
            mujoco.mj_step(m, d, n_settle)
            q_start = float(d.qpos[rm.qpos_adr[j]])
            worst = 0.0
            peak_torque = 0.0
            for phase, steps in ((True, n_push), (False, n_after)):
                for _ in range(steps):
                    if phase:
                        here = (np.asarray(d.xpos[body])
                                + np.asarray(d.xmat[body]).reshape(3, 3) @ push.point_local)
                        d.xfrc_applied[body, :3] = force
                        d.xfrc_applied[body, 3:] = np.cross(here - np.asarray(d.xipos[body]),
                                                            force)
                    else:
                        d.xfrc_applied[body] = 0.0
                    mujoco.mj_step(m, d)
                    worst = max(worst, abs(float(d.qpos[rm.qpos_adr[j]]) - q_start))
                    if root_name:
                        drift_m = max(drift_m, float(np.linalg.norm(d.xpos[root] - root_xpos)))
                    peak_torque = max(peak_torque, abs(float(
                        d.actuator_force[sim.act_bias[j]] + d.actuator_force[sim.act_stiffness[j]]
                        + d.actuator_force[sim.act_damping[j]])))
            d.xfrc_applied[body] = 0.0
            deflection[a, b] = worst
            saturated[a, b] = peak_torque > stall[j]
    return CalibrationChart(robot=rm.name, joints=tuple(chosen), tensions=tens,
                            deflection_rad=deflection, unstable=unstable, saturated=saturated,
                            end_effector=tuple(effectors), lever_m=levers, force_n=force_n,
                            push_s=push_s, base_pinned=bool(root_name), root_body=root_name,
                            base_drift_m=drift_m)


def _tension_for(tensions: FloatArray, deflection: FloatArray, target: float
                 ) -> tuple[float, bool]:
    """Tension giving ``target`` deflection: log-log interpolation of the measured curve,
    a hyperbola (deflection x tension constant) beyond it. Returns (tension, extrapolated)."""
    ok = np.isfinite(deflection) & (deflection > 0)
    t, dfl = tensions[ok], deflection[ok]
    if t.size == 0:
        return math.nan, True
    order = np.argsort(dfl)
    lt, ld = np.log(t[order]), np.log(dfl[order])
    if dfl.min() <= target <= dfl.max() and t.size >= 2:
        return float(np.exp(np.interp(math.log(target), ld, lt))), False
    # beyond the measured range: from the nearest measured point along deflection = c / T
    k = int(np.argmin(np.abs(ld - math.log(target))))
    return float(np.exp(lt[k]) * np.exp(ld[k]) / target), True


def tension_scale(chart: CalibrationChart, levels: Mapping[str, float] = LEVELS
                  ) -> dict[str, dict[str, float]]:
    """Per joint, the tension (N.m/rad) of each named level (see :data:`LEVELS`)."""
    out: dict[str, dict[str, float]] = {}
    for a, joint in enumerate(chart.joints):
        use = ~chart.unstable[a]
        dfl = np.where(use, chart.deflection_rad[a], np.nan)
        out[joint] = {name: _tension_for(chart.tensions, dfl, target)[0]
                      for name, target in levels.items()}
    return out


def write_tension_scale(chart: CalibrationChart, path: Path, *,
                        levels: Mapping[str, float] = LEVELS) -> Path:
    """Write the normalised tension scale as TOML (the planner can read it later)."""
    scale = tension_scale(chart, levels)
    lines = [
        "# Normalised tension scale (thesis 6.3.5 calibration charts, chapter 10 future work):",
        "# per joint, the tension T = kL + kH in N.m/rad at which a firm push deflects it by",
        "# the level's angle. Written by aer_robot.sim.calibrate; see docs/rehearsal.md.",
        *([f"# The floating base was pinned: the free joint of {chart.root_body} held at the",
           "# model's standing pose (qpos0), the charts measured as on a torso stand."]
          if chart.base_pinned else []),
        "",
        "[calibration]",
        f'robot = "{chart.robot}"',
        f"force_n = {chart.force_n!r}",
        f"push_s = {chart.push_s!r}",
        "tensions_nm_per_rad = [" + ", ".join(repr(float(t)) for t in chart.tensions) + "]",
        "",
        "[levels]   # deflection (rad) under the push that defines each level",
        *[f"{k} = {v!r}" for k, v in levels.items()],
        "",
    ]
    for a, joint in enumerate(chart.joints):
        lines.append(f"[joint.{joint}]   # pushed at {chart.end_effector[a]}, lever "
                     f"{chart.lever_m[a]:.3f} m")
        for name, val in scale[joint].items():
            _, extrapolated = _tension_for(
                chart.tensions, np.where(~chart.unstable[a], chart.deflection_rad[a], np.nan),
                levels[name])
            note = "   # beyond the measured tensions (hyperbola)" if extrapolated else ""
            lines.append(f"{name} = {round(val, 4)!r}{note}")
        lines.append("")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def plot_calibration(chart: CalibrationChart, path: Path, *, columns: int = 4) -> Path:
    """One chart per joint: deflection (deg) against tension, log-log (Fig 6.21)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(chart.joints)
    rows = math.ceil(n / columns)
    fig, axes = plt.subplots(rows, min(columns, n), figsize=(3.6 * min(columns, n), 2.8 * rows),
                             squeeze=False)
    for ax in axes.ravel():
        ax.set_visible(False)
    for a, ax in enumerate(axes.ravel()[:n]):
        ax.set_visible(True)
        deg = np.degrees(chart.deflection_rad[a])
        ax.loglog(chart.tensions, deg, "o-", color="C0", ms=3)
        bad = chart.unstable[a] | chart.saturated[a]
        if bad.any():
            ax.loglog(chart.tensions[bad], deg[bad], "x", color="C3", ms=6,
                      label="unstable / saturated")
            ax.legend(fontsize=6)
        ax.set_title(f"{chart.joints[a]} (push at {chart.end_effector[a]})", fontsize=8)
        ax.set_xlabel("tension (N.m/rad)", fontsize=7)
        ax.set_ylabel("max deflection (deg)", fontsize=7)
        ax.tick_params(labelsize=6)
    fig.suptitle(f"calibration charts, {chart.force_n:g} N push for {chart.push_s:g} s "
                 f"({chart.robot})", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


__all__ = ["CALIBRATION_POSE", "DEFAULT_FORCE_N", "DEFAULT_TENSIONS", "LEVELS",
           "CalibrationChart", "calibration_chart", "pinned_base", "plot_calibration",
           "tension_scale", "write_tension_scale"]
