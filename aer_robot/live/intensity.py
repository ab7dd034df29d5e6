"""The live shape-set intensity (thesis 5.5, 10.2.6): each action's shape data read from
M2's requests, restated at the present intensity as lines of the take, and the poses a new
intensity needs sent to the solve-ahead process (docs/live.md)."""

from __future__ import annotations

import contextlib
import math
import pickle
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

from aer_robot.actions import ActionDesc, ScriptEntry
from aer_robot.errors import SourceLocation
from aer_robot.live import splice
from aer_robot.live.controls import (
    NOT_RESTATED,
    PlannerOptions,
    desc_properties,
    is_shape_data,
    restate_shape_line,
)
from aer_robot.live.solve_ahead import RequestCapture, ShapeCapture, SolveAhead
from aer_robot.live.stream_errors import STREAM_ERRORS
from aer_robot.live.takes import TakeLines
from aer_robot.live.timeline import Instance, TakeTimeline
from aer_robot.mpi import Attachment, ShapeRequest
from aer_robot.properties.base import Category, Channel, Level, Property

if TYPE_CHECKING:
    from aer_robot.live.planner import Pending


@dataclass(frozen=True)
class ShapePose:
    """A pose's authored shape data as M2 gathered it (the take's own lines left out):
    ``restate`` the sources from its first shape-set call on that set shape keys in merge
    order; ``pose_level`` whether any of its shape data is the pose's own (then the solver
    writes the whole body, 5.5.3, and the restated lines address the pose, else its cycle);
    ``last_key`` the latest merge key among them (the restated lines must sort after it)."""

    cycle: int
    pose: int
    rep: int
    restate: tuple[Property, ...]
    pose_level: bool
    last_key: tuple[int, int, int]


