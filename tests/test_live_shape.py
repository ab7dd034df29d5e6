"""Live shape-set intensity (issue 8): the body shape solver plugged into live planning, the
intensity control scaling each shape set's i (thesis 5.5), applied from the next transition
without a pop, recorded so that the take re-plans to the same motion, range-checked."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest
from live_driver import CUP, DT, SLUMP, play

from aer_robot.errors import InputError
from aer_robot.live.events import SetControl
from aer_robot.live.input_map import load_mapping
from aer_robot.live.inputs import Gate
from aer_robot.live.planner import LivePlanner, PlannerOptions, replan_take, write_take
from aer_robot.live.session import LiveSession, LockstepClock, RecordingOutput
from aer_robot.scene import load_action_library
from aer_robot.sim.shape.solver import BodyShapeSolver
from aer_robot.skeleton import Skeleton


@pytest.fixture(scope="module")
def solver() -> BodyShapeSolver:
    return BodyShapeSolver("aer_humanoid")


@pytest.fixture(scope="module")
def act_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("acts") / "slump.act"
    p.write_text(SLUMP, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def library(skeleton: Skeleton, registry, act_file: Path):  # type: ignore[no-untyped-def]
    return load_action_library([act_file], skeleton, registry).actions


def _planner(skeleton: Skeleton, registry, library, solver: BodyShapeSolver,  # type: ignore[no-untyped-def]
             act_file: Path, **kw) -> LivePlanner:
    opts = replace(PlannerOptions(), idle=replace(PlannerOptions().idle, enabled=False))
    return LivePlanner(skeleton, library, registry=registry, solver=solver,
                       world={"cup": CUP}, action_paths=[str(act_file)], options=opts, **kw)


_play = play  # the session's stepping (tests/live_driver.py)


def _full(brep, steps: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    s = brep.sample(np.arange(steps) * DT)
    return np.concatenate([s.value, s.tension], axis=1)


def _head_forward_m(solver: BodyShapeSolver, names: list[str], q: np.ndarray) -> float:
    """How far forward of the pelvis the head is with the planned torso joints alone (the
    sagittal lean a shape set asks for; the legs and arms left neutral)."""
    b = solver.body
    qq = np.zeros(b.n_dofs)
    for j in ("abdomen_pitch", "chest_pitch", "neck_pitch", "head_pitch"):
        qq[b.index[j]] = q[names.index(j)]
    b.set_pose(qq, b.stand_pelvis_pos, b.stand_pelvis_rot)
    head = mujoco.mj_name2id(b.robot.model, mujoco.mjtObj.mjOBJ_BODY, "head")
    pelvis = mujoco.mj_name2id(b.robot.model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    return float(b.body_pos(head)[0] - b.body_pos(pelvis)[0])


def test_intensity_scales_the_shape_set_toward_its_shape(skeleton: Skeleton, registry, library,
                                                          solver, act_file) -> None:  # type: ignore[no-untyped-def]
    """reach_keen is `SetReach keen_reach cup 0.5` (Table 5.4: SagAmp 3.7i, a Large C lean,
    RArmLen 1 - 0.7i, a short arm). Intensity k plans it as keen_reach at 0.5 k."""
    poses = {}
    for k in (0.0, 1.0):
        lp = _planner(skeleton, registry, library, solver, act_file)
        lp.set_control("intensity", k, 0.0)
        lp.trigger("reach_keen", 0.0)
        lp.advance(0.0, 0.0)
        s = lp.brep.sample([1.6])  # holding the reach (1.2 s move, 0.8 s hold)
        poses[k] = s.value[0]
        names = list(s.tracks)
        # exactly the shape set at k * 0.5, as the solver gives it without a plan, but for
        # the shoulders the solver's plan filter moved to keep an arm the action does not
        # shape clear of the body (issue 13.3; it says so)
        sol = solver.solve_shape_set("keen_reach", 0.5 * k, CUP, frame="robot")
        cleared = {n for n in skeleton.dof_names for w in lp.brep.warnings
                   if f": {n} " in w and "keeps" in w and "from the body" in w}
        assert cleared <= {"l_shoulder_roll", "l_shoulder_pitch"}, cleared
        for i, n in enumerate(skeleton.dof_names):
            if n not in cleared:
                assert abs(poses[k][names.index(n)] - sol.q_rad[i]) < 1e-6, (k, n)
        assert sol.reach_error_m["r"] < 0.01  # the reach itself is kept at every intensity
    lean = {k: _head_forward_m(solver, names, q) for k, q in poses.items()}
    assert lean[1.0] - lean[0.0] > 0.02, lean          # leans in (the Large C, SagAmp > 0)
    elbow = names.index("r_elbow_pitch")
    assert abs(poses[1.0][elbow]) - abs(poses[0.0][elbow]) > 0.3  # the shorter right arm


def test_intensity_change_applies_from_the_next_transition(skeleton: Skeleton, registry,
                                                           library, solver, act_file
                                                           ) -> None:  # type: ignore[no-untyped-def]
    steps = 260
    base = _planner(skeleton, registry, library, solver, act_file)
    a = _play(base, {10: ("trigger", "slump")}, steps)
    lp = _planner(skeleton, registry, library, solver, act_file)
    b = _play(lp, {10: ("trigger", "slump"), 40: ("intensity", 0.0)}, steps)
    # pose 0 (0.1-1.1 s) runs on as planned; pose 1 starts at 1.1 s
    n = len(skeleton.dofs)
    assert np.abs(a[:111, :n] - b[:111, :n]).max() < 1e-9
    assert np.abs(a[200:, :n] - b[200:, :n]).max() > 0.1      # the change is real
    # pose 1 is alberts at 0 with its own low-level SagAmp 0.5 on top (5.5.2: the key the
    # pose sets overrides the set's), as the solver gives it directly
    want = solver.solve_shape_set("alberts", 0.0, extra={"SagAmp": 0.5})
    assert np.abs(b[-1, :n] - want.q_rad).max() < 1e-6
    assert "SetPosture {slump.0 0 1} alberts 0.0" in lp.take_lines
    assert not any("{slump.0 0 0}" in line for line in lp.take_lines)  # started: untouched
    # no pop: fine samples of the live BRep move continuously through the change and join
    t = np.arange(0.0, 2.6, 0.001)
    q = lp.brep.sample(t).value[:, :n]
    step = np.abs(np.diff(q, axis=0)).max()
    ref = np.abs(np.diff(base.brep.sample(t).value[:, :n], axis=0)).max()
    assert step < 0.01 and step < 2.0 * ref + 1e-3, (step, ref)
    assert np.abs(q[1:] - q[:-1]).max(axis=1)[1095:1110].max() < 0.005  # the pose join


def test_take_with_intensity_replans_to_the_same_motion(skeleton: Skeleton, registry, library,
                                                        solver, act_file, tmp_path: Path
                                                        ) -> None:  # type: ignore[no-untyped-def]
    lp = _planner(skeleton, registry, library, solver, act_file)
    events = {5: ("intensity", 0.4), 10: ("trigger", "reach_keen"), 60: ("queue", "slump"),
              150: ("intensity", 0.75), 330: ("intensity", 0.2), 420: ("trigger", "recoil_strong"),
              500: ("tempo", 0.8), 520: ("intensity", 1.0), 560: ("trigger", "reach_beauty")}
    steps = 800
    sent = _play(lp, events, steps)
    final = _full(lp.brep, steps)
    assert np.abs(sent - final).max() < 1e-6  # what was streamed is what the BRep says
    lines = "\n".join(lp.take_lines)
    for text in ("keen_reach cup 0.2", "{slump.1 0 0} alberts 0.24", "{slump.1 0 1} alberts 0.2",
                 "strong_recoil cup 0.1"):
        assert text in lines, text
    assert "beauty_line" not in lines  # at intensity 1 the action is planned as authored
    scene = write_take(lp.take(steps * DT), tmp_path)
    assert "object cup 0.23 -0.13 0.47" in scene.read_text()
    again = replan_take(scene, solver=BodyShapeSolver("aer_humanoid"))
    assert np.abs(_full(again, steps) - final).max() < 1e-9
    # `aer plan TAKE.scene` (a fresh solver plugged in by the command line) agrees too
    from aer_robot.planning import plan_scene

    planned = plan_scene(str(scene), [], [], None)
    assert np.abs(_full(planned, steps) - final).max() < 1e-9
    # and the intensity is what made it: the take without its intensity lines differs
    edits = tmp_path / "take.edits"
    edits.write_text("\n".join(ln for ln in edits.read_text().splitlines()
                               if not ln.startswith(("SetReach", "SetPosture"))) + "\n")
    plain = replan_take(scene, solver=solver)
    assert np.abs(_full(plain, steps) - final).max() > 0.05


def test_bad_intensity_values_are_refused(skeleton: Skeleton, registry, library, solver,
                                          act_file, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    lp = _planner(skeleton, registry, library, solver, act_file)
    for bad in (-0.01, 1.5, math.nan, math.inf):
        with pytest.raises(ValueError):
            lp.set_control("intensity", bad, 0.0)
    assert lp.controls["intensity"] == 1.0 and not lp.take_lines
    lp.set_control("intensity", 0.0, 0.0)  # the ends of the range are fine
    assert lp.controls["intensity"] == 0.0
    # in a session a refused value is counted, never raised, and changes nothing
    s = LiveSession(lp, RecordingOutput(), rate_hz=100, clock=LockstepClock())
    s.submit(SetControl("intensity", 3.0))
    s.step()
    assert s.stats.rejected == 1 and lp.controls["intensity"] == 0.0
    # the inputs' gate drops what is outside the mapping's range
    gate = Gate(["reach_keen"], {"intensity": (0.0, 1.0)})
    assert gate.in_range("intensity", 0.5) and not gate.in_range("intensity", 1.2)
    # a mapping may not widen the range past the planner's own [0, 1]
    m = tmp_path / "m.toml"
    m.write_text("[controls]\nintensity = [0.0, 2.0]\n", encoding="utf-8")
    with pytest.raises(InputError, match="intensity"):
        load_mapping(m)
    m.write_text("[controls]\nintensity = [0.2, 0.8]\n", encoding="utf-8")
    assert load_mapping(m).ranges["intensity"] == (0.2, 0.8)


def test_without_a_solver_intensity_writes_nothing(skeleton: Skeleton, registry, library
                                                   ) -> None:  # type: ignore[no-untyped-def]
    lp = LivePlanner(skeleton, library, registry=registry, world={"cup": CUP})
    assert lp.uses_shape_data()  # the shipped reaches: aer live plugs the solver in
    lp.set_control("intensity", 0.3, 0.0)
    lp.trigger("reach_keen", 0.0)
    lp.advance(0.0, 0.0)
    assert not any(ln.startswith(("SetReach", "SetPosture")) for ln in lp.take_lines)
    assert any("no body shape solver" in w for w in lp.brep.warnings)
