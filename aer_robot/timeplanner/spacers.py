"""Spacers of the elastic timeline (thesis 8.1.4): what keeps the initial script's gaps."""

from __future__ import annotations

import math
from collections.abc import Sequence

from aer_robot.brep import SPACER_TRACK, TransitionElement
from aer_robot.errors import PlanError
from aer_robot.labels import Label
from aer_robot.timeplanner.model import EPS


def spacers_for_gaps(intervals: Sequence[tuple[float, float]]) -> list[TransitionElement]:
    """Spacers (8.1.4) covering every gap in the union of ``intervals``, from t = 0.

    The MPI passes the initial script's action spans, so the gaps the script wrote are kept
    by the elastic timeline. Spacers live on :data:`~aer_robot.brep.SPACER_TRACK` with
    ``action_id`` -1 and label ``{spacer}``; their base duration and ``base_start_s`` tag are
    set so time edits can scale them like any element.
    """
    spans = sorted((float(a), float(b)) for a, b in intervals)
    for a, b in spans:
        if not (math.isfinite(a) and math.isfinite(b)) or b < a:
            raise PlanError(f"spacers: interval [{a}, {b}] is not a finite, ordered span")
    out: list[TransitionElement] = []
    covered = 0.0
    for a, b in spans:
        if a > covered + EPS:
            gap = a - covered
            out.append(TransitionElement(
                track=SPACER_TRACK, label=Label("spacer"), action_id=-1, start_s=covered,
                duration_s=gap, hold_s=0.0, base_duration_s=gap, base_hold_s=0.0,
                tags={"base_start_s": covered},
            ))
        covered = max(covered, b)
    return out

