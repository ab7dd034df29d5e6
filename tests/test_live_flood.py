"""A flood on any live input costs each control cycle a bounded amount of work (issue 17
point 2): one poll handles at most ``PollBound.messages`` messages and drops at most
``PollBound.discard`` more unparsed (counted ``over_bound``); what the time bound leaves
waits for the next poll. Asserted on counters, per poll, never on durations: before the
bound, one poll handled everything that was waiting.

In the loop: a live session streams to the emulated bus (lockstep, the real dynamixel-sdk)
while OSC datagrams flood its socket, with and without the token; every control row is
produced once and in order, every poll stays within the bound, the counters show the
flood in the session's summary and status line, and once the flood ends a trigger gets
through and performs.
"""

from __future__ import annotations

import os
import socket
import struct
from pathlib import Path

import mido
import numpy as np
from pythonosc.osc_message_builder import OscMessageBuilder
from pythonosc.udp_client import SimpleUDPClient

from aer_robot.hardware.emulator import emulated_bus
from aer_robot.hardware.live_output import BusOutput
from aer_robot.hardware.perform import PerformOptions, SteppedClock
from aer_robot.hardware.telemetry import PHASE_PLAN, read_log
from aer_robot.hardware.testing import write_rig
from aer_robot.live.input_map import load_mapping
from aer_robot.live.inputs import (
    GamepadInput,
    Gate,
    InputStats,
    KeyboardInput,
    MidiInput,
    OscInput,
    PollBound,
    osc_message_count,
)
from aer_robot.live.session import LiveSession, build_planner

ACTIONS = {"wave", "nod", "swing"}
BOUND = PollBound(messages=8, discard=16)  # no time bound: the counts alone decide
FAST = 1e9  # rate limits out of the way (their own test: test_live_inputs.py)


def _polls(src: OscInput | MidiInput | KeyboardInput | GamepadInput, n: int
           ) -> list[tuple[int, int]]:
    """Poll ``n`` times; per poll (messages handled, messages dropped by the bound)."""
    st: InputStats = src.stats
    out = []
    for _ in range(n):
        rx, over = st.received, st.over_bound
        src.poll(0.0)
        out.append((st.received - rx - (st.over_bound - over), st.over_bound - over))
    return out


def test_an_osc_flood_is_handled_within_the_bound_per_poll() -> None:
    osc = OscInput(Gate(ACTIONS, messages_per_s=FAST, triggers_per_s=FAST, bound=BOUND),
                   port=0)
    c = SimpleUDPClient("127.0.0.1", osc.port)
    sent = 100
    try:
        for _ in range(sent):
            c.send_message("/aer/control/tempo", 1.0)
        assert osc.wait(10.0)
        per_poll: list[tuple[int, int]] = []
        for _ in range(400):  # until every datagram is accounted for (no timing asserted)
            per_poll += _polls(osc, 1)
            st = osc.stats
            if st.received + st.kernel_dropped >= sent:
                break
            osc.wait(0.05)
    finally:
        osc.close()
    st = osc.stats
    assert st.received + st.kernel_dropped == sent
    assert all(h <= 8 and d <= 16 for h, d in per_poll), per_poll
    assert per_poll[0][0] == 8  # the first poll found more than the bound waiting
    assert st.busiest_poll == 8 and st.over_bound > 0
    assert st.accepted == sum(h for h, _ in per_poll)  # every message handled was valid


def test_an_unauthorised_flood_costs_no_more_than_the_bound() -> None:
    """With a token, a sender without it is dropped after parsing: the bound caps that."""
    osc = OscInput(Gate(ACTIONS, messages_per_s=FAST, triggers_per_s=FAST, bound=BOUND),
                   host="0.0.0.0", port=0, allow_remote=True, token="s3cret-token")
    c = SimpleUDPClient("127.0.0.1", osc.port)
    try:
        for _ in range(60):
            c.send_message("/aer/trigger", "wave")
        assert osc.wait(10.0)
        first = _polls(osc, 1)[0]
    finally:
        osc.close()
    assert first[0] == 8 and osc.stats.unauthorised == 8 and osc.stats.accepted == 0


