"""Shape-solver properties (thesis 5.2-5.6, 7.3.3 Table 7.8, 9.1-9.3) and the vocabulary of
the body shape solver's low-level parameters.

These properties are data for M2 of the Movement Property Integrator (7.4.2): they merge into
a pose's shape data store and the plugged-in body shape solver
(``aer_robot.sim.shape.BodyShapeSolver``,
an ``aer_robot.mpi.ShapeSolver``) solves the pose and writes SetDOFValue properties back.
Without a solver the planner reports them as not applied. The planning core knows only their
parameters; the solver, its shape sets and its MuJoCo kinematics live in ``aer_robot.sim.shape``.

==================  =========================================================================
property            what
==================  =========================================================================
SetReach            a shape set with a world point as a wrist target: 9.2's
                    ``SetReach beautyLine -.5 -.3 -.9 .8`` (alias SetReachShape, Table 7.8)
SetPosture          a posture shape set with an intensity (and optionally a point to react
                    to), a posture file, or low-level parameters ``Key value ...``
SetCharShapeParam   the character sketch's default posture (Tables 9.1-9.6), blended with each
                    action's shape data by Table 5.5 and eqs 5.7-5.10
AdjustBalance       the balance point: COM projection offset from the support centre (5.3)
CreateRecoil        composite (9.1): a recoil shape set on the pose, faster tempo, rising
                    tension and a fast-start transition, in one of several styles
VaryReachExtent     post-burn-in, the second extent edit of 5.6.2: hand-to-shoulder distance
==================  =========================================================================

The target of SetReach / SetPosture
-----------------------------------
``X Y Z`` are, by default (``frame=thesis``), in the thesis's character frame: X to the
character's left, Y up, Z forward (Fig 5.2; right-handed, and the only reading under which
Tables 5.4 and 5.7 twist and shift toward and away from the target as the text says), origin
at the character's root (the pelvis at standing height), lengths in metres of the thesis's
human-sized character (taken as 1.8 m tall), scaled to the robot by its standing height. 9.2's
``-.5 -.3 -.9`` is thus 0.5 m to the right, 0.3 m below the hips and 0.9 m behind: the thesis's
numbers were world coordinates of its own scene, so on a robot the solver warns that the
point is outside the beauty line's working range. ``frame=robot`` takes metres in the robot's
world (MuJoCo) frame: x forward, y left, z up, origin on the floor between the standing feet;
a word instead of the numbers names a world object of the scene (same frame).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Final

import numpy as np

from aer_robot.errors import InputError, SourceLocation, did_you_mean
from aer_robot.formats.ast import Token
from aer_robot.properties.base import (
    Category,
    Combine,
    Level,
    Origin,
    Param,
    Property,
    parse_number,
    parse_params,
    register,
)
from aer_robot.properties.composite import CompositeProperty
from aer_robot.properties.core import (
    SetDuration,
    SetTensionValues,
    SetTransitionFunction,
    _dof_sequences,
    _note,
)
from aer_robot.robot_config import load_robot_config

if TYPE_CHECKING:
    from aer_robot.actions import Node
    from aer_robot.mpi import PlanContext
    from aer_robot.skeleton import Skeleton

# ---------------------------------------------------------------------------------------
# The low-level parameter vocabulary (5.4, Tables 5.3-5.7, 9.2, 9.4, 9.6)
# ---------------------------------------------------------------------------------------

SPINE_CLASSES: Final = ("LargeS", "LargeC", "SmallS", "SmallC", "Straight")
COLLAR_STATES: Final = ("oppose", "align")
ShapeValue = float | str | bool


@dataclass(frozen=True)
class ShapeKey:
    """One low-level parameter: kind (number, class, collar, bool), neutral value, unit,
    Table 5.5's rule for blending the default posture in, perturbation size (5.5)."""

    name: str
    kind: str
    neutral: ShapeValue
    unit: str
    rule: str
    doc: str
    vary: float = 0.0


