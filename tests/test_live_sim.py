"""A live session against the MuJoCo plant (aer_robot.sim.live_output), driven by OSC on loopback in
lockstep: actions perform, joins are continuous in the plan and in the simulation,
tension changes the measured compliance, the take re-plans to the same motion (issue 8)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from pythonosc.udp_client import SimpleUDPClient

from aer_robot.live.events import SetControl, Trigger
from aer_robot.live.input_map import load_mapping
from aer_robot.live.inputs import OscInput, gate_for
from aer_robot.live.planner import replan_take
from aer_robot.live.session import LiveSession, LockstepClock, build_planner
from aer_robot.sim.live_output import SimOutput


def _session(tmp_osc: bool = True) -> tuple[LiveSession, SimOutput, OscInput | None]:
    setup = build_planner("greeting")
    out = SimOutput("aer_humanoid", rate_hz=setup.rate_hz)
    inputs = []
    osc = None
    if tmp_osc:
        osc = OscInput(gate_for(load_mapping(), setup.planner.library), port=0)
        inputs.append(osc)
    s = LiveSession(setup.planner, out, rate_hz=setup.rate_hz, clock=LockstepClock(),
                    inputs=inputs)
    return s, out, osc


def _run(s: LiveSession, steps: int, sends: dict[int, tuple[str, list]], osc: OscInput | None
         ) -> None:  # type: ignore[type-arg]
    client = SimpleUDPClient("127.0.0.1", osc.port) if osc is not None else None
    for k in range(steps):
        if k in sends:
            addr, args = sends[k]
            if client is not None and osc is not None:
                want = osc.stats.received + 1
                client.send_message(addr, args)
                while osc.stats.received < want and osc.wait(1.0):  # wait for delivery
                    s.step()
                    s.clock.sleep_until((s.pushed + 1 - s.lookahead) * s.dt)
                    break
        s.step()
        s.clock.sleep_until((s.pushed + 1 - s.lookahead) * s.dt)


def test_osc_session_performs_blends_and_records(tmp_path: Path) -> None:
    s, out, osc = _session()
    assert osc is not None
    try:
        _run(s, 420, {20: ("/aer/trigger", ["wave"]), 110: ("/aer/trigger", ["beckon"]),
                      150: ("/aer/control/tempo", [0.8]), 30: ("/aer/control/tempo", [77.0])},
             osc)
    finally:
        s.close()
    assert osc.stats.out_of_range == 1 and s.stats.errors == []
    names = [i.entry.action.name for i in s.planner.timeline.instances]
    assert "wave" in names and "beckon" in names
    log = out.log()
    sk = s.planner.skeleton
    j = sk.dof_index_map["r_shoulder_roll"]
    assert log["q_rad"][:, j].min() < -0.8  # the wave lifted the arm in the simulation
    # the splice point of the beckon, in the plan and in the simulation
    beckon = next(i for i in s.planner.timeline.instances if i.entry.action.name == "beckon")
    k = round(beckon.start_s * s.rate)
    cmd = log["q_cmd_rad"]
    v_cmd = np.diff(cmd, axis=0) * s.rate
    a_cmd = np.abs(np.diff(v_cmd[:, j]))
    assert a_cmd[k - 3:k + 3].max() < 3 * a_cmd[k - 40:k - 5].max() + 0.05
    qd = log["qdot_rad_s"][:, j]
    jump = np.abs(np.diff(qd))
    assert jump[k - 2:k + 4].max() < 3 * jump[k - 40:k - 5].max() + 0.05
    # the take re-plans to what was streamed
    path = s.save(tmp_path)
    again = replan_take(path).sample(np.arange(cmd.shape[0]) / s.rate).value
    assert np.abs(again[:, :cmd.shape[1]] - cmd).max() < 1e-9


def _lag(knob: float) -> float:
    s, out, _ = _session(tmp_osc=False)
    try:
        s.submit(SetControl("tension", knob))
        for k in range(250):
            if k == 10:
                s.submit(Trigger("wave"))
            s.step()
            s.clock.sleep_until((s.pushed + 1 - s.lookahead) * s.dt)
    finally:
        s.close()
    log = out.log()
    j = s.planner.skeleton.dof_index_map["r_shoulder_roll"]
    err = log["q_rad"][:, j] - log["q_cmd_rad"][:, j]
    return float(np.sqrt(np.mean(err[20:200] ** 2)))


def test_tension_shows_in_the_measured_compliance() -> None:
    loose, tense = _lag(0.0), _lag(1.0)
    assert loose > 2.0 * tense, (loose, tense)


def test_stop_ends_the_session() -> None:
    s, out, _ = _session(tmp_osc=False)
    s.submit(Trigger("wave"))
    for _ in range(30):
        s.step()
        s.clock.sleep_until((s.pushed + 1 - s.lookahead) * s.dt)
    s.submit(__import__("aer_robot.live.events", fromlist=["Command"]).Command("stop"))
    for _ in range(100):
        if not s.step():
            break
        s.clock.sleep_until((s.pushed + 1 - s.lookahead) * s.dt)
    assert s.finished and out.stopped
    assert s.pushed * s.dt < 0.31 + s.planner.options.blend.blend_s + 0.05


@pytest.mark.parametrize("lookahead", [1, 3])
def test_commands_are_pushed_once_each_in_order(lookahead: int) -> None:
    from aer_robot.live.session import RecordingOutput

    setup = build_planner("greeting")
    rec = RecordingOutput()
    s = LiveSession(setup.planner, rec, rate_hz=setup.rate_hz, clock=LockstepClock(),
                    lookahead_steps=lookahead)
    for _ in range(50):
        s.step()
        s.clock.sleep_until((s.pushed + 1 - s.lookahead) * s.dt)
    steps = np.concatenate([b.step0 + np.arange(b.n) for b in rec.blocks])
    assert np.array_equal(steps, np.arange(steps.size))
