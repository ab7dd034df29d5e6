"""The MuJoCo robot models (sim/models/*.xml) against their robot configs (thesis 7.5, 7.7).

Each model must describe exactly the joints of its TOML, in TOML order, with the axes their
names imply, the servo dynamics of its class, the TOML limits applied, no self-contact at
the zero pose, feet on the floor, and (free-base robots) stand for 2 s under a joint PD.
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from aer_robot.errors import InputError, SkeletonError
from aer_robot.sim.models import RobotModel, load_robot_model, models_dir
from aer_robot.skeleton import find_robot_config, load_skeleton

ROBOTS = ("aer_humanoid", "aer_torso", "aer_small20")
FREE_BASE = ("aer_humanoid", "aer_small20")
MASS_RANGE_KG = {"aer_humanoid": (3.0, 5.0), "aer_torso": (1.5, 3.0), "aer_small20": (2.5, 3.5)}
# stall torque (N.m) and mass (kg): reference/dynamixel.md; XL330-M288 at 5 V, e-Manual
SERVO = {
    "XM430-W350": (4.1, 0.082),
    "XL430-W250": (1.5, 0.0572),
    "XL330-M288": (0.52, 0.018),
}
AXIS = {"pitch": (0.0, 1.0, 0.0), "roll": (1.0, 0.0, 0.0), "yaw": (0.0, 0.0, 1.0)}
UPPER_SITES = ("torso", "head_gaze", "l_hand", "r_hand", "l_shoulder", "r_shoulder")


def _toml(robot: str) -> dict[str, Any]:
    with find_robot_config(robot).open("rb") as f:
        return tomllib.load(f)


@pytest.fixture(scope="module", params=ROBOTS)
def rm(request: pytest.FixtureRequest) -> RobotModel:
    return load_robot_model(request.param)


@pytest.fixture(scope="module", params=FREE_BASE)
def legged(request: pytest.FixtureRequest) -> RobotModel:
    return load_robot_model(request.param)


def _stand_data(rm: RobotModel) -> Any:
    m = rm.model
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("stand").id)
    mujoco.mj_forward(m, d)
    return d


def _robot_contacts(m: Any, d: Any) -> list[tuple[str, str]]:
    """Contacts whose two geoms both belong to the robot (not the world body)."""
    out = []
    for c in d.contact[: d.ncon]:
        if m.geom_bodyid[c.geom1] != 0 and m.geom_bodyid[c.geom2] != 0:
            out.append((m.geom(c.geom1).name, m.geom(c.geom2).name))
    return out


# ----- structure ------------------------------------------------------------------------


def test_joints_and_order_match_toml(rm: RobotModel) -> None:
    toml_names = tuple(j["name"] for j in _toml(rm.name)["joint"])
    assert rm.joint_names == toml_names
    m = rm.model
    hinges = [m.joint(i).name for i in range(m.njnt)
              if m.jnt_type[i] == mujoco.mjtJoint.mjJNT_HINGE]
    assert tuple(hinges) == toml_names  # the body tree is written in TOML order
    for name, jid, qadr, dadr in zip(rm.joint_names, rm.joint_ids, rm.qpos_adr, rm.dof_adr,
                                     strict=True):
        assert m.joint(int(jid)).name == name
        assert m.jnt_qposadr[jid] == qadr and m.jnt_dofadr[jid] == dadr
    assert rm.floating_base == (rm.name in FREE_BASE)
    assert m.nq == len(toml_names) + (7 if rm.floating_base else 0)


def test_axes_are_the_ones_the_names_imply(rm: RobotModel) -> None:
    m = rm.model
    for name, jid in zip(rm.joint_names, rm.joint_ids, strict=True):
        np.testing.assert_allclose(m.jnt_axis[jid], AXIS[name.rsplit("_", 1)[1]], err_msg=name)
    d = _stand_data(rm)
    for b in range(1, m.nbody):  # every body frame aligned with the world at the zero pose
        np.testing.assert_allclose(d.xmat[b], np.eye(3).ravel(), atol=1e-12,
                                   err_msg=m.body(b).name)


def test_motors_in_toml_order_with_stall_torque(rm: RobotModel) -> None:
    m = rm.model
    assert rm.actuator_ids is not None
    np.testing.assert_array_equal(rm.actuator_ids, np.arange(rm.n_joints))
    for j, jid, aid in zip(_toml(rm.name)["joint"], rm.joint_ids, rm.actuator_ids, strict=True):
        stall = SERVO[j["servo_model"]][0]
        assert m.actuator(int(aid)).name == j["name"]
        assert m.actuator_gear[aid, 0] == 1.0
        np.testing.assert_allclose(m.actuator_ctrlrange[aid], [-stall, stall])
        assert m.actuator_ctrllimited[aid]
        np.testing.assert_allclose(m.jnt_actfrcrange[jid], [-stall, stall])
        assert m.jnt_actfrclimited[jid]


def test_servo_classes_and_masses(rm: RobotModel) -> None:
    """Joints of one servo model share its dynamics; each servo's box carries its mass."""
    m = rm.model
    spec = mujoco.MjSpec.from_file(str(rm.mjcf_path))  # keeps per-geom masses; MjModel does not
    per_model: dict[str, set[tuple[float, float, float]]] = {}
    for j, jid in zip(_toml(rm.name)["joint"], rm.joint_ids, strict=True):
        dof = m.jnt_dofadr[jid]
        dyn = (float(m.dof_damping[dof]), float(m.dof_armature[dof]),
               float(m.dof_frictionloss[dof]))
        per_model.setdefault(j["servo_model"], set()).add(dyn)
        assert min(dyn) > 0.0, j["name"]
        assert m.dof_armature[dof] >= 0.0025  # stable for explicit PD (reference/mujoco.md)
        geom = m.geom(f"srv_{j['name']}")
        assert geom.contype[0] == 0 and geom.conaffinity[0] == 0
        assert m.geom_group[geom.id] == 2
        assert spec.geom(geom.name).mass == SERVO[j["servo_model"]][1], j["name"]
    assert all(len(v) == 1 for v in per_model.values()), per_model
    srv = [m.geom(g).name for g in range(m.ngeom) if m.geom(g).name.startswith("srv_")]
    assert sorted(srv) == sorted(f"srv_{n}" for n in rm.joint_names)