class IntensityControl(TakeLines):
    """The intensity control of :class:`~aer_robot.live.planner.LivePlanner` (its
    ``__init__`` sets the attributes declared here)."""

    library: dict[str, ActionDesc]
    options: PlannerOptions
    timeline: TakeTimeline
    controls: dict[str, float | None]
    committed_s: float
    pending: list[Pending]
    solve_ahead: SolveAhead | None
    _capture: ShapeCapture | None
    _shape_poses: dict[str, dict[tuple[int, int, int], ShapePose]]
    _shape_cost: dict[str, float]
    _intensity_written: dict[tuple[str, tuple[int, int, int]], float]
    _ahead_due: float | None
    _ahead_k: float
    _ahead_todo: list[str]
    _ahead_capture: RequestCapture
    _ahead_timeline: TakeTimeline | None

    def uses_shape_data(self) -> bool:
        """Whether any action, sketch or edit line carries shape-solver data (SetReach,
        SetPosture, CreateRecoil, SetCharShapeParam, AdjustBalance): then the body shape
        solver must be plugged in for the take to re-plan as ``aer plan`` plans it."""
        for _, atts in [*self.timeline.sketches, *self.timeline.edits]:
            if any(is_shape_data(a.prop) for a in atts):
                return True
        return any(is_shape_data(p) for d in self.library.values() for p in desc_properties(d))

    def _record_shapes(self, action: str) -> None:
        """Read the shape data of the plan just made (M2's requests) into the cache."""
        cap = self._capture
        if cap is None:
            return
        poses: dict[tuple[int, int, int], ShapePose] = {}
        for label, props in cap.seen:
            flat: list[Property] = []
            ids: set[int] = set()
            for p in props:
                for src in p.sources or [p]:
                    if src.origin.channel_name == self.edits_name or id(src) in ids:
                        continue
                    ids.add(id(src))
                    flat.append(src)
            flat.sort(key=lambda q: q.origin.sort_key())
            first = next((i for i, q in enumerate(flat)
                          if q.name not in NOT_RESTATED and "call" in q.values), None)
            if first is None:
                continue
            restate = tuple(q for q in flat[first:] if q.name not in NOT_RESTATED
                            and ("call" in q.values or "params" in q.values))
            own = any(q.origin.level >= Level.POSE and q.name not in NOT_RESTATED
                      for q in flat)
            key = (label.cycle, label.pose, max(label.rep, 0))
            poses[key] = ShapePose(*key, restate, own,
                                   max(q.origin.sort_key() for q in flat))
        cap.seen.clear()
        self._shape_poses[action] = poses

    def _shape_data(self, alias: str, desc: ActionDesc
                    ) -> dict[tuple[int, int, int], ShapePose]:
        """The poses of ``desc`` with shape-set calls; planned once to read them if not
        known yet (the real MPI and solver: it also solves the authored poses ahead)."""
        if self._capture is None:
            return {}
        have = self._shape_poses.get(desc.name)
        if have is None:
            self._capture.seen.clear()
            entry = ScriptEntry(desc, 0.0, alias, "live",
                                SourceLocation(f"{self.options.take_name}.scene"))
            extra = [(n, [a for a in atts if a.prop.category is not Category.SHAPE_SOLVER])
                     for n, atts in self._extra(alias)]
            op = self.timeline.plan(entry, extra)
            self._record_shapes(desc.name)
            self._shape_cost[desc.name] = op.plan_s  # mostly its poses' solves
            have = self._shape_poses[desc.name]
        return have

    def _intensity_lines(self, alias: str, desc: ActionDesc,
                         keys: set[tuple[int, int, int]] | None = None) -> bool:
        """Lines restating the shape data of the instance's poses (all, or ``keys``) at
        the present intensity factor, where what is written differs from it."""
        poses = self._shape_data(alias, desc)
        if not poses:
            return False
        k = self._knob()
        wrote = False
        cycles_done: set[int] = set()
        for key in sorted(poses):
            sp = poses[key]
            if keys is not None and key not in keys:
                continue
            if self._intensity_written.get((alias, key), 1.0) == k:
                continue
            if sp.pose_level:
                pattern = f"{alias} {sp.cycle} {sp.pose}"
                covered = [q for q in poses if q[:2] == key[:2]]
            else:
                if sp.cycle in cycles_done:
                    continue
                cycles_done.add(sp.cycle)
                pattern = f"{alias} {sp.cycle}"
                covered = [q for q in poses if q[0] == sp.cycle]
            level = Level.POSE if sp.pose_level else Level.CYCLE
            mine = (int(Channel.EDIT), int(level), len(self._all_take))
            if sp.last_key >= mine:
                self.timeline.warn(
                    f"live intensity on {alias} {key[:2]}: its shape data include a line "
                    f"that merges after the take's lines (merge key {sp.last_key}); that "
                    "line keeps its values")
            for src in sp.restate:
                self.add_line(restate_shape_line(src, pattern, k))
            for q in covered:
                self._intensity_written[(alias, q)] = k
            wrote = True
        return wrote

    def _knob(self) -> float:
        v = self.controls["intensity"]
        return 1.0 if v is None else float(v)

    def _pose_starts(self, inst: Instance) -> dict[tuple[int, int, int], float]:
        starts: dict[tuple[int, int, int], float] = {}
        for tr in inst.tracks:
            for e in self.timeline.elements_of(inst, tr):
                lb = e.label
                if lb.cycle < 0 or lb.pose < 0:
                    continue
                key = (lb.cycle, lb.pose, max(lb.rep, 0))
                starts[key] = min(starts.get(key, math.inf), e.start_s)
        return starts

    def _future_keys(self, inst: Instance, at: float,
                     starts: Mapping[tuple[int, int, int], float] | None = None
                     ) -> set[tuple[int, int, int]]:
        """Shape pose keys of ``inst`` whose lines may still change: none of the poses the
        line addresses (every repetition of the pose; for a cycle line, every pose of the
        cycle) has started by ``at``."""
        starts = self._pose_starts(inst) if starts is None else starts
        out: set[tuple[int, int, int]] = set()
        for key, sp in self._shape_poses.get(inst.entry.action.name, {}).items():
            group = [s for q, s in starts.items()
                     if q[0] == key[0] and (not sp.pose_level or q[1] == key[1])]
            if group and min(group) >= at - splice.EPS_S:
                out.add(key)
        return out

    def _stale(self, alias: str, action: str,
               keys: set[tuple[int, int, int]] | None = None) -> list[tuple[int, int, int]]:
        k = self._knob()
        return [q for q in self._shape_poses.get(action, {})
                if (keys is None or q in keys) and self._intensity_written.get((alias, q), 1.0)
                != k]

    def _ahead_order(self) -> list[str]:
        """The shape-set actions to solve ahead: those running or planned ahead first (a
        lazy re-plan needs them), then the rest, costliest first (a trigger that comes
        before the process is done then solves only a cheap pose itself)."""
        first = [i.entry.action.name for i in self.timeline.instances
                 if i.cut_s is None and i.end_s > self.committed_s]
        first += [p.planned.entry.action.name for p in self.pending]
        rest = sorted(self._shape_poses, key=lambda n: -self._shape_cost.get(n, 0.0))
        return [n for n in dict.fromkeys([*first, *rest])
                if self._shape_poses.get(n) and n in self.library]

    def _ahead_requests(self, name: str, k: float) -> list[ShapeRequest]:
        """The shape requests of action ``name`` at intensity ``k`` (its poses with
        shape-set calls): planned with scratch lines (never the take's) by the planner with
        the request-capturing solver, which solves nothing (about a millisecond)."""
        tl = self._ahead_timeline
        poses = self._shape_poses.get(name)
        if tl is None or not poses:
            return []
        alias = f"{name}.ahead"
        atts: list[Attachment] = []
        for key in sorted(poses):
            sp = poses[key]
            pat = f"{alias} {sp.cycle} {sp.pose}" if sp.pose_level else f"{alias} {sp.cycle}"
            for src in sp.restate:
                atts.append(self._bind_line(restate_shape_line(src, pat, k), 1,
                                            10 ** 9 + len(atts)))
        entry = ScriptEntry(self.library[name], 0.0, alias, "live",
                            SourceLocation(f"{self.options.take_name}.scene"))
        self._ahead_capture.requests.clear()
        tl.plan(entry, [(self.edits_name, atts)])
        return [r for r in self._ahead_capture.requests
                if (r.label.cycle, r.label.pose, max(r.label.rep, 0)) in poses]

    def background(self, budget_s: float = 0.001) -> None:
        """Work between control steps (the session calls it after each push; never blocks):
        after an intensity change, gather the shape requests of the shape-set actions at the
        new value, one action after another while ``budget_s`` lasts (at least one per
        call), and send them to the solve-ahead process; keep the solutions it has sent
        back. A newer value abandons what is left of an older one (a swept knob costs one
        action's gathering per step)."""
        sa = self.solve_ahead
        if sa is None:
            return
        if self._ahead_due is not None:
            self._ahead_k, self._ahead_due = self._ahead_due, None
            sa.new_generation()
            # k = 1: the authored poses, solved at start (warm)
            self._ahead_todo = self._ahead_order() if self._ahead_k != 1.0 else []
        t0 = time.perf_counter()
        while self._ahead_todo:
            name = self._ahead_todo.pop(0)
            # solving ahead is an optimisation: an action that fails to plan or pickle here
            # is planned (and fails) when it is triggered
            with contextlib.suppress(*STREAM_ERRORS, pickle.PicklingError):
                sa.submit(self._ahead_requests(name, self._ahead_k))
            if time.perf_counter() - t0 >= budget_s:
                break
        self._collect_ahead()

    def _collect_ahead(self) -> None:
        if self.solve_ahead is not None:
            self.solve_ahead.pump()

    @property
    def presolved(self) -> int:
        """Shape-set poses solved ahead and added to the solver (benchmarks)."""
        return 0 if self.solve_ahead is None else self.solve_ahead.imported

    def wait_presolved(self, timeout_s: float = 120.0) -> bool:
        """Gather and send everything due and block until the solve-ahead process has
        solved it and the solutions are in the solver (tests, benchmarks). True when all
        arrived (also without solving ahead: nothing to wait for)."""
        sa = self.solve_ahead
        if sa is None:
            return True
        self.background(budget_s=math.inf)
        return sa.wait(timeout_s)

    def close(self) -> None:
        """End the solve-ahead process (if any)."""
        if self.solve_ahead is not None:
            self.solve_ahead.close()
            self._ahead_due = None
            self._ahead_todo = []

    def _capture_clear(self) -> None:
        if self._capture is not None:
            self._capture.seen.clear()
