"""Planning and sampling speed (issue: the AER planning core).

Plans a 60-second scene of 5 script tracks and 40 actions on the default robot with a
character sketch and an edit file, then samples the whole BRep at 1 kHz. Prints the
planning CPU time per second of performance and the sampling time, as figures and as
ratios to the floors (plan < 0.1 s CPU per 60 s of performance; 1 kHz sampling of the
whole performance < 50 ms). Shape solving is excluded (no solver is plugged in).

    python benchmarks/bench_planning.py [--repeat N]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from aer_robot.mpi import Planner
from aer_robot.scene import load_scene

# Five script tracks over disjoint joints (so the elastic timeline does not serialise them),
# eight actions each, spread over 60 s after the sketch's time scaling.
GROUPS = {
    "rarm": ["r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow_pitch",
             "r_forearm_yaw", "r_wrist_pitch", "r_wrist_roll", "r_collar_roll"],
    "larm": ["l_shoulder_pitch", "l_shoulder_roll", "l_shoulder_yaw", "l_elbow_pitch",
             "l_forearm_yaw", "l_wrist_pitch", "l_wrist_roll", "l_collar_roll"],
    "head": ["neck_yaw", "neck_pitch", "head_pitch", "head_roll"],
    "torso": ["abdomen_pitch", "abdomen_roll", "abdomen_yaw", "chest_pitch", "chest_roll",
              "l_collar_yaw", "r_collar_yaw"],
    "balance": ["balance_x_m", "balance_y_m", "pelvis_twist_rad", "l_knee_bend_rad",
                "r_knee_bend_rad"],
}
CURVES = ["ease_in_out", "overshoot", "anticipation", "fast_start", "linear", "fast_end"]


def _action(name: str, dofs: list[str], k: int) -> str:
    out = [f"<Action> {name}", "<Cycle> 2"]
    for pose in range(3):
        out += ["<Pose>", f"SetDuration ABS {0.4 + 0.1 * pose}", "SetHoldTime ABS 0.1",
                f"SetTransitionFunction ABS {CURVES[(k + pose) % len(CURVES)]}"]
        for i, d in enumerate(dofs):
            scale = 0.01 if d.endswith("_m") else 0.3
            v = scale * (((k + pose + i) % 5) - 2) / 2
            if "knee_bend" in d:
                v = abs(v)
            out.append(f"dof {d} {v:.4f}")
        out.append("</Pose>")
    out += ["</Cycle>", "</Action>", ""]
    return "\n".join(out)


def write_scene(tmp: Path, per_track: int = 8, length_s: float = 75.0) -> Path:
    acts = []
    lines = ["robot aer_humanoid", "actions bench.act", "sketch energetic"]
    for g, dofs in GROUPS.items():
        lines.append(f"track {g}")
        for i in range(per_track):
            acts.append(_action(f"{g}_{i}", dofs, i))
            lines.append(f"  {i * length_s / per_track:.3f} {g}_{i}")
    (tmp / "bench.act").write_text("\n".join(acts))
    (tmp / "bench.edits").write_text(
        "SetTensionValues {* * * 20-22, 29-31} ABS 300 120\n"
        "VarySuccession {rarm_*} normal 0.04\n"
        "SetShake {head_* * * neck_yaw} ABS 0.01 6\n"
        "SetDuration {torso_* 0 0} REL 1.2\n"
        "VaryAmplitude {larm_*} 0.7\n")
    lines.append("edits bench.edits")
    scene = tmp / "bench.scene"
    scene.write_text("\n".join(lines) + "\n")
    return scene


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        scene = write_scene(Path(d))
        inputs = load_scene(scene)
        planner = Planner()
        plan_cpu = []
        for _ in range(args.repeat):
            t0 = time.process_time()
            brep = planner.plan(inputs)
            plan_cpu.append(time.process_time() - t0)
        load_cpu = time.process_time()
        load_scene(scene)
        load_cpu = time.process_time() - load_cpu
    n_el = sum(len(t) for t in brep.tracks.values())
    perf_s = brep.duration_s
    sample_wall = []
    sample_cpu = []
    for _ in range(args.repeat):
        brep.touched()  # include building the sampling arrays
        t0, c0 = time.perf_counter(), time.process_time()
        s = brep.sample_rate(1000.0)
        sample_wall.append(time.perf_counter() - t0)
        sample_cpu.append(time.process_time() - c0)
    plan_med = statistics.median(plan_cpu)
    per_60 = plan_med / perf_s * 60.0
    samp = statistics.median(sample_cpu)
    samp_wall = statistics.median(sample_wall)
    print(f"scene: {len(inputs.script.entries())} actions on {len(inputs.script.tracks)} tracks, "
          f"{n_el} transition elements, performance {perf_s:.1f} s (energetic sketch + edits)")
    print(f"parse+bind scene files: {load_cpu * 1e3:.1f} ms CPU")
    print(f"plan: {plan_med * 1e3:.1f} ms CPU median of {args.repeat} = "
          f"{per_60 * 1e3:.1f} ms per 60 s of performance "
          f"({per_60 / 0.1:.2f} x the 0.1 s floor)")
    floor = 0.05 * perf_s / 60.0
    print(f"sample at 1 kHz: {s.value.shape[0]} x {s.value.shape[1]} values (+ tension, "
          f"damping, kL, kH per DOF) in {samp * 1e3:.1f} ms CPU median, {samp_wall * 1e3:.1f}"
          f" ms wall ({samp / floor:.2f} x the floor of 50 ms per 60 s; "
          f"{s.value.size / samp / 1e6:.1f} M values/s)")


if __name__ == "__main__":
    main()
