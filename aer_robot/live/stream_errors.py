"""What may fail inside a live session without stopping its stream (thesis 10.2.6).

An input's poll, the planning of an event, a splice or the solving ahead that raises one of
these is counted and logged (``SessionStats.errors``) and the session streams on with the
plan it has; anything else is a bug and propagates.
"""

from __future__ import annotations

from typing import Final

from aer_robot.errors import AerError

#: the project's error root (every layer's errors derive from AerError: InputError,
#: PlanError, SimError, HardwareError, ...) and the standard errors a handler or a plug-in
#: shape solver can raise; RuntimeError covers a solver's NotImplementedError and
#: RecursionError and a broken solve-ahead pool
STREAM_ERRORS: Final = (AerError, ArithmeticError, LookupError, TypeError, ValueError, OSError,
                        RuntimeError)


def _terminal_errors() -> tuple[type[Exception], ...]:
    try:
        import termios
    except ImportError:  # not POSIX: no terminal to restore
        return ()
    return (termios.error,)


#: what closing an input may raise besides :data:`STREAM_ERRORS`: restoring the terminal's
#: mode (``termios.error``, not an OSError)
CLOSE_ERRORS: Final[tuple[type[Exception], ...]] = (*STREAM_ERRORS, *_terminal_errors())

__all__ = ["CLOSE_ERRORS", "STREAM_ERRORS"]
