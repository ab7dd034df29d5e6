"""Kinematic and dynamic rehearsal of the greeting scene, the validation report, the verdict
store, the report directory and the calibration charts (thesis 6.3.5, 7.5, 7.7)."""

from __future__ import annotations

import itertools
import json
import tomllib
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

from aer_robot.brep import BRep, ControlParam
from aer_robot.mpi import Planner
from aer_robot.scene import load_scene
from aer_robot.sim.calibrate import LEVELS, calibration_chart, plot_calibration, write_tension_scale
from aer_robot.sim.errors import SimError
from aer_robot.sim.models import load_robot_model
from aer_robot.sim.rehearsal import FunctionController, Rehearsal, SimState
from aer_robot.sim.render import write_report_dir
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.testbench import Move, limb_plan, limb_robot
from aer_robot.sim.validate import ValidationReport, validate
from aer_robot.sim.validation_store import (
    ENV_DIR,
    find_verdict,
    record_verdict,
    robot_config_hash,
    validation_dir,
)
from aer_robot.skeleton import load_skeleton

REPORT_KEYS = {"format", "validated", "plan_hash", "robot", "robot_hash", "mode", "metrics",
               "checks", "warnings"}
CHECKS = {"joint_limits", "torque_saturation", "joint_speed", "self_collision", "balance",
          "fall", "foot_slip", "tracking", "low_gain", "motion"}


@pytest.fixture(scope="module")
def greeting() -> BRep:
    return Planner().plan(load_scene("greeting"))


@pytest.fixture(scope="module")
def dynamic(greeting: BRep) -> Rehearsal:
    return rehearse(greeting, "aer_humanoid", "dynamic")


@pytest.fixture(scope="module")
def dynamic_report(dynamic: Rehearsal) -> ValidationReport:
    return validate(dynamic)


def test_kinematic_rehearsal_tracks_the_plan_exactly(greeting: BRep) -> None:
    r = rehearse(greeting, "aer_humanoid", "kinematic")
    assert np.array_equal(r.q_rad, r.q_plan_rad)
    assert np.array_equal(r.q_rad, greeting.sample(r.t_s).value[:, :len(r.dof_names)])
    # the free base is placed so that the planted feet do not move
    assert np.ptp(r.foot_pos_m, axis=0).max() < 1e-9
    assert r.foot_pos_m[:, :, 2] == pytest.approx(0.0, abs=1e-9)
    # (its speed is a benchmark figure, benchmarks/bench_rehearsal.py, not a test)
    report = validate(r)
    assert report.validated, report.summary()
    assert report.check("tracking").figures["max_error_rad"] == 0.0
    assert not report.check("torque_saturation").applicable


def test_dynamic_rehearsal_of_the_greeting_stands_and_validates(
        dynamic: Rehearsal, dynamic_report: ValidationReport) -> None:
    r, report = dynamic, dynamic_report
    assert report.check("fall").ok, report.summary()
    assert report.validated, report.summary()
    assert r.mode == "dynamic" and r.ground == "sticky" and r.actuator == "antagonistic"
    n, n_d = r.t_s.size, len(r.dof_names)
    for arr in (r.q_plan_rad, r.q_rad, r.qdot_rad_s, r.torque_nm, r.k_low, r.k_high):
        assert arr.shape == (n, n_d)
    assert r.frame_qpos.shape == (r.frame_t_s.size, r.model.nq)
    assert len(r.support_polygons) == r.frame_t_s.size
    assert all(len(p) >= 3 for p in r.support_polygons)
    # torques within the stall clamp after it, and the plan followed roughly
    assert np.all(np.abs(r.torque_applied_nm) <= r.sim.stall_torque_nm + 1e-9)
    assert report.check("tracking").figures["max_rms_rad"] < 0.3
    assert r.meta["stance_hold"] and r.meta["stance_tension_nm_per_rad"] > 4.0


def test_report_json_has_the_required_keys(dynamic_report: ValidationReport) -> None:
    data = json.loads(dynamic_report.dumps())
    assert set(data) >= REPORT_KEYS
    assert {c["name"] for c in data["checks"]} == CHECKS
    for c in data["checks"]:
        assert {"name", "ok", "severity", "threshold", "message"} <= set(c)
    assert data["metrics"]["realtime_factor"] > 1.0
    assert data["mode"] == "dynamic" and data["robot"] == "aer_humanoid"
    assert len(data["plan_hash"]) == 64 and len(data["robot_hash"]) == 64


