"""The guardian: torque off when the host process dies (issue 17.4; thesis 7.5's control
step must end with the body at rest, whatever ends the host).

Protocol 1 servos and the XL-320 have no bus watchdog. :class:`Guardian`, a child process
beside a streaming command, opens the same port (reading nothing) and waits on a pipe from
its parent; when the kernel closes the pipe (the parent died, however) it broadcasts Torque
Enable = 0 three times, 60 ms apart. A parent that ends normally says ``release`` first; the
guardian ignores the terminal's signals. ``python -m aer_robot.hardware.guardian PORT
--protocol 1`` is the child. docs/hardware.md, "hardware/guardian.py".
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from typing import IO, Final, TextIO

from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.control_table import Reg, ServoModel
from aer_robot.hardware.errors import HardwareError

#: Torque Enable: address 24 on Protocol 1 tables, 64 on Protocol 2 (X series)
TORQUE_ENABLE_ADDRESS: Final = {1: 24, 2: 64}
REPEATS: Final = 3
REPEAT_GAP_S: Final = 0.06


def torque_off_broadcast(protocol: int) -> bytes:
    """The broadcast write Torque Enable = 0 (no servo replies to a broadcast write)."""
    return P.encode_instruction(protocol, P.BROADCAST_ID, P.WRITE,
                                bytes([TORQUE_ENABLE_ADDRESS[protocol], 0])
                                if protocol == 1 else
                                TORQUE_ENABLE_ADDRESS[protocol].to_bytes(2, "little") + b"\0")


def off_table_ids(protocol: int, servos: Iterable[tuple[int, ServoModel]]) -> tuple[int, ...]:
    """The IDs whose Torque Enable is not where the broadcast writes it: on Protocol 2 the
    XL-320 (Torque Enable at 24, its table ends at 52), written to one by one."""
    return tuple(sid for sid, m in servos
                 if m[Reg.TORQUE_ENABLE].address != TORQUE_ENABLE_ADDRESS[protocol])


def torque_off_packets(protocol: int, ids: Sequence[int] = ()) -> list[bytes]:
    """The broadcast, then a Torque Enable = 0 write at 24 to each of ``ids`` (Protocol 2:
    the XL-320s, whose replies nobody reads)."""
    out = [torque_off_broadcast(protocol)]
    for sid in ids:
        out.append(P.encode_instruction(protocol, sid, P.WRITE,
                                        (24).to_bytes(2, "little") + b"\0"))
    return out


class Guardian:
    """The parent's handle on a running guardian (see the module docstring)."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc

    @classmethod
    def start(cls, port: str, *, protocol: int, timeout_s: float = 30.0,
              ids: Sequence[int] = ()) -> Guardian:
        extra = ["--ids", ",".join(str(i) for i in ids)] if ids else []
        proc = subprocess.Popen([sys.executable, "-m", "aer_robot.hardware.guardian", port,
                                 "--protocol", str(protocol), *extra],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert proc.stdout is not None
        line = proc.stdout.readline()  # "ready" once it holds the port
        if not line.startswith("ready"):
            proc.kill()
            proc.wait(timeout_s)
            raise HardwareError(f"the torque-off guardian did not start on {port}: "
                                f"{line.strip() or 'no answer'}")
        return cls(proc)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def release(self) -> None:
        """A normal end: the guardian exits without writing anything."""
        stdin: IO[str] | None = self.proc.stdin
        with contextlib.suppress(OSError, ValueError):
            if stdin is not None:
                stdin.write("release\n")
                stdin.close()
        try:
            self.proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


@contextlib.contextmanager
def guarded(port: str, *, protocol: int, needed: bool = True,
            ids: Sequence[int] = ()) -> Iterator[Guardian | None]:
    """A guardian for the block (None when not ``needed``), released at its end: only a
    parent that dies inside the block (``kill -9``) leaves the guardian to act. ``ids``:
    :func:`off_table_ids`, also written to one by one."""
    if not needed:
        yield None
        return
    g = Guardian.start(port, protocol=protocol, ids=ids)
    try:
        yield g
    finally:
        g.release()


def watch(port: str, protocol: int, stdin: TextIO, ids: Sequence[int] = ()) -> int:
    """The child: hold the port, wait for the parent's pipe to close, act unless
    released."""
    for s in (signal.SIGINT, signal.SIGHUP, signal.SIGQUIT, signal.SIGTERM, signal.SIGTSTP):
        signal.signal(s, signal.SIG_IGN)
    fd = os.open(port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    print("ready", flush=True)
    released = False
    for line in stdin:
        if line.strip() == "release":
            released = True
    if released:
        os.close(fd)
        return 0
    packets = torque_off_packets(protocol, ids)
    for k in range(REPEATS):
        if k:
            time.sleep(REPEAT_GAP_S)
        for packet in packets:
            with contextlib.suppress(OSError):
                os.write(fd, packet)
    with contextlib.suppress(OSError):
        os.close(fd)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m aer_robot.hardware.guardian")
    ap.add_argument("port")
    ap.add_argument("--protocol", type=int, choices=(1, 2), default=1)
    ap.add_argument("--ids", default="", help="IDs also written to at 24 (Protocol 2 XL-320)")
    args = ap.parse_args(argv)
    ids = tuple(int(x) for x in args.ids.split(",") if x.strip())
    return watch(args.port, args.protocol, sys.stdin, ids)


if __name__ == "__main__":
    sys.exit(main())