def test_a_bundle_counts_its_messages() -> None:
    msg = OscMessageBuilder("/aer/hold").build().dgram

    def bundle(*elements: bytes) -> bytes:
        return b"#bundle\0" + bytes(8) + b"".join(struct.pack(">i", len(e)) + e
                                                  for e in elements)

    assert osc_message_count(msg) == 1
    assert osc_message_count(bundle(msg, msg, bundle(msg, msg))) == 4
    assert osc_message_count(bundle(msg)[:-3]) is None  # truncated
    assert osc_message_count(b"garbage") is None
    # a bundle larger than what is left of the bound is dropped whole, counted
    osc = OscInput(Gate(ACTIONS, bound=BOUND), port=0)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.sendto(bundle(*[msg] * 12), ("127.0.0.1", osc.port))
        s.sendto(bundle(msg, msg), ("127.0.0.1", osc.port))
        assert osc.wait(10.0)
        events: list[object] = []
        for _ in range(200):
            events += osc.poll(0.0)
            if osc.stats.received >= 14:
                break
            osc.wait(0.05)
    finally:
        s.close()
        osc.close()
    assert osc.stats.over_bound == 12 and len(events) == 2


def test_a_midi_flood_is_bounded_in_the_queue_and_per_poll() -> None:
    midi = MidiInput(Gate(ACTIONS, messages_per_s=FAST, triggers_per_s=FAST, bound=BOUND),
                     load_mapping())
    midi.feed([mido.Message("control_change", control=1, value=v % 128) for v in range(100)])
    # the queue holds 8 + 16; the other 76 were dropped on arrival, counted at the poll
    assert _polls(midi, 2) == [(8, 16 + 76), (0, 0)]
    assert midi.stats.received == 100 and midi.stats.busiest_poll == 8


def test_a_keyboard_flood_is_bounded_per_poll() -> None:
    r, w = os.pipe()
    kb = KeyboardInput(Gate(ACTIONS, messages_per_s=FAST, triggers_per_s=FAST, bound=BOUND),
                       load_mapping(), fd=r)
    try:
        os.write(w, b"3" * 100)  # "set tension 0.5" x 100 (a paste, a stuck key)
        per_poll = _polls(kb, 6)
    finally:
        kb.close()
        os.close(r)
        os.close(w)
    # each poll reads at most 8 + 16 bytes: handles 8, drops 16; 100 = 4 x 24 + 4
    assert per_poll == [(8, 16)] * 4 + [(4, 0), (0, 0)]


def test_a_gamepad_flood_is_bounded_per_poll() -> None:
    r, w = os.pipe()
    pad = GamepadInput(Gate(ACTIONS, messages_per_s=FAST, triggers_per_s=FAST, bound=BOUND),
                       load_mapping(), fd=r)
    try:
        rec = struct.Struct("<IhBB")
        os.write(w, b"".join(rec.pack(k, 1000, 0x02, 2) for k in range(50)))  # axis 2
        per_poll = _polls(pad, 4)
    finally:
        pad.close()
        os.close(r)
        os.close(w)
    assert per_poll == [(8, 16), (8, 16), (2, 0), (0, 0)]


def test_the_time_bound_leaves_the_rest_for_the_next_poll() -> None:
    """A zero time budget: exactly one message per poll (at least one always is), and
    nothing is dropped: the rest waits."""
    midi = MidiInput(Gate(ACTIONS, messages_per_s=FAST, triggers_per_s=FAST,
                          bound=PollBound(messages=100, time_s=0.0)), load_mapping())
    midi.feed([mido.Message("note_on", note=60, velocity=90)] * 5)
    got = [len(midi.poll(0.0)) for _ in range(6)]
    assert got == [1, 1, 1, 1, 1, 0] and midi.stats.over_bound == 0


