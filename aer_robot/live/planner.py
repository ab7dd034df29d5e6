"""The incremental planner: a BRep extended while it is performed (thesis 10.2.6).

"It is straightforward to extend the system to interactive applications ... The system
simply needs to plan one or two actions ahead of the current time." :class:`LivePlanner`
does that on top of :class:`~aer_robot.live.timeline.TakeTimeline`:

- **Commit horizon.** The session tells the planner up to which time commands have been
  streamed; nothing before it ever changes. A trigger takes effect at the first
  uncommitted control step. Triggered actions are planned at once by the real MPI (7.4)
  but spliced (cut, blended) only when the stream reaches their start, so actions queued
  one or two ahead can still be re-planned or dropped.
- **Controls** (7.3.3 properties written as edit lines of the take): tempo (SetDuration and
  SetHoldTime REL), extent (VaryExtent REL, 5.6.2), amplitude (VaryAmplitude REL, 5.6.1: an
  action-level property, so it applies from the next action), tension (SetTension ABS on the
  normalised very_loose..very_tense scale of 6.3.5/10.2.6, a 0..1 knob interpolated per
  joint), gaze (a head movement toward a yaw/pitch), balance offset (balance_x_m /
  balance_y_m signals) and the shape-set intensity (passed through; no shape solver is
  plugged into live planning yet). A change applies from the next transition: later poses
  of running actions get lines and are re-planned, queued actions are re-planned; tension
  and gaze change smoothly within the current transition (a tension split; a gaze
  movement that blends from the present head motion).
- **Idle**: with nothing triggered the character shifts its weight (the balance signal of
  GenerateWeightShifts, 7.3.3 and 9.3.4) with a small torso sway, one shift ahead.
- **hold** freezes softly (everything settles), **rest** returns to the rest pose, **stop**
  holds and ends the take.
- **Recording**: every spliced entry and every line is kept (lines append-only, so a line's
  merge order in the take's .edits file is the one it had live); :meth:`LivePlanner.take`
  returns the script and edits that :func:`~aer_robot.live.timeline.plan_take` re-plans to
  the same motion.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final, Literal

import numpy as np

from aer_robot.actions import ActionDesc, ScriptEntry
from aer_robot.brep import BRep
from aer_robot.errors import InputError, SourceLocation
from aer_robot.formats.properties import parse_property_lines
from aer_robot.labels import parse_pattern
from aer_robot.live import splice
from aer_robot.live.timeline import (
    GAZE,
    HOLD,
    IDLE,
    REST,
    STOP,
    TENSION,
    BlendOptions,
    Instance,
    Planned,
    TakeTimeline,
    alias_for,
    tension_values,
)
from aer_robot.mpi import Attachment, Planner
from aer_robot.properties.base import Channel, Level, Origin, Registry, bind
from aer_robot.skeleton import TENSION_LEVELS, Skeleton

CONTROLS: Final = ("tempo", "extent", "amplitude", "tension", "intensity", "balance_x",
                   "balance_y")
#: neutral values: no edit line is written for them
NEUTRAL: Final[dict[str, float]] = {"tempo": 1.0, "extent": 1.0, "amplitude": 1.0,
                                    "intensity": 0.0, "balance_x": 0.0, "balance_y": 0.0}
LEVELS: Final = tuple(TENSION_LEVELS)
Mode = Literal["cut", "queue"]


def tension_at(skeleton: Skeleton, dof: str, knob: float) -> float:
    """The tension (N.m/rad) of a 0..1 knob on the joint's normalised scale (6.3.5):
    0 = very_loose, 0.25 = loose, 0.5 = medium, 0.75 = tense, 1 = very_tense; linear in
    between on the joint's own (calibrated) levels."""
    k = min(max(knob, 0.0), 1.0) * (len(LEVELS) - 1)
    i = min(math.floor(k), len(LEVELS) - 2)
    f = k - i
    lo = skeleton.tension_level(dof, LEVELS[i])
    hi = skeleton.tension_level(dof, LEVELS[i + 1])
    return lo + (hi - lo) * f


def _num(x: float) -> str:
    """Shortest round-trip text of a float, as the formats read numbers (no nan/inf)."""
    if not math.isfinite(x):
        raise ValueError(f"not a finite number: {x}")
    text = repr(float(x))
    return text


@dataclass(frozen=True)
class IdleOptions:
    enabled: bool = True
    signal: str = "balance_y_m"
    amplitude_m: float = 0.012
    period_s: float = 3.0
    sway_dof: str = "abdomen_roll"
    sway_rad: float = 0.03
    seed: int = 0