SHAPE_KEYS: Final[tuple[ShapeKey, ...]] = (
    ShapeKey("SagClass", "class", "Straight", "", "state", "sagittal spine shape class (5.4.2)"),
    ShapeKey("CorClass", "class", "Straight", "", "state", "coronal spine shape class (5.4.2)"),
    ShapeKey("ColYState", "collar", "align", "", "state", "collars forward/back: align, oppose"),
    ShapeKey("ColZState", "collar", "align", "", "state", "collars up/down: align, oppose"),
    ShapeKey("SagAmp", "number", 0.0, "", "amplitude", "desired sagittal amplitude, + forward",
             0.3),
    ShapeKey("CorAmp", "number", 0.0, "", "amplitude",
             "desired coronal amplitude, + bends toward the character's right", 0.3),
    ShapeKey("TranAmp", "number", 0.0, "", "amplitude",
             "desired transverse amplitude, + twists to the left", 0.3),
    ShapeKey("AbXAmp", "number", 0.0, "", "amplitude",
             "abdomen X offset added to the sagittal shape (eq 5.5), 0.15 rad per unit", 0.3),
    ShapeKey("ColYAmp", "number", 0.0, "", "amplitude", "collar amplitude, + shoulders forward",
             0.3),
    ShapeKey("ColZAmp", "number", 0.0, "", "amplitude", "collar amplitude, + shoulders up", 0.3),
    ShapeKey("RArmLen", "number", 1.0, "", "shorter",
             "right shoulder-to-wrist distance, fraction of the straight arm", 0.04),
    ShapeKey("LArmLen", "number", 1.0, "", "shorter",
             "left shoulder-to-wrist distance, fraction of the straight arm", 0.04),
    ShapeKey("RArmAngle", "number", 0.0, "deg", "add",
             "right arm out from the side (no target) or elbow swivel out (target)", 3.0),
    ShapeKey("LArmAngle", "number", 0.0, "deg", "add",
             "left arm out from the side (no target) or elbow swivel out (target)", 3.0),
    ShapeKey("ArmsVertical", "bool", False, "", "or", "target-less arms hang along the vertical"),
    ShapeKey("rKnee", "number", 0.0, "rad", "knee", "right knee bend", 0.03),
    ShapeKey("lKnee", "number", 0.0, "rad", "knee", "left knee bend", 0.03),
    ShapeKey("PelvisX", "number", 0.0, "rad", "default", "pelvic sagittal tilt, + forward", 0.02),
    ShapeKey("PelvisY", "number", 0.0, "rad", "twist", "pelvic twist, + to the left", 0.03),
    ShapeKey("PelvisZ", "number", 0.0, "rad", "default",
             "pelvic coronal tilt, + raises the left hip", 0.02),
    ShapeKey("CentreOfMassX", "number", 0.0, "", "com",
             "balance offset to the left, +-1 = the usable edge of the support", 0.05),
    ShapeKey("CentreOfMassZ", "number", 0.0, "", "com",
             "balance offset forward, +-1 = the usable edge of the support", 0.05),
    ShapeKey("BalanceX", "number", 0.0, "m", "com", "balance offset forward", 0.002),
    ShapeKey("BalanceZ", "number", 0.0, "m", "com", "balance offset to the left", 0.002),
    ShapeKey("GazeFactor", "number", 0.0, "", "default",
             "0 head as shaped ... 1 head turned fully toward the target"),
    ShapeKey("StanceWidth", "number", 0.0, "m", "default",
             "change of the distance between the feet"),
    ShapeKey("DominantFoot", "number", 0.0, "", "default",
             "-1 right, 0 both, +1 left foot carries the weight"),
    ShapeKey("LiftFoot", "number", 0.0, "m", "default",
             "with one dominant foot: lift the other this high off the floor"),
)
SHAPE_KEY_BY_NAME: Final = {k.name: k for k in SHAPE_KEYS}
#: spellings of the thesis's tables and the posture files folded onto the canonical keys
SHAPE_ALIASES: Final = {
    "SagCentre": "SagAmp", "CorCentre": "CorAmp", "TranCentre": "TranAmp", "TransAmp": "TranAmp",
    "ColYCentre": "ColYAmp", "ColZCentre": "ColZAmp", "AbX": "AbXAmp",
    "CollarY": "ColYState", "CollarZ": "ColZState", "CollarYAmp": "ColYAmp",
    "CollarZAmp": "ColZAmp", "RArmLength": "RArmLen", "LArmLength": "LArmLen",
    "ArmLength": "ArmLen", "LeftKnee": "lKnee", "RightKnee": "rKnee", "KneeBend": "KneeBend",
    "ArmAngle": "ArmAngle",
}
#: keys that set both sides (Table 5.6 writes one arm length, one arm angle, one knee bend)
SHAPE_PAIRS: Final = {"ArmLen": ("RArmLen", "LArmLen"), "ArmAngle": ("RArmAngle", "LArmAngle"),
                      "KneeBend": ("rKnee", "lKnee")}


