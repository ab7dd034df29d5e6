"""Watching the telemetry every cycle (the servo's own limits around thesis 7.5's control
step): findings, their limits and actions (docs/hardware.md, "Performing")."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from aer_robot.hardware.dynamixel.control_table import (
    HW_ELECTRICAL_SHOCK,
    HW_ENCODER,
    HW_INPUT_VOLTAGE,
    HW_OVERHEATING,
    HW_OVERLOAD,
    Family,
)
from aer_robot.hardware.robot import RobotHardware
from aer_robot.hardware.stream_bus import StreamBus
from aer_robot.hardware.telemetry_decode import Telemetry

ACTIONS: Final = ("warn", "hold", "stop")


@dataclass(frozen=True)
class Finding:
    kind: str
    action: str
    servo_ids: tuple[int, ...]
    message: str


@dataclass
class WatchLimits:
    """Margins below each servo's Temperature Limit (degC) and other thresholds."""

    warn_margin_c: float = 10.0
    hold_margin_c: float = 5.0
    stop_margin_c: float = 2.0
    predict_horizon_s: float = 60.0
    voltage_warn_margin_v: float = 0.3
    load_warn_fraction: float = 0.95
    load_warn_s: float = 1.0
    max_comm_failures: int = 10
    hold_timeout_s: float = 10.0
    actions: dict[str, str] = field(default_factory=dict)  # kind -> action override


HW_BITS: Final = {HW_INPUT_VOLTAGE: "input voltage", HW_OVERHEATING: "overheating",
                  HW_ENCODER: "motor encoder", HW_ELECTRICAL_SHOCK: "electrical shock",
                  HW_OVERLOAD: "overload"}


