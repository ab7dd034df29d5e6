"""The OSC input: OSC over UDP on a non-blocking socket, parsed by python-osc (thesis
10.2.6; docs/live.md, Safety). Loopback unless remote listening is allowed with a shared
token; malformed and unauthorised datagrams are counted, never raised, and shown in the feed
(:class:`NoteLimiter`: a line per kind per second at most); a bundle is counted without parsing,
so a flood costs one poll's :class:`~aer_robot.live.inputs.gate.PollBound`. Addresses
(prefix ``/aer``): ``trigger ACTION [cut|queue]``, ``queue ACTION``, ``hold``, ``rest``,
``stop``, ``idle 0|1``, ``control/NAME VALUE``, ``gaze YAW PITCH`` (rad).
"""

from __future__ import annotations

import ipaddress
import math
import select
import socket
import struct
import sys
from typing import Any, Final

from aer_robot.errors import AerError
from aer_robot.live.events import Command, Event, Gaze, SetControl, Trigger
from aer_robot.live.feed import InputNote
from aer_robot.live.inputs.gate import Gate, InputStats

MAX_DATAGRAM: Final = 8192
#: Linux's SO_RXQ_OVFL (asm-generic/socket.h): each datagram then carries the number of
#: datagrams the kernel dropped from the socket's full receive buffer (not in ``socket``)
_SO_RXQ_OVFL: Final = 40
_BUNDLE: Final = b"#bundle\0"


def is_loopback(host: str) -> bool:
    if host in ("localhost", ""):
        return host == "localhost"
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def osc_message_count(data: bytes, depth: int = 0) -> int | None:
    """How many OSC messages a datagram holds (1, or a bundle's, nested bundles counted
    through), read from the bundle's element sizes without parsing anything; None if it is
    neither a message nor a well-formed bundle (or nests deeper than 8)."""
    if data[:1] == b"/":
        return 1
    if not data.startswith(_BUNDLE) or len(data) < 16 or depth > 8:
        return None
    n, i = 0, 16
    while i < len(data):
        if i + 4 > len(data):
            return None
        size = int.from_bytes(data[i:i + 4], "big", signed=True)
        i += 4
        if size <= 0 or size % 4 or i + size > len(data):
            return None
        k = osc_message_count(data[i:i + size], depth + 1)
        if k is None:
            return None
        n += k
        i += size
    return n


#: at most one feed line per kind (malformed, unauthorised) per this much session time
NOTE_INTERVAL_S: Final = 1.0
#: the longest description of a datagram in a feed line (characters)
NOTE_CHARS: Final = 60


class NoteLimiter:
    """The feed lines of datagrams no event came of, rate-limited so a flood cannot fill
    the feed: the first of a kind goes at once; the rest within :data:`NOTE_INTERVAL_S`
    of session time are counted and go as one line (the latest one's description and the
    count, ``malformed (37 in 1.0 s)``) once the interval has passed (:meth:`flush`, at
    every poll). The counters (:class:`InputStats`) still count every one."""

    def __init__(self, gate: Gate, source: str, interval_s: float = NOTE_INTERVAL_S) -> None:
        self.gate = gate
        self.source = source
        self.interval_s = interval_s
        self._last_s: dict[str, float] = {}  # kind -> session time of its last line
        self._pending: dict[str, tuple[int, str]] = {}  # kind -> (count, latest what)
        self.lines = 0  # feed lines sent (for tests and the benchmark)

    def note(self, now_s: float, kind: str, what: str) -> None:
        if self.gate.on_drop is None:
            return
        last = self._last_s.get(kind)
        if last is None or now_s - last >= self.interval_s:
            n, _ = self._pending.pop(kind, (0, ""))
            self._send(now_s, kind, what, n + 1, last)
            return
        n, _ = self._pending.get(kind, (0, ""))
        self._pending[kind] = (n + 1, what)

    def flush(self, now_s: float) -> None:
        """Send each kind's counted lines whose interval has passed."""
        for kind, (n, what) in list(self._pending.items()):
            last = self._last_s.get(kind)
            if last is None or now_s - last >= self.interval_s:
                del self._pending[kind]
                self._send(now_s, kind, what, n, last)

    def _send(self, now_s: float, kind: str, what: str, n: int, last: float | None) -> None:
        assert self.gate.on_drop is not None
        span = "" if last is None else f" in {now_s - last:.1f} s"
        outcome = kind if n == 1 and last is None else f"{kind} ({n}{span})"
        self._last_s[kind] = now_s
        self.lines += 1
        text = what if len(what) <= NOTE_CHARS else what[:NOTE_CHARS - 3] + "..."
        self.gate.on_drop(outcome, InputNote(text, self.source))


