"""The cost of one call of the 7.5.1 feedback balance controller (thesis 7.5.1, issue 13.4).

Rehearses the old man's greeting on the plain floor to 2.5 s, keeps the rehearsal state of
the first controller call after 2 s, then times ``FeedbackBalance.control_arrays`` on that
state ``--calls`` times per round (a fresh controller each round, CPU time of the process),
``--rounds`` rounds, and prints the median per call. Then the same for a call while rocking
(shove_loose, the left foot lifted at 1.70 s: the foot placement and rocking damping run;
the rehearsal's own controller, its foot references set). The figures exclude the simulation
around it (benchmarks/bench_rehearsal.py has the in-rehearsal figure).

    python benchmarks/bench_balance_call.py [--calls 5000] [--rounds 5]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import Any  # noqa: E402

from aer_robot.planning import plan_scene  # noqa: E402
from aer_robot.sim.balance_control import FeedbackBalance  # noqa: E402
from aer_robot.sim.simulate import rehearse  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=5000)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args(argv)
    robot = "aer_humanoid"
    for scene, after_s, end_s, what in (("greeting", 2.0, 2.5, "both feet down"),
                                        ("shove_loose", 1.70, 1.72, "rocking")):
        brep = plan_scene(scene, ["old_man"], [], robot)
        ctl = FeedbackBalance(brep, robot)
        inner = ctl.control_arrays
        kept: list[tuple[float, Any]] = []

        def keep(t_s: float, state: Any, inner: Any = inner, kept: Any = kept,
                 after_s: float = after_s) -> Any:
            if not kept and t_s > after_s:
                kept.append((t_s, state))
            return inner(t_s, state)

        ctl.control_arrays = keep  # type: ignore[method-assign]
        rehearse(brep, robot, "dynamic", ground="floor", controllers=[ctl], end_s=end_s)
        ctl.control_arrays = inner  # type: ignore[method-assign]
        t_s, state = kept[0]
        h_mm = state.data.site_xpos[ctl.foot_sites, 2] * 1000.0
        per_call_us: list[float] = []
        for _ in range(args.rounds):
            # rocking: the rehearsal's controller (its foot references), else a fresh one
            c = ctl if what == "rocking" else FeedbackBalance(brep, robot)
            t0 = time.process_time_ns()
            for k in range(args.calls):
                c.control_arrays(t_s + k * c.dt_s, state)
            per_call_us.append((time.process_time_ns() - t0) / args.calls / 1000.0)
        print(f"FeedbackBalance.control_arrays, {scene} ({what}; feet at "
              f"{h_mm[0]:.1f}, {h_mm[1]:.1f} mm): {statistics.median(per_call_us):.1f} us "
              f"per call (median of {args.rounds} rounds of {args.calls}: "
              + ", ".join(f"{v:.1f}" for v in per_call_us) + ")")
    return 0


if __name__ == "__main__":
    sys.exit(main())