class Watch:
    """The per-cycle checks of the module docstring; :meth:`check` returns findings."""

    def __init__(self, hw: RobotHardware, stream: StreamBus, limits: WatchLimits, rate_hz: float,
                 temperature_limit_c: Sequence[float], voltage_limits_v: Sequence[tuple[float,
                                                                                      float]]
                 ) -> None:
        self.hw = hw
        self.stream = stream
        self.limits = limits
        self.period = 1.0 / rate_hz
        self.temp_limit = np.asarray(temperature_limit_c, dtype=np.float64)
        self.vmin = np.array([v[0] for v in voltage_limits_v])
        self.vmax = np.array([v[1] for v in voltage_limits_v])
        models = [j.model for j in hw.joints]
        self.r_th = np.array([m.thermal.thermal_resistance_k_per_w for m in models])
        self.tau_th = np.array([m.thermal.time_constant_s for m in models])
        self.ambient = np.array([m.thermal.ambient_c for m in models])
        self.resistance = np.array([m.motor.resistance_ohm for m in models])
        self.stall_i = np.array([m.motor.stall_current_a for m in models])
        self.has_current = np.array([m.current_unit_a is not None and m.family is Family.X
                                     for m in models])
        self.ids = np.array(hw.ids)
        self.comm_failures = 0
        self.missing_ids: tuple[int, ...] = ()  # servos missing from the last telemetry
        self.load_s = np.zeros(hw.n)
        self.warned: set[tuple[str, int]] = set()
        self.last: Telemetry | None = None

    def diagnose(self, finding: Finding) -> Finding:
        """Name the servos that no longer answer a ping in a ``comm_lost`` finding: only
        those whose telemetry was missing, and only if several pings in a row fail (a
        healthy servo whose one ping was lost on a loaded machine is not named)."""
        dead = self.stream.unresponsive(self.missing_ids)
        return Finding(finding.kind, finding.action, tuple(dead),
                       finding.message.rsplit(";", 1)[0]
                       + f"; servos not answering a ping: {dead or 'none'}")

    def _act(self, kind: str, default: str) -> str:
        return self.limits.actions.get(kind, default)

    def check(self, tel: Telemetry, *, diagnose: bool = True) -> list[Finding]:
        """The findings of one cycle's telemetry; ``diagnose=False`` leaves the ping of a
        lost bus to the caller (:meth:`diagnose`: it must not run while a read is in
        flight)."""
        lim = self.limits
        out: list[Finding] = []
        ok = tel.ok
        if not np.all(ok):
            self.comm_failures += 1
            missing = tuple(int(i) for i in self.ids[~ok])
            self.missing_ids = missing
            if self.comm_failures >= lim.max_comm_failures:
                dead = self.stream.unresponsive(missing) if diagnose else []
                out.append(Finding("comm_lost", self._act("comm_lost", "stop"), tuple(dead),
                                   f"telemetry missing for {self.comm_failures} cycles; "
                                   f"servos not answering a ping: {dead or 'none'}"))
            else:
                out.append(Finding("telemetry_missing", self._act("telemetry_missing", "warn"),
                                   missing, f"no telemetry this cycle from {len(missing)} "
                                   f"servo(s) (SDK result {tel.result}); keeping the last"))
        else:
            self.comm_failures = 0
        if not np.any(ok):
            return out
        err = np.where(ok, tel.hw_error, 0)
        if np.any(err > 0):
            bad = np.nonzero(err > 0)[0]
            words = {int(self.ids[j]): [n for b, n in HW_BITS.items() if int(err[j]) & b]
                     for j in bad}
            out.append(Finding("hardware_error", self._act("hardware_error", "stop"),
                               tuple(int(self.ids[j]) for j in bad),
                               f"hardware error status: {words}"))
        off = ok & (tel.torque_enabled == 0)
        if np.any(off):
            out.append(Finding("torque_lost", self._act("torque_lost", "stop"),
                               tuple(int(i) for i in self.ids[off]),
                               "torque switched off by the servo (reboot, brown-out or "
                               "shutdown)"))
        temp = np.where(ok, tel.temperature_c, np.nan)
        for margin, kind, act in ((lim.stop_margin_c, "overheat_stop", "stop"),
                                  (lim.hold_margin_c, "overheat_hold", "hold"),
                                  (lim.warn_margin_c, "overheat_warn", "warn")):
            hot = temp >= self.temp_limit - margin
            if np.any(hot):
                out.append(Finding(kind, self._act(kind, act),
                                   tuple(int(i) for i in self.ids[hot]),
                                   f"temperature {np.nanmax(temp[hot]):.0f} degC within "
                                   f"{margin:g} degC of the limit"))
                break
        # predictive: the thermal model from the present current (pypot #132)
        amps = np.where(self.has_current, np.abs(tel.load), np.abs(tel.load) * self.stall_i)
        t_ss = self.ambient + amps ** 2 * self.resistance * self.r_th
        pred = t_ss + (temp - t_ss) * np.exp(-lim.predict_horizon_s / self.tau_th)
        risky = ok & (pred >= self.temp_limit) & (temp < self.temp_limit - lim.warn_margin_c)
        if np.any(risky):
            j = int(np.nonzero(risky)[0][0])
            with np.errstate(divide="ignore", invalid="ignore"):
                frac = (self.temp_limit[j] - t_ss[j]) / (temp[j] - t_ss[j])
                eta = -self.tau_th[j] * math.log(frac) if 0 < frac < 1 else float("nan")
            out.append(Finding("overheat_predicted", self._act("overheat_predicted", "warn"),
                               tuple(int(i) for i in self.ids[risky]),
                               f"at the present current, servo {int(self.ids[j])} reaches "
                               f"its temperature limit in about {eta:.0f} s"))
        volts = np.where(ok, tel.voltage_v, np.nan)
        low = volts < self.vmin
        if np.any(low):
            out.append(Finding("undervoltage", self._act("undervoltage", "stop"),
                               tuple(int(i) for i in self.ids[low]),
                               f"input voltage {np.nanmin(volts[low]):.1f} V below the limit"))
        elif np.any(volts < self.vmin + lim.voltage_warn_margin_v):
            sel = volts < self.vmin + lim.voltage_warn_margin_v
            out.append(Finding("voltage_low", self._act("voltage_low", "warn"),
                               tuple(int(i) for i in self.ids[sel]),
                               f"input voltage {np.nanmin(volts[sel]):.1f} V near the limit"))
        frac = np.where(self.has_current, np.abs(tel.load) / self.stall_i, np.abs(tel.load))
        heavy = ok & (frac >= lim.load_warn_fraction)
        self.load_s = np.where(heavy, self.load_s + self.period, 0.0)
        if np.any(self.load_s >= lim.load_warn_s):
            sel = self.load_s >= lim.load_warn_s
            out.append(Finding("overload_risk", self._act("overload_risk", "warn"),
                               tuple(int(i) for i in self.ids[sel]),
                               f"load at the limit for {lim.load_warn_s:g} s"))
        self.last = tel
        return out


__all__ = ["ACTIONS", "HW_BITS", "Finding", "Watch", "WatchLimits"]
