"""The action-file parse cache (aer_robot.formats.actions.read_actions, issue 16.3): a file
read again unchanged reuses its parse; a changed or broken file is parsed (and reported) anew.
The scene's bound actions (aer_robot.scene) likewise: one binding per unchanged action."""

from __future__ import annotations

from pathlib import Path

import pytest

from aer_robot.actions import ActionDesc
from aer_robot.errors import InputError
from aer_robot.formats.actions import read_actions
from aer_robot.scene import load_scene

ACTION = """<Action> {name}
<Pose>
SetDuration ABS {duration}
dof r_elbow_pitch 0.5
</Pose>
</Action>
"""


def _duration(path: Path) -> str:
    (node,) = read_actions(path)
    (pose,) = node.cycles[0].poses
    return pose.properties[0].args[1].text


def test_unchanged_file_reuses_its_parse(tmp_path: Path) -> None:
    f = tmp_path / "a.act"
    f.write_text(ACTION.format(name="wave", duration="0.7"))
    first, second = read_actions(f), read_actions(f)
    assert first == second and first[0] is second[0]
    first.clear()  # the caller's list is its own
    assert [n.name for n in read_actions(f)] == ["wave"]


def test_changed_file_is_parsed_again(tmp_path: Path) -> None:
    f = tmp_path / "a.act"
    f.write_text(ACTION.format(name="wave", duration="0.7"))
    assert _duration(f) == "0.7"
    f.write_text(ACTION.format(name="wave", duration="1.25"))
    assert _duration(f) == "1.25"
    # the same text at another path is another file (locations name the path)
    g = tmp_path / "b.act"
    g.write_text(f.read_text())
    assert read_actions(g)[0].loc.path == str(g)


def test_broken_file_is_reported_every_time_then_fixed(tmp_path: Path) -> None:
    f = tmp_path / "a.act"
    f.write_text("<Action> wave\n<Pose>\n")
    for _ in range(2):
        with pytest.raises(InputError, match="end of the file"):
            read_actions(f)
    f.write_text(ACTION.format(name="wave", duration="0.7"))
    assert _duration(f) == "0.7"


# ----- bound actions (aer_robot.scene): one binding per unchanged parsed action ----------

SCENE = "robot aer_humanoid\nactions a.act\ntrack t\n  0 wave\n"


def _wave(tmp_path: Path) -> ActionDesc:
    return load_scene(tmp_path / "s.scene").script.entries()[0].action


def test_unchanged_action_file_reuses_its_binding(tmp_path: Path) -> None:
    (tmp_path / "s.scene").write_text(SCENE)
    (tmp_path / "a.act").write_text(ACTION.format(name="wave", duration="0.7"))
    first, second = _wave(tmp_path), _wave(tmp_path)
    assert first is second
    (tmp_path / "a.act").write_text(ACTION.format(name="wave", duration="1.25"))
    third = _wave(tmp_path)
    assert third is not first
    assert third.cycles[0].poses[0].properties[0].values["value"] == 1.25


def test_composites_and_shape_sets_are_bound_again(tmp_path: Path) -> None:
    # a composite's class is made per registry, a shape set is looked up in files: neither
    # binding is reused (each load binds them against its own registry and files)
    (tmp_path / "s.scene").write_text(SCENE)
    (tmp_path / "a.act").write_text(
        "<Action> wave\n<Pose>\nLanguid 1.5\nSetReach beautyLine 0.2 0.3 0.4 0.5\n"
        "dof r_elbow_pitch 0.5\n</Pose>\n</Action>\n")
    first, second = _wave(tmp_path), _wave(tmp_path)
    assert first is not second
    (languid, reach), (languid2, reach2) = (a.cycles[0].poses[0].properties
                                            for a in (first, second))
    assert type(languid).__name__ == "Languid" and type(languid) is not type(languid2)
    assert type(reach).__name__ == "SetReach" and reach is not reach2 and reach == reach2