def test_total_mass(rm: RobotModel) -> None:
    lo, hi = MASS_RANGE_KG[rm.name]
    assert lo <= rm.model.body_subtreemass[1] <= hi


def test_options_sites_and_cameras(rm: RobotModel) -> None:
    m = rm.model
    assert m.opt.timestep == 0.002
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert m.opt.impratio == 10.0
    for cam in ("front", "side"):
        assert m.camera(cam).id >= 0
    sites = UPPER_SITES + (("l_foot", "r_foot") if rm.floating_base else ())
    for s in sites:
        assert m.site(s).id >= 0
    assert m.geom("floor").friction[0] == 1.0


# ----- limits: one source of truth --------------------------------------------------------


def test_toml_limits_applied(rm: RobotModel) -> None:
    m = rm.model
    assert np.all(m.jnt_limited[rm.joint_ids] == 1)
    np.testing.assert_array_equal(m.jnt_range[rm.joint_ids, 0], rm.skeleton.lower_rad)
    np.testing.assert_array_equal(m.jnt_range[rm.joint_ids, 1], rm.skeleton.upper_rad)


def test_mjcf_carries_no_limits() -> None:
    for robot in ROBOTS:
        raw = mujoco.MjModel.from_xml_path(str(Path(str(models_dir())) / f"{robot}.xml"))
        assert not raw.jnt_limited.any(), robot


def test_mjcf_range_is_rejected(tmp_path: Path) -> None:
    text = (Path(str(models_dir())) / "aer_small20.xml").read_text()
    marker = '<joint name="neck_yaw" class="XM430-W350" axis="0 0 1"/>'
    assert marker in text
    (tmp_path / "aer_small20.xml").write_text(
        text.replace(marker, marker.replace("/>", ' range="-1 1"/>')))
    with pytest.raises(SkeletonError, match=r"neck_yaw.*range"):
        load_robot_model("aer_small20", mjcf_dir=tmp_path)


def test_toml_joint_missing_from_mjcf(tmp_path: Path) -> None:
    text = find_robot_config("aer_small20").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace('name = "neck_yaw"', 'name = "neck_yow"'))
    with pytest.raises(InputError, match=r"neck_yow.*did you mean 'neck_yaw'") as err:
        load_robot_model(bad)
    assert err.value.location.line > 0


