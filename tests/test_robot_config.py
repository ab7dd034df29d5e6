"""One robot, one object (issue 14.1): a robot TOML is read once per process and every layer
gets the same :class:`~aer_robot.robot_config.RobotConfig` (thesis 7.1: one character from
plan to performance).

The command-line counts run ``aer`` in a fresh interpreter with a Python audit hook that
records every ``open`` of a robot TOML (whoever opens it, through our reader or not), and the
module's own statistic :func:`~aer_robot.robot_config.read_count`; nothing of ours is mocked.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from aer_robot.hardware.emulator import BusHandle
from aer_robot.hardware.pytest_plugin import dxl_bus  # noqa: F401  (fixture)
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S, TEST_WATCHDOG_S
from aer_robot.robot_config import RobotConfig, load_robot_config, read_count
from aer_robot.skeleton import find_robot_config, robots_dir

#: run ``aer ARGS`` with an audit hook on ``open``; print the opens of every robot TOML
#: (``configs/robots/*.toml`` and any TOML the test names) and read_count as JSON
_COUNTING = r"""
import collections, json, sys
from pathlib import Path
watched = {str(Path(p).resolve()) for p in json.loads(sys.argv[1])}
opens = collections.Counter()
def hook(event, args):
    if event == "open" and isinstance(args[0], (str, bytes, Path)):
        p = str(Path(args[0] if not isinstance(args[0], bytes) else args[0].decode()).resolve())
        if p in watched:
            opens[p] += 1
