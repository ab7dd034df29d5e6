"""The perform-review-update loop (thesis 7.1): how fast `aer rehearse --watch` reports.

Edits a file of the greeting scene while a watch loop runs in kinematic mode and prints the
time from the file change to the new validation report (floor: under 1 s), plus the same
for dynamic mode for reference.

    python benchmarks/bench_workflow.py [--changes N]
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import threading
import time
from pathlib import Path

from aer_robot.cli import build_parser
from aer_robot.sim.commands.rehearse import WatchEvent, watch


def measure(mode: str, changes: int) -> list[float]:
    with tempfile.TemporaryDirectory() as d:
        os.environ["AER_VALIDATION_DIR"] = str(Path(d) / "verdicts")
        edits = Path(d) / "live.edits"
        edits.write_text("SetDuration {*} REL 1.0\n")
        args = build_parser().parse_args(["rehearse", "greeting", "--mode", mode,
                                          "--edits", str(edits), "--no-progress"])
        events: list[WatchEvent] = []
        stop = threading.Event()
        th = threading.Thread(target=watch, args=(args,),
                              kwargs={"on_event": events.append, "should_stop": stop.is_set})
        th.start()
        latencies = []
        try:
            while not events:
                time.sleep(0.01)
            for k in range(changes):
                n = len(events)
                t0 = time.monotonic()
                edits.write_text(f"SetDuration {{*}} REL {1.0 + 0.1 * (k + 1):.1f}\n")
                while len(events) == n:
                    time.sleep(0.002)
                latencies.append(time.monotonic() - t0)
        finally:
            stop.set()
            th.join()
    return latencies


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--changes", type=int, default=5)
    args = ap.parse_args()
    for mode in ("kinematic", "dynamic"):
        lat = measure(mode, args.changes)
        med = statistics.median(lat)
        extra = f" ({med / 1.0:.2f} x the 1 s floor)" if mode == "kinematic" else ""
        print(f"--watch {mode}: file change -> new report in {med * 1e3:.0f} ms median, "
              f"{max(lat) * 1e3:.0f} ms worst of {len(lat)}{extra}")


if __name__ == "__main__":
    main()
