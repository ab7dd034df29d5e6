"""The planning core imports neither sim nor hardware (ARCHITECTURE.md), its command line
(aer_robot/cli/) included: each layer adds its commands through entry points. The Dynamixel
device package (hardware.dynamixel) sits below both: sim may import it and nothing else of
hardware, and it imports nothing of AER."""

from __future__ import annotations

import ast
from pathlib import Path


def imported_names(path: Path) -> set[str]:
    """The dotted names of every absolute import in ``path`` (``from a.b import c`` gives
    ``a.b`` and ``a.b.c``: c may be a module)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.add(node.module)
            out.update(f"{node.module}.{a.name}" for a in node.names)
    return out


def imported_modules(path: Path) -> set[str]:
    return {name.split(".")[0] for name in imported_names(path)}


def _outside_device_layer(names: set[str]) -> set[str]:
    """The hardware imports among ``names`` that are not the device package."""
    return {n for n in names if n.startswith("hardware.")
            and n.split(".")[1] != "dynamixel"}


def test_core_does_not_import_sim_or_hardware(repo: Path) -> None:
    offenders = []
    files = sorted((repo / "aer_robot").rglob("*.py"))
    assert len(files) > 10
    assert any(f.parent.name == "cli" for f in files)  # the command line is checked too
    for f in files:
        bad = imported_modules(f) & {"sim", "hardware", "mujoco", "dynamixel_sdk", "serial"}
        if bad:
            offenders.append(f"{f.relative_to(repo)} imports {sorted(bad)}")
    assert not offenders, offenders


def test_sim_imports_only_the_device_layer_of_hardware(repo: Path) -> None:
    offenders = {}
    for f in sorted((repo / "sim").rglob("*.py")):
        names = imported_names(f)
        bad = _outside_device_layer(names)
        if bad:
            offenders[str(f.relative_to(repo))] = sorted(bad)
    assert not offenders, offenders


def test_device_layer_imports_nothing_of_aer(repo: Path) -> None:
    files = sorted((repo / "hardware" / "dynamixel").rglob("*.py"))
    assert len(files) >= 4
    for f in files:
        names = imported_names(f)
        assert not imported_modules(f) & {"aer_robot", "sim", "dynamixel_sdk", "mujoco"}, f
        assert not _outside_device_layer(names), (f, sorted(_outside_device_layer(names)))


def test_outside_device_layer_spots_hardware_imports() -> None:
    assert _outside_device_layer({"hardware.client", "hardware.dynamixel.units", "numpy",
                                  "hardware.dynamixel"}) == {"hardware.client"}
