"""Planning and sampling speed (issue: the AER planning core).

Parses and binds a 60 s scene (5 tracks, 40 actions, a sketch, an edit file), plans it with
the core alone, samples it at 1 kHz, then does what ``aer plan`` does (the body shape solver
plugged in: M2 and its plan filter, MuJoCo). CPU times per 60 s of performance against the
floors (issue 16.3): parse and bind plus plan under 50 ms; 1 kHz sampling under 25 ms. The
core figures are medians of ``--repeat`` runs (the first load, beside, parses what the
process had not read), ``aer plan``'s of ``--aer-plan-repeat``. Exit status 1 when a floor
is missed (``aer plan``'s included), unless ``--no-check``.

    python benchmarks/bench_planning.py [--repeat N] [--aer-plan-repeat N] [--no-check]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from aer_robot.mpi import Planner
from aer_robot.planning import body_shape_solver
from aer_robot.robot_config import load_robot_config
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


#: floors per 60 s of performance (issue 16.3): parse and bind the scene's files plus plan
#: under 50 ms CPU together; sample the whole BRep at 1 kHz under 25 ms CPU
LOAD_PLAN_FLOOR_S = 0.050
SAMPLE_FLOOR_S = 0.025
#: the earlier floors (plan alone under 0.1 s, sampling under 50 ms), still printed
PLAN_FLOOR_S = 0.1


@dataclass(frozen=True)
class PlanningFigures:
    """Medians of ``repeat`` runs, CPU seconds (process time) unless named wall."""

    actions: int
    tracks: int
    elements: int
    performance_s: float
    load_cpu_s: float
    load_cold_cpu_s: float
    plan_cpu_s: float
    sample_cpu_s: float
    sample_wall_s: float
    sample_shape: tuple[int, int]

    def per_60(self, seconds: float) -> float:
        return seconds / self.performance_s * 60.0

    @property
    def load_plan_ok(self) -> bool:
        return self.per_60(self.load_cpu_s + self.plan_cpu_s) < LOAD_PLAN_FLOOR_S

    @property
    def sample_ok(self) -> bool:
        return self.per_60(self.sample_cpu_s) < SAMPLE_FLOOR_S

    def lines(self) -> list[str]:
        load_plan = self.per_60(self.load_cpu_s + self.plan_cpu_s)
        samp = self.per_60(self.sample_cpu_s)
        n_val = self.sample_shape[0] * self.sample_shape[1]
        return [
            f"scene: {self.actions} actions on {self.tracks} tracks, {self.elements} "
            f"transition elements, performance {self.performance_s:.1f} s (energetic sketch "
            "+ edits)",
            f"parse+bind scene files: {self.load_cpu_s * 1e3:.1f} ms CPU (the first run, parsing "
            f"the files this process had not read: {self.load_cold_cpu_s * 1e3:.1f} ms); plan: "
            f"{self.plan_cpu_s * 1e3:.1f} ms CPU ({self.per_60(self.plan_cpu_s) / PLAN_FLOOR_S:.2f}"
            " x the old 0.1 s floor for planning alone)",
            f"parse+bind+plan: {load_plan * 1e3:.1f} ms CPU per 60 s of performance "
            f"(floor {LOAD_PLAN_FLOOR_S * 1e3:.0f} ms: {load_plan / LOAD_PLAN_FLOOR_S:.2f} x) "
            f"{'ok' if self.load_plan_ok else 'ABOVE FLOOR'}",
            f"sample at 1 kHz: {self.sample_shape[0]} x {self.sample_shape[1]} values (+ "
            f"tension, damping, kL, kH per DOF) in {self.sample_cpu_s * 1e3:.1f} ms CPU, "
            f"{self.sample_wall_s * 1e3:.1f} ms wall = {samp * 1e3:.1f} ms CPU per 60 s (floor "
            f"{SAMPLE_FLOOR_S * 1e3:.0f} ms: {samp / SAMPLE_FLOOR_S:.2f} x; "
            f"{n_val / self.sample_cpu_s / 1e6:.1f} M values/s) "
            f"{'ok' if self.sample_ok else 'ABOVE FLOOR'}",
        ]


def measure(repeat: int = 5) -> PlanningFigures:
    """Parse and bind, plan and sample the benchmark scene ``repeat`` times each."""
    with tempfile.TemporaryDirectory() as d:
        scene = write_scene(Path(d))
        load_cpu = []
        for _ in range(repeat):
            c0 = time.process_time()
            inputs = load_scene(scene)
            load_cpu.append(time.process_time() - c0)
        planner = Planner()
        plan_cpu = []
        for _ in range(repeat):
            c0 = time.process_time()
            brep = planner.plan(inputs)
            plan_cpu.append(time.process_time() - c0)
    sample_wall = []
    sample_cpu = []
    for _ in range(repeat):
        brep.touched()  # include building the sampling arrays
        t0, c0 = time.perf_counter(), time.process_time()
        s = brep.sample_rate(1000.0)
        sample_wall.append(time.perf_counter() - t0)
        sample_cpu.append(time.process_time() - c0)
    return PlanningFigures(
        actions=len(inputs.script.entries()), tracks=len(inputs.script.tracks),
        elements=sum(len(t) for t in brep.tracks.values()), performance_s=brep.duration_s,
        load_cpu_s=statistics.median(load_cpu), load_cold_cpu_s=load_cpu[0],
        plan_cpu_s=statistics.median(plan_cpu),
        sample_cpu_s=statistics.median(sample_cpu), sample_wall_s=statistics.median(sample_wall),
        sample_shape=(int(s.value.shape[0]), int(s.value.shape[1])))


@dataclass(frozen=True)
class AerPlanFigures:
    """What ``aer plan`` does with the benchmark scene: medians of ``repeat`` runs, CPU s."""

    repeat: int
    performance_s: float
    solver_build_cpu_s: float  # the first run's body shape solver (MuJoCo model, balance lever)
    total_cpu_s: float  # parse+bind, the solver (cached after the first run), plan
    solve_pose_cpu_s: float  # M2: the solver's pose solves
    filter_cpu_s: float  # the solver's plan filter (clearance, servo torque and speed)
    filter_parts_cpu_s: dict[str, float]

    @property
    def ok(self) -> bool:
        return self.total_cpu_s / self.performance_s * 60.0 < LOAD_PLAN_FLOOR_S

    def lines(self) -> list[str]:
        per60 = self.total_cpu_s / self.performance_s * 60.0
        parts = ", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in self.filter_parts_cpu_s.items())
        return [
            f"aer plan (body shape solver plugged in, median of {self.repeat}): "
            f"{self.total_cpu_s * 1e3:.0f} ms CPU for a {self.performance_s:.1f} s performance "
            f"(after the filter's stretches) = {per60 * 1e3:.0f} ms per 60 s (floor "
            f"{LOAD_PLAN_FLOOR_S * 1e3:.0f} ms: {per60 / LOAD_PLAN_FLOOR_S:.1f} x) "
            f"{'ok' if self.ok else 'ABOVE FLOOR'}; of it M2 pose solves "
            f"{self.solve_pose_cpu_s * 1e3:.0f} ms, the plan filter {self.filter_cpu_s * 1e3:.0f}"
            f" ms ({parts or 'parts not timed'}); the solver's first build "
            f"{self.solver_build_cpu_s * 1e3:.0f} ms",
        ]


def _timed(obj: object, name: str, into: dict[str, float]) -> None:
    """Wrap ``obj.name`` (a callable) so its CPU time adds up in ``into[name]``."""
    inner = getattr(obj, name)

    def timed(*args: object, **kwargs: object) -> object:
        c0 = time.process_time()
        try:
            return inner(*args, **kwargs)
        finally:
            into[name] = into.get(name, 0.0) + time.process_time() - c0

    setattr(obj, name, timed)


def measure_aer_plan(repeat: int = 1) -> AerPlanFigures:
    """``aer plan``'s work (aer_robot.planning.plan_scene: load_scene, the body shape solver
    for the scene's script, Planner(solver=...).plan) on the benchmark scene, ``repeat``
    times; the solver's pose solves and plan filter (and the filter's two parts, where the
    sim module still has them) timed by wrapping them."""
    from aer_robot.sim.shape import plan_filter

    parts: dict[str, float] = {}
    for name in ("clear_plan_poses", "limit_to_servos"):
        if hasattr(plan_filter, name):
            _timed(plan_filter, name, parts)
    totals, solves, filters, part_runs = [], [], [], []
    build_s = 0.0
    performance_s = 0.0
    with tempfile.TemporaryDirectory() as d:
        scene = write_scene(Path(d))
        for i in range(repeat):
            spent: dict[str, float] = {}
            parts.clear()
            c0 = time.process_time()
            inputs = load_scene(scene)
            b0 = time.process_time()
            solver = body_shape_solver(load_robot_config(inputs.skeleton.robot),
                                       script=inputs.script)
            if i == 0:
                build_s = time.process_time() - b0
            _timed(solver, "solve_pose", spent)
            _timed(solver, "filter_plan", spent)
            brep = Planner(solver=solver).plan(inputs)
            totals.append(time.process_time() - c0)
            solves.append(spent.get("solve_pose", 0.0))
            filters.append(spent.get("filter_plan", 0.0))
            part_runs.append(dict(parts))
            performance_s = brep.duration_s
    return AerPlanFigures(
        repeat=repeat, performance_s=performance_s, solver_build_cpu_s=build_s,
        total_cpu_s=statistics.median(totals), solve_pose_cpu_s=statistics.median(solves),
        filter_cpu_s=statistics.median(filters),
        filter_parts_cpu_s={k: statistics.median(r.get(k, 0.0) for r in part_runs)
                            for k in parts})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--aer-plan-repeat", type=int, default=1,
                    help="runs of aer plan's work (0: not measured, and not checked)")
    ap.add_argument("--no-check", action="store_true", help="do not fail above the floors")
    args = ap.parse_args(argv)
    fig = measure(args.repeat)
    print("\n".join(fig.lines()))
    ok = fig.load_plan_ok and fig.sample_ok
    if args.aer_plan_repeat > 0:
        aer = measure_aer_plan(args.aer_plan_repeat)
        print("\n".join(aer.lines()))
        ok = ok and aer.ok
    return 0 if ok or args.no_check else 1


if __name__ == "__main__":
    sys.exit(main())
