"""The model of the character: DOFs, limits, set points, hierarchy, zones, signals (1.6.2, 7.2).

A :class:`Skeleton` is read from a robot config, so the same scripts run on robots with
different joints: per DOF its limits and antagonistic set points ``theta_low``/``theta_high``
just past them (7.2), its segment (the hierarchy successions walk, 8.2.1), its zone and the
thesis DOF indices it stands for; plus the robot's signal tracks. Keys of ``hardware`` and
``sim`` are left to them. docs/core.md, "aer_robot/skeleton.py".
"""

from __future__ import annotations

import math
import re
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.errors import InputError, SkeletonError, SourceLocation, did_you_mean

ZONES: Final = ("lower_body", "torso", "arms", "head")
#: normalised tension levels (6.3.5, 10.2) and, for joints without a calibrated scale, their
#: tension as a multiple of the robot's default tension
TENSION_LEVELS: Final[dict[str, float]] = {
    "very_loose": 0.25, "loose": 0.5, "medium": 1.0, "tense": 2.0, "very_tense": 4.0,
}
#: the largest tension T = kL + kH a file may ask for, N.m/rad (a stall-torque servo at
#: full compliance slope is far below this; docs/formats.md "Limits")
MAX_TENSION_NM_PER_RAD: Final = 1000.0
SIDES: Final = ("left", "right", "")
THESIS_AXES: Final = ("x", "y", "z")
DEFAULT_ROBOT: Final = "aer_humanoid"


@dataclass(frozen=True)
class DofSpec:
    """One actuated degree of freedom (a hinge joint of the robot)."""

    name: str
    segment: str
    zone: str
    lower_rad: float
    upper_rad: float
    theta_low_rad: float
    theta_high_rad: float
    rest_rad: float = 0.0
    thesis_axis: str = ""
    side: str = ""
    thesis_dofs: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        if not self.lower_rad < self.upper_rad:
            raise SkeletonError(f"DOF {self.name}: lower limit must be below upper limit")
        if not self.theta_low_rad < self.lower_rad or not self.theta_high_rad > self.upper_rad:
            raise SkeletonError(
                f"DOF {self.name}: set points thL/thH must lie just past the joint limits (7.2)"
            )
        if not self.lower_rad <= self.rest_rad <= self.upper_rad:
            raise SkeletonError(f"DOF {self.name}: rest angle outside its limits")
        if self.zone not in ZONES:
            raise SkeletonError(f"DOF {self.name}: zone {self.zone!r} not one of {ZONES}")


@dataclass(frozen=True)
class SignalSpec:
    """A signal-parameter track (7.2): a continuous higher-level attribute, not a joint."""

    name: str
    unit: str
    default: float
    lower: float
    upper: float
    description: str = ""


