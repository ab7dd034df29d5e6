"""The emulated bus's group-wise Sync Write and Fast Sync Read (hardware/emulator/groups.py)
against its servo-by-servo path: two emulators fed the same bytes at the same times, one
with ``group_wise`` off, must give the same replies, byte for byte, and end in the same
state (every servo's memory, the firmware bank, the counters), through limits, rejected
rows, a tripped watchdog, a rebooting or deaf servo, an ID change, reply faults and
indirect addresses rewritten mid-stream."""

from __future__ import annotations

import random
from typing import Any

import numpy as np
import pytest

from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.layout import SyncGroup, command_dtype, plan_groups
from aer_robot.hardware.dynamixel.models import servo_model
from aer_robot.hardware.emulator import Emulator, ServoConfig, build_emulator
from aer_robot.hardware.emulator.faults import parse_fault

MODELS = ["XM430-W350", "XL430-W250", "XL330-M288", "XM430-W350", "XC330-M288",
          "XM540-W270", "XL330-M288", "XL430-W250", "XH430-W350"]
SERVOS = [ServoConfig(servo_id=k + 1, model=m) for k, m in enumerate(MODELS)]
GROUPS = plan_groups([servo_model(m) for m in MODELS], [s.servo_id for s in SERVOS])


def _pair(**kw: Any) -> tuple[Emulator, Emulator]:
    kw.setdefault("watchdog_clock", "plant")  # no wall clock in the compared state
    grouped = build_emulator(None, servos=SERVOS, baud_bps=4_000_000, **kw)
    single = build_emulator(None, servos=SERVOS, baud_bps=4_000_000, **kw)
    single.group_wise = False
    return grouped, single


def _state(e: Emulator) -> list[Any]:
    out: list[Any] = [bytes(s.mem) + bytes(s.eeprom) for s in e.servos]
    out += [(k, v.tobytes()) for k, v in sorted(vars(e.bank).items())
            if isinstance(v, np.ndarray)]
    stats = e.stats.to_json()
    stats.pop("busy_s")
    return [*out, sorted(stats.items(), key=str), e.last_heard_s.tobytes(), e.bank.version]


def _feed(pair: tuple[Emulator, Emulator], data: bytes, now_s: float) -> list[bytes]:
    replies = []
    for e in pair:
        e.handle_bytes(data, now_s)
        replies.append([(round(t, 12), pkt) for t, pkt in e.outbox])
        e.outbox.clear()
    assert replies[0] == replies[1]
    assert _state(pair[0]) == _state(pair[1])
    return [pkt for _, pkt in replies[0]]


def _write(sid: int, name: str, value: int) -> bytes:
    r = servo_model(MODELS[sid - 1])[name]
    return P.encode_p2(sid, P.WRITE, bytes([r.address & 0xFF, r.address >> 8]) + r.encode(value))


def _set_up(pair: tuple[Emulator, Emulator], now_s: float) -> None:
    """Modes, indirect tables and torque as the streamer sets them, by Write packets."""
    for g in GROUPS:
        for sid, lay in zip(g.ids, g.layouts, strict=True):
            m = lay.model
            _feed(pair, _write(sid, "operating_mode", lay.mode), now_s)
            for slot, block in ((lay.command_slot, lay.command),
                                (lay.telemetry_slot, lay.telemetry)):
                a = m[f"indirect_address_{slot}"].address
                table = b"".join(t.to_bytes(2, "little") for t in block.targets(m))
                _feed(pair, P.encode_p2(sid, P.WRITE, bytes([a & 0xFF, a >> 8]) + table), now_s)
            _feed(pair, _write(sid, "torque_enable", 1), now_s)