def canonical_keys(name: str) -> tuple[str, ...]:
    """Canonical key(s) for a written key (spaces and case of the thesis's tables folded:
    ``Collar Y amp`` is ColYAmp); raises KeyError with a message naming the known keys."""
    squashed = name.replace(" ", "")
    n = SHAPE_ALIASES.get(squashed, squashed)
    if n not in SHAPE_KEY_BY_NAME and n not in SHAPE_PAIRS:
        low = {k.lower(): k for k in (*SHAPE_KEY_BY_NAME, *SHAPE_ALIASES)}
        hit = low.get(squashed.lower())
        if hit is not None:
            n = SHAPE_ALIASES.get(hit, hit)
    if n in SHAPE_PAIRS:
        return SHAPE_PAIRS[n]
    if n not in SHAPE_KEY_BY_NAME:
        hint = did_you_mean(name, [*SHAPE_KEY_BY_NAME, *SHAPE_ALIASES])
        raise KeyError(f"unknown shape parameter {name!r}"
                       + (f" (did you mean {hint!r}?)" if hint else ""))
    return (n,)


def check_shape_value(name: str, value: object) -> ShapeValue:
    """Type-check a canonical key's value; raises ValueError naming the key."""
    key = SHAPE_KEY_BY_NAME[name]
    if key.kind == "number":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"shape parameter {name} = {value!r}: expected a number")
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"shape parameter {name} = {value!r}: expected a finite number")
        return v
    if key.kind == "bool":
        if not isinstance(value, bool):
            raise ValueError(f"shape parameter {name} = {value!r}: expected true or false")
        return value
    choices = SPINE_CLASSES if key.kind == "class" else COLLAR_STATES
    if value not in choices:
        raise ValueError(f"shape parameter {name} = {value!r}: expected one of {choices}")
    return str(value)


def _parse_key_value(key_tok: Token, val_tok: Token) -> dict[str, ShapeValue]:
    try:
        names = canonical_keys(key_tok.text)
    except KeyError as exc:
        hint = did_you_mean(key_tok.text, [*SHAPE_KEY_BY_NAME, *SHAPE_ALIASES])
        raise InputError(key_tok.loc, f"shape parameter {key_tok.text!r}",
                         "a low-level shape parameter (docs/shape.md)", suggestion=hint
                         ) from exc
    out: dict[str, ShapeValue] = {}
    for n in names:
        kind = SHAPE_KEY_BY_NAME[n].kind
        raw: object
        if kind == "number":
            raw = parse_number(val_tok, f"a number for {n}")
            if SHAPE_KEY_BY_NAME[n].unit == "deg" and val_tok.text.endswith("deg"):
                raw = math.degrees(float(raw))  # parse_number turned 'deg' into radians
        elif kind == "bool":
            low = val_tok.text.lower()
            if low not in ("true", "false", "1", "0"):
                raise InputError(val_tok.loc, repr(val_tok.text), f"true or false for {n}")
            raw = low in ("true", "1")
        else:
            raw = val_tok.text
        try:
            out[n] = check_shape_value(n, raw)
        except ValueError:
            choices = SPINE_CLASSES if kind == "class" else COLLAR_STATES
            raise InputError(val_tok.loc, repr(val_tok.text), f"one of {', '.join(choices)}",
                             suggestion=did_you_mean(val_tok.text, choices)) from None
    return out


def posture_values(values: dict[str, float | str | bool]) -> dict[str, ShapeValue]:
    """A posture file's folded values (``aer_robot.posture.Posture.values``) as canonical
    shape keys (``SagCentre`` -> ``SagAmp`` ...)."""
    out: dict[str, ShapeValue] = {}
    for k, v in values.items():
        for n in canonical_keys(k):
            out[n] = check_shape_value(n, v)
    return out


# ---------------------------------------------------------------------------------------
# Shape-set calls: SET [TARGET] INTENSITY [key=value ...]
# ---------------------------------------------------------------------------------------

FRAMES: Final = ("thesis", "robot")
_KEYWORDS: Final = ("frame", "arm", "vary", "seed", "anticipate")


def shapesets_dir() -> Path:
    from aer_robot.shipped import configs_dir

    return configs_dir() / "shapesets"


def _squash(name: str) -> str:
    return name.replace("_", "").replace("-", "").lower()


