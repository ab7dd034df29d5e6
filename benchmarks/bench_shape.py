"""Body shape solver speed (thesis 5.4.4: "the optimization procedure generally converges in
a small number of iterations, rarely taking more than five").

Solves a mix of poses on aer_humanoid, on one core: Fig 5.6's keen-reach grid at i = 0.7,
the four reach postures of Fig 5.13, strong recoils at four intensities, Alberts' posture
range and the sketches' default postures. Prints CPU time per pose (median, 90th
percentile, worst) against the floor (median under 20 ms a pose), the direction-set
iteration counts (floor: typically under 10) and objective evaluations.

    python benchmarks/bench_shape.py [--repeat N] [--robot aer_humanoid]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections import Counter

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core: no threaded BLAS in the way


def main() -> int:
    from aer_robot.posture import load_posture
    from aer_robot.properties.shape import posture_values
    from aer_robot.scene import configs_dir
    from aer_robot.sim.shape.figures import grid_targets
    from aer_robot.sim.shape.solver import BodyShapeSolver, ShapeSpec

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--robot", default="aer_humanoid")
    args = ap.parse_args()

    t0 = time.process_time()
    solver = BodyShapeSolver(args.robot, cache_size=0)  # every pose solved, no reuse
    setup_s = time.process_time() - t0

    jobs: list[tuple[str, ShapeSpec | tuple[str, float, np.ndarray | None]]] = []
    for title, p in grid_targets(solver):
        jobs.append((f"keen grid {title}", ("keen_reach", 0.7, p)))
    tgt = np.array([0.22, -0.12, 0.42])
    for name, i in (("reach", 0.7), ("beauty_line", 0.8), ("keen_reach", 0.7),
                    ("wary_reach", 0.8)):
        jobs.append((f"reach posture {name}", (name, i, tgt)))
    obj = np.array([0.28, 0.12, 0.45])
    for i in (0.25, 0.5, 0.75, 1.0):
        jobs.append((f"strong recoil {i}", ("strong_recoil", i, obj)))
    for i in (-1.0, -0.5, 0.5, 1.0):
        jobs.append((f"alberts {i}", ("alberts", i, None)))
    for f in ("oldMan.shp", "energetic.shp", "dejected.shp"):
        vals = dict(posture_values(dict(load_posture(configs_dir() / "postures" / f).values)))
        jobs.append((f"sketch {f}", ShapeSpec(default=vals)))

    times: dict[str, list[float]] = {}
    iters: dict[str, int] = {}
    evals: dict[str, int] = {}
    for _ in range(args.repeat):
        for label, job in jobs:
            c0 = time.process_time()
            if isinstance(job, ShapeSpec):
                sol = solver.solve(ShapeSpec(values=dict(job.values), default=dict(job.default)))
            else:
                sol = solver.solve_shape_set(job[0], job[1], job[2])
            times.setdefault(label, []).append(time.process_time() - c0)
            iters[label], evals[label] = sol.iterations, sol.evaluations
    best = {k: min(v) for k, v in times.items()}
    print(f"body shape solver on {args.robot}: {len(jobs)} poses x {args.repeat} "
          f"(best of the repeats, CPU time), solver set-up {setup_s * 1e3:.0f} ms")
    print(f"{'pose':<34} {'ms':>7} {'iters':>6} {'evals':>6}")
    for label, _ in jobs:
        print(f"{label:<34} {best[label] * 1e3:7.2f} {iters[label]:6d} {evals[label]:6d}")
    all_ms = sorted(v * 1e3 for v in best.values())
    med = statistics.median(all_ms)
    p90 = all_ms[int(0.9 * (len(all_ms) - 1))]
    opt = [iters[k] for k in iters if iters[k] > 0]
    print()
    print(f"per pose: median {med:.2f} ms (floor 20 ms: {med / 20:.2f} of it), "
          f"90th percentile {p90:.2f} ms, worst {all_ms[-1]:.2f} ms")
    if opt:
        hist = Counter(opt)
        print(f"direction-set iterations over the {len(opt)} optimised poses: median "
              f"{statistics.median(opt):g}, max {max(opt)}, under 10 for "
              f"{sum(1 for n in opt if n < 10)}/{len(opt)}; histogram "
              + ", ".join(f"{k}: {hist[k]}" for k in sorted(hist)))
        ev = [evals[k] for k in evals if evals[k] > 0]
        print(f"objective evaluations: median {statistics.median(ev):g}, max {max(ev)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
