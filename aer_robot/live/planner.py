"""The incremental planner (thesis 10.2.6): a BRep extended while it is performed, one or
two actions planned ahead of the stream by the real MPI (7.4) and spliced when the stream
reaches them; triggers, commands, controls, gaze, idle and the take's recording. The
design, controls and recording: docs/live.md."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from aer_robot.actions import ActionDesc, ScriptEntry
from aer_robot.brep import BRep
from aer_robot.errors import InputError, SourceLocation
from aer_robot.labels import parse_pattern
from aer_robot.live import splice
from aer_robot.live.controls import (
    CONTROLS,
    LIMITS,
    NEUTRAL,
    GazeOptions,
    IdleOptions,
    Mode,
    PlannerOptions,
    desc_properties,
    generated_actions_text,
    has_shape_call,
    number_text,
    restate_shape_line,
    tension_at,
)
from aer_robot.live.intensity import IntensityControl, ShapePose
from aer_robot.live.solve_ahead import (
    SOLVE_AHEAD_START_ERRORS,
    RequestCapture,
    ShapeCapture,
    SolveAhead,
)
from aer_robot.live.takes import TakeRecord, replan_take, write_take
from aer_robot.live.timeline import (
    GAZE,
    HOLD,
    IDLE,
    REST,
    STOP,
    TENSION,
    Instance,
    Planned,
    TakeTimeline,
    alias_for,
    tension_values,
)
from aer_robot.mpi import Attachment, Planner, ShapeSolver
from aer_robot.properties.base import Registry
from aer_robot.skeleton import Skeleton


@dataclass
class Pending:
    """An entry planned ahead, spliced when the stream reaches its start."""

    planned: Planned
    queued: bool  # a user action waiting for the previous one to end


class LivePlanner(IntensityControl):
    """See docs/live.md. ``library`` maps action names to bound descriptions (the
    scene's and the shipped ones); the generated ``live_*`` actions are added here.

    ``solver``: the body shape solver (an :class:`~aer_robot.mpi.ShapeSolver`, e.g.
    ``aer_robot.sim.shape.BodyShapeSolver``) plugged into every plan as M2, as ``aer plan`` does;
    the
    intensity control needs it. ``world``: the scene's objects (shape-set targets).
    ``warm``: with a solver, plan each action that carries shape-set calls once at start
    (its shape data are read and its authored poses solved ahead, so a trigger solves only
    what a changed intensity asks). ``presolve``: after each intensity change, solve the
    poses of every shape-set action at the new intensity in a separate process
    (:class:`SolveAhead`; the session calls :meth:`background` after each control step), so
    that a trigger finds them solved; a trigger never waits for it. Call :meth:`close` to
    end the process."""

    def __init__(self, skeleton: Skeleton, library: Mapping[str, ActionDesc], *,
                 registry: Registry, sketches: Sequence[tuple[str, list[Attachment]]] = (),
                 edits: Sequence[tuple[str, list[Attachment]]] = (),
                 options: PlannerOptions | None = None, planner: Planner | None = None,
                 sketch_names: Sequence[str] = (), edit_paths: Sequence[str] = (),
                 action_paths: Sequence[str] = (), solver: ShapeSolver | None = None,
                 world: Mapping[str, tuple[float, float, float]] | None = None,
                 warm: bool = True, presolve: bool = False) -> None:
        from aer_robot.formats.actions import parse_actions
        from aer_robot.scene import bind_action

        self.skeleton = skeleton
        self.registry = registry
        self.options = options or PlannerOptions()
        self.actions_text = generated_actions_text(skeleton, self.options)
        act_path = f"{self.options.take_name}.act"
        generated = {n.name: bind_action(n, skeleton, registry)
                     for n in parse_actions(self.actions_text, act_path)}
        clash = sorted(set(generated) & set(library))
        if clash:
            raise InputError(library[clash[0]].loc, f"action {clash[0]!r}",
                             "a name that does not start with 'live_' (reserved for the "
                             "actions a live take generates)")
        self.library: dict[str, ActionDesc] = {**library, **generated}
        self.edits_name = f"edits:{self.options.take_name}.edits"
        self.edits_path = f"{self.options.take_name}.edits"
        self.take_lines: list[str] = []
        self._by_alias: dict[str, list[Attachment]] = {}
        self._all_take: list[Attachment] = []
        if planner is not None and solver is not None:
            raise ValueError("give the shape solver or a planner (with its solver), not both")
        base = planner or Planner(registry, solver=solver)
        self.solver: ShapeSolver | None = base.solver
        self._capture = ShapeCapture(base.solver) if base.solver is not None else None
        mpi = Planner(base.registry, solver=self._capture) if self._capture else base
        self.world: dict[str, tuple[float, float, float]] = {
            k: (float(v[0]), float(v[1]), float(v[2])) for k, v in (world or {}).items()}
        self.timeline = TakeTimeline(skeleton, list(sketches), list(edits), mpi,
                                     self.options.blend, self.world)
        #: the solve-ahead process (``presolve``; None without a solver that supports it)
        self.solve_ahead: SolveAhead | None = None
        self._ahead_due: float | None = None  # a new intensity, not yet taken up
        self._ahead_k = 1.0
        self._ahead_todo: list[str] = []  # actions whose requests at _ahead_k are to send
        self._ahead_capture = RequestCapture()
        self._ahead_timeline: TakeTimeline | None = None
        if presolve and base.solver is not None:
            try:
                self.solve_ahead = SolveAhead(base.solver, skeleton)
            except SOLVE_AHEAD_START_ERRORS as exc:  # each trigger solves its own poses
                self.timeline.warn(f"live intensity: not solving ahead ({exc})")
            else:
                self._ahead_timeline = TakeTimeline(
                    skeleton, list(sketches), list(edits),
                    Planner(base.registry, solver=self._ahead_capture), self.options.blend,
                    self.world)
        #: per action name: its poses with shape-set calls (read from M2's requests)
        self._shape_poses: dict[str, dict[tuple[int, int, int], ShapePose]] = {}
        #: per action name: how long its first plan took (its solves: the solve-ahead order)
        self._shape_cost: dict[str, float] = {}
        #: per (alias, pose key): the intensity factor its lines restate (1: none written)
        self._intensity_written: dict[tuple[str, tuple[int, int, int]], float] = {}
        self._intensity_due = False
        self.intensity_horizon_s = 0.1
        self.seq = 0
        self.committed_s = 0.0
        self.pending: list[Pending] = []
        self.controls: dict[str, float | None] = {**NEUTRAL, "tension": None}
        self.idle_on = self.options.idle.enabled
        self._idle_side = 1.0
        self._rng = np.random.default_rng(self.options.idle.seed)
        self.stop_at: float | None = None
        self.plan_times_s: list[float] = []
        #: planning times of the plans in which the shape solver was asked (s)
        self.shape_plan_times_s: list[float] = []
        self.events: list[str] = []
        self._applied: dict[tuple[int, int, int, int], dict[str, float]] = {}
        self._tension_written: dict[str, float] = {}
        self.sketch_names = list(sketch_names)
        self.edit_paths = list(edit_paths)
        self.action_paths = list(action_paths)
        td = parse_pattern(f"* * * {self.options.tension_dofs}", skeleton,
                           SourceLocation("mapping"))
        self.tension_dofs = tuple(d for d in (td.dofs or skeleton.dof_names)
                                  if not skeleton.is_signal(d))
        self._sketch_calls = any(has_shape_call(a.prop) for _, atts in [*sketches, *edits]
                                 for a in atts)
        if self._capture is not None and warm:
            for name, desc in self.library.items():
                if self._sketch_calls or any(has_shape_call(p) for p in desc_properties(desc)):
                    self._shape_data(f"{name}.warm", desc)

    # ----- entries -------------------------------------------------------------------
    def _entry(self, action: str, start_s: float, track: str) -> ScriptEntry:
        desc = self.library[action]
        alias = alias_for(action, self.seq)
        self.seq += 1
        return ScriptEntry(desc, start_s, alias, track,
                           SourceLocation(f"{self.options.take_name}.scene"))

    def _control_lines(self, alias: str, desc: ActionDesc) -> None:
        """The live controls at planning time, as lines addressing the instance."""
        tempo = float(self.controls["tempo"] or 1.0)
        if tempo != 1.0:
            self.add_line(f"SetDuration {{{alias}}} REL {number_text(tempo)}")
            self.add_line(f"SetHoldTime {{{alias}}} REL {number_text(tempo)}")
        extent = float(self.controls["extent"] or 1.0)
        if extent != 1.0:
            self.add_line(f"VaryExtent {{{alias}}} REL {number_text(extent)}")
        amp = float(self.controls["amplitude"] or 1.0)
        if amp != 1.0:
            self.add_line(f"VaryAmplitude {{{alias}}} REL {number_text(amp)}")
        knob = self.controls["tension"]
        if knob is not None:
            self._tension_written[alias] = knob
            for dof in desc.tracks():
                if dof in self.tension_dofs:
                    t = tension_at(self.skeleton, dof, knob)
                    self.add_line(f"SetTension {{{alias} * * {dof}}} ABS {number_text(t)} nm")
        self._intensity_lines(alias, desc)

    def _plan(self, entry: ScriptEntry) -> Planned:
        self._collect_ahead()  # the solutions that have arrived (never waits for more)
        if self._capture is not None:
            self._capture.seen.clear()
        op = self.timeline.plan(entry, self._extra(entry.name))
        self.plan_times_s.append(op.plan_s)
        if self._capture is not None:
            if self._capture.seen:
                self.shape_plan_times_s.append(op.plan_s)
            self._record_shapes(entry.action.name)
        return op

    def _user_end(self) -> float:
        """When the last user action (running or queued) ends."""
        end = self.committed_s
        for inst in self.timeline.instances:
            if inst.kind in ("action", "rest") and inst.end_s > end:
                end = inst.end_s
        for p in self.pending:
            if p.planned.kind in ("action", "rest"):
                els = [e for v in p.planned.elements.values() for e in v]
                end = max(end, max((e.end_s for e in els), default=p.planned.start_s))
        return end

    def _drop_pending(self, keep: str = "none") -> None:
        if keep == "none":
            self.pending = []
        elif keep == "queued":
            self.pending = [p for p in self.pending if p.queued]

    # ----- events --------------------------------------------------------------------
    def trigger(self, action: str, at_s: float, mode: Mode = "cut") -> str:
        """Trigger an action (``cut``: interrupt what runs, clear the queue; ``queue``: start
        when the last user action ends, at most ``queue_depth`` ahead: a further one
        replaces the last). Returns the instance alias."""
        if action not in self.library or action.startswith("live_"):
            raise KeyError(action)
        at = max(at_s, self.committed_s)
        if mode == "cut":
            self._drop_pending()
            entry = self._entry(action, at, "live")
            self._control_lines(entry.name, entry.action)
            self.pending.append(Pending(self._plan(entry), queued=False))
            self.events.append(f"{at:.3f} trigger {entry.name}")
            return entry.name
        queued = [p for p in self.pending if p.queued]
        if len(queued) >= self.options.queue_depth:
            self.pending.remove(queued[-1])
        self.pending = [p for p in self.pending if p.queued or p.planned.kind not in ("idle",)]
        start = max(at, self._user_end())
        entry = self._entry(action, start, "live")
        self._control_lines(entry.name, entry.action)
        self.pending.append(Pending(self._plan(entry), queued=True))
        self.events.append(f"{at:.3f} queue {entry.name} at {start:.3f}")
        return entry.name

    def command(self, name: str, at_s: float) -> str:
        """hold, rest, stop, idle_on, idle_off, idle_toggle."""
        at = max(at_s, self.committed_s)
        if name in ("hold", "stop", "rest"):
            self._drop_pending()
            action = {"hold": HOLD, "stop": STOP, "rest": REST}[name]
            entry = self._entry(action, at, "live")
            if name == "rest":
                self._control_lines(entry.name, entry.action)
                self.add_line(f"VaryExtent {{{entry.name}}} ABS 1")
                self.add_line(f"VaryAmplitude {{{entry.name}}} ABS 1")
            if name in ("hold", "stop"):
                self.idle_on = False
            if name == "stop":
                self.stop_at = at + self.options.blend.blend_s
            self.pending.append(Pending(self._plan(entry), queued=False))
            self.events.append(f"{at:.3f} {name} {entry.name}")
            return entry.name
        if name == "idle_on":
            self.idle_on = True
        elif name == "idle_off":
            self.idle_on = False
        elif name == "idle_toggle":
            self.idle_on = not self.idle_on
        else:
            raise KeyError(name)
        self.events.append(f"{at:.3f} {name}")
        return name

    def set_control(self, name: str, value: float, at_s: float) -> None:
        """Set a continuous control (see the module docstring for what each does)."""
        if name not in CONTROLS:
            raise KeyError(name)
        if not math.isfinite(value):
            raise ValueError(f"{name}: {value} is not a finite number")
        lo, hi = LIMITS.get(name, (-math.inf, math.inf))
        if not lo <= value <= hi:
            raise ValueError(f"{name}: {value:g} outside [{lo:g}, {hi:g}]")
        at = max(at_s, self.committed_s)
        old = self.controls.get(name)
        if old == value:
            return
        self.controls[name] = value
        self.events.append(f"{at:.3f} {name} = {value:g}")
        if name == "intensity":
            # applied lazily (advance): just before a pose it changes is streamed, so a
            # knob swept over many control steps re-plans each affected action once
            self._intensity_due = self._capture is not None
            if self.solve_ahead is not None:
                self._ahead_due = value  # sent by background(), after the step's push
            return
        if name in ("balance_x", "balance_y"):
            if not self.idle_on:
                self._idle_shift(at, amplitude=0.0)
            return
        if name == "amplitude":
            self._refresh_pending()
            return
        running = [i for i in self.timeline.instances
                   if i.kind in ("action", "rest", "gaze", "idle") and i.cut_s is None
                   and i.end_s > at + splice.EPS_S]
        for inst in running:
            if self._future_pose_lines(inst, name, at):
                self.timeline.replan_from(inst, at, self._extra(inst.alias))
        if name == "tension":
            values = {d: tension_at(self.skeleton, d, value) for d in self.tension_dofs}
            entry = self._entry(TENSION, at, "controls")
            for d, t in values.items():
                self.add_line(f"SetTension {{{entry.name} * * {d}}} ABS {number_text(t)} nm")
            self.pending.insert(0, Pending(self._plan(entry), queued=False))
        self._refresh_pending()

    def gaze(self, yaw_rad: float, pitch_rad: float, at_s: float) -> str | None:
        """Turn the head toward (yaw, pitch), blending from its present motion."""
        sk = self.skeleton
        g = self.options.gaze
        if GAZE not in self.library:
            return None
        at = max(at_s, self.committed_s)
        self.pending = [p for p in self.pending if p.planned.kind != "gaze"]
        entry = self._entry(GAZE, at, "gaze")
        self._control_lines(entry.name, entry.action)
        for dof, v in ((g.yaw_dof, yaw_rad), (g.pitch_dof, pitch_rad)):
            if dof in sk.dof_index_map:
                lo, hi = sk.limits(dof)
                self.add_line(f"SetDOFValue {{{entry.name} 0 0 {dof}}} ABS "
                              f"{number_text(min(max(v, lo), hi))}")
        self.add_line(f"VaryAmplitude {{{entry.name}}} ABS 1")
        self.add_line(f"VaryExtent {{{entry.name}}} ABS 1")
        self.pending.append(Pending(self._plan(entry), queued=False))
        self.events.append(f"{at:.3f} gaze {entry.name}")
        return entry.name

    # ----- mid-action changes ----------------------------------------------------------
    def _future_pose_lines(self, inst: Instance, name: str, at: float) -> bool:
        """Lines for the poses of ``inst`` that have not started by ``at``."""
        poses = self._pose_starts(inst)
        future = sorted(k for k, s in poses.items() if s >= at - splice.EPS_S)
        if not future:
            return False
        wrote = False
        for c, p, r in future:
            applied = self._applied.setdefault((inst.action_id, c, p, r), {})
            pat = f"{inst.alias} {c} {p} * {r}"
            if name == "tempo":
                new = float(self.controls["tempo"] or 1.0)
                base = applied.get("tempo", self._snapshot(inst, "tempo"))
                if new != base:
                    ratio = new / base
                    self.add_line(f"SetDuration {{{pat}}} REL {number_text(ratio)}")
                    self.add_line(f"SetHoldTime {{{pat}}} REL {number_text(ratio)}")
                    applied["tempo"] = new
                    wrote = True
            elif name == "extent":
                new = float(self.controls["extent"] or 1.0)
                base = applied.get("extent", self._snapshot(inst, "extent"))
                if new != base and inst.kind == "action":
                    self.add_line(f"VaryExtent {{{pat}}} REL {number_text(new / base)}")
                    applied["extent"] = new
                    wrote = True
            elif name == "tension":
                knob = self.controls["tension"]
                if knob is None:
                    continue
                for dof in sorted(inst.tracks):
                    if dof in self.tension_dofs:
                        t = tension_at(self.skeleton, dof, knob)
                        self.add_line(f"SetTension {{{inst.alias} {c} {p} {dof} {r}}} ABS "
                                      f"{number_text(t)} nm")
                        wrote = True
        return wrote

    def _snapshot(self, inst: Instance, name: str) -> float:
        """The value a control had for ``inst`` as a whole (its action-level lines)."""
        return self._action_level(inst.alias)[name]

    def _action_level(self, alias: str) -> dict[str, float]:
        """Products of an instance's action-level REL lines: its tempo, extent, amplitude."""
        have = {"tempo": 1.0, "extent": 1.0, "amplitude": 1.0}
        for a in self._by_alias.get(alias, []):
            if a.pattern.depth != 1 or a.prop.combine.value != "REL":
                continue
            if a.prop.name == "SetDuration":
                have["tempo"] *= float(a.prop.values["value"])
            elif a.prop.name == "VaryExtent":
                have["extent"] *= float(a.prop.values["extent"])
            elif a.prop.name == "VaryAmplitude":
                have["amplitude"] *= float(a.prop.values["amplitude"])
        return have

    def _refresh_pending(self) -> None:
        """Re-plan what is planned ahead with the present controls (queued user actions
        keep their order and start when the one before ends)."""
        keep: list[Pending] = []
        for p in self.pending:
            entry = p.planned.entry
            if p.planned.kind == "action":
                self._retarget(entry)
            if p.queued:
                entry.start_s = max(self.committed_s, self._user_end_before(keep))
            keep.append(Pending(self._plan(entry), p.queued))
        self.pending = keep

    def _user_end_before(self, earlier: Sequence[Pending]) -> float:
        end = self.committed_s
        for inst in self.timeline.instances:
            if inst.kind in ("action", "rest"):
                end = max(end, inst.end_s)
        for p in earlier:
            if p.planned.kind in ("action", "rest"):
                els = [e for v in p.planned.elements.values() for e in v]
                end = max(end, max((e.end_s for e in els), default=p.planned.start_s))
        return end

    def _retarget(self, entry: ScriptEntry) -> None:
        """Lines bringing a not yet started instance to the present controls."""
        alias = entry.name
        have = self._action_level(alias)
        for name, prop in (("tempo", "SetDuration"), ("extent", "VaryExtent"),
                           ("amplitude", "VaryAmplitude")):
            want = float(self.controls[name] or 1.0)
            if abs(want - have[name]) > 1e-12:
                ratio = want / have[name]
                self.add_line(f"{prop} {{{alias}}} REL {number_text(ratio)}")
                if name == "tempo":
                    self.add_line(f"SetHoldTime {{{alias}}} REL {number_text(ratio)}")
        knob = self.controls["tension"]
        if knob is not None and self._tension_written.get(alias) != knob:
            self._tension_written[alias] = knob
            for dof in entry.action.tracks():
                if dof in self.tension_dofs:
                    t = tension_at(self.skeleton, dof, knob)
                    self.add_line(f"SetTension {{{alias} * * {dof}}} ABS {number_text(t)} nm")
        self._intensity_lines(alias, entry.action)

    def _apply_intensity(self, until_s: float, next_s: float) -> None:
        """Bring running and planned-ahead actions to the present intensity from their next
        pose, once that pose starts within ``intensity_horizon_s`` of ``until_s`` (the change
        stays due until every affected action has it)."""
        horizon = until_s + self.intensity_horizon_s
        left = False
        for inst in self.timeline.instances:
            if inst.cut_s is not None or inst.end_s <= next_s + splice.EPS_S:
                continue
            starts = self._pose_starts(inst)
            stale = self._stale(inst.alias, inst.entry.action.name,
                                self._future_keys(inst, next_s, starts))
            if not stale:
                continue
            if min(starts.get(q, math.inf) for q in stale) > horizon:
                left = True
                continue
            if self._intensity_lines(inst.alias, inst.entry.action, set(stale)):
                self._capture_clear()
                self._collect_ahead()
                self.timeline.replan_from(inst, next_s, self._extra(inst.alias))
        for i, p in enumerate(self.pending):
            entry = p.planned.entry
            if not self._stale(entry.name, entry.action.name):
                continue
            if p.planned.start_s > horizon:
                left = True
                continue
            self._intensity_lines(entry.name, entry.action)
            self.pending[i] = Pending(self._plan(entry), p.queued)
        self._intensity_due = left

    # ----- idle ----------------------------------------------------------------------
    def _idle_shift(self, at: float, amplitude: float | None = None) -> None:
        o = self.options.idle
        if IDLE not in self.library:
            return
        sk = self.skeleton
        vary = 0.2 if o.seed else 0.0
        amp = o.amplitude_m if amplitude is None else amplitude
        a = amp * (1 + vary * float(self._rng.uniform(-1, 1))) * self._idle_side
        period = o.period_s * (1 + vary * float(self._rng.uniform(-1, 1)))
        self._idle_side = -self._idle_side
        entry = self._entry(IDLE, at, "idle")
        bx = float(self.controls["balance_x"] or 0.0)
        by = float(self.controls["balance_y"] or 0.0)
        values: dict[str, float] = {}
        if "balance_y_m" in sk.signal_names:
            values["balance_y_m"] = by
        if "balance_x_m" in sk.signal_names:
            values["balance_x_m"] = bx
        if o.signal in sk.signal_names:
            values[o.signal] = values.get(o.signal, 0.0) + a
        if o.sway_dof in sk.dof_index_map and amp > 0:
            values[o.sway_dof] = sk.rest_value(o.sway_dof) + o.sway_rad * (a / amp)
        for track, v in values.items():
            lo, hi = sk.limits(track)
            self.add_line(f"SetDOFValue {{{entry.name} 0 0 {track}}} ABS "
                          f"{number_text(min(max(v, lo), hi))}")
        self.add_line(f"SetDuration {{{entry.name} 0 0 *}} ABS {number_text(0.6 * period)}")
        self.add_line(f"SetHoldTime {{{entry.name} 0 0 *}} ABS {number_text(0.4 * period)}")
        self.add_line(f"VaryAmplitude {{{entry.name}}} ABS 1")
        self.add_line(f"VaryExtent {{{entry.name}}} ABS 1")
        self._intensity_lines(entry.name, entry.action)
        self.pending.append(Pending(self._plan(entry), queued=False))

    def _user_busy(self, t: float) -> bool:
        if any(p.planned.kind in ("action", "rest") for p in self.pending):
            return True
        return any(i.kind in ("action", "rest") and i.end_s > t + splice.EPS_S
                   for i in self.timeline.instances)

    # ----- the stream ----------------------------------------------------------------
    def advance(self, until_s: float, next_s: float) -> list[Instance]:
        """The stream will next send samples up to ``until_s``; splice every planned entry
        that starts by then, in (start, sequence) order. ``next_s`` is the first time not
        yet streamed (nothing before it changes). Schedules the next idle shift."""
        self.committed_s = next_s
        if self.idle_on and self.stop_at is None and not self._user_busy(next_s):
            idle = [i for i in self.timeline.instances if i.kind == "idle"]
            last_end = max((i.end_s for i in idle), default=-math.inf)
            pending_idle = any(p.planned.kind == "idle" for p in self.pending)
            if not pending_idle and last_end <= until_s + splice.EPS_S:
                self._idle_shift(max(next_s, last_end))
        if self._intensity_due:
            self._apply_intensity(until_s, next_s)
        done: list[Instance] = []
        while True:
            due = [p for p in self.pending if p.planned.start_s <= until_s + splice.EPS_S]
            if not due:
                break
            p = min(due, key=lambda q: (q.planned.start_s, q.planned.seq))
            self.pending.remove(p)
            if p.planned.start_s < next_s - splice.EPS_S:  # late: move to now and re-plan
                p.planned.entry.start_s = next_s
                p = Pending(self._plan(p.planned.entry), p.queued)
            inst = self.timeline.splice(p.planned)
            if inst.kind == "tension":
                self.timeline.apply_tension(inst, tension_values(
                    inst.alias, self._extra(inst.alias), self.skeleton))
            done.append(inst)
        return done

    @property
    def brep(self) -> BRep:
        return self.timeline.brep

    def take(self, end_s: float) -> TakeRecord:
        """The recording: every spliced entry, every line (dead ones included so that the
        merge order of the rest is what it was live)."""
        entries = [(i.alias, i.entry.action.name, i.start_s, i.entry.track)
                   for i in self.timeline.instances]
        return TakeRecord(
            robot=self.skeleton.robot, entries=entries,
            edit_lines=[*self._header(), *self.take_lines], actions_text=self.actions_text,
            sketches=self.sketch_names, base_edits=self.edit_paths,
            action_paths=self.action_paths, options=self.options, end_s=end_s,
            world=dict(self.world))


__all__ = [
    "CONTROLS", "LIMITS", "GazeOptions", "IdleOptions", "LivePlanner", "PlannerOptions",
    "RequestCapture", "ShapeCapture", "ShapePose", "SolveAhead", "TakeRecord",
    "generated_actions_text", "replan_take", "restate_shape_line", "tension_at", "write_take",
]
