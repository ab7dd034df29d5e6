"""The packet codec (aer_robot.hardware.dynamixel.protocol): e-Manual golden packets, CRC check
value, byte
stuffing and hypothesis round trips of arbitrary packets through encoder and decoder."""

from __future__ import annotations

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.errors import CodecError

H = P.parse_hex

# (hex, protocol, is_status): from docs/en/dxl/protocol2.md and protocol1.md (e-Manual)
GOLDEN_P2 = [
    ("FF FF FD 00 01 03 00 01 19 4E", 0x01, 1, b""),  # ping ID 1
    ("FF FF FD 00 FE 03 00 01 31 42", 0x01, 0xFE, b""),  # broadcast ping
    ("FF FF FD 00 01 07 00 02 84 00 04 00 1D 15", 0x02, 1, H("84 00 04 00")),  # read
    ("FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89", 0x03, 1, H("74 00 00 02 00 00")),
    ("FF FF FD 00 01 09 00 04 68 00 C8 00 00 00 AE 8E", 0x04, 1, H("68 00 C8 00 00 00")),
    ("FF FF FD 00 01 03 00 05 02 CE", 0x05, 1, b""),  # action
    ("FF FF FD 00 01 04 00 06 01 A1 E6", 0x06, 1, H("01")),  # factory reset, keep ID
    ("FF FF FD 00 01 03 00 08 2F 4E", 0x08, 1, b""),  # reboot
    ("FF FF FD 00 01 08 00 10 01 44 58 4C 22 B1 DC", 0x10, 1, H("01 44 58 4C 22")),
    ("FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA", 0x82, 0xFE, H("84 00 04 00 01 02")),
    ("FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87", 0x83, 0xFE,
     H("74 00 04 00 01 96 00 00 00 02 AA 00 00 00")),
    ("FF FF FD 00 FE 0D 00 92 01 90 00 02 00 02 92 00 01 00 1A 05", 0x92, 0xFE,
     H("01 90 00 02 00 02 92 00 01 00")),
    ("FF FF FD 00 FE 10 00 93 01 20 00 02 00 A0 00 02 1F 00 01 00 50 B7 68", 0x93, 0xFE,
     H("01 20 00 02 00 A0 00 02 1F 00 01 00 50")),
]
GOLDEN_P2_STATUS = [
    ("FF FF FD 00 01 07 00 55 00 06 04 26 65 5D", 1, 0, H("06 04 26")),  # ping reply
    ("FF FF FD 00 02 07 00 55 00 06 04 26 6F 6D", 2, 0, H("06 04 26")),
    ("FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0", 1, 0, H("A6 00 00 00")),
    ("FF FF FD 00 02 08 00 55 00 1F 08 00 00 BA BE", 2, 0, H("1F 08 00 00")),
    ("FF FF FD 00 01 04 00 55 00 A1 0C", 1, 0, b""),
    ("FF FF FD 00 01 06 00 55 00 77 00 C3 69", 1, 0, H("77 00")),
    ("FF FF FD 00 02 05 00 55 00 24 8B A9", 2, 0, H("24")),
]
GOLDEN_P1 = [
    ("FF FF 01 05 03 0C 64 AA DC", 1, 0x03, H("0C 64 AA")),  # the checksum example
    ("FF FF 01 02 01 FB", 1, 0x01, b""),  # ping
    ("FF FF 01 04 02 2B 01 CC", 1, 0x02, H("2B 01")),  # read temperature
    ("FF FF FE 04 03 03 01 F6", 0xFE, 0x03, H("03 01")),  # broadcast write ID
    ("FF FF 01 05 04 1E F4 01 E2", 1, 0x04, H("1E F4 01")),  # reg write
    ("FF FF FE 02 05 FA", 0xFE, 0x05, b""),  # action
    ("FF FF 00 02 06 F7", 0, 0x06, b""),  # reset
    ("FF FF FE 0E 83 1E 04 00 10 00 50 01 01 20 02 60 03 67", 0xFE, 0x83,
     H("1E 04 00 10 00 50 01 01 20 02 60 03")),
    ("FF FF FE 09 92 00 02 01 1E 02 02 24 1D", 0xFE, 0x92, H("00 02 01 1E 02 02 24")),
]
GOLDEN_P1_STATUS = [
    ("FF FF 01 02 00 FC", 1, 0x00, b""),
    ("FF FF 01 03 00 20 DB", 1, 0x00, H("20")),
    ("FF FF 00 02 00 FD", 0, 0x00, b""),
    ("FF FF 01 04 00 00 80 7A", 1, 0x00, H("00 80")),
    ("FF FF 02 04 00 00 80 79", 2, 0x00, H("00 80")),
    ("FF FF 01 02 24 D8", 1, 0x24, b""),  # overload + overheating
]


