"""One robot, one object: a robot config read once and passed on (thesis 1.6.2, 7.2, 7.5).

:func:`load_robot_config` reads ``configs/robots/NAME.toml`` (or a path) through the one TOML
reader (:func:`aer_robot.skeleton.load_toml`, file:line errors) into a :class:`RobotConfig`:
the :class:`~aer_robot.skeleton.Skeleton` and the tables the layers above validate (servo
keys, ``[bus]``, ``[arm]``, the model, ``[ground]``, the tension scale), with
:meth:`RobotConfig.fail` to report at a key's line. Cached by resolved path and stamp;
:func:`read_count` counts reads. ARCHITECTURE.md, "Where the robot is parsed"; docs/core.md.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

from aer_robot.errors import InputError, SourceLocation
from aer_robot.skeleton import (
    DEFAULT_ROBOT,
    ModelBinding,
    Skeleton,
    find_robot_config,
    load_toml,
    locate,
    model_binding_from_toml,
    skeleton_from_toml,
)


@dataclass(frozen=True, eq=False)
class RobotConfig:
    """A robot config, read once (see the module docstring).

    ``path`` is the file as found (errors name it so); ``data`` and ``text`` are its parsed
    tables and text (shared: read, never edit). The skeleton is validated when the config is
    loaded; the other tables are validated by the layer that owns them.
    """

    path: Path
    text: str
    data: Mapping[str, Any]
    skeleton: Skeleton

    @property
    def name(self) -> str:
        return self.skeleton.robot

    @property
    def source(self) -> str:
        return str(self.path)

    def fail(self, needle: str, found: str, expected: str, start: int = 1,
             hint: str | None = None) -> InputError:
        """An InputError at the first line at or after ``start`` that holds ``needle``."""
        line, col = locate(self.text, needle, start)
        return InputError(SourceLocation(str(self.path), line, col), found, expected,
                          suggestion=hint)

    # ----- the tables the layers above read --------------------------------------------
    @property
    def robot_table(self) -> Mapping[str, Any]:
        """``[robot]`` (the skeleton has checked it is a table with a name)."""
        table: Mapping[str, Any] = self.data["robot"]
        return table

    @cached_property
    def joint_tables(self) -> Mapping[str, Mapping[str, Any]]:
        """The ``[[joint]]`` tables by joint name (servo keys, model keys)."""
        return {str(j.get("name")): j for j in self.data.get("joint", [])
                if isinstance(j, dict)}

    @property
    def joints(self) -> tuple[Mapping[str, Any], ...]:
        """The ``[[joint]]`` tables in skeleton DOF order."""
        tables = self.joint_tables
        return tuple(tables[n] for n in self.skeleton.dof_names)

    @property
    def bus_table(self) -> Any:
        """The raw ``[bus]`` entry ({} without one; ``aer_robot.hardware.robot`` validates it)."""
        return self.data.get("bus", {})

    @cached_property
    def servo_models(self) -> tuple[str | None, ...]:
        """Per DOF (skeleton order) the ``servo_model`` name, None where a joint has none."""
        out: list[str | None] = []
        for j in self.joints:
            model = j.get("servo_model")
            out.append(None if model is None else str(model))
        return tuple(out)

    @cached_property
    def arm_lengths_m(self) -> tuple[float, float]:
        """(shoulder-to-elbow, elbow-to-wrist) from the optional ``[arm]`` table
        (``upper_arm_m``, ``forearm_m``); equal segments (1, 1) without one or when either is
        not a positive number (the extent edit, 5.6.2, only needs their ratio)."""
        arm = self.data.get("arm", {})
        if not isinstance(arm, dict):
            return 1.0, 1.0
        a, c = arm.get("upper_arm_m"), arm.get("forearm_m")
        if isinstance(a, (int, float)) and isinstance(c, (int, float)) and a > 0 and c > 0:
            return float(a), float(c)
        return 1.0, 1.0

    @property
    def mjcf(self) -> Any:
        """``[robot] mjcf`` as written (a shipped model's file name; ``sim`` checks it)."""
        return self.robot_table.get("mjcf")

    @cached_property
    def model_binding(self) -> ModelBinding | None:
        """An imported robot's ``[robot] model`` binding (validated, the model path resolved
        against this file's folder), None for a shipped model (``[robot] mjcf``)."""
        return model_binding_from_toml(self.path, self.data, self.text)

    @property
    def has_mjcf(self) -> bool:
        """Whether the config names a shipped MuJoCo model (``[robot] mjcf``)."""
        return bool(self.mjcf)

    def ground_friction(self) -> float | None:
        """``[ground] friction`` (the floor's sliding coefficient, 7.7), None without one.
        Not a finite number > 0: an InputError at the key's line."""
        table, key = "ground", "friction"
        section = self.data.get(table)
        if section is None:
            return None
        line = _key_line(self.text, table, key)
        where = SourceLocation(str(self.path), line)
        if not isinstance(section, dict):
            raise InputError(where, f"{table} = {section!r}", f"a [{table}] table")
        if key not in section:
            return None
        value = section[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not (
                math.isfinite(value) and value > 0):
            raise InputError(where, f"[{table}] {key} = {value!r}",
                             "a finite number > 0 (the floor's sliding friction coefficient)")
        return float(value)

    @property
    def tension_scale_path(self) -> Path | None:
        """The calibrated tension scale file (``[tension] scale_file``, relative to this
        file), None without one; its levels are in ``skeleton.tension_scale``."""
        tension = self.data.get("tension", {})
        if not isinstance(tension, dict) or "scale_file" not in tension:
            return None
        return self.path.parent / str(tension["scale_file"])


def _key_line(text: str, table: str, key: str) -> int:
    """1-based line of ``key`` in ``[table]`` (0 if not found)."""
    import re

    inside = False
    for i, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if line.startswith("["):
            inside = re.match(rf"^\[\s*{re.escape(table)}\s*\]", line) is not None
        elif inside and re.match(rf"^{re.escape(key)}\s*=", line):
            return i
    return 0


_CACHE: dict[Path, tuple[tuple[int, int, int], RobotConfig]] = {}
_READS: Counter[Path] = Counter()


def _stamp(path: Path) -> tuple[int, int, int]:
    try:
        st = path.stat()
    except OSError:
        return (-1, -1, -1)
    return (st.st_mtime_ns, st.st_size, st.st_ino)


def load_robot_config(robot: RobotConfig | str | Path = DEFAULT_ROBOT) -> RobotConfig:
    """The robot config of a shipped robot name or a TOML path (a RobotConfig passes
    through): read and validated once per process while the file is unchanged."""
    if isinstance(robot, RobotConfig):
        return robot
    path = find_robot_config(str(robot))
    key = path.resolve()
    stamp = _stamp(key)
    hit = _CACHE.get(key)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    data, text = load_toml(path)
    _READS[key] += 1
    config = RobotConfig(path=path, text=text, data=data,
                         skeleton=skeleton_from_toml(path, data, text))
    _CACHE[key] = (stamp, config)
    return config


def read_count(robot: str | Path | None = None) -> int:
    """How many times :func:`load_robot_config` read a robot TOML from disk in this
    process: of one robot (a name or path), or of all of them."""
    if robot is None:
        return sum(_READS.values())
    return _READS[find_robot_config(str(robot)).resolve()]


def clear_cache() -> None:
    """Forget every config read (the next load reads its file again); counts are kept."""
    _CACHE.clear()


__all__ = ["RobotConfig", "clear_cache", "load_robot_config", "read_count"]
