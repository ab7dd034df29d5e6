"""Live latency (issue 8): input message -> first changed servo command, and planning time
per triggered action. Floor: latency under two control cycles plus 20 ms.

Two runs. (1) The greeting's gestures (no shape data) in a lockstep session. (2) The
shape-set actions of configs/actions/showcase_reach.act with the body shape solver plugged
in (as `aer live` does), paced in real time, a new intensity 0.3 s before every trigger:
each trigger needs its shape-set pose solved at an intensity never seen before, which the
planner's solve-ahead thread does in those 0.3 s; ``shape_plan_ms_*`` is the planning time
per action with shapes, ``solved_ahead`` how many actions the thread planned.

OSC messages on loopback UDP into a session on the MuJoCo plant; the latency is wall time
from the message's arrival at the input to the push of the first command whose values
differ from what the old plan would have sent.

    python benchmarks/bench_live.py [--n 30]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
from pythonosc.udp_client import SimpleUDPClient

from aer_robot.live.inputs import OscInput, gate_for
from aer_robot.live.mapping import load_mapping
from aer_robot.live.session import LiveSession, LockstepClock, WallClock, build_planner
from sim.live_output import SimOutput


def _run(scene: str, actions: list[str], n: int, *, shapes: bool) -> dict[str, object]:
    """Trigger ``actions`` in turn, ``n`` times, on ``scene``'s planner. With ``shapes`` the
    body shape solver is plugged in (as ``aer live`` does) and every trigger follows a new
    intensity, so each plan solves its shape-set poses afresh (the worst case: nothing from
    the solver's cache); without, a tension change follows each trigger."""
    solver = None
    if shapes:
        from sim.shape.solver import BodyShapeSolver

        solver = BodyShapeSolver("aer_humanoid")
    t0 = time.perf_counter()
    setup = build_planner(scene, solver=solver)
    warm_s = time.perf_counter() - t0
    out = SimOutput("aer_humanoid", rate_hz=setup.rate_hz, record=False)
    osc = OscInput(gate_for(load_mapping(), setup.planner.library), port=0)
    # the shape run is paced in real time, as aer live runs: the intensity changes 0.3 s
    # before each trigger and the solve-ahead thread uses that time
    clock = WallClock() if shapes else LockstepClock()
    s = LiveSession(setup.planner, out, rate_hz=setup.rate_hz, clock=clock,
                    inputs=[osc], measure_latency=True)
    client = SimpleUDPClient("127.0.0.1", osc.port)
    period = 260 if shapes else 60  # the shape actions take ~2.4 s
    for k in range(n * period):
        j = k // period
        if shapes and k % period == 0:  # 0.3 s before the trigger
            client.send_message("/aer/control/intensity", 0.05 + 0.9 * ((j * 0.618) % 1.0))
            osc.wait(1.0)
        if k % period == 30:
            client.send_message("/aer/trigger", actions[j % len(actions)])
            osc.wait(1.0)
        if not shapes and k % period == 45:
            client.send_message("/aer/control/tension", float(j % 5) / 4)
            osc.wait(1.0)
        s.step()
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
        "floor_ms": floor_ms, "ok": bool(lat.max() < floor_ms and not s.stats.errors)}
    if shapes:
        sp = np.array(s.planner.shape_plan_times_s) * 1e3
        res.update({"warm_up_s": warm_s, "shape_plans": int(sp.size),
                    "solved_ahead": s.planner.presolved,
                    "shape_plan_ms_median": float(np.median(sp)),
                    "shape_plan_ms_max": float(sp.max())})
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=30, help="triggers")
    args = ap.parse_args(argv)
    runs = [_run("greeting", ["wave", "beckon", "nod", "shrug", "twist"], args.n, shapes=False),
            _run("reach_keen", ["reach_keen", "reach_beauty", "recoil_strong", "reach_default",
                                "recoil_shrink"], max(5, args.n // 2), shapes=True)]
    print(json.dumps(runs, indent=1))
    return 0 if all(r["ok"] for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
