"""Real-time factors of the rehearsal simulators (thesis 6.2.8, 7.5, 7.7).

The thesis's dynamic simulation ran at about a quarter of real time (four seconds of
computation per simulated second, 6.2.8); rehearsal here must be fast enough to run before
every performance. This benchmark plans the greeting scene once, then times:

- the dynamic rehearsal of the full aer_humanoid (39 antagonistic actuators, free base,
  floor contacts and sticky-ground welds, 2 ms step, 500 Hz control): floor 20x real time;
- the kinematic rehearsal (50 Hz frames, feet planted, self-collision detection):
  floor 1000x real time.

Then, side by side (issue 16.2), bare MuJoCo against what ``aer rehearse``/``aer demo``
run by default (dynamic on the plain floor with the 7.5.1 feedback balance controller,
aer_robot.sim.balance_control.FeedbackBalance, its construction included): bare is one
``mj_step(m, d, n)`` call on the same rehearsal model for the same number of 2 ms steps
(settling included) from the rehearsal's first recorded state, its controls held at the
first control row (the robot stands). The two are interleaved, in alternating order,
``--pairs`` times, each timed by CPU time of the process (``time.process_time``) and wall
time; the figure is the median over pairs of bare/default (floor 0.7). The machine is
shared: CPU time is the figure that counts, wall time is printed beside it. Last, the
planning and sampling figures of benchmarks/bench_planning.py against their floors.

Each mode runs once to warm up (model compilation is cached per process) and then
``--repeat`` times; the median is reported. BLAS threads are pinned to one so the figure is
a one-core figure (MuJoCo itself steps on one thread). Exit status 1 when a floor is
missed, unless ``--no-check``.

    python benchmarks/bench_rehearsal.py [--repeat 5] [--pairs 7] [--no-check]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from aer_robot.arrays import FloatArray  # noqa: E402
from aer_robot.brep import BRep  # noqa: E402
from aer_robot.mpi import Planner  # noqa: E402
from aer_robot.scene import load_scene  # noqa: E402
from aer_robot.sim.balance_control import balance_controllers  # noqa: E402
from aer_robot.sim.rehearsal import Rehearsal  # noqa: E402
from aer_robot.sim.sim_model import build_sim_model  # noqa: E402
from aer_robot.sim.simulate import rehearse  # noqa: E402
from aer_robot.sim.validate import validate  # noqa: E402

FLOORS = {"dynamic": 20.0, "kinematic": 1000.0}
#: aer rehearse's default against bare mj_step on the same model (issue 16.2)
RATIO_FLOOR = 0.7


def _cli_default(plan: BRep, robot: str) -> Rehearsal:
    """What ``aer rehearse`` runs by default (before validation and the report)."""
    controllers = balance_controllers(plan, robot, "dynamic", "floor")
    return rehearse(plan, robot, "dynamic", ground="floor", controllers=controllers)


def side_by_side(plan: BRep, robot: str, pairs: int) -> tuple[float, float, list[str]]:
    """Median bare/default ratios (CPU, wall) over interleaved pairs, and report lines."""
    ref = _cli_default(plan, robot)  # warm-up, and the state bare MuJoCo starts from
    n_steps = ref.t_s.size + round(float(ref.meta["settle_s"]) * ref.control_rate_hz)
    n_sub = round(1.0 / (ref.control_rate_hz * ref.timestep_s))
    sim = build_sim_model(robot)
    m = sim.model
    m.opt.timestep = ref.timestep_s
    d = mujoco.MjData(m)
    k0 = ref.k_low[0] + ref.k_high[0]
    u0 = ref.torque_nm[0] + k0 * ref.q_rad[0] + ref.k_damping[0] * ref.qdot_rad_s[0]
    ctrl0 = np.concatenate([u0, -k0, -ref.k_damping[0]])

    def bare() -> None:
        mujoco.mj_resetData(m, d)
        d.qpos[:] = ref.frame_qpos[0]
        d.ctrl[:] = ctrl0
        mujoco.mj_step(m, d, n_steps * n_sub)

    def default() -> None:
        _cli_default(plan, robot)

    def timed(fn: Callable[[], None]) -> tuple[float, float]:
        c0, t0 = time.process_time(), time.perf_counter()
        fn()
        return time.process_time() - c0, time.perf_counter() - t0

    bare_t: list[tuple[float, float]] = []
    default_t: list[tuple[float, float]] = []
    for i in range(pairs):
        if i % 2:
            default_t.append(timed(default))
            bare_t.append(timed(bare))
        else:
            bare_t.append(timed(bare))
            default_t.append(timed(default))
    r_cpu = statistics.median(b[0] / a[0] for b, a in zip(bare_t, default_t, strict=True))
    r_wall = statistics.median(b[1] / a[1] for b, a in zip(bare_t, default_t, strict=True))
    dur = ref.duration_s

    def row(name: str, t: list[tuple[float, float]]) -> str:
        cpu = statistics.median(x[0] for x in t)
        wall = statistics.median(x[1] for x in t)
        return (f"  {name:22s} CPU median {cpu * 1e3:6.1f} ms ({dur / cpu:.0f}x real time), "
                f"wall {wall * 1e3:6.1f} ms")

    lines = [
        f"side by side, {pairs} interleaved pairs, {n_steps * n_sub} steps of "
        f"{ref.timestep_s * 1e3:.0f} ms ({dur:.2f} s + {ref.meta['settle_s']:.1f} s settling):",
        row("bare mj_step:", bare_t),
        row("aer rehearse default:", default_t),
        "  per-pair bare/default (CPU): "
        + " ".join(f"{b[0] / a[0]:.2f}" for b, a in zip(bare_t, default_t, strict=True)),
    ]
    lines += breakdown(plan, robot, statistics.median(b[0] for b in bare_t))
    lines += replay_floor(plan, robot, pairs)
    return r_cpu, r_wall, lines


def replay_floor(plan: BRep, robot: str, pairs: int) -> list[str]:
    """The floor of any rehearsal that changes its controls every step: the default's own
    controls (every step's ``d.ctrl``, captured from one run) replayed open loop from its
    first state, one ``mj_step`` per control step and nothing else, against bare MuJoCo's
    one ``mj_step(m, d, n)`` call, interleaved ``pairs`` times (CPU time)."""
    rows: list[FloatArray] = []
    start: dict[str, Any] = {}
    bare_step = mujoco.mj_step

    def capture(m: mujoco.MjModel, d: mujoco.MjData, nstep: int = 1) -> None:
        if not rows:
            start.update(m=m, qpos=d.qpos.copy(), qvel=d.qvel.copy())
        rows.append(d.ctrl.copy())
        bare_step(m, d, nstep)

    mujoco.mj_step = capture
    try:
        _cli_default(plan, robot)
    finally:
        mujoco.mj_step = bare_step
    m = start["m"]
    d = mujoco.MjData(m)

    def reset() -> None:
        mujoco.mj_resetData(m, d)
        d.qpos[:] = start["qpos"]
        d.qvel[:] = start["qvel"]

    def replay() -> None:
        reset()
        ctrl = d.ctrl
        for row in rows:
            ctrl[:] = row
            bare_step(m, d, 1)

    def bare() -> None:
        reset()
        d.ctrl[:] = rows[0]
        bare_step(m, d, len(rows))

    ratios, replay_cpu = [], []
    for i in range(pairs):
        t: dict[str, float] = {}
        for name, fn in ((("bare", bare), ("replay", replay)) if i % 2 == 0
                         else (("replay", replay), ("bare", bare))):
            c0 = time.process_time()
            fn()
            t[name] = time.process_time() - c0
        ratios.append(t["bare"] / t["replay"])
        replay_cpu.append(t["replay"])
    return [f"  the default's controls replayed open loop, one mj_step per control step (the "
            f"floor of a per-step rehearsal): CPU median {statistics.median(replay_cpu) * 1e3:.1f}"
            f" ms, bare/replay {statistics.median(ratios):.2f}"]


def breakdown(plan: BRep, robot: str, bare_cpu_s: float) -> list[str]:
    """Where the default's CPU time goes, from one more run with ``mujoco.mj_step`` and the
    balance controllers' calls timed (that run is not one of the pairs: timing adds a little
    to it), and the ratio bare MuJoCo would reach if nothing but these two were left."""
    controllers = balance_controllers(plan, robot, "dynamic", "floor")
    spent = {"step": 0.0, "control": 0.0}
    calls = {"step": 0, "control": 0}
    bare_step = mujoco.mj_step

    def step(m: mujoco.MjModel, d: mujoco.MjData, nstep: int = 1) -> None:
        c0 = time.process_time()
        bare_step(m, d, nstep)
        spent["step"] += time.process_time() - c0
        calls["step"] += nstep

    for c in controllers:
        inner = getattr(c, "control_arrays", None)
        if inner is None:
            continue

        def timed_call(*args: object, _inner: Callable[..., object] = inner) -> object:
            c0 = time.process_time()
            out = _inner(*args)
            spent["control"] += time.process_time() - c0
            calls["control"] += 1
            return out

        c.control_arrays = timed_call  # type: ignore[method-assign,union-attr]
    mujoco.mj_step = step
    try:
        c0 = time.process_time()
        rehearse(plan, robot, "dynamic", ground="floor", controllers=controllers)
        total = time.process_time() - c0
    finally:
        mujoco.mj_step = bare_step
    rest = total - spent["step"] - spent["control"]
    ceiling = bare_cpu_s / (spent["step"] + spent["control"])
    return [
        f"  one timed run of the default: {total * 1e3:.0f} ms CPU = mj_step "
        f"{spent['step'] * 1e3:.0f} ms ({calls['step']} steps) + balance controller "
        f"{spent['control'] * 1e3:.0f} ms ({calls['control']} calls, "
        f"{spent['control'] / max(calls['control'], 1) * 1e6:.0f} us each) + the rest "
        f"{rest * 1e3:.0f} ms (sampling the plan, gains, recording, contacts, checks)",
        f"  bare/default if only mj_step and the controller were left: {ceiling:.2f}",
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timed runs per mode")
    parser.add_argument("--scene", default="greeting")
    parser.add_argument("--robot", default="aer_humanoid")
    parser.add_argument("--pairs", type=int, default=7,
                        help="interleaved bare/default measurements")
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
    ratio_cpu, ratio_wall, lines = side_by_side(plan, args.robot, args.pairs)
    print("\n".join(lines))
    ok = ratio_cpu >= RATIO_FLOOR
    failed |= not ok
    print(f"aer rehearse's default at {ratio_cpu:.2f} of bare mj_step (CPU time; wall "
          f"{ratio_wall:.2f}), floor {RATIO_FLOOR:.2f}: {'ok' if ok else 'BELOW FLOOR'}")
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from bench_planning import measure

    fig = measure(args.repeat)
    print("\n".join(fig.lines()))
    failed |= not (fig.load_plan_ok and fig.sample_ok)
    return 1 if failed and not args.no_check else 0


if __name__ == "__main__":
    sys.exit(main())
