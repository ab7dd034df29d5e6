"""The live controls' vocabulary (thesis 10.2.6, 7.3.3): control names, neutral values and
limits, the 0..1 tension knob (6.3.5), shape data restated at an intensity (5.5), the
options a mapping file sets and the take's generated actions (docs/live.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Final, Literal

from aer_robot.actions import ActionDesc
from aer_robot.live.timeline import GAZE, HOLD, IDLE, REST, STOP, TENSION, BlendOptions
from aer_robot.properties.base import Category, Property
from aer_robot.properties.composite import CompositeProperty
from aer_robot.skeleton import TENSION_LEVELS, Skeleton

CONTROLS: Final = ("tempo", "extent", "amplitude", "tension", "intensity", "balance_x",
                   "balance_y")
#: neutral values: no edit line is written for them (intensity 1: shape sets as authored)
NEUTRAL: Final[dict[str, float]] = {"tempo": 1.0, "extent": 1.0, "amplitude": 1.0,
                                    "intensity": 1.0, "balance_x": 0.0, "balance_y": 0.0}
#: controls whose range the planner itself enforces (a mapping's [controls] may narrow it)
LIMITS: Final[dict[str, tuple[float, float]]] = {"intensity": (0.0, 1.0)}
#: shape data the live intensity does not restate (they do not set the pose's shape keys in
#: order: the default posture blends by Table 5.5, the balance offset merges on its own)
NOT_RESTATED: Final = ("SetCharShapeParam", "AdjustBalance")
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


#: significant digits a number keeps in a take's text (edit lines, the scene's start
#: times): far below a servo's resolution (~1e-3 rad) or a control period, far above the
#: last bits of a float sum (77.60000000000001 is written 77.6)
TEXT_DIGITS = 12


def number_text(x: float, digits: int = TEXT_DIGITS) -> str:
    """The shortest text of ``x`` at ``digits`` significant digits that reads back as that
    rounded value, as the formats read numbers (no nan/inf): float noise such as
    ``77.60000000000001`` is written ``77.6``."""
    if not math.isfinite(x):
        raise ValueError(f"not a finite number: {x}")
    return repr(float(f"{float(x):.{digits}g}"))


def _word(v: object) -> str:
    """A low-level shape value as a posture line writes it."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return number_text(float(v))
    return str(v)


def restate_shape_line(prop: Property, pattern: str, factor: float) -> str:
    """One line restating a pose's shape data (5.5) with every shape-set intensity times
    ``factor``: a shape-set call (SetReach / SetPosture, CreateRecoil's SetPosture) as the
    same call at ``factor * i`` (target, frame, arm, perturbation and anticipation kept), a
    low-level SetPosture (keys or a posture file) as its ``KEY VALUE`` pairs."""
    vals = prop.values
    if "call" in vals:
        c = vals["call"]
        name = "SetReach" if prop.name == "SetReach" else "SetPosture"
        parts = [name, "{" + pattern + "}", str(c.shape_set)]
        if c.target_object:
            parts.append(str(c.target_object))
        elif c.target is not None:
            parts += [number_text(float(x)) for x in c.target]
        parts.append(number_text(float(c.intensity) * factor))
        if c.frame != "thesis":
            parts.append(f"frame={c.frame}")
        if c.arm:
            parts.append(f"arm={c.arm}")
        if c.vary:
            parts.append(f"vary={number_text(float(c.vary))}")
        if c.seed:
            parts.append(f"seed={int(c.seed)}")
        if c.anticipate:
            parts.append(f"anticipate={number_text(float(c.anticipate))}")
        return " ".join(parts)
    params = vals.get("params", {})
    pairs = " ".join(f"{k} {_word(v)}" for k, v in params.items())
    return f"SetPosture {{{pattern}}} {pairs}"


def is_shape_data(p: Property) -> bool:
    return p.category is Category.SHAPE_SOLVER or isinstance(p, CompositeProperty)


def has_shape_call(p: Property) -> bool:
    """A shape-set call, or a composite that may expand into one (CreateRecoil)."""
    return "call" in p.values or isinstance(p, CompositeProperty)


def desc_properties(desc: ActionDesc) -> list[Property]:
    out = list(desc.properties)
    for c in desc.cycles:
        out.extend(c.properties)
        for pose in c.poses:
            out.extend(pose.properties)
            out.extend(pose.calc)
            for d in pose.dofs:
                out.extend(d.properties)
    return out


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
    rest = "\n".join(f"dof {d.name} {number_text(d.rest_rad)}" for d in skeleton.dofs)
    sig = "\n".join(f"dof {s.name} {number_text(s.default)}" for s in skeleton.signals
                    if s.name in ("balance_x_m", "balance_y_m"))
    idle_dofs = [n for n in (options.idle.signal, "balance_x_m") if n in skeleton.signal_names]
    if options.idle.sway_dof and options.idle.sway_dof in skeleton.dof_index_map:
        idle_dofs.append(options.idle.sway_dof)
    idle = "\n".join(f"dof {n} {number_text(skeleton.rest_value(n))}"
                     for n in dict.fromkeys(idle_dofs))
    gaze = "\n".join(f"dof {n} {number_text(skeleton.rest_value(n))}"
                     for n in (options.gaze.yaw_dof, options.gaze.pitch_dof)
                     if n in skeleton.dof_index_map)
    empty = "<Pose>\nSetDuration ABS 0\n</Pose>"
    parts = [
        "# Actions of a live take (aer live): generated; values that vary are edit lines.",
        f"<Action> {HOLD}\n{empty}\n</Action>",
        f"<Action> {STOP}\n{empty}\n</Action>",
        f"<Action> {TENSION}\n{empty}\n</Action>",
        f"<Action> {REST}\n<Pose>\nSetDuration ABS {number_text(options.rest_time_s)}\n{rest}\n"
        f"{sig}\n</Pose>\n</Action>",
    ]
    if idle:
        parts.append(f"<Action> {IDLE}\n<Pose>\nSetDuration ABS 1\n{idle}\n</Pose>\n</Action>")
    if gaze:
        parts.append(f"<Action> {GAZE}\n<Pose>\n"
                     f"SetDuration ABS {number_text(options.gaze.time_s)}\n"
                     f"{gaze}\n</Pose>\n</Action>")
    return "\n\n".join(parts) + "\n"
