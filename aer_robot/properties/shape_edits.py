"""Shape edits built on the shape-solver properties (thesis 5.6.2, 9.1, Table 7.8).

CreateRecoil (9.1): a composite expanding into a recoil shape set, a faster tempo, rising
tension and a fast-start transition. VaryReachExtent (5.6.2, second form): post-burn-in,
the hand-to-shoulder distance scaled about its average over the action.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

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
    register,
)
from aer_robot.properties.composite import CompositeProperty
from aer_robot.properties.shape_sets import SetPosture, ShapeSetCall, parse_shape_set_call
from aer_robot.properties.support import dof_sequences, note_provenance
from aer_robot.properties.timing import SetDuration
from aer_robot.properties.transition import SetTensionValues, SetTransitionFunction
from aer_robot.robot_config import load_robot_config

if TYPE_CHECKING:
    from aer_robot.actions import Node
    from aer_robot.mpi import PlanContext
    from aer_robot.skeleton import Skeleton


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
        seqs = dof_sequences(ctx, node)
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
                note_provenance(e_el, "value", self)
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
                note_provenance(e, "value", self)
