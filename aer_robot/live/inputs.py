"""Live inputs: OSC over UDP (python-osc), MIDI (mido) and the terminal keyboard.

Every input is polled by the session once per control step (no threads of their own,
except mido's callback thread, which only appends to a lock-protected list) and returns
:mod:`~aer_robot.live.events`. Safety (issue 8):

- **Network inputs listen on 127.0.0.1** unless told otherwise; any other address needs
  ``allow_remote=True`` *and* a shared ``token``, which every message must then carry as
  its first argument (messages without it are counted as unauthorised and dropped).
- **Every value is range-checked** against the mapping's ``[controls]`` ranges (out of range:
  dropped and counted, never clamped); action names are checked against the library.
- **Rate-limited** per input: ``messages_per_s`` for everything, ``triggers_per_s`` for
  triggers and commands (token buckets on the session clock; extra messages are counted).
- **Malformed** datagrams and messages (not OSC, unknown address, wrong argument count or
  type, NaN) are counted and dropped; nothing an input receives can raise into the session.
- **Bounded per control cycle** (issue 17): one poll handles at most
  ``PollBound.messages`` messages (keys, MIDI messages, OSC messages, gamepad records) and
  stops handling once ``PollBound.time_s`` has passed; up to ``PollBound.discard`` more
  that are waiting are read without being parsed, dropped and counted (``over_bound``).
  Anything beyond stays queued (the OS buffers are bounded; what the kernel drops from a
  full OSC socket is counted too, ``kernel_dropped``, where Linux reports it). A flood, with
  or without the token, costs a bounded amount of work per cycle and cannot delay the
  control cycle.

OSC address space (prefix ``/aer`` by default)::

    /aer/trigger ACTION [cut|queue]      /aer/queue ACTION
    /aer/hold   /aer/rest   /aer/stop    /aer/idle 0|1
    /aer/control/NAME VALUE              (tempo extent amplitude tension intensity
                                          balance_x balance_y)
    /aer/gaze YAW PITCH                  (rad)
"""

from __future__ import annotations

import codecs
import contextlib
import ipaddress
import math
import os
import select
import socket
import struct
import sys
import threading
import time
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

from aer_robot.errors import AerError
from aer_robot.live.events import Command, Event, Gaze, SetControl, Trigger
from aer_robot.live.input_map import DEFAULT_RANGES, LiveMapping

MAX_DATAGRAM: Final = 8192
#: Linux's SO_RXQ_OVFL (asm-generic/socket.h): each datagram then carries the number of
#: datagrams the kernel dropped from the socket's full receive buffer (not in ``socket``)
_SO_RXQ_OVFL: Final = 40
_BUNDLE: Final = b"#bundle\0"


@dataclass(frozen=True)
class PollBound:
    """The input work of one poll (one control cycle): at most ``messages`` handled, and
    once ``time_s`` has passed (None: no time bound; at least one is always handled) no
    more. Past the count, at most ``discard`` more waiting are read unparsed and dropped
    (counted ``over_bound``); what the time bound leaves stays queued for the next poll.
    ``aer live`` takes the mapping's ``[limits]`` (32 messages, 2 ms, 256)."""

    messages: int = 32
    time_s: float | None = None
    discard: int = 256

    def __post_init__(self) -> None:
        if self.messages < 1 or self.discard < 0 or (
                self.time_s is not None and not (math.isfinite(self.time_s)
                                                 and self.time_s >= 0)):
            raise ValueError(f"bad poll bound {self}")


