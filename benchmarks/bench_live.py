"""Live latency (issue 8): input message -> first changed servo command, and planning time
per triggered action. Floor: latency under two control cycles plus 20 ms.

Three runs. (1) The greeting's gestures (no shape data) in a lockstep session. (2), (3) The
shape-set actions of configs/actions/showcase_reach.act with the body shape solver plugged
in (as `aer live` does), paced in real time, a new intensity 0.3 s and 0.1 s before every
trigger: each trigger needs its shape-set pose at an intensity never seen before, which the
planner's solve-ahead process solves meanwhile (``solved_ahead`` poses); a pose it has not
solved yet the trigger solves itself (``trigger_solves``), it never waits for the process.
``shape_plan_ms_*`` is the planning time per action with shapes, ``step_ms_max`` the
longest control step (poll, plan, splice, sample, push, background work), ``splice_ms``
per action the time of its splice into the take (cut, settle, matched starts: median /
max), ``first_sample_ms`` the first sample of the BRep after a change (its re-compile).

OSC messages on loopback UDP into a session on the MuJoCo plant; the latency is wall time
from the message's arrival at the input to the push of the first command whose values
differ from what the old plan would have sent (the new motion starts from the present
value and velocity, so the first changed command is the step after the trigger's: one
control cycle of the latency is that).

    python benchmarks/bench_live.py [--n 30]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
from numpy.typing import ArrayLike
from pythonosc.udp_client import SimpleUDPClient

from aer_robot.brep import Samples
from aer_robot.live.input_map import load_mapping
from aer_robot.live.inputs import OscInput, gate_for
from aer_robot.live.planner import LivePlanner
from aer_robot.live.session import LiveSession, LockstepClock, WallClock, build_planner
from aer_robot.live.timeline import Instance, Planned
from aer_robot.sim.live_output import SimOutput


def _time_splices(planner: LivePlanner) -> tuple[dict[str, list[float]], list[float]]:
    """Time every splice into the take (per action name, ms) and every first sample of the
    BRep after a change (its re-compile, ms): wraps the planner's timeline and BRep."""
    tl = planner.timeline
    splice, sample = tl.splice, tl.brep.sample
    per: dict[str, list[float]] = {}
    first: list[float] = []

    def timed_splice(op: Planned) -> Instance:
        t0 = time.perf_counter()
        inst = splice(op)
        per.setdefault(op.entry.action.name, []).append(1e3 * (time.perf_counter() - t0))
        return inst

    def timed_sample(times: ArrayLike) -> Samples:
        fresh = tl.brep._compiled is None  # a re-compile is due
        t0 = time.perf_counter()
        out = sample(times)
        if fresh:
            first.append(1e3 * (time.perf_counter() - t0))
        return out

    tl.splice = timed_splice  # type: ignore[method-assign]
    tl.brep.sample = timed_sample  # type: ignore[method-assign,assignment]
    return per, first