@dataclass(frozen=True)
class Skeleton:
    """DOFs and signals of one robot, with its joint hierarchy.

    ``segment_parent`` maps each articulation segment to its parent segment ("" at the
    root). Track indices: DOFs first in file order, then signals (as the thesis's B = (T_1..T_m)
    puts signal tracks after the DOF tracks).
    """

    robot: str
    dofs: tuple[DofSpec, ...]
    signals: tuple[SignalSpec, ...]
    segment_parent: Mapping[str, str]
    named_poses: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    source: str = "<memory>"
    #: tension T = kL + kH used where no property sets one (N.m/rad)
    default_tension_nm_per_rad: float = 4.0
    #: robot N.m/rad per thesis tension unit: the thesis's gains are for a human-sized body
    thesis_tension_unit_nm_per_rad: float = 0.03
    #: damping as a fraction of tension where none is set (6.3.6: about a tenth)
    default_damping_ratio: float = 0.1
    #: calibrated normalised tension scale: joint -> level -> N.m/rad (6.3.5)
    tension_scale: Mapping[str, Mapping[str, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        names = [d.name for d in self.dofs] + [s.name for s in self.signals]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise SkeletonError(f"{self.source}: duplicate track names {sorted(dup)}")
        for d in self.dofs:
            if d.segment not in self.segment_parent:
                raise SkeletonError(f"{self.source}: DOF {d.name} has undeclared segment")
        for seg in self.segment_parent:
            self._depth_of(seg, set())
        for pose_name, pose in self.named_poses.items():
            for joint in pose:
                if joint not in self.dof_index_map:
                    raise SkeletonError(
                        f"{self.source}: pose {pose_name!r} names unknown joint {joint!r}"
                    )

    # ----- lookups -------------------------------------------------------------------
    @cached_property
    def dof_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dofs)

    @cached_property
    def signal_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.signals)

    @cached_property
    def track_names(self) -> tuple[str, ...]:
        return self.dof_names + self.signal_names

    @cached_property
    def dof_index_map(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.dof_names)}

    @cached_property
    def track_index_map(self) -> dict[str, int]:
        return {n: i for i, n in enumerate(self.track_names)}

    def is_signal(self, track: str) -> bool:
        return track in self.signal_names

    def dof(self, name: str) -> DofSpec:
        try:
            return self.dofs[self.dof_index_map[name]]
        except KeyError:
            raise SkeletonError(self.unknown_track_message(name)) from None

    def signal(self, name: str) -> SignalSpec:
        for s in self.signals:
            if s.name == name:
                return s
        raise SkeletonError(self.unknown_track_message(name))

    def unknown_track_message(self, name: str) -> str:
        hint = did_you_mean(name, self.track_names)
        msg = f"robot {self.robot} has no DOF or signal {name!r}"
        return msg + (f" (did you mean {hint!r}?)" if hint else "")

    def rest_value(self, track: str) -> float:
        """Value of a track before any element acts on it."""
        if track in self.dof_index_map:
            return self.dof(track).rest_rad
        return self.signal(track).default

    def limits(self, track: str) -> tuple[float, float]:
        if track in self.dof_index_map:
            d = self.dof(track)
            return d.lower_rad, d.upper_rad
        s = self.signal(track)
        return s.lower, s.upper

    @cached_property
    def lower_rad(self) -> NDArray[np.float64]:
        return np.array([d.lower_rad for d in self.dofs])

    @cached_property
    def upper_rad(self) -> NDArray[np.float64]:
        return np.array([d.upper_rad for d in self.dofs])

    @cached_property
    def theta_low_rad(self) -> NDArray[np.float64]:
        return np.array([d.theta_low_rad for d in self.dofs])

    @cached_property
    def theta_high_rad(self) -> NDArray[np.float64]:
        return np.array([d.theta_high_rad for d in self.dofs])

    # ----- hierarchy -----------------------------------------------------------------
    def _depth_of(self, segment: str, seen: set[str]) -> int:
        if segment in seen:
            raise SkeletonError(f"{self.source}: segment hierarchy has a cycle at {segment!r}")
        parent = self.segment_parent.get(segment, "")
        if parent == "":
            return 0
        if parent not in self.segment_parent:
            raise SkeletonError(
                f"{self.source}: segment {segment!r} has unknown parent {parent!r}"
            )
        return 1 + self._depth_of(parent, seen | {segment})

    @cached_property
    def segment_depth(self) -> dict[str, int]:
        """Joint steps from the root of the hierarchy (the pelvis, base of the spine)."""
        return {seg: self._depth_of(seg, set()) for seg in self.segment_parent}

    def dof_depth(self, dof: str) -> int:
        return self.segment_depth[self.dof(dof).segment]

    def zone_dofs(self, zone: str) -> tuple[str, ...]:
        if zone not in ZONES:
            raise SkeletonError(f"unknown zone {zone!r}; zones are {ZONES}")
        return tuple(d.name for d in self.dofs if d.zone == zone)

    # ----- thesis index compatibility ------------------------------------------------
    @cached_property
    def thesis_index_map(self) -> dict[int, tuple[str, ...]]:
        """Thesis skeleton DOF index -> this robot's DOFs standing for it."""
        out: dict[int, list[str]] = {}
        for d in self.dofs:
            for idx in d.thesis_dofs:
                out.setdefault(idx, []).append(d.name)
        return {k: tuple(v) for k, v in sorted(out.items())}

    def pose(self, name: str) -> dict[str, float]:
        """A named pose of the robot config (``rest``, ``arms_down``, ...), full vector."""
        base = {d.name: d.rest_rad for d in self.dofs}
        if name == "rest":
            base.update(self.named_poses.get("rest", {}))
            return base
        if name not in self.named_poses:
            raise SkeletonError(
                f"robot {self.robot} has no pose {name!r}; it has {sorted(self.named_poses)}"
            )
        base.update(self.named_poses[name])
        return base

    def tension_level(self, dof: str, level: str) -> float:
        """T (N.m/rad) of a named level for a joint: its calibrated scale where there is
        one, else the level's multiple of the default tension."""
        if level not in TENSION_LEVELS:
            raise SkeletonError(f"unknown tension level {level!r}; levels: "
                                f"{', '.join(TENSION_LEVELS)}")
        scale = self.tension_scale.get(dof)
        if scale and level in scale:
            return float(scale[level])
        return self.default_tension_nm_per_rad * TENSION_LEVELS[level]

    def missing_dofs(self, wanted: Iterable[str]) -> list[str]:
        """The names in ``wanted`` that this robot lacks (reported, never silently dropped)."""
        return [w for w in wanted if w not in self.track_index_map]


