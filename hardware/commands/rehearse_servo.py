"""``aer rehearse --mode servo``: the hardware layer's rehearsal mode (thesis 7.5, 7.7).

The plan's register values through the emulated servos' firmware on MuJoCo
(:func:`aer_robot.hardware.rehearse_servo.rehearse_servo`); sim's ``rehearse`` finds this through
the ``aer_robot.rehearsal_modes`` entry point ``servo`` (pyproject.toml).
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from aer_robot.brep import BRep
from aer_robot.cli.common import EXIT_CHECK, EXIT_OK


def rehearse_servo_mode(brep: BRep, args: argparse.Namespace) -> int:
    """``aer rehearse --mode servo``: rehearse, keep the verdict, print the report."""
    from aer_robot.hardware.rehearse_servo import rehearse_servo
    from aer_robot.sim.validation_store import record_verdict

    result = rehearse_servo(brep, brep.meta.get("robot_config") or brep.skeleton.robot)
    report = result.report()
    record_verdict(brep.plan_hash(), report["robot_hash"], report)
    if args.json:
        print(json.dumps(report, indent=1, sort_keys=True, default=str))
    else:
        print(servo_summary(report), end="")
    return EXIT_OK if report.get("validated") else EXIT_CHECK


def _worst(values: dict[str, float]) -> str:
    finite = {k: v for k, v in values.items() if v == v}
    if not finite:
        return "no joint"
    k = max(finite, key=lambda n: finite[n])
    return f"worst {k} {finite[k]:.3f} rad"


def servo_summary(report: dict[str, Any], *, top: int = 5) -> str:
    """The servo-mode report as the other modes print theirs (``aer_robot.sim.validate``'s summary):
    the verdict, then one ``[ok  ]``/``[warn]``/``[FAIL]`` line per check, then warnings."""
    problems: list[str] = list(report.get("problems", []))
    limit = float(report.get("max_rms_rad", 0.1))
    ref = report.get("reference", "dynamic")
    lines = [f"rehearsal of plan {str(report.get('plan_hash', ''))[:12]} on "
             f"{report.get('robot')} (servo: the servos' firmware on MuJoCo, against the "
             f"{ref} response): {'VALIDATED' if report.get('validated') else 'NOT VALIDATED'}",
             f"  {float(report.get('wall_time_s', 0.0)):.3f} s wall time"]

    def check(name: str, bad: list[str], ok_text: str, *, fail: bool = True) -> None:
        mark = "ok  " if not bad else ("FAIL" if fail else "warn")
        text = ok_text if not bad else "; ".join(bad[:top]) + (
            f"; and {len(bad) - top} more" if len(bad) > top else "")
        lines.append(f"  [{mark}] {name}: {text}")

    check("hardware errors", [p for p in problems if "hardware error" in p],
          "no servo reported a hardware error")
    check("response", [p for p in problems if "strays from" in p],
          f"every joint follows the {ref} response within {limit:g} rad RMS "
          f"({_worst(report.get('response_rms_rad', {}))})")
    check("saturation", [p for p in problems if "saturated" in p],
          "no joint's torque saturated for long")
    rms: dict[str, float] = report.get("tracking_rms_rad", {})
    lagging = [f"{k} {v:.3f} rad" for k, v in sorted(rms.items(), key=lambda kv: -kv[1])
               if v > limit]
    check("tracking", [f"{len(lagging)} joints lag the planned angles by more than {limit:g} "
                       f"rad RMS, by the plan's design ({', '.join(lagging[:top])})"]
          if lagging else [],
          f"within {limit:g} rad RMS of the planned angles ({_worst(rms)})", fail=False)
    clamps: dict[str, str] = report.get("clamps", {})
    check("clamps", [f"{k}: {v}" for k, v in sorted(clamps.items())],
          "no register was clamped", fail=False)
    follow: dict[str, list[str]] = report.get("cannot_follow", {})
    check("servos can follow", [f"{k}: {'; '.join(v)}" for k, v in sorted(follow.items())],
          "every servo can do what the gain path asks", fail=False)
    lines.append(f"  [ok  ] temperature: at most {float(report.get('max_temperature_c', 0)):.1f}"
                 " degC")
    other = [p for p in problems if not any(
        w in p for w in ("hardware error", "strays from", "saturated"))]
    lines += [f"  [FAIL] {p}" for p in other]
    warnings = [w for w in report.get("warnings", [])
                if "tracking RMS" not in w and "cannot follow the rehearsed" not in w]
    if warnings:
        lines.append("  warnings:")
        lines += [f"    - {w}" for w in warnings[:20]]
        if len(warnings) > 20:
            lines.append(f"    ... and {len(warnings) - 20} more")
    return "\n".join(lines) + "\n"
