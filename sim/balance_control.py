"""The kinematic balance controller as a reactive controller of the rehearsal (5.3, 7.5).

Each control step it asks :class:`sim.shape.balance.KinematicBalanceController` for the
lower-body angles that keep the COM projection at the plan's balance point
(``balance_x_m``, ``balance_y_m``, ``dominant_foot``) and returns them as ControlParams
(7.5). In dynamic mode it keeps the plan's stiffness and gravity compensation and only moves
the equilibrium (docs/rehearsal.md, "Lower body, balance and sticky ground").
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aer_robot.actuator import isoangle_gains
from aer_robot.brep import BRep, ControlParam
from sim.models import RobotModel
from sim.rehearsal import SimState
from sim.shape.balance import KinematicBalanceController

FloatArray = NDArray[np.float64]
SIGNALS = ("balance_x_m", "balance_y_m", "dominant_foot")


class BalanceReactive:
    """A ReactiveController running the kinematic balance on the lower body."""

    def __init__(self, brep: BRep, robot: str | Path | RobotModel, *,
                 control_rate_hz: float = 500.0, gain_per_s: float = 6.0,
                 update_rate_hz: float = 50.0) -> None:
        self.brep = brep
        self.ctl = KinematicBalanceController(robot, gain_per_s=gain_per_s)
        sk = brep.skeleton
        self.legs = [d.name for d in sk.dofs if d.zone == "lower_body"]
        self.leg_index = np.array([sk.dof_index_map[n] for n in self.legs], dtype=np.int64)
        self.dt_s = 1.0 / control_rate_hz
        n = int(np.ceil(brep.duration_s * control_rate_hz)) + 2
        self._t = np.arange(n) * self.dt_s
        s = brep.sample(self._t)
        self._q = s.value[:, : s.n_dofs]
        self._tension = s.tension
        self._damping = s.damping
        self._sig = {name: (s.column(name) if name in s.tracks else np.zeros(n))
                     for name in SIGNALS}
        self._lo = sk.theta_low_rad
        self._hi = sk.theta_high_rad
        self._last_t: float | None = None
        self._period_s = 1.0 / update_rate_hz
        self._cached: dict[str, ControlParam] = {}
        self.ctl.reset()

    def _row(self, t_s: float) -> int:
        return int(min(max(round(t_s / self.dt_s), 0), self._t.size - 1))

    def before_step(self, t_s: float, state: SimState) -> Mapping[str, ControlParam] | None:
        # the leg commands are refreshed at update_rate_hz (the balance loop is far slower
        # than the servo loop) and held in between
        if self._last_t is not None and t_s - self._last_t < self._period_s - 1e-9:
            return self._cached
        k = self._row(t_s)
        q_plan = self._q[k]
        signals = {name: float(v[k]) for name, v in self._sig.items()}
        # the kinematic simulator calls once per frame, the dynamic one once per control step
        dt = self.dt_s if self._last_t is None else max(t_s - self._last_t, 0.0)
        self._last_t = t_s
        angles = self.ctl.step(state.data, q_plan, signals, dt)
        out: dict[str, ControlParam] = {}
        n_d = q_plan.size
        for name, j in zip(self.legs, self.leg_index, strict=True):
            if name not in angles:
                continue
            q_b = float(angles[name])
            lo, hi = float(self._lo[j]), float(self._hi[j])
            q_b = min(max(q_b, lo + 1e-6), hi - 1e-6)
            if state.planned_ctrl is not None:
                u0 = float(state.planned_ctrl[j])
                big_k = -float(state.planned_ctrl[n_d + j])
                kd = -float(state.planned_ctrl[2 * n_d + j])
                u_new = u0 + big_k * (q_b - float(q_plan[j]))
                k_high = float(np.clip((u_new - big_k * lo) / (hi - lo), 0.0, big_k))
                k_low = big_k - k_high
            else:
                t = float(self._tension[k, j])
                kl, kh = isoangle_gains(q_b, t, lo, hi)
                k_low, k_high, kd = float(kl), float(kh), float(self._damping[k, j])
            out[name] = ControlParam(q_b, k_low, k_high, kd, lo, hi)
        self._cached = out
        return out


def balance_controllers(brep: BRep, robot: Any, mode: str = "dynamic"
                        ) -> list[BalanceReactive]:
    """The balance controller for a dynamic rehearsal of a robot with legs and balance
    signals, else none. (The kinematic simulator replays the plan, whose poses the shape
    solver already balanced by direct search, 5.3.)"""
    sk = brep.skeleton
    if mode != "dynamic" or "balance_x_m" not in sk.signal_names or not any(
            d.zone == "lower_body" for d in sk.dofs):
        return []
    return [BalanceReactive(brep, robot)]
