"""Do the shipped sketches validate on the demo scenes? (issue 13.4; thesis 9.2-9.3, 7.5)

For every demo scene of docs/demos.md (and the README's greeting) under each shipped sketch
(old_man, energetic, dejected), on aer_humanoid and aer_small20: ``aer plan`` (the body
shape solver plugged in, its plan filter included) then the rehearsal ``aer perform``
accepts (dynamic, plain floor, the 7.5.1 balance), as ``aer rehearse`` runs it. Printed per
row: the plan's duration and moves the servo filter slowed, the verdict, the failing checks
(or the worst passing figures: peak torque / stall, peak speed / no-load, the COM margin),
and the wall time; ``--markdown`` prints the table for docs/demos.md.

    python benchmarks/bench_characters.py [--scenes greeting,wave] [--robots aer_small20]
        [--sketches old_man,none] [--markdown]   (none: the scene without a sketch)

About 5-20 s per row on one core. Exit status 1 when a row does not validate.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_servo_agreement import demo_scenes  # noqa: E402

from aer_robot.errors import AerError  # noqa: E402
from aer_robot.planning import plan_scene  # noqa: E402
from aer_robot.sim.balance_control import balance_controllers  # noqa: E402
from aer_robot.sim.simulate import rehearse  # noqa: E402
from aer_robot.sim.validate import ValidationReport, validate  # noqa: E402

ROBOTS = ("aer_humanoid", "aer_small20")
SKETCHES = ("old_man", "energetic", "dejected")


def worst(rep: ValidationReport) -> str:
    """The failing error checks' headlines, or the passing figures closest to a limit."""
    bad = [c for c in rep.checks if c.severity == "error" and not c.ok]
    if bad:
        return "; ".join(f"{c.name}: {c.message}" for c in bad)
    parts: list[str] = []
    sat = rep.check("torque_saturation").figures
    if sat:
        parts.append(f"torque {100 * sat['peak_to_stall']:.0f} % ({sat['worst_dof']})")
    spd = rep.check("joint_speed").figures
    if spd:
        parts.append(f"speed {100 * spd['max_fraction']:.0f} % ({spd['worst_dof']})")
    bal = rep.check("balance").figures
    margin = bal.get("min_margin_m")
    if isinstance(margin, float):
        parts.append(f"COM margin {1000 * margin:.0f} mm")
    return ", ".join(parts)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", help="comma-separated scenes (default: docs/demos.md's "
                                         "and greeting)")
    parser.add_argument("--robots", default=",".join(ROBOTS))
    parser.add_argument("--sketches", default=",".join(SKETCHES))
    parser.add_argument("--markdown", action="store_true", help="a markdown table")
    args = parser.parse_args(argv)
    scenes = args.scenes.split(",") if args.scenes else ["greeting", *demo_scenes()]
    failed: list[str] = []
    if args.markdown:
        print("| scene | sketch | robot | plan | verdict | failing / worst checks |")
        print("|---|---|---|---|---|---|")
    for robot in args.robots.split(","):
        for scene in scenes:
            for sketch in args.sketches.split(","):
                t0 = time.perf_counter()
                try:
                    b = plan_scene(scene, [] if sketch == "none" else [sketch], [], robot)
                except AerError as exc:  # a sketch the scene cannot be planned with
                    failed.append(f"{scene}/{sketch}/{robot}")
                    msg = str(exc).splitlines()[0]
                    print(f"| {scene} | {sketch} | {robot} | - | **does not plan** | {msg} |"
                          if args.markdown else
                          f"{scene:20s} {sketch:9s} {robot:13s} does not plan: {msg}",
                          flush=True)
                    continue
                slowed = sum("slowed" in w for w in b.warnings)
                ctl = balance_controllers(b, robot, "dynamic", "floor")
                rep = validate(rehearse(b, robot, "dynamic", ground="floor", controllers=ctl))
                verdict = "validated" if rep.validated else "**not validated**"
                if not rep.validated:
                    failed.append(f"{scene}/{sketch}/{robot}")
                plan = f"{b.duration_s:.2f} s" + (f", {slowed} slowed" if slowed else "")
                if args.markdown:
                    print(f"| {scene} | {sketch} | {robot} | {plan} | {verdict} | "
                          f"{worst(rep)} |", flush=True)
                else:
                    print(f"{scene:20s} {sketch:9s} {robot:13s} {plan:18s} "
                          f"{verdict:18s} {time.perf_counter() - t0:6.1f} s  {worst(rep)}",
                          flush=True)
    if failed:
        print(f"not validated: {', '.join(failed)}")
        return 1
    print("every row validates")
    return 0


if __name__ == "__main__":
    sys.exit(main())
