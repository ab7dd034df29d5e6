"""Module docstrings (working rules, issue 14.9): every module of aer_robot/, sim/ and
hardware/ has a non-empty docstring of at most ten lines; design notes live in docs/."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ROOTS = ("aer_robot", "sim", "hardware")
#: aer_robot/sim and aer_robot/hardware link to sim/ and hardware/: scanned there
LINKS = {REPO / "aer_robot" / "sim", REPO / "aer_robot" / "hardware"}
MAX_LINES = 10

#: modules whose long docstring waits for the split that is rewriting them (issue 14):
#: shorten the docstring when the split lands and remove the file from this list
WAITING: set[str] = {
    "aer_robot/brep.py",
    "sim/balance_control.py",
    "sim/shape/arms.py",
    "sim/shape/balance.py",
    "sim/shape/body.py",
    "sim/shape/kinematics.py",
    "sim/shape/lower_body.py",
    "sim/shape/params.py",
    "sim/shape/penalty.py",
    "sim/shape/refine.py",
    "sim/shape/shapesets.py",
    "sim/shape/spine.py",
}


def _modules() -> list[Path]:
    out: list[Path] = []
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*.py")):
            if not any(link in path.parents for link in LINKS):
                out.append(path)
    return out


def _docstring_lines(path: Path) -> int:
    """The docstring's lines (0: none or empty)."""
    doc = ast.get_docstring(ast.parse(path.read_text(encoding="utf-8"), str(path)))
    return len(doc.strip().splitlines()) if doc and doc.strip() else 0


def _rel(path: Path) -> str:
    return path.relative_to(REPO).as_posix()


def test_the_scan_sees_every_layer() -> None:
    names = {_rel(p) for p in _modules()}
    assert {"aer_robot/mpi.py", "sim/render.py", "hardware/client.py"} <= names
    assert not any(n.startswith(("aer_robot/sim/", "aer_robot/hardware/")) for n in names)


def test_every_module_has_a_docstring() -> None:
    missing = [_rel(p) for p in _modules() if _docstring_lines(p) == 0]
    assert not missing, f"modules without a docstring: {missing}"


def test_module_docstrings_are_at_most_ten_lines() -> None:
    long = {_rel(p): n for p in _modules()
            if (n := _docstring_lines(p)) > MAX_LINES and _rel(p) not in WAITING}
    assert not long, (f"module docstrings over {MAX_LINES} lines (move the design notes to "
                      f"the module's docs/*.md page): {long}")


def test_the_waiting_list_shrinks() -> None:
    """A listed module whose docstring is short now (or that is gone) leaves the list."""
    by_name = {_rel(p): p for p in _modules()}
    done = sorted(n for n in WAITING
                  if n not in by_name or _docstring_lines(by_name[n]) <= MAX_LINES)
    assert not done, f"remove from WAITING (docstring short now, or module gone): {done}"
