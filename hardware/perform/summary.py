"""What a performance did (thesis 7.5 on a bus): its result and a short summary."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.hardware.perform.watch import Finding


@dataclass
class PerformResult:
    cycles: int
    plan_cycles: int
    missed_deadlines: int
    stopped: str | None
    findings: list[Finding]
    late_s: FloatArray
    cpu_s: FloatArray
    changes: list[str]

    @property
    def ok(self) -> bool:
        return self.stopped is None



def summarize(result: PerformResult, rate_hz: float) -> dict[str, Any]:
    late = result.late_s
    return {"cycles": result.cycles, "plan_cycles": result.plan_cycles,
            "missed_deadlines": result.missed_deadlines, "stopped": result.stopped,
            "rate_hz": rate_hz,
            "late_ms_p99": float(np.percentile(late, 99) * 1e3) if late.size else 0.0,
            "cpu_ms_mean": float(np.mean(result.cpu_s) * 1e3) if result.cpu_s.size else 0.0,
            "findings": sorted({f.kind for f in result.findings})}


__all__ = ["PerformResult", "summarize"]
