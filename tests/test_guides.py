"""The Python example of docs/guides/new-property.md runs as written."""

from __future__ import annotations

import re
from pathlib import Path

import pytest


def test_new_property_guide_example(repo: Path, tmp_path: Path,
                                    monkeypatch: pytest.MonkeyPatch) -> None:
    text = (repo / "docs" / "guides" / "new-property.md").read_text()
    code = re.findall(r"```python\n(.*?)```", text, flags=re.S)[0]
    (tmp_path / "still.edits").write_text("Stillness {* * * neck_yaw} true\n")
    monkeypatch.chdir(tmp_path)
    scope: dict[str, object] = {}
    exec(compile(code, "new-property.md", "exec"), scope)
    brep = scope["brep"]
    assert all(e.value is None for e in brep.tracks["neck_yaw"])  # type: ignore[attr-defined]
    assert any(e.value is not None for e in brep.tracks["r_shoulder_roll"])  # type: ignore[attr-defined]
    prov = brep.tracks["neck_yaw"][0].provenance["value"]  # type: ignore[attr-defined]
    assert prov[-1].property == "Stillness"


def test_shape_set_guide_example_loads_and_solves(repo: Path, tmp_path: Path) -> None:
    from aer_robot.sim.shape.refine import posture_text
    from aer_robot.sim.shape.shapesets import load_shape_set

    text = (repo / "docs" / "guides" / "shape-set.md").read_text()
    toml = re.findall(r"```toml\n(.*?)```", text, flags=re.S)[0]
    path = tmp_path / "curious_lean.toml"
    path.write_text(toml)
    s = load_shape_set(path)
    assert s.target == "look"
    out = posture_text(str(path), 0.8, [0.4, 0.2, 0.6])
    assert "SagClass SmallC" in out and "SagCentre" in out
