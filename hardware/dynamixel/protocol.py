"""The Dynamixel packet codec, Protocol 1.0 and 2.0: pure functions, no I/O (pypot style).

Encoders, CRC-16 (:func:`crc16`), byte stuffing (:func:`stuff` / :func:`unstuff`), the
Protocol 1 checksum (:func:`checksum1`), fast-read replies, and :class:`Decoder`, which
turns a byte stream into :class:`Frame` s, resynchronising on garbage. Packet formats and
sources (e-Manual ``protocol1.md``, ``protocol2.md``, ``crc.md``): docs/hardware.md,
"The device layer".
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Final

from aer_robot.hardware.dynamixel.errors import CodecError

HEADER2: Final = b"\xff\xff\xfd\x00"
HEADER1: Final = b"\xff\xff"
BROADCAST_ID: Final = 0xFE
MAX_ID_P2: Final = 252
MAX_ID_P1: Final = 253
MAX_PACKET_BYTES: Final = 1024  # the SDK's TX/RX packet cap

# instructions (both protocols use the same codes where both have the instruction)
PING: Final = 0x01
READ: Final = 0x02
WRITE: Final = 0x03
REG_WRITE: Final = 0x04
ACTION: Final = 0x05
FACTORY_RESET: Final = 0x06
REBOOT: Final = 0x08
CLEAR: Final = 0x10
STATUS: Final = 0x55
SYNC_READ: Final = 0x82
SYNC_WRITE: Final = 0x83
FAST_SYNC_READ: Final = 0x8A
BULK_READ: Final = 0x92
BULK_WRITE: Final = 0x93
FAST_BULK_READ: Final = 0x9A

INSTRUCTION_NAMES: Final = {
    PING: "ping", READ: "read", WRITE: "write", REG_WRITE: "reg_write", ACTION: "action",
    FACTORY_RESET: "factory_reset", REBOOT: "reboot", CLEAR: "clear", STATUS: "status",
    SYNC_READ: "sync_read", SYNC_WRITE: "sync_write", FAST_SYNC_READ: "fast_sync_read",
    BULK_READ: "bulk_read", BULK_WRITE: "bulk_write", FAST_BULK_READ: "fast_bulk_read",
}

# Protocol 2 status error numbers (bits 0-6) and the alert bit
ERR_RESULT_FAIL: Final = 0x01
ERR_INSTRUCTION: Final = 0x02
ERR_CRC: Final = 0x03
ERR_DATA_RANGE: Final = 0x04
ERR_DATA_LENGTH: Final = 0x05
ERR_DATA_LIMIT: Final = 0x06
ERR_ACCESS: Final = 0x07
ERR_ALERT: Final = 0x80
ERROR_NAMES: Final = {
    ERR_RESULT_FAIL: "result fail", ERR_INSTRUCTION: "instruction", ERR_CRC: "CRC",
    ERR_DATA_RANGE: "data range", ERR_DATA_LENGTH: "data length",
    ERR_DATA_LIMIT: "data limit", ERR_ACCESS: "access",
}


def _crc_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        crc = i << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x8005) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE: Final = _crc_table()


def crc16_loop(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/BUYPASS of ``data`` continuing from ``crc``, byte by byte (the reference
    algorithm of the e-Manual's crc page; :func:`crc16` agrees with it)."""
    t = _CRC_TABLE
    for b in data:
        crc = ((crc << 8) & 0xFFFF) ^ t[((crc >> 8) ^ b) & 0xFF]
    return crc


class _LinearCrc:
    """The CRC as a sum over bytes, vectorised with numpy.

    With init 0 and no final XOR the CRC is linear over GF(2) in the message, and leading
    zero bytes do not change it, so ``crc(m) = XOR_j T[d_j, m_j]`` where ``d_j`` is byte
    j's distance from the end and ``T[d, v]`` the CRC of ``v`` followed by ``d`` zero bytes.
    A running CRC ``c`` continued over ``data`` equals the plain CRC of ``u(c) + data``
    where ``u(c)`` is the 2-byte word whose CRC is ``c`` (a bijection; :attr:`pre`).
    """

    MAX_BYTES: Final = 1280  # above the SDK's 1024-byte packet cap

    def __init__(self) -> None:
        import numpy as np

        self.np = np
        t = np.array(_CRC_TABLE, dtype=np.uint32)
        table = np.empty((self.MAX_BYTES, 256), dtype=np.uint16)
        c = t.copy()  # the CRC of v alone
        for d in range(self.MAX_BYTES):
            table[d] = c
            c = ((c << 8) & 0xFFFF) ^ t[(c >> 8) & 0xFF]  # one more zero byte
        self.table = table
        self.rev = np.arange(self.MAX_BYTES - 1, -1, -1, dtype=np.intp)
        u = np.arange(65536, dtype=np.uint32)
        hi, lo = u >> 8, u & 0xFF
        c1 = t[hi]
        c2 = ((c1 << 8) & 0xFFFF) ^ t[((c1 >> 8) ^ lo) & 0xFF]
        pre = np.empty(65536, dtype=np.uint16)
        pre[c2] = u
        self.pre = pre

    def crc(self, data: bytes | bytearray | memoryview) -> int:
        np = self.np
        a = np.frombuffer(data, dtype=np.uint8)
        n = a.size
        return int(np.bitwise_xor.reduce(self.table[self.rev[self.MAX_BYTES - n:], a]))

    def rows(self, rows: Any) -> Any:
        """The CRC of each row of a 2-D uint8 array (equal-length messages)."""
        np = self.np
        n = rows.shape[1]
        return np.bitwise_xor.reduce(self.table[self.rev[self.MAX_BYTES - n:], rows], axis=1)


