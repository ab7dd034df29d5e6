"""The Movement Property Integrator end to end (7.3-7.4, 8, 9.3) on the default robot."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from aer_robot.brep import BRep, TransitionElement
from aer_robot.errors import InputError
from aer_robot.mpi import Planner
from aer_robot.properties.base import Category, Combine, Level, Param, Property
from aer_robot.properties.registry import default_registry
from aer_robot.scene import load_scene

ARM_ACTION = """
<Action> reach
<Pose>
SetDuration ABS 1.0
SetHoldTime ABS 0.2
dof abdomen_pitch 0.2
dof chest_pitch 0.1
dof r_collar_yaw 0.1
dof r_shoulder_pitch -1.0
dof r_elbow_pitch -0.8
dof r_forearm_yaw 0.5
dof r_wrist_pitch 0.3
</Pose>
<Pose>
SetDuration ABS 1.0
dof abdomen_pitch 0
dof chest_pitch 0
dof r_collar_yaw 0
dof r_shoulder_pitch 0
dof r_elbow_pitch 0
dof r_forearm_yaw 0
dof r_wrist_pitch 0
</Pose>
</Action>

<Action> Wave
<Cycle>
<Pose>
SetDuration ABS 0.5
dof l_shoulder_roll 1.0
</Pose>
<Pose>
SetDuration ABS 1.0
dof l_shoulder_roll 0.5
</Pose>
</Cycle>
</Action>
"""


def write_scene(tmp: Path, body: str, edits: str | None = None, robot: str = "aer_humanoid"
                ) -> Path:
    (tmp / "test.act").write_text(ARM_ACTION)
    lines = [f"robot {robot}", "actions test.act"]
    if edits is not None:
        (tmp / "my.edits").write_text(edits)
        lines.append("edits my.edits")
    scene = tmp / "test.scene"
    scene.write_text("\n".join(lines) + "\n" + body)
    return scene


def plan(scene: Path, **kw: object) -> BRep:
    return Planner().plan(load_scene(scene, **kw))  # type: ignore[arg-type]


def elements(b: BRep, action: str, pose: int | None = None) -> list[TransitionElement]:
    return [e for e in b.all_elements() if e.label.action == action
            and (pose is None or e.label.pose == pose)]


def test_thesis_worked_example_set_duration(tmp_path: Path) -> None:
    # 8.1.1: ABS 4, then ABS 2, then REL 1.5 on pose 1 of cycle 0 of Wave gives 3 s
    edits = "SetDuration Wave 0 1 ABS 4\nSetDuration Wave 0 1 ABS 2\nSetDuration Wave 0 1 REL 1.5\n"
    b = plan(write_scene(tmp_path, "track a\n  0 Wave\n", edits))
    (e,) = elements(b, "Wave", 1)
    assert e.duration_s == pytest.approx(3.0)
    (e0,) = elements(b, "Wave", 0)
    assert e0.duration_s == pytest.approx(0.5)  # pose 0 untouched
    assert [p.params for p in e.provenance["duration_s"]] == [
        "ABS 1 cascade", "ABS 4 cascade", "ABS 2 cascade", "REL 1.5 cascade"]


def test_forward_and_reverse_succession_follow_hierarchy(tmp_path: Path, skeleton) -> None:
    for direction in ("normal", "reverse"):
        edits = f"VarySuccession {{reach 0 0}} {direction} 0.1\n"
        b = plan(write_scene(tmp_path, "track a\n  0 reach\n", edits))
        pose0 = elements(b, "reach", 0)
        depths = {e.track: skeleton.dof_depth(e.track) for e in pose0}
        lo, hi = min(depths.values()), max(depths.values())
        for e in pose0:
            k = depths[e.track] - lo if direction == "normal" else hi - depths[e.track]
            assert e.start_s == pytest.approx(0.1 * k), (direction, e.track)
        # the second pose is untouched by the pose-0 edit, and starts after pose 0 ends
        pose1 = elements(b, "reach", 1)
        assert min(e.start_s for e in pose1) >= max(e.end_s for e in pose0) - 1e-9


def test_succession_branches_in_parallel(tmp_path: Path) -> None:
    body = "track a\n  0 reach\ntrack b\n  0 Wave\n"
    b = plan(write_scene(tmp_path, body, "VarySuccession {*} normal 0.05\n"))
    by_track = {e.track: e for e in elements(b, "reach", 0)}
    # abdomen (depth 1) first, chest 2, collar 3, shoulder 4, elbow 5, forearm 6, wrist 7
    order = ["abdomen_pitch", "chest_pitch", "r_collar_yaw", "r_shoulder_pitch",
             "r_elbow_pitch", "r_forearm_yaw", "r_wrist_pitch"]
    starts = [by_track[t].start_s for t in order]
    assert np.allclose(np.diff(starts), 0.05)


@pytest.mark.parametrize(("sketch", "dur", "hold"), [
    ("old_man", 1.8, 3.0), ("energetic", 0.8, 0.02), ("dejected", 1.3, 5.0)])
def test_sketch_timing_factors(sketch: str, dur: float, hold: float) -> None:
    base = Planner().plan(load_scene("greeting"))
    styled = Planner().plan(load_scene("greeting", sketches=[sketch]))
    key = {(e.label, e.track): e for e in base.all_elements()}
    n = 0
    for e in styled.all_elements():
        b = key[(e.label, e.track)]
        assert e.duration_s == pytest.approx(b.duration_s * dur)
        assert e.hold_s == pytest.approx(b.hold_s * hold)
        n += 1
    assert n == len(key) > 40
    slower = styled.duration_s / base.duration_s
    assert (slower > 1.2) if dur > 1 else (slower < 0.9)


def test_old_man_table_9_1_effects(skeleton) -> None:
    base = Planner().plan(load_scene("greeting"))
    old = Planner().plan(load_scene("greeting", sketches=["old_man"]))
    b = {(e.label, e.track): e for e in base.all_elements()}
    for e in old.all_elements():
        # flattened transitions: AVG 0 0 0 0 with the default ease-in-out
        assert e.curve.as_tuple() == (0.5, 0.0, 0.5, 0.0)
        ref = b[(e.label, e.track)]
        if e.track == "neck_yaw" and ref.value is not None:
            assert e.value == pytest.approx(ref.value * 0.5)  # {* * * 16} REL 0.5
        if e.track in ("l_shoulder_roll", "r_shoulder_roll") and ref.value:
            assert abs(e.value) == pytest.approx(abs(ref.value) * 0.8)  # VaryExtent 0.8
        if e.track in ("r_forearm_yaw", "l_forearm_yaw"):  # DOFs 33 and 24 shake
            assert e.offsets and e.offsets[0].frequency_hz == 7
            assert e.offsets[0].amplitude == pytest.approx(0.017)
        else:
            assert not e.offsets
    assert any("SetCharShapeParam" in w for w in old.warnings)


def test_dejected_tension_maps_thesis_units(skeleton) -> None:
    b = Planner().plan(load_scene("greeting", sketches=["dejected"]))
    unit = skeleton.thesis_tension_unit_nm_per_rad
    for e in b.all_elements():
        if e.track in ("r_shoulder_roll", "r_shoulder_pitch", "l_shoulder_yaw"):
            assert (e.start_tension, e.end_tension) == pytest.approx((400 * unit, 100 * unit))
            assert e.start_damping == pytest.approx(10 * unit)
        if e.track == "neck_yaw":
            assert (e.start_tension, e.end_tension) == pytest.approx((100 * unit, 50 * unit))
    s = b.sample(np.array([0.0, 0.35, 0.6]))
    k = s.tracks.index("r_shoulder_roll")
    assert s.tension[0, k] > s.tension[1, k] > s.tension[2, k] - 1e-12  # falls in the move


def test_plan_is_deterministic_and_roundtrips(skeleton) -> None:
    a = Planner().plan(load_scene("greeting", sketches=["old_man"])).dumps()
    b = Planner().plan(load_scene("greeting", sketches=["old_man"])).dumps()
    assert a == b
    back = BRep.from_json(json.loads(a), skeleton)
    assert back.dumps() == a
    t = np.linspace(0, back.duration_s, 333)
    orig = Planner().plan(load_scene("greeting", sketches=["old_man"]))
    assert np.array_equal(orig.sample(t).value, back.sample(t).value)


def test_missing_dofs_reported_on_small_robot(tmp_path: Path) -> None:
    # aer_small20 performs 4 of the reach's 14 DOF entries: planned only when allowed
    inputs = load_scene(write_scene(tmp_path, "track a\n  0 reach\n", robot="aer_small20"))
    inputs.allow_missing = True
    b = Planner().plan(inputs)
    msg = " ".join(b.warnings)
    for dof in ("abdomen_pitch", "chest_pitch", "r_collar_yaw", "r_forearm_yaw"):
        assert dof in msg
    performed = {e.track for e in b.all_elements()}
    assert {"r_shoulder_pitch", "r_elbow_pitch"} <= performed
    assert "abdomen_pitch" not in performed


def test_unknown_property_is_one_clear_error(tmp_path: Path) -> None:
    scene = write_scene(tmp_path, "track a\n  0 reach\n",
                        "SetDuration {*} REL 2\nSetDuraton {*} REL 1.5\n")
    with pytest.raises(InputError) as ei:
        load_scene(scene)
    err = ei.value
    assert err.location.line == 2 and err.location.column == 1
    assert err.suggestion == "SetDuration"
    assert "my.edits:2:1" in str(err)


def test_bad_dof_and_bad_values_name_their_place(tmp_path: Path) -> None:
    (tmp_path / "bad.act").write_text("<Action> x\n<Pose>\ndof r_elbo_pitch 0.3\n</Pose>\n"
                                      "</Action>\n")
    (tmp_path / "s.scene").write_text("actions bad.act\ntrack a\n  0 x\n")
    with pytest.raises(InputError) as ei:
        load_scene(tmp_path / "s.scene")
    assert ei.value.location.line == 3 and ei.value.suggestion == "r_elbow_pitch"
    scene = write_scene(tmp_path, "track a\n  0 reach\n", "SetDuration {*} REL fast\n")
    with pytest.raises(InputError, match=r"my\.edits:1:21"):
        load_scene(scene)
    scene = write_scene(tmp_path, "track a\n  0 reach\n",
                        "SetTransitionFunction {*} ABS 1.5 -2 5 -2\n")
    with pytest.raises(InputError, match="fold back"):
        load_scene(scene)
    scene = write_scene(tmp_path, "track a\n  0 reach\n", "SetDuration {*} AVG 2\n")
    with pytest.raises(InputError, match="ABS, REL"):
        load_scene(scene)


def test_sketch_must_be_global(tmp_path: Path) -> None:
    (tmp_path / "local.sketch").write_text("SetDuration {reach} REL 2\n")
    scene = write_scene(tmp_path, "track a\n  0 reach\n")
    with pytest.raises(InputError, match="global pattern"):
        load_scene(scene, sketches=[str(tmp_path / "local.sketch")])


def test_sampling_values_and_holds(tmp_path: Path) -> None:
    b = plan(write_scene(tmp_path, "track a\n  0 reach\n"))
    s = b.sample(np.array([0.0, 0.5, 1.0, 1.1, 2.2, 5.0]))
    col = s.column("r_shoulder_pitch")
    assert col[0] == 0.0
    assert col[1] == pytest.approx(-0.5)  # ease-in-out is symmetric: half way at t = 0.5
    assert col[2] == pytest.approx(-1.0) and col[3] == pytest.approx(-1.0)  # hold
    assert col[4] == pytest.approx(0.0) and col[5] == pytest.approx(0.0)
    # zero-torque equilibrium of the two springs is the planned value (eq 6.10)
    i = s.tracks.index("r_shoulder_pitch")
    lo, hi = skel_th(b, i)
    eq = (s.k_low[:, i] * lo + s.k_high[:, i] * hi) / (s.k_low[:, i] + s.k_high[:, i])
    assert np.allclose(eq, col)


def skel_th(b: BRep, i: int) -> tuple[float, float]:
    return float(b.skeleton.theta_low_rad[i]), float(b.skeleton.theta_high_rad[i])


def test_fast_sampling_matches_plain_python_reference() -> None:
    b = Planner().plan(load_scene("greeting", sketches=["old_man"]))
    t = np.linspace(0, b.duration_s, 997)
    fast = b.sample(t)
    for name in ("r_shoulder_roll", "r_forearm_yaw", "neck_yaw", "balance_y_m"):
        ref = []
        for ti in t:
            v = b.skeleton.rest_value(name)
            for e in b.tracks[name]:
                if ti < e.start_s:
                    break
                v0 = b.start_value(e)
                v1 = v0 if e.value is None else e.value
                if ti < e.start_s + e.duration_s:
                    p = float(e.curve.progress((ti - e.start_s) / e.duration_s))
                    v = v0 + (v1 - v0) * p
                else:
                    v = v1
                if ti <= e.end_s:
                    for c in e.offsets:
                        v += float(c.evaluate(ti - e.start_s, e.end_s - e.start_s))
            ref.append(v)
        assert np.allclose(fast.column(name), ref, atol=1e-9), name


def test_vary_amplitude_forms(tmp_path: Path) -> None:
    base = plan(write_scene(tmp_path, "track a\n  0 Wave\n"))
    same = plan(write_scene(tmp_path, "track a\n  0 Wave\n", "VaryAmplitude {Wave} 1\n"))
    small = plan(write_scene(tmp_path, "track a\n  0 Wave\n", "VaryAmplitude {Wave} 0.5\n"))
    ref = plan(write_scene(tmp_path, "track a\n  0 Wave\n", "VaryAmplitude {Wave} 0.5 rest\n"))
    v = [e.value for e in base.tracks["l_shoulder_roll"]]
    assert [e.value for e in same.tracks["l_shoulder_roll"]] == v
    # eqs 5.11-5.17 from rest 0 -> 1.0 -> 0.5:
    # pose 0: mean of (0.5 + 0.5*0.5) and (0.75 + 0.5*0.25) = 0.8125; pose 1: 0.75 - 0.125
    got = [e.value for e in small.tracks["l_shoulder_roll"]]
    assert got == pytest.approx([0.8125, 0.625])
    assert [e.value for e in ref.tracks["l_shoulder_roll"]] == pytest.approx([0.5, 0.25])


def test_vary_extent_blends_toward_arms_down(tmp_path: Path) -> None:
    base = plan(write_scene(tmp_path, "track a\n  0 reach\n"))
    wide = plan(write_scene(tmp_path, "track a\n  0 reach\n", "VaryExtent {*} 1.3\n"))
    b = {e.label: e.value for e in base.all_elements()}
    for e in wide.all_elements():
        if e.track == "r_shoulder_pitch" and b[e.label]:
            assert e.value == pytest.approx(1.3 * b[e.label])
        if e.track == "abdomen_pitch":
            assert e.value == b[e.label]  # not an arm joint


def test_set_rhythm_puts_poses_on_beats(tmp_path: Path) -> None:
    b = plan(write_scene(tmp_path, "track a\n  0.1 Wave\n  2.2 Wave as w2\n",
                         "SetRhythm {*} 120 1,2 0.25\n"))
    beat = 0.5
    starts = sorted({round(e.start_s, 9) for e in b.all_elements()})
    assert all(abs(s / beat - round(s / beat)) < 1e-9 for s in starts), starts
    spans = sorted({round(e.duration_s + e.hold_s, 9) for e in b.all_elements()})
    assert spans == [0.5, 1.0]


def test_synchronize_links_and_time_points(tmp_path: Path) -> None:
    edits = "Synchronize {Wave} end reach\n"
    b = plan(write_scene(tmp_path, "track a\n  0 reach\ntrack b\n  0.3 Wave\n", edits))
    end_reach = max(e.end_s for e in elements(b, "reach"))
    end_wave = max(e.end_s for e in elements(b, "Wave"))
    assert end_wave == pytest.approx(end_reach)
    b = plan(write_scene(tmp_path, "track a\n  0 reach\n  2.5 Wave\n",
                         "Synchronize {Wave} time 4.0 1\n"))
    assert min(e.start_s for e in elements(b, "Wave")) == pytest.approx(4.0)


def test_generated_weight_shifts_cover_the_performance(tmp_path: Path) -> None:
    b = plan(write_scene(tmp_path, "track a\n  0 reach\n  2.4 Wave\n",
                         "GenerateWeightShifts {*} 1.2 0.015\n"))
    shifts = b.tracks["balance_y_m"]
    assert len(shifts) >= 3
    assert {round(abs(e.value or 0), 6) for e in shifts} == {0.015}
    assert np.all(np.sign([e.value for e in shifts[:-1]]) != np.sign([e.value for e in shifts[1:]]))


def test_composite_and_user_property(tmp_path: Path) -> None:
    b = plan(write_scene(tmp_path, "track a\n  0 reach\n", "Languid {*} 1.5\n"))
    e = elements(b, "reach", 0)[0]
    assert e.duration_s == pytest.approx(1.5)
    assert e.curve.as_tuple() == (0.5, 0.0, 0.5, 0.0)

    class Freeze(Property):
        """A user property: the transition keeps its start value (no movement)."""

        name = "Freeze"
        category = Category.SHAPE
        min_level = Level.DOF
        params = (Param("flag", "bool"),)

        def apply(self, ctx, node) -> None:  # type: ignore[no-untyped-def]
            e = ctx.element(node)
            if e is not None and self.values["flag"]:
                e.value = None

    reg = default_registry()
    reg.register(Freeze)
    scene = write_scene(tmp_path, "track a\n  0 reach\n", "Freeze {* * * r_elbow_pitch} true\n")
    b = Planner(registry=reg).plan(load_scene(scene, registry=reg))
    assert all(e.value is None for e in b.tracks["r_elbow_pitch"])
    assert all(e.value is not None for e in b.tracks["r_shoulder_pitch"])
    assert Combine.ABS in Freeze.combine_types


def test_local_duration_keeps_later_starts(tmp_path: Path) -> None:
    cascade = plan(write_scene(tmp_path, "track a\n  0 Wave\n", "SetDuration {Wave 0 0} ABS 0.2\n"))
    local = plan(write_scene(tmp_path, "track a\n  0 Wave\n",
                             "SetDuration {Wave 0 0} ABS 0.2 local\n"))
    assert elements(cascade, "Wave", 1)[0].start_s == pytest.approx(0.2)
    # local: pose 1 keeps its start, the gap is then closed by the elastic timeline only
    # if nothing else holds it (here nothing does)
    assert elements(local, "Wave", 0)[0].tags.get("local_scale") is False


def test_thesis_postures_load_verbatim() -> None:
    from aer_robot.posture import load_posture
    from aer_robot.scene import configs_dir

    old = load_posture(configs_dir() / "postures" / "oldMan.shp").values
    assert old == {"RArmLen": 0.9, "LArmLen": 0.9, "SagClass": "SmallC", "SagCentre": 1.6,
                   "ColYCentre": 1.0, "ColZCentre": -2.6, "ArmsVertical": True,
                   "rKnee": 0.5, "lKnee": 0.5}
    en = load_posture(configs_dir() / "postures" / "energetic.shp").values
    assert en["LArmAngle"] == 6.5 and en["SagClass"] == "SmallS"  # the later line wins
    de = load_posture(configs_dir() / "postures" / "dejected.shp").values
    assert de["CorClass"] == "LargeC" and de["LArmAngle"] == -3.0


def test_bad_posture_reference_and_key(tmp_path: Path) -> None:
    (tmp_path / "a.sketch").write_text("SetCharShapeParam {*} 1 load nothere.shp\n")
    scene = write_scene(tmp_path, "track a\n  0 reach\n")
    with pytest.raises(InputError) as ei:
        load_scene(scene, sketches=[str(tmp_path / "a.sketch")])
    assert ei.value.location.line == 1 and ei.value.location.column == 30
    (tmp_path / "b.shp").write_text("SagClass SmallC\nSagCenter 1.6\n")
    (tmp_path / "b.sketch").write_text("SetCharShapeParam {*} 1 load b.shp\n")
    with pytest.raises(InputError) as ei:
        load_scene(scene, sketches=[str(tmp_path / "b.sketch")])
    assert ei.value.location.line == 2 and ei.value.suggestion == "SagCentre"


def test_energetic_and_dejected_table_effects() -> None:
    base = Planner().plan(load_scene("greeting"))
    b = {(e.label, e.track): e for e in base.all_elements()}
    en = Planner().plan(load_scene("greeting", sketches=["energetic"]))
    for e in en.all_elements():
        assert e.curve.as_tuple() == (0.5, 0.0, 2.0, 0.0)  # AVG 0 0 3 0 with 1 0 1 0
        ref = b[(e.label, e.track)]
        if e.track.endswith("shoulder_roll") and ref.value:
            assert e.value == pytest.approx(1.3 * ref.value)  # VaryExtent 1.3
    de = Planner().plan(load_scene("greeting", sketches=["dejected"]))
    for e in de.all_elements():
        ref = b[(e.label, e.track)]
        assert e.curve.as_tuple() == ref.curve.as_tuple()  # warped by tension, not curves
        if e.track.endswith("shoulder_roll") and ref.value:
            assert e.value == pytest.approx(0.9 * ref.value)  # VaryExtent 0.9
    # forward succession of 0.1 s per joint step: the wave's forearm lags its shoulder
    wave = {e.track: e for e in de.all_elements() if str(e.label).startswith("{wave 0 0")}
    assert wave["r_forearm_yaw"].start_s - wave["r_shoulder_roll"].start_s == pytest.approx(
        0.2 * 1.0, rel=0.35)


def test_tension_levels_use_the_calibrated_scale(tmp_path: Path, skeleton) -> None:
    edits = ("SetTensionValues {* * * r_shoulder_pitch} ABS very_tense loose\n"
             "SetTension {* * * r_elbow_pitch} ABS medium\n"
             "SetTension {* * * r_wrist_pitch} ABS 200\n")
    b = plan(write_scene(tmp_path, "track a\n  0 reach\n", edits))
    sh = b.tracks["r_shoulder_pitch"][0]
    assert sh.start_tension == pytest.approx(skeleton.tension_scale["r_shoulder_pitch"]
                                             ["very_tense"])
    assert sh.end_tension == pytest.approx(skeleton.tension_scale["r_shoulder_pitch"]["loose"])
    assert sh.start_tension > sh.end_tension
    el = b.tracks["r_elbow_pitch"][0]
    assert el.start_tension == el.end_tension == pytest.approx(
        skeleton.tension_level("r_elbow_pitch", "medium"))
    wr = b.tracks["r_wrist_pitch"][0]
    assert wr.start_tension == pytest.approx(200 * skeleton.thesis_tension_unit_nm_per_rad)
    # a joint without a calibrated scale (the legs) gets the level's multiple of the default
    assert skeleton.tension_level("l_knee_pitch", "tense") == pytest.approx(
        2 * skeleton.default_tension_nm_per_rad)
    bad = write_scene(tmp_path, "track a\n  0 reach\n", "SetTension {*} REL tense\n")
    with pytest.raises(InputError, match="ABS with a tension level"):
        plan(bad)


def test_an_edit_line_that_matches_nothing_is_warned(tmp_path: Path) -> None:
    """An animator's edit whose label reaches no action or node is named (file and line);
    a sketch's line may match nothing in a given script without a warning."""
    edits = tmp_path / "typo.edits"
    edits.write_text("SetTensionValues {greet_wave 1 * r_shoulder*} tense tense\n"
                     "SetTensionValues {no_such_action} tense tense\n"
                     "SetTensionValues {greet_wave * * r_wrist*} very_loose very_loose\n")
    sketch = tmp_path / "any.sketch"
    sketch.write_text("SetTensionValues {* 7 *} tense tense\n")  # no action has 8 cycles
    inputs = load_scene("wave", edits=[str(edits)], sketches=[str(sketch)],
                        robot="aer_humanoid")
    brep = Planner().plan(inputs)
    nothing = [w for w in brep.warnings if "matches nothing" in w]
    assert len(nothing) == 2, brep.warnings
    assert f"{edits}:1:" in nothing[0] and "r_shoulder" in nothing[0]
    assert f"{edits}:2:" in nothing[1]
    assert not any(str(sketch) in w for w in brep.warnings)
