"""Loading a scene: files to bound planner inputs (7.1 step 1, 7.3).

Resolves the scene's robot, action files, character sketches (7.3.5), animator edits
(7.3.4), composites and world objects; binds every property line to its property class.
Everything is checked before planning starts, so a malformed sketch never half-applies:
one :class:`~aer_robot.errors.InputError` names the file, line and column.

Name lookup (:mod:`aer_robot.shipped`): ``--sketch NAME`` finds ``configs/sketches/NAME.sketch``;
a sketch's ``SetCharShapeParam ... load FILE`` finds FILE beside the sketch or in
``configs/postures``; a scene's actions come from its ``actions`` paths, then ``configs/actions``.
"""

from __future__ import annotations

import gc
import itertools
import threading
from collections import OrderedDict
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Final

from aer_robot.actions import ActionDesc, CycleDesc, DofEntryDesc, PoseDesc, Script, ScriptEntry
from aer_robot.errors import InputError, SourceLocation, did_you_mean
from aer_robot.formats.actions import read_actions
from aer_robot.formats.ast import ActionNode, AudioNode, PropertyCall, SceneNode
from aer_robot.formats.properties import read_property_lines
from aer_robot.formats.scene import read_scene
from aer_robot.labels import LabelPattern, parse_pattern
from aer_robot.mpi import Attachment, PlanInputs
from aer_robot.properties import core as _core  # noqa: F401  (registers properties)
from aer_robot.properties import shape as _shape  # noqa: F401
from aer_robot.properties.base import REGISTRY, Channel, Level, Origin, Property, Registry, bind
from aer_robot.properties.composite import load_composites
from aer_robot.properties.registry import default_registry
from aer_robot.robot_config import RobotConfig, load_robot_config
from aer_robot.shipped import configs_dir, find_named, find_shared
from aer_robot.skeleton import DEFAULT_ROBOT, Skeleton, shipped_robots

if TYPE_CHECKING:
    from aer_robot.audio import AudioClip


@cache
def known_track_names() -> frozenset[str]:
    """Every DOF and signal name of every shipped robot: a name in this set that a robot
    lacks is 'missing on this robot' (reported), any other name is a typo (an error)."""
    names: set[str] = set()
    for p in shipped_robots():
        try:
            names.update(load_robot_config(p).skeleton.track_names)
        except InputError:
            continue
    return frozenset(names)


# ---------------------------------------------------------------------------------------
# Actions
# ---------------------------------------------------------------------------------------


@dataclass
class ActionLibrary:
    actions: dict[str, ActionDesc] = field(default_factory=dict)
    files: list[Path] = field(default_factory=list)

    def get(self, name: str, loc: SourceLocation) -> ActionDesc:
        try:
            return self.actions[name]
        except KeyError:
            raise InputError(loc, f"action {name!r}", "an action defined in the scene's "
                             "action files or the shipped library",
                             suggestion=did_you_mean(name, self.actions)) from None


