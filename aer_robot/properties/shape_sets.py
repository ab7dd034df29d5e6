"""Shape-set calls and the shape-solver properties (thesis 5.2-5.5, 7.3.3 Table 7.8, 9.1-9.3).

``SET [TARGET] INTENSITY [key=value ...]`` parsed into a :class:`ShapeSetCall`; SetReach,
SetPosture, SetCharShapeParam and AdjustBalance carry it (or posture parameters) as data
for M2 (7.4.2): the plugged-in body shape solver reads them, the MPI never applies them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Final

from aer_robot.errors import InputError, SourceLocation, did_you_mean
from aer_robot.formats.ast import Token
from aer_robot.properties.base import (
    Category,
    Combine,
    Level,
    Param,
    Property,
    parse_number,
    parse_params,
    register,
)
from aer_robot.properties.shape_keys import (
    SHAPE_KEY_BY_NAME,
    ShapeValue,
    canonical_keys,
    parse_key_value,
    posture_values,
)

if TYPE_CHECKING:
    from aer_robot.actions import Node
    from aer_robot.mpi import PlanContext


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
    """A parsed shape-set invocation (what the solver reads from SetReach / SetPosture).

    The target ``X Y Z`` is, by default (``frame=thesis``), in the thesis's character frame: X
    to the character's left, Y up, Z forward (Fig 5.2; right-handed, and the only reading under
    which Tables 5.4 and 5.7 twist and shift toward and away from the target as the text says),
    origin at the character's root (the pelvis at standing height), lengths in metres of the
    thesis's human-sized character (taken as 1.8 m tall), scaled to the robot by its standing
    height. 9.2's ``-.5 -.3 -.9`` is thus 0.5 m to the right, 0.3 m below the hips and 0.9 m
    behind: the thesis's numbers were world coordinates of its own scene, so on a robot the
    solver warns that the point is outside the beauty line's working range. ``frame=robot``
    takes metres in the robot's world (MuJoCo) frame: x forward, y left, z up, origin on the
    floor between the standing feet; a word instead of the numbers names a world object of the
    scene (same frame).
    """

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
                params.update(parse_key_value(k, v))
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
