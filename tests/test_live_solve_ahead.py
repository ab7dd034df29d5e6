"""Solving shape-set poses ahead in live planning (issue 8): after an intensity change the
planner gathers the new poses' shape requests between control steps and a separate process
with a copy of the shape solver solves them; the solutions land in the live solver's cache.
A trigger uses them when they are there and solves itself when they are not (never waiting),
and either way plans exactly what a synchronous solve plans. No timing is asserted: the
tests wait for the process where they need its work done."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from live_driver import CUP, DT, SLUMP

from aer_robot.brep import BRep
from aer_robot.live.events import SetControl, Trigger
from aer_robot.live.planner import LivePlanner, PlannerOptions, replan_take, write_take
from aer_robot.live.session import LiveSession, LockstepClock, RecordingOutput
from aer_robot.mpi import ShapeRequest
from aer_robot.scene import load_action_library
from aer_robot.sim.shape.solver import BodyShapeSolver
from aer_robot.skeleton import Skeleton


@pytest.fixture(scope="module")
def act_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    p = tmp_path_factory.mktemp("acts") / "slump.act"
    p.write_text(SLUMP, encoding="utf-8")
    return p


@pytest.fixture(scope="module")
def library(skeleton: Skeleton, registry, act_file: Path):  # type: ignore[no-untyped-def]
    return load_action_library([act_file], skeleton, registry).actions


def _planner(skeleton: Skeleton, registry, library, act_file: Path,  # type: ignore[no-untyped-def]
             *, presolve: bool, solver: object | None = None) -> LivePlanner:
    opts = replace(PlannerOptions(), idle=replace(PlannerOptions().idle, enabled=False))
    return LivePlanner(skeleton, library, registry=registry,
                       solver=solver or BodyShapeSolver("aer_humanoid"),  # type: ignore[arg-type]
                       world={"cup": CUP}, action_paths=[str(act_file)], options=opts,
                       presolve=presolve)


def _samples(lp: LivePlanner, t0: float, t1: float) -> np.ndarray:
    s = lp.brep.sample(np.arange(round(t0 / DT), round(t1 / DT)) * DT)
    return np.concatenate([s.value, s.tension], axis=1)


def _own_solves(solver: BodyShapeSolver, since: int) -> list[str]:
    """Labels of the poses the solver solved itself since ``since`` (not found cached)."""
    return [st.label for st in solver.stats[since:] if st.solve_time_s > 0]


def test_a_trigger_uses_the_poses_solved_ahead(skeleton: Skeleton, registry, library,
                                               act_file) -> None:  # type: ignore[no-untyped-def]
    """After an intensity change and the solve-ahead process's work, triggered shape-set
    actions (a reach, a recoil, a two-pose posture action) solve nothing themselves and
    plan exactly what planning with a synchronous solve gives."""
    solver = BodyShapeSolver("aer_humanoid")
    lp = _planner(skeleton, registry, library, act_file, presolve=True, solver=solver)
    ref = _planner(skeleton, registry, library, act_file, presolve=False)
    try:
        assert lp.solve_ahead is not None and ref.solve_ahead is None
        for p in (lp, ref):
            p.set_control("intensity", 0.37, 0.0)
        assert lp.wait_presolved()
        # every shape-set action's poses at 0.37: reach_*, recoil_* and both slump poses
        shape_actions = [n for n, poses in lp._shape_poses.items() if poses]
        assert {"reach_keen", "recoil_strong", "slump"} <= set(shape_actions)
        assert lp.presolved >= len(shape_actions) + 1
        t = 0.0
        for action in ("reach_keen", "recoil_strong", "slump"):
            since = len(solver.stats)
            for p in (lp, ref):
                p.committed_s = t
                p.trigger(action, t)
                p.advance(t, t)
            assert _own_solves(solver, since) == [], action  # all found solved ahead
            assert np.abs(_samples(lp, t, t + 2.5) - _samples(ref, t, t + 2.5)).max() < 1e-9
            t += 2.5
        assert lp.take_lines == ref.take_lines  # solving ahead never writes take lines
    finally:
        lp.close()
    assert lp.solve_ahead is not None and not lp.solve_ahead.alive  # closed: process ended


def test_a_trigger_during_background_work_plans_correctly(skeleton: Skeleton, registry,
                                                          library, act_file, tmp_path: Path
                                                          ) -> None:  # type: ignore[no-untyped-def]
    """Triggers while the process is still solving (an older intensity's poses, then the
    new one's) get the same motion as a synchronous solve whichever poses have arrived;
    late and stale solutions arriving afterwards change nothing already planned, and the
    take re-plans to the performed motion with a fresh solver."""
    solver = BodyShapeSolver("aer_humanoid")
    lp = _planner(skeleton, registry, library, act_file, presolve=True, solver=solver)
    ref = _planner(skeleton, registry, library, act_file, presolve=False)
    assert lp.solve_ahead is not None
    try:
        assert lp.wait_presolved()  # the process is up (nothing to solve yet)
        # an intensity whose poses the process starts on, then a newer one sent at once,
        # then a trigger before any of it can have been waited for
        for p in (lp, ref):
            p.set_control("intensity", 0.15, 0.0)
        lp.background()
        for p in (lp, ref):
            p.set_control("intensity", 0.64, 0.0)
        lp.background()
        events = [("trigger", "recoil_strong"), ("trigger", "reach_beauty"),
                  ("intensity", 0.28), ("trigger", "slump")]
        t = 0.0
        for kind, arg in events:
            for p in (lp, ref):
                p.committed_s = t
                if kind == "trigger":
                    p.trigger(str(arg), t)
                else:
                    p.set_control(kind, float(arg), t)
                p.advance(t, t)
            lp.background()  # what the session does after each push
            if kind == "trigger":
                t += 2.5
        before = _samples(lp, 0.0, t)
        assert np.abs(before - _samples(ref, 0.0, t)).max() < 1e-9
        assert lp.wait_presolved()  # the rest arrives: the cache grows, the plan stays
        assert lp.presolved > 0
        assert np.abs(_samples(lp, 0.0, t) - before).max() == 0.0
        # now solved ahead: triggering again at 0.28 solves nothing itself
        since = len(solver.stats)
        lp.committed_s = t
        lp.trigger("reach_keen", t)
        lp.advance(t, t)
        assert _own_solves(solver, since) == []
        ref.committed_s = t
        ref.trigger("reach_keen", t)
        ref.advance(t, t)
        end = t + 2.5
        final = _samples(lp, 0.0, end)
        assert np.abs(final - _samples(ref, 0.0, end)).max() < 1e-9
    finally:
        lp.close()
    scene = write_take(lp.take(end), tmp_path)
    again = replan_take(scene, solver=BodyShapeSolver("aer_humanoid"))
    s = again.sample(np.arange(round(end / DT)) * DT)
    assert np.abs(np.concatenate([s.value, s.tension], axis=1) - final).max() < 1e-9


def test_the_session_drives_the_solve_ahead(skeleton: Skeleton, registry, library,
                                            act_file) -> None:  # type: ignore[no-untyped-def]
    """In a session the planner's background work runs after each push: an intensity
    change is gathered and sent by the control loop itself, a swept knob sends only the
    values it rests on for a step, and closing the session ends the process."""
    solver = BodyShapeSolver("aer_humanoid")
    lp = _planner(skeleton, registry, library, act_file, presolve=True, solver=solver)
    out = RecordingOutput()
    s = LiveSession(lp, out, rate_hz=1 / DT, clock=LockstepClock())
    assert lp.solve_ahead is not None
    s.step()
    for k in range(10):  # a sweep: one value per step
        s.submit(SetControl("intensity", 0.5 + 0.01 * k))
        s.step()
    for _ in range(10):  # the knob rests on 0.59: its poses are gathered step by step
        s.step()
    assert lp.wait_presolved()
    since = len(solver.stats)
    s.submit(Trigger("reach_default"))
    for _ in range(5):
        s.step()
    assert _own_solves(solver, since) == []
    assert not s.stats.errors
    s.close()
    assert not lp.solve_ahead.alive


class _PlainSolver:
    """A shape solver with no way to hand solutions over (no export/import)."""

    def __init__(self) -> None:
        self.inner = BodyShapeSolver("aer_humanoid")

    def solve_pose(self, request: ShapeRequest) -> dict[str, float]:
        return self.inner.solve_pose(request)

    def take_warnings(self) -> list[str]:
        return self.inner.take_warnings()

    def filter_plan(self, brep: BRep) -> list[str]:
        return self.inner.filter_plan(brep)  # the plan filter is planning, not handing over


def test_a_solver_that_cannot_solve_ahead_plans_synchronously(
        skeleton: Skeleton, registry, library, act_file) -> None:  # type: ignore[no-untyped-def]
    lp = _planner(skeleton, registry, library, act_file, presolve=True, solver=_PlainSolver())
    ref = _planner(skeleton, registry, library, act_file, presolve=False)
    assert lp.solve_ahead is None
    assert any("not solving ahead" in w for w in lp.timeline.warnings)
    for p in (lp, ref):
        p.set_control("intensity", 0.5, 0.0)
        p.background()
        assert p.wait_presolved()
        p.trigger("reach_keen", 0.0)
        p.advance(0.0, 0.0)
    assert lp.presolved == 0
    assert np.abs(_samples(lp, 0.0, 2.5) - _samples(ref, 0.0, 2.5)).max() < 1e-9
    lp.close()  # nothing to end: fine
