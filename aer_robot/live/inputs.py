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

OSC address space (prefix ``/aer`` by default)::

    /aer/trigger ACTION [cut|queue]      /aer/queue ACTION
    /aer/hold   /aer/rest   /aer/stop    /aer/idle 0|1
    /aer/control/NAME VALUE              (tempo extent amplitude tension intensity
                                          balance_x balance_y)
    /aer/gaze YAW PITCH                  (rad)
"""

from __future__ import annotations

import ipaddress
import math
import os
import select
import socket
import struct
import sys
import threading
from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

from aer_robot.errors import AerError
from aer_robot.live.events import Command, Event, Gaze, SetControl, Trigger
from aer_robot.live.mapping import DEFAULT_RANGES, LiveMapping

MAX_DATAGRAM: Final = 8192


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

    @property
    def dropped(self) -> int:
        return (self.malformed + self.out_of_range + self.unknown + self.rate_limited
                + self.unauthorised)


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

    def __post_init__(self) -> None:
        self._all = _Bucket(self.messages_per_s)
        self._trig = _Bucket(self.triggers_per_s)

    def admit(self, now: float, ev: Event) -> Event | None:
        """The event if it passes (counted accepted), else None (counted by reason)."""
        if not self._all.take(now):
            self.stats.rate_limited += 1
            return None
        if isinstance(ev, (Trigger, Command)) and not self._trig.take(now):
            self.stats.rate_limited += 1
            return None
        if isinstance(ev, Trigger) and (ev.action not in self.actions
                                        or ev.action.startswith("live_")):
            self.stats.unknown += 1
            return None
        if isinstance(ev, SetControl) and not ev.relative \
                and not self.in_range(ev.name, ev.value):
            return None
        if isinstance(ev, Gaze) and not (self.in_range("gaze_yaw", ev.yaw_rad)
                                         and self.in_range("gaze_pitch", ev.pitch_rad)):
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
    return Gate(actions, dict(mapping.ranges), mapping.messages_per_s, mapping.triggers_per_s)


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

    def poll(self, now_s: float) -> list[Event]:
        from pythonosc.osc_message import OscMessage
        from pythonosc.osc_packet import OscPacket, ParseError

        out: list[Event] = []
        while True:
            try:
                data, _addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                self.stats.malformed += 1
                break
            try:
                packet = OscPacket(data)
                messages: list[OscMessage] = [m.message for m in packet.messages]
            except (ParseError, Exception):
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
        with self._lock:
            self._buf.append(msg)

    def feed(self, messages: Sequence[Any]) -> None:
        """Queue messages as if they had arrived on the port."""
        with self._lock:
            self._buf.extend(messages)

    def poll(self, now_s: float) -> list[Event]:
        with self._lock:
            msgs, self._buf = self._buf, []
        out: list[Event] = []
        for m in msgs:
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
        out: list[Event] = []
        while True:
            r, _, _ = select.select([self.fd], [], [], 0)
            if not r:
                break
            data = os.read(self.fd, 64)
            if not data:
                break
            for ch in data.decode("utf-8", errors="replace"):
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
        out: list[Event] = []
        while True:
            r, _, _ = select.select([self.fd], [], [], 0)
            if not r:
                break
            try:
                data = os.read(self.fd, 64 * _JS_EVENT.size)
            except BlockingIOError:
                break
            if not data:
                break
            self._buf += data
            while len(self._buf) >= _JS_EVENT.size:
                rec, self._buf = self._buf[: _JS_EVENT.size], self._buf[_JS_EVENT.size:]
                ev = self.handle(*_JS_EVENT.unpack(rec)[1:])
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
           "find_gamepad", "gate_for", "is_loopback"]