def resolve_shape_set(tok: Token, here: Path | None = None) -> str:
    """A shape-set name as written (``beautyLine``, ``beauty_line``) or a ``.toml`` path ->
    the shipped set's name or the file path; InputError with a suggestion otherwise."""
    from aer_robot.shipped import find_shared

    text = tok.text
    if text.endswith(".toml"):
        # a shared file's shape-set file resolves inside its own folder (issue 17, point 8)
        return str(find_shared("shapesets", text, (), here or Path.cwd(), tok.loc).resolve())
    names = sorted(p.stem for p in shapesets_dir().glob("*.toml"))
    by_squash = {_squash(n): n for n in names}
    hit = by_squash.get(_squash(text))
    if hit is None:
        raise InputError(tok.loc, f"shape set {text!r}", f"one of {', '.join(names)}",
                         suggestion=did_you_mean(text, names))
    return hit


@dataclass(frozen=True)
class ShapeSetCall:
    """A parsed shape-set invocation (what the solver reads from SetReach / SetPosture)."""

    shape_set: str
    intensity: float
    target: tuple[float, float, float] | None = None
    target_object: str = ""
    frame: str = "thesis"
    arm: str = ""
    vary: float = 0.0
    seed: int = 0
    anticipate: float = 0.0


def parse_shape_set_call(args: Sequence[Token], loc: SourceLocation, *, prop: str,
                         need_target: bool) -> ShapeSetCall:
    """``SET [X Y Z | OBJECT] INTENSITY [frame=thesis|robot] [arm=left|right] [vary=S]
    [seed=N] [anticipate=K]``."""
    form = (f"{prop} SET [X Y Z | OBJECT] INTENSITY [frame=thesis|robot] [arm=left|right] "
            "[vary=S] [seed=N] [anticipate=K]")
    if not args:
        raise InputError(loc, f"no parameters for {prop}", form)
    name = resolve_shape_set(args[0], Path(loc.path).parent if loc.path else None)
    pos: list[Token] = []
    kw: dict[str, Token] = {}
    for t in args[1:]:
        if "=" in t.text:
            k, _, v = t.text.partition("=")
            if k not in _KEYWORDS:
                raise InputError(t.loc, f"keyword {k!r}", f"one of {', '.join(_KEYWORDS)}",
                                 suggestion=did_you_mean(k, _KEYWORDS))
            kw[k] = Token(v, t.loc)
        else:
            pos.append(t)
    target: tuple[float, float, float] | None = None
    obj = ""
    if len(pos) == 4:
        x, y, z, i = (parse_number(t, "a number") for t in pos)
        target = (x, y, z)
    elif len(pos) == 2:
        obj = pos[0].text
        i = parse_number(pos[1], "an intensity")
    elif len(pos) == 1:
        i = parse_number(pos[0], "an intensity")
    else:
        at = pos[-1].loc if pos else loc
        raise InputError(at, f"{len(pos)} values after the shape set", form)
    if need_target and target is None and not obj:
        raise InputError(args[0].loc, f"{prop} without a target", form)
    frame = kw["frame"].text if "frame" in kw else "thesis"
    if frame not in FRAMES:
        raise InputError(kw["frame"].loc, f"frame {frame!r}", f"one of {', '.join(FRAMES)}")
    arm = kw["arm"].text if "arm" in kw else ""
    if arm not in ("", "left", "right"):
        raise InputError(kw["arm"].loc, f"arm {arm!r}", "left or right")
    vary = parse_number(kw["vary"], "a perturbation size >= 0") if "vary" in kw else 0.0
    antic = parse_number(kw["anticipate"], "an anticipation factor >= 0"
                         ) if "anticipate" in kw else 0.0
    for word, amount in (("vary", vary), ("anticipate", antic)):
        if amount < 0:
            raise InputError(kw[word].loc, f"{word}={amount:g}", f"{word} >= 0")
    seed = 0
    if "seed" in kw:
        if not kw["seed"].text.lstrip("-").isdigit():
            raise InputError(kw["seed"].loc, repr(kw["seed"].text), "an integer seed")
        seed = int(kw["seed"].text)
    return ShapeSetCall(name, float(i), target, obj, frame, arm, float(vary), seed, float(antic))


