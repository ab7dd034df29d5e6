"""The Movement Property Integrator (7.4): from script, sketches and edits to a BRep.

Operators in the thesis's order: **Q** generators (7.4.1); **alpha** attaches sketch and edit
properties by label pattern (composites expand, applicators attach); push-down to the
lowest level a property acts at (7.4.2); **M1** signals, **M2** the shape solver (a plug-in,
:class:`ShapeSolver`), the base layout (one transition element per DOF entry), **M3** shape,
**M4** timing, **M5** transition, **M6** post-burn-in, each a merge then apply; **F** the
time planner (ch 8), posture as rest, solver filter, limit filter. Deterministic plan JSON.
docs/core.md, "aer_robot/mpi.py".
"""

from __future__ import annotations

import gc
from collections import defaultdict
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from aer_robot.actions import Node, Script, ScriptEntry, add_dof_node, instantiate
from aer_robot.brep import (
    MAX_PLAN_DURATION_S,
    MAX_PLAN_ELEMENTS,
    SPACER_TRACK,
    BRep,
    Provenance,
    TransitionElement,
)
from aer_robot.errors import InputError, PlanError, SourceLocation
from aer_robot.labels import Label, LabelPattern
from aer_robot.merge import (
    DEFAULT_DURATION_S,
    DEFAULT_HOLD_S,
    base_timing,
    base_value,
    merge_by_type,
    merged_dof_values,
    merged_signal_values,
)
from aer_robot.properties.base import (
    Category,
    Channel,
    Combine,
    Level,
    Origin,
    Property,
    Registry,
)
from aer_robot.properties.composite import CompositeProperty
from aer_robot.properties.timing import BeatLayers
from aer_robot.skeleton import Skeleton
from aer_robot.timeplanner import (
    ActionInstance,
    SyncLink,
    TimeReport,
    TimeSync,
    plan_time,
    spacers_for_gaps,
)

# members as constants for the per-node loops: Python 3.11 reads an Enum class's attribute
# through EnumType.__getattr__, some ten times a plain attribute read
_L_DOF, _L_POSE, _L_CYCLE, _SOLVING = Level.DOF, Level.POSE, Level.CYCLE, Category.SHAPE_SOLVER
_POSE = "SetCharShapeParam"  # the sketch property whose posture is the plan's rest


@dataclass(frozen=True)
class Attachment:
    """A sketch or edit line: a property and the label pattern it is attached with."""

    prop: Property
    pattern: LabelPattern


@dataclass(frozen=True)
class ShapeRequest:
    """What the shape solver gets for one pose (M2, 7.4.2): its merged shape-solver
    properties (the data store D), the pose's signal values, the previous pose's DOF values
    and the world's named objects."""

    skeleton: Skeleton
    label: Label
    properties: tuple[Property, ...]
    signals: dict[str, float]
    previous: dict[str, float]
    world: dict[str, tuple[float, float, float]]
    #: every track the pose's action controls (the solver writes only their body zones)
    action_tracks: tuple[str, ...] = ()
    #: the pose's own merged joint values (held by the solver, counted by the balance)
    dof_values: dict[str, float] = field(default_factory=dict)


class ShapeSolver(Protocol):
    """Solves a pose from shape-solver properties; returns DOF values (radians) and signal
    values to attach to the pose as SetDOFValue properties of the SOLVER channel, and hands
    over what it could not honour with ``take_warnings``."""

    def solve_pose(self, request: ShapeRequest) -> dict[str, float]: ...

    def take_warnings(self) -> list[str]: ...


