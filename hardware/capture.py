"""Recording poses from the robot into an action file (pypot-style record; thesis 7.3.2).

``aer capture`` switches torque off on the chosen joints so they can be moved by hand (the
others hold), streams at the control rate so telemetry is current, and records a pose per
Enter (``q`` ends) or, ``continuous``, every ``1/rate`` s. The poses become one action in
the project's action format (``dof NAME VALUE`` lines, measured angles rounded to 1 mrad,
each pose's ``SetDuration`` the time since the last or ``pose_duration_s``).
docs/hardware.md, "Capture" and "hardware/capture.py".
"""

from __future__ import annotations

import re
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel.control_table import Family, Reg
from aer_robot.hardware.dynamixel.layout import servo_layout
from aer_robot.hardware.dynamixel.units import JointPulses, rad_to_pulses
from aer_robot.hardware.errors import HardwareError
from aer_robot.hardware.mapping import drives_for
from aer_robot.hardware.perform import Clock, MonotonicClock
from aer_robot.hardware.robot import RobotHardware
from aer_robot.hardware.stream_bus import StreamBus

_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class CapturedPose:
    t_s: float
    angles_rad: dict[str, float]


def action_text(name: str, poses: Sequence[CapturedPose], *, pose_duration_s: float = 1.0,
                continuous: bool = False, robot: str = "") -> str:
    """The poses as one action of the action-file format."""
    if not _NAME.match(name):
        raise HardwareError(f"action name {name!r}: letters, digits, _ . - only")
    lines = [f"# captured by `aer capture` from {robot or 'a robot'}; angles in rad",
             f"<Action> {name}"]
    prev_t = poses[0].t_s if poses else 0.0
    for k, pose in enumerate(poses):
        dur = pose_duration_s if not continuous or k == 0 else max(pose.t_s - prev_t, 0.01)
        prev_t = pose.t_s
        lines.append("<Pose>")
        lines.append(f"SetDuration ABS {dur:.3g}")
        for joint, angle in pose.angles_rad.items():
            lines.append(f"dof {joint} {angle:.3f}")
        lines.append("</Pose>")
    lines.append("</Action>")
    return "\n".join(lines) + "\n"


def stdin_keys() -> Iterator[str]:
    """Key presses from the terminal: one per line (Enter records, q quits)."""
    while True:
        try:
            line = input("Enter: record a pose, q: finish > ")
        except EOFError:
            return
        yield line.strip()


def capture(bus: Bus, hw: RobotHardware, *, joints: Sequence[str] | None = None,
            keys: Iterator[str] | None = None, continuous: bool = False,
            rate_hz: float | None = None, duration_s: float | None = None,
            clock: Clock | None = None, poll: Callable[[], str | None] | None = None,
            hold_tension_nm_per_rad: float = 6.0, out: Callable[[str], None] = print
            ) -> list[CapturedPose]:
    """Record poses (see the module docstring). ``keys`` yields one entry per key press
    (``""`` or ``"r"`` records, ``"q"`` ends, anything else just streams one cycle);
    ``poll`` is checked every cycle for a key (non-blocking, None: no key) instead; with
    ``continuous`` a pose is recorded every cycle until ``duration_s`` or ``q``."""
    clock = clock or MonotonicClock()
    rate = rate_hz or hw.bus.control_rate_hz
    period = 1.0 / rate
    names = list(joints) if joints else list(hw.skeleton.dof_names)
    idx = [hw.by_name(n).index for n in names]
    models = [j.model for j in hw.joints]
    stream = StreamBus(bus, models, hw.ids, direction=hw.direction,
                       zero_offset_rad=hw.zero_offset_rad)
    stream.check_servos()
    stream.setup()
    tel = stream.read()
    if not np.all(tel.ok):
        raise HardwareError("cannot read the present pose")
    hold = tel.position_rad.copy()
    drives = drives_for(models, [servo_layout(m) for m in models], hw.direction,
                        hw.zero_offset_rad)
    arrays = stream.command_arrays()
    members = [np.array(g.members) for g in stream.groups]
    pulses = rad_to_pulses(hold, JointPulses.of(models), direction=hw.direction,
                           zero_offset_rad=hw.zero_offset_rad)
    p_hold = np.array([min(round(hold_tension_nm_per_rad / d.stiffness_per_gain()), 16383)
                       if d.model.family is not Family.AX else 32 for d in drives])
    for a, mem, g in zip(arrays, members, stream.groups, strict=True):
        a["goal_position"] = pulses[mem]
        if g.layout.model.family is Family.AX:
            a["cw_slope"] = 32
            a["ccw_slope"] = 32
            a["torque_limit"] = 1023
        else:
            a["p_gain"] = p_hold[mem]
            if "effort" in (a.dtype.names or ()):
                a["effort"] = [885 if lay.effort_register != Reg.GOAL_CURRENT
                               else (lay.model[Reg.CURRENT_LIMIT].default or 0)
                               for lay in g.layouts]
            if "torque_limit" in (a.dtype.names or ()):
                a["torque_limit"] = 1023
    free_ids = [hw.joints[k].servo_id for k in idx]
    held_ids = [sid for sid in hw.ids if sid not in free_ids]
    poses: list[CapturedPose] = []
    try:
        stream.send(arrays)
        bus.torque(held_ids, True)
        bus.torque(free_ids, False)
        out(f"torque off on {names}; move them by hand")
        t0 = clock.now()
        t = t0
        pending = 0
        done = False
        while not done:
            t += period
            clock.sleep_until(t)
            stream.send(arrays)
            tel = stream.read()
            if continuous:
                pending = 1
            elif poll is not None:
                key = poll()
                if key is not None:
                    if key.lower().startswith("q"):
                        done = True
                    elif key in ("", "r"):
                        pending += 1
            elif keys is not None:
                key = next(keys, "q")
                if key.lower().startswith("q"):
                    done = True
                elif key in ("", "r"):
                    pending += 1
            if pending and np.all(tel.ok[idx]):
                pose = {n: round(float(tel.position_rad[k]), 3) for n, k in zip(names, idx,
                                                                                  strict=True)}
                poses.append(CapturedPose(clock.now() - t0, pose))
                if not continuous:
                    out(f"pose {len(poses)}: " + ", ".join(f"{n}={v:+.3f}"
                                                           for n, v in pose.items()))
                pending = 0
            if duration_s is not None and clock.now() - t0 >= duration_s:
                done = True
            if keys is None and poll is None and not continuous:
                raise HardwareError("capture needs keys, poll or continuous")
    finally:
        bus.torque_off_best_effort(hw.ids)
    return poses


def write_action(path: Path, name: str, poses: Sequence[CapturedPose], **kw: object) -> Path:
    path.write_text(action_text(name, poses, **kw), encoding="utf-8")  # type: ignore[arg-type]
    return path


def wall_time_keys(interval_s: float, count: int) -> Iterator[str]:
    """Key presses every ``interval_s`` (a scripted capture: testing, demos)."""
    for _ in range(count):
        time.sleep(interval_s)
        yield ""
    yield "q"


__all__ = ["CapturedPose", "action_text", "capture", "stdin_keys", "wall_time_keys",
           "write_action"]