class _ShapeSolverProperty(Property):
    category = Category.SHAPE_SOLVER
    min_level = Level.POSE
    combinable = False
    combine_types: ClassVar[tuple[Combine, ...]] = (Combine.ABS,)
    params: ClassVar[tuple[Param, ...]] = ()

    def param_string(self) -> str:
        return " ".join(self.values.get("args", ()))

    def apply(self, ctx: PlanContext, node: Node) -> None:
        """Shape-solver data is read by the solver (M2), never applied by the MPI."""


@register
class SetReach(_ShapeSolverProperty):
    name = "SetReach"
    aliases = ("SetReachShape",)
    params = (Param("set", "word", doc="shape set (configs/shapesets; beautyLine = "
                                      "beauty_line) or a .toml path"),
              Param("target", "word", doc="X Y Z (frame=thesis: thesis character frame and "
                                          "size; frame=robot: metres, robot world) or a "
                                          "world object's name"),
              Param("intensity", doc="i of the shape set's formulas (0 neutral, 1 full; "
                                     "extrapolates)"),
              Param("options", "word", optional=True, default="",
                    doc="frame=thesis or frame=robot, arm=left or arm=right (default: the "
                        "set's arm), vary=S (perturbation, 5.5), seed=N, anticipate=K (the "
                        "negated vector scaled by K: a wind-up)"))
    doc = ("Reach a world point with a shape set (5.5, 9.2 CalcPose; Table 7.8's SetReachShape: "
           "a point to touch, a stance and an intensity): the point is a wrist target of the "
           "set's arm, the set shapes the body around the reach. 9.2's "
           "`SetReach beautyLine -.5 -.3 -.9 .8` is target x y z and intensity in the "
           "thesis's frame.")

    @classmethod
    def parse_args(cls, args: Sequence[Token], loc: SourceLocation) -> dict[str, Any]:
        call = parse_shape_set_call(args, loc, prop=cls.name, need_target=True)
        return {"call": call, "args": tuple(t.text for t in args)}


@register
class SetPosture(_ShapeSolverProperty):
    name = "SetPosture"
    params = (Param("what", "word", doc="a posture shape set, 'load', or a low-level key"),
              Param("values", "word", doc="after a set: [X Y Z or OBJECT] INTENSITY "
                                          "[options as SetReach]; after load: FILE.shp; "
                                          "after a key: its VALUE [KEY VALUE ...]"),)
    doc = ("The pose's posture (5.4-5.5, 5.7): a posture shape set at an intensity, optionally "
           "reacting to a point (e.g. `SetPosture alberts -0.6`, `SetPosture strong_recoil "
           "spider 0.8`); a posture file (`SetPosture load energetic.shp`); or low-level "
           "parameters that override the pose's shape set key by key (`SetPosture SagClass "
           "LargeC SagAmp 2.5`).")

    @classmethod
    def parse_args(cls, args: Sequence[Token], loc: SourceLocation) -> dict[str, Any]:
        from aer_robot.posture import load_posture
        from aer_robot.shipped import find_shared

        texts = tuple(t.text for t in args)
        if not args:
            raise InputError(loc, "no parameters for SetPosture",
                             "SetPosture SET INTENSITY | load FILE | KEY VALUE ...")
        if args[0].text == "load":
            if len(args) != 2:
                raise InputError(args[0].loc, f"{len(args) - 1} values after load",
                                 "SetPosture load FILE.shp")
            path = find_shared("postures", args[1].text, (".shp",), Path(loc.path).parent,
                               args[1].loc)
            posture = load_posture(path)
            return {"params": posture_values(dict(posture.values)), "source": str(path),
                    "args": texts}
        try:
            canonical_keys(args[0].text)
            is_key = True
        except KeyError:
            is_key = False
        if is_key:
            if len(args) % 2:
                raise InputError(args[-1].loc, f"key {args[-1].text!r} without a value",
                                 "KEY VALUE pairs")
            params: dict[str, ShapeValue] = {}
            for k, v in zip(args[0::2], args[1::2], strict=True):
                params.update(_parse_key_value(k, v))
            return {"params": params, "args": texts}
        names = sorted(p.stem for p in shapesets_dir().glob("*.toml"))
        if not args[0].text.endswith(".toml") and _squash(args[0].text) not in {
                _squash(n) for n in names}:
            raise InputError(args[0].loc, f"{args[0].text!r}",
                             "a posture shape set, 'load' or a shape parameter",
                             suggestion=did_you_mean(args[0].text,
                                                     [*names, *SHAPE_KEY_BY_NAME]))
        call = parse_shape_set_call(args, loc, prop=cls.name, need_target=False)
        return {"call": call, "args": texts}


