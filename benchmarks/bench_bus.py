"""Emulated bus throughput for the full humanoid (issue 6).

1. The emulator alone (no pty): one streaming cycle of aer_humanoid is two Sync Writes
   (31 X430 + 8 X330 servos, 10-byte command blocks) and two Fast Sync Reads (15- and
   10-byte telemetry), fed to ``Emulator.handle_bytes``; with the plant held still
   (``--realtime`` semantics, no stepping) and in lockstep (one 10 ms plant period per
   cycle: 5 MuJoCo steps of the firmware and the robot; and at the 4 Mbps budget's period,
   as bench_stream.py's paced emulator, against a floor of 0.6). Prints CPU per cycle (and
   wall time), cycles/s, instruction packets/s, and the CPU time's ratio to the cycle's
   wire time at 1, 2 and 4 Mbps: below 1 the emulator keeps up with the wire it paces.
2. Through the pseudo-terminal: ``python -m aer_robot.hardware.emulator`` in its own process,
   unpaced, and a host streaming back-to-back cycles (``aer_robot.hardware.stream_bus.StreamBus``:
   its
   wire path on the unmodified dynamixel-sdk's port, set-up through the SDK). Prints time
   per cycle and packets/s (both directions).

    python benchmarks/bench_bus.py [--cycles N] [--plant simple|mujoco]
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import numpy as np

from aer_robot.hardware.client import Bus
from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.layout import budget, command_dtype, plan_groups
from aer_robot.hardware.emulator import build_emulator, emulated_bus
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.stream_bus import StreamBus

ROBOT = "aer_humanoid"
#: the emulator's CPU per cycle at most this share of the cycle's wire time (issue 16.3)
CPU_FLOOR = 0.6


def _setup_direct(emu: Any, groups: Any) -> None:
    for g in groups:
        for k, lay in zip(g.members, g.layouts, strict=True):
            s = emu.servos[k]
            m = s.model
            s.write(m["operating_mode"].address, bytes([lay.mode]))
            for slot, block in ((lay.command_slot, lay.command),
                                (lay.telemetry_slot, lay.telemetry)):
                a = m[f"indirect_address_{slot}"].address
                s.write(a, b"".join(t.to_bytes(2, "little") for t in block.targets(m)))
            s.write(m["torque_enable"].address, b"\x01")


def emulator_alone(plant: str, cycles: int) -> None:
    hw = load_robot_hardware(ROBOT)
    groups = plan_groups([j.model for j in hw.joints], hw.ids)
    top = budget(groups, 4_000_000, 0.0).max_rate_hz
    # plant held; lockstep at 10 ms a cycle; lockstep at the 4 Mbps budget's period (the
    # paced benchmark's emulator: bench_stream.py)
    for lockstep, step_s in ((False, 0.01), (True, 0.01), (True, 1.0 / top)):
        emu = build_emulator(ROBOT, plant=plant, realtime=not lockstep, lockstep_step_s=step_s)
        emu.host_baud = 4_000_000  # who hears: each servo's baud against the host's
        _setup_direct(emu, groups)
        packets = []
        for g in groups:
            a = np.zeros(len(g.ids), dtype=command_dtype(g.layout))
            a["id"] = g.ids
            a["goal_position"] = 2048
            a["p_gain"] = 400
            a["effort"] = 300
            lay = g.layout
            packets.append(P.encode_p2(0xFE, P.SYNC_WRITE, bytes(
                [lay.command_address & 0xFF, lay.command_address >> 8, lay.command.size, 0])
                + a.tobytes()))
        for g in groups:
            lay = g.layout
            packets.append(P.encode_p2(0xFE, P.FAST_SYNC_READ, bytes(
                [lay.telemetry_address & 0xFF, lay.telemetry_address >> 8,
                 lay.telemetry.size, 0]) + bytes(g.ids)))
        data = b"".join(packets)
        for _ in range(20):
            emu.handle_bytes(data, 0.0)
            emu.outbox.clear()
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(cycles):
            emu.handle_bytes(data, 0.0)
            emu.outbox.clear()
        dt = (time.perf_counter() - t0) / cycles
        cpu = (time.process_time() - c0) / cycles
        mode = f"lockstep ({plant} plant, {step_s * 1e3:.2f} ms per cycle)" if lockstep \
            else "plant held"
        wire = {b: budget(groups, b, 0.0).wire_time_s for b in (1_000_000, 2_000_000,
                                                                 4_000_000)}
        print(f"emulator alone, {mode}: {cpu * 1e3:.2f} ms CPU per cycle ({dt * 1e3:.2f} ms "
              f"wall), {1 / cpu:.0f} cycles/s, {len(packets) / cpu:.0f} instruction "
              f"packets/s; CPU / wire time: " + ", ".join(
                  f"{cpu / w:.2f} at {b // 1_000_000} Mbps" for b, w in wire.items()))
        if lockstep and step_s != 0.01:
            ratio = cpu / wire[4_000_000]
            print(f"  at 4 Mbps (the paced loop's cycle): CPU / wire {ratio:.2f} (floor <= "
                  f"{CPU_FLOOR:.2f}: {'ok' if ratio <= CPU_FLOOR else 'ABOVE'}); load average "
                  f"{os.getloadavg()[0]:.1f}")


def through_pty(plant: str, cycles: int) -> None:
    hw = load_robot_hardware(ROBOT)
    with emulated_bus(ROBOT, plant=plant, in_process=False) as h:
        bus = Bus(h.port, baud_bps=hw.bus.baud_bps).open()
        stream = StreamBus(bus, [j.model for j in hw.joints], hw.ids, direction=hw.direction,
                           zero_offset_rad=hw.zero_offset_rad)
        stream.setup()
        arrays = stream.command_arrays()
        for a in arrays:
            a["goal_position"] = 2048
            a["p_gain"] = 400
            a["effort"] = 300
        stream.torque(True)
        for _ in range(20):
            stream.send(arrays)
            stream.read()
        t0 = time.perf_counter()
        ok = 0
        for _ in range(cycles):
            stream.send(arrays)
            ok += int(np.all(stream.read().ok))
        dt = (time.perf_counter() - t0) / cycles
        stats = h.request(cmd="stats")["stats"]
        bus.close()
    n_groups = len(stream.groups)
    print(f"through the pty, StreamBus on the SDK's port ({plant} plant, lockstep, unpaced): "
          f"{dt * 1e3:.2f} ms per cycle ({1 / dt:.0f} Hz), {4 * n_groups / 2 / dt:.0f} "
          f"packets/s each way ({ok}/{cycles} cycles with all telemetry); emulator saw "
          f"{stats['packets_in']} packets in, {stats['packets_out']} out")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cycles", type=int, default=300)
    ap.add_argument("--plant", choices=("simple", "mujoco"), default="mujoco")
    args = ap.parse_args()
    hw = load_robot_hardware(ROBOT)
    print(f"{ROBOT}: {hw.n} servos")
    emulator_alone(args.plant, args.cycles)
    through_pty(args.plant, args.cycles)


if __name__ == "__main__":
    main()
