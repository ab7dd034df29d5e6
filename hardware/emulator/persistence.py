"""The emulated servos' EEPROM between runs: an ``aer-bus-state/1`` JSON file of each servo's
EEPROM image, keyed by its configured ID (``aer bus serve --state``)."""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

from aer_robot.errors import InputError, SourceLocation
from aer_robot.hardware.dynamixel.control_table import ServoModel
from aer_robot.hardware.emulator.config import ServoConfig
from aer_robot.hardware.emulator.servo import EmulatedServo


def load_state(state_path: Path | None, configs: Sequence[ServoConfig],
               models: Sequence[ServoModel]) -> dict[int, bytes]:
    """The EEPROM images of a state file (written by :func:`save_state`); a file that is
    not one raises :class:`~aer_robot.errors.InputError`."""
    if state_path is None or not state_path.is_file():
        return {}
    path = str(state_path)
    try:
        data = json.loads(state_path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(SourceLocation(path, exc.lineno, exc.colno), exc.msg,
                         "an aer-bus-state/1 JSON file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(SourceLocation(path), f"an unreadable file ({exc})",
                         "an aer-bus-state/1 JSON file") from None
    eeprom = data.get("eeprom") if isinstance(data, dict) else None
    if not isinstance(eeprom, dict):
        raise InputError(SourceLocation(path), "no 'eeprom' table",
                         "an aer-bus-state/1 JSON file")
    sizes = {c.servo_id: m.eeprom_end for c, m in zip(configs, models, strict=True)}
    out = {}
    for key, hexs in eeprom.items():
        try:
            sid, image = int(key), bytes.fromhex(str(hexs))
        except ValueError:
            raise InputError(SourceLocation(path), f"eeprom entry {key!r}",
                             "servo ID: hex EEPROM image") from None
        if sid in sizes and len(image) != sizes[sid]:
            raise InputError(SourceLocation(path), f"an EEPROM image of {len(image)} "
                             f"bytes for servo {sid}", f"{sizes[sid]} bytes (its model)")
        out[sid] = image
    return out


def save_state(state_path: Path | None, configs: Sequence[ServoConfig],
               servos: Sequence[EmulatedServo]) -> None:
    """Write every servo's EEPROM image (keyed by its configured ID); nothing without a
    path."""
    if state_path is None:
        return
    data = {"format": "aer-bus-state/1", "eeprom": {
        str(cfg.servo_id): s.eeprom.hex() for cfg, s in zip(configs, servos, strict=True)}}
    tmp = state_path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1), encoding="utf-8")
    os.replace(tmp, state_path)


__all__ = ["load_state", "save_state"]
