"""Live latency (issue 8): input message -> first changed servo command, and planning time
per triggered action. Floor: latency under two control cycles plus 20 ms.

OSC messages on loopback UDP into a lockstep session on the MuJoCo plant; the latency is
wall time from the message's arrival at the input to the push of the first command whose
values differ from what the old plan would have sent.

    python benchmarks/bench_live.py [--n 30]
"""

from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np
from pythonosc.udp_client import SimpleUDPClient

from aer_robot.live.inputs import OscInput, gate_for
from aer_robot.live.mapping import load_mapping
from aer_robot.live.session import LiveSession, LockstepClock, build_planner
from sim.live_output import SimOutput


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=30, help="triggers")
    args = ap.parse_args(argv)
    setup = build_planner("greeting")
    out = SimOutput("aer_humanoid", rate_hz=setup.rate_hz, record=False)
    osc = OscInput(gate_for(load_mapping(), setup.planner.library), port=0)
    s = LiveSession(setup.planner, out, rate_hz=setup.rate_hz, clock=LockstepClock(),
                    inputs=[osc], measure_latency=True)
    client = SimpleUDPClient("127.0.0.1", osc.port)
    actions = ["wave", "beckon", "nod", "shrug", "twist"]
    for k in range(args.n * 60):
        if k % 60 == 30:
            client.send_message("/aer/trigger", actions[(k // 60) % len(actions)])
            osc.wait(1.0)
        if k % 60 == 45:
            client.send_message("/aer/control/tension", float((k // 60) % 5) / 4)
            osc.wait(1.0)
        s.step()
        s.clock.sleep_until((s.pushed + 1 - s.lookahead) * s.dt)
    s.close()
    lat = np.array([b - a for _, a, b in s.stats.latencies if not math.isnan(b)]) * 1e3
    plan = np.array(s.planner.plan_times_s) * 1e3
    floor_ms = 2e3 / s.rate + 20.0
    res = {"control_rate_hz": s.rate, "events": len(s.stats.latencies),
           "latency_ms_median": float(np.median(lat)), "latency_ms_max": float(lat.max()),
           "plan_ms_median": float(np.median(plan)), "plan_ms_max": float(plan.max()),
           "floor_ms": floor_ms, "ok": bool(lat.max() < floor_ms)}
    print(json.dumps(res, indent=1))
    return 0 if res["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
