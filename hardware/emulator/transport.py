"""The emulated bus on a pseudo-terminal (issue 6): the pty the unmodified SDK opens like a
serial port, the serving loop with its pacing and real-time plant, and the lifecycle.
The master is in packet mode (TIOCPKT): a host's output flush, which on a pty can discard a
packet the kernel has not handed over yet, is counted (issue 17.10). :class:`Emulator` is
the whole bus; docs/hardware.md, "The emulated bus", describes it."""

from __future__ import annotations

import contextlib
import fcntl
import gc
import os
import pty
import select
import socket
import struct
import termios
import threading
import time
import tty
from pathlib import Path
from typing import Any, Final

from aer_robot.errors import InputError, SourceLocation
from aer_robot.hardware.emulator.control import ControlledBus

#: termios speed constants -> bits per second
_TERMIOS_BAUD: Final = {getattr(termios, f"B{b}"): b for b in (
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000,
    1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000) if hasattr(termios, f"B{b}")}
WATCHDOG_CHECK_S: Final = 0.002
PACED_SPIN_S: Final = 1.5e-3  # poll instead of sleeping this close to a paced reply
#: packet mode of a pty master (linux/asm-generic/ioctls.h) and its status bits
TIOCPKT: Final = getattr(termios, "TIOCPKT", 0x5420)
TIOCPKT_FLUSHWRITE: Final = getattr(termios, "TIOCPKT_FLUSHWRITE", 0x02)