@dataclass(frozen=True)
class GazeOptions:
    yaw_dof: str = "neck_yaw"
    pitch_dof: str = "head_pitch"
    time_s: float = 0.4


@dataclass(frozen=True)
class PlannerOptions:
    """Everything the mapping file's [session], [idle], [gaze] and [rest] sections set."""

    queue_depth: int = 2
    blend: BlendOptions = field(default_factory=BlendOptions)
    idle: IdleOptions = field(default_factory=IdleOptions)
    gaze: GazeOptions = field(default_factory=GazeOptions)
    rest_time_s: float = 1.5
    tension_dofs: str = "@arms, @head, @torso"
    take_name: str = "take"


def generated_actions_text(skeleton: Skeleton, options: PlannerOptions) -> str:
    """The take's own action descriptions (written to ``TAKE.act``): hold, stop, rest, idle,
    gaze and the tension-change marker. Values that vary per use are edit lines."""
    rest = "\n".join(f"dof {d.name} {_num(d.rest_rad)}" for d in skeleton.dofs)
    sig = "\n".join(f"dof {s.name} {_num(s.default)}" for s in skeleton.signals
                    if s.name in ("balance_x_m", "balance_y_m"))
    idle_dofs = [n for n in (options.idle.signal, "balance_x_m") if n in skeleton.signal_names]
    if options.idle.sway_dof and options.idle.sway_dof in skeleton.dof_index_map:
        idle_dofs.append(options.idle.sway_dof)
    idle = "\n".join(f"dof {n} {_num(skeleton.rest_value(n))}" for n in dict.fromkeys(idle_dofs))
    gaze = "\n".join(f"dof {n} {_num(skeleton.rest_value(n))}"
                     for n in (options.gaze.yaw_dof, options.gaze.pitch_dof)
                     if n in skeleton.dof_index_map)
    empty = "<Pose>\nSetDuration ABS 0\n</Pose>"
    parts = [
        "# Actions of a live take (aer live): generated; values that vary are edit lines.",
        f"<Action> {HOLD}\n{empty}\n</Action>",
        f"<Action> {STOP}\n{empty}\n</Action>",
        f"<Action> {TENSION}\n{empty}\n</Action>",
        f"<Action> {REST}\n<Pose>\nSetDuration ABS {_num(options.rest_time_s)}\n{rest}\n"
        f"{sig}\n</Pose>\n</Action>",
    ]
    if idle:
        parts.append(f"<Action> {IDLE}\n<Pose>\nSetDuration ABS 1\n{idle}\n</Pose>\n</Action>")
    if gaze:
        parts.append(f"<Action> {GAZE}\n<Pose>\nSetDuration ABS {_num(options.gaze.time_s)}\n"
                     f"{gaze}\n</Pose>\n</Action>")
    return "\n\n".join(parts) + "\n"


@dataclass
class Pending:
    """An entry planned ahead, spliced when the stream reaches its start."""

    planned: Planned
    queued: bool  # a user action waiting for the previous one to end


@dataclass
class TakeRecord:
    """What a take consists of: entries (alias, action, start, script track), its edit
    lines in order, the generated actions' text and the inputs it was played with."""

    robot: str
    entries: list[tuple[str, str, float, str]]
    edit_lines: list[str]
    actions_text: str
    sketches: list[str]
    base_edits: list[str]
    action_paths: list[str]
    options: PlannerOptions
    end_s: float


