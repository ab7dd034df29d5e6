"""Reading a robot's servo table for the importer (thesis 7.5: the servos that perform the plan).

Two formats: pypot's robot configuration JSON (its ``motors`` table: ``id``, ``type``,
``offset`` in degrees, ``orientation`` ``direct``/``indirect``, ``angle_limit`` in degrees,
as the Poppy robots ship it), or a small TOML (``[[servo]] joint id model``) or CSV (``joint,
id, model`` per line, ``#`` comments). Joints are the model's own joint names.
"""

from __future__ import annotations

import csv
import io
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from aer_robot.errors import InputError, SourceLocation


@dataclass(frozen=True)
class ServoEntry:
    joint: str
    servo_id: int
    model: str
    direction: int = 1
    offset_rad: float = 0.0
    limits_rad: tuple[float, float] | None = None


def _bad(path: Path, line: int, found: str, expected: str) -> InputError:
    return InputError(SourceLocation(str(path), line), found, expected)


def _id(path: Path, line: int, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value <= 252:
        raise _bad(path, line, f"servo id {value!r}", "an integer ID 0..252")
    return value


def _line_of(text: str, needle: str) -> int:
    for i, raw in enumerate(text.splitlines(), start=1):
        if needle in raw:
            return i
    return 0


def read_servo_file(path: Path) -> dict[str, ServoEntry]:
    """The servo entries of a pypot JSON, a TOML or a CSV file, by model joint name."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise _bad(path, 0, f"an unreadable file ({exc})", "a servo table") from None
    out: dict[str, ServoEntry] = {}
    suffix = path.suffix.lower()
    if suffix == ".json":
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(SourceLocation(str(path), exc.lineno, exc.colno), exc.msg,
                             "valid JSON") from None
        motors = data.get("motors") if isinstance(data, dict) else None
        if not isinstance(motors, dict):
            raise _bad(path, 0, "no 'motors' table", "pypot's robot configuration JSON")
        for name, mot in motors.items():
            line = _line_of(text, f'"{name}"')
            if not isinstance(mot, dict) or "id" not in mot or "type" not in mot:
                raise _bad(path, line, f"motor {name!r} without id and type",
                           '"id": N, "type": "MX-28", ...')
            orient = mot.get("orientation", "direct")
            if orient not in ("direct", "indirect"):
                raise _bad(path, line, f"orientation {orient!r}", "'direct' or 'indirect'")
            offset = mot.get("offset", 0.0)
            limits = mot.get("angle_limit")
            lim: tuple[float, float] | None = None
            if limits is not None:
                if (not isinstance(limits, list) or len(limits) != 2 or not all(
                        isinstance(x, (int, float)) and not isinstance(x, bool) for x in limits)
                        or not limits[0] < limits[1]):
                    raise _bad(path, line, f"angle_limit {limits!r}",
                               "[lower, upper] in degrees, lower < upper")
                lim = (math.radians(limits[0]), math.radians(limits[1]))
            if isinstance(offset, bool) or not isinstance(offset, (int, float)):
                raise _bad(path, line, f"offset {offset!r}", "an offset in degrees")
            out[str(name)] = ServoEntry(str(name), _id(path, line, mot["id"]), str(mot["type"]),
                                        1 if orient == "direct" else -1,
                                        math.radians(float(offset)), lim)
        return out
    if suffix == ".toml":
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise _bad(path, 0, str(exc), "valid TOML") from None
        rows = data.get("servo", [])
        if not isinstance(rows, list) or not rows:
            raise _bad(path, 0, "no [[servo]] tables", '[[servo]] joint = "..." id = 1 '
                       'model = "XM430-W350"')
        for row in rows:
            joint = row.get("joint") if isinstance(row, dict) else None
            line = _line_of(text, f'"{joint}"')
            if not isinstance(joint, str) or not isinstance(row.get("model"), str):
                raise _bad(path, line, f"servo entry {row!r}", "joint, id and model keys")
            out[joint] = ServoEntry(joint, _id(path, line, row.get("id")), row["model"])
        return out
    reader = csv.reader(io.StringIO(text))
    for i, fields in enumerate(reader, start=1):
        cells = [c.strip() for c in fields]
        if not cells or not cells[0] or cells[0].startswith("#"):
            continue
        if cells[0].lower() == "joint":
            continue
        if len(cells) < 3:
            raise _bad(path, i, f"{len(cells)} fields", "joint, id, model")
        try:
            sid = int(cells[1])
        except ValueError:
            raise _bad(path, i, f"servo id {cells[1]!r}", "an integer ID") from None
        out[cells[0]] = ServoEntry(cells[0], _id(path, i, sid), cells[2])
    if not out:
        raise _bad(path, 0, "no servo lines", "joint, id, model per line")
    return out


__all__ = ["ServoEntry", "read_servo_file"]
