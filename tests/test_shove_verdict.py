"""Shoves in the rehearsal and the verdict (thesis 6.3.4, 7.5.1; issue 13.4-13.5).

The dynamic rehearsal runs until every shove has ended plus the recovery time, and the
balance check reads a shove's response window as a push response (sim/shove_response.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from aer_robot.planning import plan_scene
from aer_robot.sim.balance_control import FeedbackBalance, balance_controllers
from aer_robot.sim.shove_response import (
    SHOVE_RECOVERY_S,
    ShoveWindow,
    push_responses,
    rehearsal_end_s,
    shove_windows,
)
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.validate import validate

SHOVE = {"body": "torso", "force_n": [2.0, -7.0, 0.0], "start_s": 1.5, "duration_s": 0.2}


def test_the_rehearsal_runs_past_a_plan_that_ends_before_its_shove() -> None:
    assert rehearsal_end_s(1.33, [SHOVE]) == pytest.approx(1.7 + SHOVE_RECOVERY_S)
    assert rehearsal_end_s(10.0, [SHOVE]) == 10.0
    assert rehearsal_end_s(1.33, []) == 1.33
    (w,) = shove_windows([SHOVE])
    assert (w.start_s, w.stop_s, w.end_s) == pytest.approx((1.5, 1.7, 1.7 + SHOVE_RECOVERY_S))


def _frames(n: int = 100) -> dict[str, np.ndarray]:
    """A synthetic record at 50 Hz: both feet down, the COM 30 mm inside."""
    return {"t": np.arange(n) / 50.0, "margin": np.full(n, 0.03),
            "fell": np.zeros(n, dtype=bool), "contact": np.ones((n, 2), dtype=bool),
            "feet": np.zeros((n, 2, 3))}


def _read(f: dict[str, np.ndarray], windows: list[ShoveWindow]
          ) -> tuple[list, np.ndarray]:
    return push_responses(f["t"], f["margin"], f["margin"] < 0.0, f["fell"], f["contact"],
                          f["feet"], windows, balance_margin_m=0.0, slip_m=0.005)


W = ShoveWindow(0.4, 0.6, 1.2)


def test_a_recovered_push_response_excuses_only_its_window() -> None:
    f = _frames()
    f["margin"][25:35] = -0.06          # 0.50-0.68 s: inside the window
    f["contact"][25:35, 0] = False      # a foot lifted, back down by the end
    (p,), excused = _read(f, [W])
    assert p.recovered and p.frames_outside == 10
    assert p.worst_margin_m == pytest.approx(-0.06)
    assert excused[25:35].all() and excused.sum() == 10
    f["margin"][80] = -0.001            # 1.60 s: after the window, still a failure
    (p,), excused = _read(f, [W])
    assert p.recovered and not excused[80]


@pytest.mark.parametrize("spoil, reason", [
    ("fell", "fell at"), ("foot", "still off the floor"), ("com", "outside the support"),
    ("step", "moved 8.0 mm"), ("short", "ends at"),
])
def test_a_push_the_robot_does_not_recover_from_still_fails(spoil: str, reason: str) -> None:
    f = _frames()
    f["margin"][25:35] = -0.06
    if spoil == "fell":
        f["fell"][40:] = True
    elif spoil == "foot":
        f["contact"][25:61, 0] = False
    elif spoil == "com":
        f["margin"][25:61] = -0.06
    elif spoil == "step":
        f["feet"][30:, 0, 0] = 0.008
    else:
        f = {k: v[:50] for k, v in f.items()}   # the record ends at 0.98 s
    (p,), excused = _read(f, [W])
    assert not p.recovered and reason in p.reason
    assert not excused.any()


def test_the_energetic_shove_is_applied_and_judged() -> None:
    """The energetic plan ends at 1.33 s, before the push at 1.5 s: the rehearsal runs on to
    3.2 s, the COM moves with the push, and the balance check reads its response."""
    b = plan_scene("shove_loose", ["energetic"], [], "aer_humanoid")
    assert b.duration_s < 1.5
    ctl = balance_controllers(b, "aer_humanoid", "dynamic", "floor")
    r = rehearse(b, "aer_humanoid", "dynamic", ground="floor", controllers=ctl)
    assert r.t_s[-1] == pytest.approx(1.7 + SHOVE_RECOVERY_S)
    t = r.frame_t_s
    y_mm = 1000 * r.com_m[:, 1]
    before = y_mm[(t > 1.3) & (t < 1.5)].mean()
    # the 7 N push to the robot's right (-y) carries the COM
    assert before - y_mm[(t >= 1.5) & (t < 2.0)].min() > 10.0
    rep = validate(r)
    bal = rep.check("balance")
    (p,) = bal.figures["push_responses"]
    assert p["frames_outside"] > 0 and p["worst_margin_m"] < -0.03
    # measured: the foot placement lands the lifted left foot 3.7 mm from where it stood
    # (within foot_slip's 5 mm): the push response is a recovery and the row validates
    assert p["recovered"] and p["feet_moved_m"] < 0.005, rep.summary()
    assert bal.ok and rep.validated and rep.check("fall").ok, rep.summary()
    # without it the foot lands about 10 mm off (a small step): not excused, the row fails
    (free,) = balance_controllers(b, "aer_humanoid", "dynamic", "floor")
    assert isinstance(free, FeedbackBalance)
    free.place_per_s = free.place_p = 0.0
    rep = validate(rehearse(b, "aer_humanoid", "dynamic", ground="floor",
                            controllers=[free]))
    bal = rep.check("balance")
    (p,) = bal.figures["push_responses"]
    assert not p["recovered"] and "moved" in p["reason"], rep.summary()
    assert not bal.ok and not rep.validated
    assert "not recovered" in bal.fix and "`shove`" in bal.fix
    assert rep.check("fall").ok
    assert "rehearsed past the plan's end" in rep.summary()


def test_a_kinematic_rehearsal_applies_no_shove_and_keeps_the_plans_length() -> None:
    b = plan_scene("shove_braced", ["energetic"], [], "aer_humanoid")
    r = rehearse(b, "aer_humanoid", "kinematic")
    assert r.t_s[-1] == pytest.approx(b.duration_s, abs=1.0 / r.frame_rate_hz)
    assert r.t_s[-1] < 1.5
