"""The README's first section gives exactly the two commands, and CI runs the test one."""

from __future__ import annotations

import re
from pathlib import Path


def first_section_commands(readme: str) -> list[str]:
    sections = re.split(r"^## ", readme, flags=re.M)
    first = sections[1]
    return [b.strip() for b in re.findall(r"```(?:bash|sh)?\n(.*?)```", first, flags=re.S)]


def test_readme_has_two_commands(repo: Path) -> None:
    cmds = first_section_commands((repo / "README.md").read_text())
    assert len(cmds) == 2, cmds
    main, tests = cmds
    assert "pip install ." in main and "aer demo" in main
    assert 'pip install -q -e ".[test]"' in tests and "pytest" in tests
    for c in cmds:
        assert "\n" not in c and c.startswith("python3.11 -m venv")


def test_ci_runs_the_readme_test_command(repo: Path) -> None:
    tests_cmd = first_section_commands((repo / "README.md").read_text())[1]
    ci = (repo / ".ci" / "run").read_text().splitlines()
    assert tests_cmd in [line.strip() for line in ci]
    assert any(line.startswith("mypy") for line in ci)
    assert any(line.startswith("ruff check") for line in ci)
