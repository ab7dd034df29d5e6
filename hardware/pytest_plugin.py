"""pytest fixtures for the emulated bus (register with ``pytest_plugins =
["aer_robot.hardware.pytest_plugin"]`` in a conftest, or import the fixtures into a test module).

- ``dxl_bus``: a factory; ``dxl_bus(robot="aer_torso", plant="simple", **kw)`` starts an
  emulated bus (in this process) for the test and returns its
  :class:`~aer_robot.hardware.emulator.BusHandle` (``.port`` for the SDK, ``.emulator``,
  ``.request``);
  every bus is closed after the test.
- ``dxl_port``: the port path of an ``aer_torso`` bus with the simple plant.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from aer_robot.hardware.emulator import BusHandle, emulated_bus


@pytest.fixture
def dxl_bus() -> Iterator[Callable[..., BusHandle]]:
    with contextlib.ExitStack() as stack:
        def start(robot: Any = "aer_torso", **kw: Any) -> BusHandle:
            return stack.enter_context(emulated_bus(robot, **kw))

        yield start


@pytest.fixture
def dxl_port(dxl_bus: Callable[..., BusHandle]) -> str:
    return dxl_bus("aer_torso").port


__all__ = ["dxl_bus", "dxl_port"]
