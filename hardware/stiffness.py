"""Measuring each joint's stiffness at several gains: the per-robot calibration (thesis 6.3.5).

Gravity on a stand is the known torque: per joint and P gain, the settled angle at a set point
gives ``K = tau_g(q) / (q - sp)``; ``stiffness_scale`` is the least-squares ratio of measured
to modelled K, written as ``aer-calibration/1`` TOML and applied by ``aer perform
--calibration`` (:func:`load_calibration`). A floating-base robot must hang on a stand: held
joints that leave their gravity-loaded hold stop it. docs/hardware.md, "Calibration".
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray
from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel.control_table import Family
from aer_robot.hardware.dynamixel.layout import servo_layout
from aer_robot.hardware.dynamixel.units import JointPulses, rad_to_pulses
from aer_robot.hardware.errors import HardwareError
from aer_robot.hardware.mapping import drives_for
from aer_robot.hardware.perform.clocks import Clock, MonotonicClock
from aer_robot.hardware.perform.prepare import GravityModel
from aer_robot.hardware.robot import RobotHardware
from aer_robot.hardware.stream_bus import StreamBus

FORMAT: Final = "aer-calibration/1"
Out = Callable[[str], None]


@dataclass
class JointCalibration:
    name: str
    stiffness_scale: float = 1.0
    damping_scale: float = 1.0
    samples: list[tuple[float, float, float]] = field(default_factory=list)
    test_angle_rad: float = 0.0
    gravity_nm: float = 0.0


@dataclass
class Calibration:
    robot: str
    joints: dict[str, JointCalibration]
    method: str = "gravity"
    created: str = ""

    def scales(self) -> dict[str, tuple[float, float]]:
        return {n: (j.stiffness_scale, j.damping_scale) for n, j in self.joints.items()}

    def to_toml(self) -> str:
        lines = [f'format = "{FORMAT}"', f'robot = "{self.robot}"',
                 f'method = "{self.method}"', f'created = "{self.created}"', ""]
        for name, j in self.joints.items():
            lines.append(f"[joint.{name}]")
            lines.append(f"stiffness_scale = {j.stiffness_scale:.6g}")
            lines.append(f"damping_scale = {j.damping_scale:.6g}")
            lines.append(f"test_angle_rad = {j.test_angle_rad:.6g}")
            lines.append(f"gravity_nm = {j.gravity_nm:.6g}")
            samples = ", ".join(f"[{p:g}, {k:.6g}, {m:.6g}]" for p, k, m in j.samples)
            lines.append(f"samples = [{samples}]  # [P gain, measured K, modelled K] N.m/rad")
            lines.append("")
        return "\n".join(lines)

    def write(self, path: Path) -> Path:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(self.to_toml(), encoding="utf-8")
        return path


def read_calibration(path: Path) -> Calibration:
    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise HardwareError(f"{path}: unreadable calibration ({exc})") from None
    if data.get("format") != FORMAT:
        raise HardwareError(f"{path}: not an {FORMAT} file")
    joints = {}
    for name, j in data.get("joint", {}).items():
        scale = float(j.get("stiffness_scale", 1.0))
        if not (math.isfinite(scale) and scale > 0):
            raise HardwareError(f"{path}: joint {name}: stiffness_scale {scale} must be > 0")
        joints[name] = JointCalibration(
            name=name, stiffness_scale=scale, damping_scale=float(j.get("damping_scale", 1.0)),
            samples=[(float(s[0]), float(s[1]), float(s[2])) for s in j.get("samples", [])],
            test_angle_rad=float(j.get("test_angle_rad", 0.0)),
            gravity_nm=float(j.get("gravity_nm", 0.0)))
    return Calibration(robot=str(data.get("robot", "")), joints=joints,
                       method=str(data.get("method", "")), created=str(data.get("created", "")))


def load_calibration(path: Path | None) -> dict[str, tuple[float, float]] | None:
    """The (stiffness, damping) scales per joint of a calibration file (None: no file)."""
    if path is None:
        return None
    return read_calibration(path).scales()


def default_calibration_path(robot: str) -> Path:
    return Path.home() / ".config" / "aer-robot" / "calibration" / f"{robot}.toml"


def loaded_angles(hw: RobotHardware, gravity: GravityModel, names: Sequence[str], *,
                margin_rad: float = 0.15, samples: int = 25) -> dict[str, tuple[float, float]]:
    """Per joint, (angle, gravity torque) where gravity loads it most inside its range,
    the other joints at rest."""
    rest = np.array([j.rest_rad for j in hw.joints])
    out = {}
    for name in names:
        j = hw.by_name(name)
        lo, hi = j.lower_rad + margin_rad, j.upper_rad - margin_rad
        if hi <= lo:
            lo = hi = 0.5 * (j.lower_rad + j.upper_rad)
        grid = np.linspace(lo, hi, samples)
        q = np.tile(rest, (samples, 1))
        q[:, j.index] = grid
        tau = gravity.torque(q)[:, j.index]
        k = int(np.argmax(np.abs(tau)))
        out[name] = (float(grid[k]), float(tau[k]))
    return out


def calibrate(bus: Bus, hw: RobotHardware, *, joints: Sequence[str] | None = None,
              gains: Sequence[int] = (200, 400, 800), settle_s: float = 1.5,
              approach_rad: float = 0.08, rate_hz: float | None = None,
              clock: Clock | None = None, min_gravity_fraction: float = 0.03,
              out: Out = print) -> Calibration:
    """Measure stiffness at ``gains`` on each joint (see the module docstring). The robot
    should be on a stand; only one joint moves at a time, the others hold their rest pose."""
    gravity = GravityModel(hw)
    if not gravity.ok:
        raise HardwareError(f"robot {hw.robot} has no MuJoCo model: the gravity method "
                            "needs one")
    clock = clock or MonotonicClock()
    floating = _floating_base(hw)
    if floating:
        out(f"{hw.robot} has a floating base: it must hang on a stand (held joints that leave "
            "their hold stop the calibration)")
    rate = rate_hz or hw.bus.control_rate_hz
    period = 1.0 / rate
    models = [j.model for j in hw.joints]
    stream = StreamBus(bus, models, hw.ids, direction=hw.direction,
                       zero_offset_rad=hw.zero_offset_rad)
    stream.check_servos()
    stream.setup(position_limits_rad=list(zip(hw.skeleton.theta_low_rad,
                                              hw.skeleton.theta_high_rad, strict=True)))
    drives = drives_for(models, [servo_layout(m) for m in models], hw.direction,
                        hw.zero_offset_rad)
    if joints is None:
        cands = [j.name for j in hw.joints if j.model.family is not Family.AX]
    else:
        cands = list(joints)
    angles = loaded_angles(hw, gravity, cands)
    chosen = [n for n in cands if abs(angles[n][1]) >= min_gravity_fraction
              * hw.by_name(n).model.motor.stall_torque_nm]
    skipped = sorted(set(cands) - set(chosen))
    if skipped:
        out(f"skipped (gravity too small to measure): {skipped}")
    arrays = stream.command_arrays()
    members = [np.array(g.members) for g in stream.groups]
    rest = np.array([j.rest_rad for j in hw.joints])
    hold_k = 8.0  # N.m/rad for the joints that do not move
    hold_p = np.array([min(round(hold_k / d.stiffness_per_gain()), 16383)
                       if d.model.family is not Family.AX else 32 for d in drives])
    units = JointPulses.of(models)
    hold_nm_per_rad = np.array([d.stiffness_per_gain() * p if d.model.family is not Family.AX
                                else math.nan for d, p in zip(drives, hold_p, strict=True)])

    def command(q: FloatArray, p_gain: NDArray[np.int64]) -> None:
        pulses = rad_to_pulses(q, units, direction=hw.direction, zero_offset_rad=hw.zero_offset_rad)
        for a, mem, g in zip(arrays, members, stream.groups, strict=True):
            a["goal_position"] = pulses[mem]
            if g.layout.model.family is Family.X:
                a["p_gain"] = p_gain[mem]
                a["d_gain"] = 0
                a["effort"] = [885 if lay.effort_register != "goal_current"
                               else (lay.model["current_limit"].default or 0)
                               for lay in g.layouts]
            elif g.layout.model.family is Family.MX1:
                a["p_gain"] = p_gain[mem]
                a["torque_limit"] = 1023
            else:
                a["cw_slope"] = 32
                a["ccw_slope"] = 32
                a["torque_limit"] = 1023
        stream.send(arrays)

    t = clock.now()

    def run(q: FloatArray, p_gain: NDArray[np.int64], seconds: float, *,
            measuring: bool = False) -> FloatArray:
        nonlocal t
        meas = []
        n = max(round(seconds * rate), 1)
        for k in range(n):
            t += period
            clock.sleep_until(t)
            command(q, p_gain)
            tel = stream.read()
            if k >= int(0.8 * n) and np.all(tel.ok):
                meas.append(tel.position_rad.copy())
        if not meas:
            raise HardwareError("no telemetry while calibrating")
        q_eq = np.asarray(np.mean(meas, axis=0), dtype=np.float64)
        if floating and measuring:
            _check_held(hw, gravity, q, q_eq, p_gain, hold_p, hold_nm_per_rad)
        return q_eq

    result: dict[str, JointCalibration] = {}
    tel = stream.read()
    q_now = tel.position_rad if np.all(tel.ok) else rest
    try:
        command(q_now, hold_p)
        stream.torque(True)
        run(rest, hold_p, settle_s)
        for name in chosen:
            j = hw.by_name(name)
            angle, _ = angles[name]
            d = drives[j.index]
            cal = JointCalibration(name=name, test_angle_rad=angle)
            ratios = []
            for p in gains:
                pg = hold_p.copy()
                pg[j.index] = p
                q_sp = rest.copy()
                q_sp[j.index] = angle
                eq = []
                for side in (1.0, -1.0):
                    q_pre = q_sp.copy()
                    q_pre[j.index] = angle + side * approach_rad
                    run(q_pre, pg, 0.4 * settle_s)
                    eq.append(run(q_sp, pg, settle_s, measuring=True))
                q_eq = 0.5 * (eq[0] + eq[1])
                tau = float(gravity.torque(q_eq)[0, j.index])
                defl = float(q_eq[j.index] - angle)
                k_model = d.stiffness_per_gain() * p
                if abs(defl) < 1e-4:
                    continue
                k_meas = tau / defl
                if floating and k_meas <= 0:
                    raise _not_on_a_stand(hw, f"{name} measured a negative stiffness "
                                          f"({k_meas:.3g} N.m/rad at P gain {p})")
                cal.samples.append((float(p), k_meas, k_model))
                cal.gravity_nm = tau
                if k_meas > 0:
                    ratios.append((k_meas, k_model))
            if ratios:
                km = np.array(ratios)
                cal.stiffness_scale = float(np.sum(km[:, 0] * km[:, 1]) / np.sum(km[:, 1] ** 2))
            out(f"{name}: stiffness scale {cal.stiffness_scale:.3f} from "
                f"{len(cal.samples)} gains at {math.degrees(angle):.0f} deg")
            result[name] = cal
            run(rest, hold_p, 0.4 * settle_s)
    finally:
        bus.torque_off_best_effort(hw.ids)
    return Calibration(robot=hw.robot, joints=result,
                       created=datetime.now(UTC).isoformat(timespec="seconds"))


#: a held joint further (rad) than this plus half its expected deflection from where gravity
#: and its hold gain put it: the base moved (on a stand: 0.004-0.013 rad on the emulator)
HELD_TOLERANCE_RAD: Final = 0.05


def _floating_base(hw: RobotHardware) -> bool:
    from aer_robot.sim.models import load_robot_model

    return load_robot_model(hw.config).floating_base


def _not_on_a_stand(hw: RobotHardware, what: str) -> HardwareError:
    return HardwareError(
        f"{hw.robot} has a floating base and {what}: the base is not fixed (on the floor or "
        "falling). Hang the robot on a stand (the emulated bus: --base stand, its default) "
        "and calibrate again")


def _check_held(hw: RobotHardware, gravity: GravityModel, q_cmd: FloatArray,
                q_eq: FloatArray, p_gain: NDArray[np.int64], hold_p: NDArray[np.int64],
                hold_nm_per_rad: FloatArray) -> None:
    """On a floating base the gravity model assumes the base at its standing pose (on a
    stand): each held joint must settle where its hold gain and that gravity put it."""
    held = (p_gain == hold_p) & np.isfinite(hold_nm_per_rad)
    sag = gravity.torque(q_eq)[0] / np.where(held, hold_nm_per_rad, 1.0)
    off = np.where(held, np.abs(q_eq - q_cmd - sag) - 0.5 * np.abs(sag), 0.0)
    k = int(np.argmax(off))
    if off[k] > HELD_TOLERANCE_RAD:
        raise _not_on_a_stand(hw, f"held joint {hw.joints[k].name} settled "
                              f"{math.degrees(abs(q_eq[k] - q_cmd[k] - sag[k])):.0f} deg from "
                              f"where gravity and its hold put it ({math.degrees(sag[k]):.0f} "
                              "deg of sag)")


__all__ = [
    "FORMAT",
    "Calibration",
    "JointCalibration",
    "calibrate",
    "default_calibration_path",
    "load_calibration",
    "loaded_angles",
    "read_calibration",
]
