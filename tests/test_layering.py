"""The planning core imports neither sim nor hardware (ARCHITECTURE.md), its command line
(aer_robot/cli/) included: each layer adds its commands through entry points. The Dynamixel
device package (aer_robot.hardware.dynamixel) sits below both: sim may import it and nothing
else of hardware, and it imports nothing of AER."""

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


def layer(name: str) -> str:
    """The layer a dotted module name belongs to: ``sim`` and ``hardware`` for
    ``aer_robot.sim...`` and ``aer_robot.hardware...`` (the folders sim/ and hardware/,
    installed under the project's name), ``aer_robot`` for the rest of the project, else
    the name's first part (a third-party package, or an old top-level ``sim``)."""
    parts = name.split(".")
    if parts[0] == "aer_robot" and len(parts) > 1 and parts[1] in ("sim", "hardware"):
        return parts[1]
    return parts[0]


def imported_modules(path: Path) -> set[str]:
    """The layers (or third-party packages) that ``path`` imports."""
    return {layer(name) for name in imported_names(path)}


def _outside_device_layer(names: set[str]) -> set[str]:
    """The hardware imports among ``names`` that are not the device package."""
    return {n for n in names if layer(n) == "hardware"
            and n.split(".")[2:3] != ["dynamixel"]}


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
    assert _outside_device_layer({
        "aer_robot.hardware.client", "aer_robot.hardware.dynamixel.units", "numpy",
        "aer_robot.hardware.dynamixel", "aer_robot.hardware", "aer_robot.sim.servos",
    }) == {"aer_robot.hardware.client", "aer_robot.hardware"}
    assert imported_modules_of({"aer_robot.sim.shape", "aer_robot.mpi", "mujoco"}) == {
        "sim", "aer_robot", "mujoco"}


def imported_modules_of(names: set[str]) -> set[str]:
    return {layer(n) for n in names}


def test_nothing_imports_a_top_level_sim_or_hardware(repo: Path) -> None:
    """sim/ and hardware/ install as aer_robot.sim and aer_robot.hardware (issue 14, 8):
    an import of a top-level ``sim`` or ``hardware`` works only inside the checkout."""
    offenders = []
    for folder in ("aer_robot", "sim", "hardware", "tests", "benchmarks"):
        for f in sorted((repo / folder).rglob("*.py")):
            top = {n.split(".")[0] for n in imported_names(f)} & {"sim", "hardware"}
            if top:
                offenders.append(f"{f.relative_to(repo)} imports {sorted(top)}")
    assert not offenders, offenders


def test_the_links_install_sim_and_hardware_under_the_project(repo: Path) -> None:
    for name in ("sim", "hardware"):
        link = repo / "aer_robot" / name
        assert link.is_symlink() and link.resolve() == (repo / name).resolve(), link