def test_a_session_under_an_osc_flood_produces_every_control_row(tmp_path: Path) -> None:
    robot, scene = write_rig(tmp_path, ("XM430-W350", "XL430-W250"), swing_rad=0.4)
    setup = build_planner(str(scene))
    gate = Gate(setup.planner.library, bound=BOUND)  # the default rate limits
    osc = OscInput(gate, host="0.0.0.0", port=0, allow_remote=True, token="s3cret-token")
    flood = SimpleUDPClient("127.0.0.1", osc.port)
    tel = tmp_path / "live.tel"
    status: list[str] = []
    busiest: list[int] = []
    flood_steps = range(10, 150)
    with emulated_bus(robot) as h:
        # a 2.5 s watchdog: far above any pause of a loaded machine (what is asserted
        # here is the row accounting, not the timing)
        out = BusOutput(robot, h.port, rate_hz=100.0, clock=SteppedClock(), telemetry=tel,
                        options=PerformOptions(soft_start_s=0.3, soft_stop_s=0.2,
                                               watchdog_s=2.5, reply_timeout_s=2.0),
                        out=lambda s: None)
        s = LiveSession(setup.planner, out, rate_hz=100.0, clock=out.clock, inputs=[osc],
                        lookahead_steps=setup.lookahead_steps, on_status=status.append)
        triggered_at = None
        try:
            while s.pushed < 400 and not s.finished:
                k = s.pushed + 1
                if k in flood_steps:  # 40 a cycle: authorised, unauthorised, malformed
                    for i in range(40):
                        if i % 3 == 0:
                            flood.send_message("/aer/control/tempo", ["s3cret-token", 1.0])
                        elif i % 3 == 1:
                            flood.send_message("/aer/trigger", ["wave"])  # no token
                        else:
                            flood.send_message("/aer/bogus", ["s3cret-token"])
                if k == 200:  # after the flood: a trigger gets through
                    flood.send_message("/aer/trigger", ["s3cret-token", "swing"])
                    triggered_at = k
                before = osc.stats.received - osc.stats.over_bound
                if not s.step():
                    break
                busiest.append(osc.stats.received - osc.stats.over_bound - before)
                s.clock.sleep_until((s.pushed + 1 - s.lookahead) * s.dt)
        finally:
            s.close()
        torque_after = bool(h.emulator is not None and h.emulator.bank.torque_on.any())
    st = osc.stats
    # every poll stayed within the bound, and the flood went over it
    assert max(busiest) <= 8 and st.busiest_poll == 8
    assert st.over_bound > 0 and st.unauthorised > 0 and st.malformed > 0
    # every control row produced once, in order: one block a cycle, none late, none
    # skipped, one telemetry row per step
    assert s.stats.late_rows == 0 and s.stats.blocks == s.stats.steps - setup.lookahead_steps
    assert out.skipped == 0 and out.watchdog_tripped == [] and out.stop_reason is None
    log = read_log(tel)
    plan_t = log.records["plan_t_s"][log.records["phase"] == PHASE_PLAN]
    np.testing.assert_allclose(plan_t, np.arange(s.pushed + 1) / 100.0, atol=1e-9)
    assert not torque_after
    # the flood is in the summary and in the status line
    counters = s.summary()["inputs"]["osc"]
    assert counters["over_bound"] == st.over_bound and counters["busiest_poll"] == 8
    assert any("over the per-cycle bound" in line and "unauthorised" in line
               for line in status), status
    # once the flood had drained, the trigger got through and was performed
    assert triggered_at is not None
    swing = [i for i in s.planner.timeline.instances if i.entry.action.name == "swing"]
    assert swing and swing[0].start_s >= triggered_at / 100.0


def test_the_mapping_sets_the_bound(tmp_path: Path) -> None:
    from aer_robot.errors import InputError
    from aer_robot.live.inputs import gate_for

    good = tmp_path / "good.toml"
    good.write_text("[limits]\nmessages_per_cycle = 4\npoll_ms = 0.5\ndiscard_per_cycle = 2\n")
    assert gate_for(load_mapping(good), ACTIONS).bound == PollBound(4, 0.0005, 2)
    # the shipped mapping: 32 messages, 2 ms, 256 dropped at most, per poll
    assert gate_for(load_mapping(), ACTIONS).bound == PollBound(32, 0.002, 256)
    bad = tmp_path / "bad.toml"
    bad.write_text("[limits]\nmessages_per_s = 10.0\nmessages_per_cycle = 0\n")
    try:
        load_mapping(bad)
    except InputError as exc:
        assert f"{bad}:3" in str(exc) and "an integer >= 1" in str(exc)
    else:
        raise AssertionError("messages_per_cycle = 0 accepted")