@dataclass
class PlanInputs:
    """Everything the planner needs, already parsed and bound."""

    skeleton: Skeleton
    script: Script
    sketches: list[tuple[str, list[Attachment]]] = field(default_factory=list)
    edits: list[tuple[str, list[Attachment]]] = field(default_factory=list)
    world: dict[str, tuple[float, float, float]] = field(default_factory=dict)
    meta: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    #: every file the inputs were read from (for ``aer rehearse --watch``)
    files: list[Path] = field(default_factory=list)
    #: warn about an edit line that matches nothing (off where a caller plans part of a
    #: script with all its edits, as a live take does action by action)
    warn_unmatched_edits: bool = True
    #: plan a scene of which the robot performs less than half of the DOF entries (else
    #: that is an InputError naming the missing DOFs; ``aer plan --allow-missing``)
    allow_missing: bool = False
    #: the beats of the scene's audio in plan time (s; ``SyncToBeats`` locks poses to them)
    beats_s: tuple[float, ...] = ()


@dataclass
class PlanContext:
    """State shared by properties while a plan is built."""

    skeleton: Skeleton
    brep: BRep
    script: Script
    registry: Registry
    world: dict[str, tuple[float, float, float]]
    roots: list[Node] = field(default_factory=list)
    instances: list[ActionInstance] = field(default_factory=list)
    elements: dict[Node, TransitionElement] = field(default_factory=dict)
    links: list[SyncLink] = field(default_factory=list)
    syncs: list[TimeSync] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    solver: ShapeSolver | None = None
    time_report: TimeReport | None = None
    #: merged property per group of identical instances (pushed-down properties are shared
    #: by many DOF entries, so most merges repeat)
    merge_cache: dict[tuple[int, ...], Any] = field(default_factory=dict)
    #: the beats of the scene's audio (PlanInputs.beats_s)
    beats_s: tuple[float, ...] = ()

    def warn(self, msg: str) -> None:
        if msg not in self.warnings:
            self.warnings.append(msg)

    def element(self, node: Node) -> TransitionElement | None:
        return self.elements.get(node)

    def roots_named(self, pattern: str) -> list[Node]:
        lp = LabelPattern(name=pattern)
        return [r for r in self.roots if lp.matches_action(r.label.action)]

    def pose_elements(self, pose: Node) -> list[TransitionElement]:
        out = []
        for c in pose.children:
            e = self.elements.get(c)
            if e is not None:
                out.append(e)
        return out


def wants_take_timeline(inputs: PlanInputs) -> bool:
    """Whether the scene chose the take timeline (``set timeline take``, a recorded live
    take): its caller plans it with ``aer_robot.live.takes.plan_inputs``."""
    settings = inputs.meta.get("settings", {})
    return isinstance(settings, dict) and settings.get("timeline") == "take"


