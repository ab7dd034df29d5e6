"""The local live inputs (thesis 10.2.6; docs/live.md): MIDI through mido (notes trigger,
controllers play controls), single keys from the terminal or a pipe, and a gamepad through
the Linux joystick API. Each reads at most one poll's bound per control cycle.
"""

from __future__ import annotations

import codecs
import contextlib
import os
import select
import struct
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any, Final

from aer_robot.errors import AerError
from aer_robot.live.events import Command, Event
from aer_robot.live.input_map import LiveMapping
from aer_robot.live.inputs.gate import Gate, InputStats, Knobs

# ---------------------------------------------------------------------------------------
# MIDI
# ---------------------------------------------------------------------------------------

#: what opening a mido port or listing them raises: OSError (no ALSA sequencer, unknown
#: port; python-rtmidi's SystemError and NoDevicesError are OSErrors), ValueError (an
#: invalid port, an unknown API), RuntimeError (python-rtmidi's misuse errors), ImportError
#: (no backend installed)
MIDO_ERRORS: Final = (OSError, ValueError, RuntimeError, ImportError)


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
        self._knobs = Knobs()
        self._port: Any = None
        if port is not None:
            import mido

            try:
                self._port = mido.open_input(port, virtual=virtual, callback=self._callback)
            except MIDO_ERRORS as exc:  # no ALSA sequencer, unknown port, no backend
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
    except MIDO_ERRORS:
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
        self._knobs = Knobs()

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
