"""Shared fixtures: the default robot's skeleton and small planning helpers."""

from __future__ import annotations

import os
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
