"""aer robot import speed (issue 12): importing a 25-joint URDF (the Poppy Humanoid in
tests/data/robots, its meshes missing so every link gets a fitted box) and loading the
written config (the load-time MjSpec edits). Prints wall and CPU time per import and per
load, median over the repeats, against the floor (an import under 5 s).

    python benchmarks/bench_import.py [--repeat N]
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
    return 0 if med < FLOOR_S else 1


if __name__ == "__main__":
    raise SystemExit(main())
