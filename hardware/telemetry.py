"""The performance telemetry log: append-only, crash-tolerant, and its reader and plot.

A log is one JSON header line (format ``aer-telemetry/1``, robot, joints, rate, plan hash,
the record dtype) then fixed-size binary records, one per control cycle, and a sidecar
``LOG.events.jsonl``; records are flushed at least every ``flush_s`` and events at once, so a
crash loses at most a tenth of a second, and a record cut short is ignored.
:func:`compare_with_rehearsal` and :func:`compare_servo_rehearsal` set a log against a
rehearsal on the plan's time code; :func:`export_log` writes MCAP or CSV. The record's fields:
docs/hardware.md, "Telemetry log" and "hardware/telemetry.py".
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.hardware.errors import HardwareError

if TYPE_CHECKING:
    from aer_robot.brep import BRep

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
            out["clamps"] = clamp_breakdown(r["clamps"], self.joints)
        return out


def clamp_breakdown(clamps: NDArray[np.uint8], joints: Sequence[str]
                    ) -> dict[str, dict[str, int]]:
    """Cycles clamped per joint and reason (``aer_robot.hardware.mapping.CLAMP_NAMES``): ``{joint:
    {reason: cycles}}``, joints never clamped left out."""
    from aer_robot.hardware.mapping import CLAMP_NAMES

    out: dict[str, dict[str, int]] = {}
    for j, name in enumerate(joints):
        col = clamps[:, j]
        counts = {reason: int(np.sum((col & bit) != 0)) for bit, reason in CLAMP_NAMES.items()}
        counts = {k: v for k, v in counts.items() if v}
        if counts:
            out[name] = counts
    return out


def clamp_lines(summary: dict[str, Any], *, top: int = 8) -> list[str]:
    """The clamp summary as text: clamped cycles of all, then per joint and reason (the
    ``top`` joints most clamped; the rest counted)."""
    n, total = summary.get("clamped_cycles", 0), summary.get("records", 0)
    by_joint: dict[str, dict[str, int]] = summary.get("clamps", {})
    if not n:
        return [f"clamped cycles 0 of {total}"]
    lines = [f"clamped cycles {n} of {total} (a register held at its range; per joint and "
             "reason, cycles):"]
    ranked = sorted(by_joint.items(), key=lambda kv: (-max(kv[1].values()), kv[0]))
    for joint, reasons in ranked[:top]:
        lines.append(f"  {joint}: " + ", ".join(f"{r} {c}" for r, c in sorted(
            reasons.items(), key=lambda rc: -rc[1])))
    if len(ranked) > top:
        lines.append(f"  ... and {len(ranked) - top} more joints (--json lists all)")
    return lines


def read_log(path: Path) -> TelemetryLog:
    """Read a log; a trailing partial record (a crash mid-write) is dropped."""
    from aer_robot.errors import InputError, SourceLocation

    path = Path(path)
    where = SourceLocation(str(path))
    expected = f"an {FORMAT} log written by 'aer perform --telemetry'"
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(where, f"unreadable log ({exc.strerror})", expected) from None
    nl = raw.find(b"\n")
    if nl < 0:
        raise InputError(where, "no telemetry header line", expected)
    try:
        header = json.loads(raw[:nl])
    except (json.JSONDecodeError, UnicodeDecodeError):
        header = None
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise InputError(SourceLocation(str(path), 1), "a first line that is not an "
                         f"{FORMAT} header", expected)
    joints = header.get("joints")
    if not isinstance(joints, list) or not joints or len(joints) > 254 or not all(
            isinstance(j, str) for j in joints):
        raise InputError(SourceLocation(str(path), 1), f"joints = {str(joints)[:60]}",
                         "a header with the list of joint names")
    dtype = record_dtype(len(header["joints"]))
    body = raw[nl + 1:]
    whole = len(body) // dtype.itemsize * dtype.itemsize
    records = np.frombuffer(body[:whole], dtype=dtype)
    events: list[dict[str, Any]] = []
    ep = TelemetryWriter.events_path(path)
    if ep.is_file():
        for line in ep.read_text(encoding="utf-8", errors="replace").splitlines():
            if line.strip():
                try:
                    events.append(json.loads(line))
                except json.JSONDecodeError:
                    break  # a line cut by a crash
                if not isinstance(events[-1], dict):
                    raise InputError(SourceLocation(str(ep)), "an event that is not a JSON "
                                     "object", "one JSON object per line")
    return TelemetryLog(path, header, records, events)


@dataclass(frozen=True)
class Agreement:
    """Measured angles of a log against a rehearsal's, per joint, over the plan phase:
    ``rms_rad`` and ``max_rad`` of log - rehearsal (rad), on ``cycles`` plan cycles aligned
    on the plan's time code; ``tracking_rms_rad`` (log) and ``rehearsal_tracking_rms_rad``
    against the planned angles over the same cycles."""

    joints: tuple[str, ...]
    rms_rad: NDArray[np.float64]
    max_rad: NDArray[np.float64]
    tracking_rms_rad: NDArray[np.float64]
    rehearsal_tracking_rms_rad: NDArray[np.float64]
    cycles: int

    @property
    def worst(self) -> tuple[str, float]:
        """The joint of the largest RMS difference and that difference (rad)."""
        j = int(np.nanargmax(self.rms_rad))
        return self.joints[j], float(self.rms_rad[j])

    def to_json(self) -> dict[str, Any]:
        name, worst = self.worst
        return {"cycles": self.cycles, "worst_joint": name, "worst_rms_rad": worst,
                "median_rms_rad": float(np.nanmedian(self.rms_rad)),
                "rms_rad": dict(zip(self.joints, self.rms_rad.tolist(), strict=True)),
                "max_rad": dict(zip(self.joints, self.max_rad.tolist(), strict=True)),
                "tracking_rms_rad": dict(zip(self.joints, self.tracking_rms_rad.tolist(),
                                             strict=True)),
                "rehearsal_tracking_rms_rad": dict(zip(
                    self.joints, self.rehearsal_tracking_rms_rad.tolist(), strict=True))}

    def summary(self, k: int = 5) -> str:
        order = np.argsort(-np.nan_to_num(self.rms_rad))[:k]
        return (f"measured vs servo rehearsal over {self.cycles} plan cycles: RMS difference "
                f"(rad) " + ", ".join(f"{self.joints[j]} {self.rms_rad[j]:.4f}"
                                     for j in order)
                + f"; median {float(np.nanmedian(self.rms_rad)):.4f}")


def compare_with_rehearsal(log: TelemetryLog, q_rad: NDArray[Any], *, joints: Sequence[str],
                           rate_hz: float, q_plan_rad: NDArray[Any] | None = None,
                           skip_s: float = 0.0) -> Agreement:
    """Measured angles of ``log`` against a rehearsal's ``q_rad`` ((n_t, n_joints), row k at
    plan time k / ``rate_hz``, e.g. :class:`aer_robot.hardware.rehearse_servo.ServoRehearsal`), per
    joint of ``joints`` (matched by name), over the plan phase: each record is aligned on its
    plan time code (so seeks, holds and skipped cycles line up), cycles without telemetry
    are left out, and so are the first ``skip_s`` of plan time. ``q_plan_rad`` (the
    rehearsal's planned angles) adds the rehearsal's tracking RMS over the same cycles."""
    r = log.records
    names = list(joints)
    missing = [n for n in names if n not in log.joints]
    if missing:
        raise HardwareError(f"{log.path}: the log has no joints {missing}")
    cols = np.array([log.joints.index(n) for n in names], dtype=np.intp)
    q = np.asarray(q_rad, dtype=np.float64)
    sel = r["phase"] == PHASE_PLAN if len(r) else np.zeros(0, dtype=bool)
    k = np.rint(np.asarray(r["plan_t_s"], dtype=np.float64) * rate_hz)
    sel &= np.isfinite(k) & (k >= round(skip_s * rate_hz)) & (k < q.shape[0])
    if not np.any(sel):
        raise HardwareError(f"{log.path}: no plan cycles to compare")
    k = k[sel].astype(np.intp)
    meas = r["meas_rad"][sel][:, cols].astype(np.float64)
    ok = r["ok"][sel][:, cols].astype(bool)
    diff = np.where(ok, meas - q[k], np.nan)
    err = np.where(ok, meas - r["plan_rad"][sel][:, cols].astype(np.float64), np.nan)
    plan = None if q_plan_rad is None else np.asarray(q_plan_rad, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        reh = (np.full(len(names), np.nan) if plan is None
               else np.sqrt(np.mean((q[k] - plan[k]) ** 2, axis=0)))
        return Agreement(joints=tuple(names),
                         rms_rad=np.sqrt(np.nanmean(diff ** 2, axis=0)),
                         max_rad=np.nanmax(np.abs(diff), axis=0),
                         tracking_rms_rad=np.sqrt(np.nanmean(err ** 2, axis=0)),
                         rehearsal_tracking_rms_rad=np.asarray(reh, dtype=np.float64),
                         cycles=int(k.size))


def compare_servo_rehearsal(log: TelemetryLog, brep: BRep, robot: str | Path | None = None,
                            *, calibration: Path | None = None, skip_s: float = 0.0
                            ) -> Agreement:
    """Rehearse ``brep`` in servo mode (:func:`aer_robot.hardware.rehearse_servo.rehearse_servo`,
    at the
    log's control rate, on ``robot``: default the log's) and compare the log with it
    (:func:`compare_with_rehearsal`). The plan must be the log's (its hash is checked when
    the log has one); ``calibration``: the one the performance used."""
    from aer_robot.hardware.rehearse_servo import rehearse_servo

    logged = str(log.header.get("plan_hash") or "")
    if logged and logged != brep.plan_hash():
        raise HardwareError(f"{log.path}: the log is of plan {logged[:12]}, not "
                            f"{brep.plan_hash()[:12]}")
    rate = float(log.header["rate_hz"])
    reh = rehearse_servo(brep, robot if robot is not None else str(log.header["robot"]),
                         rate_hz=rate, calibration=calibration)
    return compare_with_rehearsal(log, reh.q_rad, joints=reh.dof_names, rate_hz=rate,
                                  q_plan_rad=reh.q_plan_rad, skip_s=skip_s)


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


#: per-joint fields of a record as they are exported (field -> description with unit)
JOINT_FIELDS: Final = {
    "plan_rad": "planned angle (rad)", "cmd_rad": "commanded set point (rad)",
    "meas_rad": "measured angle (rad)", "meas_rad_s": "measured speed (rad/s)",
    "load": "load: current (A) or load fraction, as the servo reports it",
    "voltage_v": "input voltage (V)", "temperature_c": "temperature (degC)",
    "stiffness": "commanded stiffness K (N.m/rad)", "hw_error": "hardware error status bits",
    "clamps": "clamp bit mask (aer_robot.hardware.mapping)",
    "ok": "1 if telemetry arrived this cycle",
}
#: per-cycle fields as exported
CYCLE_FIELDS: Final = {
    "plan_t_s": "the plan's time code (s)", "cycle": "control cycle number",
    "phase": "0 soft start, 1 plan, 2 hold, 3 soft stop", "late_s": "start past its "
    "deadline (s)", "cpu_s": "host time of the cycle (s)",
}


def export_log(log: TelemetryLog, path: Path | str) -> Path:
    """Write ``log`` as MCAP (``.mcap``) or CSV (``.csv``), chosen by the file's suffix
    (docs/hardware.md, "Export"). MCAP: channel ``/cycle`` (the per-cycle fields), one
    channel ``/joints/<joint>`` per joint (:data:`JOINT_FIELDS`) and ``/events``, JSON with
    JSON schemas, log time the record's ``t_s`` (the performance's monotonic clock, ns);
    NaN is written as null. CSV: one row per record, ``t_s``, the cycle fields, then
    ``<joint>.<field>`` for every joint and field."""
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix == ".mcap":
        return _export_mcap(log, out)
    if suffix == ".csv":
        return _export_csv(log, out)
    from aer_robot.errors import InputError, SourceLocation

    raise InputError(SourceLocation("--export"), f"{str(out)!r}",
                     "a file name ending in .mcap or .csv")


def _cycle_message(r: NDArray[Any], i: int) -> dict[str, Any]:
    return {"plan_t_s": _num(r["plan_t_s"][i]), "cycle": int(r["cycle"][i]),
            "phase": int(r["phase"][i]), "late_s": _num(r["late_s"][i]),
            "cpu_s": _num(r["cpu_s"][i])}


def _num(x: Any) -> float | None:
    from aer_robot.export import json_number

    return json_number(float(x))


def _export_mcap(log: TelemetryLog, out: Path) -> Path:
    from aer_robot.export import Channel, number_schema, seconds_to_ns, write_mcap

    r = log.records
    t_ns = [seconds_to_ns(t) for t in r["t_s"]]
    as_float = {f: r[f].astype(np.float64) for f in JOINT_FIELDS}
    channels = [Channel("/cycle", "aer.telemetry.Cycle",
                        number_schema("one control cycle", CYCLE_FIELDS),
                        ((t_ns[i], _cycle_message(r, i)) for i in range(len(r))))]
    for j, name in enumerate(log.joints):
        channels.append(Channel(
            f"/joints/{name}", "aer.telemetry.Joint",
            number_schema(f"joint {name} in one control cycle", JOINT_FIELDS),
            _joint_messages(t_ns, as_float, j)))
    started = float(log.header.get("started_unix_s") or 0.0)
    # events carry wall-clock stamps: placed on the log's clock by the header's start time
    events = [(seconds_to_ns(float(e.get("t_unix_s", started)) - started), e)
              for e in log.events]
    events.sort(key=lambda te: te[0])
    channels.append(Channel("/events", "aer.telemetry.Event",
                            {"title": "a streamer event (warning, policy action, fault)",
                             "type": "object", "properties": {"kind": {"type": "string"}},
                             "required": ["kind"]},
                            ((t, json.loads(json.dumps(e, default=str)))
                             for t, e in events)))
    meta = {"aer-telemetry": {k: json.dumps(log.header.get(k)) for k in
                              ("format", "robot", "joints", "ids", "rate_hz", "plan_hash",
                               "started_unix_s", "meta")}}
    return write_mcap(out, channels, profile="", metadata=meta)


def _joint_messages(t_ns: list[int], columns: dict[str, NDArray[np.float64]], j: int
                    ) -> Iterator[tuple[int, dict[str, float | None]]]:
    for i, t in enumerate(t_ns):
        yield t, {f: _num(columns[f][i, j]) for f in JOINT_FIELDS}


def _export_csv(log: TelemetryLog, out: Path) -> Path:
    import csv

    r = log.records
    out.parent.mkdir(parents=True, exist_ok=True)
    header = ["t_s", *CYCLE_FIELDS] + [f"{j}.{f}" for j in log.joints for f in JOINT_FIELDS]
    with out.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for i in range(len(r)):
            row = [repr(float(r["t_s"][i]))] + [repr(float(r[f][i])) if r[f].dtype.kind == "f"
                                               else str(int(r[f][i])) for f in CYCLE_FIELDS]
            for j in range(len(log.joints)):
                row += [repr(float(r[f][i, j])) if r[f].dtype.kind == "f"
                        else str(int(r[f][i, j])) for f in JOINT_FIELDS]
            w.writerow(row)
    return out


def _most_active(log: TelemetryLog, k: int) -> list[str]:
    r = log.records
    if not len(r):
        return log.joints[:k]
    span = np.ptp(r["plan_rad"], axis=0)
    order = np.argsort(-span)[:k]
    return [log.joints[i] for i in order]


__all__ = [
    "CYCLE_FIELDS", "FORMAT", "JOINT_FIELDS", "PHASES", "PHASE_HOLD", "PHASE_PLAN",
    "PHASE_SOFT_START", "PHASE_SOFT_STOP", "Agreement", "TelemetryLog", "TelemetryWriter",
    "compare_servo_rehearsal", "compare_with_rehearsal", "export_log", "plot_log", "read_log",
    "record_dtype",
]
