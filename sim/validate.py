"""The validation report of a rehearsal (thesis 6.2.2, 6.2.6, 6.3.2, 7.5.1).

The thesis leaves the preview to the animator's eye; a robot must also not exceed its
servos, hit itself or fall. :func:`validate` turns a :class:`~aer_robot.sim.rehearsal.Rehearsal`
into a :class:`ValidationReport` of checks (joint_limits, torque_saturation, joint_speed,
self_collision, balance, fall, foot_slip, motion: errors; tracking, low_gain: warnings), each
with ``ok``, threshold and figures, a headline naming the deciding joint and, failing, a
fix line; ``validated`` when every error check passes.
:meth:`ValidationReport.to_json` is ``report.json``. The checks' thresholds:
docs/rehearsal.md, "The validation report" and "sim/validate.py".
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray
from aer_robot.sim.rehearsal import Rehearsal
from aer_robot.sim.servos import servo_spec
from aer_robot.sim.shove_response import SHOVE_RECOVERY_S, push_responses, shove_windows

FORMAT: Final = "aer-validation/1"
#: a plan excursion past a joint limit up to this (rad) is reported, not failed: the
#: offsets of a shake around a value at its limit (clamped on the bus anyway)
PLAN_LIMIT_TOLERANCE_RAD: Final = 1e-3


@dataclass(frozen=True)
class Thresholds:
    """Pass/fail thresholds of the checks (units in the names)."""

    limit_tolerance_rad: float = 0.02
    saturation_fraction: float = 0.01
    speed_fraction: float = 1.0
    self_collision_frames: int = 0
    balance_margin_m: float = 0.0
    fall_drop_fraction: float = 0.25
    fall_tilt_deg: float = 30.0
    slip_m: float = 0.005
    tracking_rms_rad: float = 0.1
    tracking_max_rad: float = 0.35


@dataclass(frozen=True)
class Check:
    """One check of the report: ``figures`` are JSON-ready numbers, names and lists."""

    name: str
    ok: bool
    severity: str
    threshold: Mapping[str, Any]
    figures: Mapping[str, Any]
    message: str
    applicable: bool = True
    #: what would fix a failing check: the joint, the time and a property line to try
    fix: str = ""

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = _jsonable({
            "name": self.name, "ok": self.ok, "severity": self.severity,
            "applicable": self.applicable, "threshold": dict(self.threshold),
            "message": self.message, **dict(self.figures),
            **({"fix": self.fix} if self.fix else {})})
        return out


@dataclass(frozen=True)
class ValidationReport:
    """The verdict on one rehearsal."""

    validated: bool
    checks: tuple[Check, ...]
    metrics: Mapping[str, Any]
    plan_hash: str
    robot: str
    robot_hash: str
    mode: str
    warnings: tuple[str, ...] = field(default_factory=tuple)

    def check(self, name: str) -> Check:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(f"no check {name!r}; checks: {[c.name for c in self.checks]}")

    @property
    def ground(self) -> str | None:
        """The ground of a dynamic rehearsal (``floor`` or ``sticky``), else None."""
        g = self.metrics.get("ground") if self.mode == "dynamic" else None
        return None if g is None else str(g)

    @property
    def for_streamer(self) -> bool:
        """Whether this verdict lets the streamer perform the plan: a validated dynamic
        rehearsal on the plain floor (sticky ground welds the feet, 7.7: exploration only)."""
        return self.validated and self.mode == "dynamic" and self.ground == "floor"

    def to_json(self) -> dict[str, Any]:
        """The ``report.json`` content."""
        out: dict[str, Any] = _jsonable({
            "format": FORMAT, "validated": self.validated, "plan_hash": self.plan_hash,
            "robot": self.robot, "robot_hash": self.robot_hash, "mode": self.mode,
            "ground": self.ground, "for_streamer": self.for_streamer,
            "metrics": dict(self.metrics), "checks": [c.to_json() for c in self.checks],
            "warnings": list(self.warnings),
        })
        return out

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=1, sort_keys=True, allow_nan=False) + "\n"

    def summary(self) -> str:
        """A human summary, one line per check."""
        m = self.metrics
        lines = [
            f"rehearsal of plan {self.plan_hash[:12]} on {self.robot} ({self.mode}, "
            f"ground {m.get('ground')}, actuator {m.get('actuator')}): "
            + ("VALIDATED" if self.validated else "NOT VALIDATED"),
        ]
        if self.ground == "sticky":
            lines.append("  sticky ground: the feet were welded where they stood (7.7), a "
                         "rehearsal shortcut; not a verdict for the streamer (rehearse with "
                         "--ground floor)")
        lines += [
            f"  {m.get('sim_duration_s', 0):.2f} s simulated in {m.get('wall_time_s', 0):.3f} s "
            f"({m.get('realtime_factor', 0):.0f}x real time)",
        ]
        plan_s = m.get("plan_duration_s")
        if isinstance(plan_s, float) and m.get("sim_duration_s", 0) > plan_s + 1e-6:
            lines.append(f"  rehearsed past the plan's end ({plan_s:.2f} s), holding its last "
                         f"pose: every shove's end plus {m.get('shove_recovery_s', 0):g} s "
                         "recovery")
        for c in self.checks:
            mark = "ok  " if c.ok else ("FAIL" if c.severity == "error" else "warn")
            if not c.applicable:
                mark = "n/a "
            lines.append(f"  [{mark}] {c.name}: {c.message}")
            if c.fix and not c.ok:
                lines.append(f"         fix: {c.fix}")
        if self.warnings:
            lines.append("  warnings:")
            lines += [f"    - {w}" for w in self.warnings[:20]]
            if len(self.warnings) > 20:
                lines.append(f"    ... and {len(self.warnings) - 20} more")
        return "\n".join(lines) + "\n"


def _jsonable(x: Any) -> Any:
    """Plain JSON types; non-finite floats become None."""
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    return x


# ---------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------


def support_margin(point_xy: FloatArray, polygon: FloatArray) -> float:
    """Signed distance (m) of a point from a convex polygon (counter-clockwise (k, 2)):
    positive inside (distance to the nearest edge), negative outside; -inf without support."""
    p = np.asarray(point_xy, dtype=np.float64)
    poly = np.asarray(polygon, dtype=np.float64).reshape(-1, 2)
    if len(poly) == 0:
        return -math.inf
    if len(poly) == 1:
        return -float(np.linalg.norm(p - poly[0]))
    a = poly
    b = np.roll(poly, -1, axis=0)
    if len(poly) == 2:
        a, b = poly[:1], poly[1:]
    edge = b - a
    length = np.linalg.norm(edge, axis=1)
    rel = p - a
    cross = edge[:, 0] * rel[:, 1] - edge[:, 1] * rel[:, 0]
    t = np.clip(np.einsum("ij,ij->i", rel, edge) / np.maximum(length**2, 1e-18), 0.0, 1.0)
    dist = np.linalg.norm(rel - t[:, None] * edge, axis=1)
    if len(poly) >= 3 and np.all(cross >= 0):
        return float(np.min(cross / np.maximum(length, 1e-18)))
    return -float(np.min(dist))


def _name(model: Any, obj: Any, idx: int) -> str:
    return str(mujoco.mj_id2name(model, obj, int(idx)) or f"#{idx}")


# ---------------------------------------------------------------------------------------
# The checks
# ---------------------------------------------------------------------------------------


def _limits(r: Rehearsal, th: Thresholds) -> Check:
    sk = r.sim.robot.skeleton
    lo, hi = sk.lower_rad, sk.upper_rad

    def excess(q: FloatArray) -> FloatArray:
        return np.asarray(np.maximum(lo - q, q - hi))

    sim_x = excess(r.q_rad)
    plan_x = excess(r.q_plan_rad)
    sim_v = np.maximum(np.max(sim_x, axis=0), 0.0)
    plan_v = np.maximum(np.max(plan_x, axis=0), 0.0)
    # kinematic playback is the plan: it gets the plan's tolerance
    tol = th.limit_tolerance_rad if r.mode == "dynamic" else PLAN_LIMIT_TOLERANCE_RAD
    plan_tol = PLAN_LIMIT_TOLERANCE_RAD
    sim_bad = sim_v > tol
    plan_bad = plan_v > plan_tol
    ok = bool(not sim_bad.any() and not plan_bad.any())
    bad = {r.dof_names[j]: float(sim_v[j]) for j in np.flatnonzero(sim_bad)}
    bad_plan = {r.dof_names[j]: float(plan_v[j]) for j in np.flatnonzero(plan_bad)}
    small_plan = {r.dof_names[j]: float(plan_v[j])
                  for j in np.flatnonzero((plan_v > 1e-9) & ~plan_bad)}
    # the headline names the joint that decides the verdict: a failing planned joint, else
    # a failing simulated one, else the largest simulated excursion
    if plan_bad.any():
        worst, series, what = int(np.argmax(np.where(plan_bad, plan_v, -1.0))), plan_x, "plan"
    elif sim_bad.any():
        worst, series, what = int(np.argmax(np.where(sim_bad, sim_v, -1.0))), sim_x, "sim"
    else:
        worst, series, what = int(np.argmax(sim_v)), sim_x, "sim"
    name = r.dof_names[worst]
    at_s = float(r.t_s[int(np.argmax(series[:, worst]))]) if r.t_s.size else 0.0
    v = (plan_v if what == "plan" else sim_v)[worst]
    if what == "plan":
        msg = (f"the plan leaves {name}'s limits by {v * 1000:.2f} mrad at {at_s:.2f} s "
               f"(more than {plan_tol * 1000:g} mrad)")
    else:
        msg = f"max violation {v:.4f} rad ({name})"
    if small_plan:
        msg += (f"; plan excursions within {plan_tol * 1000:g} mrad (reported, not failed): "
                + ", ".join(f"{k} {x * 1000:.2f} mrad" for k, x in sorted(small_plan.items())))
    if bad_plan and what != "plan":
        msg += f"; the plan itself leaves the limits on {sorted(bad_plan)}"
    fix = "" if ok else (
        f"{name} at {at_s:.2f} s: keep its planned angle and shake inside "
        f"[{lo[worst]:.3f}, {hi[worst]:.3f}] rad, e.g. `SetShake {{* * * {name}}} ABS "
        f"<smaller amplitude> <frequency>` or `VaryExtent {{*}} 0.9`"
        if what == "plan" else
        f"{name} at {at_s:.2f} s: raise its tension or slow the move, e.g. "
        f"`SetTensionValues {{* * * {name}}} REL 1.5 1.5` or `SetDuration {{*}} REL 1.2`")
    return Check("joint_limits", ok, "error",
                 {"simulated_rad": tol, "planned_rad": plan_tol},
                 {"max_violation_rad": float(sim_v.max()), "worst_dof": name,
                  "worst_s": at_s, "violations_rad": bad, "plan_violations_rad": bad_plan,
                  "plan_excursions_within_tolerance_rad": small_plan}, msg, fix=fix)


def _stall(r: Rehearsal) -> tuple[FloatArray, FloatArray]:
    stall = np.full(len(r.dof_names), np.inf)
    speed = np.full(len(r.dof_names), np.inf)
    for j, model in enumerate(r.sim.servo_models):
        if model is not None:
            s = servo_spec(model)
            stall[j] = s.stall_torque_nm
            speed[j] = s.no_load_speed_rad_s
    return np.minimum(stall, r.sim.stall_torque_nm), speed


def _saturation(r: Rehearsal, th: Thresholds) -> Check:
    threshold = {"fraction_of_steps": th.saturation_fraction}
    if r.mode != "dynamic":
        return Check("torque_saturation", True, "error", threshold, {},
                     "not applicable: a kinematic rehearsal computes no torques", False)
    stall, _ = _stall(r)
    tau = np.abs(r.torque_nm)
    frac = np.mean(tau > stall * (1 + 1e-9), axis=0)
    peak = tau.max(axis=0)
    ratio = peak / stall
    worst = int(np.argmax(ratio))
    ok = bool(frac.max() <= th.saturation_fraction)
    per = {r.dof_names[j]: float(frac[j]) for j in np.flatnonzero(frac > 0)}
    if not ok:  # the headline names the joint longest at the clamp
        worst = int(np.argmax(frac))
    name = r.dof_names[worst]
    at_s = float(r.t_s[int(np.argmax(tau[:, worst]))]) if r.t_s.size else 0.0
    fix = "" if ok else (
        f"{name} peaks at {peak[worst]:.2f} N.m at {at_s:.2f} s against its "
        f"{stall[worst]:.3g} N.m stall: slow the move there or lower its tension, e.g. "
        f"`SetDuration {{*}} REL 1.3` or `SetTensionValues {{* * * {name}}} REL 0.7 0.7`")
    return Check(
        "torque_saturation", ok, "error", threshold,
        {"max_fraction": float(frac.max()), "worst_dof": r.dof_names[worst],
         "peak_torque_nm": float(peak[worst]), "stall_torque_nm": float(stall[worst]),
         "peak_to_stall": float(ratio[worst]), "fraction_per_dof": per,
         "peak_s": at_s,
         "rms_torque_nm": {r.dof_names[j]: float(np.sqrt(np.mean(r.torque_nm[:, j] ** 2)))
                           for j in np.argsort(-ratio)[:5]}},
        f"peak torque {peak[worst]:.3f} of {stall[worst]:.3g} N.m stall "
        f"({name}, {at_s:.2f} s); at the stall clamp {100 * frac.max():.2f} % of the time",
        fix=fix)


def _speed(r: Rehearsal, th: Thresholds) -> Check:
    _, no_load = _stall(r)
    peak = np.abs(r.qdot_rad_s).max(axis=0)
    ratio = peak / no_load
    worst = int(np.argmax(ratio))
    ok = bool(ratio.max() <= th.speed_fraction)
    over = {r.dof_names[j]: float(ratio[j]) for j in np.flatnonzero(ratio > th.speed_fraction)}
    name = r.dof_names[worst]
    at_s = float(r.t_s[int(np.argmax(np.abs(r.qdot_rad_s[:, worst])))]) if r.t_s.size else 0.0
    fix = "" if ok else (f"{name} at {at_s:.2f} s: slow the move, e.g. `SetDuration {{*}} "
                         f"REL {max(1.1, float(ratio[worst]) * 1.1):.2f}`")
    return Check("joint_speed", ok, "error", {"fraction_of_no_load_speed": th.speed_fraction},
                 {"max_fraction": float(ratio.max()), "worst_dof": name,
                  "peak_speed_rad_s": float(peak[worst]), "peak_s": at_s,
                  "no_load_speed_rad_s": float(no_load[worst]), "over": over},
                 f"peak {peak[worst]:.2f} rad/s = {100 * ratio[worst]:.0f} % of the no-load "
                 f"speed ({name}, {at_s:.2f} s)", fix=fix)


def _self_collision(r: Rehearsal, th: Thresholds) -> Check:
    c = r.contacts
    rows = np.flatnonzero(c.self_contact)
    m = r.sim.model
    pairs: dict[str, dict[str, float]] = {}
    if rows.size:
        bodies = np.sort(c.body[rows], axis=1)
        uniq, inverse = np.unique(bodies, axis=0, return_inverse=True)
        for k, (b1, b2) in enumerate(uniq):
            sel = rows[inverse.ravel() == k]
            key = (f"{_name(m, mujoco.mjtObj.mjOBJ_BODY, b1)}-"
                   f"{_name(m, mujoco.mjtObj.mjOBJ_BODY, b2)}")
            pairs[key] = {"first_s": float(r.frame_t_s[c.frame[sel].min()]),
                          "frames": float(np.unique(c.frame[sel]).size),
                          "max_penetration_m": float(max(0.0, -c.dist_m[sel].min()))}
    frames = int(np.unique(c.frame[rows]).size)
    ok = frames <= th.self_collision_frames
    msg = ("no self-contact" if not pairs else
           f"{frames} frames with self-contact: " + ", ".join(
               f"{k} from {v['first_s']:.2f} s" for k, v in sorted(pairs.items())))
    fix = ""
    if pairs:
        key, first = min(pairs.items(), key=lambda kv: kv[1]["first_s"])
        fix = (f"{key} touch from {first['first_s']:.2f} s: move that limb off the body "
               "there, e.g. a larger arm angle in the posture (`RArmAngle 15` / "
               "`LArmAngle 15` in its .shp) or `VaryExtent {*} 0.9`")
    return Check("self_collision", ok, "error", {"frames": th.self_collision_frames},
                 {"frames": frames, "pairs": pairs}, msg, fix=fix)


def _balance(r: Rehearsal, th: Thresholds) -> tuple[Check, FloatArray]:
    threshold = {"margin_m": th.balance_margin_m}
    n_f = r.frame_t_s.size
    if r.sim.floating_base and not r.sim.has_feet:
        # a free-floating robot that cannot say where it stands cannot be judged balanced
        return Check("balance", False, "error", threshold, {},
                     "expected foot sites l_foot and r_foot on a floating-base robot; the "
                     "model has neither (aer robot import adds them)"), np.full(n_f, np.nan)
    if not r.sim.floating_base:
        return Check("balance", True, "error", threshold, {},
                     "not applicable: the base is fixed", False), np.full(n_f, np.nan)
    margin = np.array([support_margin(r.com_m[f, :2], r.support_polygons[f])
                       for f in range(n_f)])
    outside = margin < th.balance_margin_m
    # a shove's response window (6.3.4): frames outside are a push response, not the plan's;
    # they pass when the robot recovers within the window (aer_robot.sim.shove_response)
    windows = (shove_windows(r.meta.get("shoves"), float(r.meta.get("shove_recovery_s",
                                                                    SHOVE_RECOVERY_S)))
               if r.mode == "dynamic" else [])
    responses, excused = push_responses(
        r.frame_t_s, margin, outside, _fell_mask(r, th), r.foot_in_contact, r.foot_pos_m,
        windows, balance_margin_m=th.balance_margin_m, slip_m=th.slip_m)
    failing = outside & ~excused
    ok = not bool(failing.any())
    # the headline's worst margin: over the frames that count (all of them when failing),
    # passing: outside the recovered responses' windows
    t = r.frame_t_s
    in_recovered = np.zeros(n_f, dtype=bool)
    for p in responses:
        if p.recovered:
            in_recovered |= (t >= p.window.start_s - 1e-9) & (t <= p.window.end_s + 1e-9)
    counted = margin if not ok or in_recovered.all() else np.where(in_recovered, np.inf,
                                                                    margin)
    worst = int(np.argmin(counted))
    first = float(r.frame_t_s[np.flatnonzero(failing)[0]]) if failing.any() else None
    msg = (f"COM projection at least {margin[worst] * 1000:.1f} mm inside the support polygon"
           if ok else f"COM projection outside the support polygon from {first:.2f} s "
           f"({100 * failing.mean():.0f} % of the frames, worst {margin[worst] * 1000:.1f} mm)")
    if excused.any():
        msg += (" outside the push responses" if ok else "") + "; " + "; ".join(
            p.message() for p in responses if p.frames_outside)
    elif any(p.frames_outside for p in responses):
        msg += "; " + "; ".join(p.message() for p in responses if p.frames_outside)
    if ok and r.ground == "sticky":
        msg += " (sticky ground)"
    lost = [p for p in responses if p.frames_outside and not p.recovered]
    fix = "" if ok or not lost else (
        f"the push at {lost[0].window.start_s:.2f} s is not recovered ({lost[0].reason}): a "
        "smaller, shorter or higher-up push on the scene's `shove` line, or a stance that "
        "keeps both feet down (wider, lower)")
    return Check("balance", ok, "error", threshold,
                 {"min_margin_m": float(margin[worst]), "min_margin_t_s": float(r.frame_t_s[worst]),
                  "fraction_outside": float(failing.mean()), "first_outside_s": first,
                  "ground": r.ground,
                  "push_response_frames": int(excused.sum()),
                  "push_responses": [p.to_json() for p in responses]}, msg, fix=fix), margin


def _fell_mask(r: Rehearsal, th: Thresholds) -> NDArray[np.bool_]:
    """Per frame: has the robot fallen (base dropped or tilted past the fall thresholds)?"""
    if r.mode != "dynamic" or not r.sim.floating_base:
        return np.zeros(r.frame_t_s.size, dtype=bool)
    h0 = float(r.base_pos_m[0, 2])
    drop = (h0 - r.base_pos_m[:, 2]) / max(h0, 1e-9)
    tilt = np.degrees(np.arccos(np.clip(r.base_up[:, 2], -1.0, 1.0)))
    return np.asarray((drop > th.fall_drop_fraction) | (tilt > th.fall_tilt_deg))


def _fall(r: Rehearsal, th: Thresholds) -> Check:
    threshold = {"drop_fraction": th.fall_drop_fraction, "tilt_deg": th.fall_tilt_deg}
    if r.mode != "dynamic" or not r.sim.floating_base:
        why = "kinematic rehearsal" if r.mode != "dynamic" else "the base is fixed"
        return Check("fall", True, "error", threshold, {}, f"not applicable: {why}", False)
    h0 = float(r.base_pos_m[0, 2])
    drop = (h0 - r.base_pos_m[:, 2]) / max(h0, 1e-9)
    tilt = np.degrees(np.arccos(np.clip(r.base_up[:, 2], -1.0, 1.0)))
    fell = (drop > th.fall_drop_fraction) | (tilt > th.fall_tilt_deg)
    ok = not bool(fell.any())
    first = float(r.frame_t_s[np.flatnonzero(fell)[0]]) if fell.any() else None
    msg = (f"stood: base drop at most {100 * drop.max():.1f} %, tilt at most {tilt.max():.1f} deg"
           if ok else f"fell at {first:.2f} s (drop {100 * drop.max():.0f} %, tilt "
           f"{tilt.max():.0f} deg)")
    return Check("fall", ok, "error", threshold,
                 {"max_drop_fraction": float(drop.max()), "max_tilt_deg": float(tilt.max()),
                  "fell_at_s": first}, msg)


def _slip(r: Rehearsal, th: Thresholds) -> Check:
    threshold = {"displacement_m": th.slip_m}
    if r.mode != "dynamic" or not r.sim.has_feet:
        why = "kinematic rehearsal (feet planted)" if r.mode != "dynamic" else "no feet"
        return Check("foot_slip", True, "error", threshold, {}, f"not applicable: {why}", False)
    worst = 0.0
    worst_foot = ""
    for i in range(r.sim.foot_sites.size):
        on = r.foot_in_contact[:, i]
        start = None
        for f in range(on.size + 1):
            inside = f < on.size and on[f]
            if inside and start is None:
                start = f
            elif not inside and start is not None:
                seg = r.foot_pos_m[start:f, i, :2]
                disp = float(np.max(np.linalg.norm(seg - seg[0], axis=1)))
                if disp > worst:
                    worst, worst_foot = disp, _name(r.sim.model, mujoco.mjtObj.mjOBJ_SITE,
                                                    r.sim.foot_sites[i])
                start = None
    ok = worst <= th.slip_m
    return Check("foot_slip", ok, "error", threshold,
                 {"max_displacement_m": worst, "foot": worst_foot, "ground": r.ground},
                 f"feet moved at most {worst * 1000:.1f} mm while in contact"
                 + (f" ({worst_foot})" if worst_foot else ""))


def _tracking(r: Rehearsal, th: Thresholds) -> Check:
    err = r.q_rad - r.q_plan_rad
    rms = np.sqrt(np.mean(err**2, axis=0))
    mx = np.abs(err).max(axis=0)
    worst = int(np.argmax(mx))
    ok = bool(rms.max() <= th.tracking_rms_rad and mx.max() <= th.tracking_max_rad)
    order = np.argsort(-mx)
    return Check("tracking", ok, "warning",
                 {"rms_rad": th.tracking_rms_rad, "max_rad": th.tracking_max_rad},
                 {"max_error_rad": float(mx.max()), "max_rms_rad": float(rms.max()),
                  "worst_dof": r.dof_names[worst],
                  "rms_rad_per_dof": {r.dof_names[j]: float(rms[j]) for j in range(rms.size)},
                  "max_rad_per_dof": {r.dof_names[j]: float(mx[j]) for j in range(mx.size)}},
                 f"max error {mx.max():.3f} rad ({r.dof_names[worst]}), worst RMS "
                 f"{rms.max():.3f} rad; largest: " + ", ".join(
                     f"{r.dof_names[j]} {mx[j]:.2f}" for j in order[:3]))


def _low_gain(r: Rehearsal) -> Check:
    items = r.low_gain
    unstable = sorted({w.dof for w in items if w.kind == "unstable"})
    several = sorted({w.dof for w in items if w.kind == "several_equilibria"})
    ok = not items
    msg = ("no low-gain configurations" if ok else
           (f"unstable at low tension: {unstable}. " if unstable else "")
           + (f"several equilibria: {several}" if several else ""))
    return Check("low_gain", ok, "warning", {"tension_vs_gravity_stiffness": 1.0},
                 {"unstable": unstable, "several_equilibria": several,
                  "warnings": [{"dof": w.dof, "time_s": w.time_s, "kind": w.kind,
                                "tension_nm_per_rad": w.tension_nm_per_rad,
                                "gravity_stiffness_nm_per_rad": w.gravity_stiffness_nm_per_rad,
                                "n_equilibria": w.n_equilibria} for w in items]},
                 msg.strip())


#: a plan whose joints all stay within this of their start moves nothing (rad)
STILL_RAD = 1e-3


def _motion(r: Rehearsal) -> Check:
    """A plan that moves no joint does not validate (issue 12.6: a scene whose actions name
    no joint of the robot plans to stillness, which says nothing about the scene)."""
    q = np.asarray(r.q_plan_rad)
    moved = float(np.max(np.ptp(q, axis=0))) if q.size else 0.0
    ok = moved >= STILL_RAD
    msg = (f"the plan moves a joint by up to {moved:.3f} rad" if ok else
           f"the plan moves no joint (at most {moved:.2g} rad): expected a plan of the "
           "scene's DOFs; the robot may lack every DOF the scene names (see the plan's "
           "warnings)")
    return Check("motion", ok, "error", {"min_motion_rad": STILL_RAD},
                 {"max_motion_rad": moved}, msg)


def validate(rehearsal: Rehearsal, thresholds: Thresholds | None = None) -> ValidationReport:
    """Run every check on a rehearsal (see the module docstring for the table)."""
    th = thresholds or Thresholds()
    r = rehearsal
    balance, margin = _balance(r, th)
    checks: Sequence[Check] = (
        _limits(r, th), _saturation(r, th), _speed(r, th), _self_collision(r, th), balance,
        _fall(r, th), _slip(r, th), _tracking(r, th), _low_gain(r), _motion(r),
    )
    validated = all(c.ok for c in checks if c.severity == "error")
    metrics = {
        "realtime_factor": r.realtime_factor, "wall_time_s": r.wall_time_s,
        "sim_duration_s": r.duration_s, "n_steps": int(r.t_s.size),
        "n_frames": int(r.frame_t_s.size), "timestep_s": r.timestep_s,
        "control_rate_hz": r.control_rate_hz, "frame_rate_hz": r.frame_rate_hz,
        "ground": r.ground, "actuator": r.actuator, "servo_mode": r.servo_mode,
        "min_balance_margin_m": float(np.nanmin(margin)) if np.isfinite(margin).any() else None,
        "compensation": sorted({str(c) for c in r.compensation}),
        **{k: v for k, v in r.meta.items() if k != "shoves"},
        "shoves": len(r.meta.get("shoves", []) or []),
    }
    return ValidationReport(
        validated=validated, checks=tuple(checks), metrics=metrics, plan_hash=r.plan_hash,
        robot=r.robot, robot_hash=r.robot_hash, mode=r.mode, warnings=r.warnings,
    )


__all__ = ["Check", "Thresholds", "ValidationReport", "support_margin", "validate"]
