"""Plans in and out for every layer: read a plan JSON, plan a scene (thesis 8.1, Figure 8.1).

:func:`plan_scene` plugs the body shape solver into M2 (5.5, 9.1). The solver is MuJoCo's,
so it lives in ``sim``; the core finds it through the ``aer_robot.shape_solvers`` entry
point (pyproject.toml) and never imports sim. :func:`load_plan` reads an aer-brep/1 JSON
with file-and-line errors; :func:`plan_or_load` takes either.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from aer_robot.brep import BRep
from aer_robot.errors import AerError, InputError, SourceLocation
from aer_robot.mpi import ShapeSolver
from aer_robot.robot_config import RobotConfig, load_robot_config
from aer_robot.skeleton import robots_dir

#: the entry-point group of body shape solver factories: ``(robot, script=...) -> solver``
SHAPE_SOLVER_GROUP = "aer_robot.shape_solvers"
#: the factory ``aer plan`` uses
BODY_SHAPE_SOLVER = "body"


def body_shape_solver(robot: RobotConfig | str | Path, *, script: Any = None) -> ShapeSolver:
    """The installed body shape solver (``aer_robot.sim.shape.BodyShapeSolver``) for ``robot`` (its
    RobotConfig; a name or path is read once, :func:`load_robot_config`)."""
    found = [ep for ep in entry_points(group=SHAPE_SOLVER_GROUP) if ep.name == BODY_SHAPE_SOLVER]
    if not found:
        raise AerError(f"no body shape solver is installed (entry point {BODY_SHAPE_SOLVER!r} "
                       f"in {SHAPE_SOLVER_GROUP!r}): reinstall aer-robot, or plan with "
                       "--no-shape-solver")
    factory = found[0].load()
    kwargs: dict[str, Any] = {} if script is None else {"script": script}
    solver: ShapeSolver = factory(load_robot_config(robot), **kwargs)
    return solver


def load_plan(path: Path) -> BRep:
    """The plan an aer-brep/1 JSON file holds, on the robot it names."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(SourceLocation(str(path)), f"unreadable plan ({exc.strerror})",
                         "a plan JSON written by 'aer plan'") from None
    except UnicodeDecodeError as exc:
        raise InputError(SourceLocation(str(path)), f"byte {exc.object[exc.start]:#04x} at "
                         f"offset {exc.start} that is not UTF-8", "a UTF-8 plan JSON") from None
    except json.JSONDecodeError as exc:
        raise InputError(SourceLocation(str(path), exc.lineno, exc.colno), exc.msg,
                         "valid JSON") from None
    if not isinstance(data, dict) or not isinstance(data.get("robot"), str):
        raise InputError(SourceLocation(str(path)), "a JSON without a robot name",
                         "an aer-brep/1 plan")
    meta = data.get("meta")
    robot = (meta.get("robot_config") if isinstance(meta, dict) else None) or data["robot"]
    try:
        skeleton = load_robot_config(str(robot)).skeleton
    except InputError as exc:
        if exc.location.path not in ("--robot", str(robot)):
            raise
        raise InputError(SourceLocation(str(path)), f"a plan for robot {robot!r}",
                         exc.expected, suggestion=exc.suggestion) from None
    return BRep.from_json(data, skeleton, str(path))


def plan_scene(scene: str, sketches: Sequence[str], edits: Sequence[str],
               robot: RobotConfig | str | None, *, shape_solver: bool = True,
               allow_missing: bool = False) -> BRep:
    """Plan a scene with the body shape solver (MuJoCo kinematics) plugged into M2;
    ``allow_missing`` plans a scene the robot performs less than half of. ``robot``: its
    RobotConfig, or a name or TOML path (read once), None for the scene's or the default
    robot. A robot given by path (or a RobotConfig not shipped) is recorded in the plan's
    ``meta.robot_config``."""
    from aer_robot.live.takes import plan_inputs
    from aer_robot.mpi import Planner
    from aer_robot.scene import load_scene

    inputs = load_scene(scene, sketches=sketches, edits=edits, robot=robot)
    inputs.allow_missing = allow_missing
    if isinstance(robot, RobotConfig):
        if robot.path.resolve().parent != robots_dir().resolve():
            inputs.meta["robot_config"] = str(robot.path.resolve())
    elif robot and (robot.endswith(".toml") or Path(robot).exists()):
        inputs.meta["robot_config"] = str(Path(robot).resolve())
    solver = None
    if shape_solver:
        # the config load_scene read (a cache hit, not a second read)
        config = load_robot_config(robot or inputs.skeleton.robot)
        solver = body_shape_solver(config, script=inputs.script)
    return plan_inputs(inputs, Planner(solver=solver))


def plan_or_load(scene: str, sketches: Sequence[str], edits: Sequence[str],
                 robot: RobotConfig | str | None) -> BRep:
    """A plan JSON (``*.json``, read) or a scene (planned now)."""
    if scene.endswith(".json"):
        if sketches or edits:
            raise InputError(SourceLocation(scene), "--sketch/--edits with a plan JSON",
                             "a scene (sketches and edits apply when planning)")
        return load_plan(Path(scene))
    return plan_scene(scene, sketches, edits, robot)


__all__ = ["BODY_SHAPE_SOLVER", "SHAPE_SOLVER_GROUP", "body_shape_solver", "load_plan",
           "plan_or_load", "plan_scene"]
