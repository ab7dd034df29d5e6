"""The thesis's feedback balance controller (7.5.1, eqs 7.3-7.4) on the plain floor (7.7
PlaneGround): the greeting and the shove scenes stand, a push the controller survives and a
larger one it does not, the friction key, and the verdict's ground."""

from __future__ import annotations

import copy
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aer_robot.brep import BRep
from aer_robot.errors import InputError
from aer_robot.planning import plan_scene
from aer_robot.sim.balance_control import BalanceReactive, FeedbackBalance, balance_controllers
from aer_robot.sim.sim_model import build_sim_model, floor_friction
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.validate import validate
from aer_robot.sim.validation_store import find_verdict, record_verdict
from aer_robot.skeleton import find_robot_config


def _pushed(scene: str, force_n: tuple[float, float, float]) -> BRep:
    """The scene with its torso shove replaced by ``force_n`` for 0.2 s at 1.5 s."""
    brep = copy.deepcopy(plan_scene(scene, [], [], None))
    (shove,) = brep.meta["shoves"]
    assert shove["body"] == "torso" and shove["duration_s"] == pytest.approx(0.2)
    shove["force_n"] = list(force_n)
    return brep


def _floor(brep: BRep, controlled: bool = True) -> object:
    ctl = balance_controllers(brep, "aer_humanoid", "dynamic", "floor") if controlled else []
    return rehearse(brep, "aer_humanoid", "dynamic", ground="floor", controllers=ctl)


def test_the_floor_gets_the_feedback_controller_and_sticky_the_kinematic_one() -> None:
    brep = plan_scene("greeting", [], [], None)
    (fb,) = balance_controllers(brep, "aer_humanoid", "dynamic", "floor")
    (kin,) = balance_controllers(brep, "aer_humanoid", "dynamic", "sticky")
    assert isinstance(fb, FeedbackBalance) and isinstance(kin, BalanceReactive)
    assert fb.rate_hz == 100.0  # its own rate, not the 500 Hz control loop
    assert balance_controllers(brep, "aer_humanoid", "kinematic", "floor") == []


def test_greeting_validates_on_the_plain_floor_with_the_controller() -> None:
    r = _floor(plan_scene("greeting", [], [], None))
    report = validate(r)  # type: ignore[arg-type]
    assert report.ground == "floor" and report.for_streamer, report.summary()
    assert report.check("balance").figures["min_margin_m"] > 0.03
    assert report.check("foot_slip").ok and report.check("fall").ok


def test_com_follows_the_balance_signal_on_the_floor(tmp_path: Path) -> None:
    scene = tmp_path / "lean.scene"
    scene.write_text("robot aer_humanoid\ntrack t\n  0 lean_left\n")
    brep = plan_scene(str(scene), [], [], None)
    with_ctl = _floor(brep)
    without = _floor(brep, controlled=False)
    hold = (with_ctl.frame_t_s > 1.4) & (with_ctl.frame_t_s < 1.8)  # type: ignore[attr-defined]
    want = brep.sample(with_ctl.frame_t_s[hold]).column("balance_y_m")  # type: ignore[attr-defined]
    got = with_ctl.com_m[hold, 1] - with_ctl.com_m[0, 1]  # type: ignore[attr-defined]
    free = without.com_m[hold, 1] - without.com_m[0, 1]  # type: ignore[attr-defined]
    # measured: within 2.5 mm of the 20 mm request with the controller, 10 mm short without
    assert np.all(np.abs(got - want) < 0.004), got
    assert np.mean(np.abs(free - want)) > 2 * np.mean(np.abs(got - want))
    assert validate(with_ctl).validated  # type: ignore[arg-type]


@pytest.mark.parametrize("scene", ["shove_braced", "shove_loose"])
def test_a_3_newton_push_from_behind_is_survived_on_the_floor(scene: str) -> None:
    """0.6 N.s at the chest from behind (3 N for 0.2 s): the robot stays up, both feet
    flat (the balance check), no slip."""
    report = validate(_floor(_pushed(scene, (3.0, 0.0, 0.0))))  # type: ignore[arg-type]
    assert report.validated and report.for_streamer, report.summary()
    (push,) = report.check("balance").figures["push_responses"]
    assert push["frames_outside"] == 0, report.summary()


def test_without_the_controller_the_braced_robot_lifts_its_heels() -> None:
    """The COM leaves the support (heels up) during the push; the robot settles back, so the
    balance check reads it as a recovered push response (sim/shove_response.py)."""
    report = validate(_floor(_pushed("shove_braced", (3.0, 0.0, 0.0)),  # type: ignore[arg-type]
                             controlled=False))
    (push,) = report.check("balance").figures["push_responses"]
    assert push["frames_outside"] > 0 and push["worst_margin_m"] < 0.0, report.summary()