class Planner:
    """Runs the MPI. Pass a shape solver to enable M2 (the body shape solver, ch 5)."""

    def __init__(self, registry: Registry | None = None, solver: ShapeSolver | None = None
                 ) -> None:
        from aer_robot.properties.registry import default_registry

        self.registry = registry or default_registry()
        self.solver = solver

    def plan(self, inputs: PlanInputs) -> BRep:
        """Run every operator and return the converged BRep (deterministic)."""
        # Planning allocates many small linked objects; the cyclic collector would rescan
        # them repeatedly (and everything else alive) for no gain, so pause it meanwhile.
        was_enabled = gc.isenabled()
        gc.disable()
        try:
            return self._plan(inputs)
        finally:
            if was_enabled:
                gc.enable()

    def _plan(self, inputs: PlanInputs) -> BRep:
        if wants_take_timeline(inputs):
            raise PlanError("a recorded live take (set timeline take) keeps its performed "
                            "timing: plan it with aer_robot.live.takes.plan_inputs, not the MPI")
        sk = inputs.skeleton
        script = inputs.script.copy()
        ctx = PlanContext(sk, BRep(sk), script, self.registry, dict(inputs.world),
                          solver=self.solver, warnings=list(inputs.warnings),
                          beats_s=tuple(inputs.beats_s))
        channels = [*inputs.sketches, *inputs.edits]

        # Q: generators.
        for _, atts in channels:
            for att in atts:
                if att.prop.category is Category.GENERATOR:
                    gen = getattr(att.prop, "generate", None)
                    if gen is None:
                        raise PlanError(f"generator {att.prop.name} has no generate()")
                    gen(ctx, att.pattern)

        # Instantiate the script's actions, after checking the plan they make fits the
        # limits (before the memory is spent: a <Cycle> 1000000 stops here at once).
        check_script_size(script)
        entries_total = 0
        missing_entries: defaultdict[str, int] = defaultdict(int)
        for i, entry in enumerate(script.entries()):
            self._report_missing(ctx, entry)
            root = instantiate(entry, i)
            entries_total += _count_missing(ctx, root, missing_entries)
            _drop_missing_dofs(ctx, root)
            ctx.roots.append(root)
            ctx.instances.append(ActionInstance(i, entry.name, entry.track, entry.start_s))
        _check_coverage(inputs, entries_total, missing_entries)

        # alpha: attach sketch and edit properties (composites expand, applicators attach).
        # A sketch is written for any script, so its lines may match nothing here; an edit
        # line that matches nothing is a mistake worth a warning (a typo in its label).
        levels: dict[int, dict[Level, list[Node]]] = {}
        for _, atts in inputs.sketches:
            for att in atts:
                self._attach(ctx, att, levels)
        for _, atts in inputs.edits:
            for att in atts:
                if (not self._attach(ctx, att, levels) and inputs.warn_unmatched_edits
                        and att.prop.category is not Category.GENERATOR):
                    ctx.warn(f"{att.prop.origin.loc}: {att.pattern} matches nothing in this "
                             f"script: {att.prop.name} not applied")

        # Composites expand into their low-level properties first (7.4.2).
        for root in ctx.roots:
            for node in root.walk():
                _expand_composites(node)
        # M2: the shape solver writes SetDOFValue properties into the poses (adding DOF
        # entries for the joints it sets) before push-down, so everything attached above a
        # pose reaches the new entries too. It reads the poses' signal values (M1's data).
        if any(_has_category(r, Category.SHAPE_SOLVER) for r in ctx.roots):
            self._shape_solver(ctx)
        # Push down to each property's minimum level.
        for root in ctx.roots:
            _push_down(root)

        self._layout(ctx)
        # M1 signals, M3 shape, M4 timing, M5 transition, M6 post-burn-in: each a merge
        # then apply over every action level, in that order (7.4.2).
        phases = self._bucket(ctx)
        for phase in (1, 3, 4, 5, 6):
            for node, props in phases[phase]:
                for merged in merge_by_type(props, ctx.merge_cache):
                    merged.apply(ctx, node)
            ctx.brep.touched()

        # F: time planner, the posture as rest, the solver's filter, the joint-limit filter
        ctx.time_report = plan_time(ctx.brep, ctx.instances, ctx.links, ctx.syncs)
        self._rest_posture(ctx, inputs)
        for w in getattr(ctx.solver, "filter_plan", lambda b: [])(ctx.brep):
            ctx.warn(w)  # the solver's plan filter (the body shape solver's: docs/shape.md)
        _check_plan_duration(ctx, script)
        _limit_filter(ctx)
        ctx.brep.validate()
        ctx.brep.warnings = list(ctx.warnings)
        ctx.brep.meta = dict(inputs.meta)
        ctx.brep.meta["time_planner"] = list(ctx.time_report.steps)
        ctx.brep.meta["actions"] = [
            {"action_id": a.action_id, "name": a.name, "track": a.script_track,
             "script_start_s": a.script_start_s} for a in ctx.instances
        ]
        return ctx.brep

    # ----- alpha ---------------------------------------------------------------------
    def _attach(self, ctx: PlanContext, att: Attachment,
                levels: dict[int, dict[Level, list[Node]]] | None = None) -> int:
        """Attach one sketch or edit line; returns how many actions or nodes it reached.
        ``levels``: per root (by id) its nodes by level, kept between calls while the trees
        are unchanged (attaching adds properties, never nodes; an applicator may do anything,
        so it clears them)."""
        prop, pattern = att.prop, att.pattern
        if prop.category is Category.GENERATOR:
            return 0
        for miss in pattern.missing:
            ctx.warn(f"{prop.origin.loc}: {pattern} names {miss}, which robot "
                     f"{ctx.skeleton.robot} lacks: not applied there")
        if prop.category is Category.APPLICATOR:
            applier = getattr(prop, "attach_to", None)
            if applier is None:
                raise PlanError(f"applicator {prop.name} has no attach_to()")
            roots = [r for r in ctx.roots if pattern.matches_action(r.label.action)]
            applier(ctx, roots)
            if levels is not None:
                levels.clear()
            return len(roots)
        reached = 0
        for root in ctx.roots:
            if not pattern.matches_action(root.label.action):
                continue
            by_level = None
            if levels is not None:
                by_level = levels.get(id(root))
                if by_level is None:
                    by_level = levels[id(root)] = _level_index(root)
            for node in _nodes_at(root, pattern, by_level):
                node.attached.append(prop)
                reached += 1
        return reached

    @staticmethod
    def _report_missing(ctx: PlanContext, entry: ScriptEntry) -> None:
        missing = ctx.skeleton.missing_dofs(entry.action.tracks())
        if missing:
            ctx.warn(f"{entry.action.loc}: action {entry.action.name} controls "
                     f"{', '.join(missing)}, which robot {ctx.skeleton.robot} lacks: "
                     "those DOF entries are not performed")

    # ----- M2 ------------------------------------------------------------------------
    def _shape_solver(self, ctx: PlanContext) -> None:
        previous: dict[str, float] = {}
        unsolved: dict[str, int] = {}
        beat_layers = BeatLayers(ctx)  # actions on a beat keep to their own DOFs (8.3)
        for root in ctx.roots:
            for pose in root.at_level(Level.POSE):
                ancestors = [a for a in (pose.parent, pose.parent.parent if pose.parent else None)
                             if a is not None]
                props = [p for a in ancestors for p in a.attached if p.category is _SOLVING]
                props += [p for p in (*pose.attached, *pose.calc) if p.category is _SOLVING]
                for n in pose.children:
                    props.extend(p for p in n.attached if p.category is _SOLVING)
                if not props:
                    continue
                merged = tuple(merge_by_type(props))
                if ctx.solver is None:
                    for p in merged:
                        for src in p.sources or [p]:
                            key = f"{src.name} ({src.origin.channel_name})"
                            unsolved[key] = unsolved.get(key, 0) + 1
                    continue
                signals = merged_signal_values(pose, ctx.skeleton)
                root = pose.ancestor(Level.ACTION)
                tracks = tuple(dict.fromkeys(n.track for n in root.at_level(Level.DOF)))
                own = merged_dof_values(pose, ctx.skeleton)
                req = ShapeRequest(ctx.skeleton, pose.label, merged, signals, dict(previous),
                                   ctx.world, action_tracks=tracks, dof_values=own)
                solved = beat_layers.keep(root, merged, ctx.solver.solve_pose(req))
                for w in ctx.solver.take_warnings():
                    ctx.warn(w)
                set_value = ctx.registry.get("SetDOFValue")
                if set_value is None:
                    raise PlanError("the registry has no SetDOFValue property")
                for track, value in solved.items():
                    node = add_dof_node(pose, track)
                    node.attached.append(set_value(
                        combine=Combine.ABS, values={"value": float(value)},
                        origin=Origin(Channel.SOLVER, "solver", Level.POSE, 0,
                                      str(pose.label), merged[0].origin.loc)))
                    # pose-level timing and transition properties reach the new entry too
                    for p in pose.parent.attached if pose.parent else []:
                        if p.min_level == Level.DOF and p not in node.attached:
                            node.attached.append(p)
                previous.update(solved)
        for key, count in unsolved.items():
            ctx.warn(f"no body shape solver is plugged in: {key} not applied to {count} pose(s)")

    def _rest_posture(self, ctx: PlanContext, inputs: PlanInputs) -> None:
        """A sketch's posture (SetCharShapeParam), solved for the whole body: the rest, 9.2."""
        props = [a.prop for _, atts in inputs.sketches for a in atts if a.prop.name == _POSE]
        if not props or ctx.solver is None or not ctx.roots:
            return
        solved = ctx.solver.solve_pose(ShapeRequest(
            ctx.skeleton, Label("__posture__"), tuple(merge_by_type(props)), {}, {},
            ctx.world, action_tracks=tuple(ctx.skeleton.track_names)))
        for w in ctx.solver.take_warnings():
            ctx.warn(w.replace(str(Label("__posture__")), "the character's posture"))
        ctx.brep.set_rest({t: v for t, v in solved.items() if t in ctx.skeleton.track_index_map})
        ctx.brep.neutral_to_rest(_POSE, "sketch")

    # ----- base layout (AddTransitionElement for every DOF entry) ---------------------
    def _layout(self, ctx: PlanContext) -> None:
        spans: list[tuple[float, float]] = []
        brep = ctx.brep
        dur_cls = ctx.registry.get("SetDuration")
        hold_cls = ctx.registry.get("SetHoldTime")
        for root, inst in zip(ctx.roots, ctx.instances, strict=True):
            cursor = inst.script_start_s
            for cycle in root.children:
                for pose in cycle.children:
                    pose_end = cursor
                    # one (immutable) provenance for every element of the pose
                    laid_out = Provenance("layout", "planner", str(pose.label),
                                          f"pose starts at {cursor:.3f} s in the base layout")
                    for node in pose.children:
                        d, h = base_timing(node.attached, dur_cls, hold_cls, ctx.merge_cache)
                        e = TransitionElement(
                            track=node.track, label=node.label, action_id=root.action_id,
                            start_s=cursor, duration_s=d, hold_s=h, base_duration_s=d,
                            base_hold_s=h, tags={"base_start_s": cursor},
                            provenance={"start_s": [laid_out]},
                        )
                        brep.add_transition_element(e)
                        ctx.elements[node] = e
                        end = cursor + d + h  # e.end_s
                        if end > pose_end:
                            pose_end = end
                    if not pose.children:
                        d = base_value(pose.attached, dur_cls, DEFAULT_DURATION_S)
                        h = base_value(pose.attached, hold_cls, DEFAULT_HOLD_S)
                        sp = TransitionElement(
                            track=SPACER_TRACK, label=pose.label, action_id=root.action_id,
                            start_s=cursor, duration_s=d, hold_s=h, base_duration_s=d,
                            base_hold_s=h, tags={"base_start_s": cursor, "empty_pose": True})
                        brep.add_transition_element(sp)
                        pose_end = sp.end_s
                    cursor = pose_end
            spans.append((inst.script_start_s, cursor))
        for sp in spacers_for_gaps(spans):
            brep.add_transition_element(sp)

    # ----- M1, M3-M6 -----------------------------------------------------------------
    @staticmethod
    def _bucket(ctx: PlanContext) -> dict[int, list[tuple[Node, list[Property]]]]:
        """Per MPI operator, the nodes with properties it applies (M1: signal properties
        and values written to signal tracks; M3: other shape properties; M4-M6 by category).
        """
        by_cat = {Category.TIMING: 4, Category.TRANSITION: 5, Category.POST_BURN_IN: 6,
                  Category.SIGNAL: 1, Category.SHAPE: -1}
        phases: dict[int, list[tuple[Node, list[Property]]]] = {k: [] for k in (1, 3, 4, 5, 6)}
        is_sig = ctx.skeleton.is_signal
        of_type: dict[type[Property], int] = {}  # by class: a category is class data
        for root in ctx.roots:
            for node in root.walk():
                attached = node.attached
                if not attached:
                    continue
                shape_k = 1 if node.level == _L_DOF and is_sig(node.track) else 3
                local: dict[int, list[Property]] = {}
                for p in attached:
                    k = of_type.get(type(p), 0) or of_type.setdefault(
                        type(p), by_cat.get(p.category, 0))
                    if k < 0:
                        k = shape_k
                    if k:
                        local.setdefault(k, []).append(p)
                for k, props in local.items():
                    phases[k].append((node, props))
        return phases


