"""Every catchable terminating signal ends a command cleanly (thesis 7.5: stop safely).

One :class:`StopSignals` for every command that drives a robot (``aer perform``, ``aer
live``, ``calibrate``, ``capture``, ``servo``): the first signal asks for a controlled stop
(a soft stop, torque off) or raises :class:`Interrupted` where the command was, so its
``finally`` blocks run; later signals are noted and ignored. The exit code is 128 + the
signal's number (130 for SIGINT, 143 for SIGTERM). README, "Exit codes".
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Sequence
from types import FrameType
from typing import Any, Protocol

#: every signal that ends a process by default and can be caught (SIGPIPE and SIGXFSZ
#: Python already ignores: they come back as OSError on the write, an exception path)
TERMINATING_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, n) for n in ("SIGHUP", "SIGINT", "SIGQUIT", "SIGTERM", "SIGUSR1",
                                 "SIGUSR2", "SIGALRM", "SIGXCPU", "SIGVTALRM", "SIGPROF")
    if hasattr(signal, n))


def signal_exit_code(signum: int) -> int:
    """The exit code of a command a signal ended: 128 + its number (the shell's)."""
    return 128 + signum


class Stoppable(Protocol):
    """What a signal can stop: a live session, a performer."""

    def request_stop(self, reason: str) -> None: ...


class Interrupted(KeyboardInterrupt):
    """A terminating signal, raised where the command was (its ``finally`` blocks switch
    torque off); the command then exits :attr:`exit_code`."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum

    @property
    def exit_code(self) -> int:
        return signal_exit_code(self.signum)


class StopSignals:
    """While active (``with StopSignals() as stop:``), the first terminating signal sets
    :attr:`signum` and :attr:`reason` (its name), then: the attached target's
    ``request_stop`` is called (:meth:`attach`); else ``on_signal(signum)`` is asked (True:
    a stop was requested); else, unless ``defer``, :class:`Interrupted` is raised in the
    main thread. With ``defer`` a signal before :meth:`attach` stops the target as soon
    as it is attached. Later signals are only recorded in :attr:`received`. Install it
    before anything is opened (a terminal's mode, sockets, the bus); the previous
    handlers come back on exit."""

    def __init__(self, on_signal: Callable[[int], bool] | None = None, *, defer: bool = False,
                 signals: Sequence[signal.Signals] = TERMINATING_SIGNALS) -> None:
        self.on_signal = on_signal
        self.defer = defer
        self.signals = tuple(signals)
        self.signum: int | None = None
        self.received: list[str] = []
        self._target: Stoppable | None = None
        self._old: dict[signal.Signals, Any] = {}

    @property
    def reason(self) -> str | None:
        """The name of the signal that acted (``"SIGTERM"``), None before one came."""
        return None if self.signum is None else signal.Signals(self.signum).name

    @property
    def exit_code(self) -> int:
        """128 + the number of the signal that acted (0 when none came)."""
        return 0 if self.signum is None else signal_exit_code(self.signum)

    def __enter__(self) -> StopSignals:
        for sig in self.signals:
            self._old[sig] = signal.signal(sig, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)
        self._old = {}

    def _handle(self, signum: int, _frame: FrameType | None) -> None:
        self.received.append(signal.Signals(signum).name)
        if self.signum is not None:
            return
        self.signum = signum
        if self._target is not None:
            self._target.request_stop(signal.Signals(signum).name)
            return
        if self.on_signal is not None and self.on_signal(signum):
            return
        if not self.defer:
            raise Interrupted(signum)

    def attach(self, target: Stoppable) -> None:
        """The target a signal stops (one that came before it stops it at once)."""
        self._target = target
        if self.reason is not None:
            target.request_stop(self.reason)


__all__ = ["TERMINATING_SIGNALS", "Interrupted", "StopSignals", "Stoppable",
           "signal_exit_code"]
