"""``aer rehearse --mode servo``: the hardware layer's rehearsal mode (thesis 7.5, 7.7).

The plan's register values through the emulated servos' firmware on MuJoCo
(:func:`hardware.rehearse_servo.rehearse_servo`); sim's ``rehearse`` finds this through
the ``aer_robot.rehearsal_modes`` entry point ``servo`` (pyproject.toml).
"""

from __future__ import annotations

import argparse
import json

from aer_robot.brep import BRep
from aer_robot.cli.common import EXIT_CHECK, EXIT_OK


def rehearse_servo_mode(brep: BRep, args: argparse.Namespace) -> int:
    """``aer rehearse --mode servo``: rehearse, keep the verdict, print the report."""
    from hardware.rehearse_servo import rehearse_servo
    from sim.validation_store import record_verdict

    result = rehearse_servo(brep, brep.meta.get("robot_config") or brep.skeleton.robot)
    report = result.report()
    record_verdict(brep.plan_hash(), report["robot_hash"], report)
    if args.json:
        print(json.dumps(report, indent=1, sort_keys=True, default=str))
    else:
        print(f"servo-mode rehearsal of plan {brep.plan_hash()[:12]}: "
              f"{'VALIDATED' if report.get('validated') else 'NOT VALIDATED'}")
        for k, v in sorted(report.items()):
            if k not in ("checks", "validated"):
                print(f"  {k}: {v}")
    return EXIT_OK if report.get("validated") else EXIT_CHECK
