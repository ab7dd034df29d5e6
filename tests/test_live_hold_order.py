"""Live tracks stay time-ordered and disjoint, and joins continuous, whatever the events.

Regression: an action cut earlier whose settles were still running (twist cut by wave: the
wave takes the right arm, the twist's other tracks settle) was cut again by a later splice
(a hold cuts everything; or any action sharing one of its settling tracks) on *all* its
tracks, and settled again on the ones the wave had taken over. That stacked a second settle
on the wave's track at the same start: a pop (0.39 rad in one step on r_elbow_pitch), and
once a tension split cut the first settle, elements out of time order (starts ``0.4, 0.37``)
that ``BRep.sample`` refused with numpy's "repeats may not contain negative values"."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from live_driver import DT, play

from aer_robot.brep import BRep, TransitionElement
from aer_robot.errors import PlanError
from aer_robot.labels import Label
from aer_robot.live.planner import LivePlanner, replan_take, write_take
from aer_robot.skeleton import Skeleton

ACTIONS = ("wave", "beckon", "nod", "shrug", "twist", "bow", "greet_wave", "look_left")


def _play(lp: LivePlanner, events: dict[int, tuple[Any, ...]], steps: int) -> np.ndarray:
    """:func:`live_driver.play`, checking after every step that each track is
    time-ordered and disjoint (7.2)."""
    return play(lp, events, steps, each_step=lambda p, _k: p.brep.validate())


def _check_take(lp: LivePlanner, sent: np.ndarray, steps: int) -> None:
    """The whole take samples, reproduces what was streamed (the past never changed), and
    every join is continuous: no pop, and the velocity carries on or brakes (a matched
    start is clamped, docs/live.md "Known limits"), it never jumps up."""
    brep = lp.brep
    for tr in brep.tracks:
        brep.check_order(tr)
    s = brep.sample(np.arange(steps) * DT)
    final = np.concatenate([s.value, s.tension], axis=1)
    assert np.abs(sent - final).max() < 1e-6
    n_d = len(brep.skeleton.dofs)
    names = brep.skeleton.track_names
    d = 1e-4
    joins = sorted({i.start_s for i in lp.timeline.instances if 0 < i.start_s < steps * DT})
    for t in joins:
        q = brep.sample([t - 2 * d, t - d, t + d, t + 2 * d]).value[:, :n_d]
        pop = np.abs(q[2] - q[1])
        j = int(np.argmax(pop))
        assert pop[j] < 5e-3, (t, names[j], pop[j])
        v_left = (q[1] - q[0]) / d
        v_right = (q[3] - q[2]) / d
        excess = np.abs(v_right) - 1.05 * np.abs(v_left) - 0.05
        j = int(np.argmax(excess))
        assert excess[j] <= 0, (t, names[j], v_left[j], v_right[j])


#: the minimal reproduction: twist, cut by wave 0.25 s later (the twist's left arm, waist
#: and pelvis settle over 0.25 s), hold 0.02 s after that (the twist is cut again: it used
#: to settle the wave's right arm too), then a tension change (splits the first settle)
MINIMAL = {10: ("trigger", "twist"), 35: ("trigger", "wave"), 37: ("hold",),
           40: ("tension", 0.3)}


def test_hold_after_a_takeover_keeps_tracks_in_order(skeleton: Skeleton, registry, library,
                                                     tmp_path: Path
                                                     ) -> None:  # type: ignore[no-untyped-def]
    lp = LivePlanner(skeleton, library, registry=registry)
    steps = 100
    sent = _play(lp, MINIMAL, steps)
    _check_take(lp, sent, steps)
    # the hold settles the wave's arm once, by the wave, which drives it at 0.37 s (one
    # settle from 0.37 s, split in two by the tension change at 0.4 s)
    settles = [e for e in lp.brep.tracks["r_shoulder_pitch"] if e.tags.get("live") == "settle"]
    assert [(round(e.start_s, 6), round(e.end_s, 6), e.label.action) for e in settles] == [
        (0.37, 0.4, "wave.2"), (0.4, 0.62, "wave.2")]
    # the twist settles only what it still drove (from its cut by the wave at 0.35 s)
    twist = next(i for i in lp.timeline.instances if i.alias == "twist.1")
    for tr in ("r_shoulder_pitch", "r_elbow_pitch"):
        assert all(e.end_s <= 0.35 + 1e-9 for e in lp.timeline.elements_of(twist, tr))
    # the recorded take re-plans to the same motion (plan_take splices the same way)
    again = replan_take(write_take(lp.take(steps * DT), tmp_path))
    s = again.sample(np.arange(steps) * DT)
    assert np.abs(np.concatenate([s.value, s.tension], axis=1) - sent).max() < 1e-9


def test_a_second_cut_by_an_action_does_not_settle_taken_tracks(
        skeleton: Skeleton, registry, library) -> None:  # type: ignore[no-untyped-def]
    # the same without hold: the shrug shares the left elbow the cut twist still settles
    lp = LivePlanner(skeleton, library, registry=registry)
    steps = 100
    events = {10: ("trigger", "twist"), 35: ("trigger", "wave"), 37: ("trigger", "shrug")}
    sent = _play(lp, events, steps)
    _check_take(lp, sent, steps)


def _session(rng: np.random.Generator, steps: int) -> dict[int, tuple[Any, ...]]:
    """Dense random events: cut and queued triggers, hold, rest, tension, tempo, gaze."""
    ev: dict[int, tuple[Any, ...]] = {}
    k = int(rng.integers(2, 20))
    while k < steps - 60:
        r = rng.random()
        a = ACTIONS[int(rng.integers(len(ACTIONS)))]
        if r < 0.35:
            ev[k] = ("trigger", a)
        elif r < 0.5:
            ev[k] = ("queue", a)
        elif r < 0.62:
            ev[k] = ("hold",)
        elif r < 0.7:
            ev[k] = ("rest",)
        elif r < 0.8:
            ev[k] = ("tension", float(rng.random()))
        elif r < 0.9:
            ev[k] = ("tempo", float(rng.uniform(0.6, 1.6)))
        else:
            ev[k] = ("gaze", float(rng.uniform(-0.5, 0.5)), float(rng.uniform(-0.3, 0.2)))
        k += int(rng.integers(1, 30))
    return ev


@pytest.mark.parametrize("seed", range(16))
def test_random_sessions_stay_ordered_and_continuous(seed: int, skeleton: Skeleton, registry,
                                                     library) -> None:  # type: ignore[no-untyped-def]
    steps = 400
    events = _session(np.random.default_rng(seed), steps)
    lp = LivePlanner(skeleton, library, registry=registry)
    sent = _play(lp, events, steps)
    _check_take(lp, sent, steps)


def test_brep_names_the_track_of_elements_out_of_order(skeleton: Skeleton) -> None:
    b = BRep(skeleton)
    lab = Label("a", 0, 0, "neck_yaw", 0)
    b.add_transition_element(TransitionElement("neck_yaw", lab, 0, 0.0, 0.5, 0.0, 0.1))
    b.add_transition_element(TransitionElement("neck_yaw", lab, 0, 1.0, 0.5, 0.0, 0.2))
    b.check_order("neck_yaw")
    # what a caller editing a track in place could do wrong
    b.tracks["neck_yaw"].append(TransitionElement("neck_yaw", lab, 0, 0.8, 0.1, 0.0, 0.3))
    b.touched()
    with pytest.raises(PlanError, match=r"track neck_yaw: .* starting 0\.800 s is out of "
                                        r"time order after .*\[1\.000, 1\.500\]"):
        b.check_order("neck_yaw", 1.2, "a test")
    with pytest.raises(PlanError, match=r"track neck_yaw: .* 0\.800 s is out of time order "
                                        r"after one starting 1\.000 s"):
        b.sample([0.0, 1.0])  # a clear error, not numpy's deep in the sampler
    b.tracks["neck_yaw"][-1].start_s = 1.2  # overlapping, in order
    with pytest.raises(PlanError, match="overlapping"):
        b.check_order("neck_yaw")
    b.tracks["neck_yaw"][-1].start_s = 1.5
    b.check_order("neck_yaw")