@dataclass
class InputStats:
    """Counts per input: received, accepted and every reason for dropping."""

    received: int = 0
    accepted: int = 0
    malformed: int = 0
    out_of_range: int = 0
    unknown: int = 0
    rate_limited: int = 0
    unauthorised: int = 0
    #: dropped unparsed by the per-cycle bound (:class:`PollBound`)
    over_bound: int = 0
    #: dropped by the kernel from the full socket buffer (OSC on Linux; not in received)
    kernel_dropped: int = 0
    #: polls (one per control cycle)
    polls: int = 0
    #: the most messages one poll handled (parsed), at most ``PollBound.messages``
    busiest_poll: int = 0

    @property
    def dropped(self) -> int:
        return (self.malformed + self.out_of_range + self.unknown + self.rate_limited
                + self.unauthorised + self.over_bound + self.kernel_dropped)

    def as_dict(self) -> dict[str, int]:
        return {"received": self.received, "accepted": self.accepted,
                "malformed": self.malformed, "out_of_range": self.out_of_range,
                "unknown": self.unknown, "rate_limited": self.rate_limited,
                "unauthorised": self.unauthorised, "over_bound": self.over_bound,
                "kernel_dropped": self.kernel_dropped, "dropped": self.dropped,
                "polls": self.polls, "busiest_poll": self.busiest_poll}

    def brief(self) -> str:
        """``12 in, 10 ok`` and the non-zero reasons for dropping (a status line)."""
        parts = [f"{self.received} in", f"{self.accepted} ok"]
        for label, n in (("malformed", self.malformed), ("out of range", self.out_of_range),
                         ("unknown", self.unknown), ("rate-limited", self.rate_limited),
                         ("unauthorised", self.unauthorised),
                         ("over the per-cycle bound", self.over_bound),
                         ("lost in the kernel", self.kernel_dropped)):
            if n:
                parts.append(f"{n} {label}")
        return ", ".join(parts)


class _Budget:
    """One poll's share of a :class:`PollBound` (see there)."""

    def __init__(self, bound: PollBound, stats: InputStats) -> None:
        self.bound = bound
        self.stats = stats
        self.used = 0
        self.deadline = math.inf if bound.time_s is None else time.perf_counter() + bound.time_s
        stats.polls += 1

    def left(self) -> int:
        """How many more messages this poll may handle (0: the count or the time is up)."""
        if self.used >= self.bound.messages:
            return 0
        if self.used and self.expired():
            return 0
        return self.bound.messages - self.used

    @property
    def counted_out(self) -> bool:
        """Whether the count (not the time) ended this poll: the rest is dropped."""
        return self.used >= self.bound.messages

    def take(self, n: int = 1) -> None:
        self.used += n
        if self.used > self.stats.busiest_poll:
            self.stats.busiest_poll = self.used

    def expired(self) -> bool:
        return self.deadline != math.inf and time.perf_counter() >= self.deadline

    def drop(self, n: int = 1) -> None:
        """``n`` messages received and dropped unparsed (over the bound)."""
        self.stats.received += n
        self.stats.over_bound += n


class _Bucket:
    def __init__(self, rate: float) -> None:
        self.rate = rate
        self.tokens = rate
        self.t: float | None = None

    def take(self, now: float) -> bool:
        if self.t is not None:
            self.tokens = min(self.rate, self.tokens + (now - self.t) * self.rate)
        self.t = now
        if self.tokens >= 1.0:
            self.tokens -= 1.0
            return True
        return False


@dataclass
class Gate:
    """Range checks, name checks and rate limits shared by every input."""

    actions: Collection[str]
    ranges: dict[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_RANGES))
    messages_per_s: float = 200.0
    triggers_per_s: float = 20.0
    stats: InputStats = field(default_factory=InputStats)
    bound: PollBound = field(default_factory=PollBound)
    #: told of every event the gate drops, with the reason (``unknown``, ``out of range``,
    #: ``rate-limited``): the live screen's feed (``LiveSession.note_dropped``)
    on_drop: Callable[[str, Event], None] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        self._all = _Bucket(self.messages_per_s)
        self._trig = _Bucket(self.triggers_per_s)

    def budget(self) -> _Budget:
        """The work one poll may do (:class:`PollBound`)."""
        return _Budget(self.bound, self.stats)

    def admit(self, now: float, ev: Event) -> Event | None:
        """The event if it passes (counted accepted), else None (counted by reason)."""
        reason: str | None = None
        if not self._all.take(now) or (isinstance(ev, (Trigger, Command))
                                       and not self._trig.take(now)):
            self.stats.rate_limited += 1
            reason = "rate-limited"
        elif isinstance(ev, Trigger) and (ev.action not in self.actions
                                          or ev.action.startswith("live_")):
            self.stats.unknown += 1
            reason = "unknown action"
        elif (isinstance(ev, SetControl) and not ev.relative
              and not self.in_range(ev.name, ev.value)) or (
                isinstance(ev, Gaze) and not (self.in_range("gaze_yaw", ev.yaw_rad)
                                              and self.in_range("gaze_pitch", ev.pitch_rad))):
            reason = "out of range"
        if reason is not None:
            if self.on_drop is not None:
                self.on_drop(reason, ev)
            return None
        self.stats.accepted += 1
        return ev

    def in_range(self, name: str, v: float) -> bool:
        lo, hi = self.ranges.get(name, (-math.inf, math.inf))
        if not (math.isfinite(v) and lo <= v <= hi):
            self.stats.out_of_range += 1
            return False
        return True