def bind_action(node: ActionNode, skeleton: Skeleton, registry: Registry = REGISTRY
                ) -> ActionDesc:
    """Bind an action's property lines; DOF names are checked (typos are errors, DOFs
    another robot has but this one lacks are kept and reported by the planner)."""
    src = f"action:{Path(node.loc.path).name}"
    order = iter(range(1_000_000))
    own = skeleton.track_index_map  # the other robots' names read only when needed
    # read once (an Enum class's attribute costs an EnumType.__getattr__ call in 3.11)
    action_ch, dof_l = Channel.ACTION, Level.DOF

    def props(calls: Iterable[PropertyCall], level: Level, where: str) -> tuple[Property, ...]:
        out = []
        for c in calls:
            if c.pattern is not None:
                raise InputError(c.pattern.loc, f"label pattern {c.pattern.text}",
                                 "no pattern inside an action description (the block it "
                                 "stands in says where it applies)")
            out.append(bind(c, Origin(action_ch, src, level, next(order), where, c.loc),
                            registry))
        return tuple(out)

    cycles = []
    for ci, cyc in enumerate(node.cycles):
        poses = []
        for pi, pose in enumerate(cyc.poses):
            dofs = []
            for d in pose.dofs:
                if d.dof.text not in own and d.dof.text not in known_track_names():
                    raise InputError(d.dof.loc, f"DOF {d.dof.text!r}",
                                     f"a DOF or signal of robot {skeleton.robot}",
                                     suggestion=did_you_mean(d.dof.text, skeleton.track_names))
                dofs.append(DofEntryDesc(d.dof.text, props(
                    d.properties, dof_l, f"{{{node.name} {ci} {pi} {d.dof.text}}}"), d.loc))
            calc = props(pose.calc.properties, Level.POSE, f"{{{node.name} {ci} {pi}}}"
                         ) if pose.calc else ()
            poses.append(PoseDesc(props(pose.properties, Level.POSE,
                                        f"{{{node.name} {ci} {pi}}}"), tuple(dofs), calc,
                                  pose.loc))
        cycles.append(CycleDesc(cyc.repetitions, props(cyc.properties, Level.CYCLE,
                                                       f"{{{node.name} {ci}}}"),
                                tuple(poses), cyc.loc))
    return ActionDesc(node.name, props(node.properties, Level.ACTION, f"{{{node.name}}}"),
                      tuple(cycles), node.loc)


def load_action_library(paths: Sequence[Path], skeleton: Skeleton,
                        registry: Registry = REGISTRY) -> ActionLibrary:
    """Actions from files/directories in ``paths`` (earlier wins), then the shipped ones."""
    lib = ActionLibrary()
    files: list[Path] = []
    for p in [*paths, configs_dir() / "actions"]:
        if p.is_dir():
            files.extend(sorted(p.glob("*.act")))
        elif p.is_file():
            files.append(p)
        else:
            raise InputError(SourceLocation(str(p)), "no such file or directory",
                             "an action file or a directory of .act files")
    lib.files = files
    for f in files:
        for node in read_actions(f):
            if node.name not in lib.actions:
                lib.actions[node.name] = _bound_action(node, skeleton, registry)
    return lib


#: bound actions by (parsed node, skeleton): the parse is reused while its file is unchanged
#: (``read_actions``), so a scene loaded again binds only what changed; at most
#: ``_BOUND_MAX`` kept. A hit is taken only if every property class is the one ``registry``
#: names (no composite, whose class is made per registry) and its parameters parse from
#: the tokens alone (no shape-set files looked up), see :func:`_rebindable`.
_BOUND: OrderedDict[tuple[int, int], tuple[ActionNode, Skeleton, ActionDesc]] = OrderedDict()
_BOUND_MAX: Final = 2048
_BOUND_LOCK = threading.Lock()


def _bound_action(node: ActionNode, skeleton: Skeleton, registry: Registry) -> ActionDesc:
    """:func:`bind_action`, reusing an earlier binding of the same parsed node."""
    key = (id(node), id(skeleton))
    with _BOUND_LOCK:
        hit = _BOUND.get(key)
        if hit is not None:
            _BOUND.move_to_end(key)
    if hit is not None and hit[0] is node and hit[1] is skeleton and _rebindable(hit[2],
                                                                               registry):
        return hit[2]
    desc = bind_action(node, skeleton, registry)
    with _BOUND_LOCK:
        _BOUND[key] = (node, skeleton, desc)
        while len(_BOUND) > _BOUND_MAX:
            _BOUND.popitem(last=False)
    return desc


def _rebindable(desc: ActionDesc, registry: Registry) -> bool:
    """Whether binding ``desc``'s node again with ``registry`` gives ``desc``: each
    property's class is the one the registry names, with a pure ``parse_args``."""
    for props in _all_properties(desc):
        for p in props:
            cls = type(p)
            if cls not in _PURE_PARSE or registry.get(cls.name) is not cls:
                return False
    return True


def _all_properties(desc: ActionDesc) -> Iterator[tuple[Property, ...]]:
    yield desc.properties
    for c in desc.cycles:
        yield c.properties
        for pose in c.poses:
            yield pose.properties
            yield pose.calc
            for d in pose.dofs:
                yield d.properties