sys.addaudithook(hook)
from aer_robot.cli import main
from aer_robot.robot_config import read_count
code = main(sys.argv[2:])
print("COUNTS " + json.dumps({"code": code, "opens": opens, "read_count": read_count()}))
"""


def _robot_tomls() -> list[Path]:
    return sorted(p for p in robots_dir().glob("*.toml") if ".tension" not in p.name)


def _aer_counting(args: list[str], watched: list[Path], timeout_s: float = 300.0
                  ) -> dict[str, object]:
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    env["OMP_NUM_THREADS"] = env["OPENBLAS_NUM_THREADS"] = "1"
    res = subprocess.run([sys.executable, "-c", _COUNTING, json.dumps([str(p) for p in watched]),
                          *args], env=env, capture_output=True, text=True, timeout=timeout_s,
                         check=False)
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith("COUNTS ")]
    assert lines, res.stdout + res.stderr
    out: dict[str, object] = json.loads(lines[-1][len("COUNTS "):])
    return out


def test_aer_plan_reads_each_robot_toml_once(tmp_path: Path) -> None:
    tomls = _robot_tomls()
    counts = _aer_counting(["plan", "greeting", "--robot", "aer_small20", "-o",
                            str(tmp_path / "plan.json")], tomls)
    assert counts["code"] == 0
    opens = counts["opens"]
    assert isinstance(opens, dict)
    planned = str(find_robot_config("aer_small20").resolve())
    # the planned robot once (scene, MPI, shape solver, its MuJoCo model); the other shipped
    # robots once each (the DOF names every robot knows, for typo checks)
    assert opens.get(planned) == 1, opens
    assert all(n == 1 for n in opens.values()), opens
    assert counts["read_count"] == len(opens)


def test_aer_perform_on_the_emulated_bus_reads_the_robot_toml_once(
        tmp_path: Path, dxl_bus: Callable[..., BusHandle]) -> None:  # noqa: F811
    bus = dxl_bus("aer_torso")
    tomls = _robot_tomls()
    counts = _aer_counting(["perform", "greeting", "--robot", "aer_torso", "--port", bus.port,
                            "--lockstep", "--force", "--end", "1.0", "--soft-start", "0.2",
                            "--soft-stop", "0.2", "--reply-timeout", str(TEST_REPLY_TIMEOUT_S),
                            "--watchdog", str(TEST_WATCHDOG_S)], tomls)
    assert counts["code"] == 0, counts
    opens = counts["opens"]
    assert isinstance(opens, dict)
    # the servos, the plan, the shape solver, the gravity model and the robot hash of the
    # validation check all come from the one read
    assert opens.get(str(find_robot_config("aer_torso").resolve())) == 1, opens
    assert all(n == 1 for n in opens.values()), opens


def test_a_name_and_a_path_are_one_object_and_every_layer_shares_it() -> None:
    from aer_robot.hardware.robot import load_robot_hardware
    from aer_robot.sim.models import load_robot_model
    from aer_robot.sim.shape.solver import BodyShapeSolver
    from aer_robot.sim.sim_model import build_sim_model

    config = load_robot_config("aer_torso")
    assert load_robot_config(find_robot_config("aer_torso")) is config
    assert load_robot_config(str(find_robot_config("aer_torso"))) is config
    assert load_robot_config(config) is config
    hw = load_robot_hardware(config)
    assert hw.config is config and hw.skeleton is config.skeleton
    rm = load_robot_model(config)
    assert rm.config is config and rm.skeleton is config.skeleton
    # the shape solver, the simulator and the balance controller's body share one model
    assert load_robot_model("aer_torso") is rm
    assert BodyShapeSolver(config).body.robot is rm
    assert build_sim_model(config).robot is rm


def test_the_balance_controller_shares_the_model_of_a_legged_robot() -> None:
    from aer_robot.sim.models import load_robot_model
    from aer_robot.sim.shape.balance import KinematicBalanceController
    from aer_robot.sim.shape.solver import BodyShapeSolver

    config = load_robot_config("aer_humanoid")
    rm = load_robot_model(config)
    assert KinematicBalanceController(config).body.robot is rm
    assert BodyShapeSolver("aer_humanoid").body.robot is rm


def test_an_edited_config_is_read_again(tmp_path: Path) -> None:
    src = find_robot_config("aer_torso")
    copy = tmp_path / "torso.toml"
    text = src.read_text(encoding="utf-8").replace(
        'scale_file = "', f'scale_file = "{src.parent.as_posix()}/')
    copy.write_text(text, encoding="utf-8")
    first = load_robot_config(copy)
    assert load_robot_config(copy) is first and read_count(copy) == 1
    copy.write_text(text.replace("upper_arm_m = ", "upper_arm_m = 1"), encoding="utf-8")
    second = load_robot_config(copy)
    assert second is not first and read_count(copy) == 2
    assert second.arm_lengths_m[0] > first.arm_lengths_m[0]


def test_the_tables_the_layers_read() -> None:
    from aer_robot.properties.shape import arm_lengths_m

    config = load_robot_config("aer_humanoid")
    assert isinstance(config, RobotConfig) and config.name == "aer_humanoid"
    assert arm_lengths_m(config.skeleton) == config.arm_lengths_m == (0.11, 0.09)
    assert config.ground_friction() == 1.0
    assert config.tension_scale_path == robots_dir() / "aer_humanoid.tension.toml"
    assert config.has_mjcf and config.model_binding is None
    assert len(config.servo_models) == len(config.skeleton.dofs)
    assert None not in config.servo_models and config.servo_models[0] == "XM430-W350"


def test_a_bad_hardware_key_is_reported_at_its_line_by_the_hardware_layer(
        tmp_path: Path) -> None:
    from aer_robot.errors import InputError
    from aer_robot.hardware.robot import load_robot_hardware

    src = find_robot_config("aer_torso")
    text = src.read_text(encoding="utf-8").replace(
        'scale_file = "', f'scale_file = "{src.parent.as_posix()}/')
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("direction = 1\n", "direction = 2\n", 1), encoding="utf-8")
    assert "direction = 2" in bad.read_text()
    config = load_robot_config(bad)  # the core's skeleton does not own the servo keys
    line = next(i for i, s in enumerate(bad.read_text().splitlines(), 1)
                if s.strip().startswith("direction = 2"))
    with pytest.raises(InputError, match=rf"bad.toml:{line}:\d+: .*direction = 2"):
        load_robot_hardware(config)


def test_the_robot_hash_from_the_config_is_the_files_hash() -> None:
    """The validation store's key: hashing the config's text (no second read) gives the
    hash of the file's bytes, so verdicts recorded before stay found."""
    from aer_robot.sim.models import load_robot_model
    from aer_robot.sim.validation_store import robot_config_hash

    config = load_robot_config("aer_torso")
    rm = load_robot_model(config)
    assert (robot_config_hash(config, rm.mjcf_path, rm.model_files)
            == robot_config_hash(config.path, rm.mjcf_path, rm.model_files))