def test_mjcf_joint_missing_from_toml(tmp_path: Path) -> None:
    text = find_robot_config("aer_small20").read_text()
    start = text.index('[[joint]]\nname = "neck_yaw"')
    end = text.index("[[joint]]", start + 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(text[:start] + text[end:])
    with pytest.raises(SkeletonError, match="neck_yaw"):
        load_robot_model(bad)


# ----- geometry at the zero pose ----------------------------------------------------------


def test_no_self_contact_at_zero_pose(rm: RobotModel) -> None:
    m = rm.model
    d = _stand_data(rm)
    assert _robot_contacts(m, d) == []
    np.testing.assert_array_equal(d.qpos, m.qpos0)  # keyframe "stand" is the default pose


def test_feet_on_floor(legged: RobotModel) -> None:
    m = legged.model
    d = _stand_data(legged)
    for foot in ("l_foot", "r_foot"):
        assert abs(d.site_xpos[m.site(foot).id, 2]) < 0.002, foot
        g = m.geom(foot).id  # the sole box: its lowest corner
        lowest = d.geom_xpos[g, 2] - np.abs(d.geom_xmat[g].reshape(3, 3)[2]) @ m.geom_size[g]
        assert abs(lowest) < 0.002, foot


def test_sign_conventions() -> None:
    """The thesis-facing signs: arm abduction, elbow flexion, knee, forward bow."""
    rm = load_robot_model("aer_humanoid")
    m = rm.model
    d = mujoco.MjData(m)

    def site_after(pose: dict[str, float], site: str) -> Any:
        d.qpos[:] = m.qpos0
        for joint, angle in pose.items():
            d.qpos[rm.qpos_adr[rm.joint_names.index(joint)]] = angle
        mujoco.mj_kinematics(m, d)
        return d.site_xpos[m.site(site).id].copy()

    rest = {s: site_after({}, s) for s in ("l_hand", "r_hand", "l_foot", "head_gaze")}
    assert site_after({"l_shoulder_roll": 0.5}, "l_hand")[1] > rest["l_hand"][1] + 0.05
    assert site_after({"r_shoulder_roll": -0.5}, "r_hand")[1] < rest["r_hand"][1] - 0.05
    assert site_after({"l_elbow_pitch": -1.0}, "l_hand")[0] > rest["l_hand"][0] + 0.05
    assert site_after({"l_shoulder_pitch": -1.0}, "l_hand")[0] > rest["l_hand"][0] + 0.1
    assert site_after({"l_knee_pitch": 1.0}, "l_foot")[0] < rest["l_foot"][0] - 0.05
    assert site_after({"l_hip_pitch": -1.0}, "l_foot")[0] > rest["l_foot"][0] + 0.1
    assert site_after({"abdomen_pitch": 0.5}, "head_gaze")[0] > rest["head_gaze"][0] + 0.05
    gaze = site_after({"neck_yaw": 0.5}, "head_gaze")
    assert gaze[1] > rest["head_gaze"][1] + 0.01  # turning left


# ----- dynamics ---------------------------------------------------------------------------


def test_free_base_robot_stands(legged: RobotModel) -> None:
    """2 s holding the zero pose with tau = kp (0 - q) - kd qdot on the motors."""
    kp_nm_per_rad, kd_nms_per_rad = 20.0, 0.5
    m = legged.model
    d = _stand_data(legged)
    assert legged.actuator_ids is not None
    act = legged.actuator_ids
    lo, hi = m.actuator_ctrlrange[act].T
    torso = m.site("torso").id
    root_body = m.jnt_bodyid[legged.root_joint_id]
    z0 = d.site_xpos[torso, 2]
    for _ in range(round(2.0 / m.opt.timestep)):
        q, qd = legged.joint_positions(d), legged.joint_velocities(d)
        d.ctrl[act] = np.clip(kp_nm_per_rad * (0.0 - q) - kd_nms_per_rad * qd, lo, hi)
        mujoco.mj_step(m, d)
        assert abs(d.site_xpos[torso, 2] - z0) < 0.03
        assert d.xmat[root_body, 8] > 0.95  # body z axis . world z
    assert np.abs(legged.joint_positions(d)).max() < 0.05


def _hold(rm: RobotModel, target: Any, kp_nm_per_rad: float, duration_s: float
          ) -> tuple[float, float]:
    """Start at ``target`` with the soles on the floor, PD towards it; (min dz, min upright)."""
    m = rm.model
    d = mujoco.MjData(m)
    rm.set_joint_positions(d, target)
    mujoco.mj_kinematics(m, d)
    d.qpos[2] -= min(d.site_xpos[m.site(f).id, 2] for f in ("l_foot", "r_foot"))
    mujoco.mj_forward(m, d)
    assert rm.actuator_ids is not None
    lo, hi = m.actuator_ctrlrange[rm.actuator_ids].T
    torso = m.site("torso").id
    z0, dz, up = d.site_xpos[torso, 2], 0.0, 1.0
    for _ in range(round(duration_s / m.opt.timestep)):
        q, qd = rm.joint_positions(d), rm.joint_velocities(d)
        d.ctrl[rm.actuator_ids] = np.clip(kp_nm_per_rad * (target - q) - 0.5 * qd, lo, hi)
        mujoco.mj_step(m, d)
        dz = min(dz, d.site_xpos[torso, 2] - z0)
        up = min(up, d.xmat[m.jnt_bodyid[rm.root_joint_id], 8])
    return dz, up


def test_crouch_needs_the_servos(legged: RobotModel) -> None:
    """A knee-bent stance loads the joints (the straight stance barely does): held under the
    PD, collapsed without it, so the standing check above is not vacuous."""
    target = np.zeros(legged.n_joints)
    for side in "lr":
        for joint, angle in (("hip_pitch", -0.25), ("knee_pitch", 0.5), ("ankle_pitch", -0.25)):
            target[legged.joint_names.index(f"{side}_{joint}")] = angle
    dz, up = _hold(legged, target, 20.0, 2.0)
    assert dz > -0.03 and up > 0.95
    dz, up = _hold(legged, target, 0.0, 2.0)
    assert dz < -0.1


# ----- robot configs ----------------------------------------------------------------------


def test_small20_has_no_spine_or_collars() -> None:
    sk = load_skeleton("aer_small20")
    assert len(sk.dofs) == 20
    for absent in ("abdomen_pitch", "abdomen_yaw", "chest_pitch", "l_collar_yaw",
                   "r_collar_roll", "neck_pitch", "l_wrist_pitch"):
        assert absent not in sk.dof_names
    assert sk.segment_parent["l_shoulder"] == "pelvis"
    assert sk.segment_parent["neck"] == "pelvis"
    assert sk.segment_depth["l_elbow"] == 2
    assert sk.signal_names == load_skeleton("aer_humanoid").signal_names
    humanoid = load_skeleton("aer_humanoid")
    for d in sk.dofs:  # shared names keep the humanoid's meaning and (but for the nod) limits
        if d.name != "head_pitch":
            assert humanoid.limits(d.name) == sk.limits(d.name), d.name


def test_torso_config_is_the_humanoid_upper_body() -> None:
    humanoid = {j["name"]: j for j in _toml("aer_humanoid")["joint"]}
    torso = _toml("aer_torso")
    assert len(torso["joint"]) == 27
    for j in torso["joint"]:
        assert j == humanoid[j["name"]], j["name"]
    assert "signal" not in torso
    assert torso["robot"]["floating_base"] is False


def test_torso_model_is_the_humanoid_upper_body() -> None:
    h = load_robot_model("aer_humanoid").model
    t = load_robot_model("aer_torso").model
    for b in range(1, t.nbody):
        name = t.body(b).name
        hb = h.body(name).id
        if name == "pelvis":
            continue  # the torso's pelvis is bolted down and carries no hip servos
        for attr in ("body_mass", "body_inertia", "body_ipos", "body_iquat", "body_pos"):
            np.testing.assert_allclose(getattr(t, attr)[b], getattr(h, attr)[hb],
                                       err_msg=f"{name} {attr}")
        np.testing.assert_allclose(t.body_subtreemass[b], h.body_subtreemass[hb])
    for j in range(t.njnt):
        hj = h.joint(t.joint(j).name).id
        for attr in ("jnt_axis", "jnt_pos", "jnt_actfrcrange"):
            np.testing.assert_allclose(getattr(t, attr)[j], getattr(h, attr)[hj])
        for attr in ("dof_damping", "dof_armature", "dof_frictionloss"):
            assert getattr(t, attr)[t.jnt_dofadr[j]] == getattr(h, attr)[h.jnt_dofadr[hj]]


@pytest.mark.parametrize("robot", ROBOTS)
def test_hardware_keys(robot: str) -> None:
    cfg = _toml(robot)
    bus = cfg["bus"]
    assert bus["protocol"] == 2 and bus["baud_bps"] > 0
    assert bus["return_delay_us"] >= 0 and bus["control_rate_hz"] > 0
    ids = [j["servo_id"] for j in cfg["joint"]]
    assert len(set(ids)) == len(ids) and all(0 <= i <= 252 for i in ids)
    for j in cfg["joint"]:
        assert j["servo_model"] in SERVO
        assert j["direction"] in (1, -1)
        assert isinstance(j["zero_offset_rad"], float)