# ---------------------------------------------------------------------------------------
# helpers
# ---------------------------------------------------------------------------------------


def script_elements(entry: ScriptEntry) -> int:
    """The transition elements an action instance lays out: one per DOF entry of every
    pose of every repetition (an empty pose: one spacer)."""
    return sum(c.repetitions * sum(max(1, len(p.dofs)) for p in c.poses)
               for c in entry.action.cycles)


def check_script_size(script: Script) -> None:
    """Refuse a script whose plan would pass :data:`~aer_robot.brep.MAX_PLAN_ELEMENTS`
    elements or start an action past :data:`~aer_robot.brep.MAX_PLAN_DURATION_S`, at the
    script entry (the scene's line) and naming the biggest cycle, before any is laid out."""
    total = 0
    for entry in script.entries():
        if not 0.0 <= entry.start_s <= MAX_PLAN_DURATION_S:
            raise InputError(entry.loc, f"{entry.name} starting at {entry.start_s:g} s",
                             f"a start time in [0, {MAX_PLAN_DURATION_S:g}] s (the longest "
                             "plan; docs/formats.md, Limits)")
        n = script_elements(entry)
        total += n
        if total > MAX_PLAN_ELEMENTS:
            big = max(entry.action.cycles,
                      key=lambda c: c.repetitions * sum(max(1, len(p.dofs)) for p in c.poses))
            raise InputError(entry.loc, f"{entry.name}: a plan of {total} or more transition "
                             f"elements ({n} from this action; its cycle at {big.loc} repeats "
                             f"{big.repetitions} times)",
                             f"at most {MAX_PLAN_ELEMENTS} in one plan (docs/formats.md, Limits)")


