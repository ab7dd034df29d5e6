"""What the emulated bus reports about itself: its counters (:class:`Stats`) and a packet
log (:class:`PacketLog`)."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import IO, Any

from aer_robot.hardware.dynamixel import protocol as P


@dataclass
class Stats:
    packets_in: int = 0
    packets_out: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    damaged_in: int = 0
    dropped_replies: int = 0
    collisions: int = 0  # replies of servos sharing an ID and a baud rate
    corrupted_replies: int = 0
    delayed_replies: int = 0
    watchdog_trips: int = 0
    plant_steps: int = 0
    realtime_overruns: int = 0
    # paced replies written after their wire-schedule time (the emulator's own lateness)
    late_replies: int = 0
    reply_lateness_s: float = 0.0
    max_reply_lateness_s: float = 0.0
    busy_s: float = 0.0  # CPU time (its thread's) spent handling packets
    # the host's output flushes (tcflush TCOFLUSH), and those with no byte received since
    # the previous one: each most likely a packet the flush discarded in the kernel's pty
    # buffer before it reached the emulator (an estimate; docs/hardware.md, "pypot")
    host_output_flushes: int = 0
    flushes_after_silence: int = 0
    by_instruction: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return dict(self.__dict__)


class PacketLog:
    """One line per packet: ``t_s dir protocol id instruction bytes hex`` (dir ``>`` to the
    servos, ``<`` from them). Keeps the last ``keep`` packets in memory too, formatted only
    when asked for (:meth:`lines`)."""

    def __init__(self, stream: IO[str] | None = None, keep: int = 200) -> None:
        self.stream = stream
        self._recent: deque[tuple[float, str, int, bytes]] = deque(maxlen=keep)

    @staticmethod
    def format(t_s: float, direction: str, protocol: int, data: bytes) -> str:
        pid = data[4] if protocol == 2 and len(data) > 4 else (data[2] if len(data) > 2 else -1)
        code = data[7] if protocol == 2 and len(data) > 7 else (data[4] if len(data) > 4 else -1)
        name = P.INSTRUCTION_NAMES.get(code, f"0x{code:02x}") if direction == ">" else (
            "status" if protocol == 1 else P.INSTRUCTION_NAMES.get(code, "status"))
        return f"{t_s:10.6f} {direction} P{protocol} id={pid:3d} {name:<15} {len(data):4d} " \
               f"{P.hexdump(data[:48])}{' ...' if len(data) > 48 else ''}"

    def write(self, t_s: float, direction: str, protocol: int, data: bytes) -> None:
        self._recent.append((t_s, direction, protocol, data))
        if self.stream is not None:
            self.stream.write(self.format(t_s, direction, protocol, data) + "\n")
            self.stream.flush()

    def lines(self) -> list[str]:
        """The last packets, formatted."""
        return [self.format(*p) for p in list(self._recent)]


__all__ = ["PacketLog", "Stats"]
