"""Actions and the script (7.3.1-7.3.2).

An action description (:class:`ActionDesc`) is the reusable structure read from a file:
cycles (with repetitions) of poses of DOF entries, each level carrying properties. The
script places action instances on unordered tracks in time order; Table 7.6's AddAction,
DeleteAction and InsertAction edit it.

For planning, each script entry becomes a tree of :class:`Node` (action > cycle repetition
> pose > DOF entry) whose labels are ``(name, cycle, pose, dof, rep)``; properties from
every channel are attached to these nodes, pushed down, merged and applied by the MPI.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field, replace

from aer_robot.errors import PlanError, SourceLocation
from aer_robot.labels import Label
from aer_robot.properties.base import Level, Property


@dataclass(frozen=True)
class DofEntryDesc:
    track: str
    properties: tuple[Property, ...]
    loc: SourceLocation


@dataclass(frozen=True)
class PoseDesc:
    properties: tuple[Property, ...]
    dofs: tuple[DofEntryDesc, ...]
    calc: tuple[Property, ...]
    loc: SourceLocation


@dataclass(frozen=True)
class CycleDesc:
    repetitions: int
    properties: tuple[Property, ...]
    poses: tuple[PoseDesc, ...]
    loc: SourceLocation


@dataclass(frozen=True)
class ActionDesc:
    """The structure of a movement with its initial properties (7.3.2)."""

    name: str
    properties: tuple[Property, ...]
    cycles: tuple[CycleDesc, ...]
    loc: SourceLocation

    def tracks(self) -> list[str]:
        seen: dict[str, None] = {}
        for c in self.cycles:
            for p in c.poses:
                for d in p.dofs:
                    seen.setdefault(d.track, None)
        return list(seen)


@dataclass
class ScriptEntry:
    """An action instance on a script track."""

    action: ActionDesc
    start_s: float
    name: str  # instance name used by labels (the alias, or the action's name)
    track: str
    loc: SourceLocation
    generated_by: str = ""


@dataclass
class Script:
    """S = {R_1..R_n}: unordered tracks of time-ordered actions (7.3.1)."""

    tracks: dict[str, list[ScriptEntry]] = field(default_factory=dict)

    def entries(self) -> list[ScriptEntry]:
        """All entries in a deterministic order: by start time, then track, then name."""
        out = [e for tr in self.tracks.values() for e in tr]
        return sorted(out, key=lambda e: (e.start_s, e.track, e.name))

    # ----- Table 7.6 -----------------------------------------------------------------
    def add_action(self, entry: ScriptEntry) -> None:
        """AddAction: place an action on a track, keeping the track time-ordered."""
        tr = self.tracks.setdefault(entry.track, [])
        tr.append(entry)
        tr.sort(key=lambda e: e.start_s)

    def delete_action(self, name: str) -> ScriptEntry:
        """DeleteAction: remove the instance called ``name``."""
        for tr in self.tracks.values():
            for i, e in enumerate(tr):
                if e.name == name:
                    return tr.pop(i)
        raise PlanError(f"script has no action instance {name!r}")

    def insert_action(self, entry: ScriptEntry, span_s: float) -> None:
        """InsertAction: put an action into the midst of a track, pushing the later actions
        of that track back by its span so that it has room."""
        for e in self.tracks.get(entry.track, []):
            if e.start_s >= entry.start_s:
                e.start_s += span_s
        self.add_action(entry)

    def copy(self) -> Script:
        return Script({k: [replace(e) for e in v] for k, v in self.tracks.items()})


@dataclass(eq=False)
class Node:
    """One action level of one action instance, with the properties attached to it."""

    level: Level
    label: Label
    action_id: int
    parent: Node | None = None
    children: list[Node] = field(default_factory=list)
    attached: list[Property] = field(default_factory=list)
    track: str = ""  # DOF level only
    calc: list[Property] = field(default_factory=list)  # pose level: <CalcPose> block
    loc: SourceLocation | None = None

    def walk(self) -> Iterator[Node]:
        """This node and its descendants, depth first, in order."""
        stack = [self]
        while stack:
            n = stack.pop()
            yield n
            stack.extend(reversed(n.children))

    def at_level(self, level: Level) -> Iterator[Node]:
        return (n for n in self.walk() if n.level == level)

    def ancestor(self, level: Level) -> Node:
        n: Node | None = self
        while n is not None and n.level != level:
            n = n.parent
        if n is None:
            raise PlanError(f"{self.label} has no {level.name.lower()} ancestor")
        return n

    def dof_child(self, track: str) -> Node | None:
        for c in self.children:
            if c.track == track:
                return c
        return None


def instantiate(entry: ScriptEntry, action_id: int) -> Node:
    """The planning tree of one script entry, with the action description's properties."""
    a = entry.action
    # the levels read once (an Enum class's attribute costs a __getattr__ call in 3.11)
    action_l, cycle_l, pose_l, dof_l = Level.ACTION, Level.CYCLE, Level.POSE, Level.DOF
    root = Node(action_l, Label(entry.name), action_id, attached=list(a.properties),
                loc=a.loc)
    for ci, cyc in enumerate(a.cycles):
        for rep in range(cyc.repetitions):
            cn = Node(cycle_l, Label(entry.name, ci, -1, "", rep), action_id, root,
                      attached=list(cyc.properties), loc=cyc.loc)
            root.children.append(cn)
            for pi, pose in enumerate(cyc.poses):
                pn = Node(pose_l, Label(entry.name, ci, pi, "", rep), action_id, cn,
                          attached=list(pose.properties), calc=list(pose.calc), loc=pose.loc)
                cn.children.append(pn)
                for d in pose.dofs:
                    pn.children.append(
                        Node(dof_l, Label(entry.name, ci, pi, d.track, rep), action_id, pn,
                             attached=list(d.properties), track=d.track, loc=d.loc)
                    )
    return root


def add_dof_node(pose: Node, track: str) -> Node:
    """A DOF entry created during planning (e.g. by the shape solver) under a pose."""
    existing = pose.dof_child(track)
    if existing is not None:
        return existing
    lb = pose.label
    n = Node(Level.DOF, Label(lb.action, lb.cycle, lb.pose, track, lb.rep), pose.action_id,
             pose, track=track, loc=pose.loc)
    pose.children.append(n)
    return n
