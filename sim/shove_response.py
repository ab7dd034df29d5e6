"""A scene's shoves in the rehearsal and the verdict: the push response (thesis 6.3.4, 7.5.1).

A shove (6.3.4) is a disturbance, not the plan. The dynamic rehearsal runs until every shove
has ended plus :data:`SHOVE_RECOVERY_S` (holding the plan's last pose), and the balance check
reads the frames of a shove's response window (its start to its end plus the recovery time)
as a push response: they do not fail it when the robot recovers within the window (no fall,
both feet down and the COM inside the support polygon at the window's end, each foot within
the foot_slip displacement of where it stood before the push). docs/rehearsal.md, "Shoves".
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray

BoolArray = NDArray[np.bool_]

#: recovery time after a shove's end (s): six time constants of the feedback balance's
#: COM loop (kp 4 /s: 0.25 s), and the 1.5 s a push response of the thesis's controller
#: takes to settle in the rehearsals of the shove scenes (docs/rehearsal.md, "Shoves")
SHOVE_RECOVERY_S: Final = 1.5


@dataclass(frozen=True)
class ShoveWindow:
    """One shove's response window: the push ``[start_s, stop_s]``, recovered by ``end_s``."""

    start_s: float
    stop_s: float
    end_s: float


def shove_windows(shoves: Sequence[Mapping[str, Any]] | None,
                  recovery_s: float = SHOVE_RECOVERY_S) -> list[ShoveWindow]:
    """The response windows of a plan's ``meta["shoves"]`` entries, by start time."""
    out = []
    for s in shoves or ():
        a = float(s["start_s"])
        z = a + float(s["duration_s"])
        out.append(ShoveWindow(a, z, z + recovery_s))
    return sorted(out, key=lambda w: w.start_s)


def rehearsal_end_s(plan_duration_s: float, shoves: Sequence[Mapping[str, Any]] | None,
                    recovery_s: float = SHOVE_RECOVERY_S) -> float:
    """How long a dynamic rehearsal runs: the plan, or every shove's end plus the recovery
    time when that is later (a push after the plan's end still happens)."""
    ends = [w.end_s for w in shove_windows(shoves, recovery_s)]
    return max([float(plan_duration_s), *ends])


@dataclass(frozen=True)
class PushResponse:
    """The balance check's reading of one response window."""

    window: ShoveWindow
    frames_outside: int
    worst_margin_m: float
    first_outside_s: float | None
    last_outside_s: float | None
    recovered: bool
    #: why the response is not a recovery ("" when it is)
    reason: str
    feet_moved_m: float

    def to_json(self) -> dict[str, Any]:
        return {"start_s": self.window.start_s, "stop_s": self.window.stop_s,
                "window_end_s": self.window.end_s, "frames_outside": self.frames_outside,
                "worst_margin_m": self.worst_margin_m, "first_outside_s": self.first_outside_s,
                "last_outside_s": self.last_outside_s, "recovered": self.recovered,
                "reason": self.reason, "feet_moved_m": self.feet_moved_m}

    def message(self) -> str:
        w = self.window
        head = f"push at {w.start_s:.2f}-{w.stop_s:.2f} s"
        if not self.frames_outside:
            return f"{head}: COM stayed inside"
        span = (f"outside by up to {-self.worst_margin_m * 1000:.1f} mm for "
                f"{self.frames_outside} frames ({self.first_outside_s:.2f}-"
                f"{self.last_outside_s:.2f} s)")
        if self.recovered:
            return (f"{head}: {span}, recovered by {w.end_s:.2f} s (both feet down, COM "
                    f"inside, feet moved at most {self.feet_moved_m * 1000:.1f} mm)")
        return f"{head}: {span}, not recovered: {self.reason}"


def push_responses(frame_t_s: FloatArray, margin_m: FloatArray, outside: BoolArray,
                   fell: BoolArray, foot_in_contact: BoolArray, foot_pos_m: FloatArray,
                   windows: Sequence[ShoveWindow], *, balance_margin_m: float,
                   slip_m: float) -> tuple[list[PushResponse], BoolArray]:
    """Read each window's frames; returns the responses and the mask of frames a recovered
    response excuses (frames outside the support polygon inside a recovered window)."""
    t = np.asarray(frame_t_s)
    excused = np.zeros(t.size, dtype=bool)
    out = []
    half = 0.5 * float(t[1] - t[0]) if t.size >= 2 else 0.0
    for w in windows:
        sel = (t >= w.start_s - 1e-9) & (t <= w.end_s + half)
        idx = np.flatnonzero(sel)
        bad = idx[np.asarray(outside)[idx]] if idx.size else idx
        worst = float(np.min(np.asarray(margin_m)[idx])) if idx.size else float("nan")
        moved = 0.0
        reason = ""
        if not idx.size or t[-1] < w.end_s - half:
            reason = (f"the rehearsal ends at {t[-1] if t.size else 0.0:.2f} s, before the "
                      f"window's end {w.end_s:.2f} s")
        else:
            last = int(idx[-1])
            before = max(int(idx[0]) - 1, 0)
            moved = float(np.max(np.linalg.norm(
                foot_pos_m[last, :, :2] - foot_pos_m[before, :, :2], axis=1)))
            if np.asarray(fell)[idx].any():
                reason = f"fell at {t[idx[np.asarray(fell)[idx]][0]]:.2f} s"
            elif not bool(np.all(foot_in_contact[last])):
                reason = f"a foot is still off the floor at {t[last]:.2f} s"
            elif not margin_m[last] >= balance_margin_m:
                reason = (f"the COM is {-margin_m[last] * 1000:.1f} mm outside the support "
                          f"polygon at {t[last]:.2f} s")
            elif moved > slip_m:
                reason = (f"a foot moved {moved * 1000:.1f} mm from where it stood before "
                          f"the push (more than the foot_slip check's {slip_m * 1000:g} mm)")
        ok = not reason
        if ok and bad.size:
            excused[bad] = True
        out.append(PushResponse(
            w, int(bad.size), worst, float(t[bad[0]]) if bad.size else None,
            float(t[bad[-1]]) if bad.size else None, ok, reason, moved))
    return out, excused


__all__ = ["SHOVE_RECOVERY_S", "PushResponse", "ShoveWindow", "push_responses",
           "rehearsal_end_s", "shove_windows"]