class LivePlanner:
    """See the module docstring. ``library`` maps action names to bound descriptions (the
    scene's and the shipped ones); the generated ``live_*`` actions are added here."""

    def __init__(self, skeleton: Skeleton, library: Mapping[str, ActionDesc], *,
                 registry: Registry, sketches: Sequence[tuple[str, list[Attachment]]] = (),
                 edits: Sequence[tuple[str, list[Attachment]]] = (),
                 options: PlannerOptions | None = None, planner: Planner | None = None,
                 sketch_names: Sequence[str] = (), edit_paths: Sequence[str] = (),
                 action_paths: Sequence[str] = ()) -> None:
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
        self.timeline = TakeTimeline(skeleton, list(sketches), list(edits),
                                     planner or Planner(registry), self.options.blend)
        self.seq = 0
        self.committed_s = 0.0
        self.pending: list[Pending] = []
        self.controls: dict[str, float | None] = {**NEUTRAL, "tension": None}
        self.idle_on = self.options.idle.enabled
        self._idle_side = 1.0
        self._rng = np.random.default_rng(self.options.idle.seed)
        self.stop_at: float | None = None
        self.plan_times_s: list[float] = []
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

    # ----- edit lines ------------------------------------------------------------------
    def add_line(self, text: str) -> Attachment:
        """Append one line to the take's edits (bound exactly as ``aer plan`` will bind
        the written file: same channel, order and location)."""
        lineno = len(self.take_lines) + 1 + len(self._header())
        calls = parse_property_lines("\n" * (lineno - 1) + text + "\n", self.edits_path)
        if len(calls) != 1:
            raise ValueError(f"not one property line: {text!r}")
        call = calls[0]
        ptxt = call.pattern.text if call.pattern else "{*}"
        ploc = call.pattern.loc if call.pattern else call.loc
        pattern = parse_pattern(ptxt, self.skeleton, ploc)
        level = Level(pattern.depth - 1)
        prop = bind(call, Origin(Channel.EDIT, self.edits_name, level, len(self._all_take),
                                 ptxt, call.loc), self.registry)
        att = Attachment(prop, pattern)
        self.take_lines.append(text)
        self._all_take.append(att)
        self._by_alias.setdefault(pattern.name, []).append(att)
        return att

    @staticmethod
    def _header() -> list[str]:
        return ["# Edits of a live take (aer live), in the order they were made.",
                "# Per action instance: the live controls when it was planned, then changes."]

    def _extra(self, alias: str) -> list[tuple[str, list[Attachment]]]:
        return [(self.edits_name, list(self._by_alias.get(alias, [])))]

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
            self.add_line(f"SetDuration {{{alias}}} REL {_num(tempo)}")
            self.add_line(f"SetHoldTime {{{alias}}} REL {_num(tempo)}")
        extent = float(self.controls["extent"] or 1.0)
        if extent != 1.0:
            self.add_line(f"VaryExtent {{{alias}}} REL {_num(extent)}")
        amp = float(self.controls["amplitude"] or 1.0)
        if amp != 1.0:
            self.add_line(f"VaryAmplitude {{{alias}}} REL {_num(amp)}")
        knob = self.controls["tension"]
        if knob is not None:
            self._tension_written[alias] = knob
            for dof in desc.tracks():
                if dof in self.tension_dofs:
                    t = tension_at(self.skeleton, dof, knob)
                    self.add_line(f"SetTension {{{alias} * * {dof}}} ABS {_num(t)} nm")

    def _plan(self, entry: ScriptEntry) -> Planned:
        op = self.timeline.plan(entry, self._extra(entry.name))
        self.plan_times_s.append(op.plan_s)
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
        at = max(at_s, self.committed_s)
        old = self.controls.get(name)
        if old == value:
            return
        self.controls[name] = value
        self.events.append(f"{at:.3f} {name} = {value:g}")
        if name in ("intensity", "balance_x", "balance_y"):
            if name != "intensity" and not self.idle_on:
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
                self.add_line(f"SetTension {{{entry.name} * * {d}}} ABS {_num(t)} nm")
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
                              f"{_num(min(max(v, lo), hi))}")
        self.add_line(f"VaryAmplitude {{{entry.name}}} ABS 1")
        self.add_line(f"VaryExtent {{{entry.name}}} ABS 1")
        self.pending.append(Pending(self._plan(entry), queued=False))
        self.events.append(f"{at:.3f} gaze {entry.name}")
        return entry.name

    # ----- mid-action changes ----------------------------------------------------------
    def _future_pose_lines(self, inst: Instance, name: str, at: float) -> bool:
        """Lines for the poses of ``inst`` that have not started by ``at``."""
        poses: dict[tuple[int, int, int], float] = {}
        for tr in inst.tracks:
            for e in self.timeline.elements_of(inst, tr):
                lb = e.label
                if lb.cycle < 0 or lb.pose < 0:
                    continue
                key = (lb.cycle, lb.pose, max(lb.rep, 0))
                poses[key] = min(poses.get(key, math.inf), e.start_s)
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
                    self.add_line(f"SetDuration {{{pat}}} REL {_num(ratio)}")
                    self.add_line(f"SetHoldTime {{{pat}}} REL {_num(ratio)}")
                    applied["tempo"] = new
                    wrote = True
            elif name == "extent":
                new = float(self.controls["extent"] or 1.0)
                base = applied.get("extent", self._snapshot(inst, "extent"))
                if new != base and inst.kind == "action":
                    self.add_line(f"VaryExtent {{{pat}}} REL {_num(new / base)}")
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
                                      f"{_num(t)} nm")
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
                self.add_line(f"{prop} {{{alias}}} REL {_num(ratio)}")
                if name == "tempo":
                    self.add_line(f"SetHoldTime {{{alias}}} REL {_num(ratio)}")
        knob = self.controls["tension"]
        if knob is not None and self._tension_written.get(alias) != knob:
            self._tension_written[alias] = knob
            for dof in entry.action.tracks():
                if dof in self.tension_dofs:
                    t = tension_at(self.skeleton, dof, knob)
                    self.add_line(f"SetTension {{{alias} * * {dof}}} ABS {_num(t)} nm")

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
                          f"{_num(min(max(v, lo), hi))}")
        self.add_line(f"SetDuration {{{entry.name} 0 0 *}} ABS {_num(0.6 * period)}")
        self.add_line(f"SetHoldTime {{{entry.name} 0 0 *}} ABS {_num(0.4 * period)}")
        self.add_line(f"VaryAmplitude {{{entry.name}}} ABS 1")
        self.add_line(f"VaryExtent {{{entry.name}}} ABS 1")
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
            action_paths=self.action_paths, options=self.options, end_s=end_s)