def _check_plan_duration(ctx: PlanContext, script: Script) -> None:
    """After timing: no plan longer than MAX_PLAN_DURATION_S (reported at the script entry
    of the action that ends last)."""
    worst: TransitionElement | None = None
    for e in ctx.brep.all_elements(include_spacers=True):
        if worst is None or e.end_s > worst.end_s:
            worst = e
    if worst is None or worst.end_s <= MAX_PLAN_DURATION_S:
        return
    entries = script.entries()
    loc = entries[worst.action_id].loc if 0 <= worst.action_id < len(entries) else None
    raise InputError(loc or SourceLocation("<script>"),
                     f"a plan of {worst.end_s:g} s ({worst.label} ends last)",
                     f"at most {MAX_PLAN_DURATION_S:g} s (docs/formats.md, Limits)")


def _level_index(root: Node) -> dict[Level, list[Node]]:
    """The nodes of ``root``'s tree by level, each list in :meth:`Node.walk` order."""
    out: dict[Level, list[Node]] = {}
    for n in root.walk():
        out.setdefault(n.level, []).append(n)
    return out


def _nodes_at(root: Node, pattern: LabelPattern,
              by_level: dict[Level, list[Node]] | None = None) -> Iterable[Node]:
    level = Level(pattern.depth - 1)
    nodes = root.at_level(level) if by_level is None else by_level.get(level, ())
    for n in nodes:
        lb = n.label
        if level >= _L_CYCLE and (lb.cycle not in pattern.cycle or lb.rep not in pattern.rep):
            continue
        if level >= _L_POSE and lb.pose not in pattern.pose:
            continue
        if level == _L_DOF and not pattern.matches_dof(n.track):
            continue
        yield n


