"""Unmodified pypot 5.0.2 on the emulated bus (issue 17.10): goal writes lost to its flush.

pypot flushes (tcflush TCIFLUSH, TCOFLUSH) before every transaction; on a pseudo-terminal
the output flush discards a Sync Write the kernel has not yet moved to the emulator's side
(docs/hardware.md, "pypot"). Prints, for N rounds of set_goal_position + a read, the Sync
Writes received against those sent, and the emulator's flush counters.
Run it beside CPU burners to see the loaded figure."""

from __future__ import annotations

import argparse
import logging

from pypot.dynamixel.io import DxlIO

from aer_robot.hardware.emulator import ControlClient, ServoConfig, emulated_bus


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=1000)
    ap.add_argument("--no-read", action="store_true", help="Sync Writes back to back")
    args = ap.parse_args()
    logging.getLogger("pypot").setLevel(logging.ERROR)
    servos = [ServoConfig(1, "AX-12A"), ServoConfig(2, "MX-28")]
    with emulated_bus(None, servos=servos, baud_bps=1_000_000, in_process=False) as h:
        ctl = ControlClient(h.control_path)
        before = ctl.request(cmd="stats")["stats"]["by_instruction"].get("sync_write", 0)
        io = DxlIO(h.port, baudrate=1_000_000, timeout=1.0)
        for k in range(args.rounds):
            io.set_goal_position({1: -100.0 + 0.1 * (k % 1000), 2: 50.0})
            if not args.no_read:
                io.get_present_position((1,))
        io.get_present_position((1,))  # a last transaction: its flush ends the race
        io.close()
        st = ctl.request(cmd="stats")["stats"]
        got = st["by_instruction"].get("sync_write", 0) - before
        lost = args.rounds - got
        print(f"pypot goal writes: sent {args.rounds}, received {got}, lost {lost} "
              f"({100.0 * lost / args.rounds:.1f} %)")
        print(f"emulator: host output flushes {st['host_output_flushes']}, of them with "
              f"nothing read since the one before (its estimate of the losses) "
              f"{st['flushes_after_silence']}")
        ctl.close()


if __name__ == "__main__":
    main()