def _pure_parse_classes() -> frozenset[type[Property]]:
    """The shipped property classes whose parameters are a function of their tokens."""
    base_parse = Property.parse_args.__func__  # type: ignore[attr-defined]
    pure = {c for c in REGISTRY.classes()
            if getattr(c.parse_args, "__func__", None) is base_parse}
    transition = REGISTRY.get("SetTransitionFunction")
    if transition is not None:
        pure.add(transition)  # tangents or a preset name, checked against the curve rules
    return frozenset(pure)


_PURE_PARSE: Final = _pure_parse_classes()


# ---------------------------------------------------------------------------------------
# Sketches and edits
# ---------------------------------------------------------------------------------------


def bind_lines(path: Path, channel: Channel, channel_name: str, skeleton: Skeleton,
               registry: Registry = REGISTRY) -> list[Attachment]:
    """Bind a sketch or edit file: every line must bind or nothing does."""
    out = []
    for i, call in enumerate(read_property_lines(path)):
        ptxt = call.pattern.text if call.pattern else "{*}"
        ploc = call.pattern.loc if call.pattern else call.loc
        pattern: LabelPattern = parse_pattern(ptxt, skeleton, ploc)
        if channel is Channel.SKETCH and pattern.name != "*":
            raise InputError(ploc, f"pattern {ptxt} addressing action {pattern.name!r}",
                             "a global pattern: a character sketch's edits apply to every "
                             "action ({*}, {* * * DOF}, ...; 7.3.5)")
        level = Level(pattern.depth - 1)
        prop = bind(call, Origin(channel, channel_name, level, i, ptxt, call.loc), registry)
        out.append(Attachment(prop, pattern))
    return out


def load_sketch(name_or_path: str, skeleton: Skeleton, registry: Registry = REGISTRY
                ) -> tuple[str, list[Attachment]]:
    path = find_named("sketches", name_or_path, (".sketch",))
    label = f"sketch:{path.stem}"
    return label, bind_lines(path, Channel.SKETCH, label, skeleton, registry)


def load_edits(name_or_path: str, skeleton: Skeleton, registry: Registry = REGISTRY,
               extra_dirs: Sequence[Path] = ()) -> tuple[str, list[Attachment]]:
    path = find_named("edits", name_or_path, (".edits",), extra_dirs)
    label = f"edits:{path.name}"
    return label, bind_lines(path, Channel.EDIT, label, skeleton, registry)


# ---------------------------------------------------------------------------------------
# Scenes
# ---------------------------------------------------------------------------------------


def shipped_registry() -> Registry:
    """Every shipped property class plus the composites of ``configs/properties``."""
    registry = default_registry()
    for f in sorted((configs_dir() / "properties").glob("*.props")):
        load_composites(f, registry)
    return registry


def find_scene(name_or_path: str) -> Path:
    return find_named("scenes", name_or_path, (".scene",))


def load_scene(
    scene: str | Path,
    *,
    sketches: Sequence[str] = (),
    edits: Sequence[str] = (),
    robot: RobotConfig | str | None = None,
    registry: Registry | None = None,
) -> PlanInputs:
    """A scene file (path or shipped name) with extra sketches/edits from the command line.

    Composites come from ``configs/properties/*.props`` and the scene's ``set properties
    FILE`` settings."""
    # Parsing and binding allocate many small linked objects (tokens, calls, properties);
    # the cyclic collector would rescan them (and all else alive) for no gain: paused, as
    # while planning (Planner.plan)
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        return _load_scene(scene, sketches, edits, robot, registry)
    finally:
        if was_enabled:
            gc.enable()


