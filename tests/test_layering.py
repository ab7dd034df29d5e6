"""The planning core imports neither sim nor hardware (ARCHITECTURE.md); only the command
line wires the layers together."""

from __future__ import annotations

import ast
from pathlib import Path

EXEMPT = {"cli.py"}


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module.split(".")[0])
    return out


def test_core_does_not_import_sim_or_hardware(repo: Path) -> None:
    offenders = []
    files = sorted((repo / "aer_robot").rglob("*.py"))
    assert len(files) > 10
    for f in files:
        if f.name in EXEMPT and f.parent.name == "aer_robot":
            continue
        bad = imported_modules(f) & {"sim", "hardware", "mujoco", "dynamixel_sdk", "serial"}
        if bad:
            offenders.append(f"{f.relative_to(repo)} imports {sorted(bad)}")
    assert not offenders, offenders


def test_sim_does_not_import_hardware(repo: Path) -> None:
    for f in sorted((repo / "sim").rglob("*.py")):
        assert "hardware" not in imported_modules(f), f
