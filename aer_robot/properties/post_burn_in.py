"""Post-burn-in and generator properties (thesis 5.6, 7.3.3, Table 7.8).

Post-burn-in (5.6): VaryAmplitude, VaryExtent (arms-toward-the-body form). Generator
(7.3.3): GenerateWeightShifts.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from aer_robot.actions import Node, ScriptEntry
from aer_robot.errors import InputError
from aer_robot.labels import LabelPattern
from aer_robot.properties.base import (
    Category,
    Combine,
    Level,
    Param,
    Property,
    register,
)
from aer_robot.properties.support import (
    dof_sequences,
    note_provenance,
)
from aer_robot.properties.timing import SetDOFValue, SetDuration, SetHoldTime

if TYPE_CHECKING:
    from aer_robot.mpi import PlanContext


# ---------------------------------------------------------------------------------------
# Post-burn-in (5.6)
# ---------------------------------------------------------------------------------------


@register
class VaryAmplitude(Property):
    name = "VaryAmplitude"
    category = Category.POST_BURN_IN
    min_level = Level.ACTION
    combine_types = (Combine.REL, Combine.ABS)
    params = (Param("amplitude", doc="1 = unchanged, < 1 smaller, > 1 larger"),
              Param("reference", "word", default="", optional=True,
                    doc="a robot pose name (e.g. rest): scale about it instead of the "
                        "inter-pose averages"))
    numeric = ("amplitude",)
    writes = ("value",)
    doc = ("Compresses or expands the joint ranges a motion covers about the inter-pose "
           "averages (eqs 5.11-5.17) or about a reference pose (5.6.1).")

    def apply(self, ctx: PlanContext, node: Node) -> None:
        a = self.effect("amplitude", 1.0)
        if a == 1.0:
            return
        ref_name = self.values.get("reference") or ""
        sk = ctx.skeleton
        ref = sk.pose(ref_name) if ref_name else None
        for track, elems in dof_sequences(ctx, node).items():
            if sk.is_signal(track):
                continue
            if ref is not None:
                for e in elems:
                    if e.value is not None:
                        e.value = ref[track] + a * (e.value - ref[track])
                        note_provenance(e, "value", self)
                continue
            vals = [ctx.brep.start_value(elems[0])]
            for e in elems:
                vals.append(vals[-1] if e.value is None else e.value)
            new = amplitude_about_averages(np.array(vals), a)
            for e, v in zip(elems, new[1:], strict=True):
                if e.value is not None:
                    e.value = float(v)
                    note_provenance(e, "value", self)
        ctx.brep.touched()


def amplitude_about_averages(theta: np.ndarray, a: float) -> np.ndarray:
    """Eqs 5.11-5.17 along one DOF: theta[0] is the value before the action (fixed);
    each later pose value gets one suggestion from each neighbouring pair's average, and
    the suggestions are averaged.

    The OCR'd eq 5.13 reads Delta_next = avg - theta^{i+1}, which with eq 5.16 would mirror the
    next pose even at a = 1 (the text says 1 means no change); we use theta^{i+1} - avg."""
    th = [float(x) for x in theta]  # Python floats: the same IEEE operations, no numpy scalars
    n = len(th)
    sums = [0.0] * n
    counts = [0] * n
    for i in range(n - 1):
        avg = 0.5 * (th[i] + th[i + 1])
        if i > 0:
            sums[i] += avg + a * (th[i] - avg)
            counts[i] += 1
        sums[i + 1] += avg + a * (th[i + 1] - avg)
        counts[i + 1] += 1
    out = theta.astype(np.float64).copy()
    for i, c in enumerate(counts):
        if c:
            out[i] = sums[i] / c
    return out


@register
class VaryExtent(Property):
    name = "VaryExtent"
    category = Category.POST_BURN_IN
    min_level = Level.POSE
    combine_types = (Combine.REL, Combine.ABS)
    params = (Param("extent", doc="1 = unchanged, < 1 arms nearer the body, > 1 further out"),)
    numeric = ("extent",)
    writes = ("value",)
    doc = ("Blends each pose's arm joints with the robot's 'arms_down' pose (arms straight "
           "down by the torso), pulling movements toward the body or out into space "
           "(5.6.2, first form).")

    def apply(self, ctx: PlanContext, node: Node) -> None:
        x = self.effect("extent", 1.0)
        if x == 1.0:
            return
        sk = ctx.skeleton
        if "arms_down" not in sk.named_poses:
            ctx.warn(f"robot {sk.robot} has no 'arms_down' pose: VaryExtent not applied")
            return
        down = sk.named_poses["arms_down"]
        for c in node.children:
            e = ctx.elements.get(c)
            if e is None or e.value is None or c.track not in down:
                continue
            e.value = down[c.track] + x * (e.value - down[c.track])
            note_provenance(e, "value", self)


# ---------------------------------------------------------------------------------------
# Generator (7.3.3)
# ---------------------------------------------------------------------------------------


@register
class GenerateWeightShifts(Property):
    name = "GenerateWeightShifts"
    category = Category.GENERATOR
    min_level = Level.ACTION
    combinable = False
    params = (Param("period_s", doc="seconds per shift from one side to the other"),
              Param("amplitude_m", doc="sideways centre-of-mass offset of each shift"),
              Param("seed", "int", default=0, optional=True,
                    doc="varies period and amplitude by up to 20 % (0: regular)"))
    doc = ("Adds idle weight shifts to the script: a track of actions moving the balance "
           "point from side to side over the whole performance (7.3.3, 9.3.4).")

    def generate(self, ctx: PlanContext, pattern: LabelPattern) -> None:
        from aer_robot.actions import ActionDesc, CycleDesc, DofEntryDesc, PoseDesc
        from aer_robot.properties.base import Channel, Origin

        period = float(self.values["period_s"])
        amp = float(self.values["amplitude_m"])
        loc = self.origin.loc
        if int(self.values.get("seed") or 0) < 0:
            raise InputError(loc, f"seed {self.values['seed']}", "a seed >= 0")
        if period <= 0.2:
            raise InputError(loc, f"period {period:g} s", "a period above 0.2 s")
        sig = "balance_y_m"
        if sig not in ctx.skeleton.signal_names:
            ctx.warn(f"{loc}: robot {ctx.skeleton.robot} has no {sig} signal: "
                     "GenerateWeightShifts adds nothing")
            return
        end_s = max((e.start_s + _nominal_span(e) for e in ctx.script.entries()), default=0.0)
        rng = np.random.default_rng(int(self.values.get("seed") or 0))
        vary = 0.2 if self.values.get("seed") else 0.0
        o = Origin(Channel.ACTION, f"generator:{self.name}", Level.DOF, 0, "{weight_shift}", loc)
        poses = []
        t = 0.0
        side = 1.0
        while t < end_s:
            p_s = period * (1 + vary * rng.uniform(-1, 1))
            a_m = amp * (1 + vary * rng.uniform(-1, 1)) * side
            props = (SetDOFValue(Combine.ABS, {"value": float(a_m)}, o),
                     SetDuration(Combine.ABS, {"value": 0.6 * p_s, "mode": "cascade"}, o),
                     SetHoldTime(Combine.ABS, {"value": 0.4 * p_s, "mode": "cascade"}, o))
            poses.append(PoseDesc((), (DofEntryDesc(sig, props, loc),), (), loc))
            t += p_s
            side = -side
        if not poses:
            return
        desc = ActionDesc("weight_shift", (), (CycleDesc(1, (), tuple(poses), loc),), loc)
        ctx.script.add_action(ScriptEntry(desc, 0.0, "weight_shift", "__generated__", loc,
                                          generated_by=self.name))


def _nominal_span(entry: ScriptEntry) -> float:
    total = 0.0
    for c in entry.action.cycles:
        for _ in range(c.repetitions):
            for p in c.poses:
                best = 0.0
                for d in p.dofs:
                    dur = next((float(q.values["value"]) for q in (*d.properties, *p.properties)
                                if isinstance(q, SetDuration) and q.combine is Combine.ABS), 1.0)
                    hold = next((float(q.values["value"]) for q in (*d.properties, *p.properties)
                                 if isinstance(q, SetHoldTime) and q.combine is Combine.ABS), 0.0)
                    best = max(best, dur + hold)
                total += best or 1.0
    return total
