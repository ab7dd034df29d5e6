"""Does the servo path perform the motion that validated? (issue 13.1; thesis 6.2.2-6.2.7, 6.3)

For every demo scene of docs/demos.md under each character sketch (none, old_man,
energetic, dejected), on aer_humanoid: the servo-mode rehearsal (the registers the
streamer sends, through the firmware model on MuJoCo) against the dynamic rehearsal of the
same plan (:func:`aer_robot.hardware.rehearse_servo.agreement`). Printed per row: the per-joint RMS
difference of the simulated angles (median and worst joint), the median half-way point of
the large shoulder moves in each (as a fraction of the move) and their gap, the joints the
servos cannot follow (rate, torque, gain range), and the wall time.

Floors (exit status 1 when one is missed, unless ``--no-check``): median RMS < 0.03 rad,
worst joint < 0.1 rad, half-way gap < 0.05.

    python benchmarks/bench_servo_agreement.py [--scenes greeting_friend,wave]
        [--sketches none,dejected] [--no-check]

About 15 s per row on one core (the servo-mode rehearsal steps the firmware model at the
control rate in Python).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import re  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

from aer_robot.hardware.rehearse_servo import agreement, rehearse_servo  # noqa: E402
from aer_robot.mpi import Planner  # noqa: E402
from aer_robot.scene import load_scene  # noqa: E402

ROBOT = "aer_humanoid"
SKETCHES = ("none", "old_man", "energetic", "dejected")
MAX_MEDIAN_RMS_RAD = 0.03
MAX_WORST_RMS_RAD = 0.1
MAX_HALF_GAP = 0.05
DEMOS_MD = Path(__file__).resolve().parents[1] / "docs" / "demos.md"


def demo_scenes(path: Path = DEMOS_MD) -> list[str]:
    """The scenes of the demo table in docs/demos.md (its second column), in order."""
    scenes: list[str] = []
    for line in path.read_text().splitlines():
        cells = line.split("|")
        if len(cells) < 4 or not cells[1].strip().startswith("["):
            continue
        for name in re.findall(r"`([a-z0-9_]+)`", cells[2]):
            if name not in scenes:
                scenes.append(name)
    if not scenes:
        raise SystemExit(f"{path}: no demo table with scenes in its second column")
    return scenes


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", help="comma-separated scenes (default: docs/demos.md's)")
    parser.add_argument("--sketches", default=",".join(SKETCHES),
                        help="comma-separated sketches; 'none' for no sketch")
    parser.add_argument("--no-check", action="store_true", help="do not fail below the floors")
    args = parser.parse_args(argv)
    scenes = args.scenes.split(",") if args.scenes else demo_scenes()
    sketches = [s for s in args.sketches.split(",") if s]
    print(f"servo-mode vs dynamic rehearsal on {ROBOT}: {len(scenes)} scenes x "
          f"{len(sketches)} sketches; floors: median RMS < {MAX_MEDIAN_RMS_RAD} rad, worst "
          f"< {MAX_WORST_RMS_RAD} rad, half-way gap < {MAX_HALF_GAP}")
    head = (f"{'scene':20s} {'sketch':9s} {'median':>8s} {'worst':>7s} {'worst joint':18s} "
            f"{'half dyn':>8s} {'half srv':>8s} {'gap':>6s} {'wall s':>6s}  cannot follow")
    print(head)
    print("-" * len(head))
    failed: list[str] = []
    for scene in scenes:
        for sketch in sketches:
            t0 = time.perf_counter()
            brep = Planner().plan(load_scene(scene, sketches=[] if sketch == "none"
                                             else [sketch]))
            servo = rehearse_servo(brep, ROBOT)
            a = agreement(brep, servo)
            name, worst = a.worst
            follow = servo.cannot_follow()
            ok = (a.median_rms_rad < MAX_MEDIAN_RMS_RAD and worst < MAX_WORST_RMS_RAD
                  and a.half_gap < MAX_HALF_GAP)
            if not ok:
                failed.append(f"{scene}/{sketch}")
            half_d = f"{a.half_median_dynamic:8.3f}" if a.moves else f"{'-':>8s}"
            half_s = f"{a.half_median_servo:8.3f}" if a.moves else f"{'-':>8s}"
            kinds = sorted({f"{j} ({r.split(':')[0]})" for j, rs in follow.items() for r in rs})
            print(f"{scene:20s} {sketch:9s} {a.median_rms_rad:8.4f} {worst:7.4f} {name:18s} "
                  f"{half_d} {half_s} {a.half_gap:6.3f} {time.perf_counter() - t0:6.1f}  "
                  f"{', '.join(kinds) or '-'}{'' if ok else '  << FLOOR MISSED'}",
                  flush=True)
    if failed:
        print(f"floors missed: {', '.join(failed)}")
        return 0 if args.no_check else 1
    print("all rows within the floors")
    return 0


if __name__ == "__main__":
    sys.exit(main())
