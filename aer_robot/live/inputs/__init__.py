"""Live inputs (thesis 10.2.6; issue 8, issue 17; docs/live.md, Safety): OSC over UDP
(:mod:`.osc`), MIDI, the terminal keyboard and a gamepad (:mod:`.devices`), behind the
shared :class:`Gate` and per-cycle :class:`PollBound` (:mod:`.gate`).

Every input is polled by the session once per control step (no threads of their own,
except mido's callback thread, which only appends to a lock-protected list) and returns
:mod:`~aer_robot.live.events`; nothing an input receives can raise into the session.
"""

from __future__ import annotations

from aer_robot.live.inputs.devices import GamepadInput, KeyboardInput, MidiInput, find_gamepad
from aer_robot.live.inputs.gate import Gate, InputStats, PollBound, gate_for
from aer_robot.live.inputs.osc import OscInput, is_loopback, osc_message_count

__all__ = ["GamepadInput", "Gate", "InputStats", "KeyboardInput", "MidiInput", "OscInput",
           "PollBound", "find_gamepad", "gate_for", "is_loopback", "osc_message_count"]
