"""The rhythm at the character's tempo (thesis 8.3 under a sketch, ch 8's tempo; issue 13.4).

A sketch's action-wide SetDuration REL factor scales SetRhythm's beat; every pose of an
action on a beat starts on the scaled grid; actions on one beat keep to their own joints
under the sketch's posture; a real conflict and a sketch that leaves no beat are refused.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import pytest

from aer_robot.brep import BRep
from aer_robot.errors import InputError, PlanError
from aer_robot.mpi import Planner
from aer_robot.planning import plan_scene
from aer_robot.scene import load_scene

# the sketches' action-wide SetDuration factors (configs/sketches/*.sketch), the tempo
TEMPO = {"none": 1.0, "old_man": 1.8, "energetic": 0.8, "dejected": 1.3}


def _plan(scene: str, sketch: str, robot: str = "aer_humanoid") -> BRep:
    return plan_scene(scene, [] if sketch == "none" else [sketch], [], robot)


def _pose_starts(b: BRep, prefix: str) -> dict[str, list[float]]:
    """Per action named ``prefix...``: the start of each pose occurrence (its first element:
    a succession delays the others), in time order."""
    occ: dict[tuple[str, int, int, int], float] = {}
    for e in b.all_elements():
        lb = e.label
        if lb.action.startswith(prefix):
            key = (lb.action, lb.cycle, lb.rep, lb.pose)
            occ[key] = min(occ.get(key, e.start_s), e.start_s)
    out: dict[str, list[float]] = defaultdict(list)
    for (action, *_), t in occ.items():
        out[action].append(t)
    return {a: sorted(ts) for a, ts in out.items()}


@pytest.mark.parametrize("sketch", ["none", "old_man", "energetic", "dejected"])
def test_four_four_stays_on_the_beat_at_the_sketch_tempo(sketch: str) -> None:
    b = _plan("twist_4_4", sketch)
    beat_s = 60.0 / 80 * TEMPO[sketch]
    starts = {**_pose_starts(b, "hips"), **_pose_starts(b, "arms")}
    assert set(starts) == {"hips1", "hips2", "arms1", "arms2"}
    for action, ts in starts.items():
        assert len(ts) == 4, action
        for t in ts:
            assert t / beat_s == pytest.approx(round(t / beat_s), abs=1e-6), (action, t)
        # one pose a beat, the four in a row (4/4), from the script's beat 2 (1.5 s) or 6
        first = 2 if action.endswith("1") else 6
        assert [round(t / beat_s) for t in ts] == list(range(first, first + 4)), action
    # hips and arms together on each beat: one grid for the whole performance
    assert starts["hips1"] == pytest.approx(starts["arms1"], abs=1e-9)
    # the moving part of each beat is the rhythm's (1 - 0.25) at the character's tempo
    e = next(e for e in b.tracks["abdomen_yaw"] if e.label.action == "hips1")
    assert e.duration_s == pytest.approx(0.75 * beat_s)
    assert e.hold_s == pytest.approx(0.25 * beat_s)


def _slowed(b: BRep) -> list[tuple[float, float]]:
    """(start, inserted s) of each move the servo filter slowed (it shifts what follows)."""
    out = []
    for e in b.all_elements():
        for p in e.provenance.get("duration_s", []):
            if p.property == "ServoTorque":
                old, new = (float(x) for x in p.params.split(": ")[-1][:-2].split(" -> "))
                out.append((e.start_s, new - old))
    return sorted(out)


@pytest.mark.parametrize("sketch", ["old_man", "energetic", "dejected"])
def test_three_three_keeps_its_measures_at_the_sketch_tempo(sketch: str) -> None:
    b = _plan("twist_3_3", sketch)
    beat_s = 60.0 / 120 * TEMPO[sketch]
    hips = sorted(t for ts in _pose_starts(b, "hips").values() for t in ts)
    arms = _pose_starts(b, "arms")["arms1"]
    ticks = sorted(t for ts in _pose_starts(b, "tick").values() for t in ts)
    first = hips[0] / beat_s
    assert first == pytest.approx(2.0, abs=1e-6)  # the script's 1.0 s: beat 2
    # on the grid, but for the time the servo filter inserts after a move too fast for its
    # servo (energetic: the beat's elbow accents), which later poses follow
    slowed = _slowed(b)
    assert bool(slowed) == (sketch == "energetic")
    inserted_s = sum(d for _, d in slowed)
    late = {t: t - round(t / beat_s) * beat_s for t in hips + arms + ticks}
    for t, late_s in late.items():
        if not slowed or t <= slowed[0][0]:
            assert late_s == pytest.approx(0.0, abs=1e-6), t
        else:
            assert -1e-6 <= late_s <= inserted_s + 1e-3 * len(slowed), t  # ms notes
    beats = [round(t / beat_s - first) for t in hips]
    assert beats == list(range(len(beats))) and len(beats) == 12  # the hips on every beat
    assert {round(t / beat_s - first) % 3 for t in arms} == {2}  # the upper body on beat 3
    assert {round(t / beat_s - first) % 3 for t in ticks} == {0, 1, 2}


def test_actions_on_a_beat_keep_to_their_own_joints_under_a_posture() -> None:
    """Under the old man's posture the shape solver would give each pose the whole zones
    its action moves (the torso for both hips and arms); on a beat each keeps its own."""
    b = _plan("twist_4_4", "old_man")
    tracks: dict[str, set[str]] = defaultdict(set)
    for e in b.all_elements():
        tracks[e.label.action].add(e.track)
    assert tracks["hips1"] == {"abdomen_yaw", "pelvis_twist_rad"}
    assert "chest_roll" in tracks["arms1"] and "abdomen_yaw" not in tracks["arms1"]
    assert not tracks["hips1"] & tracks["arms1"]
    # the hunch is there all the same, on the joints no action on the beat moves: the
    # posture is the plan's rest
    mid_s = _pose_starts(b, "hips")["hips1"][1]
    plain = _plan("twist_4_4", "none")
    bent = float(b.sample([mid_s]).column("chest_pitch")[0])
    straight = float(plain.sample([_pose_starts(plain, "hips")["hips1"][1]]).column(
        "chest_pitch")[0])
    assert abs(bent - straight) > 0.05


def _rhythm_scene(tmp_path: Path, body: str, edits: str) -> Path:
    (tmp_path / "r.edits").write_text(edits)
    scene = tmp_path / "r.scene"
    scene.write_text("robot aer_humanoid\nedits r.edits\n" + body)
    return scene


def test_two_actions_moving_one_joint_on_one_beat_are_refused(tmp_path: Path) -> None:
    scene = _rhythm_scene(tmp_path, "track a\n  1.5 twist_hips as h1\ntrack b\n"
                                    "  1.5 twist_hips as h2\n",
                          "SetRhythm {h*} 80 4/4\n")
    with pytest.raises(PlanError, match=r"r.edits:1:1: rhythm: on its beat, \{h\d 0 \d "
                                        r"abdomen_yaw 0\} of h\d .* overlaps .* on abdomen_yaw; "
                                        "actions on a beat must move different joints"):
        Planner().plan(load_scene(scene))


def test_a_sketch_that_leaves_the_beat_no_length_names_its_line(tmp_path: Path) -> None:
    scene = _rhythm_scene(tmp_path, "track a\n  1.5 twist_hips as h1\n",
                          "SetRhythm {h*} 80 4/4\n")
    (tmp_path / "still.sketch").write_text("# no time at all\nSetDuration {*} REL 0\n")
    with pytest.raises(InputError) as err:
        Planner().plan(load_scene(scene, sketches=[str(tmp_path / "still.sketch")]))
    text = str(err.value)
    assert "still.sketch:2" in text and "REL factor above 0" in text


def test_an_absolute_sketch_duration_keeps_the_scene_beat(tmp_path: Path) -> None:
    """ABS sets lengths, not a tempo: the rhythm keeps the scene's beat (and its lengths)."""
    scene = _rhythm_scene(tmp_path, "track a\n  1.5 twist_hips as h1\n",
                          "SetRhythm {h*} 80 4/4\n")
    (tmp_path / "abs.sketch").write_text("SetDuration {*} ABS 2\n")
    b = Planner().plan(load_scene(scene, sketches=[str(tmp_path / "abs.sketch")]))
    assert _pose_starts(b, "h1")["h1"] == pytest.approx([1.5, 2.25, 3.0, 3.75])
