"""The live input map (``configs/live/default.toml``): which input drives what (10.2.6).

Sections ``[session]``, ``[idle]``, ``[gaze]``, ``[rest]`` (planner options), ``[controls]``
(each continuous control's range: values outside are dropped and counted, never clamped),
``[limits]`` (rate limits, per-cycle bounds), ``[keyboard]``, ``[midi.notes]``,
``[midi.cc]`` and ``[osc]``; command words ``trigger``, ``queue``, ``hold``, ``rest``,
``stop``, ``idle``, ``set``, ``nudge``, ``gaze``. Errors name the file, line and column of
the offending key (:class:`InputError`). docs/live.md, "Mapping file" and
"aer_robot/live/input_map.py".
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Final

from aer_robot.errors import InputError, SourceLocation, did_you_mean
from aer_robot.live.events import Command, Event, Gaze, SetControl, Trigger
from aer_robot.live.planner import (
    CONTROLS,
    LIMITS,
    GazeOptions,
    IdleOptions,
    PlannerOptions,
)
from aer_robot.live.timeline import BlendOptions

#: continuous inputs: the planner's controls plus the two gaze angles
INPUT_CONTROLS: Final = (*CONTROLS, "gaze_yaw", "gaze_pitch")
DEFAULT_RANGES: Final[dict[str, tuple[float, float]]] = {
    "tempo": (0.25, 4.0), "extent": (0.2, 2.0), "amplitude": (0.2, 2.0), "tension": (0.0, 1.0),
    "intensity": (0.0, 1.0), "balance_x": (-0.05, 0.05), "balance_y": (-0.05, 0.05),
    "gaze_yaw": (-1.4, 1.4), "gaze_pitch": (-0.8, 0.8),
}


def default_mapping_path() -> Path:
    return Path(str(resources.files("aer_robot.configs"))) / "live" / "default.toml"


@dataclass(frozen=True)
class Action:
    """A parsed command word: builds the event it stands for."""

    kind: str  # trigger, queue, command, set, nudge, gaze
    name: str = ""
    value: float = 0.0
    value2: float = 0.0

    def event(self, source: str) -> Event:
        if self.kind in ("trigger", "queue"):
            return Trigger(self.name, "cut" if self.kind == "trigger" else "queue", source)
        if self.kind == "command":
            return Command(self.name, source)
        if self.kind in ("set", "nudge"):
            return SetControl(self.name, self.value, self.kind == "nudge", source)
        return Gaze(self.value, self.value2, source)


@dataclass
class LiveMapping:
    options: PlannerOptions = field(default_factory=PlannerOptions)
    rate_hz: float = 0.0
    lookahead_steps: int = 1
    ranges: dict[str, tuple[float, float]] = field(default_factory=lambda: dict(DEFAULT_RANGES))
    messages_per_s: float = 200.0
    triggers_per_s: float = 20.0
    #: the per-cycle bound of every input (aer_robot.live.inputs.PollBound)
    messages_per_cycle: int = 32
    poll_ms: float = 2.0
    discard_per_cycle: int = 256
    keyboard: dict[str, Action] = field(default_factory=dict)
    midi_notes: dict[int, Action] = field(default_factory=dict)
    midi_cc: dict[int, str] = field(default_factory=dict)
    gamepad_buttons: dict[int, Action] = field(default_factory=dict)
    gamepad_axes: dict[int, str] = field(default_factory=dict)
    osc_prefix: str = "/aer"
    source: str = "<defaults>"


def parse_command(text: str, ranges: Mapping[str, tuple[float, float]],
                  loc: SourceLocation) -> Action:
    """One command word (module docstring) -> :class:`Action`."""
    words = text.split()
    forms = "trigger ACTION, queue ACTION, hold, rest, stop, idle on|off|toggle, " \
            "set CONTROL VALUE, nudge CONTROL DELTA, gaze YAW PITCH"
    if not words:
        raise InputError(loc, "an empty command", forms)
    head = words[0]

    def number(w: str) -> float:
        try:
            x = float(w)
        except ValueError:
            raise InputError(loc, repr(w), "a number") from None
        if not math.isfinite(x):
            raise InputError(loc, repr(w), "a finite number")
        return x

    if head in ("trigger", "queue") and len(words) == 2:
        return Action(head, words[1])
    if head in ("hold", "rest", "stop") and len(words) == 1:
        return Action("command", head)
    if head == "idle" and len(words) == 2 and words[1] in ("on", "off", "toggle"):
        return Action("command", f"idle_{words[1]}")
    if head in ("set", "nudge") and len(words) == 3:
        if words[1] not in CONTROLS:
            raise InputError(loc, f"control {words[1]!r}", f"one of {', '.join(CONTROLS)}",
                             suggestion=did_you_mean(words[1], CONTROLS))
        v = number(words[2])
        if head == "set":
            lo, hi = ranges.get(words[1], (-math.inf, math.inf))
            if not lo <= v <= hi:
                raise InputError(loc, f"{words[1]} {v:g}", f"a value in [{lo:g}, {hi:g}]")
        return Action(head, words[1], v)
    if head == "gaze" and len(words) == 3:
        return Action("gaze", "", number(words[1]), number(words[2]))
    raise InputError(loc, repr(text), forms, suggestion=did_you_mean(
        head, ("trigger", "queue", "hold", "rest", "stop", "idle", "set", "nudge", "gaze")))


def load_mapping(path: Path | None = None) -> LiveMapping:
    """Read and check a mapping file (default: the shipped one)."""
    from aer_robot.skeleton import load_toml, locate

    p = path or default_mapping_path()
    data, text = load_toml(p)

    def where(key: str) -> SourceLocation:
        line, col = locate(text, key)
        return SourceLocation(str(p), line, col)

    def table(name: str) -> dict[str, Any]:
        node: Any = data
        for part in name.split("."):
            node = node.get(part, {}) if isinstance(node, dict) else {}
        if not isinstance(node, dict):
            raise InputError(where(name), f"{name} = {node!r}", f"a table [{name}]")
        return node

    def get(t: dict[str, Any], key: str, kind: type, default: Any, section: str) -> Any:
        v = t.get(key, default)
        ok = isinstance(v, kind) and not isinstance(v, bool) if kind is not bool \
            else isinstance(v, bool)
        if kind is float and isinstance(v, int) and not isinstance(v, bool):
            v, ok = float(v), True
        if not ok:
            raise InputError(where(key), f"{section}.{key} = {v!r}", f"a {kind.__name__}")
        if kind is float and (not math.isfinite(v) or v < 0) and key not in ("sway_rad",):
            raise InputError(where(key), f"{section}.{key} = {v!r}", "a finite number >= 0")
        return v

    s, i, g, r = table("session"), table("idle"), table("gaze"), table("rest")
    ranges = dict(DEFAULT_RANGES)
    for k, v in table("controls").items():
        if k not in INPUT_CONTROLS:
            raise InputError(where(k), f"control {k!r}", f"one of {', '.join(INPUT_CONTROLS)}",
                             suggestion=did_you_mean(k, INPUT_CONTROLS))
        if (not isinstance(v, list) or len(v) != 2
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in v)
                or not float(v[0]) < float(v[1])):
            raise InputError(where(k), f"{k} = {v!r}", "[min, max] with min < max")
        lo, hi = LIMITS.get(k, (-math.inf, math.inf))
        if float(v[0]) < lo or float(v[1]) > hi:
            raise InputError(where(k), f"{k} = {v!r}",
                             f"a range within [{lo:g}, {hi:g}] (the planner's own limits)")
        ranges[k] = (float(v[0]), float(v[1]))
    options = PlannerOptions(
        queue_depth=max(1, get(s, "queue_depth", int, 2, "session")),
        blend=BlendOptions(get(s, "blend_s", float, 0.25, "session"),
                           get(s, "max_start_slope", float, 4.0, "session"),
                           get(s, "tension_ramp_s", float, 0.2, "session")),
        idle=IdleOptions(get(i, "enabled", bool, True, "idle"),
                         get(i, "signal", str, "balance_y_m", "idle"),
                         get(i, "amplitude_m", float, 0.012, "idle"),
                         max(0.5, get(i, "period_s", float, 3.0, "idle")),
                         get(i, "sway_dof", str, "abdomen_roll", "idle"),
                         get(i, "sway_rad", float, 0.03, "idle"),
                         get(i, "seed", int, 0, "idle")),
        gaze=GazeOptions(get(g, "yaw_dof", str, "neck_yaw", "gaze"),
                         get(g, "pitch_dof", str, "head_pitch", "gaze"),
                         get(g, "time_s", float, 0.4, "gaze")),
        rest_time_s=get(r, "time_s", float, 1.5, "rest"),
        tension_dofs=get(s, "tension_dofs", str, "@arms, @head, @torso", "session"),
        take_name=get(s, "take_name", str, "take", "session"),
    )
    lim = table("limits")
    m = LiveMapping(
        options=options, rate_hz=get(s, "rate_hz", float, 0.0, "session"),
        lookahead_steps=get(s, "lookahead_steps", int, 1, "session"), ranges=ranges,
        messages_per_s=get(lim, "messages_per_s", float, 200.0, "limits"),
        triggers_per_s=get(lim, "triggers_per_s", float, 20.0, "limits"),
        messages_per_cycle=get(lim, "messages_per_cycle", int, 32, "limits"),
        poll_ms=get(lim, "poll_ms", float, 2.0, "limits"),
        discard_per_cycle=get(lim, "discard_per_cycle", int, 256, "limits"),
        osc_prefix=get(table("osc"), "prefix", str, "/aer", "osc").rstrip("/"),
        source=str(p))
    for key, least in (("messages_per_cycle", 1), ("discard_per_cycle", 0)):
        if getattr(m, key) < least:
            raise InputError(where(key), f"limits.{key} = {getattr(m, key)}",
                             f"an integer >= {least}")
    for key, cmd in table("keyboard").items():
        if not isinstance(cmd, str) or len(key) != 1:
            raise InputError(where(key), f"keyboard {key!r} = {cmd!r}",
                             "a single-character key mapped to a command string")
        m.keyboard[key] = parse_command(cmd, ranges, where(key))
    for key, cmd in table("midi.notes").items():
        if not key.isdigit() or not 0 <= int(key) <= 127 or not isinstance(cmd, str):
            raise InputError(where(key), f"midi note {key!r}", "a note 0..127 = a command")
        m.midi_notes[int(key)] = parse_command(cmd, ranges, where(key))
    for key, ctl in table("midi.cc").items():
        if not key.isdigit() or not 0 <= int(key) <= 127 or ctl not in INPUT_CONTROLS:
            raise InputError(where(key), f"midi cc {key!r} = {ctl!r}",
                             f"a controller 0..127 = one of {', '.join(INPUT_CONTROLS)}")
        m.midi_cc[int(key)] = str(ctl)
    for key, cmd in table("gamepad.buttons").items():
        if not key.isdigit() or not 0 <= int(key) <= 255 or not isinstance(cmd, str):
            raise InputError(where(key), f"gamepad button {key!r}",
                             "a button number 0..255 = a command")
        m.gamepad_buttons[int(key)] = parse_command(cmd, ranges, where(key))
    for key, ctl in table("gamepad.axes").items():
        if not key.isdigit() or not 0 <= int(key) <= 255 or ctl not in INPUT_CONTROLS:
            raise InputError(where(key), f"gamepad axis {key!r} = {ctl!r}",
                             f"an axis number 0..255 = one of {', '.join(INPUT_CONTROLS)}")
        m.gamepad_axes[int(key)] = str(ctl)
    return m


__all__ = ["DEFAULT_RANGES", "INPUT_CONTROLS", "Action", "LiveMapping", "default_mapping_path",
           "load_mapping", "parse_command"]
