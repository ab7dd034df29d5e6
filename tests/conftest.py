"""Shared fixtures: the default robot's skeleton and small planning helpers."""

from __future__ import annotations

import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from aer_robot.skeleton import Skeleton, load_skeleton

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def skeleton() -> Skeleton:
    return load_skeleton("aer_humanoid")


@pytest.fixture(scope="module")
def registry():  # type: ignore[no-untyped-def]
    """The shipped property registry (composites included), one per test module."""
    from aer_robot.scene import shipped_registry

    return shipped_registry()


@pytest.fixture(scope="module")
def library(skeleton: Skeleton, registry):  # type: ignore[no-untyped-def]
    """The shipped action library on the default robot (a module may override it)."""
    from aer_robot.scene import load_action_library

    return load_action_library([], skeleton, registry).actions


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO


@pytest.fixture
def virtual_display() -> Iterator[str]:
    """A virtual X display (Debian's Xvfb, which .ci/run installs) for MuJoCo's real viewer:
    yields its DISPLAY name; skips where Xvfb is missing (the no-display paths are tested
    without it)."""
    xvfb = shutil.which("Xvfb")
    if xvfb is None:
        pytest.skip("no Xvfb here: the real viewer needs a display")
    r, w = os.pipe()
    proc = subprocess.Popen([xvfb, "-displayfd", str(w), "-screen", "0", "640x480x24",
                             "-nolisten", "tcp"], pass_fds=(w,), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    os.close(w)
    try:
        with os.fdopen(r) as f:
            number = f.readline().strip()  # Xvfb writes its display number once it is up
        assert number.isdigit(), "Xvfb did not start"
        yield f":{number}"
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
