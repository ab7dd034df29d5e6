"""The performance telemetry log: append-only, crash-tolerant, and its reader and plot.

A log is a file ``LOG`` of fixed-size binary records after one JSON header line, and a
sidecar ``LOG.events.jsonl`` of events (warnings, policy actions, faults met), one JSON
object per line. The header names the format (``aer-telemetry/1``), the robot, the joints
and servo IDs, the control rate, the plan hash and the numpy dtype of a record, so any
reader can ``np.frombuffer`` the rest; a record cut short by a crash is ignored.

Records are buffered and flushed to the kernel at least every ``flush_s`` (0.1 s), and events
are flushed at once, so a crash of the streamer loses at most the last tenth of a second.

One record per control cycle: ``t_s`` (monotonic, since start), ``plan_t_s`` (the plan's
time code), ``cycle``, ``phase`` (0 soft start, 1 plan, 2 hold, 3 soft stop), ``late_s``
(how late the cycle started against its deadline), ``cpu_s`` (host time of the cycle), and
per joint: ``plan_rad`` (planned angle), ``cmd_rad`` (commanded set point),
``meas_rad`` / ``meas_rad_s`` (measured), ``load``, ``voltage_v``, ``temperature_c``,
``stiffness`` (commanded K, N.m/rad), ``hw_error``, ``clamps`` (bit mask of
:mod:`hardware.mapping`), ``ok`` (telemetry arrived).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any, Final

import numpy as np
from numpy.typing import NDArray

from hardware.errors import HardwareError

FORMAT: Final = "aer-telemetry/1"
PHASES: Final = ("soft_start", "plan", "hold", "soft_stop")
PHASE_SOFT_START, PHASE_PLAN, PHASE_HOLD, PHASE_SOFT_STOP = range(4)


def record_dtype(n: int) -> np.dtype[Any]:
    return np.dtype([
        ("t_s", "<f8"), ("plan_t_s", "<f8"), ("cycle", "<i8"), ("phase", "u1"),
        ("late_s", "<f4"), ("cpu_s", "<f4"),
        ("plan_rad", "<f4", (n,)), ("cmd_rad", "<f4", (n,)), ("meas_rad", "<f4", (n,)),
        ("meas_rad_s", "<f4", (n,)), ("load", "<f4", (n,)), ("voltage_v", "<f4", (n,)),
        ("temperature_c", "<f4", (n,)), ("stiffness", "<f4", (n,)),
        ("hw_error", "u1", (n,)), ("clamps", "u1", (n,)), ("ok", "u1", (n,)),
    ])


class TelemetryWriter:
    """Writes a log (see the module docstring). Use as a context manager."""

    def __init__(self, path: Path, *, robot: str, joints: Sequence[str], ids: Sequence[int],
                 rate_hz: float, plan_hash: str = "", meta: dict[str, Any] | None = None,
                 flush_s: float = 0.1) -> None:
        self.path = Path(path)
        self.n = len(joints)
        self.dtype = record_dtype(self.n)
        header = {"format": FORMAT, "robot": robot, "joints": list(joints), "ids": list(ids),
                  "rate_hz": rate_hz, "plan_hash": plan_hash, "started_unix_s": time.time(),
                  "dtype": [list(d) if len(d) == 2 else [d[0], d[1], list(d[2])]
                            for d in self.dtype.descr], "meta": meta or {}}
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        os.write(self._fd, (json.dumps(header) + "\n").encode())
        self._events: IO[str] = open(self.events_path(self.path), "w", encoding="utf-8")  # noqa: SIM115
        self._buf = bytearray()
        self._last_flush = time.monotonic()
        self.flush_s = flush_s
        self.row = np.zeros(1, dtype=self.dtype)
        self.records = 0

    @staticmethod
    def events_path(path: Path) -> Path:
        return Path(str(path) + ".events.jsonl")

    def write(self, row: NDArray[Any]) -> None:
        """Append one record (a structured array of length 1 of :attr:`dtype`)."""
        self._buf += row.tobytes()
        self.records += 1
        now = time.monotonic()
        if now - self._last_flush >= self.flush_s:
            self.flush()
            self._last_flush = now

    def event(self, kind: str, **data: Any) -> None:
        self._events.write(json.dumps({"kind": kind, "t_unix_s": time.time(), **data},
                                      default=str) + "\n")
        self._events.flush()

    def flush(self) -> None:
        if self._buf:
            os.write(self._fd, bytes(self._buf))
            self._buf.clear()

    def close(self) -> None:
        if self._fd >= 0:
            self.flush()
            os.close(self._fd)
            self._fd = -1
            self._events.close()

    def __enter__(self) -> TelemetryWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class TelemetryLog:
    """A log read back: ``header`` and ``records`` (structured array) and ``events``."""

    path: Path
    header: dict[str, Any]
    records: NDArray[Any]
    events: list[dict[str, Any]]

    @property
    def joints(self) -> list[str]:
        return list(self.header["joints"])

    def column(self, field: str, joint: str | None = None) -> NDArray[Any]:
        data = self.records[field]
        if joint is None:
            return np.asarray(data)
        return np.asarray(data[:, self.joints.index(joint)])

    def tracking_error_rad(self, *, phase: int = PHASE_PLAN, skip_s: float = 0.0
                           ) -> NDArray[np.float64]:
        """Per joint RMS of measured - planned over the plan phase (rad)."""
        r = self.records
        sel = r["phase"] == phase if len(r) else np.zeros(0, dtype=bool)
        if np.any(sel) and skip_s > 0:
            sel &= r["plan_t_s"] >= float(np.min(r["plan_t_s"][sel])) + skip_s
        if not np.any(sel):
            return np.full(len(self.joints), np.nan)
        err = (r["meas_rad"][sel] - r["plan_rad"][sel]).astype(np.float64)
        ok = r["ok"][sel].astype(bool)
        err[~ok] = np.nan
        return np.asarray(np.sqrt(np.nanmean(err ** 2, axis=0)), dtype=np.float64)

    def summary(self) -> dict[str, Any]:
        r = self.records
        out: dict[str, Any] = {"records": len(r), "robot": self.header.get("robot"),
                               "rate_hz": self.header.get("rate_hz"),
                               "events": [e.get("kind") for e in self.events]}
        if len(r):
            plan = r["phase"] == PHASE_PLAN
            out["duration_s"] = float(r["t_s"][-1] - r["t_s"][0])
            out["phases"] = {PHASES[p]: int(np.sum(r["phase"] == p)) for p in range(4)}
            out["late_ms"] = {"mean": float(np.mean(r["late_s"]) * 1e3),
                              "p99": float(np.percentile(r["late_s"], 99) * 1e3),
                              "max": float(np.max(r["late_s"]) * 1e3)}
            out["cpu_ms"] = {"mean": float(np.mean(r["cpu_s"]) * 1e3),
                             "max": float(np.max(r["cpu_s"]) * 1e3)}
            out["missing_telemetry"] = int(np.sum(r["ok"] == 0))
            if np.any(plan):
                rms = self.tracking_error_rad()
                out["tracking_rms_rad"] = {j: float(v) for j, v in zip(self.joints, rms,
                                                                     strict=True)}
                out["worst_joint"] = self.joints[int(np.nanargmax(rms))] if np.any(
                    np.isfinite(rms)) else None
            out["max_temperature_c"] = float(np.nanmax(r["temperature_c"]))
            out["clamped_cycles"] = int(np.sum(np.any(r["clamps"] != 0, axis=1)))
        return out


def read_log(path: Path) -> TelemetryLog:
    """Read a log; a trailing partial record (a crash mid-write) is dropped."""
    path = Path(path)
    raw = path.read_bytes()
    nl = raw.find(b"\n")
    if nl < 0:
        raise HardwareError(f"{path}: no telemetry header")
    header = json.loads(raw[:nl])
    if header.get("format") != FORMAT:
        raise HardwareError(f"{path}: not an {FORMAT} log")
    dtype = record_dtype(len(header["joints"]))
    body = raw[nl + 1:]
    whole = len(body) // dtype.itemsize * dtype.itemsize
    records = np.frombuffer(body[:whole], dtype=dtype)
    events: list[dict[str, Any]] = []
    ep = TelemetryWriter.events_path(path)
    if ep.is_file():
        for line in ep.read_text(encoding="utf-8").splitlines():
            if line.strip():
                try:
                    events.append(json.loads(line))
                except json.JSONDecodeError:
                    break  # a line cut by a crash
    return TelemetryLog(path, header, records, events)


def plot_log(log: TelemetryLog, out: Path, joints: Sequence[str] | None = None) -> Path:
    """Planned vs commanded vs measured angle per joint (and temperature), to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(joints) if joints else _most_active(log, 6)
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(10, 2.2 * (len(names) + 1)),
                             sharex=True, squeeze=False)
    r = log.records
    t = r["t_s"] - (r["t_s"][0] if len(r) else 0.0)
    for ax, name in zip(axes[:, 0], names, strict=False):
        j = log.joints.index(name)
        ax.plot(t, r["plan_rad"][:, j], label="planned", lw=1.5)
        ax.plot(t, r["cmd_rad"][:, j], label="commanded set point", lw=1, ls="--")
        ax.plot(t, r["meas_rad"][:, j], label="measured", lw=1)
        ax.set_ylabel(f"{name}\n(rad)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right", fontsize=8)
    ax = axes[-1, 0]
    ax.plot(t, np.nanmax(r["temperature_c"], axis=1) if len(r) else t, label="max temperature")
    ax.set_ylabel("degC")
    ax.set_xlabel("time (s)")
    ax.grid(alpha=0.3)
    fig.suptitle(f"{log.header.get('robot')}: {log.path.name}")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def _most_active(log: TelemetryLog, k: int) -> list[str]:
    r = log.records
    if not len(r):
        return log.joints[:k]
    span = np.ptp(r["plan_rad"], axis=0)
    order = np.argsort(-span)[:k]
    return [log.joints[i] for i in order]


__all__ = [
    "FORMAT", "PHASES", "PHASE_HOLD", "PHASE_PLAN", "PHASE_SOFT_START", "PHASE_SOFT_STOP",
    "TelemetryLog", "TelemetryWriter", "plot_log", "read_log", "record_dtype",
]
