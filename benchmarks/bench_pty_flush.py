"""The kernel race behind issue 17.10, without the emulator: a client that flushes its output
(tcflush TCIFLUSH, TCOFLUSH) right before each write, as pypot does, against a reader of the
pty master. Prints the writes lost of N for a reader mode (docs/hardware.md, "pypot"):
``select`` (a select loop), ``thread`` (a thread blocked in read), ``spin`` (busy polling),
``pkt`` (a blocked thread in packet mode, TIOCPKT; it also counts the flush statuses)."""

from __future__ import annotations

import argparse
import fcntl
import os
import pty
import select
import struct
import termios
import threading
import time
import tty

TIOCPKT = getattr(termios, "TIOCPKT", 0x5420)


def run(mode: str, n: int) -> str:
    master, slave = pty.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    if mode == "pkt":
        fcntl.ioctl(master, TIOCPKT, struct.pack("i", 1))
    got: set[int] = set()
    flushes = [0]

    def handle(buf: bytearray) -> None:  # b"S" + seq: a write; b"R": answer b"r"
        while buf:
            if buf[0] == ord("S"):
                if len(buf) < 5:
                    return
                got.add(struct.unpack("<I", bytes(buf[1:5]))[0])
                del buf[:5]
            else:
                if buf[0] == ord("R"):
                    os.write(master, b"r")
                del buf[:1]

    def serve() -> None:
        buf = bytearray()
        if mode in ("select", "spin"):
            os.set_blocking(master, False)
        while True:
            if mode == "select" and not select.select([master], [], [], 0.01)[0]:
                continue
            try:
                data = os.read(master, 65536)
            except BlockingIOError:
                continue
            except OSError:
                return
            if mode == "pkt":
                if data[0]:
                    flushes[0] += bool(data[0] & termios.TIOCPKT_FLUSHWRITE)
                    continue
                data = data[1:]
            buf += data
            handle(buf)

    threading.Thread(target=serve, daemon=True).start()
    pid = os.fork()
    if pid == 0:
        fd = os.open(path, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(fd)
        for i in range(n):
            for packet in (b"S" + struct.pack("<I", i), b"R"):
                termios.tcflush(fd, termios.TCIFLUSH)
                termios.tcflush(fd, termios.TCOFLUSH)
                os.write(fd, packet)
            if select.select([fd], [], [], 1.0)[0]:
                os.read(fd, 16)
        time.sleep(0.3)
        os._exit(0)
    os.waitpid(pid, 0)
    time.sleep(0.2)
    extra = f", flush statuses read {flushes[0]} of {2 * n}" if mode == "pkt" else ""
    return f"{mode}: lost {n - len(got)} of {n} writes{extra}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("modes", nargs="*", default=["select", "thread", "spin", "pkt"])
    ap.add_argument("-n", type=int, default=1000)
    args = ap.parse_args()
    for mode in args.modes:
        print(run(mode, args.n), flush=True)


if __name__ == "__main__":
    main()