@register
class SetCharShapeParam(_ShapeSolverProperty):
    name = "SetCharShapeParam"
    min_level = Level.ACTION
    params = (Param("weight", doc="how much of the posture: 1 all of it, 0.5 half its "
                                  "deviation from neutral"),
              Param("verb", "choice", choices=("load",)),
              Param("file", "word", doc="posture file (.shp): beside the sketch, or in "
                                        "configs/postures"))
    doc = ("The character's default posture from a posture file (Tables 9.2, 9.4, 9.6), "
           "blended with each action's shape data by the shape solver: analytic values by "
           "Table 5.5, torso values as base joint angles the action's shape adds to "
           "(eqs 5.7-5.10).")

    @classmethod
    def parse_args(cls, args: Sequence[Token], loc: SourceLocation) -> dict[str, Any]:
        from aer_robot.posture import load_posture
        from aer_robot.shipped import find_shared

        values = parse_params(cls, args, loc)
        path = find_shared("postures", str(values["file"]), (".shp",), Path(loc.path).parent,
                           args[2].loc)
        values["posture"] = load_posture(path)
        values["params"] = posture_values(dict(values["posture"].values))
        values["args"] = tuple(t.text for t in args)
        return values


@register
class AdjustBalance(_ShapeSolverProperty):
    name = "AdjustBalance"
    combinable = True
    combine_types = (Combine.ABS, Combine.ADD, Combine.REL)
    params = (Param("forward_m", doc="COM projection forward of the support centre, m"),
              Param("left_m", doc="COM projection to the left of the support centre, m"),
              Param("dominant", "choice", choices=("keep", "both", "left", "right"),
                    default="keep", optional=True,
                    doc="which foot carries the weight (the other stays planted, unloaded)"))
    numeric = ("forward_m", "left_m")
    doc = ("Moves the balance point (5.3): where the centre of mass projects, as an offset "
           "from the centre of the support polygon in the stance frame. ABS sets it, ADD "
           "shifts the shape set's request, REL scales it.")

    @classmethod
    def parse_args(cls, args: Sequence[Token], loc: SourceLocation) -> dict[str, Any]:
        values = parse_params(cls, args, loc)
        values["args"] = tuple(t.text for t in args)
        return values

    def param_string(self) -> str:
        return Property.param_string(self)


# ---------------------------------------------------------------------------------------
# CreateRecoil (9.1): a composite built in code (its amounts depend on the intensity)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RecoilStyle:
    shape_set: str
    intensity_scale: float   # shape-set intensity per unit of the recoil's intensity
    tempo: float             # duration factor at intensity 1 (faster: < 1)
    tension_rise: float      # end-of-transition tension factor at intensity 1
    curve: str               # transition preset (6.1)
    doc: str


RECOIL_STYLES: Final[dict[str, RecoilStyle]] = {
    "strong": RecoilStyle("strong_recoil", 1.0, 0.6, 1.8, "fast_start",
                          "Table 5.7 / Fig 5.11 upper right: Large S coronal, Small C sagittal, "
                          "a big weight shift away"),
    "shrink": RecoilStyle("recoil", 1.0, 0.8, 1.4, "fast_start_soft",
                          "Fig 5.11 upper left: Large C in both planes, collars opposed, a "
                          "weight shift and pelvic twist away"),
    "startle": RecoilStyle("recoil", 0.6, 0.45, 2.2, "fast_start",
                           "a small, very quick and tense flinch (the shrink shape, reduced)"),
}


