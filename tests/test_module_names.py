"""Module names across the layers (issue 14.7): no two modules share a basename unless the
clash is listed below with its reason, and every module ARCHITECTURE.md names exists."""

from __future__ import annotations

import re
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


# ----- ARCHITECTURE.md names only modules that exist ---------------------------------------
ARCHITECTURE = REPO / "ARCHITECTURE.md"
#: packages installed from another folder (pyproject.toml [tool.setuptools.package-dir])
PACKAGE_DIRS = {"aer_robot.sim": "sim", "aer_robot.hardware": "hardware",
                "aer_robot.configs": "configs"}
_PATH = re.compile(r"(?<![\w./-])((?:[\w-]+/)*[\w-]+(?:\.py|/))(?![\w/])")
_DOTTED = re.compile(r"\baer_robot(?:\.\w+)+")


def _module_file(dotted: str) -> Path | None:
    """The file or package folder of a dotted module name, None if there is none."""
    parts = dotted.split(".")
    for prefix, folder in PACKAGE_DIRS.items():
        if dotted == prefix or dotted.startswith(prefix + "."):
            parts = [folder, *dotted[len(prefix) + 1:].split(".")] if dotted != prefix \
                else [folder]
            break
    base = REPO.joinpath(*[p for p in parts if p])
    for cand in (base.with_suffix(".py"), base / "__init__.py", base):
        if cand.exists():
            return cand
    return None


def _entry_point_groups() -> set[str]:
    """The entry-point groups pyproject.toml declares (``aer_robot.commands``, ...)."""
    text = (REPO / "pyproject.toml").read_text(encoding="utf-8")
    return set(re.findall(r'^\[project\.entry-points\."([\w.]+)"\]', text, re.M))


def _missing_dotted(text: str) -> list[str]:
    """Dotted names whose module does not exist, or whose last part (an attribute of the
    longest existing module prefix) that module never mentions; entry-point groups are
    names too."""
    out = []
    groups = _entry_point_groups()
    for name in sorted(set(_DOTTED.findall(text)) - groups):
        parts = name.split(".")
        for k in range(len(parts), 0, -1):
            found = _module_file(".".join(parts[:k]))
            if found is not None:
                break
        rest = parts[k:]
        ok = found is not None and (not rest or (
            len(rest) == 1 and found.is_file()
            and re.search(rf"\b{re.escape(rest[0])}\b", found.read_text(encoding="utf-8"))))
        if not ok:
            out.append(name)
    return out


def _blocks(text: str) -> list[list[str]]:
    """Table rows and the lines of code blocks, one list of lines per row or block."""
    out: list[list[str]] = []
    block: list[str] | None = None
    for line in text.splitlines():
        if line.startswith("```"):
            if block is not None:
                out.append(block)
            block = [] if block is None else None
        elif block is not None:
            block.append(line)
        elif line.startswith("|"):
            out.append([line])
    return out


def _missing_paths(text: str) -> list[str]:
    """Paths (``dir/``, ``dir/x.py``, or ``x.py`` after a path: relative to its folder) in
    the tables and diagrams that do not exist."""
    out = []
    for block in _blocks(text):
        base = REPO
        for line in block:
            for token in _PATH.findall(line):
                if "/" in token.rstrip("/"):
                    path = REPO / token
                elif token.endswith("/"):
                    path = REPO / token if (REPO / token).is_dir() else base / token
                else:
                    path = base / token
                if not path.exists():
                    out.append(token)
                    continue
                if "/" in token:
                    base = path if path.is_dir() else path.parent
    return out


def test_architecture_names_only_existing_modules() -> None:
    text = ARCHITECTURE.read_text(encoding="utf-8")
    missing = _missing_paths(text)
    assert not missing, f"ARCHITECTURE.md names files that do not exist: {missing}"
    missing = _missing_dotted(text)
    assert not missing, f"ARCHITECTURE.md names modules that do not exist: {missing}"
    assert "aer_robot.shape_solvers" in _entry_point_groups()
    tests = "".join((REPO / "tests" / f).read_text(encoding="utf-8")
                    for f in ("test_layering.py", "test_import_cycles.py"))
    named = set(re.findall(r"`(test_\w+)`", text))
    assert len(named) >= 8
    unknown = sorted(n for n in named if f"def {n}(" not in tests)
    assert not unknown, f"ARCHITECTURE.md names checks that do not exist: {unknown}"


def test_the_architecture_check_finds_what_is_missing() -> None:
    assert _missing_paths("| `aer_robot/mpi.py`, `brep.py` | 7.4 | x |") == []
    assert _missing_paths("| `aer_robot/nope.py`, `sim/shape/`, `nope2.py` |") == [
        "aer_robot/nope.py", "nope2.py"]
    assert _missing_paths("```\nsession  aer_robot/live/session.py: timeline.py, gone.py\n```"
                          ) == ["gone.py"]
    assert _missing_dotted("`aer_robot.sim.shape.solver.BodyShapeSolver`, aer_robot.mpi") == []
    assert _missing_dotted("aer_robot.sim.nope, aer_robot.mpi.NoSuchThing") == [
        "aer_robot.mpi.NoSuchThing", "aer_robot.sim.nope"]
