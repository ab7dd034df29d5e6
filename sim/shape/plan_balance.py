"""The plan's balance across actions (thesis 5.3 balance in the solver's plan filter, 7.6).

Each pose is balanced by the shape solver alone, but a pose of one action is performed over
the poses of others (a bow's torso over its legs' own action, both over a sketch's bent
knees): only the whole plan shows where the centre of mass goes. For every pose of the
lower body, the planned whole-body pose is checked while it is held (feet planted where the
robot stands); where the COM comes within :data:`MIN_MARGIN_M` of the support polygon's edge,
the root ankle offsets that put it on the balance point (5.3, :func:`balance_search`), the
knees as planned and the pelvis as the plan's signals give it, set the pose's leg values
(both feet standing; a one-foot pose is left to the plan). docs/shape.md, "Plan balance".
"""

from __future__ import annotations

from dataclasses import replace
from typing import Final

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.brep import BRep, Provenance, Samples
from aer_robot.brep_elements import TransitionElement
from aer_robot.sim.shape.balance import (
    balance_point,
    balance_search,
    implied_goal,
    stance_of,
    support_polygon,
)
from aer_robot.sim.shape.body import ShapeBody, inside_margin_m
from aer_robot.sim.shape.lower_body import solve_lower_body

#: a held pose whose planned COM comes closer than this to the support polygon's edge is
#: balanced, m (room for the dynamic rehearsal's sway around the plan)
MIN_MARGIN_M: Final = 0.02
#: the held span of a pose is checked this often, s (and at its start and end)
CHECK_STEP_S: Final = 0.05


def planned_margin_m(body: ShapeBody, q: FloatArray, dominant: float) -> float:
    """The planned pose's COM margin inside the support polygon (m), feet where it stands."""
    root, stance = stance_of(dominant)
    goal = implied_goal(body, q, body.stand_feet, root, free_lifted=False)
    sol = solve_lower_body(body, goal, None)
    qq = q.copy()
    for j, v in sol.angles.items():
        qq[j] = v
    body.set_pose(qq, sol.pelvis_pos, sol.pelvis_rot)
    poly = support_polygon(body, body.stand_feet, stance)
    return inside_margin_m(poly, body.com()[:2])


def _signal(rows: Samples, i: int, name: str, default: float) -> float:
    return float(rows.column(name)[i]) if name in rows.tracks else default


def _balanced_legs(body: ShapeBody, rows: Samples, i: int, q: FloatArray
                   ) -> dict[int, float]:
    """Leg angles (DOF index -> rad) that put the COM of the planned pose ``q`` (row ``i``)
    on its balance point: the knees as planned, the pelvis as the plan's lower-body signals
    give it (7.5: the balance realises the knee bends and pelvis angles of the signal
    tracks), the root ankle offsets searched (5.3)."""
    root, stance = stance_of(_signal(rows, i, "dominant_foot", 0.0))
    goal = implied_goal(body, q, body.stand_feet, root, free_lifted=False)
    goal = replace(goal, pelvis_x_rad=_signal(rows, i, "pelvis_pitch_rad", goal.pelvis_x_rad),
                   pelvis_y_rad=_signal(rows, i, "pelvis_twist_rad", goal.pelvis_y_rad),
                   pelvis_z_rad=_signal(rows, i, "pelvis_roll_rad", goal.pelvis_z_rad))
    target = balance_point(body, body.stand_feet, stance, _signal(rows, i, "balance_x_m", 0.0),
                           _signal(rows, i, "balance_y_m", 0.0))
    return balance_search(body, q.copy(), goal, target).lower.angles