@register
class CreateRecoil(CompositeProperty):
    name = "CreateRecoil"
    category = Category.COMPOSITE
    min_level = Level.POSE
    params = (Param("style", "choice", choices=tuple(RECOIL_STYLES),
                    doc="; ".join(f"{k}: {v.doc}" for k, v in RECOIL_STYLES.items())),
              Param("target", "word", doc="X Y Z [frame=...] or a world object's name"),
              Param("intensity", doc="vehemence: 0 none, 1 full (extrapolates)"))
    doc = ("Recoil from a point (9.1, Table 7.8): changes the pose (a recoil shape set turned "
           "away from the point), warps the transition (a fast start), raises the tension "
           "through the move and raises the tempo, all scaled by the intensity. Expands into "
           "SetPosture, SetTransitionFunction, SetTensionValues REL and SetDuration REL, so "
           "each part can be refined on its own.")

    @classmethod
    def parse_args(cls, args: Sequence[Token], loc: SourceLocation) -> dict[str, Any]:
        form = "CreateRecoil STYLE (X Y Z [frame=...] | OBJECT) INTENSITY"
        if not args:
            raise InputError(loc, "no parameters for CreateRecoil", form)
        style = args[0].text
        if style not in RECOIL_STYLES:
            raise InputError(args[0].loc, f"recoil style {style!r}",
                             f"one of {', '.join(RECOIL_STYLES)}",
                             suggestion=did_you_mean(style, RECOIL_STYLES))
        st = RECOIL_STYLES[style]
        call = parse_shape_set_call([Token(st.shape_set, args[0].loc), *args[1:]], loc,
                                    prop=cls.name, need_target=True)
        return {"style": style, "call": call, "args": tuple(t.text for t in args)}

    def expand(self, depth: int = 0) -> list[Property]:
        st = RECOIL_STYLES[self.values["style"]]
        call: ShapeSetCall = self.values["call"]
        i = call.intensity
        o = self.origin
        sub = Origin(o.channel, o.channel_name, o.level, o.order, f"{o.pattern} via CreateRecoil",
                     o.loc)
        shape_call = ShapeSetCall(st.shape_set, i * st.intensity_scale, call.target,
                                  call.target_object, call.frame, call.arm, call.vary,
                                  call.seed, call.anticipate)
        tempo = max(0.2, 1.0 - (1.0 - st.tempo) * i)
        rise = max(0.1, 1.0 + (st.tension_rise - 1.0) * i)
        from aer_robot.curves import PRESETS

        c = PRESETS[st.curve].as_tuple()
        return [
            SetPosture(Combine.ABS, {"call": shape_call, "args": (st.shape_set, f"{i:g}")}, sub),
            SetDuration(Combine.REL, {"value": tempo, "mode": "cascade"}, sub),
            SetTensionValues(Combine.REL, {"start": 1.0, "end": rise, "unit": "thesis"}, sub),
            SetTransitionFunction(Combine.ABS, dict(zip(("tR0", "pR0", "tR1", "pR1"), c,
                                                        strict=True)), sub),
        ]

    def param_string(self) -> str:
        return " ".join(self.values.get("args", ()))


# ---------------------------------------------------------------------------------------
# VaryReachExtent (5.6.2, second form)
# ---------------------------------------------------------------------------------------


def arm_lengths_m(skeleton: Skeleton) -> tuple[float, float]:
    """(shoulder-to-elbow, elbow-to-wrist) lengths of the skeleton's robot config
    (:attr:`~aer_robot.robot_config.RobotConfig.arm_lengths_m`, the ``[arm]`` table, the
    config the skeleton was read with: no second read); equal segments (1, 1) without one
    or for a skeleton built in memory (the extent edit only needs their ratio)."""
    if not Path(skeleton.source).is_file():
        return 1.0, 1.0
    try:
        return load_robot_config(Path(skeleton.source)).arm_lengths_m
    except InputError:
        return 1.0, 1.0