_LINEAR: _LinearCrc | None = None
_FAST_FROM_BYTES: Final = 48  # below this the byte loop is quicker than numpy's call cost


def _linear() -> _LinearCrc:
    """The tables, built on first use (about 10 ms); :func:`warm_up` builds them early."""
    global _LINEAR
    if _LINEAR is None:
        _LINEAR = _LinearCrc()
    return _LINEAR


def warm_up() -> None:
    """Build the CRC tables now (the emulator and the streamer call it at start-up, so the
    first packet of a session does not pay for them)."""
    _linear()


def crc16(data: bytes | bytearray | memoryview, crc: int = 0) -> int:
    """CRC-16/BUYPASS of ``data`` continuing from ``crc`` (check("123456789") = 0xFEE8).

    Long inputs go through the vectorised form (:class:`_LinearCrc`), short ones through
    the byte loop (:func:`crc16_loop`); both give the same value."""
    n = len(data)
    if n < _FAST_FROM_BYTES or n + 2 > _LinearCrc.MAX_BYTES:
        return crc16_loop(data, crc)
    lin = _linear()
    if crc:
        u = int(lin.pre[crc & 0xFFFF])
        return lin.crc(bytes([u >> 8, u & 0xFF]) + bytes(data))
    return lin.crc(data)


def crc16_rows(rows: Any) -> Any:
    """CRC-16/BUYPASS of every row of a 2-D ``uint8`` array, as a ``uint16`` array."""
    return _linear().rows(rows)


def checksum1(body: bytes | bytearray) -> int:
    """Protocol 1 checksum of ID..last param: ~sum & 0xFF."""
    return (~sum(body)) & 0xFF


def stuff(body: bytes | bytearray) -> bytes:
    """Insert ``FD`` after every ``FF FF FD`` (instruction through params, Protocol 2)."""
    if b"\xff\xff\xfd" not in body:
        return bytes(body)
    out = bytearray()
    i, n = 0, len(body)
    while i < n:
        out.append(body[i])
        if i >= 2 and body[i] == 0xFD and body[i - 1] == 0xFF and body[i - 2] == 0xFF:
            out.append(0xFD)
        i += 1
    return bytes(out)


def unstuff(body: bytes | bytearray) -> bytes:
    """Remove the ``FD`` that follows each ``FF FF FD`` (inverse of :func:`stuff`)."""
    if b"\xff\xff\xfd\xfd" not in body:
        return bytes(body)
    out = bytearray()
    i, n = 0, len(body)
    while i < n:
        out.append(body[i])
        if (i >= 2 and body[i] == 0xFD and body[i - 1] == 0xFF and body[i - 2] == 0xFF
                and i + 1 < n and body[i + 1] == 0xFD):
            i += 1
        i += 1
    return bytes(out)


# ---------------------------------------------------------------------------------------
# Encoding
# ---------------------------------------------------------------------------------------

def _check_id(packet_id: int, protocol: int) -> None:
    top = MAX_ID_P2 if protocol == 2 else MAX_ID_P1
    if not (0 <= packet_id <= top or packet_id == BROADCAST_ID):
        raise CodecError(f"packet id {packet_id} outside 0..{top} and not broadcast (254)")


def encode_p2(packet_id: int, code: int, params: bytes | bytearray = b"", *,
              error: int | None = None) -> bytes:
    """A Protocol 2 packet: an instruction (``code``) or, with ``error``, a status packet
    (``code`` must be 0x55). Stuffs, then sets LEN and the CRC."""
    _check_id(packet_id, 2)
    body = bytes([code]) + (bytes([error & 0xFF]) if error is not None else b"") + bytes(params)
    body = stuff(body)
    length = len(body) + 2
    if length + 7 > MAX_PACKET_BYTES * 64:
        raise CodecError(f"packet of {length + 7} bytes is too long")
    head = HEADER2 + bytes([packet_id, length & 0xFF, length >> 8])
    pkt = head + body
    crc = crc16(pkt)
    return pkt + bytes([crc & 0xFF, crc >> 8])