def _push_down(node: Node) -> None:
    keep: list[Property] = []
    for p in node.attached:
        if node.level < p.min_level and node.children:
            for c in node.children:
                c.attached.append(p)
        elif node.level > p.min_level and node.parent is not None:
            # attached below where it acts: it acts at the ancestor of its level
            anc = node.ancestor(p.min_level)
            if p not in anc.attached:
                anc.attached.append(p)
        else:
            keep.append(p)
    node.attached = keep
    for c in node.children:
        _push_down(c)


def _expand_composites(node: Node) -> None:
    """Replace composites by their low-level properties. One inside a <CalcPose> block
    leaves its shape-solver parts there and attaches the rest (timing, tension) to the pose."""
    for attr in ("attached", "calc"):
        out: list[Property] = []
        for p in getattr(node, attr):
            if not isinstance(p, CompositeProperty):
                out.append(p)
                continue
            for q in p.expand():
                if attr == "calc" and q.category is not _SOLVING:
                    node.attached.append(q)
                else:
                    out.append(q)
        setattr(node, attr, out)


def _has_category(node: Node, cat: Category) -> bool:
    return any(p.category is cat for n in node.walk() for p in (*n.attached, *n.calc))


def _count_missing(ctx: PlanContext, root: Node, missing: defaultdict[str, int]) -> int:
    """The DOF entries of an action instance; those the robot lacks counted into missing,
    but for one at 0 rad in a pose the robot performs (its body holds the joint there)."""
    names = ctx.skeleton.track_index_map
    total = 0
    for pose in root.at_level(_L_POSE):
        held, total = merged_dof_values(pose, ctx.skeleton), total + len(pose.children)
        for c in pose.children:
            if c.track not in names and not (names.keys() & held.keys()
                                                and held.get(c.track) == 0.0):
                missing[c.track] += 1
    return total