# ---------------------------------------------------------------------------------------
# Loading
# ---------------------------------------------------------------------------------------

_TOML_POS = re.compile(r"\(at line (\d+), column (\d+)\)")


def load_toml(path: Path) -> tuple[dict[str, Any], str]:
    """Read a TOML file, turning decode errors into InputError with line and column."""
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(SourceLocation(str(path)), f"unreadable file ({exc.strerror})",
                         "a readable TOML file") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        head = raw[:exc.start]
        line = head.count(b"\n") + 1
        col = len(head[head.rfind(b"\n") + 1:].decode("utf-8", "replace")) + 1
        raise InputError(SourceLocation(str(path), line, col),
                         f"byte 0x{raw[exc.start]:02x} that is not UTF-8",
                         "UTF-8 text") from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        m = _TOML_POS.search(str(exc))
        line, col = (int(m.group(1)), int(m.group(2))) if m else (0, 0)
        msg = _TOML_POS.sub("", str(exc)).strip()
        raise InputError(SourceLocation(str(path), line, col), msg, "valid TOML") from None


def locate(text: str, needle: str, start_line: int = 1) -> tuple[int, int]:
    """1-based (line, column) of the first occurrence of needle at or after start_line."""
    for i, line in enumerate(text.splitlines()[start_line - 1 :], start=start_line):
        col = line.find(needle)
        if col >= 0:
            return i, col + 1
    return 0, 0


#: joint limits, rest angles and pose angles lie within this many radians of zero
MAX_JOINT_ANGLE_RAD: Final = 2 * math.pi


def config_number(table: Mapping[str, Any], key: str, fail: Any, *, default: float | None = None,
                  low: float | None = None, high: float | None = None,
                  low_open: bool = False, what: str = "a number", anchor: int = 1,
                  integer: bool = False) -> float:
    """``table[key]`` checked to be a finite number (an integer if ``integer``) in
    ``[low, high]`` (``(low, high]`` if ``low_open``); ``fail(needle, found, expected,
    start)`` builds the error at the key's line. A missing key gives ``default``, or is an
    error when there is none. Booleans are not numbers."""
    rng = ""
    if low is not None and high is not None:
        rng = f" in {'(' if low_open else '['}{low:g}, {high:g}]"
    elif low is not None:
        rng = f" {'>' if low_open else '>='} {low:g}"
    elif high is not None:
        rng = f" <= {high:g}"
    expected = f"{what}{rng}"
    if key not in table:
        if default is None:
            raise fail(key, f"no {key}", f"{key} = {expected}", anchor)
        return default
    v = table[key]
    ok_type = isinstance(v, int) if integer else isinstance(v, (int, float))
    if isinstance(v, bool) or not ok_type:
        raise fail(key, f"{key} = {v!r}", expected, anchor)
    x = float(v)
    if not math.isfinite(x) or (low is not None and (x <= low if low_open else x < low)) or (
            high is not None and x > high):
        raise fail(key, f"{key} = {v!r}", expected, anchor)
    return x


def robots_dir() -> Path:
    return Path(str(resources.files("aer_robot.configs"))) / "robots"


def shipped_robots() -> list[Path]:
    """The shipped robot configs (``NAME.toml``; ``NAME.tension.toml`` are their scales)."""
    return sorted(p for p in robots_dir().glob("*.toml") if "." not in p.stem)


