"""Shape sets as data (thesis 5.5, 5.7): the shipped sets' formulas are the thesis's tables,
intensity interpolates from the neutral origin and extrapolates, states change where the
thesis says, perturbations stay in the region, anticipation negates; formulas are evaluated
by asteval with nothing but the documented names; a new set is a TOML file, no code."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from aer_robot.sim.shape.params import BY_NAME, anticipation, blend
from aer_robot.sim.shape.shapesets import (
    Context,
    ShapeSetError,
    load_shape_set,
    parse_shape_set,
    shape_set_names,
)
from aer_robot.sim.shape.solver import BodyShapeSolver

SHIPPED = ("alberts", "beauty_line", "interest_c", "interest_s", "keen_reach",
           "keen_reach_crouch", "reach", "recoil", "strong_recoil", "wary_reach")


@pytest.fixture(scope="module")
def solver() -> BodyShapeSolver:
    return BodyShapeSolver("aer_humanoid")


def test_shipped_sets_load_and_are_neutral_at_zero_intensity() -> None:
    assert set(SHIPPED) <= set(shape_set_names())
    for name in SHIPPED:
        s = load_shape_set(name)
        for theta in (-0.6, 0.0, 0.8):
            v = s.evaluate(Context(0.0, theta, 0.5, 0.3, True))
            for k, x in v.items():
                if k == "GazeFactor" or BY_NAME[k].kind != "number":
                    continue
                assert x == pytest.approx(BY_NAME[k].neutral), (name, k)


def test_keen_reach_is_table_5_4() -> None:
    s = load_shape_set("keen_reach")
    i, th = 0.7, 0.4
    v = s.evaluate(Context(i, th, 0.5, 0.3, True))
    assert (v["CorClass"], v["SagClass"], v["ColZState"], v["ColYState"]) == (
        "LargeS", "LargeC", "oppose", "oppose")
    assert v["SagAmp"] == pytest.approx(3.7 * i)
    assert v["TranAmp"] == pytest.approx((5.7 * th + 0.15) * i)
    assert v["PelvisY"] == pytest.approx((0.7 * th + 0.05) * i)
    assert v["RArmLen"] == pytest.approx(1.0 - 0.7 * i)
    assert v["LArmLen"] == pytest.approx(1.0 - 0.57 * i)
    assert v["RArmAngle"] == pytest.approx(math.degrees(0.5 * i))
    assert v["GazeFactor"] == 1.0 and v["CorAmp"] == 0.0


def test_strong_recoil_is_table_5_7() -> None:
    s = load_shape_set("strong_recoil")
    i, th = 0.8, -0.5
    f = -math.sqrt(0.5)
    v = s.evaluate(Context(i, th, 0.5, 0.5, True))
    assert v["CorAmp"] == pytest.approx(3.1 * i * f)
    assert v["TranAmp"] == pytest.approx(-3.9 * i * f)
    assert v["CentreOfMassX"] == pytest.approx(-0.86 * i * f)
    assert v["CentreOfMassZ"] == pytest.approx(-0.43 * i)
    assert v["lKnee"] == pytest.approx((0.55 - 0.05 * f) * i)
    assert v["rKnee"] == pytest.approx((0.55 + 0.05 * f) * i)
    assert v["RArmLen"] == pytest.approx(1.0 - i * (0.54 - 0.18 * f))
    assert v["AbXAmp"] == pytest.approx(-2.4 * i)


def test_alberts_range_changes_state_at_neutral_and_bends_knees_late() -> None:
    s = load_shape_set("alberts")
    soldier, old = s.evaluate(Context(-1.0)), s.evaluate(Context(1.0))
    assert soldier["SagClass"] == "SmallS" and old["SagClass"] == "LargeC"
    assert soldier["SagAmp"] == pytest.approx(2.2) and old["SagAmp"] == pytest.approx(2.6)
    assert soldier["ColYAmp"] == pytest.approx(-1.7) and old["ColYAmp"] == pytest.approx(1.1)
    assert soldier["CentreOfMassZ"] == pytest.approx(0.3)
    assert old["CentreOfMassZ"] == pytest.approx(-0.2)
    assert old["rKnee"] == pytest.approx(0.9) and soldier["rKnee"] == 0.0
    knees = [s.evaluate(Context(i))["rKnee"] for i in np.linspace(0, 1, 11)]
    assert all(k == 0.0 for k in knees[:6])       # straight over most of the range
    assert knees[-1] > knees[-3] > 0              # enters near the end
    # intensity extrapolates past the shape vector
    assert s.evaluate(Context(1.3))["SagAmp"] == pytest.approx(2.6 * 1.3)
    assert s.evaluate(Context(0.99))["RArmLen"] < 1.0 == s.evaluate(Context(-0.5))["RArmLen"]


def test_beauty_line_bent_knee_switches_with_sign(solver: BodyShapeSolver) -> None:
    s = load_shape_set("beauty_line")
    pos, neg = s.evaluate(Context(0.6)), s.evaluate(Context(-0.6))
    assert pos["lKnee"] > 0 == pos["rKnee"]
    assert neg["rKnee"] > 0 == neg["lKnee"]
    b = solver.body
    qp = solver.solve_shape_set("beauty_line", 0.6).q_rad
    qn = solver.solve_shape_set("beauty_line", -0.6).q_rad
    lk, rk = b.legs["l"].joints[3], b.legs["r"].joints[3]
    assert qp[lk] > 0.2 and qp[rk] < 0.05
    assert qn[rk] > 0.2 and qn[lk] < 0.05


def test_perturbation_stays_in_the_region_and_differs_by_seed() -> None:
    s = load_shape_set("interest_c")
    ctx = Context(0.7, 0.3, 0.5, 0.3, True)
    base = s.evaluate(ctx)
    draws = [s.evaluate(ctx, vary=1.0, seed=k) for k in range(5)]
    assert s.evaluate(ctx, vary=1.0, seed=3) == draws[3]     # deterministic per seed
    assert len({d["SagAmp"] for d in draws}) == 5            # never the same pose twice
    for d in draws:
        assert d["SagClass"] == base["SagClass"]            # same states: same region
        assert abs(d["SagAmp"] - base["SagAmp"]) < 4 * BY_NAME["SagAmp"].vary


def test_anticipation_is_a_negated_reduced_vector() -> None:
    s = load_shape_set("interest_s")
    ctx = Context(0.8, 0.3, 0.5, 0.3, True)
    v = s.evaluate(ctx)
    a = s.evaluate(ctx, anticipate=0.3)
    assert a["SagAmp"] == pytest.approx(-0.3 * v["SagAmp"])
    assert a["SagClass"] == v["SagClass"]
    assert anticipation({"RArmLen": 0.6, "rKnee": 0.4}, 0.5) == {"RArmLen": 1.2, "rKnee": 0.0}


@pytest.mark.parametrize("formula", ["__import__('os').system('true')", "open('/etc/passwd')",
                                     "i.__class__", "eval('1')", "[x for x in (1, 2)][0]",
                                     "lambda: 1"])
def test_formulas_cannot_escape(formula: str) -> None:
    data = {"params": {"SagAmp": formula}}
    with pytest.raises(ShapeSetError):
        parse_shape_set(data, "evil.toml", "evil")


def test_bad_sets_are_reported_with_file_and_key() -> None:
    with pytest.raises(ShapeSetError, match=r"SagAmpp.*did you mean 'SagAmp'"):
        parse_shape_set({"params": {"SagAmpp": "i"}}, "x.toml", "x")
    with pytest.raises(ShapeSetError, match=r"SagClass.*expected one of"):
        parse_shape_set({"states": {"SagClass": "'LargeX'"}}, "x.toml", "x")
    with pytest.raises(ShapeSetError, match=r"x\.toml: TranAmp"):
        parse_shape_set({"params": {"TranAmp": "thetaa * i"}}, "x.toml", "x")
    with pytest.raises(ShapeSetError, match="range"):
        parse_shape_set({"range": {"height": [1, 0]}}, "x.toml", "x")
    with pytest.raises(ShapeSetError, match=r"no shape set 'keen_rech'.*keen_reach"):
        load_shape_set("keen_rech")


def test_a_new_set_is_just_a_file(tmp_path: Path, solver: BodyShapeSolver) -> None:
    p = tmp_path / "slouch.toml"
    p.write_text('[shapeset]\ndescription = "a slovenly posture: pelvis thrust forward"\n'
                 '[states]\nSagClass = "LargeC"\n'
                 '[params]\nSagAmp = "1.5*i"\nPelvisX = "-0.15*i"\nCentreOfMassZ = "0.3*i"\n')
    sol = solver.solve_shape_set(str(p), 1.0)
    b = solver.body
    assert sol.q_rad[b.index["abdomen_pitch"]] == pytest.approx(0.225)
    assert sol.signals["balance_x_m"] > 0.01


def test_table_5_5_blend_rules() -> None:
    default = {"RArmAngle": 10.0, "RArmLen": 0.9, "ArmsVertical": True, "rKnee": 0.5,
               "lKnee": 0.5, "PelvisY": 0.2, "CentreOfMassZ": -0.3, "SagAmp": 1.6}
    # an action that asks for nothing analytic: the default's values come through
    out = blend(default, {"SagAmp": 3.0})
    assert out["rKnee"] == 0.5 and out["PelvisY"] == 0.2 and out["CentreOfMassZ"] == -0.3
    assert out["SagAmp"] == 3.0                # amplitudes are the action's (eqs 5.7-5.10)
    # an action that does ask
    act = {"RArmAngle": 5.0, "RArmLen": 0.95, "ArmsVertical": False, "lKnee": 0.1,
           "PelvisY": -0.1, "BalanceX": 0.01}
    out = blend(default, act)
    assert out["RArmAngle"] == 15.0            # arm angle: add the default's offset
    assert out["RArmLen"] == 0.9               # arm length: the default if shorter
    assert out["ArmsVertical"] is True         # either asks
    assert out["lKnee"] == 0.1 and "rKnee" not in out  # knee bend: the action's request
    assert out["PelvisY"] == -0.1              # twist: the action's
    assert out["BalanceX"] == 0.01 and "CentreOfMassZ" not in out  # COM: the action's