def _run(scene: str, actions: list[str], n: int, *, shapes: bool,
         lead_steps: int = 30) -> dict[str, object]:
    """Trigger ``actions`` in turn, ``n`` times, on ``scene``'s planner. With ``shapes`` the
    body shape solver is plugged in (as ``aer live`` does) and every trigger follows a new
    intensity ``lead_steps`` control steps earlier, so each plan needs its shape-set poses
    at a value never seen (nothing from the solver's cache but what was solved ahead in
    between); without, a tension change follows each trigger."""
    solver = None
    if shapes:
        from aer_robot.sim.shape.solver import BodyShapeSolver

        solver = BodyShapeSolver("aer_humanoid")
    t0 = time.perf_counter()
    setup = build_planner(scene, solver=solver)
    warm_s = time.perf_counter() - t0
    setup.planner.wait_presolved()  # the solve-ahead process has started
    out = SimOutput("aer_humanoid", rate_hz=setup.rate_hz, record=False)
    osc = OscInput(gate_for(load_mapping(), setup.planner.library), port=0)
    # the shape runs are paced in real time, as aer live runs: the intensity changes
    # lead_steps before each trigger and the solve-ahead process uses that time
    clock = WallClock() if shapes else LockstepClock()
    s = LiveSession(setup.planner, out, rate_hz=setup.rate_hz, clock=clock,
                    inputs=[osc], measure_latency=True)
    client = SimpleUDPClient("127.0.0.1", osc.port)
    splice_ms, first_ms = _time_splices(setup.planner)
    period = 260 if shapes else 60  # the shape actions take ~2.4 s
    step_s: list[float] = []
    n_stats = len(solver.stats) if solver is not None else 0
    for k in range(n * period):
        j = k // period
        if shapes and k % period == 30 - lead_steps:
            client.send_message("/aer/control/intensity", 0.05 + 0.9 * ((j * 0.618) % 1.0))
            osc.wait(1.0)
        if k % period == 30:
            client.send_message("/aer/trigger", actions[j % len(actions)])
            osc.wait(1.0)
        if not shapes and k % period == 45:
            client.send_message("/aer/control/tension", float(j % 5) / 4)
            osc.wait(1.0)
        t_step = time.perf_counter()
        s.step()
        step_s.append(time.perf_counter() - t_step)
        s.clock.sleep_until((s.pushed + 1 - s.lookahead) * s.dt)
    s.close()
    # the latency of triggers (an intensity change shows only at the next transition)
    lat = np.array([b - a for what, a, b in s.stats.latencies
                    if not math.isnan(b) and "Trigger" in what]) * 1e3
    plan = np.array(s.planner.plan_times_s) * 1e3
    floor_ms = 2e3 / s.rate + 20.0
    res: dict[str, object] = {
        "scene": scene, "shape_solver": shapes, "control_rate_hz": s.rate,
        "events": len(s.stats.latencies), "errors": len(s.stats.errors),
        "latency_ms_median": float(np.median(lat)), "latency_ms_max": float(lat.max()),
        "plan_ms_median": float(np.median(plan)), "plan_ms_max": float(plan.max()),
        "step_ms_max": 1e3 * max(step_s[1:]),  # the first starts the output
        "floor_ms": floor_ms, "ok": bool(lat.max() < floor_ms and not s.stats.errors),
        "splice_ms": {a: [round(float(np.median(v)), 2), round(max(v), 2)]
                      for a, v in sorted(splice_ms.items())},
        "first_sample_ms": [round(float(np.median(first_ms)), 2), round(max(first_ms), 2)]}
    if shapes and solver is not None:
        sp = np.array(s.planner.shape_plan_times_s) * 1e3
        # poses a trigger (or its lazy re-plan) solved itself: not solved ahead in time
        own = [st for st in solver.stats[n_stats:] if st.solve_time_s > 0]
        res.update({"intensity_lead_s": lead_steps / s.rate, "warm_up_s": warm_s,
                    "shape_plans": int(sp.size), "solved_ahead": s.planner.presolved,
                    "trigger_solves": len(own),
                    "trigger_solve_ms_max": 1e3 * max((st.solve_time_s for st in own),
                                                      default=0.0),
                    "shape_plan_ms_median": float(np.median(sp)),
                    "shape_plan_ms_max": float(sp.max())})
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=30, help="triggers")
    args = ap.parse_args(argv)
    shape_actions = ["reach_keen", "reach_beauty", "recoil_strong", "reach_default",
                     "recoil_shrink"]
    runs = [_run("greeting", ["wave", "beckon", "nod", "shrug", "twist"], args.n, shapes=False),
            *(_run("reach_keen", shape_actions, max(5, args.n // 2), shapes=True,
                   lead_steps=lead) for lead in (30, 10))]
    print(json.dumps(runs, indent=1))
    return 0 if all(r["ok"] for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
