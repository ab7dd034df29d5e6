"""Bench rigs for tests (not imported by production code): a small robot config, action file
and scene written on the fly, and the streamer's options for a loaded machine.

A rig is a handful of servos on a bench (no MuJoCo model, fixed base). :func:`write_rig`
writes ``NAME.toml`` (docs/formats.md "Robot configs"), ``NAME.act`` (one action, ``swing``,
every joint out and back to zero) and ``NAME.scene``. :data:`TEST_REPLY_TIMEOUT_S`,
:data:`TEST_WATCHDOG_S` and :func:`emulated_bus_options` keep tests on the emulated bus
far above any host pause (docs/hardware.md, "Tests on a loaded machine").
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

if TYPE_CHECKING:
    from aer_robot.hardware.perform import PerformOptions

#: how long past its wire time a reply may come in tests (``Bus(reply_timeout_s=...)``):
#: seconds, where the SDK allows 34 ms. A reply on its way is never lost to a pause of the
#: host or the bus; a reply the emulator drops costs this long, so a test that loses
#: replies on purpose keeps the SDK's timeout and asserts only what extra losses cannot
#: change.
TEST_REPLY_TIMEOUT_S: Final = 2.0
#: the bus watchdog of tests that are not about it: the longest a servo allows
#: (127 x 20 ms). It runs on the wall clock, and the streamer's 0.1 s trips whenever the
#: test process is descheduled for longer.
TEST_WATCHDOG_S: Final = 2.54


def emulated_bus_options(**kw: Any) -> PerformOptions:
    """:class:`~aer_robot.hardware.perform.PerformOptions` for a test on the emulated bus: ``kw``,
    with :data:`TEST_WATCHDOG_S` and :data:`TEST_REPLY_TIMEOUT_S` unless given."""
    from aer_robot.hardware.perform import PerformOptions

    kw.setdefault("watchdog_s", TEST_WATCHDOG_S)
    kw.setdefault("reply_timeout_s", TEST_REPLY_TIMEOUT_S)
    return PerformOptions(**kw)


def write_rig(directory: Path, models: Sequence[str] = ("XM430-W350", "XM430-W350",
                                                        "XL430-W250"), *,
              name: str = "rig", protocol: int = 2, baud_bps: int = 1_000_000,
              rate_hz: float = 100.0, tension_nm: float | None = None,
              swing_rad: float = 0.5, move_s: float = 0.5, hold_s: float = 0.0,
              first_id: int = 1) -> tuple[Path, Path]:
    """Write a rig of ``models`` (joint ``jK`` on ID ``first_id + K``); returns
    (robot TOML, scene). ``tension_nm`` sets the swing's tension in N.m/rad."""
    directory.mkdir(parents=True, exist_ok=True)
    joints = []
    for k, model in enumerate(models):
        joints.append(f"""
[[joint]]
name = "j{k}"
segment = "arm"
zone = "arms"
lower_rad = -1.5
upper_rad = 1.5
rest_rad = 0.0
servo_id = {first_id + k}
servo_model = "{model}"
direction = {1 if k % 2 == 0 else -1}
zero_offset_rad = {0.05 * k:.2f}
""")
    toml = f"""# a bench rig of {len(models)} servos (aer_robot.hardware.testing.write_rig)
[robot]
name = "{name}"
floating_base = false
setpoint_margin_rad = 0.1

[bus]
protocol = {protocol}
baud_bps = {baud_bps}
return_delay_us = 0
control_rate_hz = {rate_hz}

[tension]
default_tension_nm_per_rad = 4.0
thesis_tension_unit_nm_per_rad = 0.03
default_damping_ratio = 0.1

[segments]
base = ""
arm = "base"
""" + "".join(joints)
    robot = directory / f"{name}.toml"
    robot.write_text(toml, encoding="utf-8")
    tension = f"SetTension ABS {tension_nm} nm\n" if tension_nm is not None else ""
    poses = []
    for sign in (1.0, -0.6, 0.0):
        dofs = "\n".join(f"dof j{k} {sign * swing_rad * (1 if k % 2 == 0 else -1):.3f}"
                         for k in range(len(models)))
        hold = f"SetHoldTime ABS {hold_s}\n" if hold_s else ""
        poses.append(f"<Pose>\nSetDuration ABS {move_s}\n{hold}{dofs}\n</Pose>")
    act = f"<Action> swing\n{tension}" + "\n".join(poses) + "\n</Action>\n"
    (directory / f"{name}.act").write_text(act, encoding="utf-8")
    scene = directory / f"{name}.scene"
    scene.write_text(f"robot {robot}\nactions {name}.act\ntrack arms\n  0.0 swing\n",
                     encoding="utf-8")
    return robot, scene


__all__ = ["TEST_REPLY_TIMEOUT_S", "TEST_WATCHDOG_S", "emulated_bus_options", "write_rig"]
