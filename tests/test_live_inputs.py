"""Live inputs: OSC on loopback UDP, MIDI messages, the keyboard, the mapping file; every
bad message is counted and dropped, remote listening needs a token (issue 8)."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import mido
import pytest
from pythonosc.udp_client import SimpleUDPClient

from aer_robot.errors import AerError, InputError
from aer_robot.live.events import Command, Gaze, SetControl, Trigger
from aer_robot.live.input_map import load_mapping
from aer_robot.live.inputs import Gate, KeyboardInput, MidiInput, OscInput

ACTIONS = {"wave", "nod", "beckon"}


def _drain(osc: OscInput, expect: int, now: float = 0.0) -> list:  # type: ignore[type-arg]
    """Poll until ``expect`` datagrams have been received (loopback delivery is prompt but
    not synchronous; this waits on the socket, it asserts no timing)."""
    out: list = []  # type: ignore[type-arg]
    for _ in range(200):
        if osc.stats.received >= expect:
            break
        osc.wait(0.05)
        out += osc.poll(now)
    return out


def test_osc_messages_become_events_and_bad_ones_are_counted() -> None:
    osc = OscInput(Gate(ACTIONS), port=0)
    c = SimpleUDPClient("127.0.0.1", osc.port)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        c.send_message("/aer/trigger", "wave")
        c.send_message("/aer/trigger", ["nod", "queue"])
        c.send_message("/aer/control/tempo", 1.5)
        c.send_message("/aer/gaze", [0.25, -0.125])
        c.send_message("/aer/hold", [])
        c.send_message("/aer/control/tempo", 99.0)  # out of range
        c.send_message("/aer/control/tension", float("nan"))  # not finite: malformed
        c.send_message("/aer/trigger", "moonwalk")  # unknown action
        c.send_message("/aer/bogus", 1)  # unknown address
        c.send_message("/aer/control/tempo", "fast")  # wrong type
        raw.sendto(b"\x00garbage that is not OSC", ("127.0.0.1", osc.port))
        events = _drain(osc, 11)
    finally:
        raw.close()
        osc.close()
    assert events[:5] == [Trigger("wave", "cut"), Trigger("nod", "queue"),
                          SetControl("tempo", 1.5), Gaze(0.25, -0.125), Command("hold")]
    st = osc.stats
    assert st.received == 11 and st.accepted == 5
    assert st.out_of_range == 1 and st.unknown == 1 and st.malformed == 4


def test_osc_rate_limit_drops_a_flood() -> None:
    osc = OscInput(Gate(ACTIONS, messages_per_s=50, triggers_per_s=5), port=0)
    c = SimpleUDPClient("127.0.0.1", osc.port)
    try:
        for _ in range(20):
            c.send_message("/aer/trigger", "wave")
        events = _drain(osc, 20)
    finally:
        osc.close()
    assert len(events) == 5 and osc.stats.rate_limited == 15


def test_remote_listening_needs_the_flag_and_a_token() -> None:
    with pytest.raises(AerError, match="only loopback"):
        OscInput(Gate(ACTIONS), host="0.0.0.0", port=0)
    with pytest.raises(AerError, match="token"):
        OscInput(Gate(ACTIONS), host="0.0.0.0", port=0, allow_remote=True)
    osc = OscInput(Gate(ACTIONS), host="0.0.0.0", port=0, allow_remote=True,
                   token="s3cret-token")
    c = SimpleUDPClient("127.0.0.1", osc.port)
    try:
        c.send_message("/aer/trigger", "wave")  # no token
        c.send_message("/aer/trigger", ["wrong-token", "wave"])
        c.send_message("/aer/trigger", ["s3cret-token", "wave"])
        events = _drain(osc, 3)
    finally:
        osc.close()
    assert events == [Trigger("wave")] and osc.stats.unauthorised == 2


def test_midi_notes_trigger_and_controllers_play() -> None:
    m = load_mapping()
    midi = MidiInput(Gate(ACTIONS | {"shrug", "twist"}), m)  # no port: messages fed
    midi.feed([mido.Message("note_on", note=60, velocity=90),
               mido.Message("note_on", note=60, velocity=0),  # a note-off
               mido.Message("control_change", control=1, value=127),
               mido.Message("control_change", control=2, value=0),
               mido.Message("control_change", control=99, value=3),  # unmapped
               mido.Message("note_on", note=72, velocity=10),
               mido.Message("pitchwheel", pitch=100)])
    events = midi.poll(0.0)
    assert events == [Trigger("wave"), SetControl("tension", 1.0), SetControl("tempo", 0.25),
                      Command("hold")]
    assert midi.stats.unknown == 1


def test_midi_virtual_port_or_a_clear_error() -> None:
    m = load_mapping()
    try:
        midi = MidiInput(Gate(ACTIONS), m, port="aer-live-test", virtual=True)
    except AerError as exc:  # no ALSA sequencer here (/dev/snd/seq missing)
        assert "cannot open virtual input" in str(exc)
        pytest.skip(f"no ALSA sequencer for a virtual MIDI port: {exc}")
    try:
        with mido.open_output("aer-live-test") as out:
            out.send(mido.Message("note_on", note=60, velocity=64))
    finally:
        midi.close()


def test_keyboard_keys_from_a_pipe() -> None:
    m = load_mapping()
    r, w = os.pipe()
    kb = KeyboardInput(Gate(ACTIONS), m, fd=r)
    try:
        os.write(w, b"wh3+z")
        events = kb.poll(0.0)
    finally:
        kb.close()
        os.close(r)
        os.close(w)
    assert events == [Trigger("wave"), Command("hold"), SetControl("tension", 0.5),
                      SetControl("tempo", -0.1, True)]
    assert kb.stats.unknown == 1


def test_mapping_errors_name_the_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('[keyboard]\nw = "trigger wave"\nx = "sett tempo 2"\n')
    with pytest.raises(InputError) as err:
        load_mapping(bad)
    assert err.value.location.line == 3
    bad.write_text('[controls]\ntempo = [2.0, 1.0]\n')
    with pytest.raises(InputError, match="min < max"):
        load_mapping(bad)
