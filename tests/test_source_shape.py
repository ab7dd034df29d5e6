"""The shape of the source (issue 14, points 6-7): no Python file of the project is over 700
lines, and no handler of aer_robot/, sim/ or hardware/ catches everything (``except
Exception``, a bare ``except:``, ``contextlib.suppress(Exception)``): each names the errors
that can really arise. Files still waiting for their split or fix are listed below; the
lists must shrink (a listed file that is fine now, or gone, fails the test too)."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MAX_LINES = 700
#: scanned for their length
LENGTH_ROOTS = ("aer_robot", "sim", "hardware", "tests", "benchmarks")
#: scanned for catch-all handlers
HANDLER_ROOTS = ("aer_robot", "sim", "hardware")
#: aer_robot/sim and aer_robot/hardware link to sim/ and hardware/: not followed (the folders
#: are scanned themselves)
LINKS = (REPO / "aer_robot" / "sim", REPO / "aer_robot" / "hardware")

#: files over MAX_LINES waiting for their split (issue 14); remove a file once it is split
LONG_WAITING: set[str] = {
    # the syntax tests of every text format in one file: to split by format
    "tests/test_formats.py",
}
#: files with a catch-all handler waiting for their fix (issue 14, point 7); remove a file
#: once its handlers name their errors
CATCH_ALL_WAITING: set[str] = set()


def _files(roots: tuple[str, ...]) -> list[Path]:
    out: list[Path] = []
    for root in roots:
        for path in sorted((REPO / root).rglob("*.py")):
            if not any(link in path.parents for link in LINKS) and ".venv" not in path.parts:
                out.append(path)
    return out


def _rel(path: Path) -> str:
    return path.relative_to(REPO).as_posix()


def _lines(path: Path) -> int:
    return len(path.read_text(encoding="utf-8").splitlines())


def _names_exception(node: ast.expr | None) -> bool:
    """Whether a handler's type (or a suppress argument) is ``Exception`` or a tuple with it."""
    if isinstance(node, ast.Tuple):
        return any(_names_exception(e) for e in node.elts)
    if isinstance(node, ast.Starred):
        return False
    name = node.attr if isinstance(node, ast.Attribute) else getattr(node, "id", None)
    return name == "Exception"


def catch_alls(source: str, filename: str = "<source>") -> list[str]:
    """``file:line what`` for every catch-all handler in ``source``."""
    found: list[str] = []
    for node in ast.walk(ast.parse(source, filename)):
        if isinstance(node, ast.ExceptHandler):
            if node.type is None:
                found.append(f"{filename}:{node.lineno} bare except:")
            elif _names_exception(node.type):
                found.append(f"{filename}:{node.lineno} except Exception")
        elif isinstance(node, ast.Call):
            f = node.func
            fname = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if fname == "suppress" and any(_names_exception(a) for a in node.args):
                found.append(f"{filename}:{node.lineno} suppress(Exception)")
    return found


def test_the_scans_see_every_layer() -> None:
    long_names = {_rel(p) for p in _files(LENGTH_ROOTS)}
    assert {"aer_robot/mpi.py", "sim/render.py", "hardware/client.py", "tests/conftest.py",
            "benchmarks/bench_live.py"} <= long_names
    assert not any(n.startswith(("aer_robot/sim/", "aer_robot/hardware/")) for n in long_names)
    handler_names = {_rel(p) for p in _files(HANDLER_ROOTS)}
    assert {"aer_robot/live/session.py", "sim/render.py", "hardware/client.py"} <= handler_names
    assert not any(n.startswith("tests/") for n in handler_names)


def test_the_handler_scan_finds_catch_alls() -> None:
    src = ("import contextlib\n"
           "try:\n    pass\nexcept Exception:\n    pass\n"
           "try:\n    pass\nexcept:\n    pass\n"
           "try:\n    pass\nexcept (OSError, Exception) as exc:\n    pass\n"
           "with contextlib.suppress(Exception):\n    pass\n"
           "try:\n    pass\nexcept (OSError, ValueError):\n    pass\n"
           "with contextlib.suppress(OSError):\n    pass\n")
    assert catch_alls(src, "x.py") == ["x.py:4 except Exception", "x.py:8 bare except:",
                                       "x.py:12 except Exception", "x.py:14 suppress(Exception)"]


def test_no_source_file_is_over_700_lines() -> None:
    long = {_rel(p): n for p in _files(LENGTH_ROOTS)
            if (n := _lines(p)) > MAX_LINES and _rel(p) not in LONG_WAITING}
    assert not long, f"files over {MAX_LINES} lines (split them along their seams): {long}"


def test_the_long_waiting_list_shrinks() -> None:
    by_name = {_rel(p): p for p in _files(LENGTH_ROOTS)}
    done = sorted(n for n in LONG_WAITING if n not in by_name or _lines(by_name[n]) <= MAX_LINES)
    assert not done, f"remove from LONG_WAITING (short now, or gone): {done}"


def test_no_handler_catches_everything() -> None:
    found = [hit for p in _files(HANDLER_ROOTS) if _rel(p) not in CATCH_ALL_WAITING
             for hit in catch_alls(p.read_text(encoding="utf-8"), _rel(p))]
    assert not found, ("catch-all handlers (name the errors that can arise; an input or a "
                       f"stream that must go on catches the project's root and the standard "
                       f"errors): {found}")


def test_the_catch_all_waiting_list_shrinks() -> None:
    by_name = {_rel(p): p for p in _files(HANDLER_ROOTS)}
    done = sorted(n for n in CATCH_ALL_WAITING
                  if n not in by_name or not catch_alls(by_name[n].read_text(encoding="utf-8")))
    assert not done, f"remove from CATCH_ALL_WAITING (fixed now, or gone): {done}"
