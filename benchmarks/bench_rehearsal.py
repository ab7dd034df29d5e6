"""Real-time factors of the rehearsal simulators (thesis 6.2.8, 7.5, 7.7).

The thesis's dynamic simulation ran at about a quarter of real time (four seconds of
computation per simulated second, 6.2.8); rehearsal here must be fast enough to run before
every performance. This benchmark plans the greeting scene once, then times:

- the dynamic rehearsal of the full aer_humanoid (39 antagonistic actuators, free base,
  floor contacts and sticky-ground welds, 2 ms step, 500 Hz control): floor 20x real time;
- the kinematic rehearsal (50 Hz frames, feet planted, self-collision detection):
  floor 1000x real time.

Each mode runs once to warm up (model compilation is cached per process) and then
``--repeat`` times; the median is reported. BLAS threads are pinned to one so the figure is
a one-core figure (MuJoCo itself steps on one thread). Exit status 1 when a floor is
missed, unless ``--no-check``.

    python benchmarks/bench_rehearsal.py [--repeat 5] [--no-check]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

from aer_robot.mpi import Planner  # noqa: E402
from aer_robot.scene import load_scene  # noqa: E402
from sim.simulate import rehearse  # noqa: E402
from sim.validate import validate  # noqa: E402

FLOORS = {"dynamic": 20.0, "kinematic": 1000.0}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per mode")
    parser.add_argument("--scene", default="greeting")
    parser.add_argument("--robot", default="aer_humanoid")
    parser.add_argument("--no-check", action="store_true", help="do not fail below the floors")
    args = parser.parse_args(argv)
    if hasattr(os, "sched_getaffinity"):
        print(f"cpus available to this process: {len(os.sched_getaffinity(0))}")
    t0 = time.perf_counter()
    plan = Planner().plan(load_scene(args.scene))
    print(f"planned {args.scene}: {plan.duration_s:.2f} s of motion in "
          f"{time.perf_counter() - t0:.3f} s")
    failed = False
    for mode in ("dynamic", "kinematic"):
        rehearse(plan, args.robot, mode)  # warm-up: compile and cache the model
        runs = [rehearse(plan, args.robot, mode) for _ in range(args.repeat)]
        walls = [r.wall_time_s for r in runs]
        wall = statistics.median(walls)
        rtf = runs[0].duration_s / wall
        report = validate(runs[0])
        ok = rtf >= FLOORS[mode]
        failed |= not ok
        steps = runs[0].t_s.size
        print(f"{mode:9s}: {runs[0].duration_s:.2f} s simulated, median wall {wall * 1e3:.1f} ms "
              f"(min {min(walls) * 1e3:.1f}, max {max(walls) * 1e3:.1f}) over {args.repeat} runs, "
              f"{steps} steps -> {rtf:.0f}x real time (floor {FLOORS[mode]:.0f}x) "
              f"{'ok' if ok else 'BELOW FLOOR'}; validated={report.validated}")
    # what `aer rehearse`/`aer demo` run by default: dynamic with the balance controller
    from sim.balance_control import balance_controllers

    runs = [rehearse(plan, args.robot, "dynamic",
                     controllers=balance_controllers(plan, args.robot)) for _ in range(3)]
    wall = statistics.median(r.wall_time_s for r in runs)
    print(f"dynamic + kinematic balance controller (50 Hz): {runs[0].duration_s / wall:.0f}x "
          "real time (the CLI's default; no floor)")
    return 1 if failed and not args.no_check else 0


if __name__ == "__main__":
    sys.exit(main())