def test_a_6_newton_push_from_behind_topples_it_even_with_the_controller() -> None:
    """Twice the impulse (1.2 N.s): true balance control in the thesis's sense, the
    character falls when the controller fails (7.5.1)."""
    report = validate(_floor(_pushed("shove_braced", (6.0, 0.0, 0.0))))  # type: ignore[arg-type]
    assert not report.check("fall").ok, report.summary()
    assert not report.validated


def test_the_shipped_sideways_shove_lifts_a_foot_on_the_floor() -> None:
    """The shipped scenes' 7.3 N push (2 N forward, 7 N to the right, at the chest ~0.45 m
    up) tips the body over the right foot's outer edge: its moment exceeds M g times half
    the stance width, whatever the ankles do (docs/demos.md). It stays up (no fall); the
    foot placement (an extension of 7.5.1) brings the lifted foot down within foot_slip's
    5 mm of where it stood (1.7 mm), so the push response is a recovery."""
    brep = plan_scene("shove_braced", [], [], None)
    r = _floor(brep)
    report = validate(r)  # type: ignore[arg-type]
    assert not np.all(r.foot_in_contact), "no foot lifted"  # type: ignore[attr-defined]
    (push,) = report.check("balance").figures["push_responses"]
    assert push["recovered"] and push["feet_moved_m"] < 0.005, report.summary()
    assert report.validated, report.summary()


def test_friction_comes_from_the_robot_config(tmp_path: Path) -> None:
    src = find_robot_config("aer_humanoid")
    assert floor_friction(src) == 1.0
    text = src.read_text(encoding="utf-8")
    slippery = tmp_path / "slippery.toml"
    slippery.write_text(text.replace("friction = 1.0", "friction = 0.25")
                        .replace('scale_file = "', f'scale_file = "{src.parent.as_posix()}/'),
                        encoding="utf-8")
    assert build_sim_model("aer_humanoid").model.geom_friction[
        build_sim_model("aer_humanoid").floor_geoms, 0] == pytest.approx(1.0)
    sim = build_sim_model(str(slippery))
    assert sim.model.geom_friction[sim.floor_geoms, 0] == pytest.approx(0.25)
    for k, bad in enumerate(("0.0", "-1", "nan", "inf", '"rough"', "true")):
        broken = tmp_path / f"bad{k}.toml"
        broken.write_text(text.replace("friction = 1.0", f"friction = {bad}")
                          .replace('scale_file = "', f'scale_file = "{src.parent.as_posix()}/'),
                          encoding="utf-8")
        line = next(i for i, s in enumerate(broken.read_text().splitlines(), 1)
                    if s.startswith("friction ="))
        with pytest.raises(InputError, match=rf"bad{k}.toml:{line}: .*\[ground\] friction"):
            floor_friction(broken)


def test_a_sticky_ground_verdict_never_validates_for_the_streamer(tmp_path: Path) -> None:
    brep = plan_scene("greeting", [], [], None)
    r = rehearse(brep, "aer_humanoid", "dynamic", ground="sticky", end_s=1.0)
    report = validate(r)
    assert report.validated and not report.for_streamer
    assert "not a verdict for the streamer" in report.summary()
    record_verdict(r.plan_hash, r.robot_hash, report.to_json(), directory=tmp_path)
    rec = find_verdict(r.plan_hash, r.robot_hash, directory=tmp_path)
    assert rec is not None and rec["validated"] is False and rec["ground"] is None
    assert "dynamic:sticky" in rec["exploration"] and "dynamic" not in rec["reports"]
    floor = validate(rehearse(brep, "aer_humanoid", "dynamic", ground="floor", end_s=1.0))
    record_verdict(r.plan_hash, r.robot_hash, floor.to_json(), directory=tmp_path)
    rec = find_verdict(r.plan_hash, r.robot_hash, directory=tmp_path)
    assert rec is not None and rec["validated"] is True and rec["ground"] == "floor"


def test_cli_rehearse_defaults_to_the_plain_floor(tmp_path: Path) -> None:
    env_dir = tmp_path / "v"
    out = subprocess.run(
        [sys.executable, "-m", "aer_robot.cli", "rehearse", "greeting", "--json",
         "--no-progress"], capture_output=True, text=True, timeout=600,
        env={**os.environ, "AER_VALIDATION_DIR": str(env_dir)})
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data["ground"] == "floor" and data["for_streamer"] is True