def gate_for(mapping: LiveMapping, actions: Collection[str]) -> Gate:
    return Gate(actions, dict(mapping.ranges), mapping.messages_per_s, mapping.triggers_per_s,
                bound=PollBound(mapping.messages_per_cycle, mapping.poll_ms / 1000.0,
                                mapping.discard_per_cycle))


# ---------------------------------------------------------------------------------------
# OSC
# ---------------------------------------------------------------------------------------


def is_loopback(host: str) -> bool:
    if host in ("localhost", ""):
        return host == "localhost"
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


class _Knobs:
    """Continuous inputs (MIDI controllers, gamepad axes) playing controls: a fraction of
    the control's range becomes its value; the two gaze axes combine into one Gaze."""

    def __init__(self) -> None:
        self.gaze = (0.0, 0.0)

    def play(self, gate: Gate, ctl: str, fraction: float, source: str) -> Event:
        lo, hi = gate.ranges.get(ctl, (0.0, 1.0))
        v = lo + (hi - lo) * fraction
        if ctl == "gaze_yaw":
            self.gaze = (v, self.gaze[1])
            return Gaze(*self.gaze, source=source)
        if ctl == "gaze_pitch":
            self.gaze = (self.gaze[0], v)
            return Gaze(*self.gaze, source=source)
        return SetControl(ctl, v, False, source)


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


# ---------------------------------------------------------------------------------------
# MIDI
# ---------------------------------------------------------------------------------------


class MidiInput:
    """MIDI through mido: notes trigger the mapping's commands, controllers play controls
    (0..127 spans the control's range). ``port`` None: no port is opened (feed messages to
    :meth:`handle`, as the tests do where no ALSA sequencer exists)."""

    def __init__(self, gate: Gate, mapping: LiveMapping, *, port: str | None = None,
                 virtual: bool = False, name: str = "midi",
                 clock: Callable[[], float] | None = None) -> None:
        self.gate = gate
        self.mapping = mapping
        self.name = name
        self._lock = threading.Lock()
        self._buf: list[Any] = []
        self._overflow = 0
        self._knobs = _Knobs()
        self._port: Any = None
        if port is not None:
            import mido

            try:
                self._port = mido.open_input(port, virtual=virtual, callback=self._callback)
            except Exception as exc:  # no ALSA sequencer, unknown port
                raise AerError(f"MIDI: cannot open {'virtual ' if virtual else ''}input "
                               f"{port!r} ({exc}); ports: {_midi_ports()}") from None

    @property
    def stats(self) -> InputStats:
        return self.gate.stats

    def _callback(self, msg: Any) -> None:
        self.feed([msg])

    def feed(self, messages: Sequence[Any]) -> None:
        """Queue messages as if they had arrived on the port (mido's callback thread
        calls this). The queue holds at most one poll's bound plus its discard; messages
        beyond are dropped here and counted at the next poll (``over_bound``)."""
        cap = self.gate.bound.messages + self.gate.bound.discard
        with self._lock:
            room = max(0, cap - len(self._buf))
            self._buf.extend(messages[:room])
            self._overflow += max(0, len(messages) - room)

    def poll(self, now_s: float) -> list[Event]:
        with self._lock:
            msgs, self._buf = self._buf, []
            overflow, self._overflow = self._overflow, 0
        out: list[Event] = []
        budget = self.gate.budget()
        if overflow:
            budget.drop(overflow)
        for i, m in enumerate(msgs):
            if not budget.left():
                if budget.counted_out:
                    budget.drop(len(msgs) - i)
                else:  # the time is up: the rest waits for the next poll
                    with self._lock:
                        self._buf[:0] = msgs[i:]
                break
            budget.take()
            ev = self.handle(m)
            if ev is not None:
                ok = self.gate.admit(now_s, ev)
                if ok is not None:
                    out.append(ok)
        return out

    def handle(self, msg: Any) -> Event | None:
        """One mido message -> an event (None: ignored or counted as dropped)."""
        st = self.stats
        st.received += 1
        kind = getattr(msg, "type", None)
        if kind == "note_on" and getattr(msg, "velocity", 0) > 0:
            note = getattr(msg, "note", -1)
            act = self.mapping.midi_notes.get(int(note)) if isinstance(note, int) else None
            if act is None:
                st.unknown += 1
                return None
            return act.event(f"midi:note {note}")
        if kind == "control_change":
            cc, val = getattr(msg, "control", -1), getattr(msg, "value", -1)
            if not isinstance(val, int) or not 0 <= val <= 127 or not isinstance(cc, int):
                st.malformed += 1
                return None
            ctl = self.mapping.midi_cc.get(cc)
            if ctl is None:
                st.unknown += 1
                return None
            return self._knobs.play(self.gate, ctl, val / 127.0, f"midi:cc {cc}")
        if kind in ("note_off", "note_on", "clock", "active_sensing", "sysex", None):
            if kind is None:
                st.malformed += 1
            return None
        return None

    def close(self) -> None:
        if self._port is not None:
            self._port.close()
            self._port = None