def encode_p1(packet_id: int, code: int, params: bytes | bytearray = b"") -> bytes:
    """A Protocol 1 packet (``code`` is the instruction, or the error byte of a status)."""
    _check_id(packet_id, 1)
    length = len(params) + 2
    if length > 255:
        raise CodecError(f"Protocol 1 packet with {len(params)} params (max 253)")
    body = bytes([packet_id, length, code & 0xFF]) + bytes(params)
    return HEADER1 + body + bytes([checksum1(body)])


def encode_instruction(protocol: int, packet_id: int, instruction: int,
                       params: bytes | bytearray = b"") -> bytes:
    if protocol == 2:
        return encode_p2(packet_id, instruction, params)
    if protocol == 1:
        return encode_p1(packet_id, instruction, params)
    raise CodecError(f"protocol {protocol} is neither 1 nor 2")


def encode_status(protocol: int, packet_id: int, error: int,
                  params: bytes | bytearray = b"") -> bytes:
    if protocol == 2:
        return encode_p2(packet_id, STATUS, params, error=error)
    if protocol == 1:
        return encode_p1(packet_id, error, params)
    raise CodecError(f"protocol {protocol} is neither 1 nor 2")


def encode_fast_reply(entries: Sequence[tuple[int, int, bytes]]) -> bytes:
    """The Fast Sync/Bulk Read reply: one packet from 0xFE, per device ``ERR ID data CRC``.

    Each CRC is the running CRC of every byte from the first FF to that point (earlier
    CRC bytes included); the last one is the packet's CRC. Not stuffed. ``entries``:
    (error, id, data) in the requested order.
    """
    if not entries:
        raise CodecError("a fast read reply needs at least one device")
    length = 1 + sum(len(d) + 4 for _, _, d in entries)
    out = bytearray(HEADER2 + bytes([BROADCAST_ID, length & 0xFF, length >> 8, STATUS]))
    crc = crc16(out)
    for err, dev, data in entries:
        seg = bytes([err & 0xFF, dev]) + bytes(data)
        crc = crc16(seg, crc)
        out += seg
        out += bytes([crc & 0xFF, crc >> 8])
        crc = crc16(out[-2:], crc)
    return bytes(out)


def decode_fast_reply(packet: bytes, lengths: Sequence[int]) -> list[tuple[int, int, bytes]]:
    """Split a fast read reply into (error, id, data) with the given data lengths, checking
    every running CRC."""
    if not packet.startswith(HEADER2) or len(packet) < 11 or packet[4] != BROADCAST_ID:
        raise CodecError("not a fast read reply (header / id 0xFE)")
    length = packet[5] | (packet[6] << 8)
    if len(packet) != length + 7 or packet[7] != STATUS:
        raise CodecError(f"fast reply: LEN {length} but {len(packet)} bytes")
    out = []
    i = 8
    for n in lengths:
        end = i + 2 + n
        if end + 2 > len(packet):
            raise CodecError("fast reply shorter than the requested lengths")
        crc = crc16(packet[:end])
        got = packet[end] | (packet[end + 1] << 8)
        if crc != got:
            raise CodecError(f"fast reply: CRC of device {packet[i + 1]} is {got:#06x}, "
                             f"expected {crc:#06x}")
        out.append((packet[i], packet[i + 1], bytes(packet[i + 2:end])))
        i = end + 2
    if i != len(packet):
        raise CodecError("fast reply longer than the requested lengths")
    return out


# ---------------------------------------------------------------------------------------
# Decoding
# ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Frame:
    """One packet off the wire.

    ``code`` is the instruction (instruction packets, and 0x55 for Protocol 2 status) or the
    error byte (Protocol 1 status). ``error`` is the status error byte (None for
    instructions). ``params`` are unstuffed. ``ok`` is False for a damaged packet whose
    CRC/checksum failed (``params`` then holds the raw, unverified bytes). ``raw`` is the
    packet as it was on the wire.
    """

    protocol: int
    packet_id: int
    code: int
    params: bytes
    raw: bytes
    ok: bool = True
    error: int | None = None

    @property
    def name(self) -> str:
        return INSTRUCTION_NAMES.get(self.code, f"0x{self.code:02x}")