#: the smallest share of a scene's DOF entries a robot must perform (else an input error)
MIN_COVERAGE = 0.5


def _check_coverage(inputs: PlanInputs, total: int, missing: Mapping[str, int]) -> None:
    """A scene the robot performs less than half of is an error that names what it lacks
    (issue 12.6), unless ``allow_missing``; a partial script (a live take's action by
    action, ``warn_unmatched_edits`` off) is not checked."""
    lacking = sum(missing.values())
    if (inputs.allow_missing or not inputs.warn_unmatched_edits or total == 0
            or total - lacking >= MIN_COVERAGE * total):
        return
    scene = str(inputs.meta.get("scene") or "<scene>")
    worst = sorted(missing, key=lambda k: (-missing[k], k))
    raise InputError(
        SourceLocation(scene),
        f"a scene of which robot {inputs.skeleton.robot} performs {total - lacking} of "
        f"{total} DOF entries; it lacks {', '.join(worst)}",
        f"a robot with at least {MIN_COVERAGE:.0%} of the scene's DOF entries (map those "
        "roles in the robot config, or plan with --allow-missing)")


def _drop_missing_dofs(ctx: PlanContext, root: Node) -> None:
    names = ctx.skeleton.track_index_map
    for pose in root.at_level(_L_POSE):
        if any(c.track not in names for c in pose.children):  # rebuilt only then
            pose.children = [c for c in pose.children if c.track in names]


def _limit_filter(ctx: PlanContext) -> None:
    """F: no planned value may lie outside its DOF's or signal's limits (clamped, warned)."""
    sk = ctx.skeleton
    for track, elements in ctx.brep.tracks.items():
        lo, hi = sk.limits(track)
        for e in elements:
            if e.value is not None and not lo <= e.value <= hi:
                clamped = min(max(e.value, lo), hi)
                ctx.warn(f"{e.label}: value {e.value:.4f} outside {track}'s limits "
                         f"[{lo:.3f}, {hi:.3f}], clamped to {clamped:.4f}")
                e.note("value", Provenance("LimitFilter", "planner", str(e.label),
                                           f"clamped {e.value:.4f} -> {clamped:.4f}"))
                e.value = clamped
    ctx.brep.touched()


__all__ = [
    "Attachment", "PlanContext", "PlanInputs", "Planner", "ShapeRequest",
    "ShapeSolver",
]
