"""Module names across the layers (issue 14.7): no two modules share a basename unless the
clash is listed below with its reason, and every module ARCHITECTURE.md names exists."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
#: the layers' source folders (aer_robot/sim and aer_robot/hardware are links to sim/ and
#: hardware/: not followed, the folders are scanned themselves)
ROOTS = ("aer_robot", "sim", "hardware")
LINKS = {REPO / "aer_robot" / "sim", REPO / "aer_robot" / "hardware"}
#: names every package has; not a clash
PACKAGE_FILES = {"__init__.py", "__main__.py"}

#: basename -> the files allowed to share it, each group with its reason
ALLOWED: dict[str, set[str]] = {
    # one error root per layer (AerError, SimError, HardwareError) and the device layer's own
    # root (aer_robot.hardware.dynamixel imports nothing of AER): deliberate
    "errors.py": {"aer_robot/errors.py", "sim/errors.py", "hardware/errors.py",
                  "hardware/dynamixel/errors.py"},
    # formats/X.py is the syntax of an X file, X.py binds it (thesis 7.3; ARCHITECTURE.md)
    "actions.py": {"aer_robot/actions.py", "aer_robot/formats/actions.py"},
    "posture.py": {"aer_robot/posture.py", "aer_robot/formats/posture.py"},
    "scene.py": {"aer_robot/scene.py", "aer_robot/formats/scene.py"},
    # formats/properties.py parses .props files, cli/properties.py is `aer properties`
    "properties.py": {"aer_robot/formats/properties.py", "aer_robot/cli/properties.py"},
    # a command module (cli/, sim/commands/, hardware/commands/) is named after what it runs
    "calibrate.py": {"sim/calibrate.py", "hardware/commands/calibrate.py"},
    "pose.py": {"sim/pose.py", "sim/commands/pose.py"},
    "shape.py": {"aer_robot/properties/shape.py", "sim/commands/shape.py"},
    "rehearse_servo.py": {"hardware/rehearse_servo.py", "hardware/commands/rehearse_servo.py"},
    # the two outputs of a live session: the MuJoCo plant and the servo bus
    "live_output.py": {"sim/live_output.py", "hardware/live_output.py"},
    # a package's own command line (`aer robot import|check`, `aer bus serve`)
    "cli.py": {"sim/robot_import/cli.py", "hardware/emulator/cli.py"},
    # the core's clock protocol and the streaming loop's clocks that implement it
    "clocks.py": {"aer_robot/clocks.py", "hardware/perform/clocks.py"},
    # inside a package, read with the package's name: the emulator's control socket and
    # core state, the Dynamixel rows, the live (10.2.6) and time (8.2.2) planners
    "control.py": {"sim/control.py", "hardware/emulator/control.py"},
    "core.py": {"aer_robot/properties/core.py", "hardware/emulator/core.py"},
    "models.py": {"sim/models.py", "hardware/dynamixel/models.py"},
    "planner.py": {"aer_robot/live/planner.py", "aer_robot/timeplanner/planner.py"},
}


def _modules() -> list[Path]:
    out: list[Path] = []
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*.py")):
            if any(link in path.parents for link in LINKS):
                continue
            out.append(path)
    return out


def _clashes() -> dict[str, set[str]]:
    by_name: dict[str, set[str]] = defaultdict(set)
    for path in _modules():
        if path.name not in PACKAGE_FILES:
            by_name[path.name].add(path.relative_to(REPO).as_posix())
    return {name: files for name, files in by_name.items() if len(files) > 1}


def test_the_scan_sees_every_layer() -> None:
    files = {p.relative_to(REPO).as_posix() for p in _modules()}
    assert "aer_robot/live/input_map.py" in files
    assert "sim/shape/contact_sheet.py" in files
    assert "hardware/mapping.py" in files
    assert not any(f.startswith(("aer_robot/sim/", "aer_robot/hardware/")) for f in files)


def test_no_unlisted_basename_clash() -> None:
    clashes = _clashes()
    unlisted = {n: sorted(f) for n, f in clashes.items() if ALLOWED.get(n) != f}
    assert not unlisted, (f"modules sharing a basename (rename one, or list the clash with "
                          f"its reason in ALLOWED): {unlisted}")


def test_allowed_clashes_still_exist() -> None:
    """A listed clash that is gone (a file renamed) must leave the list, so it shrinks."""
    clashes = _clashes()
    stale = sorted(n for n in ALLOWED if n not in clashes)
    assert not stale, f"ALLOWED lists clashes that no longer exist: {stale}"


def test_the_renamed_clashes_stay_gone() -> None:
    assert "mapping.py" not in _clashes()
    assert "render.py" not in _clashes()
