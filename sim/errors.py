"""The simulation layer's error class (thesis 7.5, 7.7: rehearsal on MuJoCo).

Everything the simulators raise on purpose is a :class:`SimError`, a subclass of the
project's one root :class:`~aer_robot.errors.AerError`, so the command line prints one clear
message. Bad arguments name the argument, its value and what was expected.
"""

from __future__ import annotations

from aer_robot.errors import AerError


class SimError(AerError):
    """A rehearsal cannot run as asked (bad argument, model mismatch, unstable physics)."""


def bad_argument(name: str, value: object, expected: str) -> SimError:
    """A :class:`SimError` naming the argument: ``name = value: expected ...``."""
    return SimError(f"{name} = {value!r}: expected {expected}")


__all__ = ["SimError", "bad_argument"]