def test_verdict_store_round_trips(dynamic: Rehearsal, dynamic_report: ValidationReport,
                                   tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(ENV_DIR, str(tmp_path / "verdicts"))
    assert validation_dir() == tmp_path / "verdicts"
    rm = load_robot_model("aer_humanoid")
    robot_hash = robot_config_hash(rm.config_path, rm.mjcf_path)
    assert robot_hash == dynamic.robot_hash
    assert find_verdict(dynamic.plan_hash, robot_hash) is None
    # the fixture rehearses on sticky ground: kept for exploration, never validated
    path = record_verdict(dynamic.plan_hash, robot_hash, dynamic_report.to_json())
    assert path.parent == tmp_path / "verdicts"
    sticky = find_verdict(dynamic.plan_hash, robot_hash)
    assert sticky is not None and sticky["validated"] is False
    assert sticky["exploration"]["dynamic:sticky"] == json.loads(dynamic_report.dumps())
    floor = dict(dynamic_report.to_json(), ground="floor")
    record_verdict(dynamic.plan_hash, robot_hash, floor)
    found = find_verdict(dynamic.plan_hash, robot_hash)
    assert found is not None
    assert found["validated"] is True and found["ground"] == "floor"
    assert found["reports"]["dynamic"] == json.loads(json.dumps(floor))
    # a kinematic report joins the record without changing the (dynamic) verdict
    kin = dict(dynamic_report.to_json(), mode="kinematic", validated=False)
    record_verdict(dynamic.plan_hash, robot_hash, kin)
    again = find_verdict(dynamic.plan_hash, robot_hash)
    assert again is not None and again["validated"] is True
    assert set(again["reports"]) == {"dynamic", "kinematic"}
    # another robot configuration has no verdict
    assert find_verdict(dynamic.plan_hash, "0" * 64) is None
    with pytest.raises(SimError):
        find_verdict("not-a-hash", robot_hash)


def test_report_directory(dynamic: Rehearsal, dynamic_report: ValidationReport,
                          tmp_path: Path) -> None:
    paths = write_report_dir(dynamic, dynamic_report, tmp_path / "out", video=False)
    for name in ("report", "summary", "tracking", "gains", "balance", "contact_sheet"):
        assert paths[name].is_file() and paths[name].stat().st_size > 0, name
    assert json.loads(paths["report"].read_text())["validated"] is True
    assert "VALIDATED" in paths["summary"].read_text()


def test_video(tmp_path: Path) -> None:
    """A short rehearsal renders to an MP4 (imageio-ffmpeg, EGL)."""
    pytest.importorskip("imageio_ffmpeg")
    from aer_robot.sim.render import write_video

    rm = limb_robot(tmp_path, zero="down")
    r = rehearse(limb_plan(rm, [Move(0.0, 0.4, 1.0, 50.0, 50.0)]), rm, "dynamic", settle_s=0.0)
    path = write_video(r, tmp_path / "limb.mp4", width=160, height=120, fps=25.0)
    assert path.stat().st_size > 1000


def test_plain_floor_stands_too(greeting: BRep) -> None:
    r = rehearse(greeting, "aer_humanoid", "dynamic", ground="floor", end_s=4.0)
    report = validate(r)
    assert report.check("fall").ok and report.check("foot_slip").ok, report.summary()
    assert report.check("balance").ok


def test_control_params_and_reactive_controllers_override_the_plan(tmp_path: Path) -> None:
    """7.2 / 7.5: a ControlParam in the BRep and one returned by a reactive controller take
    over their step; the controller sees the state every control step."""
    rm = limb_robot(tmp_path, zero="down")
    plan = limb_plan(rm, [Move(0.0, 0.5, 0.5, 50.0, 50.0, hold_s=0.5)])
    lo, hi = float(rm.skeleton.theta_low_rad[0]), float(rm.skeleton.theta_high_rad[0])
    plan.set_control_params("shoulder", 100, ControlParam(0.1, 7.0, 3.0, 1.0, lo, hi))
    seen: list[float] = []

    def hook(t_s: float, state: SimState) -> Mapping[str, ControlParam] | None:
        seen.append(t_s)
        if state.step == 200:
            return {"shoulder": ControlParam(0.2, 11.0, 13.0, 2.0, lo, hi)}
        return None

    r = rehearse(plan, rm, "dynamic", settle_s=0.0, controllers=[FunctionController(hook)])
    assert len(seen) == r.t_s.size and seen[:2] == [0.0, 0.002]
    assert (r.k_low[100, 0], r.k_high[100, 0], r.k_damping[100, 0]) == (7.0, 3.0, 1.0)
    assert (r.k_low[200, 0], r.k_high[200, 0], r.k_damping[200, 0]) == (11.0, 13.0, 2.0)
    expected = 11.0 * (lo - r.q_rad[200, 0]) + 13.0 * (hi - r.q_rad[200, 0]) \
        - 2.0 * r.qdot_rad_s[200, 0]
    assert r.torque_nm[200, 0] == pytest.approx(expected)
    assert r.tension[150, 0] == pytest.approx(50.0)


def test_bad_arguments_are_named(greeting: BRep) -> None:
    with pytest.raises(SimError, match="mode"):
        rehearse(greeting, "aer_humanoid", "dynamc")
    with pytest.raises(SimError, match="control_rate_hz"):
        rehearse(greeting, "aer_humanoid", control_rate_hz=300.0)
    with pytest.raises(SimError, match="aer_torso"):
        rehearse(greeting, "aer_torso")
    with pytest.raises(SimError, match="compensation"):
        rehearse(greeting, "aer_humanoid", compensation={"arms": "sometimes"})
    bad = Planner().plan(load_scene("greeting"))
    bad.meta["shoves"] = [{"body": "tail", "force_n": [1, 0, 0], "start_s": 0.1,
                           "duration_s": 0.1}]
    with pytest.raises(SimError, match="tail"):
        rehearse(bad, "aer_humanoid", end_s=0.2, settle_s=0.0)


def test_calibration_chart_and_tension_scale(tmp_path: Path) -> None:
    """6.3.5: deflection under a firm push falls with tension, roughly as 1/T (Fig 6.21);
    the tension scale rises from very loose to very tense and is valid TOML."""
    chart = calibration_chart("aer_torso", joints=["l_elbow_pitch", "neck_pitch"],
                              tensions=(1.0, 4.0, 16.0))
    assert chart.deflection_rad.shape == (2, 3)
    assert np.all(np.diff(chart.deflection_rad, axis=1) < 0)
    ratio = chart.deflection_rad[:, 1] / chart.deflection_rad[:, 2]
    assert np.all((ratio > 2.5) & (ratio < 5.0))  # 4x the tension: about 1/4 the deflection
    path = write_tension_scale(chart, tmp_path / "scale.toml")
    data = tomllib.loads(path.read_text())
    assert data["calibration"]["force_n"] == chart.force_n
    for joint in chart.joints:
        values = [data["joint"][joint][k] for k in LEVELS]
        assert all(a < b for a, b in itertools.pairwise(values))
    assert plot_calibration(chart, tmp_path / "chart.png").stat().st_size > 0
    # a floating base is pinned at its standing pose (issue 12.9): as aer_torso, its upper body
    pinned = calibration_chart("aer_humanoid", joints=["l_elbow_pitch"], tensions=(1.0, 4.0))
    assert pinned.base_pinned
    np.testing.assert_allclose(pinned.deflection_rad[0], chart.deflection_rad[0, :2], rtol=0.02)


def test_skeleton_mismatch_is_reported() -> None:
    plan = BRep(load_skeleton("aer_small20"))
    with pytest.raises(SimError, match="aer_small20"):
        rehearse(plan, "aer_humanoid")


def test_kinematic_mode_takes_override_values(tmp_path: Path) -> None:
    """The kinematic simulator receives DOF values (7.5): ControlParam values and reactive
    controllers' values replace the plan's at their frames."""
    rm = limb_robot(tmp_path, zero="down")
    plan = limb_plan(rm, [Move(0.0, 1.0, 0.5, 50.0, 50.0)])
    lo, hi = float(rm.skeleton.theta_low_rad[0]), float(rm.skeleton.theta_high_rad[0])
    plan.set_control_params("shoulder", 250, ControlParam(-0.3, 1.0, 1.0, 0.1, lo, hi))

    def hook(t_s: float, state: SimState) -> Mapping[str, ControlParam] | None:
        return {"shoulder": ControlParam(0.7, 1.0, 1.0, 0.1, lo, hi)} if state.step == 400 \
            else None

    r = rehearse(plan, rm, "kinematic", controllers=[FunctionController(hook)])
    i250, i400 = np.searchsorted(r.t_s, [0.5, 0.8])
    assert r.q_rad[i250, 0] == -0.3 and r.q_plan_rad[i250, 0] != -0.3
    assert r.q_rad[i400, 0] == 0.7
    others = np.ones(r.t_s.size, dtype=bool)
    others[[i250, i400]] = False
    assert np.array_equal(r.q_rad[others], r.q_plan_rad[others])