def write_take(record: TakeRecord, directory: Path) -> Path:
    """Write ``NAME.scene``, ``NAME.edits`` and ``NAME.act`` of a take into ``directory``;
    returns the scene path. ``aer plan NAME.scene`` re-plans it (``set timeline take``)."""
    import os

    directory.mkdir(parents=True, exist_ok=True)
    name = record.options.take_name
    (directory / f"{name}.act").write_text(record.actions_text, encoding="utf-8")
    (directory / f"{name}.edits").write_text("\n".join(record.edit_lines) + "\n",
                                             encoding="utf-8")

    def rel(p: str) -> str:
        path = Path(p)
        if not path.exists():
            return p  # a shipped name
        try:
            out = os.path.relpath(path.resolve(), directory.resolve())
        except ValueError:
            out = str(path.resolve())
        if any(ch.isspace() for ch in out):
            raise InputError(SourceLocation(p), "a path with spaces",
                             "action, sketch and edit paths without spaces (scene files "
                             "cannot name them)")
        return out

    b = record.options.blend
    lines = [
        f"# A live take recorded by aer live ({record.end_s:.2f} s). Re-plan it with",
        f"#   aer plan {name}.scene -o plan.json",
        f"robot {record.robot}",
        "set timeline take",
        f"set live_blend_s {_num(b.blend_s)}",
        f"set live_max_start_slope {_num(b.max_start_slope)}",
        f"set live_tension_ramp_s {_num(b.tension_ramp_s)}",
        "actions " + " ".join([f"{name}.act", *(rel(p) for p in record.action_paths)]),
    ]
    lines += [f"sketch {rel(s)}" for s in record.sketches]
    lines += [f"edits {rel(e)}" for e in record.base_edits]
    lines.append(f"edits {name}.edits")
    tracks: dict[str, list[tuple[str, str, float]]] = {}
    for alias, action, start, track in record.entries:
        tracks.setdefault(track, []).append((alias, action, start))
    for track, ents in tracks.items():
        lines.append(f"track {track}")
        for alias, action, start in sorted(ents, key=lambda x: x[2]):
            lines.append(f"  {_num(start)} {action} as {alias}")
    path = directory / f"{name}.scene"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def replan_take(scene: str | Path, *, robot: str | None = None,
                registry: Registry | None = None) -> object:
    """Load a take's scene and plan it with the take timeline (what ``aer plan`` does for
    ``set timeline take`` once dispatched there). Returns the BRep."""
    from aer_robot.formats.scene import read_scene
    from aer_robot.live.timeline import plan_take
    from aer_robot.scene import find_scene, load_scene

    path = find_scene(str(scene))
    inputs = load_scene(path, robot=robot, registry=registry)
    node = read_scene(path)
    inputs.meta["settings"] = {k: t.text for k, t in node.settings.items()}
    return plan_take(inputs, Planner(registry) if registry is not None else None)


__all__ = [
    "CONTROLS", "GazeOptions", "IdleOptions", "LivePlanner", "PlannerOptions", "TakeRecord",
    "generated_actions_text", "replan_take", "tension_at", "write_take",
]
