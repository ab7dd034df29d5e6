"""Shape-solver properties (ch 5, 9.1-9.2): data for the body shape solver (M2 of 7.4.2).

Each property merges into the pose's shape data store; the solver (a plug-in implementing
``aer_robot.mpi.ShapeSolver``) solves the pose and writes SetDOFValue properties back.
Without a solver the planner reports these properties as not applied.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, ClassVar

from aer_robot.errors import InputError, SourceLocation
from aer_robot.formats.ast import Token
from aer_robot.properties.base import (
    Category,
    Combine,
    Level,
    Param,
    Property,
    parse_params,
    register,
)

# ---------------------------------------------------------------------------------------
# Shape-solver properties (ch 5): data for M2; the solver is a plug-in
# ---------------------------------------------------------------------------------------


class _ShapeSolverProperty(Property):
    category = Category.SHAPE_SOLVER
    min_level = Level.POSE
    combine_types = (Combine.ABS,)
    params: ClassVar[tuple[Param, ...]] = ()
    doc = ""

    @classmethod
    def parse_args(cls, args: Sequence[Token], loc: SourceLocation) -> dict[str, Any]:
        return {"args": tuple(t.text for t in args)}

    def param_string(self) -> str:
        return " ".join(self.values.get("args", ()))


def _shape_prop(name: str, doc: str, min_level: Level = Level.POSE) -> type[Property]:
    cls = type(name, (_ShapeSolverProperty,), {"name": name, "doc": doc,
                                                "min_level": min_level})
    return register(cls)


@register
class SetCharShapeParam(_ShapeSolverProperty):
    name = "SetCharShapeParam"
    min_level = Level.ACTION
    params = (Param("weight", doc="blend weight of the default posture"),
              Param("verb", "choice", choices=("load",)),
              Param("file", "word", doc="posture file (.shp): beside the sketch, or in "
                                        "configs/postures"))
    doc = ("The character's default posture from a posture file (Tables 9.2, 9.4, 9.6), "
           "blended with each action's shape data by the shape solver (5.5.2).")

    @classmethod
    def parse_args(cls, args: Sequence[Token], loc: SourceLocation) -> dict[str, Any]:
        from aer_robot.posture import load_posture
        from aer_robot.scene import find_named

        values = parse_params(cls, args, loc)
        here = Path(loc.path).parent
        try:
            path = find_named("postures", str(values["file"]), (".shp",), (here,))
        except InputError as exc:
            raise InputError(args[2].loc, exc.found, exc.expected,
                             suggestion=exc.suggestion) from None
        values["posture"] = load_posture(path)
        values["args"] = tuple(t.text for t in args)
        return values
SetReach = _shape_prop("SetReach", "Reach a world point with a shape set (CalcPose, 9.2).")
SetReachShape = _shape_prop("SetReachShape", "Stance during a reach: set, target, intensity.")
SetPosture = _shape_prop("SetPosture", "Low-level posture parameters for the pose (5.4).")
AdjustBalance = _shape_prop("AdjustBalance", "Moves the balance point (5.3).")
CreateRecoil = _shape_prop("CreateRecoil", "Recoil from a point: pose, warp, tension, tempo "
                           "(composite, 9.1).")
