"""BRep commands (Tables 7.2-7.4), queries (Table 7.5), sampling and JSON (7.2)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from aer_robot.actions import ActionDesc, Script, ScriptEntry
from aer_robot.actuator import isoangle_gains
from aer_robot.brep import BRep, ControlParam, TransitionElement
from aer_robot.curves import PRESETS, OffsetCurve
from aer_robot.errors import AerError, PlanError, SkeletonError, SourceLocation
from aer_robot.labels import Label, parse_pattern


def te(track: str, start: float, dur: float, hold: float, value: float | None, pose: int = 0,
       action: str = "a") -> TransitionElement:
    return TransitionElement(track, Label(action, 0, pose, track, 0), 0, start, dur, hold, value)


def test_structural_attribute_and_tag_commands(skeleton) -> None:
    b = BRep(skeleton)
    e1 = b.add_transition_element(te("neck_yaw", 1.0, 1.0, 0.5, 0.4))
    e0 = b.add_transition_element(te("neck_yaw", 0.0, 0.5, 0.0, -0.2))
    assert b.tracks["neck_yaw"] == [e0, e1]  # kept time-ordered
    b.insert_pose([te("neck_yaw", 0.5, 0.3, 0.0, 0.1, pose=9)], at_s=0.5)
    assert [round(e.start_s, 6) for e in b.tracks["neck_yaw"]] == [0.0, 0.5, 1.3]
    b.validate()
    b.shift_times(e1, 0.2)
    b.set_stop_time(e1, e1.start_s + 2.0)
    assert e1.hold_s == pytest.approx(1.0)
    BRep.set_tag(e1, "sync", 1.0)
    BRep.set_tag(e1, "sync", 3.0, blend=True)
    assert BRep.get_tag(e1, "sync") == 2.0
    BRep.set_action_label(e1, Label("b"))
    assert b.get_elements_with_name(Label("b")) == [e1]
    pat = parse_pattern("{a 0 0}", skeleton, SourceLocation("t"))
    assert b.get_elements_with_name(pat) == [e0]
    assert BRep.get_duration(e0) == 0.5 and BRep.get_stop_time(e0) == 0.5
    assert BRep.get_dof_value(e0) == -0.2 and BRep.get_start_time(e1) == pytest.approx(1.5)
    b.remove_transition_element(e0)
    assert e0 not in b.tracks["neck_yaw"]
    with pytest.raises(PlanError):
        b.remove_transition_element(e0)
    with pytest.raises(SkeletonError, match="did you mean 'neck_yaw'"):
        b.add_transition_element(te("nek_yaw", 0, 1, 0, 0))


def test_overlap_is_rejected_by_validate(skeleton) -> None:
    b = BRep(skeleton)
    b.add_transition_element(te("neck_yaw", 0.0, 1.0, 0.0, 0.1))
    b.add_transition_element(te("neck_yaw", 0.5, 1.0, 0.0, 0.2, pose=1))
    with pytest.raises(PlanError, match="overlaps"):
        b.validate()


def test_control_params_validated(skeleton) -> None:
    b = BRep(skeleton)
    d = skeleton.dof("neck_yaw")
    b.set_control_params("neck_yaw", 10, ControlParam(0.1, 1.0, 2.0, 0.1, d.theta_low_rad,
                                                      d.theta_high_rad))
    assert ("neck_yaw", 10) in b.control_params
    with pytest.raises(AerError, match=">= 0"):
        ControlParam(0.1, -1.0, 2.0, 0.1, d.theta_low_rad, d.theta_high_rad)
    with pytest.raises(AerError, match="between"):
        ControlParam(5.0, 1.0, 2.0, 0.1, d.theta_low_rad, d.theta_high_rad)


def test_sampling_any_order_and_offsets(skeleton) -> None:
    b = BRep(skeleton)
    e = b.add_transition_element(te("r_elbow_pitch", 0.0, 1.0, 1.0, -1.0))
    e.curve = PRESETS["overshoot"]
    e.offsets = (OffsetCurve(0.01, 5.0),)
    e.start_tension, e.end_tension = 8.0, 2.0
    b.touched()
    t = np.array([1.7, 0.2, 2.5, 0.0, 0.9])
    s = b.sample(t)
    order = np.argsort(t)
    s2 = b.sample(t[order])
    col, col2 = s.column("r_elbow_pitch"), s2.column("r_elbow_pitch")
    assert np.allclose(col[order], col2)
    assert s.times_s.tolist() == t.tolist()
    i = s.tracks.index("r_elbow_pitch")
    assert s.tension[2, i] == 2.0 and s.tension[3, i] == 8.0
    assert np.all(s.damping[:, i] == pytest.approx(0.1 * s.tension[:, i]))
    kl, kh = isoangle_gains(col, s.tension[:, i], skeleton.theta_low_rad[i],
                                skeleton.theta_high_rad[i])
    assert np.allclose(kl, s.k_low[:, i]) and np.allclose(kh, s.k_high[:, i])
    # overshoot past -1 during the move (the set point overshoots, the gains stay >= 0)
    dense = b.sample(np.linspace(0, 1, 201)).column("r_elbow_pitch")
    assert dense.min() < -1.03
    assert np.all(b.sample(np.linspace(0, 2, 201)).k_low >= 0)


def test_json_checks_format_and_robot(skeleton) -> None:
    b = BRep(skeleton)
    b.add_transition_element(te("neck_yaw", 0.0, 1.0, 0.0, 0.3))
    data = json.loads(b.dumps())
    assert data["format"] == "aer-brep/1"
    assert data["tracks"]["neck_yaw"][0]["end_s"] == 1.0
    with pytest.raises(AerError, match="not an aer-brep/1"):
        BRep.from_json({**data, "format": "x"}, skeleton)
    with pytest.raises(AerError, match="for robot"):
        BRep.from_json({**data, "robot": "other"}, skeleton)
    assert BRep.from_json(data, skeleton).plan_hash() == b.plan_hash()


def test_script_commands(skeleton) -> None:
    loc = SourceLocation("x")
    act = ActionDesc("a", (), (), loc)
    s = Script()
    s.add_action(ScriptEntry(act, 2.0, "second", "t", loc))
    s.add_action(ScriptEntry(act, 0.0, "first", "t", loc))
    assert [e.name for e in s.tracks["t"]] == ["first", "second"]
    s.insert_action(ScriptEntry(act, 1.0, "inserted", "t", loc), span_s=1.5)
    assert [(e.name, e.start_s) for e in s.tracks["t"]] == [
        ("first", 0.0), ("inserted", 1.0), ("second", 3.5)]
    assert s.delete_action("first").name == "first"
    with pytest.raises(PlanError):
        s.delete_action("first")