def find_robot_config(name_or_path: str) -> Path:
    """A robot name shipped in configs/robots, or a path to a robot TOML."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise InputError(SourceLocation(str(p)), "no such file", "a robot config TOML")
        return p
    candidate = robots_dir() / f"{name_or_path}.toml"
    if candidate.is_file():
        return candidate
    known = [x.stem for x in shipped_robots()]
    raise InputError(
        SourceLocation("--robot"), f"robot {name_or_path!r}",
        f"a robot config path or one of {known}", suggestion=did_you_mean(name_or_path, known),
    )


def load_skeleton(name_or_path: str = DEFAULT_ROBOT) -> Skeleton:
    """Read the skeleton of a robot config (name of a shipped robot or a path)."""
    path = find_robot_config(name_or_path)
    data, text = load_toml(path)
    return skeleton_from_toml(path, data, text)


def skeleton_from_toml(path: Path, data: Mapping[str, Any], text: str) -> Skeleton:
    """The skeleton of a robot config already read (``load_toml``); errors at ``path``."""
    src = str(path)

    def fail(needle: str, found: str, expected: str, start: int = 1, hint: str | None = None
             ) -> InputError:
        line, col = locate(text, needle, start)
        return InputError(SourceLocation(src, line, col), found, expected, suggestion=hint)

    robot = data.get("robot")
    if not isinstance(robot, dict) or not isinstance(robot.get("name"), str):
        raise fail("[robot]", "no [robot] table with a name", "[robot] name = \"...\"")
    margin = config_number(robot, "setpoint_margin_rad", fail, default=0.1, low=0.0,
                           high=1.0, low_open=True, what="a margin in radians")

    segments_raw = data.get("segments", {})
    if not isinstance(segments_raw, dict):
        raise fail("[segments]", "segments that are not a table", "[segments] child = \"parent\"")
    segment_parent: dict[str, str] = {}
    for seg, parent in segments_raw.items():
        if not isinstance(parent, str):
            raise fail(seg, repr(parent), "a parent segment name (\"\" for the root)")
        segment_parent[seg] = parent

    joints = data.get("joint", [])
    if not isinstance(joints, list) or not joints:
        raise fail("[[joint]]", "no [[joint]] entries", "at least one [[joint]] table")
    dofs: list[DofSpec] = []
    for j in joints:
        if not isinstance(j, dict):
            raise fail("joint", f"joint entry {j!r}", "[[joint]] tables")
        name = j.get("name")
        if not isinstance(name, str):
            raise fail("[[joint]]", "a joint without a name", "name = \"joint_name\"")
        anchor, _ = locate(text, f'"{name}"')
        for key in ("segment", "zone", "lower_rad", "upper_rad"):
            if key not in j:
                raise fail(f'"{name}"', f"joint {name!r} without {key}", f"a {key} key")
        for key in ("segment", "zone"):
            if not isinstance(j[key], str):
                raise fail(key, f"{key} = {j[key]!r}", f"a {key} name in quotes", anchor)
        if j["zone"] not in ZONES:
            raise fail("zone", repr(j["zone"]), f"one of {ZONES}", anchor,
                       did_you_mean(str(j["zone"]), ZONES))
        side = j.get("side", "")
        if side not in SIDES:
            raise fail("side", repr(side), f"one of {SIDES}", anchor)
        seg = j["segment"]
        if seg not in segment_parent:
            raise fail("segment", f"segment {seg!r} not declared in [segments]",
                       "a segment named in [segments]", anchor,
                       did_you_mean(seg, segment_parent))
        lim = MAX_JOINT_ANGLE_RAD
        lo = config_number(j, "lower_rad", fail, low=-lim, high=lim, anchor=anchor,
                           what="a joint limit in radians")
        hi = config_number(j, "upper_rad", fail, low=-lim, high=lim, anchor=anchor,
                           what="a joint limit in radians")
        if not lo < hi:
            raise fail("lower_rad", f"limits {lo}..{hi}", "lower_rad < upper_rad", anchor)
        rest = config_number(j, "rest_rad", fail, default=0.0 if lo <= 0.0 <= hi else lo,
                             low=-lim, high=lim, anchor=anchor, what="an angle in radians")
        if not lo <= rest <= hi:
            raise fail("rest_rad", f"rest {rest} outside {lo}..{hi}", "a rest inside the limits",
                       anchor)
        thesis = j.get("thesis_dofs", [])
        if not isinstance(thesis, list) or not all(
                isinstance(x, int) and not isinstance(x, bool) and 0 <= x < 47 for x in thesis):
            raise fail("thesis_dofs", repr(thesis), "a list of thesis DOF indices (0-46)",
                       anchor)
        dofs.append(
            DofSpec(
                name=name, segment=seg, zone=j["zone"], lower_rad=lo, upper_rad=hi,
                theta_low_rad=lo - float(margin), theta_high_rad=hi + float(margin),
                rest_rad=rest, thesis_axis=str(j.get("thesis_axis", "")), side=side,
                thesis_dofs=tuple(thesis),
            )
        )

    signals: list[SignalSpec] = []
    signals_raw = data.get("signal", [])
    if not isinstance(signals_raw, list) or not all(isinstance(s, dict) for s in signals_raw):
        raise fail("signal", f"signal = {signals_raw!r}", "[[signal]] tables")
    for s in signals_raw:
        sname = s.get("name")
        if not isinstance(sname, str):
            raise fail("[[signal]]", "a signal without a name", "name = \"signal_name\"")
        at, _ = locate(text, f'"{sname}"')
        lower = config_number(s, "lower", fail, anchor=at, what="a finite lower bound")
        upper = config_number(s, "upper", fail, anchor=at, what="a finite upper bound")
        default = config_number(s, "default", fail, default=0.0, anchor=at,
                                what="a default inside the bounds")
        if not lower < upper or not lower <= default <= upper:
            raise fail("lower", f"signal {sname!r} bounds {lower:g}..{upper:g}, default "
                       f"{default:g}", "lower < upper and the default between them", at)
        signals.append(SignalSpec(name=sname, unit=str(s.get("unit", "")), default=default,
                                  lower=lower, upper=upper,
                                  description=str(s.get("description", ""))))

    poses_raw = data.get("pose", {})
    if not isinstance(poses_raw, dict):
        raise fail("pose", f"pose = {poses_raw!r}", "[pose.NAME] tables of joint = angle_rad")
    names = {d.name for d in dofs}
    poses: dict[str, dict[str, float]] = {}
    for pname, pose in poses_raw.items():
        if not isinstance(pose, dict):
            raise fail(f"[pose.{pname}]", repr(pose), "a table of joint = angle_rad")
        for joint, val in pose.items():
            if joint not in names:
                raise fail(joint, f"unknown joint {joint!r} in pose {pname!r}", "a joint name",
                           hint=did_you_mean(joint, names))
            if isinstance(val, bool) or not isinstance(val, (int, float)) or not (
                    math.isfinite(val) and abs(val) <= MAX_JOINT_ANGLE_RAD):
                raise fail(joint, f"{joint} = {val!r}",
                           f"an angle in radians in [-{MAX_JOINT_ANGLE_RAD:g}, "
                           f"{MAX_JOINT_ANGLE_RAD:g}]", locate(text, f"[pose.{pname}]")[0] or 1)
        poses[pname] = {k: float(v) for k, v in pose.items()}

    tension = data.get("tension", {})
    if not isinstance(tension, dict):
        raise fail("tension", f"tension = {tension!r}", "a [tension] table")
    tension_kw: dict[str, float] = {}
    for key, high in (("default_tension_nm_per_rad", MAX_TENSION_NM_PER_RAD),
                      ("thesis_tension_unit_nm_per_rad", MAX_TENSION_NM_PER_RAD),
                      ("default_damping_ratio", 10.0)):
        if key in tension:
            tension_kw[key] = config_number(tension, key, fail, low=0.0, high=high,
                                            low_open=True, what="a positive number")
    scale: dict[str, dict[str, float]] = {}
    if "scale_file" in tension:
        scale = _load_tension_scale(path.parent / str(tension["scale_file"]),
                                    {d.name for d in dofs})
    try:
        return Skeleton(
            robot=robot["name"], dofs=tuple(dofs), signals=tuple(signals),
            segment_parent=segment_parent, named_poses=poses, source=src,
            tension_scale=scale, **tension_kw,
        )
    except SkeletonError as exc:
        raise InputError(SourceLocation(src), str(exc), "a consistent robot config") from None


@dataclass(frozen=True)
class ModelJoint:
    """How a robot joint (a role) sits in a model file it was imported from: the model's own
    joint name and ``role angle = model_sign * (model angle - model_zero_rad)``."""

    name: str
    model_joint: str
    model_sign: int
    model_zero_rad: float


@dataclass(frozen=True)
class ModelSite:
    """A frame the project expects (``l_foot``, ``head_gaze``, ...) added at load time to a
    body of an imported model; pose in the body frame (m, unit quaternion w x y z), and for
    a foot the half sizes (m) of the sole box to add when the model has none."""

    name: str
    body: str
    pos: tuple[float, float, float]
    quat: tuple[float, float, float, float]
    sole_half_m: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class ModelBinding:
    """The ``[robot] model`` of an imported robot (docs/formats.md "Robot configs"): the model
    file (absolute; written relative to the TOML), the ``[model]`` table's root edits, each
    joint's model name, sign and zero, and the ``[[site]]`` frames to add."""

    path: Path
    root_body: str
    add_free_joint: bool
    root_quat: tuple[float, float, float, float]
    root_pos: tuple[float, float, float]
    joints: tuple[ModelJoint, ...]
    sites: tuple[ModelSite, ...]