def _load_scene(scene: str | Path, sketches: Sequence[str], edits: Sequence[str],
                robot: RobotConfig | str | None, registry: Registry | None) -> PlanInputs:
    path = find_scene(str(scene))
    node: SceneNode = read_scene(path)
    base = path.parent
    if registry is None:
        registry = shipped_registry()
    if "properties" in node.settings:
        tok = node.settings["properties"]
        load_composites(find_shared("properties", tok.text, (".props",), base, tok.loc),
                        registry)
    if robot is None and node.robot is not None:
        # a robot the scene names is reported at the scene's line, not at --robot
        with _reported_at(node.robot.loc):
            skeleton = load_robot_config(node.robot.text).skeleton
    else:
        skeleton = load_robot_config(robot or DEFAULT_ROBOT).skeleton
    for t in node.action_paths:
        _check_scene_reference(t.text, "actions", t.loc)
        if not (base / t.text).exists():
            raise InputError(t.loc, f"no action file or folder {t.text!r}",
                             "an action file or a folder of .act files, relative to the scene")
    lib = load_action_library([base / t.text for t in node.action_paths], skeleton, registry)

    script = Script()
    for tr in node.tracks:
        for ent in tr.entries:
            desc = lib.get(ent.action.text, ent.action.loc)
            script.add_action(ScriptEntry(desc, ent.start_s, ent.alias or ent.action.text,
                                          tr.name, ent.loc))
    _check_track_order(script)

    sk_atts = []
    for t in node.sketches:
        _check_scene_reference(t.text, "sketch", t.loc)
        with _reported_at(t.loc, base):
            sk_atts.append(load_sketch(_scene_file(base, t.text), skeleton, registry))
    sk_atts += [load_sketch(s, skeleton, registry) for s in sketches]
    ed_atts = []
    for t in node.edits:
        _check_scene_reference(t.text, "edits", t.loc)
        with _reported_at(t.loc, base):
            ed_atts.append(load_edits(_scene_file(base, t.text), skeleton, registry, (base,)))
    ed_atts += [load_edits(e, skeleton, registry, (Path.cwd(),)) for e in edits]
    audio_meta, beats_s, audio_files = _scene_audio(node, base)
    if beats_s is not None and _beat_lock(node):
        ed_atts.insert(0, _beat_lock_edit(node, skeleton, registry))
    world = {o.name: o.position_m for o in node.objects}
    meta = {
        "scene": path.name,
        "settings": {k: t.text for k, t in sorted(node.settings.items())},
        "sketches": [n for n, _ in sk_atts],
        "edits": [n for n, _ in ed_atts],
        "world": {k: list(v) for k, v in world.items()},
        "shoves": [
            {"body": s.body, "force_n": list(s.force_n), "start_s": s.start_s,
             "duration_s": s.duration_s} for s in node.shoves
        ],
    }
    if audio_meta is not None:
        meta["audio"] = audio_meta
    files = [path, *lib.files, *_attachment_files([*sk_atts, *ed_atts]), *audio_files]
    if "properties" in node.settings:
        files.append(base / node.settings["properties"].text)
    return PlanInputs(skeleton=skeleton, script=script, sketches=sk_atts, edits=ed_atts,
                      world=world, meta=meta, files=list(dict.fromkeys(files)),
                      beats_s=beats_s or ())


def _scene_audio(node: SceneNode, base: Path
                 ) -> tuple[dict[str, object] | None, tuple[float, ...] | None, list[Path]]:
    """The scene's ``audio`` line: its plan meta (file, resolved path, offset, tempo,
    beats), its beats in plan time and the file (for --watch); Nones without one."""
    if node.audio is None:
        if _beat_lock(node):
            tok = node.settings["beat_lock"]
            raise InputError(tok.loc, "set beat_lock on in a scene without audio",
                             "an 'audio FILE [offset S]' line to find the beats in")
        return None, None, []
    from aer_robot.audio import detect_beats

    tok = node.audio.file
    file, clip = _audio_clip(node.audio, base)
    beats = detect_beats(clip)
    meta: dict[str, object] = {"file": tok.text, "path": str(file.resolve()),
                               "offset_s": node.audio.offset_s,
                               "duration_s": round(clip.duration_s, 6), **beats.to_json()}
    return meta, beats.times_s, [file]


def _audio_clip(audio: AudioNode, base: Path) -> tuple[Path, AudioClip]:
    from aer_robot.audio import load_audio

    tok = audio.file
    _check_scene_reference(tok.text, "audio", tok.loc)
    file = base / tok.text
    if not file.is_file():
        raise InputError(tok.loc, f"no audio file {tok.text!r}",
                         "an audio file (WAV, or any format ffmpeg reads), relative to the "
                         "scene")
    return file, load_audio(file, audio.offset_s, tok.loc)


