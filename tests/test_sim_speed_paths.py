"""The fast paths of the rehearsal (issue 16.2) give what the general paths give, bit for bit:
the feedback balance controller's array updates against its ControlParam overrides (7.5.1),
the rehearsal through either, its 2 x 2 solve against LAPACK's, and the lexer's regex scan
of brace-free lines against its character loop (7.3). No timing here: speed is measured in
benchmarks/bench_rehearsal.py."""

from __future__ import annotations

import random
from collections.abc import Mapping

import mujoco
import numpy as np
import pytest

from aer_robot.brep import BRep, ControlParam
from aer_robot.errors import InputError
from aer_robot.formats import lexer
from aer_robot.planning import plan_scene
from aer_robot.sim.balance_control import FeedbackBalance, _solve2
from aer_robot.sim.rehearsal import Rehearsal, SimState
from aer_robot.sim.simulate import rehearse


class _OverridesOnly:
    """FeedbackBalance seen through the ReactiveController protocol alone (no arrays)."""

    def __init__(self, inner: FeedbackBalance) -> None:
        self.inner = inner
        self.rate_hz = inner.rate_hz
        self.predictive_dofs = inner.predictive_dofs

    def before_step(self, t_s: float, state: SimState) -> Mapping[str, ControlParam] | None:
        return self.inner.before_step(t_s, state)


def _floor(brep: BRep, wrap: bool) -> Rehearsal:
    fb = FeedbackBalance(brep, "aer_humanoid")
    ctl = _OverridesOnly(fb) if wrap else fb
    return rehearse(brep, "aer_humanoid", "dynamic", ground="floor", controllers=[ctl],
                    end_s=2.0)


def test_the_array_path_of_the_feedback_balance_is_the_override_path() -> None:
    brep = plan_scene("greeting", [], [], None)
    fast, general = _floor(brep, wrap=False), _floor(brep, wrap=True)
    for name in ("q_rad", "qdot_rad_s", "k_low", "k_high", "k_damping", "torque_nm", "com_m"):
        a, b = getattr(fast, name), getattr(general, name)
        assert np.array_equal(a, b), name
    # and the overrides were there: the stance ankles' gains differ from the plan's
    legs = [fast.dof_names.index(n) for n in ("l_ankle_pitch", "r_ankle_pitch")]
    plan = brep.sample(fast.t_s)
    assert not np.allclose(fast.k_high[:, legs], plan.k_high[:, legs])


def test_before_step_wraps_control_arrays() -> None:
    brep = plan_scene("greeting", [], [], None)
    fb_a, fb_b = FeedbackBalance(brep, "aer_humanoid"), FeedbackBalance(brep, "aer_humanoid")
    r = _floor(brep, wrap=False)
    m = r.model
    d = mujoco.MjData(m)
    n_d = len(r.dof_names)
    rng = np.random.default_rng(7)
    for f, t_s in enumerate(r.frame_t_s[:40]):
        d.qpos[:] = r.frame_qpos[f]
        mujoco.mj_forward(m, d)
        planned = np.concatenate([rng.uniform(-1, 1, n_d), -rng.uniform(5, 20, n_d),
                                  -rng.uniform(0.1, 1, n_d)])
        state = SimState(float(t_s), f, d.qpos[:n_d].copy(), d.qvel[:n_d].copy(),
                         d.qpos.copy(), d.qvel.copy(), d, planned)
        arrays = fb_a.control_arrays(float(t_s), state)
        overrides = fb_b.before_step(float(t_s), state)
        assert arrays is not None and overrides is not None
        dofs, value, params = arrays
        assert [r.dof_names[j] for j in dofs] == list(overrides)
        for j, v, p in zip(dofs, value, params, strict=True):
            cp = overrides[r.dof_names[j]]
            assert (cp.value, cp.k_low, cp.k_high, cp.k_damping, cp.theta_low,
                    cp.theta_high) == (v, *p)


def test_the_2x2_solve_is_lapacks() -> None:
    rng = np.random.default_rng(0)
    for _ in range(5000):
        a = rng.normal(size=(2, 2)) * rng.choice([1e-3, 1.0, 30.0])
        b = rng.normal(size=2)
        x = _solve2(*a.ravel().tolist(), *b.tolist())
        assert x is not None
        assert x == tuple(np.linalg.solve(a, b).tolist())
    assert _solve2(1.0, 2.0, 2.0, 4.0, 1.0, 1.0) is None  # singular
    assert _solve2(0.0, 0.0, 0.0, 0.0, 1.0, 1.0) is None
    assert _solve2(float("nan"), 1.0, 1.0, 1.0, 1.0, 1.0) is None


def test_the_regex_scan_is_the_character_loop() -> None:
    alphabet = ["a", "1", ".", "-", " ", "\t", "#", ",", "\u00a0", "\u2003", "\x1c", "\x85",
                "\u200b", "\x0b", "\x0c"]
    rng = random.Random(1)
    for _ in range(20000):
        raw = "".join(rng.choice(alphabet) for _ in range(rng.randint(0, 16)))
        fast = lexer._lex_plain(raw, 3, "f")
        try:
            slow = lexer._lex_braces(raw, 3, "f")
        except InputError:  # pragma: no cover - brace-free lines raise nothing
            raise AssertionError(raw) from None
        assert fast == slow, repr(raw)
    # lines with braces still go through the loop (patterns, their errors)
    assert [t.text for t in lexer.lex("SetShake {a b} ABS 1 # c", "f").lines[0].tokens] == [
        "SetShake", "{a b}", "ABS", "1"]
    with pytest.raises(InputError):
        lexer.lex("x {a", "f")