class Emulator(ControlledBus):
    """The emulated bus: servos, plant and faults (:class:`~.core.BusCore` has the
    arguments) served on a pseudo-terminal."""

    # ----- the pty and the serving loop ----------------------------------------------
    def open(self, link: Path | None = None, control: Path | None = None) -> str:
        """Create the pseudo-terminal; returns the slave path the host opens."""
        if self._master >= 0:
            return self.port
        link = None if link is None else Path(link)
        control = None if control is None else Path(control)
        # check the paths before creating anything (and never replace a file that is not
        # ours: only an old symlink or socket is removed)
        if link is not None and control is not None and \
                os.path.abspath(link) == os.path.abspath(control):
            raise InputError(SourceLocation("--control"), f"{str(control)!r}, the same path "
                             "as --link", "a path of its own")
        for path, option, kind in ((link, "--link", "a symlink"),
                                   (control, "--control", "a socket")):
            if path is None:
                continue
            if not path.parent.is_dir():
                raise InputError(SourceLocation(option), f"{str(path)!r}, whose folder "
                                 f"{str(path.parent)!r} does not exist",
                                 "a path in an existing folder")
            if path.exists() or path.is_symlink():
                ok = path.is_symlink() if option == "--link" else path.is_socket()
                if not ok:
                    raise InputError(SourceLocation(option), f"{str(path)!r}, an existing "
                                     f"file that is not {kind}",
                                     "a new path (or an old link/socket to replace)")
        self._master, self._slave = pty.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        # packet mode: each read is a status byte (the host flushed) or 0 and data
        fcntl.ioctl(self._master, TIOCPKT, struct.pack("i", 1))
        self._rx_since_flush = True
        self.port = os.ttyname(self._slave)
        option = "--link"
        try:
            if link is not None:
                with contextlib.suppress(FileNotFoundError):
                    link.unlink()
                link.symlink_to(self.port)
                self.link = link
            option = "--control"
            if control is not None:
                self._open_control(control)
        except OSError as exc:  # e.g. a folder we may not write to
            where = link if option == "--link" else control
            for fd in (self._master, self._slave):
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._master = self._slave = -1
            if self.link is not None:
                with contextlib.suppress(FileNotFoundError):
                    self.link.unlink()
                self.link = None
            raise InputError(SourceLocation(option), f"{str(where)!r} ({exc.strerror or exc})",
                             "a path this process can create") from None
        return self.port

    def _open_control(self, path: Path) -> None:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.bind(str(path))
        except OSError:
            sock.close()
            raise
        sock.listen(4)
        sock.setblocking(False)
        self._ctl = sock
        self.control_path = path

    def _read_host_baud(self) -> None:
        with contextlib.suppress(termios.error):
            attrs = termios.tcgetattr(self._master)
            self.host_baud = _TERMIOS_BAUD.get(attrs[5], self.host_baud)

    def serve(self, stop: threading.Event | None = None) -> None:
        """Run the bus until ``stop`` is set (or :meth:`stop` is called)."""
        if self._master < 0:
            self.open()
        stop = stop or self._stop
        # what exists now (models, tables) is permanent: the cyclic collector then only
        # walks the few objects a cycle creates, instead of pausing the bus for the heap
        gc.freeze()
        self._t0 = time.monotonic()
        wall0 = self._t0
        sim0 = self.bank.time_s
        last_wd = 0.0
        while not stop.is_set():
            now = time.monotonic()
            self._flush_outbox(now)
            if self.realtime:
                self._advance_realtime(now - wall0 + sim0)
            if now - last_wd >= WATCHDOG_CHECK_S:
                # bytes waiting in the pty arrived while this process was not running:
                # take them first, so a descheduled emulator does not trip watchdogs
                if select.select([self._master], [], [], 0)[0]:
                    self._read_master()
                self.check_watchdogs(self.watchdog_now(time.monotonic()))
                last_wd = now
            timeout = 0.01
            if self.outbox:
                timeout = max(0.0, min(r for r, _ in self.outbox) - now)
            if self.realtime:
                timeout = min(timeout, self.plant.dt_s)
            fds: list[Any] = [self._master]
            if self._ctl is not None:
                fds.append(self._ctl)
                fds += [c for c, _ in self._ctl_clients]
            if self.pace_baud and ((self.outbox and timeout < PACED_SPIN_S)
                                   or now - self._last_tx_s < PACED_SPIN_S):
                # spin for sub-select precision when a paced reply is due (a select
                # timeout wakes 50-150 us late, a tenth of a 4 Mbps cycle), and just
                # after a reply, when the host's next packet is about to come
                ready = select.select(fds, [], [], 0)[0]
                if not ready:
                    continue
            else:
                if self.pace_baud and self.outbox:
                    timeout -= 0.5 * PACED_SPIN_S  # wake early, then spin to the release
                ready = select.select(fds, [], [], max(timeout, 0.0))[0]
            for r in ready:
                if r == self._master:
                    self._read_master()
                elif r is self._ctl:
                    self._accept_control()
                else:
                    self._serve_control(r)
            if (self.decoders and any(d.pending for d in self.decoders.values())
                    and time.monotonic() - self._last_rx_s > self.interbyte_timeout_s):
                for d in self.decoders.values():
                    d.reset()

    def _read_master(self) -> None:
        try:
            data = os.read(self._master, 65536)
        except BlockingIOError:
            return
        except OSError:
            time.sleep(0.001)  # no slave open yet (EIO): wait for the host
            return
        if not data:
            return
        if data[0] != 0:  # a status byte of packet mode, no data
            if data[0] & TIOCPKT_FLUSHWRITE:
                self._host_flushed()
            return
        data = data[1:]
        if not data:
            return
        self._rx_since_flush = True
        now = time.monotonic()
        self._last_rx_s = now
        self._read_host_baud()
        self.handle_bytes(data, now)
        self._flush_outbox(time.monotonic())

    def _host_flushed(self) -> None:
        """The host flushed its output (``tcflush`` TCOFLUSH). On a pty that discards the
        bytes the kernel has not yet moved to this side (docs/hardware.md, "pypot"); a
        flush read with no byte read since the previous one is most likely such a packet
        (or a host flushing twice with nothing written between). An estimate, not a
        count: two flushes between two of our reads show as one (a loss uncounted), and
        a packet we read only after the next flush's status counts as lost."""
        st = self.stats
        st.host_output_flushes += 1
        if not self._rx_since_flush:
            st.flushes_after_silence += 1
        self._rx_since_flush = False

    def _flush_outbox(self, now: float) -> None:
        if not self.outbox:
            return
        with self._lock:
            due = [p for p in self.outbox if p[0] <= now]
            if not due:
                return
            self.outbox = [p for p in self.outbox if p[0] > now]
        if self.pace_baud:
            st = self.stats
            for release, _ in due:
                late = now - release
                if late > 1e-4:
                    st.late_replies += 1
                st.reply_lateness_s += late
                st.max_reply_lateness_s = max(st.max_reply_lateness_s, late)
        data = b"".join(pkt for _, pkt in sorted(due, key=lambda x: x[0]))
        with contextlib.suppress(OSError):
            os.write(self._master, data)
        self._last_tx_s = time.monotonic()

    def _advance_realtime(self, target_s: float) -> None:
        dt = self.plant.dt_s
        behind = target_s - self.bank.time_s
        if behind > 0.25:  # fell far behind (e.g. suspended): skip, do not burst
            self.bank.time_s = target_s - dt
            self.stats.realtime_overruns += 1
        steps = 0
        with self._lock:
            while self.bank.time_s + dt <= target_s + 1e-12 and steps < 50:
                self._step_once(dt)
                steps += 1

    # ----- lifecycle -----------------------------------------------------------------
    def start(self, link: Path | None = None, control: Path | None = None) -> str:
        """Open the pty and serve in a daemon thread; returns the port path."""
        port = self.open(link, control)
        self._stop.clear()
        self._thread = threading.Thread(target=self.serve, name="dxl-emulator", daemon=True)
        self._thread.start()
        return port

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def close(self) -> None:
        self.stop()
        self.save_state()
        for fd in (self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = -1
        if self.link is not None:
            with contextlib.suppress(FileNotFoundError):
                self.link.unlink()
        if self._ctl is not None:
            self._ctl.close()
            for c, _ in self._ctl_clients:
                c.close()
            if self.control_path is not None:
                with contextlib.suppress(FileNotFoundError):
                    self.control_path.unlink()

    def __enter__(self) -> Emulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


__all__ = ["PACED_SPIN_S", "WATCHDOG_CHECK_S", "Emulator"]