def test_crc_check_value() -> None:
    assert P.crc16(b"123456789") == 0xFEE8
    assert P.crc16(b"") == 0


def test_crc_continues() -> None:
    data = bytes(range(200))
    assert P.crc16(data[100:], P.crc16(data[:100])) == P.crc16(data)


@pytest.mark.parametrize(("text", "inst", "pid", "params"), GOLDEN_P2)
def test_golden_p2_instructions(text: str, inst: int, pid: int, params: bytes) -> None:
    raw = H(text)
    assert P.encode_instruction(2, pid, inst, params) == raw
    (frame,) = P.split_packets(2, raw)
    assert frame.ok and (frame.packet_id, frame.code, frame.params) == (pid, inst, params)


@pytest.mark.parametrize(("text", "pid", "err", "params"), GOLDEN_P2_STATUS)
def test_golden_p2_status(text: str, pid: int, err: int, params: bytes) -> None:
    raw = H(text)
    assert P.encode_status(2, pid, err, params) == raw
    (frame,) = P.split_packets(2, raw, status=True)
    assert frame.ok and (frame.packet_id, frame.error, frame.params) == (pid, err, params)


@pytest.mark.parametrize(("text", "pid", "inst", "params"), GOLDEN_P1)
def test_golden_p1_instructions(text: str, pid: int, inst: int, params: bytes) -> None:
    raw = H(text)
    assert P.encode_instruction(1, pid, inst, params) == raw
    (frame,) = P.split_packets(1, raw)
    assert frame.ok and (frame.packet_id, frame.code, frame.params) == (pid, inst, params)


@pytest.mark.parametrize(("text", "pid", "err", "params"), GOLDEN_P1_STATUS)
def test_golden_p1_status(text: str, pid: int, err: int, params: bytes) -> None:
    raw = H(text)
    assert P.encode_status(1, pid, err, params) == raw
    (frame,) = P.split_packets(1, raw, status=True)
    assert frame.ok and (frame.packet_id, frame.error, frame.params) == (pid, err, params)


def test_stuffing_example() -> None:
    # "FF FF FD" in the params gains an FD; LEN and CRC count the stuffed bytes
    raw = P.encode_p2(1, P.WRITE, H("74 00 FF FF FD 01"))
    assert H("FF FF FD FD") in raw
    assert raw[5] | (raw[6] << 8) == 1 + 7 + 2
    (f,) = P.split_packets(2, raw)
    assert f.ok and f.params == H("74 00 FF FF FD 01")


def test_sdk_agrees_on_stuffing_and_crc() -> None:
    from dynamixel_sdk.protocol2_packet_handler import Protocol2PacketHandler

    ph = Protocol2PacketHandler()
    params = H("74 00 FF FF FD 01 FF FF FD FD 00")
    body = [0xFF, 0xFF, 0xFD, 0x00, 0x05, len(params) + 3, 0x00, 0x03, *params, 0, 0]
    stuffed = ph.addStuffing(body + [0] * 8)
    n = stuffed[5] + 7
    crc = ph.updateCRC(0, stuffed, n - 2)
    stuffed[n - 2], stuffed[n - 1] = crc & 0xFF, crc >> 8
    assert bytes(stuffed[:n]) == P.encode_p2(5, 0x03, params)


def test_fast_reply_running_crc() -> None:
    entries = [(0, 1, H("A6 00 00 00")), (0x80, 2, H("1F 08 00 00")), (0, 3, b"\xff\xff\xfd")]
    pkt = P.encode_fast_reply(entries)
    assert len(pkt) == 8 + sum(len(d) + 4 for _, _, d in entries)
    assert P.decode_fast_reply(pkt, [4, 4, 3]) == entries
    # the last running CRC is the packet's CRC: the SDK's generic check passes
    assert P.crc16(pkt[:-2]) == pkt[-2] | (pkt[-1] << 8)
    bad = bytearray(pkt)
    bad[10] ^= 1
    with pytest.raises(CodecError):
        P.decode_fast_reply(bytes(bad), [4, 4, 3])


