"""aer robot import speed (issue 12): importing a 25-joint URDF (the Poppy Humanoid in
tests/data/robots, its meshes missing so every link gets a fitted box) and loading the
written config (the load-time MjSpec edits). Prints wall and CPU time per import and per
load, median over the repeats, against the floor (an import under 5 s). With --demos, the
8 demo scenes x the four imported robots of tests/test_robot_import_demos.py: verdict,
the failing checks and the time of each dynamic rehearsal (the table of docs/robots.md).

    python benchmarks/bench_import.py [--repeat N] [--demos]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

FLOOR_S = 5.0
MODEL = Path(__file__).resolve().parents[1] / "tests" / "data" / "robots" / "poppy_humanoid" \
    / "Poppy_Humanoid.URDF"


def main() -> int:
    from aer_robot.sim.models import load_robot_model
    from aer_robot.sim.robot_import.importer import import_robot

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--demos", action="store_true",
                    help="also print the demo scene x imported robot table")
    args = ap.parse_args()
    imports, loads, cpu = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat):
            w0, c0 = time.perf_counter(), time.process_time()
            result = import_robot(MODEL, Path(tmp) / str(i), name="poppy",
                                  servo_model_name="MX-28", protocol=1)
            imports.append(time.perf_counter() - w0)
            cpu.append(time.process_time() - c0)
            w1 = time.perf_counter()
            rm = load_robot_model(result.config)
            loads.append(time.perf_counter() - w1)
    n = rm.n_joints
    med = statistics.median(imports)
    print(f"import of a {n}-joint URDF: median {med:.3f} s wall "
          f"({statistics.median(cpu):.3f} s CPU), worst {max(imports):.3f} s; "
          f"load of the written config: median {statistics.median(loads) * 1000:.0f} ms")
    print(f"floor: an import under {FLOOR_S:g} s: {'met' if med < FLOOR_S else 'NOT met'}")
    if args.demos:
        demos()
    return 0 if med < FLOOR_S else 1


def demos() -> None:
    """Print robot x scene: VALID / FAIL / n/a, the failing checks, wall and CPU seconds."""
    import sys

    sys.path.insert(0, str(MODEL.parents[3]))   # tests/: the robots and the rehearsal
    from test_robot_import_demos import ROBOTS, SCENES, rehearse_scene

    with tempfile.TemporaryDirectory() as tmp:
        for name, make in ROBOTS.items():
            config = make(Path(tmp) / name)
            n_ok = 0
            for scene in SCENES:
                w0, c0 = time.perf_counter(), time.process_time()
                ok, why, report = rehearse_scene(scene, config)
                wall, cpu = time.perf_counter() - w0, time.process_time() - c0
                n_ok += ok
                verdict = "VALID" if ok else ("FAIL" if report is not None else "n/a")
                print(f"{name:9s} {scene:15s} {verdict:5s} {wall:5.1f} s wall {cpu:5.1f} s CPU"
                      f"  {why or '-'}")
            print(f"{name}: {n_ok} of {len(SCENES)} validate")


if __name__ == "__main__":
    raise SystemExit(main())
