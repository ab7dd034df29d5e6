"""The control signal generator: a plan at the control rate -> per-DOF commands (thesis 7.5).

Fig 7.3's step for the whole plan at once, vectorised, before the physics loop:
:func:`plan_schedule` samples the BRep at every control step with each transition's ends
and progress, :func:`generate_commands` solves the gains per DOF and compensation method
(:mod:`aer_robot.sim.actuators`) and applies ControlParam overrides, and :class:`Commands` holds kL,
kH, kd and the PD terms the MuJoCo actuators take (eq 6.28). docs/rehearsal.md has more.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from aer_robot.actuator import isoangle_gains
from aer_robot.arrays import FloatArray, IndexArray
from aer_robot.brep import BRep, ControlParam, Samples
from aer_robot.sim.actuators import Compensation, GainSpace, transition_gains
from aer_robot.sim.errors import SimError, bad_argument
from aer_robot.skeleton import Skeleton


@dataclass(frozen=True)
class Moves:
    """The transitions (elements with a duration) of every DOF track, one row each.

    ``i0``/``i1`` bound the control steps ``[i0, i1)`` during which the DOF moves; angles in
    rad, tensions in N.m/rad, times in s.
    """

    dof: IndexArray
    start_s: FloatArray
    end_s: FloatArray
    value_start_rad: FloatArray
    value_end_rad: FloatArray
    tension_start: FloatArray
    tension_end: FloatArray
    i0: IndexArray
    i1: IndexArray

    @property
    def n(self) -> int:
        return int(self.dof.size)


@dataclass(frozen=True)
class PlanSchedule:
    """The plan at every control step: arrays (n_steps, n_dofs) unless noted.

    ``value_rad``, ``tension`` (N.m/rad), ``damping`` (N.m.s/rad) come from ``BRep.sample``;
    ``signals`` is (n_steps, n_signals). ``move`` is the row in ``moves`` of the transition a
    DOF is in at that step (-1 while holding), ``progress`` the transition curve's progress
    then (NaN while holding), and ``offset_rad`` the offset curves' contribution to the value
    (value minus the transition's own interpolation).
    """

    times_s: FloatArray
    samples: Samples
    value_rad: FloatArray
    tension: FloatArray
    damping: FloatArray
    signals: FloatArray
    move: NDArray[np.int64]
    progress: FloatArray
    offset_rad: FloatArray
    moves: Moves

    @property
    def n_steps(self) -> int:
        return int(self.times_s.size)


def plan_schedule(brep: BRep, times_s: FloatArray) -> PlanSchedule:
    """Sample ``brep`` at ``times_s`` (sorted, s) and tabulate its transitions (see module)."""
    t = np.asarray(times_s, dtype=np.float64)
    if t.ndim != 1 or t.size == 0 or np.any(np.diff(t) <= 0):
        raise bad_argument("times_s", f"array of shape {t.shape}",
                           "a non-empty increasing 1-D array")
    sk = brep.skeleton
    n_d = len(sk.dofs)
    samples = brep.sample(t)
    value = np.ascontiguousarray(samples.value[:, :n_d])
    n = t.size
    move = np.full((n, n_d), -1, dtype=np.int64)
    progress = np.full((n, n_d), np.nan)
    base = value.copy()

    rows: list[tuple[int, float, float, float, float, int, int]] = []
    curves = []
    for j, name in enumerate(sk.dof_names):
        for e in brep.tracks[name]:
            if e.duration_s <= 0:
                continue
            v0 = brep.start_value(e)
            v1 = v0 if e.value is None else e.value
            end = e.start_s + e.duration_s
            i0 = int(np.searchsorted(t, e.start_s, side="left"))
            i1 = int(np.searchsorted(t, end, side="left"))
            rows.append((j, e.start_s, end, v0, v1, i0, i1))
            curves.append(e.curve)
    if rows:
        arr = np.array([r[:5] for r in rows], dtype=np.float64)
        idx = np.array([r[5:] for r in rows], dtype=np.intp)
        at = brep.sample(np.concatenate((arr[:, 1], arr[:, 2])))
        n_m = len(rows)
        dof = arr[:, 0].astype(np.intp)
        tension_start = at.tension[np.arange(n_m), dof]
        tension_end = at.tension[n_m + np.arange(n_m), dof]
        moves = Moves(dof=dof, start_s=arr[:, 1], end_s=arr[:, 2], value_start_rad=arr[:, 3],
                      value_end_rad=arr[:, 4], tension_start=tension_start,
                      tension_end=tension_end, i0=idx[:, 0], i1=idx[:, 1])
        # one progress evaluation per distinct curve over all its moves' samples (the
        # elementwise root of 6.4 gives each sample what a call per move gave)
        by_curve: dict[tuple[float, float, float, float], list[int]] = {}
        for m, curve in enumerate(curves):
            if int(moves.i1[m]) > int(moves.i0[m]):
                by_curve.setdefault(curve.as_tuple(), []).append(m)
        for ms in by_curve.values():
            spans = [(int(moves.i0[m]), int(moves.i1[m])) for m in ms]
            tn = np.concatenate([(t[a:z] - moves.start_s[m]) / (moves.end_s[m] - moves.start_s[m])
                                 for m, (a, z) in zip(ms, spans, strict=True)])
            p_all = curves[ms[0]].progress(tn)
            at_i = 0
            for m, (a, z) in zip(ms, spans, strict=True):
                p = p_all[at_i:at_i + z - a]
                at_i += z - a
                j = int(moves.dof[m])
                move[a:z, j] = m
                progress[a:z, j] = p
                base[a:z, j] = moves.value_start_rad[m] + (
                    moves.value_end_rad[m] - moves.value_start_rad[m]) * p
    else:
        empty_f = np.zeros(0)
        empty_i = np.zeros(0, dtype=np.intp)
        moves = Moves(empty_i, empty_f, empty_f, empty_f, empty_f, empty_f, empty_f, empty_i,
                      empty_i)
    return PlanSchedule(
        times_s=t, samples=samples, value_rad=value,
        tension=np.ascontiguousarray(samples.tension),
        damping=np.ascontiguousarray(samples.damping),
        signals=np.ascontiguousarray(samples.value[:, n_d:]), move=move, progress=progress,
        offset_rad=value - base, moves=moves,
    )


@dataclass(frozen=True)
class Commands:
    """Per control step and DOF (arrays (n_steps, n_dofs)): the antagonistic gains kL, kH
    (N.m/rad), damping kd (N.m.s/rad) and set points thL, thH (rad) the actuators apply.
    Arrays are writable: the simulator updates rows for sampled torques and overrides."""

    k_low: FloatArray
    k_high: FloatArray
    k_damping: FloatArray
    theta_low_rad: FloatArray
    theta_high_rad: FloatArray
    overridden: NDArray[np.bool_]

    @property
    def stiffness(self) -> FloatArray:
        """K = kL + kH (eq 6.26), N.m/rad."""
        return np.asarray(self.k_low + self.k_high)

    @property
    def bias_nm(self) -> FloatArray:
        """u0 = kL thL + kH thH, N.m: tau = u0 - K q - kd qdot (eqs 6.23-6.28)."""
        return np.asarray(self.k_low * self.theta_low_rad + self.k_high * self.theta_high_rad)

    def set_override(self, step: int, dof: int, cp: ControlParam) -> None:
        """Write a ControlParam into one step of one DOF (7.2)."""
        self.k_low[step, dof] = cp.k_low
        self.k_high[step, dof] = cp.k_high
        self.k_damping[step, dof] = cp.k_damping
        self.theta_low_rad[step, dof] = cp.theta_low
        self.theta_high_rad[step, dof] = cp.theta_high
        self.overridden[step, dof] = True


def resolve_compensation(
    skeleton: Skeleton, spec: Mapping[str, Compensation | str] | None, *, floating_base: bool,
) -> tuple[Compensation, ...]:
    """Per DOF compensation from ``spec``: keys are DOF names, zone names (``lower_body``,
    ``torso``, ``arms``, ``head``) or ``"*"``; a DOF name beats its zone, which beats ``"*"``.
    Default: ``SAMPLING`` for the lower body of a floating-base robot (stance legs under
    changing ground forces, 6.2.7), ``PREDICTIVE`` elsewhere."""
    given = dict(spec or {})
    known = set(skeleton.dof_names) | {d.zone for d in skeleton.dofs} | {"*"}
    parsed: dict[str, Compensation] = {}
    for key, val in given.items():
        if key not in known:
            raise bad_argument(f"compensation[{key!r}]", val,
                               "a key that is a DOF name, a zone or '*'")
        try:
            parsed[key] = Compensation(val)
        except ValueError:
            raise bad_argument(f"compensation[{key!r}]", val,
                               f"one of {[c.value for c in Compensation]}") from None
    out = []
    for d in skeleton.dofs:
        default = (Compensation.SAMPLING if floating_base and d.zone == "lower_body"
                   else Compensation.PREDICTIVE)
        out.append(parsed.get(d.name, parsed.get(d.zone, parsed.get("*", default))))
    return tuple(out)


TorqueAt = Callable[[FloatArray], FloatArray]


def generate_commands(
    schedule: PlanSchedule, skeleton: Skeleton, methods: tuple[Compensation, ...],
    torque_planned_nm: FloatArray, torque_at: TorqueAt, *,
    space: GainSpace = GainSpace.ANTAGONISTIC,
    control_params: Mapping[tuple[str, int], ControlParam] | None = None,
    tension_floor: FloatArray | None = None,
) -> Commands:
    """Gains for every control step and DOF (vectorised; see the module docstring).

    Args:
        schedule: the plan at the control rate (:func:`plan_schedule`).
        skeleton: the plan's skeleton (set points, DOF order).
        methods: per DOF compensation (:func:`resolve_compensation`).
        torque_planned_nm: external torque at the planned configuration per step,
            (n_steps, n_dofs) N.m (:func:`aer_robot.sim.actuators.external_torque_rne` along the
            plan).
        torque_at: the same external torque at arbitrary times, ``(m,) -> (m, n_dofs)``, for
            the start and end of each transition (predictive method).
        space: where transitions interpolate (6.2.5).
        control_params: the BRep's per-step overrides, keyed (track, control step).
        tension_floor: optional per-DOF minimum tension (N.m/rad) (the stance hold).
    """
    n, n_d = schedule.value_rad.shape
    if torque_planned_nm.shape != (n, n_d) or len(methods) != n_d:
        raise SimError(f"generate_commands: torque {torque_planned_nm.shape}, {len(methods)} "
                       f"methods for a schedule of shape {(n, n_d)}")
    lo = skeleton.theta_low_rad
    hi = skeleton.theta_high_rad
    meth = np.array([str(m) for m in methods])
    passive = meth == Compensation.PASSIVE.value
    linear_path = passive | (meth == Compensation.PREDICTIVE.value)
    tension = schedule.tension
    if tension_floor is not None:
        tension = np.maximum(tension, tension_floor[None, :])
    tau = np.where(passive[None, :], 0.0, torque_planned_nm)
    k_low, k_high = isoangle_gains(schedule.value_rad, tension, lo, hi, tau)
    k_low = np.ascontiguousarray(k_low)
    k_high = np.ascontiguousarray(k_high)

    mv = schedule.moves
    if mv.n:
        sel = (schedule.move >= 0) & linear_path[None, :]
        ii, jj = np.nonzero(sel)
        if ii.size:
            m = schedule.move[ii, jj]
            ends = torque_at(np.concatenate((mv.start_s, mv.end_s)))
            tau0 = ends[np.arange(mv.n), mv.dof]
            tau1 = ends[mv.n + np.arange(mv.n), mv.dof]
            tau0 = np.where(passive[mv.dof], 0.0, tau0)
            tau1 = np.where(passive[mv.dof], 0.0, tau1)
            t0, t1 = mv.tension_start, mv.tension_end
            if tension_floor is not None:
                t0 = np.maximum(t0, tension_floor[mv.dof])
                t1 = np.maximum(t1, tension_floor[mv.dof])
            kl, kh = transition_gains(
                schedule.progress[ii, jj], tension[ii, jj], mv.value_start_rad[m],
                mv.value_end_rad[m], t0[m], t1[m], tau0[m], tau1[m], lo[jj], hi[jj],
                space=space, offset_rad=schedule.offset_rad[ii, jj],
            )
            k_low[ii, jj] = kl
            k_high[ii, jj] = kh
    damping = schedule.damping
    if tension_floor is not None:
        # keep the plan's damping ratio where the floor raised the tension (6.3.6)
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.where(schedule.tension > 0, damping / schedule.tension,
                             skeleton.default_damping_ratio)
        damping = np.where(tension > schedule.tension, ratio * tension, damping)
    cmd = Commands(
        k_low=k_low, k_high=k_high, k_damping=np.array(damping, dtype=np.float64),
        theta_low_rad=np.ascontiguousarray(np.broadcast_to(lo, (n, n_d))),
        theta_high_rad=np.ascontiguousarray(np.broadcast_to(hi, (n, n_d))),
        overridden=np.zeros((n, n_d), dtype=bool),
    )
    for (track, step), cp in (control_params or {}).items():
        if 0 <= step < n and track in skeleton.dof_index_map:
            cmd.set_override(step, skeleton.dof_index_map[track], cp)
    return cmd


__all__ = [
    "Commands", "Moves", "PlanSchedule", "TorqueAt", "generate_commands", "plan_schedule",
    "resolve_compensation",
]
