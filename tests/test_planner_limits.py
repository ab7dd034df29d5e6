"""Planner limits (issue 17, point 5; docs/formats.md "Limits"): the script is checked
against the plan's element and duration limits before anything is laid out, the early
count is exact, every shipped scene's plan passes the plan JSON check it will meet on
load, and negative or absurd durations, holds and tensions are errors at their line."""

from __future__ import annotations

import json
import tracemalloc
from pathlib import Path

import pytest

from aer_robot.brep import (
    MAX_PLAN_DURATION_S,
    MAX_PLAN_ELEMENTS,
    BRep,
    check_plan_json,
)
from aer_robot.errors import InputError
from aer_robot.mpi import Planner, check_script_size, script_elements
from aer_robot.scene import configs_dir, load_scene


def scene_with(tmp_path: Path, action: str, entries: str = "  0 a\n") -> Path:
    (tmp_path / "a.act").write_text(action, encoding="utf-8")
    scene = tmp_path / "a.scene"
    scene.write_text(f"actions a.act\ntrack t\n{entries}", encoding="utf-8")
    return scene


def cycle_action(reps: int, poses: str = "<Pose>\ndof r_elbow_pitch -1\n</Pose>\n") -> str:
    return f"<Action> a\n<Cycle> {reps}\n{poses}</Cycle>\n</Action>\n"


def test_a_million_cycles_stop_before_the_memory_is_spent(tmp_path: Path) -> None:
    inputs = load_scene(scene_with(tmp_path, cycle_action(1_000_000)))
    tracemalloc.start()
    try:
        with pytest.raises(InputError) as ei:
            Planner().plan(inputs)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    e = ei.value
    assert e.location.path.endswith("a.scene") and e.location.line == 3
    assert "1000000" in e.found and "a.act:2:1" in e.found
    assert str(MAX_PLAN_ELEMENTS) in e.expected
    assert peak < 20_000_000  # nothing laid out: a plan of 10^6 elements needs gigabytes


def test_the_limit_is_exact(tmp_path: Path) -> None:
    at = load_scene(scene_with(tmp_path, cycle_action(MAX_PLAN_ELEMENTS)))
    check_script_size(at.script)  # exactly at the limit: allowed
    over = load_scene(scene_with(tmp_path, cycle_action(MAX_PLAN_ELEMENTS + 1)))
    with pytest.raises(InputError, match=f"{MAX_PLAN_ELEMENTS + 1} or more"):
        check_script_size(over.script)


def test_the_early_count_is_the_laid_out_count(tmp_path: Path) -> None:
    poses = ("<Pose>\ndof r_elbow_pitch -1\ndof r_shoulder_roll -1\n</Pose>\n"
             "<Pose>\nSetDuration ABS 0.2\n</Pose>\n")  # two DOF entries, then an empty pose
    inputs = load_scene(scene_with(tmp_path, cycle_action(7, poses)))
    counted = sum(script_elements(e) for e in inputs.script.entries())
    brep = Planner().plan(inputs)
    laid_out = sum(len(t) for t in brep.tracks.values()) + len(brep.spacers)
    assert counted == laid_out == 7 * 3


def test_several_actions_add_up(tmp_path: Path) -> None:
    half = MAX_PLAN_ELEMENTS // 2 + 1
    scene = scene_with(tmp_path, cycle_action(half), "  0 a\n  1 a as b\n")
    with pytest.raises(InputError) as ei:
        check_script_size(load_scene(scene).script)
    assert ei.value.location.line == 4  # the second entry passes the limit


def test_start_and_duration_limits(tmp_path: Path) -> None:
    late = scene_with(tmp_path, cycle_action(1), f"  {MAX_PLAN_DURATION_S + 1:g} a\n")
    with pytest.raises(InputError, match="start time in") as ei:
        Planner().plan(load_scene(late))
    assert ei.value.location.line == 3
    # a plan that grows past the limit by its durations: reported at the script entry
    long = "<Action> a\n<Cycle> 5\n<Pose>\nSetDuration ABS 5000\ndof r_elbow_pitch -1\n" \
           "</Pose>\n</Cycle>\n</Action>\n"
    with pytest.raises(InputError, match="a plan of 25000 s") as ei:
        Planner().plan(load_scene(scene_with(tmp_path, long)))
    assert ei.value.location.line == 3 and ei.value.location.path.endswith("a.scene")


@pytest.mark.parametrize(("line", "found"), [
    ("SetDuration ABS -1", "SetDuration ABS -1"),
    ("SetDuration REL -2", "SetDuration REL -2"),
    ("SetHoldTime ABS -0.5", "SetHoldTime ABS -0.5"),
    ("SetTension ABS -3", "SetTension ABS -3"),
    ("SetDamping REL -1", "SetDamping REL -1"),
    ("SetDuration ABS 1e9", "giving duration 1e+09 s"),
    ("SetTension ABS 1e6 nm", "giving tension 1e+06 N.m/rad"),
    ("SetTension ADD -500 nm", "giving tension -"),
])
def test_negative_and_absurd_timing_and_tension(tmp_path: Path, line: str, found: str) -> None:
    action = f"<Action> a\n<Pose>\n{line}\ndof r_elbow_pitch -1\n</Pose>\n</Action>\n"
    with pytest.raises(InputError) as ei:
        Planner().plan(load_scene(scene_with(tmp_path, action)))
    e = ei.value
    assert found in e.found
    assert e.location.path.endswith("a.act") and e.location.line == 3


def test_a_merge_is_reported_with_every_line(tmp_path: Path) -> None:
    (tmp_path / "s.sketch").write_text("SetTension {*} ADD -300 nm\n", encoding="utf-8")
    action = "<Action> a\n<Pose>\nSetTension ABS 100 nm\ndof r_elbow_pitch -1\n</Pose>\n" \
             "</Action>\n"
    scene = scene_with(tmp_path, action)
    with pytest.raises(InputError) as ei:
        Planner().plan(load_scene(scene, sketches=[str(tmp_path / "s.sketch")]))
    assert "giving tension -200" in ei.value.found
    assert "a.act:3:1" in ei.value.found and "s.sketch:1:1" in ei.value.found


SHIPPED = sorted(p.stem for p in (configs_dir() / "scenes").glob("*.scene"))


@pytest.mark.parametrize("scene", SHIPPED)
def test_shipped_plans_pass_the_load_check(scene: str) -> None:
    """What the planner writes, the loader accepts (without the shape solver: the plans'
    shape is the solver's, their ranges the planner's)."""
    brep = Planner().plan(load_scene(scene))
    data = json.loads(brep.dumps())
    check_plan_json(data, brep.skeleton, scene)
    assert BRep.from_json(data, brep.skeleton, scene).dumps() == brep.dumps()
