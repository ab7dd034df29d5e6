"""The USB-serial latency timer check: an FTDI adapter holds every reply up to 16 ms by default.

:func:`check_latency_timer` reads the timer of a port from sysfs; :class:`LatencyReport`
says whether it is low enough (1 ms) for streaming and how to set it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class LatencyReport:
    """The USB-serial latency timer of a port (FTDI adapters; 16 ms by default)."""

    port: str
    device: str
    sysfs_path: Path | None
    latency_ms: int | None

    @property
    def ok(self) -> bool:
        return self.latency_ms is None or self.latency_ms <= 1

    def advice(self) -> str:
        if self.sysfs_path is None:
            return (f"{self.port}: no USB latency timer (not a USB-serial FTDI device, e.g. a "
                    "pseudo-terminal or ttyACM): nothing to set")
        if self.ok:
            return f"{self.port}: latency timer {self.latency_ms} ms (ok)"
        return (f"{self.port}: latency timer is {self.latency_ms} ms; every read waits up to "
                f"that long. Set it to 1 ms:\n  echo 1 | sudo tee {self.sysfs_path}\n"
                "or permanently with a udev rule (/etc/udev/rules.d/99-dynamixel.rules):\n"
                '  ACTION=="add", SUBSYSTEM=="usb-serial", DRIVER=="ftdi_sio", '
                'ATTR{latency_timer}="1"')


def check_latency_timer(port: str, sysfs_root: Path = Path("/sys/bus/usb-serial/devices")
                        ) -> LatencyReport:
    """Read ``/sys/bus/usb-serial/devices/<ttyUSBn>/latency_timer`` for ``port`` (symlinks
    resolved)."""
    device = os.path.basename(os.path.realpath(port))
    path = sysfs_root / device / "latency_timer"
    if not path.is_file():
        return LatencyReport(port, device, None, None)
    try:
        value = int(path.read_text().strip())
    except (OSError, ValueError):
        return LatencyReport(port, device, path, None)
    return LatencyReport(port, device, path, value)


__all__ = ["LatencyReport", "check_latency_timer"]