def _midi_ports() -> list[str]:
    try:
        import mido

        return list(mido.get_input_names())
    except Exception:
        return []


# ---------------------------------------------------------------------------------------
# Keyboard
# ---------------------------------------------------------------------------------------


class KeyboardInput:
    """Single keys from a terminal (raw mode while the session runs, restored on close)
    or from any readable file descriptor (a pipe in tests). Ctrl-C and Ctrl-D stop."""

    def __init__(self, gate: Gate, mapping: LiveMapping, *, fd: int | None = None,
                 name: str = "keyboard") -> None:
        self.gate = gate
        self.mapping = mapping
        self.name = name
        self.fd = sys.stdin.fileno() if fd is None else fd
        self._decoder = codecs.getincrementaldecoder("utf-8")(errors="replace")
        self._pending = ""  # keys the time bound left for the next poll
        self._saved: Any = None
        if os.isatty(self.fd):
            import termios
            import tty

            self._saved = termios.tcgetattr(self.fd)
            tty.setcbreak(self.fd)

    @property
    def stats(self) -> InputStats:
        return self.gate.stats

    def poll(self, now_s: float) -> list[Event]:
        """The keys waiting: one read of at most the bound plus its discard (in bytes),
        the first keys handled within the :class:`PollBound`; past the count the rest is
        dropped, past the time it waits for the next poll."""
        out: list[Event] = []
        keys, self._pending = self._pending, ""
        bound = self.gate.bound
        room = bound.messages + bound.discard - len(keys)
        r, _, _ = select.select([self.fd], [], [], 0)
        if r and room > 0:
            try:
                data = os.read(self.fd, room)
            except (BlockingIOError, InterruptedError):
                data = b""
            keys += self._decoder.decode(data)
        budget = self.gate.budget()
        for i, ch in enumerate(keys):
            if not budget.left():
                if budget.counted_out:
                    budget.drop(len(keys) - i)
                else:  # the time is up: the rest waits for the next poll
                    self._pending = keys[i:]
                break
            budget.take()
            ev = self.key(ch)
            if ev is not None:
                ok = self.gate.admit(now_s, ev)
                if ok is not None:
                    out.append(ok)
        return out

    def key(self, ch: str) -> Event | None:
        self.stats.received += 1
        if ch in ("\x03", "\x04"):
            return Command("stop", "keyboard")
        act = self.mapping.keyboard.get(ch)
        if act is None:
            if not ch.isspace():
                self.stats.unknown += 1
            return None
        return act.event(f"key {ch!r}")

    def close(self) -> None:
        if self._saved is not None:
            import termios

            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None


