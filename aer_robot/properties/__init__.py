"""Properties (7.3.3): the handles that give actions their meaning.

``default_registry()`` returns a copy of the registry with every shipped property; users
add their own classes with ``registry.register(MyProperty)`` or composites from files.
"""

from __future__ import annotations

from aer_robot.properties.base import REGISTRY, Registry


def default_registry() -> Registry:
    """A copy of the registry holding every shipped property."""
    from aer_robot.properties import core, shape  # noqa: F401  (importing registers them)

    return REGISTRY.copy()


__all__ = ["Registry", "default_registry"]
