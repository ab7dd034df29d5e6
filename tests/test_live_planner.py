"""The live planner: splices that keep the past, continuous joins, controls, and a
recorded take that re-plans to the motion performed (issue 8)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from live_driver import DT, play

from aer_robot.actions import ScriptEntry
from aer_robot.curves import PRESETS
from aer_robot.errors import SourceLocation
from aer_robot.live.planner import LivePlanner, replan_take, tension_at, write_take
from aer_robot.live.splice import progress_at, sub_curve
from aer_robot.live.timeline import TakeTimeline
from aer_robot.mpi import Planner
from aer_robot.scene import load_sketch
from aer_robot.skeleton import Skeleton

_play = play  # the session's stepping (tests/live_driver.py)


def _full(brep, steps: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    s = brep.sample(np.arange(steps) * DT)
    return np.concatenate([s.value, s.tension], axis=1)


def test_sub_curve_is_exact() -> None:
    for curve in PRESETS.values():
        for a, b in ((0.0, 0.37), (0.37, 1.0), (0.2, 0.8)):
            sub = sub_curve(curve, a, b)
            if sub is None:
                continue
            c, pa, pb = sub
            for x in np.linspace(0, 1, 11):
                want = progress_at(curve, a + (b - a) * x)
                got = pa + (pb - pa) * progress_at(c, x)
                assert abs(want - got) < 1e-9


def test_interrupt_keeps_past_and_joins_velocity(skeleton: Skeleton, registry, library
                                                 ) -> None:  # type: ignore[no-untyped-def]
    tl = TakeTimeline(skeleton, [], [], Planner(registry))

    def add(name: str, seq: int, t: float) -> None:
        e = ScriptEntry(library[name], t, f"{name}.{seq}", "live", SourceLocation("t"))
        tl.splice(tl.plan(e))

    add("wave", 0, 0.5)
    times = np.arange(0, 6, 0.001)
    before = tl.brep.sample(times).value.copy()
    add("beckon", 1, 1.2)  # mid-transition of the wave's first pose
    tl.brep.validate()
    after = tl.brep.sample(times).value
    cut = round(1.2 / 0.001)
    assert np.abs(after[:cut] - before[:cut]).max() < 1e-7  # the past does not change
    vel = np.diff(after, axis=0) / 0.001
    names = tl.brep.sample([0]).tracks
    for tr in ("r_shoulder_roll", "r_shoulder_pitch", "r_elbow_pitch"):
        j = names.index(tr)
        assert abs(after[cut, j] - before[cut, j]) < 1e-7  # no pop
        left, right = vel[cut - 2, j], vel[cut + 1, j]
        # the velocity carries on across the join (what the new transition asks is a
        # smooth change, not a step: a few ms apart it differs by little)
        assert abs(left - right) < 0.05 + 0.05 * abs(left), (tr, left, right)
    # without matching, the same join would stop the joint dead: the test is not vacuous
    j = names.index("r_shoulder_roll")
    assert abs(vel[cut - 2, j]) > 0.5


def test_take_replans_to_the_performed_motion(skeleton: Skeleton, registry, library,
                                              tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    sketch = load_sketch("old_man", skeleton, registry)
    lp = LivePlanner(skeleton, library, registry=registry, sketches=[sketch],
                     sketch_names=["old_man"])
    events = {50: ("trigger", "wave"), 120: ("trigger", "beckon"), 150: ("tempo", 0.6),
              170: ("queue", "nod"), 200: ("tension", 0.9), 260: ("gaze", 0.4, -0.1),
              300: ("extent", 1.2), 420: ("hold",), 470: ("rest",), 700: ("trigger", "twist"),
              760: ("amplitude", 1.3), 800: ("tension", 0.1), 900: ("stop",)}
    steps = 1000
    sent = _play(lp, events, steps)
    final = _full(lp.brep, steps)
    assert np.abs(sent - final).max() < 1e-6  # what was streamed is what the BRep says
    scene = write_take(lp.take(steps * DT), tmp_path)
    text = scene.read_text()
    assert "set timeline take" in text and "wave.1" in text
    again = replan_take(scene)
    assert np.abs(_full(again, steps) - final).max() < 1e-9
    # every kind of line a take writes is an ordinary, bound property line
    edits = (tmp_path / "take.edits").read_text()
    for word in ("SetDuration", "SetTension", "VaryExtent", "SetDOFValue"):
        assert word in edits
    # a take's lines are for its other actions too: planning one action with all of
    # them is not an edit "matching nothing" (that warning is for an animator's edits)
    for brep in (lp.brep, again):
        assert not [w for w in brep.warnings if "matches nothing" in w], brep.warnings[:3]


def test_queue_plans_ahead_and_chains(skeleton: Skeleton, registry, library
                                      ) -> None:  # type: ignore[no-untyped-def]
    lp = LivePlanner(skeleton, library, registry=registry)
    lp.trigger("nod", 0.0)
    lp.advance(0.0, 0.0)
    lp.trigger("look_left", 0.1, "queue")
    lp.trigger("look_right", 0.1, "queue")
    assert [p.planned.kind for p in lp.pending] == ["action", "action"]
    nod_end = lp.timeline.instances[-1].end_s
    starts = [p.planned.start_s for p in lp.pending]
    assert starts[0] == pytest.approx(nod_end)
    assert starts[1] > starts[0]
    # a third queued action replaces the last (queue depth 2)
    lp.trigger("nod", 0.1, "queue")
    assert [p.planned.entry.action.name for p in lp.pending] == ["look_left", "nod"]


def test_tension_changes_smoothly_within_a_transition(skeleton: Skeleton, registry, library
                                                      ) -> None:  # type: ignore[no-untyped-def]
    lp = LivePlanner(skeleton, library, registry=registry)
    steps = 300
    base = _play(lp, {10: ("trigger", "wave")}, steps)
    lp2 = LivePlanner(skeleton, library, registry=registry)
    changed = _play(lp2, {10: ("trigger", "wave"), 40: ("tension", 1.0)}, steps)
    n = len(skeleton.track_names)
    j = skeleton.dof_index_map["r_shoulder_roll"]
    assert np.abs(changed[:, :n] - base[:, :n]).max() < 1e-7  # the motion is unchanged
    tension = changed[:, n + j]
    assert tension[39] == pytest.approx(base[39, n + j])
    assert tension[-1] == pytest.approx(tension_at(skeleton, "r_shoulder_roll", 1.0))
    assert np.abs(np.diff(tension)).max() < 0.25 * tension[-1]  # a ramp, not a step


def test_idle_shifts_weight_when_nothing_is_triggered(skeleton: Skeleton, registry, library
                                                      ) -> None:  # type: ignore[no-untyped-def]
    lp = LivePlanner(skeleton, library, registry=registry)
    sent = _play(lp, {}, 700)
    col = skeleton.track_index_map["balance_y_m"]
    assert sent[:, col].max() > 0.005 and sent[:, col].min() < -0.005
    assert sum(i.kind == "idle" for i in lp.timeline.instances) >= 2


def test_hold_freezes_softly_and_rest_returns(skeleton: Skeleton, registry, library
                                              ) -> None:  # type: ignore[no-untyped-def]
    lp = LivePlanner(skeleton, library, registry=registry)
    sent = _play(lp, {5: ("trigger", "wave"), 60: ("hold",)}, 200)
    j = skeleton.dof_index_map["r_shoulder_roll"]
    v = np.diff(sent[:, j]) / DT
    assert abs(v[58]) > 0.3  # moving when held
    assert np.abs(np.diff(v[55:95])).max() < 0.6  # decelerates, no step
    assert np.abs(v[100:]).max() < 1e-9  # then still
    lp2 = LivePlanner(skeleton, library, registry=registry)
    sent2 = _play(lp2, {5: ("trigger", "wave"), 60: ("rest",)}, 400)
    assert abs(sent2[-1, j] - skeleton.rest_value("r_shoulder_roll")) < 1e-9


def test_unknown_action_is_refused(skeleton: Skeleton, registry, library
                                   ) -> None:  # type: ignore[no-untyped-def]
    lp = LivePlanner(skeleton, library, registry=registry)
    with pytest.raises(KeyError):
        lp.trigger("moonwalk", 0.0)
    with pytest.raises(KeyError):
        lp.trigger("live_hold", 0.0)
