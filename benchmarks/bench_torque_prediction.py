"""The plan filter's torque prediction against the dynamic rehearsal (issue 13.3; 6.2.2, 6.2.7).

For each scene x sketch x robot: the plan as ``aer plan`` makes it (filter included), the
filter's prediction (:func:`~aer_robot.sim.shape.servo_plan.predict_torques`) and the rehearsal
``aer perform`` accepts (dynamic, plain floor, 7.5.1 balance). Printed per joint whose peak is
over 30 % of stall in either: the predicted and rehearsed peak torque (N.m, % of stall) and
their ratio; then the median and worst ratio over those joints.

    python benchmarks/bench_torque_prediction.py [--scenes twist_crescendo,wave_tension]
        [--robots aer_humanoid] [--sketches energetic]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402

from aer_robot.planning import plan_scene  # noqa: E402
from aer_robot.sim.balance_control import balance_controllers  # noqa: E402
from aer_robot.sim.models import load_robot_model  # noqa: E402
from aer_robot.sim.servos import servo_spec  # noqa: E402
from aer_robot.sim.shape.servo_plan import predict_torques  # noqa: E402
from aer_robot.sim.simulate import rehearse  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="twist_crescendo,wave_tension,greeting")
    parser.add_argument("--robots", default="aer_humanoid")
    parser.add_argument("--sketches", default="energetic,dejected")
    parser.add_argument("--floor", type=float, default=0.3, help="list joints over this "
                        "fraction of stall")
    args = parser.parse_args(argv)
    all_ratios: list[float] = []
    for robot in args.robots.split(","):
        rm = load_robot_model(robot)
        cfg = rm.config
        assert cfg is not None
        for scene in args.scenes.split(","):
            for sketch in args.sketches.split(","):
                b = plan_scene(scene, [sketch] if sketch != "none" else [], [], robot)
                slowed = sum("slowed" in w for w in b.warnings)
                p = predict_torques(b, rm.model, np.asarray(rm.qpos_adr),
                                    np.asarray(rm.dof_adr))
                ctl = balance_controllers(b, robot, "dynamic", "floor")
                r = rehearse(b, robot, "dynamic", ground="floor", controllers=ctl)
                print(f"{scene} / {sketch} / {robot}: {b.duration_s:.2f} s, {slowed} slowed")
                ratios: list[float] = []
                for j, (name, model) in enumerate(zip(b.skeleton.dof_names,
                                                      cfg.servo_models, strict=True)):
                    if model is None:
                        continue
                    stall = servo_spec(model).stall_torque_nm
                    pred = float(np.max(np.abs(p.torque_nm[:, j])))
                    k = r.dof_names.index(name)
                    reh = float(np.max(np.abs(r.torque_nm[:, k])))
                    if max(pred, reh) < args.floor * stall:
                        continue
                    ratio = pred / max(reh, 1e-9)
                    ratios.append(ratio)
                    print(f"  {name:18s} predicted {pred:6.3f} N.m ({100 * pred / stall:4.0f} %)"
                          f"  rehearsed {reh:6.3f} N.m ({100 * reh / stall:4.0f} %)"
                          f"  ratio {ratio:5.2f}")
                if ratios:
                    print(f"  ratio median {np.median(ratios):.2f}, range "
                          f"{min(ratios):.2f}-{max(ratios):.2f}", flush=True)
                all_ratios += ratios
    if all_ratios:
        print(f"all rows: ratio median {np.median(all_ratios):.2f}, range "
              f"{min(all_ratios):.2f}-{max(all_ratios):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
