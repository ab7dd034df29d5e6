"""Faults the emulated bus plays, by servo and plant time (issue 6; pypot #27,
dynamixel_motor #31): a :class:`FaultSpec` per fault, from a TOML file (:func:`load_faults`)
or the compact ``kind:servo=3,at=1.5,for=2,p=0.5`` (:func:`parse_fault`). The table of kinds
and the streamer's reaction to each are in docs/hardware.md, "Fault kinds"."""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from aer_robot.errors import InputError, SourceLocation, did_you_mean

#: the highest servo ID (Protocol 1 allows 253; 254 is broadcast on both protocols)
MAX_SERVO_ID = 253


class FaultKind(StrEnum):
    DROP_REPLY = "drop_reply"
    CORRUPT_CRC = "corrupt_crc"
    DELAY_REPLY = "delay_reply"
    NO_ANSWER = "no_answer"
    OVERLOAD = "overload"
    OVERHEAT = "overheat"
    BROWNOUT = "brownout"
    REBOOT = "reboot"


@dataclass(frozen=True)
class FaultSpec:
    """One fault: ``kind`` on ``servo_id`` (None: every servo) during
    ``[at_s, at_s + for_s)`` of plant time."""

    kind: FaultKind
    servo_id: int | None = None
    at_s: float = 0.0
    for_s: float = math.inf
    probability: float = 1.0
    delay_s: float = 0.0
    value: float | None = None

    def __post_init__(self) -> None:
        # NaN compares false with everything: each check is written so that NaN fails it
        if not 0.0 <= self.probability <= 1.0:
            raise ValueError(f"fault {self.kind}: p = {self.probability:g}, expected 0..1")
        if not 0.0 <= self.at_s < math.inf:
            raise ValueError(f"fault {self.kind}: at = {self.at_s:g}, expected a finite "
                             "time >= 0 (s)")
        if not self.for_s > 0:
            raise ValueError(f"fault {self.kind}: for = {self.for_s:g}, expected a duration "
                             "> 0 (s; inf: to the end)")
        if not 0.0 <= self.delay_s < math.inf:
            raise ValueError(f"fault {self.kind}: delay = {self.delay_s:g}, expected a "
                             "finite delay >= 0 (s)")
        if self.value is not None and not math.isfinite(self.value):
            raise ValueError(f"fault {self.kind}: value = {self.value:g}, expected a finite "
                             "number")
        if self.servo_id is not None and not 0 <= self.servo_id <= MAX_SERVO_ID:
            raise ValueError(f"fault {self.kind}: servo = {self.servo_id}, expected an ID "
                             f"0-{MAX_SERVO_ID}")
        if self.kind is FaultKind.BROWNOUT and self.value is None:
            raise ValueError("fault brownout needs value = the sagged voltage (V)")

    def active(self, t_s: float) -> bool:
        return self.at_s <= t_s < self.at_s + self.for_s

    def applies_to(self, servo_id: int) -> bool:
        return self.servo_id is None or self.servo_id == servo_id

    def to_text(self) -> str:
        parts = [f"at={self.at_s:g}"]
        if self.servo_id is not None:
            parts.insert(0, f"servo={self.servo_id}")
        if math.isfinite(self.for_s):
            parts.append(f"for={self.for_s:g}")
        if self.probability != 1.0:
            parts.append(f"p={self.probability:g}")
        if self.delay_s:
            parts.append(f"delay={self.delay_s:g}")
        if self.value is not None:
            parts.append(f"value={self.value:g}")
        return f"{self.kind.value}:" + ",".join(parts)


_KEYS = {"servo": "servo_id", "id": "servo_id", "at": "at_s", "for": "for_s",
         "p": "probability", "probability": "probability", "delay": "delay_s",
         "value": "value"}