class Decoder:
    """Incremental decoder of one protocol's packets (``status=True``: status packets).

    ``feed(data)`` returns the frames completed by ``data``; bytes before a header are
    dropped (:attr:`garbage_bytes` counts them); ``pending`` is the number of bytes of a
    packet started but not finished (the caller drops it after an inter-byte timeout with
    :meth:`reset`).
    """

    def __init__(self, protocol: int, *, status: bool = False,
                 max_bytes: int = MAX_PACKET_BYTES) -> None:
        if protocol not in (1, 2):
            raise CodecError(f"protocol {protocol} is neither 1 nor 2")
        self.protocol = protocol
        self.status = status
        self.max_bytes = max_bytes
        self.buf = bytearray()
        self.garbage_bytes = 0

    @property
    def pending(self) -> int:
        return len(self.buf)

    def reset(self) -> None:
        self.garbage_bytes += len(self.buf)
        self.buf.clear()

    def feed(self, data: bytes | bytearray) -> list[Frame]:
        self.buf += data
        out: list[Frame] = []
        while True:
            frame = self._next2() if self.protocol == 2 else self._next1()
            if frame is None:
                return out
            out.append(frame)

    def _drop(self, n: int) -> None:
        self.garbage_bytes += n
        del self.buf[:n]

    def _next2(self) -> Frame | None:
        buf = self.buf
        while True:
            k = buf.find(HEADER2)
            if k < 0:
                # keep a possible partial header at the end
                keep = 0
                for j in (3, 2, 1):
                    if len(buf) >= j and HEADER2.startswith(bytes(buf[-j:])):
                        keep = j
                        break
                self._drop(len(buf) - keep)
                return None
            if k:
                self._drop(k)
            if len(buf) < 7:
                return None
            pid = buf[4]
            length = buf[5] | (buf[6] << 8)
            total = length + 7
            if length < 3 or total > self.max_bytes or pid in (0xFD, 0xFF):
                self._drop(1)
                continue
            if len(buf) < total:
                return None
            raw = bytes(buf[:total])
            del buf[:total]
            crc = raw[-2] | (raw[-1] << 8)
            ok = crc16(raw[:-2]) == crc
            code = raw[7]
            # stuffing covers the instruction and the parameters together: an FF FF FD can
            # begin in the instruction byte
            body = unstuff(raw[7:-2])[1:] if ok else raw[8:-2]
            if self.status and code == STATUS and body:
                return Frame(2, pid, code, bytes(body[1:]), raw, ok, error=body[0])
            return Frame(2, pid, code, bytes(body), raw, ok)

    def _next1(self) -> Frame | None:
        buf = self.buf
        while True:
            k = buf.find(HEADER1)
            if k < 0:
                self._drop(len(buf) - (1 if buf[-1:] == b"\xff" else 0))
                return None
            if k:
                self._drop(k)
            if len(buf) < 4:
                return None
            if buf[2] == 0xFF:  # FF FF FF ...: the header starts one byte later
                self._drop(1)
                continue
            pid, length = buf[2], buf[3]
            total = length + 4
            if length < 2:
                self._drop(1)
                continue
            if len(buf) < total:
                return None
            raw = bytes(buf[:total])
            del buf[:total]
            ok = checksum1(raw[2:-1]) == raw[-1]
            code = raw[4]
            params = raw[5:-1]
            if self.status:
                return Frame(1, pid, code, params, raw, ok, error=code)
            return Frame(1, pid, code, params, raw, ok)


def split_packets(protocol: int, data: bytes, *, status: bool = False) -> list[Frame]:
    """All complete packets in ``data`` (a convenience over :class:`Decoder`)."""
    return Decoder(protocol, status=status, max_bytes=1 << 20).feed(data)


def hexdump(data: Iterable[int]) -> str:
    """``FF FF FD 00 ...`` as the e-Manual writes packets."""
    return " ".join(f"{b:02X}" for b in data)


def parse_hex(text: str) -> bytes:
    """Inverse of :func:`hexdump` (accepts ``0x`` prefixes and commas)."""
    parts = text.replace(",", " ").split()
    return bytes(int(p, 16) for p in parts)


__all__ = [
    "ACTION", "BROADCAST_ID", "BULK_READ", "BULK_WRITE", "CLEAR", "ERROR_NAMES", "ERR_ACCESS",
    "ERR_ALERT", "ERR_CRC", "ERR_DATA_LENGTH", "ERR_DATA_LIMIT", "ERR_DATA_RANGE",
    "ERR_INSTRUCTION", "ERR_RESULT_FAIL", "FACTORY_RESET", "FAST_BULK_READ", "FAST_SYNC_READ",
    "HEADER1", "HEADER2", "INSTRUCTION_NAMES", "MAX_ID_P1", "MAX_ID_P2", "MAX_PACKET_BYTES",
    "PING", "READ", "REBOOT", "REG_WRITE", "STATUS", "SYNC_READ", "SYNC_WRITE", "WRITE",
    "Decoder", "Frame", "checksum1", "crc16", "decode_fast_reply", "encode_fast_reply",
    "encode_instruction", "encode_p1", "encode_p2", "encode_status", "hexdump", "parse_hex",
    "split_packets", "stuff", "unstuff",
]