def _cycle(pair: tuple[Emulator, Emulator], rng: random.Random, now_s: float,
           groups: tuple[SyncGroup, ...] = GROUPS, spread: int = 600) -> list[bytes]:
    """One streaming cycle: every group's Sync Write (goals around the centre, some out of
    the limits), then every group's Fast Sync Read; returns the replies."""
    data = b""
    for g in groups:
        lay = g.layout
        a = np.zeros(len(g.ids), dtype=command_dtype(lay))
        a["id"] = g.ids
        a["goal_position"] = [2048 + rng.randint(-spread, spread) for _ in g.ids]
        a["p_gain"] = [rng.randint(0, 900) for _ in g.ids]
        a["effort"] = [rng.randint(-400, 400) for _ in g.ids]
        data += P.encode_p2(0xFE, P.SYNC_WRITE, bytes([
            lay.command_address & 0xFF, lay.command_address >> 8, lay.command.size, 0])
            + a.tobytes())
    _feed(pair, data, now_s)
    replies = []
    for g in groups:
        lay = g.layout
        req = P.encode_p2(0xFE, P.FAST_SYNC_READ, bytes([
            lay.telemetry_address & 0xFF, lay.telemetry_address >> 8, lay.telemetry.size, 0])
            + bytes(g.ids))
        replies += _feed(pair, req, now_s)
    return replies


def test_streaming_replies_and_state_match_servo_by_servo() -> None:
    pair = _pair()
    rng = random.Random(3)
    _set_up(pair, 0.0)
    # narrow position limits on the XL430s (position mode, where they apply): some goals
    # are refused (Data Limit)
    for sid in (2, 8):
        _feed(pair, _write(sid, "torque_enable", 0), 0.0)
        _feed(pair, _write(sid, "min_position_limit", 1900), 0.0)
        _feed(pair, _write(sid, "max_position_limit", 2200), 0.0)
        _feed(pair, _write(sid, "torque_enable", 1), 0.0)
    held = pair[0].bank.goal_position[[1, 7]].copy()  # the pose at torque on
    for k in range(40):
        replies = _cycle(pair, rng, 0.001 * k)
        assert len(replies) == len(GROUPS)
        for g, pkt in zip(GROUPS, replies, strict=True):
            # a whole chain: every member's segment with its running CRC
            got = P.decode_fast_reply(pkt, [g.layout.telemetry.size] * len(g.ids))
            assert [sid for _, sid, _ in got] == list(g.ids)
    grouped = pair[0]
    kinds = {type(p).__name__ for p in grouped._group_plans.values()}
    assert {"_WritePlan", "_ReadPlan"} <= kinds
    # goals outside the limits were refused: the goal is inside them or still the pose
    goals = grouped.bank.goal_position[[1, 7]]
    assert np.all(((goals >= 1900) & (goals <= 2200)) | (goals == held))
    assert np.any(grouped.bank.goal_position[[0, 2, 3]] < 1900)  # others took them


def test_changes_mid_stream_match_servo_by_servo() -> None:
    pair = _pair(faults=[parse_fault("no_answer:servo=4,at=0.2,for=0.1")], reboot_time_s=0.05)
    rng = random.Random(5)
    _set_up(pair, 0.0)
    t = 0.0
    for k in range(60):
        t = 0.001 * k
        if k == 10:  # the bus watchdog trips on servo 3: its goals are refused
            _feed(pair, _write(3, "bus_watchdog", 1), t)
            for e in pair:
                e.check_watchdogs(e.watchdog_now(t) + 1.0)
        if k == 20:  # servo 7 reboots (deaf while it boots, then torque off)
            _feed(pair, P.encode_p2(7, P.REBOOT), t)
        if k == 30:  # servo 1 takes ID 40: the packets' ID 1 reaches nobody
            _feed(pair, _write(1, "torque_enable", 0), t)
            _feed(pair, _write(1, "id", 40), t)
        if k == 40:  # servo 6's telemetry table rewritten: another register read
            m = servo_model(MODELS[5])
            lay = next(lay for g in GROUPS for sid, lay in zip(g.ids, g.layouts, strict=True)
                       if sid == 6)
            a = m[f"indirect_address_{lay.telemetry_slot}"].address
            _feed(pair, _write(6, "torque_enable", 0), t)
            _feed(pair, P.encode_p2(6, P.WRITE, bytes([a & 0xFF, a >> 8])
                                    + m["goal_position"].address.to_bytes(2, "little")), t)
        _cycle(pair, rng, t)
    assert pair[0].stats.watchdog_trips == 1


