"""A scene is shared between people: what it names is relative to its folder, and an error in
a file outside that folder never shows the file's content (issue 17, point 8)."""

from __future__ import annotations

from pathlib import Path

import pytest

from aer_robot.errors import InputError
from aer_robot.scene import load_scene

SECRET = "top-secret-line: not a property"


@pytest.fixture()
def outside(tmp_path: Path) -> Path:
    """A malformed sketch outside the scene's folder (as /etc/passwd would be)."""
    f = tmp_path / "elsewhere" / "secret.sketch"
    f.parent.mkdir()
    f.write_text(SECRET + "\n", encoding="utf-8")
    return f


def _scene(folder: Path, sketch: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / "s.scene"
    p.write_text(f"robot aer_humanoid\nsketch {sketch}\ntrack arms\n  0.0 wave\n",
                 encoding="utf-8")
    return p


def test_an_absolute_path_is_refused_at_the_scene_line(tmp_path: Path, outside: Path) -> None:
    scene = _scene(tmp_path / "scenes", str(outside))
    with pytest.raises(InputError) as exc:
        load_scene(scene)
    assert exc.value.location.line == 2
    assert "absolute path" in str(exc.value)
    assert SECRET not in str(exc.value)


def test_a_file_outside_the_folder_is_named_but_not_quoted(tmp_path: Path,
                                                           outside: Path) -> None:
    scene = _scene(tmp_path / "scenes", "../elsewhere/secret.sketch")
    with pytest.raises(InputError) as exc:
        load_scene(scene)
    text = str(exc.value)
    assert exc.value.location.path.endswith("s.scene") and exc.value.location.line == 2
    assert "secret.sketch" in text and "not shown" in text
    assert "top-secret" not in text


def test_a_file_inside_the_folder_is_quoted(tmp_path: Path) -> None:
    folder = tmp_path / "scenes"
    scene = _scene(folder, "mine.sketch")
    (folder / "mine.sketch").write_text(SECRET + "\n", encoding="utf-8")
    with pytest.raises(InputError) as exc:
        load_scene(scene)
    assert "top-secret" in str(exc.value)  # the user's own shared folder: full detail
