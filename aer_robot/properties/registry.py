"""The shipped property registry (7.3.3): every property class of this package, registered.

Apart from the package's ``__init__`` so that importing any one property module (as the
action tree does for :class:`~aer_robot.properties.base.Property`) does not pull in all of
them: the registering imports happen here, when a registry is asked for.
"""

from __future__ import annotations

from aer_robot.properties import core, shape  # noqa: F401  (importing registers them)
from aer_robot.properties.base import REGISTRY, Registry


def default_registry() -> Registry:
    """A copy of the registry holding every shipped property."""
    return REGISTRY.copy()


__all__ = ["default_registry"]