def _ry(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def reach_extent(elbows_rad: Sequence[float], extent: float, upper: float, lower: float
                 ) -> tuple[list[float], list[float]]:
    """The second extent edit along one arm's poses (5.6.2): shoulder-to-wrist distances
    d_i(elbow_i), their average a; new distances x a + (d_i - a) (the average's distance
    scaled, each pose's offset from it kept), clipped to the arm. Returns (new elbow angles,
    the shoulder rotations about the elbow axis that keep each wrist's direction)."""
    def dist(e: float) -> float:
        return math.sqrt(max(upper ** 2 + lower ** 2 + 2 * upper * lower * math.cos(e), 0.0))

    def angle(e: float) -> float:  # direction of the shoulder-to-wrist vector in the arm plane
        return math.atan2(-lower * math.sin(e), -upper - lower * math.cos(e))

    ds = [dist(e) for e in elbows_rad]
    avg = sum(ds) / len(ds)
    lo, hi = abs(upper - lower) + 1e-6, upper + lower
    new_e, turn = [], []
    for e, d in zip(elbows_rad, ds, strict=True):
        dn = min(max(extent * avg + (d - avg), lo), hi)
        c = (dn * dn - upper ** 2 - lower ** 2) / (2 * upper * lower)
        en = -math.acos(min(1.0, max(-1.0, c))) if e <= 0 else math.acos(min(1.0, max(-1.0, c)))
        new_e.append(en)
        turn.append(angle(e) - angle(en))
    return new_e, turn


@register
class VaryReachExtent(Property):
    name = "VaryReachExtent"
    category = Category.POST_BURN_IN
    min_level = Level.ACTION
    combine_types = (Combine.REL, Combine.ABS)
    params = (Param("extent", doc="1 = unchanged, < 1 hands nearer the shoulders, > 1 "
                                  "further out"),
              Param("arm", "choice", choices=("both", "left", "right"), default="both",
                    optional=True))
    numeric = ("extent",)
    writes = ("value",)
    doc = ("The second extent edit (5.6.2): pulls the hands toward the shoulders or pushes "
           "them out. Over the action's poses it averages the shoulder-to-wrist distance, "
           "scales that average and keeps each pose's offset from it (so a wave keeps its "
           "beat while its reach changes); the elbow takes the new distance and the shoulder "
           "turns about the elbow axis so each hand keeps its direction from the shoulder. "
           "Arm segment lengths come from the robot config's [arm] table (equal segments "
           "without one). Applied after the shape solver: it does not keep touch constraints.")

    def apply(self, ctx: PlanContext, node: Node) -> None:
        x = self.effect("extent", 1.0)
        if x == 1.0:
            return
        sk = ctx.skeleton
        upper, lower = arm_lengths_m(sk)
        which = self.values.get("arm") or "both"
        seqs = _dof_sequences(ctx, node)
        for side in ("l", "r"):
            if which != "both" and which[0] != side:
                continue
            els = [e for e in seqs.get(f"{side}_elbow_pitch", []) if e.value is not None]
            if not els:
                continue
            new_e, turn = reach_extent([float(e.value or 0.0) for e in els], x, upper, lower)
            have = [n for n in (f"{side}_shoulder_{j}" for j in ("pitch", "roll", "yaw"))
                    if n in sk.dof_index_map]
            for e_el, en, dt in zip(els, new_e, turn, strict=True):
                e_el.value = en
                _note(e_el, "value", self)
                self._turn_shoulder(ctx, seqs, have, e_el.start_s, dt)
        ctx.brep.touched()

    def _turn_shoulder(self, ctx: PlanContext, seqs: dict[str, list[Any]], have: list[str],
                       at_s: float, turn: float) -> None:
        """Rotate the shoulder by ``turn`` about the upper arm's elbow axis (R <- R Ry(turn))
        in the shoulder elements that start with the elbow's (the same pose); a shoulder DOF
        the pose does not set counts at its last earlier value (or rest)."""
        if len(have) < 2:
            return
        elems: dict[str, Any] = {}
        vals: dict[str, float] = {}
        for n in have:
            value = ctx.skeleton.rest_value(n)
            for e in seqs.get(n, []):
                if abs(e.start_s - at_s) < 0.5 * max(e.duration_s, 1e-3) and e.value is not None:
                    elems[n] = e
                    value = float(e.value)
                    break
                if e.start_s < at_s and e.value is not None:
                    value = float(e.value)
            vals[n] = value
        if not elems:
            return
        p, r = vals[have[0]], vals[have[1]]
        if len(have) == 3:
            m = _ry(p) @ _rx(r) @ _rz(vals[have[2]]) @ _ry(turn)
            new = {have[0]: math.atan2(m[0, 2], m[2, 2]),
                   have[1]: math.asin(max(-1.0, min(1.0, -m[1, 2]))),
                   have[2]: math.atan2(m[1, 0], m[1, 1])}
        else:  # no shoulder yaw: exact with the arm in the sagittal plane
            new = {have[0]: p + turn, have[1]: r}
        for n, v in new.items():
            e = elems.get(n)
            if e is not None and abs(v - float(e.value)) > 1e-12:
                e.value = v
                _note(e, "value", self)


__all__ = [
    "COLLAR_STATES", "FRAMES", "RECOIL_STYLES", "SHAPE_ALIASES", "SHAPE_KEYS",
    "SHAPE_KEY_BY_NAME", "SHAPE_PAIRS", "SPINE_CLASSES", "AdjustBalance", "CreateRecoil",
    "RecoilStyle", "SetCharShapeParam", "SetPosture", "SetReach", "ShapeKey", "ShapeSetCall",
    "ShapeValue", "VaryReachExtent", "arm_lengths_m", "canonical_keys", "check_shape_value",
    "parse_shape_set_call", "posture_values", "reach_extent", "resolve_shape_set",
]
