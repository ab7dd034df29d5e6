"""The antagonistic actuator and equilibrium-point control against the thesis (6.2.2-6.2.7).

Real MuJoCo on tiny inline rigs: the thesis's 5 kg, 60 cm limb (aer_robot.sim.testbench) and the
humanoid's upper body for the gravity routines.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import brentq

from aer_robot.actuator import (
    antagonistic_from_pd,
    antagonistic_torque,
    isoangle_gains,
    pd_equivalent,
    pd_torque,
)
from aer_robot.sim.actuators import (
    GainSpace,
    count_equilibria,
    external_torque_rne,
    gravity_lever,
    transition_gains,
)
from aer_robot.sim.models import RobotModel, load_robot_model
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.testbench import GRAVITY_M_S2, Move, limb_plan, limb_robot

MASS_KG, LENGTH_M = 5.0, 0.6
MGR = MASS_KG * GRAVITY_M_S2 * LENGTH_M / 2  # 14.7 N.m: gravity torque of the horizontal limb


@pytest.fixture(scope="module")
def horizontal_limb(tmp_path_factory: pytest.TempPathFactory) -> RobotModel:
    return limb_robot(tmp_path_factory.mktemp("limb_h"), zero="horizontal")


@pytest.fixture(scope="module")
def upright_limb(tmp_path_factory: pytest.TempPathFactory) -> RobotModel:
    return limb_robot(tmp_path_factory.mktemp("limb_up"), zero="up", lower_rad=0.0,
                      upper_rad=3.0)


finite = st.floats(-3.0, 3.0)
gain = st.floats(0.0, 500.0)


@settings(max_examples=200, deadline=None)
@given(q=finite, qd=finite, kl=gain, kh=gain, kd=st.floats(0.0, 50.0))
def test_antagonistic_equals_its_pd_equivalent(q: float, qd: float, kl: float, kh: float,
                                               kd: float) -> None:
    """Eqs 6.23-6.28: same torque for every state; the inverse map recovers the gains."""
    lo, hi = -3.2, 3.4
    tau = antagonistic_torque(q, qd, kl, kh, kd, lo, hi)
    if kl + kh > 1e-9:
        k, sp = pd_equivalent(kl, kh, lo, hi)
        assert float(k) == pytest.approx(kl + kh)
        assert float(pd_torque(q, qd, k, sp, kd)) == pytest.approx(float(tau), abs=1e-9)
        kl2, kh2 = antagonistic_from_pd(k, sp, lo, hi)
        assert (float(kl2), float(kh2)) == pytest.approx((kl, kh), abs=1e-9)


@settings(max_examples=100, deadline=None)
@given(v=st.floats(-2.9, 2.9), t=st.floats(1.0, 500.0), f=st.floats(-5.0, 5.0))
def test_isoangle_gains_balance_the_external_torque(v: float, t: float, f: float) -> None:
    """Eq 6.10: at the requested angle the springs cancel the external torque (unless a
    spring would have to push, where the gains saturate)."""
    lo, hi = -3.1, 3.1
    kl, kh = isoangle_gains(v, t, lo, hi, f)
    assert float(kl + kh) == pytest.approx(t)
    if 0.0 < float(kh) < t:
        assert float(antagonistic_torque(v, 0.0, kl, kh, 0.0, lo, hi)) + f == pytest.approx(
            0.0, abs=1e-9)


@pytest.mark.parametrize(("gain_nm_per_rad", "expected_deg"), [(280.0, 3.0), (1680.0, 0.5)])
def test_thesis_gains_for_holding_the_limb_horizontal(
        horizontal_limb: RobotModel, gain_nm_per_rad: float, expected_deg: float) -> None:
    """6.2.2: a 5 kg, 60 cm limb held by a PD (no compensation) sags tau_G / k_s: a gain of
    about 280 keeps it within 3 degrees of horizontal, 1680 within 0.5 degrees."""
    plan = limb_plan(horizontal_limb, [Move(0.0, 0.1, 0.0, gain_nm_per_rad, gain_nm_per_rad,
                                            hold_s=2.5)])
    r = rehearse(plan, horizontal_limb, "dynamic", compensation={"*": "passive"}, settle_s=0.0)
    sag_deg = float(np.degrees(r.q_rad[-1, 0]))
    assert sag_deg == pytest.approx(expected_deg, rel=0.03)
    # the gain that gives exactly the thesis's error, from the simulated sag
    assert MGR / np.radians(expected_deg) == pytest.approx(gain_nm_per_rad, rel=0.03)


def test_compensation_holds_a_low_gain_arm(horizontal_limb: RobotModel,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    """6.2.2 equilibrium-point control: with the gravity estimate the loose limb holds the
    requested angle; the same gain without it sags (amount reported)."""
    plan = limb_plan(horizontal_limb, [Move(0.0, 0.1, 0.0, 40.0, 40.0, hold_s=2.5)])
    held = rehearse(plan, horizontal_limb, "dynamic", settle_s=0.0)
    loose = rehearse(plan, horizontal_limb, "dynamic", compensation={"*": "passive"},
                     settle_s=0.0)
    held_deg = abs(float(np.degrees(held.q_rad[-1, 0])))
    sag_deg = float(np.degrees(loose.q_rad[-1, 0]))
    with capsys.disabled():
        print(f"\n  tension 40 N.m/rad: compensated error {held_deg:.4f} deg, "
              f"uncompensated sag {sag_deg:.1f} deg")
    assert held_deg < 1.0
    assert sag_deg > 10.0


def _equilibrium(kl: float, kh: float, lo: float, hi: float) -> float:
    return float(brentq(lambda th: kl * (lo - th) + kh * (hi - th) + MGR * np.sin(th), -0.5, 3.6))


def _figure_6_12(robot: RobotModel, t0: float, t1: float, space: GainSpace,
                 u: np.ndarray) -> np.ndarray:
    """Equilibria along a transition between the set points .379 and 2.62 rad (Fig 6.12)."""
    sk = robot.skeleton
    lo, hi = float(sk.theta_low_rad[0]), float(sk.theta_high_rad[0])
    v0 = brentq(lambda v: v - 0.379 - MGR * np.sin(v) / t0, 0.0, 3.2)
    v1 = brentq(lambda v: v - 2.62 - MGR * np.sin(v) / t1, 0.0, 3.2)
    kl, kh = transition_gains(u, t0 + (t1 - t0) * u, v0, v1, t0, t1, MGR * np.sin(v0),
                              MGR * np.sin(v1), lo, hi, space=space)
    _, sp = pd_equivalent(kl, kh, lo, hi)
    assert (sp[0], sp[-1]) == pytest.approx((0.379, 2.62), abs=1e-9)
    return np.array([_equilibrium(a, b, lo, hi) for a, b in zip(kl, kh, strict=True)])


def test_figure_6_12_antagonistic_and_pd_differ_only_when_tension_changes(
        upright_limb: RobotModel) -> None:
    """6.2.5: interpolating in (kL, kH) or in (K, set point) gives the same equilibria at
    constant tension and at the ends; with tension 100 <-> 400 the antagonistic curves warp
    (increase above, decrease below the constant one), PD-space ones barely."""
    u = np.linspace(0.0, 1.0, 11)
    curves = {(t0, t1, s): _figure_6_12(upright_limb, t0, t1, s, u)
              for t0, t1 in ((100.0, 100.0), (100.0, 400.0), (400.0, 100.0))
              for s in (GainSpace.ANTAGONISTIC, GainSpace.PD)}
    a, p = GainSpace.ANTAGONISTIC, GainSpace.PD
    assert np.allclose(curves[100, 100, a], curves[100, 100, p], atol=1e-9)
    for t0, t1 in ((100.0, 400.0), (400.0, 100.0)):
        assert curves[t0, t1, a][[0, -1]] == pytest.approx(curves[t0, t1, p][[0, -1]])
        assert np.max(np.abs(curves[t0, t1, a] - curves[t0, t1, p])) > 0.4
    mid = 5
    assert curves[100, 400, a][mid] > curves[100, 100, a][mid] + 0.3
    assert curves[400, 100, a][mid] < curves[100, 100, a][mid] - 0.3
    # eq 6.33 holds along the antagonistic curve (F at the equilibrium)
    th = curves[100, 400, a]
    f = MGR * np.sin(th)
    rhs = ((400 * 2.62 - 100 * 0.379) * u + 100 * 0.379 + f) / ((400 - 100) * u + 100)
    assert th == pytest.approx(rhs, abs=1e-6)


@pytest.mark.parametrize("actuator", ["antagonistic", "pd"])
def test_figure_6_12_in_simulation(upright_limb: RobotModel, actuator: str) -> None:
    """A slow transition in MuJoCo follows the quasi-static curve of its gain space."""
    u = np.linspace(0.0, 1.0, 11)
    space = GainSpace(actuator)
    want = _figure_6_12(upright_limb, 100.0, 400.0, space, u)
    plan = limb_plan(upright_limb, [Move(0.0, 0.5, float(want[0]), 100.0, 100.0, hold_s=1.0),
                                    Move(1.5, 20.0, float(want[-1]), 100.0, 400.0)])
    r = rehearse(plan, upright_limb, "dynamic", actuator=actuator, settle_s=0.0)
    idx = np.searchsorted(r.t_s, 1.5 + 20.0 * u[:-1])
    assert r.q_rad[idx, 0] == pytest.approx(want[:-1], abs=0.05)


def test_low_gains_have_several_equilibria(upright_limb: RobotModel) -> None:
    """6.2.6 / Fig 6.13: a limb near upright under low gain has three equilibria (or an
    unstable one at the planned angle); a high gain has one."""
    sk = upright_limb.skeleton
    lo, hi = sk.theta_low_rad, sk.theta_high_rad
    m = upright_limb.model
    d = mujoco.MjData(m)
    angle = np.array([0.4])
    tau = external_torque_rne(m, d, angle)
    lever = gravity_lever(m, d, upright_limb.joint_ids)
    assert lever.torque_nm == pytest.approx(MGR * np.sin(angle))
    assert lever.stiffness_nm_per_rad == pytest.approx(MGR * np.cos(angle))
    counts = {}
    for t in (5.0, 10.0, 100.0):
        kl, kh = isoangle_gains(angle, t, lo, hi, tau)
        n_eq, slope = count_equilibria(angle, kl, kh, lo, hi, tau, lever, sk.lower_rad,
                                       sk.upper_rad)
        counts[t] = (int(n_eq[0]), float(slope[0]))
    assert counts[5.0][1] > 0  # below the gravity stiffness 13.5: unstable
    assert counts[10.0][0] >= 2  # several equilibria
    assert counts[100.0] == (1, pytest.approx(-100.0 + MGR * np.cos(0.4)))


def test_low_gain_warning_in_a_rehearsal(upright_limb: RobotModel) -> None:
    plan = limb_plan(upright_limb, [Move(0.0, 0.5, 0.4, 5.0, 5.0, hold_s=0.2)])
    r = rehearse(plan, upright_limb, "dynamic", settle_s=0.0)
    assert {w.kind for w in r.low_gain} >= {"unstable"}
    assert any("6.2.6" in w for w in r.warnings)
    tense = rehearse(limb_plan(upright_limb, [Move(0.0, 0.5, 0.4, 100.0, 100.0)]),
                     upright_limb, "dynamic", settle_s=0.0)
    assert not tense.low_gain


def test_gravity_by_inverse_dynamics_matches_the_subtree_lever() -> None:
    """mj_rne at qdot = 0 (the predictive estimate) equals the analytic subtree torque."""
    rm = load_robot_model("aer_torso")
    m = rm.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    q = rng.uniform(rm.skeleton.lower_rad, rm.skeleton.upper_rad)
    qpos = np.array(m.qpos0)
    qpos[rm.qpos_adr] = q
    tau = external_torque_rne(m, d, qpos)[rm.dof_adr]
    lever = gravity_lever(m, d, rm.joint_ids)
    assert tau == pytest.approx(lever.torque_nm, abs=1e-9)
    d.qpos[:] = qpos
    mujoco.mj_forward(m, d)
    assert tau == pytest.approx(-d.qfrc_bias[rm.dof_adr], abs=1e-9)


def test_limb_rig_is_the_thesis_limb(tmp_path: Path) -> None:
    rm = limb_robot(tmp_path)
    assert float(rm.model.body_mass[1]) == pytest.approx(MASS_KG)
    assert rm.joint_names == ("shoulder",)