#: a Linux joystick-API event (linux/joystick.h): time ms u32, value s16, type u8, number u8
_JS_EVENT: Final = struct.Struct("<IhBB")
_JS_BUTTON, _JS_AXIS, _JS_INIT = 0x01, 0x02, 0x80


def find_gamepad() -> str | None:
    """The first joystick device (``/dev/input/js*``), or None when no gamepad is present."""
    import glob

    found = sorted(glob.glob("/dev/input/js[0-9]*"))
    return found[0] if found else None


class GamepadInput:
    """A gamepad through the Linux joystick API (``/dev/input/jsN``, or any readable file
    descriptor of js_event records in tests): mapped buttons trigger commands on press,
    mapped axes play controls (-32767..32767 spans the control's range). Partial records are
    kept until complete; the initial-state burst the kernel sends on open is ignored."""

    def __init__(self, gate: Gate, mapping: LiveMapping, *, device: str | None = None,
                 fd: int | None = None, name: str = "gamepad") -> None:
        self.gate = gate
        self.mapping = mapping
        self.name = name
        self._own = fd is None
        if fd is None:
            path = device or find_gamepad()
            if path is None:
                raise AerError("no gamepad: no /dev/input/js* device (give --gamepad DEVICE)")
            try:
                fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
            except OSError as exc:
                raise AerError(f"cannot open gamepad {path}: {exc.strerror}") from None
        self.fd = fd
        self._buf = b""
        self._knobs = _Knobs()

    @property
    def stats(self) -> InputStats:
        return self.gate.stats

    def poll(self, now_s: float) -> list[Event]:
        """The records waiting: one read of at most the bound plus its discard, the first
        records handled within the :class:`PollBound`; past the count the rest is dropped,
        past the time it waits for the next poll (as a partial record does)."""
        out: list[Event] = []
        bound = self.gate.bound
        room = (bound.messages + bound.discard) * _JS_EVENT.size - len(self._buf)
        r, _, _ = select.select([self.fd], [], [], 0)
        if r and room >= _JS_EVENT.size:
            with contextlib.suppress(BlockingIOError, InterruptedError):
                self._buf += os.read(self.fd, room)
        whole = len(self._buf) // _JS_EVENT.size * _JS_EVENT.size
        recs, self._buf = self._buf[:whole], self._buf[whole:]
        budget = self.gate.budget()
        n = whole // _JS_EVENT.size
        for i in range(n):
            value, kind, number = _JS_EVENT.unpack_from(recs, i * _JS_EVENT.size)[1:]
            if kind & _JS_INIT:  # the initial-state burst: ignored, costs no budget
                self.handle(value, kind, number)
                continue
            if not budget.left():
                if budget.counted_out:
                    budget.drop(n - i)
                else:  # the time is up: the rest waits for the next poll
                    self._buf = recs[i * _JS_EVENT.size:] + self._buf
                break
            budget.take()
            ev = self.handle(value, kind, number)
            if ev is not None:
                ok = self.gate.admit(now_s, ev)
                if ok is not None:
                    out.append(ok)
        return out

    def handle(self, value: int, kind: int, number: int) -> Event | None:
        """One joystick event (value, type, number) -> an event, or None."""
        st = self.stats
        st.received += 1
        if kind & _JS_INIT:
            return None
        kind &= ~_JS_INIT
        if kind == _JS_BUTTON:
            if value != 1:
                return None  # release
            act = self.mapping.gamepad_buttons.get(number)
            if act is None:
                st.unknown += 1
                return None
            return act.event(f"gamepad:button {number}")
        if kind == _JS_AXIS:
            ctl = self.mapping.gamepad_axes.get(number)
            if ctl is None:
                st.unknown += 1
                return None
            fraction = (max(-32767, min(32767, value)) + 32767) / 65534.0
            return self._knobs.play(self.gate, ctl, fraction, f"gamepad:axis {number}")
        st.malformed += 1
        return None

    def close(self) -> None:
        if self._own and self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


__all__ = ["GamepadInput", "Gate", "InputStats", "KeyboardInput", "MidiInput", "OscInput",
           "PollBound", "find_gamepad", "gate_for", "is_loopback", "osc_message_count"]