def _vector(table: Mapping[str, Any], key: str, n: int, fail: Any, anchor: int,
            default: tuple[float, ...] | None = None) -> tuple[float, ...]:
    if key not in table and default is not None:
        return default
    v = table.get(key)
    if not isinstance(v, list) or len(v) != n or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            for x in v):
        raise fail(key, f"{key} = {v!r}", f"a list of {n} finite numbers", anchor)
    return tuple(float(x) for x in v)


def load_model_binding(name_or_path: str | Path) -> ModelBinding | None:
    """The imported-model keys of a robot config, validated (file:line), or None when the
    config names a shipped model (``[robot] mjcf``) instead of ``[robot] model``."""
    path = find_robot_config(str(name_or_path))
    data, text = load_toml(path)
    return model_binding_from_toml(path, data, text)


def model_binding_from_toml(path: Path, data: Mapping[str, Any], text: str
                            ) -> ModelBinding | None:
    """:func:`load_model_binding` of a robot config already read (``load_toml``)."""
    src = str(path)

    def fail(needle: str, found: str, expected: str, start: int = 1) -> InputError:
        line, col = locate(text, needle, start)
        return InputError(SourceLocation(src, line, col), found, expected)

    robot = data.get("robot")
    if not isinstance(robot, dict) or "model" not in robot:
        return None
    model = robot["model"]
    if not isinstance(model, str) or not model:
        raise fail("model", f"model = {model!r}",
                   'the robot model file, relative to this TOML: model = "robot.xml"')
    file = (path.parent / model).resolve()
    if not file.is_file():
        raise fail("model", f"model file {model!r} ({file}) that does not exist",
                   "an MJCF or URDF file, its path relative to this TOML")
    table = data.get("model", {})
    if not isinstance(table, dict):
        raise fail("[model]", f"model = {table!r}", "a [model] table")
    at = locate(text, "[model]")[0] or 1
    root_body = table.get("root_body", "")
    if not isinstance(root_body, str):
        raise fail("root_body", f"root_body = {root_body!r}", "a body name in quotes", at)
    add_free = table.get("add_free_joint", False)
    if not isinstance(add_free, bool):
        raise fail("add_free_joint", f"add_free_joint = {add_free!r}", "true or false", at)
    quat = _vector(table, "root_quat", 4, fail, at, (1.0, 0.0, 0.0, 0.0))
    if not math.isclose(math.sqrt(sum(x * x for x in quat)), 1.0, abs_tol=1e-3):
        raise fail("root_quat", f"root_quat = {list(quat)}", "a unit quaternion (w x y z)", at)
    pos = _vector(table, "root_pos", 3, fail, at, (0.0, 0.0, 0.0))
    joints: list[ModelJoint] = []
    for j in data.get("joint", []):
        if not isinstance(j, dict) or "model_joint" not in j:
            continue
        name = str(j.get("name"))
        anchor, _ = locate(text, f'"{name}"')
        mj = j["model_joint"]
        if not isinstance(mj, str) or not mj:
            raise fail("model_joint", f"model_joint = {mj!r}", "the model's joint name", anchor)
        sign = j.get("model_sign", 1)
        if isinstance(sign, bool) or sign not in (1, -1):
            raise fail("model_sign", f"model_sign = {sign!r}", "1 or -1", anchor)
        zero = config_number(j, "model_zero_rad", fail, default=0.0, low=-MAX_JOINT_ANGLE_RAD,
                             high=MAX_JOINT_ANGLE_RAD, anchor=anchor, what="an angle in radians")
        joints.append(ModelJoint(name, mj, int(sign), zero))
    dup = sorted({m.model_joint for m in joints if [k.model_joint for k in joints].count(
        m.model_joint) > 1})
    if dup:
        raise fail(f'"{dup[0]}"', f"model joint {dup[0]!r} named by two [[joint]] entries",
                   "each model joint in one [[joint]]")
    sites: list[ModelSite] = []
    raw_sites = data.get("site", [])
    if not isinstance(raw_sites, list) or not all(isinstance(x, dict) for x in raw_sites):
        raise fail("site", f"site = {raw_sites!r}", "[[site]] tables")
    for s in raw_sites:
        sname = s.get("name")
        body = s.get("body")
        if not isinstance(sname, str) or not isinstance(body, str):
            raise fail("[[site]]", f"a [[site]] with name {sname!r} and body {body!r}",
                       'name = "l_foot" and body = "<a body of the model>"')
        anchor, _ = locate(text, f'"{sname}"')
        sq = _vector(s, "quat", 4, fail, anchor, (1.0, 0.0, 0.0, 0.0))
        sole = _vector(s, "sole_half_m", 3, fail, anchor) if "sole_half_m" in s else None
        if sole is not None and not all(x > 0 for x in sole):
            raise fail("sole_half_m", f"sole_half_m = {list(sole)}", "three sizes > 0 (m)",
                       anchor)
        p3 = _vector(s, "pos", 3, fail, anchor)
        sites.append(ModelSite(sname, body, (p3[0], p3[1], p3[2]),
                               (sq[0], sq[1], sq[2], sq[3]),
                               None if sole is None else (sole[0], sole[1], sole[2])))
    return ModelBinding(path=file, root_body=root_body, add_free_joint=add_free,
                        root_quat=(quat[0], quat[1], quat[2], quat[3]),
                        root_pos=(pos[0], pos[1], pos[2]), joints=tuple(joints),
                        sites=tuple(sites))


