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


@pytest.fixture(scope="session")
def repo() -> Path:
    return REPO
