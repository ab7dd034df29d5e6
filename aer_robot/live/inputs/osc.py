"""The OSC input: OSC over UDP on a non-blocking socket, parsed by python-osc (thesis
10.2.6; docs/live.md, Safety). Loopback unless remote listening is allowed with a shared
token; malformed datagrams are counted, never raised; a bundle is counted without parsing,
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
        except OSError:
            self.stats.malformed += 1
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
                    UnicodeError):
                self.stats.received += 1
                self.stats.malformed += 1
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
                return None
            args = args[1:]
        if not address.startswith(self.prefix + "/"):
            st.malformed += 1
            return None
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
                st.malformed += 1
                return None
            mode = "queue" if head == "queue" else "cut"
            if len(args) == 2:
                if args[1] not in ("cut", "queue"):
                    st.malformed += 1
                    return None
                mode = str(args[1])
            return Trigger(str(args[0]), mode, src)  # type: ignore[arg-type]
        if head in ("hold", "rest", "stop") and len(path) == 1 and not args:
            return Command(head, src)
        if head == "idle" and len(path) == 1:
            v = nums(1)
            if v is None:
                st.malformed += 1
                return None
            return Command("idle_on" if v[0] else "idle_off", src)
        if head == "control" and len(path) == 2:
            v = nums(1)
            if v is None or path[1] not in self.gate.ranges or path[1].startswith("gaze"):
                st.malformed += 1
                return None
            return SetControl(path[1], v[0], False, src)
        if head == "gaze" and len(path) == 1:
            v = nums(2)
            if v is None:
                st.malformed += 1
                return None
            return Gaze(v[0], v[1], src)
        st.malformed += 1
        return None

    def close(self) -> None:
        self.sock.close()