def scene_audio(scene: str | Path) -> AudioClip | None:
    """The audio a scene names (``audio FILE [offset S]``), decoded and placed at its
    offset; None for a scene without one, or an action file or folder (``aer live``)."""
    p = Path(scene)
    if p.suffix == ".act" or p.is_dir():
        return None
    path = find_scene(str(scene))
    node = read_scene(path)
    return None if node.audio is None else _audio_clip(node.audio, path.parent)[1]


def _beat_lock(node: SceneNode) -> bool:
    tok = node.settings.get("beat_lock")
    if tok is None:
        return False
    if tok.text not in ("on", "off"):
        raise InputError(tok.loc, f"beat_lock {tok.text!r}", "on or off")
    return tok.text == "on"


def _beat_lock_edit(node: SceneNode, skeleton: Skeleton, registry: Registry
                    ) -> tuple[str, list[Attachment]]:
    """``set beat_lock on``: SyncToBeats on every action of the script, as the scene's own
    edit (after the sketches, before the edits files; its provenance names the line)."""
    from aer_robot.formats.ast import Token

    tok = node.settings["beat_lock"]
    label = f"scene:{Path(node.path).name}"
    call = PropertyCall(Token("SyncToBeats", tok.loc), None, (), tok.loc)
    prop = bind(call, Origin(Channel.EDIT, label, Level.ACTION, 0, "{*}", tok.loc), registry)
    return label, [Attachment(prop, parse_pattern("{*}", skeleton, tok.loc))]


def _attachment_files(channels: Sequence[tuple[str, list[Attachment]]]) -> list[Path]:
    out: list[Path] = []
    for _, atts in channels:
        for a in atts:
            out.append(Path(a.prop.origin.loc.path))
            posture = a.prop.values.get("posture")
            if posture is not None:
                out.append(Path(posture.source))
    return out


def _scene_file(base: Path, text: str) -> str:
    """A file a scene names: a path is relative to the scene's folder (not to the working
    directory); a bare name may also be a shipped one."""
    p = base / text
    return str(p) if p.is_file() or Path(text).name != text else text


def _check_scene_reference(text: str, what: str, loc: SourceLocation) -> None:
    """A scene is shared between people too: the files it names are relative to its folder
    (a live take names its session's files with ``..``) or shipped names, never absolute."""
    if Path(text).is_absolute():
        raise InputError(loc, f"{what} {text!r}, an absolute path",
                         "a shipped name or a path relative to the scene's folder")


@contextmanager
def _reported_at(loc: SourceLocation, base: Path | None = None) -> Iterator[None]:
    """Re-raise a lookup error that has no line of its own (a robot, sketch or edits file
    that is not found) at the scene line that named it. An error inside a file outside the
    scene's folder (``base``) and the shipped configs shows where it is, never its content
    (issue 17, point 8)."""
    try:
        yield
    except InputError as exc:
        if exc.location.line > 0:
            if base is None or _shown(Path(exc.location.path), base):
                raise
            raise InputError(loc, f"a malformed file {exc.location.path!r} (line "
                             f"{exc.location.line}; its content is not shown: it lies "
                             "outside the scene's folder)", exc.expected) from None
        where = exc.location.path
        found = exc.found if where in exc.found or where == "--robot" else f"{exc.found} ({where})"
        raise InputError(loc, found, exc.expected, suggestion=exc.suggestion) from None


def _shown(path: Path, base: Path) -> bool:
    """Whether an error may quote ``path``'s content: inside the scene's folder or the
    shipped configs."""
    for folder in (base, configs_dir()):
        try:
            path.resolve().relative_to(folder.resolve())
        except ValueError:
            continue
        return True
    return False


def _check_track_order(script: Script) -> None:
    for entries in script.tracks.values():
        for a, b in itertools.pairwise(entries):
            if b.start_s < a.start_s:
                raise InputError(b.loc, f"{b.name} at {b.start_s:g} s before {a.name}",
                                 "time-ordered actions within a track (7.3.1)")