def test_decoder_resyncs_and_reports_damage() -> None:
    good = P.encode_p2(3, P.PING)
    damaged = bytearray(P.encode_p2(4, P.READ, H("84 00 04 00")))
    damaged[-1] ^= 0x55
    dec = P.Decoder(2)
    frames = dec.feed(b"\x00\x12garbage" + bytes(damaged) + good[:5])
    assert [(f.packet_id, f.ok) for f in frames] == [(4, False)]
    assert dec.pending == 5
    frames = dec.feed(good[5:])
    assert [(f.packet_id, f.ok) for f in frames] == [(3, True)]
    assert dec.garbage_bytes == 9


def test_decoder_p1_checksum_error() -> None:
    raw = bytearray(H("FF FF 01 05 03 0C 64 AA DC"))
    raw[-1] = 0
    (f,) = P.Decoder(1).feed(bytes(raw))
    assert not f.ok and f.packet_id == 1


def test_bad_ids_rejected() -> None:
    with pytest.raises(CodecError):
        P.encode_p2(253, P.PING)
    with pytest.raises(CodecError):
        P.encode_p1(255, P.PING)


payload = st.binary(max_size=300)
# bias towards the stuffing pattern
stuffy = st.lists(st.sampled_from([b"\xff", b"\xfd", b"\x00", b"\xff\xff\xfd", b"\x55"]),
                  max_size=60).map(b"".join)


@settings(max_examples=300, deadline=None)
@given(body=st.one_of(payload, stuffy))
def test_stuff_roundtrip(body: bytes) -> None:
    s = P.stuff(body)
    assert P.unstuff(s) == body
    # every FF FF FD on the wire is followed by the stuffing FD (so it is no header)
    starts = [i for i in range(len(s) - 2) if s[i:i + 3] == b"\xff\xff\xfd"]
    assert all(s[i + 3:i + 4] == b"\xfd" for i in starts)


@settings(max_examples=300, deadline=None)
@given(pid=st.one_of(st.integers(0, 252), st.just(0xFE)), inst=st.integers(0, 255),
       params=st.one_of(payload, stuffy), status=st.booleans(), err=st.integers(0, 255))
def test_p2_roundtrip(pid: int, inst: int, params: bytes, status: bool, err: int) -> None:
    if status:
        raw = P.encode_status(2, pid, err, params)
        (f,) = P.split_packets(2, raw, status=True)
        assert f.ok and (f.packet_id, f.error, f.params) == (pid, err, params)
    else:
        raw = P.encode_instruction(2, pid, inst, params)
        frames = P.split_packets(2, raw)
        assert len(frames) == 1
        f = frames[0]
        assert f.ok and (f.packet_id, f.code, f.params) == (pid, inst, params)


@settings(max_examples=300, deadline=None)
@given(pid=st.one_of(st.integers(0, 253), st.just(0xFE)), code=st.integers(0, 255),
       params=st.binary(max_size=200))
def test_p1_roundtrip(pid: int, code: int, params: bytes) -> None:
    raw = P.encode_p1(pid, code, params)
    (f,) = P.split_packets(1, raw)
    assert f.ok and (f.packet_id, f.code, f.params) == (pid, code, params)


@settings(max_examples=100, deadline=None)
@given(packets=st.lists(st.tuples(st.integers(0, 252), st.integers(0, 255),
                                  st.one_of(payload, stuffy)), min_size=1, max_size=5),
       junk=st.binary(max_size=20), split=st.integers(0, 2000))
# an FF FF FD that begins in the instruction byte is stuffed too (found by hypothesis)
@example(packets=[(0, 0xFF, b"\xff\xfd")], junk=b"", split=0)
def test_stream_of_packets(packets: list[tuple[int, int, bytes]], junk: bytes,
                           split: int) -> None:
    """Packets after leading junk, fed in two arbitrary chunks, all come out intact."""
    stream = b"".join(P.encode_p2(i, c, p) for i, c, p in packets)
    junk = junk.replace(b"\xff", b"\x00")  # junk that cannot start a header
    data = junk + stream
    k = split % (len(data) + 1)
    dec = P.Decoder(2, max_bytes=1 << 16)
    frames = dec.feed(data[:k]) + dec.feed(data[k:])
    assert [(f.packet_id, f.code, f.params) for f in frames] == packets


@settings(max_examples=100, deadline=None)
@given(entries=st.lists(st.tuples(st.integers(0, 255), st.integers(0, 252),
                                  st.binary(min_size=1, max_size=20)), min_size=1, max_size=8))
def test_fast_reply_roundtrip(entries: list[tuple[int, int, bytes]]) -> None:
    pkt = P.encode_fast_reply(entries)
    assert P.decode_fast_reply(pkt, [len(d) for _, _, d in entries]) == entries