def _load_tension_scale(path: Path, joints: set[str]) -> dict[str, dict[str, float]]:
    """A normalised tension scale written by ``aer tension-scale`` (aer_robot.sim.calibrate)."""
    data, text = load_toml(path)
    out: dict[str, dict[str, float]] = {}
    joints_raw = data.get("joint", {})
    if not isinstance(joints_raw, dict) or not all(isinstance(v, dict)
                                                   for v in joints_raw.values()):
        raise InputError(SourceLocation(str(path)), "a [joint] entry that is not a table",
                         "[joint.NAME] tables of level = N.m/rad")
    for joint, levels in joints_raw.items():
        line, col = locate(text, f"[joint.{joint}]")
        if joint not in joints:
            raise InputError(SourceLocation(str(path), line, col), f"joint {joint!r}",
                             "a joint of the robot", suggestion=did_you_mean(joint, joints))
        vals: dict[str, float] = {}
        for level, v in levels.items():
            if level not in TENSION_LEVELS or isinstance(v, bool) or not isinstance(
                    v, (int, float)) or not 0 < v <= MAX_TENSION_NM_PER_RAD:
                raise InputError(SourceLocation(str(path), line, col), f"{level} = {v!r}",
                                 f"levels {', '.join(TENSION_LEVELS)} with positive N.m/rad")
            vals[level] = float(v)
        out[joint] = vals
    return out


__all__ = [
    "DEFAULT_ROBOT", "ZONES", "DofSpec", "ModelBinding", "ModelJoint", "ModelSite",
    "SignalSpec", "Skeleton", "find_robot_config", "load_model_binding", "load_skeleton",
    "load_toml", "locate", "model_binding_from_toml", "robots_dir", "skeleton_from_toml",
]
