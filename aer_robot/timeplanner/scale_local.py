"""ScaleLocal (thesis Table 8.2, 8.2.1): each action locally scaled about its origin, then
moved to satisfy its action-to-action synchronisation link, recursing on the link targets."""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from aer_robot.brep import Provenance, TransitionElement
from aer_robot.timeplanner.model import CHANNEL, PROPERTY, TINY, SyncLink
from aer_robot.timeplanner.state import TimelineState


def _base_span(e: TransitionElement) -> float:
    d = e.duration_s if e.base_duration_s is None else e.base_duration_s
    h = e.hold_s if e.base_hold_s is None else e.base_hold_s
    return d + h


def _ratio(e: TransitionElement) -> float:
    """How much timing edits scaled the element: span / base span (1 for a zero base)."""
    b = _base_span(e)
    return e.span_s / b if b > TINY else 1.0


def _timing(e: TransitionElement) -> tuple[float, float, float, float]:
    """(base start, base end, span scale, transition scale) of an element in one go (the
    ScaleLocal hot path); the transition scale is -1 when the base duration is 0."""
    v = e.tags.get("base_start_s")
    bs = float(v) if (v.__class__ is float or v.__class__ is int) and math.isfinite(v) \
        else e.start_s
    d, h = e.duration_s, e.hold_s
    bd = d if e.base_duration_s is None else e.base_duration_s
    bh = h if e.base_hold_s is None else e.base_hold_s
    b = bd + bh
    return (bs, bs + b, (d + h) / b if b > TINY else 1.0, d / bd if bd > TINY else -1.0)


def _interp(xs: Sequence[float], ys: Sequence[float], x: float) -> float:
    """The piecewise-linear function through (xs, ys) at x (xs strictly increasing)."""
    i = bisect.bisect_right(xs, x)
    if i == 0:
        return ys[0] + (x - xs[0])
    if i >= len(xs):
        return ys[-1] + (x - xs[-1])
    x0, x1, y0, y1 = xs[i - 1], xs[i], ys[i - 1], ys[i]
    return y0 + (x - x0) * (y1 - y0) / (x1 - x0)


def _mean(v: Sequence[float]) -> float:
    return sum(v) / len(v) if v else 1.0



@dataclass
class _Pose:
    b0: float
    b1: float
    elements: list[TransitionElement] = field(default_factory=list)
    ratios: list[float] = field(default_factory=list)  # span scales
    transition: list[float] = field(default_factory=list)  # duration scales



class ScaleLocal(TimelineState):
    """ScaleLocal of Table 8.2 (:meth:`scale_local_all` runs it for every action)."""

    def scale_local_all(self, links: Sequence[SyncLink]) -> None:
        targets_of = self.link_graph(links)
        for root in self.order:
            if root in self.base_of:
                continue  # reached through its link
            stack: list[tuple[int, SyncLink | None]] = [(root, None)]
            while stack:
                aid, via = stack.pop()
                self.scale_action(aid)
                if via is not None:
                    self.apply_link(via)
                stack.extend((ln.target, ln) for ln in reversed(targets_of.get(aid, [])))

    def scale_action(self, aid: int) -> None:
        els = self.elements(aid)
        if not els:
            return
        rows = [_timing(e) for e in els]
        if all(abs(r - 1.0) <= TINY and (a < 0 or abs(a - 1.0) <= TINY)
               for _, _, r, a in rows):
            return  # unscaled: the local scale is the identity
        poses: dict[tuple[int, int, int], _Pose] = {}
        for e, (bs, be, r, a) in zip(els, rows, strict=True):
            lb = e.label
            key = (lb.cycle, lb.rep, lb.pose)
            p = poses.get(key)
            if p is None:
                p = poses[key] = _Pose(bs, be)
            else:
                if bs < p.b0:
                    p.b0 = bs
                if be > p.b1:
                    p.b1 = be
            p.elements.append(e)
            p.ratios.append(r)
            if a >= 0:
                p.transition.append(a)
        origin_b = min(p.b0 for p in poses.values())
        origin = min(e.start_s for e in els)
        common = origin - origin_b  # a whole-action shift (zero under the MPI contract)
        xs, ys, slope = [origin_b], [origin_b], 1.0
        moved = 0
        scales: list[float] = []
        for (cycle, rep, pose), p in sorted(poses.items(), key=lambda kv: (kv[1].b0, kv[1].b1,
                                                                             kv[0])):
            s_k = _mean(p.ratios)
            a_k = _mean(p.transition) if p.transition else s_k
            scales.append(s_k)
            if p.b0 > xs[-1]:  # a gap between base poses: the previous pose's scale
                ys.append(ys[-1] + (p.b0 - xs[-1]) * slope)
                xs.append(p.b0)
            w0 = _interp(xs, ys, p.b0)
            slope = s_k
            if p.b1 > xs[-1]:
                ys.append(ys[-1] + (p.b1 - xs[-1]) * s_k)
                xs.append(p.b1)
            why = ""
            for e in p.elements:
                if e.tags.get("local_scale", True) is False:
                    continue
                new = common + w0 + (e.start_s - common - p.b0) * a_k
                if abs(new - e.start_s) > TINY:
                    if not why:
                        lag = "" if a_k == s_k else f", lags x{a_k:.3f}"
                        why = (f" s: local scale x{s_k:.3f}{lag} of pose (cycle {cycle}, "
                               f"rep {rep}, pose {pose}) about the action origin {origin:.3f} s")
                    e.note("start_s", Provenance(PROPERTY, CHANNEL, "ScaleLocal",
                                                 f"{new - e.start_s:+.3f}{why}"))
                    e.start_s = new
                    moved += 1
        if moved:
            self.steps.append(
                f"ScaleLocal {self.aname(aid)}: {len(poses)} pose occurrence(s), scale "
                f"x{min(scales):.3f}..x{max(scales):.3f} about {origin:.3f} s, "
                f"moved {moved} start(s)"
            )

    def apply_link(self, ln: SyncLink) -> None:
        base, tgt = self.elements(ln.base), self.elements(ln.target)
        if not base or not tgt:
            empty = ln.base if not base else ln.target
            self.warn(f"ScaleLocal: {ln.kind} link {self.aname(ln.base)} -> "
                      f"{self.aname(ln.target)} skipped: {self.aname(empty)} has no elements "
                      f"on robot {self.brep.skeleton.robot}")
            return
        if ln.kind == "start":
            desired = self.first_start(ln.base) + ln.offset_s
            current = self.first_start(ln.target)
            what = "starts"
        elif ln.kind == "end":
            desired = self.last_end(ln.base) + ln.offset_s
            current = self.last_end(ln.target)
            what = "ends"
        else:
            scale = _mean([_ratio(e) for e in base])
            original = self.first_start0[ln.target] - self.first_start0[ln.base]
            desired = self.first_start(ln.base) + original * scale + ln.offset_s
            current = self.first_start(ln.target)
            what = f"keeps its offset {original:.3f} s x{scale:.3f} from the start of"
        delta = desired - current
        text = (f"{ln.kind} link: {self.aname(ln.target)} {what} {self.aname(ln.base)} "
                f"{ln.offset_s:+.3f} s")
        if abs(delta) > TINY:
            for e in tgt:
                e.start_s += delta
                self.note(e, "start_s", "ScaleLocal", f"{delta:+.3f} s: {text}")
        self.steps.append(f"ScaleLocal {text}: moved {delta:+.3f} s")
