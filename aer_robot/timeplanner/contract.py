"""ContractTimeline (thesis 8.1.4, 8.2.2): close every stretch of time that no element and
no spacer covers."""

from __future__ import annotations

import numpy as np

from aer_robot.brep import Provenance
from aer_robot.timeplanner.model import CHANNEL, EPS, PROPERTY
from aer_robot.timeplanner.state import TimelineState


class ContractTimeline(TimelineState):
    """ContractTimeline of 8.1.4 (:meth:`contract`)."""

    def contract(self) -> None:
        """Close every stretch of time from t = 0 that no element and no spacer covers."""
        els = list(self.brep.all_elements(include_spacers=True))
        if not els:
            return
        start = np.array([e.start_s for e in els])
        end = start + np.array([e.duration_s + e.hold_s for e in els])
        order = np.argsort(start, kind="stable")
        s, e_ = start[order], end[order]
        covered = np.maximum.accumulate(np.concatenate(([0.0], e_[:-1])))
        covered = np.maximum(covered, 0.0)
        gap = s - covered
        gap_at = np.nonzero(gap > EPS)[0]
        if gap_at.size == 0:
            return
        removed = np.zeros(len(els))
        removed[gap_at] = gap[gap_at]
        removed = np.cumsum(removed)
        source = Provenance(PROPERTY, CHANNEL, "ContractTimeline", "")
        gaps: set[int] = set(gap_at.tolist())
        n_gaps = 0
        first = int(gap_at[0])
        new_start: list[float] = (s - removed).tolist()
        idx: list[int] = order.tolist()
        for k in range(first, len(els)):
            el = els[idx[k]]
            if k in gaps:
                g0, g1 = float(covered[k]), float(s[k])
                n_gaps += 1
                last = f"[{g0:.3f}, {g1:.3f}]"
                self.steps.append(f"ContractTimeline: closed the uncovered gap {last} s "
                                  f"({g1 - g0:.3f} s) before {el.label} of "
                                  f"{self.aname(el.action_id)}")
                source = Provenance(PROPERTY, CHANNEL, "ContractTimeline",
                                    f"{-float(removed[k]):+.3f} s: closed {n_gaps} gap(s) "
                                    f"before, last {last}")
            el.start_s = new_start[k]
            el.note("start_s", source)
        self.contraction_s += float(removed[-1])
