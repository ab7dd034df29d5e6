"""The servo filter's work in ``aer plan`` (issue 16.3; thesis 6.2.2, 7.4.3): on the 60 s
benchmark scene of bench_planning.py, per pass of
:func:`~aer_robot.sim.shape.servo_plan.limit_to_servos` the 2 ms steps predicted again (a
pass re-predicts from the first step whose inputs changed), the mj_inverse calls and the
filter's CPU time. Prints figures; checks nothing.

    python benchmarks/bench_servo_filter.py
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))

import bench_planning
import mujoco

from aer_robot.sim.shape import plan_filter, servo_plan


def main() -> int:
    rows: list[int] = []
    calls = [0]
    inner = servo_plan._pose_loads

    def counted(m: Any, q: Any, qpos_adr: Any, dof_adr: Any, cache: Any) -> Any:
        rows.append(int(q.shape[0]))
        return inner(m, q, qpos_adr, dof_adr, cache)

    class _Counting:
        """The mujoco module as servo_plan sees it, counting its mj_inverse calls."""

        def __getattr__(self, name: str) -> Any:
            return getattr(mujoco, name)

        def mj_inverse(self, m: Any, d: Any) -> None:
            calls[0] += 1
            mujoco.mj_inverse(m, d)

    setattr(servo_plan, "_pose_loads", counted)  # noqa: B010 (a module's name, replaced)
    setattr(servo_plan, "mujoco", _Counting())  # noqa: B010
    spent = [0.0]
    limit = getattr(plan_filter, "limit_to_servos")  # noqa: B009

    def timed(*args: Any, **kwargs: Any) -> Any:
        c0 = time.process_time()
        try:
            return limit(*args, **kwargs)
        finally:
            spent[0] += time.process_time() - c0

    setattr(plan_filter, "limit_to_servos", timed)  # noqa: B010
    from aer_robot.mpi import Planner
    from aer_robot.planning import body_shape_solver
    from aer_robot.robot_config import load_robot_config
    from aer_robot.scene import load_scene

    with tempfile.TemporaryDirectory() as d:
        inputs = load_scene(bench_planning.write_scene(Path(d)))
        solver = body_shape_solver(load_robot_config(inputs.skeleton.robot),
                                   script=inputs.script)
        brep = Planner(solver=solver).plan(inputs)
    print(f"servo filter on the benchmark scene ({brep.duration_s:.1f} s after stretches): "
          f"{len(rows)} passes, steps predicted per pass {rows}, mj_inverse calls "
          f"{calls[0]}, CPU {spent[0] * 1000:.0f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main())
