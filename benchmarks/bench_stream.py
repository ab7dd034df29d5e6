"""Streaming cost for the full humanoid (issue 5): host CPU per cycle against wire time, and
the loop rate against the bus budget when the emulator paces bytes at the wire rate.

1. **Host CPU per cycle** (floor: < 1 ms). The parts of one cycle that are the host's own
   work, each timed in CPU time of the streaming thread (``time.thread_time``: time the
   process is descheduled or blocked in a system call does not count), for a plan cycle
   as the Performer runs it: sending the cycle's precomputed Sync Write packets and the
   first Fast Sync Read request in one write, receiving and parsing both groups' replies
   (waiting in ``select``, which is not CPU time: polling is off here, ``spin_s=0``),
   decoding them to joint units, the watch checks and the telemetry record. Also printed:
   a cycle off the plan (soft start and stop, holds, live), whose commands are filled and
   whose packets are built in the cycle. Printed with its ratio to
   the cycle's wire time at 1, 2 and 4 Mbps (:func:`aer_robot.hardware.dynamixel.layout.budget`).
2. **The emulator's CPU per cycle at 4 Mbps** (floor: <= 0.6 of the cycle's wire time,
   issue 16.3). A performance streamed to an in-process emulated bus (paced, lockstep at
   the budget's period) is recorded and its bytes fed again, at their times, to a fresh
   emulator: CPU time per cycle of its packet handling, which the scheduling of two
   processes on a shared machine does not enter.
3. **Loop rate vs budget** (floor: >= 95 %). The streamer (``aer_robot.hardware.perform.Performer``,
   free-running: no sleep between cycles) against ``python -m aer_robot.hardware.emulator
   --pace-baud B`` (lockstep at the loop's period; every byte held for its wire time;
   return delay 0 after set-up), for the given rates: achieved cycles/s (mean over the
   run) over ``budget.max_rate_hz`` at B, and the same for the median cycle, with the load
   average; then the emulator's own figures over the run (CPU per cycle handling packets,
   its process's CPU per cycle, polling included, how late its paced replies left against
   the wire schedule).

    python benchmarks/bench_stream.py [--cycles N] [--bauds 1000000,2000000,4000000]

Both processes want a core of their own; figures depend on the machine and its load.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import numpy as np

from aer_robot.clocks import LockstepClock
from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.layout import budget, plan_groups
from aer_robot.hardware.emulator import Emulator, emulated_bus
from aer_robot.hardware.emulator.config import servos_from_robot
from aer_robot.hardware.errors import SetupError
from aer_robot.hardware.perform import (
    Performer,
    PerformOptions,
    Watch,
    WatchLimits,
    fill_commands,
    plan_packets,
    prepare,
)
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.stream_bus import StreamBus
from aer_robot.hardware.telemetry import TelemetryWriter
from aer_robot.planning import plan_scene

ROBOT = "aer_humanoid"
RATE_FLOOR = 0.95  # the paced loop's share of the bus budget (issue 16.3)
CPU_FLOOR = 0.6  # the emulator's CPU per cycle against the cycle's wire time (issue 16.3)
PARTS = ("send packet + read request", "replies: receive + parse", "decode", "watch + log")
OFF_PLAN = "(fill + build, off-plan cycles)"


def host_cpu(cycles: int) -> dict[str, float]:
    """Mean seconds per cycle of each host part (see the module docstring)."""
    hw = load_robot_hardware(ROBOT)
    prepared = prepare(plan_scene("greeting", [], [], ROBOT), hw)
    regs = prepared.registers
    models = [j.model for j in hw.joints]
    center = np.array([float(m.center_pulse) for m in models])
    rpp = np.array([m.rad_per_pulse for m in models])
    times: dict[str, list[float]] = {p: [] for p in (*PARTS, OFF_PLAN)}
    failed = 0
    with TemporaryDirectory() as tmp, emulated_bus(ROBOT, in_process=False) as h:
        bus = Bus(h.port, baud_bps=hw.bus.baud_bps).open()
        stream = StreamBus(bus, models, hw.ids, direction=hw.direction,
                           zero_offset_rad=hw.zero_offset_rad, spin_s=0.0)
        stream.setup()
        arrays = stream.command_arrays()
        members = [np.array(g.members) for g in stream.groups]
        watch = Watch(hw, stream, WatchLimits(), 100.0, [80.0] * hw.n, [(9.5, 16.0)] * hw.n)
        writer = TelemetryWriter(Path(tmp) / "bench.tel", robot=hw.robot,
                                 joints=hw.skeleton.dof_names, ids=hw.ids, rate_hz=100.0)
        row = np.zeros(1, dtype=writer.dtype)
        stream.torque(True)
        # the plan phase's packets, built before the performance as the Performer does
        _sp, table = plan_packets(prepared, stream)
        assert table is not None
        for k in range(cycles + 10):
            i = k % prepared.n_steps
            t0 = time.thread_time()
            sp = np.clip(regs.setpoint_rad[i], hw.skeleton.theta_low_rad,
                         hw.skeleton.theta_high_rad)
            pulses = np.rint(center + (hw.direction * sp + hw.zero_offset_rad) / rpp).astype(
                np.int64)
            fill_commands(arrays, stream.groups, members, pulses, regs, i)
            built = b"".join(io.wire.sync_write(a) for io, a in zip(stream._io, arrays,
                                                                     strict=True)
                             if io.wire is not None)
            t1 = time.thread_time()
            assert built == table[i]
            t1b = time.thread_time()
            # the cycle as the plan phase runs it: its packet and the first read request
            # in one write, then the replies (blocked in select while they are on the
            # wire: not CPU time), decoded
            stream.send_packet(table[i])
            t2 = time.thread_time()
            raw = stream.finish_read_raw()
            t3 = time.thread_time()
            tel = stream.decode(raw)
            t4 = time.thread_time()
            if not tel.ok.all():
                failed += 1
            sample = {"(fill + build, off-plan cycles)": t1 - t0,
                      "send packet + read request": t2 - t1b,
                      "replies: receive + parse": t3 - t2, "decode": t4 - t3}
            t6 = time.thread_time()
            watch.check(tel)
            r = row
            r["plan_rad"] = prepared.plan_rad[i]
            r["cmd_rad"] = sp
            r["meas_rad"] = tel.position_rad
            r["temperature_c"] = tel.temperature_c
            r["stiffness"] = regs.stiffness_nm_per_rad[i]
            writer.write(r)
            sample["watch + log"] = time.thread_time() - t6
            if k >= 10:
                for p in (*PARTS, OFF_PLAN):
                    times[p].append(sample[p])
        writer.close()
        bus.close()
    if failed:
        print(f"  ({failed} of {cycles + 10} cycles lost a reply: the emulator stalled)")
    return {p: float(np.mean(v)) for p, v in times.items()}


def paced_rate(baud: int, cycles: int) -> tuple[float, float, dict[str, Any]]:
    """(achieved cycles/s, budget cycles/s) with the emulator pacing at ``baud``."""
    hw = load_robot_hardware(ROBOT)
    groups = plan_groups([j.model for j in hw.joints], hw.ids)
    top = budget(groups, baud, 0.0).max_rate_hz
    brep = plan_scene("greeting", [], [], ROBOT)
    prepared = prepare(brep, hw, rate_hz=top)
    opts = PerformOptions(end_s=cycles / top, soft_start_s=0.2, soft_stop_s=0.1, setup=False)
    # the plant advances one control period of the loop per cycle (lockstep), as it
    # would under a real robot streaming at that rate
    with emulated_bus(ROBOT, in_process=False, pace_baud=baud, baud=baud,
                      lockstep_step_s=1.0 / top) as h:
        bus = Bus(h.port, baud_bps=baud).open()
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids, direction=hw.direction,
                           zero_offset_rad=hw.zero_offset_rad)
        performer = Performer(prepared, stream, options=opts, clock=LockstepClock(),
                              out=lambda s: None)
        _check_servos(stream)
        stream.setup(position_limits_rad=list(zip(hw.skeleton.theta_low_rad,
                                                  hw.skeleton.theta_high_rad, strict=True)))
        assert h.process is not None
        stats0 = h.request(cmd="stats")["stats"]
        cpu0 = _process_cpu_s(h.process.pid)
        result = performer.run()
        stats = h.request(cmd="stats")["stats"]
        cpu1 = _process_cpu_s(h.process.pid)
        bus.close()
    per_cycle = float(np.mean(result.cpu_s[10:]))
    replies = max(stats["packets_out"] - stats0["packets_out"], 1)
    n = max(result.cycles, 1)
    emu: dict[str, Any] = {"busy_ms_per_cycle": 1e3 * (stats["busy_s"] - stats0["busy_s"]) / n,
           "mean_late_ms": 1e3 * (stats["reply_lateness_s"] - stats0["reply_lateness_s"])
           / replies,
           "late_fraction": (stats["late_replies"] - stats0["late_replies"]) / replies,
           "median_cycle_ms": 1e3 * float(np.median(result.cpu_s[10:])),
           "process_ms_per_cycle": 1e3 * (cpu1 - cpu0) / n, "load": os.getloadavg()[0],
           "cycles": result.cycles, "stopped": result.stopped or ""}
    return 1.0 / per_cycle, top, emu


def _process_cpu_s(pid: int) -> float:
    """User + system CPU seconds of process ``pid`` so far (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _check_servos(stream: StreamBus) -> None:
    """``stream.check_servos()``, asked again when a ping went unanswered: on a loaded
    machine the SDK's reply timeout (2 latency timers + 2 ms) can pass while the emulator
    waits for a core."""
    for attempt in range(3):
        try:
            stream.check_servos()
            return
        except SetupError as exc:
            if attempt == 2 or exc.wrong_model:
                raise
            print(f"  (set-up: {exc}; pinging again)")


class _Recording(Emulator):
    """The emulated bus, keeping what the host sent and when (for :func:`replayed_cpu`)."""

    recorded: list[tuple[bytes, float | None, int | None]]

    def handle_bytes(self, data: bytes, now_s: float | None = None) -> None:
        self.recorded.append((bytes(data), now_s, self.host_baud))
        super().handle_bytes(data, now_s)


def replayed_cpu(baud: int, cycles: int) -> tuple[float, float, int]:
    """The emulator's CPU per cycle on the streamer's own bytes: a performance streamed to
    an in-process emulated bus (lockstep at the budget's period, paced at ``baud``) is
    recorded, then fed again, at the recorded times, to a fresh emulator: (CPU seconds per
    cycle of its ``handle_bytes``, the cycle's wire time, cycles). Independent of how the
    two processes are scheduled; the machine's load still slows the CPU a little."""
    hw = load_robot_hardware(ROBOT)
    groups = plan_groups([j.model for j in hw.joints], hw.ids)
    top = budget(groups, baud, 0.0).max_rate_hz
    prepared = prepare(plan_scene("greeting", [], [], ROBOT), hw, rate_hz=top)
    opts = PerformOptions(end_s=cycles / top, soft_start_s=0.2, soft_stop_s=0.1, setup=False)
    cfgs, _proto, _baud = servos_from_robot(ROBOT)
    kw: dict[str, Any] = {"plant": "mujoco", "robot": ROBOT, "baud_bps": baud,
                          "pace_baud": baud, "lockstep_step_s": 1.0 / top}
    emu = _Recording(cfgs, **kw)
    emu.recorded = []
    emu.start()
    try:
        bus = Bus(emu.port, baud_bps=baud).open()
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids, direction=hw.direction,
                           zero_offset_rad=hw.zero_offset_rad)
        _check_servos(stream)
        stream.setup(position_limits_rad=list(zip(hw.skeleton.theta_low_rad,
                                                  hw.skeleton.theta_high_rad, strict=True)))
        first = len(emu.recorded)
        result = Performer(prepared, stream, options=opts, clock=LockstepClock(),
                           out=lambda s: None).run()
        bus.close()
    finally:
        emu.close()
    if result.stopped:
        print(f"  (the recorded performance stopped after {result.cycles} cycles: "
              f"{result.stopped})")
    fresh = Emulator(cfgs, **kw)
    cpu_s: list[float] = []
    cycle_starts: list[int] = []
    for k, (data, now_s, host_baud) in enumerate(emu.recorded):
        if k >= first and len(data) > 7 and data[7] == P.SYNC_WRITE:
            cycle_starts.append(len(cpu_s))  # a cycle's packet: its Sync Writes first
        fresh.host_baud = host_baud
        c0 = time.process_time()
        fresh.handle_bytes(data, now_s)
        cpu_s.append(time.process_time() - c0)
        fresh.outbox.clear()
    # the cycles between the soft start's first 20 and the soft stop's last 20
    a, b = cycle_starts[20], cycle_starts[-20]
    n = len(cycle_starts) - 40
    return float(np.sum(cpu_s[a:b])) / n, 1.0 / top, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=300)
    ap.add_argument("--bauds", default="1000000,2000000,4000000")
    args = ap.parse_args()
    hw = load_robot_hardware(ROBOT)
    groups = plan_groups([j.model for j in hw.joints], hw.ids)
    print(f"{ROBOT}: {hw.n} servos in {len(groups)} sync groups")
    parts = host_cpu(min(args.cycles, 200))
    total = sum(parts[p] for p in PARTS)
    for p in PARTS:
        print(f"  {p:<28} {parts[p] * 1e3:6.3f} ms")
    print(f"host CPU per cycle: {total * 1e3:.3f} ms (floor < 1 ms: "
          f"{'ok' if total < 1e-3 else 'ABOVE'})")
    off = total - parts["send packet + read request"] + parts[OFF_PLAN]
    print(f"  a cycle off the plan (soft start/stop, hold, live; its commands filled and "
          f"built in the cycle): {parts[OFF_PLAN] * 1e3:.3f} ms to fill and build, "
          f"{off * 1e3:.3f} ms in all")
    for b in (1_000_000, 2_000_000, 4_000_000):
        wire = budget(groups, b, 0.0).wire_time_s
        print(f"  at {b // 1_000_000} Mbps: wire {wire * 1e3:.2f} ms per cycle; host CPU / "
              f"wire = {total / wire:.2f}")
    bauds = [int(x) for x in args.bauds.split(",")]
    if 4_000_000 in bauds:
        cpu_s, wire_s, n = replayed_cpu(4_000_000, args.cycles)
        print(f"emulator CPU per cycle on the streamer's bytes at 4 Mbps (recorded, replayed; "
              f"the mean of {n} cycles): {cpu_s * 1e3:.2f} ms = {cpu_s / wire_s:.2f} of the "
              f"cycle's {wire_s * 1e3:.2f} ms wire time (floor <= {CPU_FLOOR:.2f}: "
              f"{'ok' if cpu_s / wire_s <= CPU_FLOOR else 'ABOVE'}); load average "
              f"{os.getloadavg()[0]:.1f}")
    for b in bauds:
        got, top, emu = paced_rate(b, args.cycles)
        if emu["stopped"]:
            print(f"  (the performance stopped after {emu['cycles']:.0f} cycles: "
                  f"{emu['stopped']})")
        median_ms = emu["median_cycle_ms"]
        print(f"paced at {b // 1_000_000} Mbps: loop {got:.0f} Hz of a {top:.0f} Hz budget "
              f"= {100 * got / top:.0f} % (floor {100 * RATE_FLOOR:.0f} %: "
              f"{'ok' if got / top >= RATE_FLOOR else 'BELOW'}); median cycle "
              f"{median_ms:.2f} ms = {100 / (median_ms * 1e-3 * top):.0f} %; load average "
              f"{emu['load']:.1f} (both processes want a core of their own)")
        print(f"  emulator: {emu['busy_ms_per_cycle']:.2f} ms CPU handling packets per cycle "
              f"(= {emu['busy_ms_per_cycle'] * 1e-3 * top:.2f} of the cycle's wire time: "
              f"near 1 it cannot pace the replies in time), "
              f"{emu['process_ms_per_cycle']:.2f} ms CPU of its process per cycle (with its "
              f"polling for the paced replies' times), replies "
              f"{emu['mean_late_ms'] * 1e3:.0f} us late on average "
              f"({100 * emu['late_fraction']:.0f} % more than 0.1 ms late)")


if __name__ == "__main__":
    main()