def test_duplicate_ids_and_reply_faults_match_servo_by_servo() -> None:
    pair = _pair(faults=[parse_fault("drop_reply:servo=2,p=0.3"),
                         parse_fault("corrupt_crc:servo=5,p=0.3")], seed=11)
    rng = random.Random(7)
    _set_up(pair, 0.0)
    for k in range(20):
        _cycle(pair, rng, 0.001 * k)
    # a Sync Write naming a servo twice, and one naming an ID no servo has
    g = GROUPS[0]
    lay = g.layout
    for ids in ((g.ids[0], g.ids[0]), (g.ids[0], 99)):
        a = np.zeros(len(ids), dtype=command_dtype(lay))
        a["id"] = ids
        a["goal_position"] = [2000, 2100]
        _feed(pair, P.encode_p2(0xFE, P.SYNC_WRITE, bytes([
            lay.command_address & 0xFF, lay.command_address >> 8, lay.command.size, 0])
            + a.tobytes()), 1.0)


@pytest.mark.parametrize("n_servos", [1, 2, 17])
def test_fast_reply_crc_chain_is_the_codec_s(n_servos: int) -> None:
    """The reply's chain of CRCs (linear: computed for all segments at once) equals
    :func:`~aer_robot.hardware.dynamixel.protocol.encode_fast_reply`'s."""
    servos = [ServoConfig(servo_id=k + 1, model="XM430-W350") for k in range(n_servos)]
    emu = build_emulator(None, servos=servos)
    rng = random.Random(n_servos)
    for s in emu.servos:
        s.mem[132:136] = bytes(rng.randrange(256) for _ in range(4))  # Present Position
    emu.bank.shaft_rad[:] = [rng.uniform(-2.0, 2.0) for _ in range(n_servos)]
    emu.bank.touch()
    req = P.encode_p2(0xFE, P.FAST_SYNC_READ, bytes([132, 0, 10, 0, *range(1, n_servos + 1)]))
    emu.handle_bytes(req, 0.0)
    (_t, pkt), = emu.outbox
    segments = [(pkt_err, sid, data) for pkt_err, sid, data in
                P.decode_fast_reply(pkt, [10] * n_servos)]
    assert pkt == P.encode_fast_reply(segments)
    assert [(0, s.servo_id) for s in emu.servos] == [(e, sid) for e, sid, _ in segments]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_packets_match_servo_by_servo(seed: int) -> None:
    """Sync Writes and Fast Sync Reads of random addresses, lengths, ID lists (unknown and
    repeated IDs among them) and data, between streaming cycles and torque switches."""
    pair = _pair()
    rng = random.Random(seed)
    _set_up(pair, 0.0)
    ids = [s.servo_id for s in SERVOS]
    for k in range(150):
        t = 0.001 * k
        roll = rng.random()
        if roll < 0.2:
            _cycle(pair, rng, t)
            continue
        if roll < 0.25:
            _feed(pair, _write(rng.choice(ids), "torque_enable", rng.randint(0, 1)), t)
            continue
        addr, n = rng.choice([(rng.randrange(0, 260), rng.randint(1, 12)),
                              (GROUPS[0].layout.command_address, 10),
                              (GROUPS[0].layout.telemetry_address, rng.randint(1, 15))])
        chosen = rng.sample(ids, rng.randint(1, len(ids)))
        if rng.random() < 0.1:
            chosen.append(rng.choice([*chosen, 77]))
        if roll < 0.6:
            body = b"".join(bytes([sid]) + bytes(rng.randrange(256) for _ in range(n))
                            for sid in chosen)
            _feed(pair, P.encode_p2(0xFE, P.SYNC_WRITE,
                                    bytes([addr & 0xFF, addr >> 8, n, 0]) + body), t)
        else:
            _feed(pair, P.encode_p2(0xFE, P.FAST_SYNC_READ,
                                    bytes([addr & 0xFF, addr >> 8, n, 0, *chosen])), t)
    # the group-wise paths were taken, and not only for the streaming cycles' packets
    kinds = [type(p).__name__ for p in pair[0]._group_plans.values()]
    assert kinds.count("_WritePlan") >= 2 and kinds.count("_ReadPlan") >= 2
