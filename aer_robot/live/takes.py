"""A live take (thesis 10.2.6, 7.3.3): its edit lines, its record, the scene, edits and
actions it is written as, and re-planning it with the take timeline (docs/live.md)."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from aer_robot.brep import BRep
from aer_robot.errors import InputError, SourceLocation
from aer_robot.formats.properties import parse_property_lines
from aer_robot.labels import parse_pattern
from aer_robot.live.controls import PlannerOptions, number_text
from aer_robot.live.timeline import plan_take
from aer_robot.mpi import Attachment, PlanInputs, Planner, ShapeSolver, wants_take_timeline
from aer_robot.properties.base import Channel, Level, Origin, Registry, bind
from aer_robot.skeleton import Skeleton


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
    #: the scene's world objects (name -> x y z, m): shape-set targets may name them
    world: dict[str, tuple[float, float, float]] = field(default_factory=dict)


class TakeLines:
    """The take's edit lines (the part of :class:`~aer_robot.live.planner.LivePlanner` that
    writes and binds them; its ``__init__`` sets the attributes declared here)."""

    skeleton: Skeleton
    registry: Registry
    edits_name: str
    edits_path: str
    take_lines: list[str]
    _all_take: list[Attachment]
    _by_alias: dict[str, list[Attachment]]

    def add_line(self, text: str) -> Attachment:
        """Append one line to the take's edits (bound exactly as ``aer plan`` will bind
        the written file: same channel, order and location)."""
        lineno = len(self.take_lines) + 1 + len(self._header())
        att = self._bind_line(text, lineno, len(self._all_take))
        self.take_lines.append(text)
        self._all_take.append(att)
        self._by_alias.setdefault(att.pattern.name, []).append(att)
        return att

    def _bind_line(self, text: str, lineno: int, order: int) -> Attachment:
        calls = parse_property_lines("\n" * (lineno - 1) + text + "\n", self.edits_path)
        if len(calls) != 1:
            raise ValueError(f"not one property line: {text!r}")
        call = calls[0]
        ptxt = call.pattern.text if call.pattern else "{*}"
        ploc = call.pattern.loc if call.pattern else call.loc
        pattern = parse_pattern(ptxt, self.skeleton, ploc)
        level = Level(pattern.depth - 1)
        prop = bind(call, Origin(Channel.EDIT, self.edits_name, level, order, ptxt, call.loc),
                    self.registry)
        return Attachment(prop, pattern)

    @staticmethod
    def _header() -> list[str]:
        return ["# Edits of a live take (aer live), in the order they were made.",
                "# Per action instance: the live controls when it was planned, then changes."]

    def _extra(self, alias: str) -> list[tuple[str, list[Attachment]]]:
        return [(self.edits_name, list(self._by_alias.get(alias, [])))]


def write_take(record: TakeRecord, directory: Path) -> Path:
    """Write ``NAME.scene``, ``NAME.edits`` and ``NAME.act`` of a take into ``directory``;
    returns the scene path. ``aer plan NAME.scene`` re-plans it (``set timeline take``)."""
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
        f"set live_blend_s {number_text(b.blend_s)}",
        f"set live_max_start_slope {number_text(b.max_start_slope)}",
        f"set live_tension_ramp_s {number_text(b.tension_ramp_s)}",
        "actions " + " ".join([f"{name}.act", *(rel(p) for p in record.action_paths)]),
    ]
    lines += [f"object {n} {number_text(x)} {number_text(y)} {number_text(z)}"
              for n, (x, y, z) in record.world.items()]
    lines += [f"sketch {rel(s)}" for s in record.sketches]
    lines += [f"edits {rel(e)}" for e in record.base_edits]
    lines.append(f"edits {name}.edits")
    tracks: dict[str, list[tuple[str, str, float]]] = {}
    for alias, action, start, track in record.entries:
        tracks.setdefault(track, []).append((alias, action, start))
    for track, ents in tracks.items():
        lines.append(f"track {track}")
        for alias, action, start in sorted(ents, key=lambda x: x[2]):
            lines.append(f"  {number_text(start)} {action} as {alias}")
    path = directory / f"{name}.scene"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def replan_take(scene: str | Path, *, robot: str | None = None,
                registry: Registry | None = None, solver: ShapeSolver | None = None
                ) -> BRep:
    """Load a take's scene and plan it with the take timeline (what ``aer plan`` does for
    ``set timeline take`` once dispatched there; ``solver`` is the body shape solver it
    plugs in). Returns the BRep."""
    from aer_robot.formats.scene import read_scene
    from aer_robot.scene import find_scene, load_scene

    path = find_scene(str(scene))
    inputs = load_scene(path, robot=robot, registry=registry)
    node = read_scene(path)
    inputs.meta["settings"] = {k: t.text for k, t in node.settings.items()}
    planner = Planner(registry, solver=solver) if registry is not None or solver else None
    return plan_take(inputs, planner)


def plan_inputs(inputs: PlanInputs, planner: Planner | None = None) -> BRep:
    """Plan loaded scene inputs on the timeline the scene chose: a recorded take (``set
    timeline take``) with the take timeline (:func:`~aer_robot.live.timeline.plan_take`,
    using ``planner`` per action), anything else with the MPI (``planner``, default
    ``Planner()``). The MPI itself plans no take (the core does not import live)."""
    if wants_take_timeline(inputs):
        return plan_take(inputs, planner)
    return (planner or Planner()).plan(inputs)
