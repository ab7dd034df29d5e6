"""The gamepad input (Linux joystick API records) mapped to commands and controls."""

from __future__ import annotations

import os
import struct

import pytest

from aer_robot.errors import InputError
from aer_robot.live.events import Gaze, SetControl
from aer_robot.live.input_map import load_mapping
from aer_robot.live.inputs import GamepadInput, gate_for

JS = struct.Struct("<IhBB")  # time ms, value, type (1 button, 2 axis, 0x80 init), number


def test_buttons_and_axes_become_events() -> None:
    mapping = load_mapping()
    r, w = os.pipe()
    pad = GamepadInput(gate_for(mapping, {"wave", "nod", "beckon", "shrug"}), mapping, fd=r)
    try:
        os.write(w, JS.pack(0, 1, 0x81, 0))  # initial-state burst: ignored
        os.write(w, JS.pack(10, 1, 1, 0))  # button 0 pressed: trigger wave
        os.write(w, JS.pack(20, 0, 1, 0))  # released: nothing
        rec = JS.pack(30, 32767, 2, 2)  # axis 2 full: tension 1.0
        os.write(w, rec[:5])  # a record split across reads is reassembled
        first = pad.poll(0.0)
        os.write(w, rec[5:] + JS.pack(40, -32767, 2, 0))  # axis 0 far left: gaze yaw min
        second = pad.poll(0.1)
        os.write(w, JS.pack(50, 1, 1, 9) + JS.pack(60, 5, 9, 0))  # unmapped; bad type
        third = pad.poll(0.2)
    finally:
        pad.close()
        os.close(r)
        os.close(w)
    assert [str(getattr(e, "action", "")) for e in first] == ["wave"]
    tension = [e for e in second if isinstance(e, SetControl)]
    assert tension and tension[0].name == "tension" and tension[0].value == pytest.approx(1.0)
    gaze = [e for e in second if isinstance(e, Gaze)]
    lo, _ = mapping.ranges["gaze_yaw"]
    assert gaze and gaze[0].yaw_rad == pytest.approx(lo)
    assert third == []
    assert pad.stats.unknown >= 1 and pad.stats.malformed >= 1


def test_bad_gamepad_mapping_names_its_line(tmp_path) -> None:  # type: ignore[no-untyped-def]
    p = tmp_path / "m.toml"
    p.write_text("[gamepad.axes]\n3 = \"tempoo\"\n")
    with pytest.raises(InputError) as ei:
        load_mapping(p)
    assert ei.value.location.line == 2
