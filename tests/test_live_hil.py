"""A live session in the loop with emulated servos (issue 8, "What must show"): the real
incremental planner and session, the real bus output (aer_robot.hardware.live_output.BusOutput: the
streamer, the register mapping, the real dynamixel-sdk on a pty) and the MuJoCo plant of
aer_torso behind the emulated bus, in lockstep (the session clock, the streamer's clock and
the plant all advance one control period per cycle, so the run is deterministic and
independent of wall-clock time). The emulator runs in its own process (``python -m
aer_robot.hardware.emulator``); the reply timeout and the bus watchdog, which are on the wall clock,
are far above any pause of either process on a loaded machine
(:func:`aer_robot.hardware.testing.emulated_bus_options`). The session is played by OSC datagrams
over real UDP loopback and by mido messages fed through the MIDI input's handler (no ALSA sequencer
here for a virtual port); an external torque is put on a joint through the emulator's
control socket.

Everything asserted comes from what the session commanded and what the emulated servos
report (the streamer's telemetry log and ``BusOutput.measured``):

- the triggered actions perform (the measured joints reach their poses),
- the join at an interrupt is continuous: the velocity change across the cut, commanded and
  measured, is no larger than the accelerations the transitions on either side ask for,
- the interrupt blends: no step in the commanded angle, the cut joint nothing takes over
  settles to rest within the blend time,
- a tension change shows in the measured compliance (the same push deflects a very-loose
  joint several times more than a very-tense one),
- the recorded take re-plans offline to the commanded motion.

One session (about 8 s of performance) is run once for the module; each test checks one
of the claims on its records.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mido
import numpy as np
import pytest
from numpy.typing import NDArray
from pythonosc.udp_client import SimpleUDPClient

from aer_robot.arrays import FloatArray
from aer_robot.hardware.emulator import BusHandle, emulated_bus
from aer_robot.hardware.live_output import BusOutput
from aer_robot.hardware.perform import SteppedClock
from aer_robot.hardware.telemetry import PHASE_PLAN, read_log
from aer_robot.hardware.testing import emulated_bus_options
from aer_robot.live.input_map import load_mapping
from aer_robot.live.inputs import MidiInput, OscInput, gate_for
from aer_robot.live.planner import replan_take, tension_at
from aer_robot.live.session import LiveSession, build_planner
from aer_robot.live.timeline import Instance
from aer_robot.skeleton import Skeleton

ROBOT = "aer_torso"
RATE = 100.0
DT = 1.0 / RATE
PUSH_JOINT = "l_shoulder_yaw"  # vertical axis of the hanging arm: no gravity stiffness
PUSH_NM = 0.25
# the servos' bus watchdog and the reply timeout run on the wall clock: both far above any
# pause of a loaded machine (what is tested here does not depend on them)
OPTIONS = emulated_bus_options(soft_start_s=0.5, soft_stop_s=0.3)

# The performance: at the step (session time = step / RATE) the event takes effect.
WAVE = 20  # OSC /aer/trigger wave
BECKON = 160  # MIDI note 62 (trigger beckon): cuts the wave while the hand waves
TENSE = 440  # OSC /aer/control/tension 1.0: very_tense
PUSH_TENSE, RELEASE_TENSE = 480, 580  # a steady push on PUSH_JOINT for 1 s
LOOSE = 620  # MIDI CC 1 = 0: tension very_loose
PUSH_LOOSE, RELEASE_LOOSE = 660, 760
STOP = 790  # OSC /aer/stop
LAST_STEP = 1000  # a bound: the session ends on the stop well before



@dataclass
class Run:
    session: LiveSession
    out: BusOutput
    osc: OscInput
    midi: MidiInput
    skeleton: Skeleton
    joints: list[str]
    plan: FloatArray  # per control step (rows = steps 0..N-1) and joint: commanded angle
    cmd: FloatArray  # the set point sent (after the streamer's clamps)
    meas: FloatArray  # measured angle (servo Present Position)
    meas_v: FloatArray  # measured speed (servo Present Velocity)
    stiffness: FloatArray  # commanded stiffness K (N.m/rad)
    plan_t: FloatArray
    measured_q: FloatArray  # BusOutput.measured() after each session step
    measured_step: NDArray[np.int64]  # the last step pushed at that moment
    torque_after: bool  # any servo still torqued after the session
    watchdog_trips: int
    take: Path

    def j(self, name: str) -> int:
        return self.joints.index(name)

    def inst(self, action: str) -> Instance:
        return next(i for i in self.session.planner.timeline.instances
                    if i.entry.action.name == action)


def _osc(client: SimpleUDPClient, osc: OscInput, addr: str, args: list[Any]) -> None:
    client.send_message(addr, args)
    # loopback delivery is prompt but not synchronous: wait until the datagram is readable
    # so the session's next poll gets it (a wait on the socket, no timing is asserted)
    assert osc.wait(10.0), f"OSC {addr} not delivered"


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> Run:
    tmp = tmp_path_factory.mktemp("live_hil")
    setup = build_planner("greeting", robot=ROBOT)
    assert setup.rate_hz == RATE
    mapping = load_mapping()
    osc = OscInput(gate_for(mapping, setup.planner.library), port=0)
    midi = MidiInput(gate_for(mapping, setup.planner.library), mapping)  # no port: fed
    client = SimpleUDPClient("127.0.0.1", osc.port)
    tel = tmp / "live.tel"
    measured_q: list[FloatArray] = []
    measured_step: list[int] = []

    def act(k: int, h: BusHandle) -> None:
        if k == WAVE:
            _osc(client, osc, "/aer/trigger", ["wave"])
        elif k == BECKON:
            midi.feed([mido.Message("note_on", note=62, velocity=100)])
        elif k == LOOSE:
            midi.feed([mido.Message("control_change", control=1, value=0)])
        elif k == TENSE:
            _osc(client, osc, "/aer/control/tension", [1.0])
        elif k == STOP:
            _osc(client, osc, "/aer/stop", [])
        elif k in (PUSH_LOOSE, PUSH_TENSE):
            h.control.request(cmd="push", joint=PUSH_JOINT, torque_nm=PUSH_NM)
        elif k in (RELEASE_LOOSE, RELEASE_TENSE):
            h.control.request(cmd="push", joint=PUSH_JOINT, torque_nm=0.0)

    with emulated_bus(ROBOT, plant="mujoco", in_process=False) as h:
        out = BusOutput(ROBOT, h.port, rate_hz=RATE, clock=SteppedClock(), options=OPTIONS,
                        telemetry=tel, out=lambda s: None)
        s = LiveSession(setup.planner, out, rate_hz=RATE, clock=out.clock, inputs=[osc, midi],
                        lookahead_steps=setup.lookahead_steps)
        try:
            while not s.finished and s.pushed < LAST_STEP:
                act(s.pushed + 1, h)  # events take effect at the first step not yet pushed
                if not s.step():
                    break
                s.clock.sleep_until((s.pushed + 1 - s.lookahead) * s.dt)
                m = out.measured()
                assert m is not None
                measured_q.append(m.q_rad.copy())
                measured_step.append(s.pushed)
        finally:
            s.close()
        # what the emulated servos say after the session, through the control socket
        torque_after = any(sv["torque_on"] for sv in h.request(cmd="state")["servos"])
        trips = int(h.request(cmd="stats")["stats"]["watchdog_trips"])
        take = s.save(tmp / "take")
    log = read_log(tel)
    r = log.records
    sel = r["phase"] == PHASE_PLAN

    def f(name: str) -> FloatArray:
        return np.asarray(r[name][sel], dtype=np.float64)

    return Run(session=s, out=out, osc=osc, midi=midi, skeleton=setup.planner.skeleton,
               joints=log.joints, plan=f("plan_rad"), cmd=f("cmd_rad"), meas=f("meas_rad"),
               meas_v=f("meas_rad_s"), stiffness=f("stiffness"), plan_t=f("plan_t_s"),
               measured_q=np.array(measured_q), measured_step=np.array(measured_step),
               torque_after=torque_after, watchdog_trips=trips, take=take)


def test_the_session_ran_on_the_bus_and_stopped_with_torque_off(run: Run) -> None:
    s, out = run.session, run.out
    assert s.stats.errors == [] and s.stats.rejected == 0
    # every message arrived and was accepted: 3 OSC (wave, tension, stop), 2 MIDI
    assert (run.osc.stats.received, run.osc.stats.accepted) == (3, 3)
    assert (run.midi.stats.received, run.midi.stats.accepted) == (2, 2)
    # the stop ended the session (after its settle), through the streamer's soft stop
    assert s.finished and STOP * DT < s.pushed * DT < STOP * DT + 0.6
    assert out.stopped and out.stop_reason is None and out.errors == []
    assert not run.torque_after and run.watchdog_trips == 0
    # one telemetry row per control step, none skipped, all telemetry present
    assert out.skipped == 0
    np.testing.assert_allclose(run.plan_t, np.arange(s.pushed + 1) * DT, atol=1e-9)
    # BusOutput.measured() is the servos' latest report: the log's row of that step
    np.testing.assert_allclose(run.measured_q, run.meas[run.measured_step], atol=1e-6)


def _reach(run: Run, inst: Instance) -> dict[str, tuple[float, float]]:
    """Per track the action's first pose moves (by > 0.2 rad; transitions that begin with
    the action): (distance from the target at the start, measured distance from it when
    the pose's transition ends)."""
    planner = run.session.planner
    out = {}
    k0 = round(inst.start_s * RATE)
    for tr in sorted(inst.tracks):
        if tr not in run.joints:
            continue
        first = min(planner.timeline.elements_of(inst, tr), key=lambda e: e.start_s)
        if first.value is None or abs(first.start_s - inst.start_s) > 1e-9 or \
                abs(first.value - run.plan[k0, run.j(tr)]) < 0.2:
            continue
        k1 = round((first.start_s + first.duration_s) * RATE)
        out[tr] = (abs(first.value - run.meas[k0, run.j(tr)]),
                   abs(first.value - run.meas[k1, run.j(tr)]))
    return out


def test_triggered_actions_perform(run: Run) -> None:
    wave, beckon = run.inst("wave"), run.inst("beckon")
    assert wave.start_s == pytest.approx(WAVE * DT) and beckon.start_s == pytest.approx(
        BECKON * DT)
    for inst, n_tracks in ((wave, 3), (beckon, 3)):
        reach = _reach(run, inst)
        assert len(reach) >= n_tracks, reach
        for tr, (before, after) in reach.items():
            # the measured joint covered at least 80 % of the way to the pose
            assert after < 0.2 * before, (inst.alias, tr, before, after)
    # the wave's waving (r_shoulder_yaw 0.45 <-> -0.25) shows in the measured angle
    j = run.j("r_shoulder_yaw")
    sel = slice(round(1.1 * RATE), BECKON)
    assert np.ptp(run.plan[sel, j]) > 0.3
    assert np.ptp(run.meas[sel, j]) > 0.6 * np.ptp(run.plan[sel, j])


def _dv(q: FloatArray) -> FloatArray:
    """Velocity change per step: dv[i] = v[i] - v[i-1], v[i] = (q[i] - q[i-1]) / dt; index
    i is aligned with q (dv[0] = dv[1] = 0)."""
    v = np.diff(q, axis=0, prepend=q[:1]) * RATE
    return np.abs(np.diff(v, axis=0, prepend=v[:1]))


def test_the_join_at_an_interrupt_is_continuous(run: Run) -> None:
    """The bound: across the cut (step k, where the wave's pieces end and the beckon's
    transitions begin) the velocity changes by no more than 1.5 x the largest velocity
    change per step the transitions themselves have in the 0.4 s either side (their
    acceleration x dt; a C1 join changes the acceleration, not the velocity), plus a
    resolution floor (1e-3 rad/s commanded; two Present Velocity units, 0.05 rad/s,
    measured). A pop (no velocity matching, or stopping dead) would jump by the full
    speed at the cut."""
    wave = run.inst("wave")
    k = BECKON
    assert wave.cut_s == pytest.approx(k * DT)
    tracks = sorted((wave.tracks | run.inst("beckon").tracks) & set(run.joints))
    w = round(0.4 * RATE)
    seen: dict[str, tuple[float, float, float, float, float]] = {}
    for tr in tracks:
        j = run.j(tr)
        for name, q, floor in (("plan", run.plan[:, j], 1e-3), ("cmd", run.cmd[:, j], 1e-3)):
            dv = _dv(q)
            at = float(dv[k:k + 3].max())
            around = float(np.r_[dv[k - w:k], dv[k + 3:k + w]].max())
            assert at <= 1.5 * around + floor, (name, tr, at, around)
        # measured: the servo responds to the join over a few cycles (allow 60 ms)
        dvm = np.abs(np.diff(run.meas_v[:, j], prepend=run.meas_v[0, j]))
        at_m = float(dvm[k:k + 7].max())
        around_m = float(np.r_[dvm[k - w:k], dvm[k + 7:k + w]].max())
        assert at_m <= 1.5 * around_m + 0.05, ("meas", tr, at_m, around_m)
        v_before = float((run.plan[k, j] - run.plan[k - 1, j]) * RATE)
        seen[tr] = (v_before, float(_dv(run.plan[:, j])[k:k + 3].max()), at_m, around_m,
                    float(_dv(run.cmd[:, j])[k:k + 3].max()))
    # the cut came while the hand waved fast: far from a pop
    fast = max(seen, key=lambda tr: abs(seen[tr][0]))
    v_before, jump, *_ = seen[fast]
    assert fast == "r_shoulder_yaw" and abs(v_before) > 1.5, seen
    assert jump < 0.1 * abs(v_before), seen[fast]


def test_an_interrupt_blends(run: Run) -> None:
    """No step in the commanded angle at the cut: the increments into and out of the cut
    step exceed the largest of their three neighbours on either side by no more than
    1.5 x the largest change of increment the transitions have in the 0.4 s around (their
    acceleration x dt^2; a step of S rad would add S), plus the log's float32 resolution."""
    k = BECKON
    w = round(0.4 * RATE)
    beckon = run.inst("beckon")
    for tr in sorted((run.inst("wave").tracks | beckon.tracks) & set(run.joints)):
        j = run.j(tr)
        for name, q in (("plan", run.plan[:, j]), ("cmd", run.cmd[:, j])):
            step = np.abs(np.diff(q))  # step[i] = |q[i+1] - q[i]|
            dd = np.abs(np.diff(np.diff(q)))  # dd[i] = |q[i+2] - 2 q[i+1] + q[i]|
            allow = 1.5 * float(np.r_[dd[k - w:k - 3], dd[k + 2:k + w]].max()) + 1e-5
            for i in (k - 1, k):
                near = float(np.r_[step[i - 3:i], step[i + 1:i + 4]].max())
                assert step[i] <= near + allow, (name, tr, i, step[i], near, allow)
    # the wave's joint that the beckon does not drive settles to rest within blend_s,
    # its commanded speed falling all the way (ease-out), and the servo follows it to rest
    tr = "r_shoulder_yaw"
    assert tr not in beckon.tracks
    j = run.j(tr)
    blend = run.session.planner.options.blend.blend_s
    n = round(blend * RATE)
    speed = np.abs(np.diff(run.plan[k - 1:k + n + 10, j])) * RATE
    assert speed[0] > 1.5  # it was moving at the cut
    assert np.all(np.diff(speed[:n]) < 1e-3)  # decelerating over the blend
    assert np.all(speed[n + 1:] < 1e-3)  # and at rest after it
    settled = round((BECKON * DT + blend + 0.3) * RATE)
    assert np.all(np.abs(run.meas_v[settled:settled + 50, j]) < 0.3)
    assert abs(run.meas[settled, j] - run.plan[settled, j]) < 0.1


def _deflection(run: Run, push: int, release: int) -> float:
    """Mean measured-minus-commanded angle of PUSH_JOINT over the last 0.2 s of the push,
    less the same over the 0.2 s before it."""
    j = run.j(PUSH_JOINT)
    err = run.meas[:, j] - run.plan[:, j]
    return float(err[release - 20:release].mean() - err[push - 20:push].mean())


def test_a_tension_change_shows_in_the_measured_compliance(run: Run) -> None:
    j = run.j(PUSH_JOINT)
    sk = run.skeleton
    # the knobs reached the servo's stiffness (OSC tension 1.0, MIDI CC 1 = 0)
    loose_t, tense_t = tension_at(sk, PUSH_JOINT, 0.0), tension_at(sk, PUSH_JOINT, 1.0)
    np.testing.assert_allclose(run.stiffness[PUSH_LOOSE:RELEASE_LOOSE, j], loose_t, rtol=1e-3)
    np.testing.assert_allclose(run.stiffness[PUSH_TENSE:RELEASE_TENSE, j], tense_t, rtol=1e-3)
    first, last = min(PUSH_LOOSE, PUSH_TENSE), max(RELEASE_LOOSE, RELEASE_TENSE)
    assert np.ptp(run.plan[first - 20:last, j]) < 1e-9  # the joint holds throughout
    loose = _deflection(run, PUSH_LOOSE, RELEASE_LOOSE)
    tense = _deflection(run, PUSH_TENSE, RELEASE_TENSE)
    # both give way in the push's direction: the very tense joint about as its stiffness
    # says (the firmware's friction and back-EMF take a little), the very loose one (still
    # creeping towards PUSH_NM / loose_t at the end of the push) several times more
    assert tense == pytest.approx(PUSH_NM / tense_t, rel=0.35), (loose, tense)
    assert loose > 5.0 * tense, (loose, tense)


def test_the_recorded_take_replans_to_the_commanded_motion(run: Run) -> None:
    t = run.plan_t
    brep: Any = replan_take(run.take)
    again = brep.sample(t)
    n = len(run.joints)
    sk = run.skeleton
    lo, hi = np.asarray(sk.lower_rad), np.asarray(sk.upper_rad)
    # what the bus received (the log keeps float32) ...
    diff = np.abs(np.clip(again.value[:, :n], lo, hi) - run.plan)
    assert diff.max() < 1e-6, diff.max()
    # ... and what the session sampled (the live BRep: the past never changes), exactly
    live = run.session.planner.brep.sample(t)
    assert np.abs(again.value - live.value).max() < 1e-9
    assert np.abs(again.tension - live.tension).max() < 1e-9
