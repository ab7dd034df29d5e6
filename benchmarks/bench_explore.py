"""aer explore's parallel speed-up (issue 16.1): the same grid, 2 sketches x 2 tension
values of the greeting scene (dynamic rehearsals, each with its report and video, and the
contact grid: the command as it is run), by the real ``aer explore`` command on 1 worker
and on 2; prints both wall times, CPU seconds, the ratio against the floor (2 workers at
least 1.5 x faster) and each phase's CPU seconds per variant (the workers' timing.json:
own = the worker's threads, renderer's included; child = ffmpeg). ``--cheap`` drops the
video, report and grid. On a busy machine the ratio says as much about it as about explore.

    python benchmarks/bench_explore.py [--mode dynamic|kinematic] [--end S] [--cheap] [--only N]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

FLOOR = 1.5


def run(workers: int, out: Path, mode: str, end_s: float | None, cheap: bool
        ) -> tuple[float, float]:
    """Wall and CPU seconds (the command and its workers) of one ``aer explore``."""
    cmd = [sys.executable, "-m", "aer_robot.cli", "explore", "greeting", "--sketch", "none",
           "--sketch", "old_man", "--vary", "SetTension {* * * r_shoulder_*} ABS [50, 400]",
           "--mode", mode, "--workers", str(workers), "--no-progress", "-o", str(out)]
    if cheap:
        cmd += ["--no-video", "--no-report", "--no-grid"]
    if end_s is not None:
        cmd += ["--end", str(end_s)]
    c0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True,
                          env={**os.environ, "MUJOCO_GL": "egl"}, check=False)
    wall = time.perf_counter() - t0
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (c1.ru_utime - c0.ru_utime) + (c1.ru_stime - c0.ru_stime)
    if done.returncode != 0:
        raise SystemExit(f"aer explore failed ({done.returncode}):\n{done.stdout}{done.stderr}")
    return wall, cpu


def phases(out: Path) -> tuple[int, dict[str, tuple[float, float]]]:
    """The threads per worker and the mean CPU seconds (own, child) per variant per phase."""
    runs = [json.loads(p.read_text(encoding="utf-8"))
            for p in sorted(out.glob("variants/*/timing.json"))]
    total: dict[str, list[float]] = {}
    for run in runs:
        for name, t in run["phases"].items():
            acc = total.setdefault(name, [0.0, 0.0])
            acc[0] += t["cpu_s"] / len(runs)
            acc[1] += t["child_cpu_s"] / len(runs)
    return (runs[0]["threads"] if runs else 0), {k: (v[0], v[1]) for k, v in total.items()}


def print_phases(label: str, out: Path) -> None:
    threads, table = phases(out)
    cells = ", ".join(f"{name} {own:.2f}" + (f"+{child:.2f}" if child >= 0.005 else "")
                      for name, (own, child) in table.items())
    total = sum(own + child for own, child in table.values())
    print(f"  {label} ({threads} thread(s) per worker), CPU s per variant: {cells}; "
          f"total {total:.1f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=("dynamic", "kinematic"), default="dynamic")
    ap.add_argument("--end", type=float, default=None, metavar="S")
    ap.add_argument("--cheap", action="store_true", help="no video, report or grid")
    ap.add_argument("--only", type=int, default=None, metavar="N",
                    help="one run on N workers: its time, CPU and phases (no ratio)")
    args = ap.parse_args()
    cores = len(os.sched_getaffinity(0))
    if args.only is not None:
        with tempfile.TemporaryDirectory() as tmp:
            load = os.getloadavg()[0]
            wall, cpu = run(args.only, Path(tmp) / "run", args.mode, args.end, args.cheap)
            print(f"aer explore, 4 variants on {args.only} worker(s), {cores} cores: {wall:.1f} s, "
                  f"CPU {cpu:.1f} s (load average {load:.1f} before the run)")
            print_phases(f"{args.only} worker(s)", Path(tmp) / "run")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        load1 = os.getloadavg()[0]
        one, one_cpu = run(1, Path(tmp) / "one", args.mode, args.end, args.cheap)
        load2 = os.getloadavg()[0]
        two, two_cpu = run(2, Path(tmp) / "two", args.mode, args.end, args.cheap)
        ratio = one / two
        what = "no video or report" if args.cheap else "videos, reports, grid"
        print(f"aer explore, 4 variants ({args.mode}, {what}) on {cores} cores: 1 worker "
              f"{one:.1f} s, 2 workers {two:.1f} s: {ratio:.2f} x (load average {load1:.1f} "
              f"and {load2:.1f} before each run; CPU {one_cpu:.1f} s and {two_cpu:.1f} s)")
        print_phases("1 worker", Path(tmp) / "one")
        print_phases("2 workers", Path(tmp) / "two")
    print(f"floor: 2 workers at least {FLOOR:g} x faster: "
          f"{'met' if ratio >= FLOOR else 'NOT met'}")
    return 0 if ratio >= FLOOR else 1


if __name__ == "__main__":
    raise SystemExit(main())
