"""The action-file parse cache (aer_robot.formats.actions.read_actions, issue 16.3): a file
read again unchanged reuses its parse; a changed or broken file is parsed (and reported) anew."""

from __future__ import annotations

from pathlib import Path

import pytest

from aer_robot.errors import InputError
from aer_robot.formats.actions import read_actions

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
