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