def _build(kind_text: str, fields: dict[str, object], where: SourceLocation) -> FaultSpec:
    try:
        kind = FaultKind(kind_text)
    except ValueError:
        raise InputError(where, f"fault kind {kind_text!r}",
                         f"one of {[k.value for k in FaultKind]}",
                         suggestion=did_you_mean(kind_text, [k.value for k in FaultKind])
                         ) from None
    kw: dict[str, object] = {}
    for key, val in fields.items():
        if key == "kind":
            continue
        if key not in _KEYS:
            raise InputError(where, f"fault key {key!r}", f"one of {sorted(_KEYS)}",
                             suggestion=did_you_mean(key, _KEYS))
        integer = _KEYS[key] == "servo_id"
        try:
            if isinstance(val, bool):
                raise ValueError(val)
            kw[_KEYS[key]] = int(str(val)) if integer else float(str(val))
        except ValueError:
            raise InputError(where, f"{key} = {val!r}",
                             "an integer servo ID" if integer else "a number") from None
    try:
        return FaultSpec(kind=kind, **kw)  # type: ignore[arg-type]
    except ValueError as exc:
        found, _, expected = str(exc).partition(", expected ")
        raise InputError(where, found, expected or "a consistent fault") from None


def parse_fault(text: str, where: SourceLocation | None = None) -> FaultSpec:
    """``kind:servo=3,at=1.5,for=2,p=0.5`` -> a :class:`FaultSpec` (``where``: the file
    and line it came from; default the ``--fault`` option)."""
    where = where or SourceLocation("--fault")
    kind, _, rest = text.strip().partition(":")
    fields: dict[str, object] = {}
    for part in filter(None, (p.strip() for p in rest.split(","))):
        key, eq, val = part.partition("=")
        if not eq:
            raise InputError(where, repr(part), "key=value")
        fields[key.strip()] = val.strip()
    return _build(kind.strip(), fields, where)


_TOML_AT = re.compile(r"\(at line (\d+), column (\d+)\)")
_FAULT_TABLE = re.compile(r"^\s*\[\[\s*fault\s*\]\]")


def load_faults(path: Path) -> list[FaultSpec]:
    """``[[fault]]`` tables of a TOML file, or one compact fault per line of a text file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(SourceLocation(str(path)), "no such file",
                         "a faults file (TOML [[fault]] tables or one fault per line)"
                         ) from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) else "not UTF-8 text"
        raise InputError(SourceLocation(str(path)), f"an unreadable file ({reason})",
                         "a readable faults file") from None
    if path.suffix != ".toml":
        return [parse_fault(line, SourceLocation(str(path), n))
                for n, line in enumerate(text.splitlines(), start=1)
                if line.strip() and not line.lstrip().startswith("#")]
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        m = _TOML_AT.search(str(exc))
        where = SourceLocation(str(path), int(m.group(1)), int(m.group(2))) if m else \
            SourceLocation(str(path))
        raise InputError(where, _TOML_AT.sub("", str(exc)).strip(), "valid TOML") from None
    # tomllib keeps no positions: the k-th [[fault]] header is the k-th table's line
    lines = [n for n, line in enumerate(text.splitlines(), start=1)
             if _FAULT_TABLE.match(line)]
    entries = data.get("fault", [])
    if not isinstance(entries, list):
        raise InputError(SourceLocation(str(path)), "'fault' that is not an array of tables",
                         "[[fault]] tables")
    out = []
    for k, entry in enumerate(entries, start=1):
        where = SourceLocation(str(path), lines[k - 1] if k <= len(lines) else 0)
        if not isinstance(entry, dict) or "kind" not in entry:
            raise InputError(where, f"fault #{k} without a kind", "[[fault]] kind = ...")
        out.append(_build(str(entry["kind"]), entry, where))
    return out


def faults_from(specs: Iterable[str | FaultSpec], files: Iterable[Path] = ()) -> list[FaultSpec]:
    out = [s if isinstance(s, FaultSpec) else parse_fault(s) for s in specs]
    for f in files:
        out += load_faults(Path(f))
    return out


__all__ = ["MAX_SERVO_ID", "FaultKind", "FaultSpec", "faults_from", "load_faults",
           "parse_fault"]