def _leg_poses(brep: BRep, body: ShapeBody) -> list[list[TransitionElement]]:
    """The lower body's valued elements, one list per pose, in the order they are reached."""
    names = brep.skeleton.dof_names
    groups: dict[tuple[str, int, int, int], list[TransitionElement]] = {}
    for j in sorted({int(j) for leg in body.legs.values() for j in leg.joints}):
        for e in brep.tracks.get(names[j], []):
            if e.value is not None:
                key = (e.label.action, e.label.cycle, e.label.pose, e.label.rep)
                groups.setdefault(key, []).append(e)
    return sorted(groups.values(), key=lambda g: max(e.start_s + e.duration_s for e in g))


def balance_plan_poses(brep: BRep, body: ShapeBody) -> list[str]:
    """Balance the lower-body poses of ``brep`` in place (module doc); one warning per
    balanced pose (a second when it stays outside the support polygon)."""
    if not body.has_legs:
        return []
    sk = brep.skeleton
    names = list(sk.dof_names)
    warnings: list[str] = []
    for elements in _leg_poses(brep, body):
        reached = max(e.start_s + e.duration_s for e in elements)
        # held until the first of its tracks' next elements starts (or the plan ends)
        until = min([brep.duration_s] + [x.start_s for e in elements
                                          for x in brep.tracks[e.track] if x.start_s > e.start_s])
        if until <= reached:
            continue
        times = np.unique(np.concatenate([np.arange(reached, until, CHECK_STEP_S),
                                          [reached, until - 1e-6]]))
        rows = brep.sample(times)
        cols = [rows.tracks.index(n) for n in names]
        if "dominant_foot" in rows.tracks and np.any(np.abs(rows.column("dominant_foot")) >= 0.5):
            continue  # one foot stands: its free leg is the plan's to place, not the filter's
        margins = [planned_margin_m(body, np.array(rows.value[i, cols]),
                           _signal(rows, i, "dominant_foot", 0.0)) for i in range(times.size)]
        i = int(np.argmin(margins))
        before = margins[i]
        if before >= MIN_MARGIN_M:
            continue
        angles = _balanced_legs(body, rows, i, np.array(rows.value[i, cols]))
        was = (f"{-before * 1000:.0f} mm outside the support polygon" if before < 0 else
               f"{before * 1000:.0f} mm inside its edge")
        moved: list[tuple[TransitionElement, float, float]] = []
        for e in elements:
            j = sk.dof_index_map[e.track]
            if j not in angles or e.value is None:
                continue
            lo, hi = sk.limits(e.track)
            v = min(max(float(angles[j]), lo), hi)
            if abs(v - e.value) > 1e-9:
                moved.append((e, e.value, v))
        if not moved:
            continue
        for e, _, v in moved:
            e.value = v
        brep.touched()
        after = planned_margin_m(body, np.array(brep.sample(times[i:i + 1]).value[0, cols]),
                        _signal(rows, i, "dominant_foot", 0.0))
        label = elements[0].label
        pose = f"{{{label.action} {label.cycle} {label.pose}}}"
        if after <= before:
            # the solve did not help (a body the direct search cannot balance, e.g. ankles
            # that only pitch): the plan's own legs are kept
            for e, v_old, _ in moved:
                e.value = v_old
            brep.touched()
            warnings.append(f"{pose}: the planned COM is {was} at {times[i]:.2f} s; balancing "
                            f"the legs over the rest of the plan would leave it "
                            f"{after * 1000:.0f} mm from the edge, so the plan's legs are kept")
            continue
        for e, v_old, v in moved:
            e.note("value", Provenance("PlanBalance", "planner", str(e.label),
                                       f"{v_old:.4f} -> {v:.4f}: the COM over the "
                                       f"support (planned {was})"))
        warnings.append(f"{pose}: the legs balanced over the rest of the plan: the planned "
                        f"COM was {was} at {times[i]:.2f} s, now {after * 1000:.0f} mm "
                        + ("inside" if after >= 0 else "outside: the robot would fall"))
    return warnings


__all__ = ["CHECK_STEP_S", "MIN_MARGIN_M", "balance_plan_poses", "planned_margin_m"]