def _datagram_text(data: bytes) -> str:
    """A datagram that is no OSC, in a few words (its size and first bytes)."""
    head = data[:16].decode("ascii", "backslashreplace").encode("unicode_escape").decode()
    return f"{len(data)} bytes, not OSC: {head!r}"


class OscInput:
    """OSC over UDP on ``host:port`` (port 0: any free port, see :attr:`port`)."""

    def __init__(self, gate: Gate, *, host: str = "127.0.0.1", port: int = 9000,
                 prefix: str = "/aer", allow_remote: bool = False, token: str | None = None,
                 name: str = "osc") -> None:
        if not is_loopback(host):
            if not allow_remote:
                raise AerError(f"OSC: refusing to listen on {host!r}: only loopback "
                               "(127.0.0.1) unless remote listening is allowed explicitly "
                               "(--allow-remote) with a shared token (--token)")
            if not token:
                raise AerError(f"OSC: listening on {host!r} needs a shared token (--token) "
                               "that every message carries as its first argument")
        if token is not None and len(token) < 8:
            raise AerError("OSC: the shared token must be at least 8 characters")
        self.gate = gate
        self.name = name
        self.prefix = prefix.rstrip("/")
        self.token = token
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self.sock = socket.socket(family, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        # the kernel's count of datagrams it dropped from the full buffer (Linux only)
        self._overflow_count = False
        if sys.platform.startswith("linux"):
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
                self._overflow_count = True
            except OSError:
                pass
        self._anc = socket.CMSG_SPACE(4)
        self.sock.bind((host, port))
        self.host = host
        self.port = int(self.sock.getsockname()[1])
        self.notes = NoteLimiter(gate, name)
        self._now_s = 0.0

    @property
    def stats(self) -> InputStats:
        return self.gate.stats

    def wait(self, timeout_s: float) -> bool:
        """Whether a datagram is waiting (blocks at most ``timeout_s``; tests use it to
        know a sent packet has arrived before stepping the session)."""
        r, _, _ = select.select([self.sock], [], [], timeout_s)
        return bool(r)

    def _recv(self) -> bytes | None:
        """The next datagram, or None when none is waiting (a socket error is counted as
        malformed and ends this poll's reading too)."""
        try:
            if not self._overflow_count:
                data, _addr = self.sock.recvfrom(MAX_DATAGRAM)
                return data
            data, anc, _flags, _addr = self.sock.recvmsg(MAX_DATAGRAM, self._anc)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError as exc:
            self.stats.malformed += 1
            self.notes.note(self._now_s, "malformed", f"socket error: {exc.strerror or exc}")
            return None
        for level, kind, value in anc:
            if level == socket.SOL_SOCKET and kind == _SO_RXQ_OVFL and len(value) >= 4:
                self.stats.kernel_dropped = int.from_bytes(value[:4], sys.byteorder)
        return data

    def poll(self, now_s: float) -> list[Event]:
        """The events of the datagrams waiting, within the gate's :class:`PollBound`."""
        from pythonosc.osc_message import OscMessage
        from pythonosc.osc_packet import OscPacket, ParseError

        out: list[Event] = []
        self._now_s = now_s
        self.notes.flush(now_s)
        budget = self.gate.budget()
        while budget.left():
            data = self._recv()
            if data is None:
                return out
            n = osc_message_count(data)
            if n is None:  # not an OSC message or bundle: never parsed
                budget.take()
                self.stats.received += 1
                self.stats.malformed += 1
                self.notes.note(now_s, "malformed", _datagram_text(data))
                continue
            if n > self.gate.bound.messages:  # a bundle larger than any poll's bound:
                budget.drop(n)  # dropped whole; its pre-scan costs a message's share
                budget.take()
                continue
            if n > budget.left():  # more than what is left of this poll's bound
                budget.drop(n)
                break
            budget.take(max(n, 1))
            try:
                packet = OscPacket(data)
                messages: list[OscMessage] = [m.message for m in packet.messages]
            except (ParseError, ValueError, TypeError, IndexError, struct.error,
                    UnicodeError) as exc:
                self.stats.received += 1
                self.stats.malformed += 1
                self.notes.note(now_s, "malformed", f"OSC that does not parse ({exc})")
                continue
            for msg in messages:
                self.stats.received += 1
                ev = self._event(str(msg.address), list(msg.params))
                if ev is not None:
                    ok = self.gate.admit(now_s, ev)
                    if ok is not None:
                        out.append(ok)
        # the bound is reached: what else is waiting is read unparsed and dropped
        for _ in range(self.gate.bound.discard):
            if budget.expired():
                break
            data = self._recv()
            if data is None:
                break
            budget.drop(osc_message_count(data) or 1)
        return out

    def _event(self, address: str, args: list[Any]) -> Event | None:
        st = self.stats
        if self.token is not None:
            if not args or args[0] != self.token:
                st.unauthorised += 1
                self.notes.note(self._now_s, "unauthorised", f"{address} (no or a wrong token)")
                return None
            args = args[1:]
        if not address.startswith(self.prefix + "/"):
            return self._malformed(address, args)
        path = address[len(self.prefix) + 1:].split("/")
        src = f"osc:{address}"

        def nums(n: int) -> list[float] | None:
            if len(args) != n or not all(isinstance(a, (int, float)) and not isinstance(a, bool)
                                         for a in args):
                return None
            vals = [float(a) for a in args]
            return vals if all(math.isfinite(v) for v in vals) else None

        head = path[0]
        if head in ("trigger", "queue") and len(path) == 1:
            if not args or not isinstance(args[0], str) or len(args) > 2:
                return self._malformed(address, args)
            mode = "queue" if head == "queue" else "cut"
            if len(args) == 2:
                if args[1] not in ("cut", "queue"):
                    return self._malformed(address, args)
                mode = str(args[1])
            return Trigger(str(args[0]), mode, src)  # type: ignore[arg-type]
        if head in ("hold", "rest", "stop") and len(path) == 1 and not args:
            return Command(head, src)
        if head == "idle" and len(path) == 1:
            v = nums(1)
            if v is None:
                return self._malformed(address, args)
            return Command("idle_on" if v[0] else "idle_off", src)
        if head == "control" and len(path) == 2:
            v = nums(1)
            if v is None or path[1] not in self.gate.ranges or path[1].startswith("gaze"):
                return self._malformed(address, args)
            return SetControl(path[1], v[0], False, src)
        if head == "gaze" and len(path) == 1:
            v = nums(2)
            if v is None:
                return self._malformed(address, args)
            return Gaze(v[0], v[1], src)
        return self._malformed(address, args)

    def _malformed(self, address: str, args: list[Any]) -> Event | None:
        """A message no event comes of (a wrong address or arguments): counted, noted;
        None (no event), for ``return self._malformed(...)``."""
        self.stats.malformed += 1
        shown = " ".join(repr(a) if isinstance(a, str) else str(a) for a in args)
        self.notes.note(self._now_s, "malformed", f"{address} {shown}".rstrip())
        return None

    def close(self) -> None:
        self.sock.close()
