"""``aer robot check``: a robot config checked against its model (thesis 7.5: rehearse on a body
that is what the config says).

Each problem is one line naming what is wrong and its fix: the config or model does not load;
a site the project expects is missing; a role the shipped scenes use has no joint or
substitute; a joint's rest angle or limits do not contain zero; moving a role by +0.3 rad
moves its limb the wrong way for the role (an elbow that bends backward, a shoulder pitch that
lifts the arm backward, a knee that bends forward: a sign to flip); a joint without a servo.
``--sheet OUT.png`` renders the rest pose and each role moved by +0.3 rad, labelled, so an
eye can confirm every sign.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np

from aer_robot.errors import AerError
from aer_robot.sim.robot_import.roles import SITES, roles, substituted_thesis_dofs

#: the test angle of the check and the sheet (rad)
PROBE_RAD: Final = 0.3
#: role -> (site that moves, world axis, expected sign of its motion for +PROBE_RAD)
_EXPECT: Final[dict[str, tuple[str, int, int]]] = {
    # +pitch about y: a hanging arm swings backward (-x), a hanging foot backward
    "shoulder_pitch": ("hand", 0, -1), "hip_pitch": ("foot", 0, -1),
    # the elbow's flexion is negative (the forearm comes forward): + moves the hand back
    "elbow_pitch": ("hand", 0, -1),
    # the knee's flexion is positive: the foot goes back
    "knee_pitch": ("foot", 0, -1),
}


def _roll_sign(role: str) -> tuple[str, int, int] | None:
    # +roll about x: the left arm/leg lifts out to the left (+y), the right one inward (+y)
    if role.endswith("shoulder_roll"):
        return ("hand", 1, 1)
    if role.endswith("hip_roll"):
        return ("foot", 1, 1)
    return None


def check_robot(robot: str, *, sheet: Path | None = None,
                notes: list[str] | None = None) -> list[str]:
    """The problems of a robot config, each with its fix (empty: none found). What is not
    a problem but worth knowing (roles the robot lacks) goes to ``notes``."""
    from aer_robot.sim.models import load_robot_model

    try:
        rm = load_robot_model(robot)
    except AerError as exc:
        return [f"{robot}: does not load: {exc} (fix the line named, or re-run aer robot "
                "import)"]
    problems: list[str] = []
    m = rm.model
    for site in SITES:
        if site == "torso":
            continue
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site) < 0:
            problems.append(f"{robot}: no site {site!r}: add a [[site]] name = \"{site}\" "
                            "body = ... pos = [...] (docs/formats.md, 'An imported robot')")
    present = set(rm.joint_names) & set(roles())
    _, unserved = substituted_thesis_dofs(present)
    if unserved and notes is not None:
        notes.append(f"{robot}: roles without a joint or a substitute: "
                        f"{', '.join(unserved)} (the scenes' entries for them are not "
                        "performed; map a model joint to them if it has one)")
    sk = rm.skeleton
    for dof in sk.dofs:
        if not dof.lower_rad <= 0.0 <= dof.upper_rad:
            problems.append(f"{robot}: {dof.name}'s limits {dof.lower_rad:.2f}..{dof.upper_rad:.2f}"
                            " exclude the zero pose: check model_zero_rad and the limits")
    problems += _probe(rm, str(robot))
    problems += _servos(rm, str(robot))
    if sheet is not None:
        write_sheet(rm, sheet)
    return problems


def _site_pos(m: Any, d: Any, name: str) -> np.ndarray | None:
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, name)
    return None if sid < 0 else np.array(d.site_xpos[sid])


def _probe(rm: Any, robot: str) -> list[str]:
    m = rm.model
    d = mujoco.MjData(m)
    out: list[str] = []
    for i, name in enumerate(rm.joint_names):
        base = name[2:] if name[:2] in ("l_", "r_") else name
        expect = _EXPECT.get(base) or _roll_sign(name)
        if expect is None:
            continue
        d.qpos[:] = m.qpos0
        mujoco.mj_kinematics(m, d)
        axis = np.array(d.xaxis[rm.joint_ids[i]])
        if base == "elbow_pitch" and abs(axis[0]) > abs(axis[1]):
            # a sideways elbow: its flexion (negative) brings the hand in, + takes it out
            expect = ("hand", 1, 1 if name[0] == "l" else -1)
        site = f"{name[0]}_{expect[0]}"
        d.qpos[:] = m.qpos0
        mujoco.mj_kinematics(m, d)
        before = _site_pos(m, d, site)
        d.qpos[rm.qpos_adr[i]] += PROBE_RAD
        mujoco.mj_kinematics(m, d)
        after = _site_pos(m, d, site)
        if before is None or after is None:
            continue
        moved = float((after - before)[expect[1]])
        if abs(moved) > 1e-4 and math.copysign(1, moved) != expect[2]:
            out.append(f"{robot}: {name} +{PROBE_RAD} rad moves {site} "
                       f"{'+-'[moved < 0]}{'xyz'[expect[1]]} ({moved * 1000:+.0f} mm), the "
                       f"role's positive direction is {'+-'[expect[2] < 0]}"
                       f"{'xyz'[expect[1]]}: flip its model_sign (and direction)")
    return out


def _servos(rm: Any, robot: str) -> list[str]:
    from aer_robot.sim.servos import joint_servo_models

    models = joint_servo_models(rm.config_path, rm.joint_names)
    lacking = [n for n, s in zip(rm.joint_names, models, strict=True) if s is None]
    if lacking:
        return [f"{robot}: joints without servo_model: {', '.join(lacking)} (add servo_id and "
                "servo_model, or re-import with --servos / --servo-model)"]
    return []


def write_sheet(rm: Any, path: Path, *, width: int = 240, height: int = 240) -> Path:
    """The rest pose and each joint moved by +0.3 rad, one labelled picture each."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aer_robot.sim.errors import SimError

    m = rm.model
    d = mujoco.MjData(m)
    try:
        renderer = mujoco.Renderer(m, height=height, width=width)
    except (ImportError, RuntimeError, AttributeError, mujoco.FatalError) as exc:
        raise SimError(f"cannot open an offscreen GL context ({exc}); set MUJOCO_GL=egl"
                       ) from None
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.azimuth, cam.elevation = 150.0, -10.0
    poses: list[tuple[str, int | None]] = [("rest", None)] + [
        (f"{n} +{PROBE_RAD}", i) for i, n in enumerate(rm.joint_names)]
    images = []
    try:
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        for _, i in poses:
            d.qpos[:] = m.qpos0
            if i is not None:
                d.qpos[rm.qpos_adr[i]] += PROBE_RAD
            mujoco.mj_forward(m, d)
            com = np.array(d.subtree_com[0])
            cam.lookat[:] = com
            cam.distance = max(0.5, 3.0 * float(com[2]) + 0.3)
            renderer.update_scene(d, camera=cam)
            images.append(np.array(renderer.render()))
    finally:
        renderer.close()
    columns = 6
    rows = math.ceil(len(images) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * width / 100, rows * height / 100),
                             dpi=100, squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, img, (label, _) in zip(axes.ravel(), images, poses, strict=False):
        ax.imshow(img)
        ax.set_title(label, fontsize=7)
    fig.suptitle(f"{rm.name}: rest pose and each joint at +{PROBE_RAD} rad", fontsize=9)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


__all__ = ["PROBE_RAD", "check_robot", "write_sheet"]
