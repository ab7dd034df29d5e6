"""A robot's MuJoCo model joined to its robot config (the rehearsal body of thesis 7.5, 7.7).

:func:`load_robot_model` compiles the MJCF a robot config names (``mjcf = "NAME.xml"`` in
``sim/models/``, or an imported robot's model), checks that both describe the same joints and
returns a :class:`RobotModel` mapping the TOML's joint order to ``qpos``/``qvel`` addresses
and motors. Joint limits come from the TOML only: an MJCF ``range`` is rejected and
:func:`apply_joint_limits` writes the limits into the compiled model (call it again after a
recompile). docs/robots.md, "sim/models.py".
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from importlib.resources.abc import Traversable
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from aer_robot.arrays import IndexArray
from aer_robot.errors import InputError, SkeletonError, SourceLocation, did_you_mean
from aer_robot.robot_config import RobotConfig, load_robot_config
from aer_robot.skeleton import Skeleton, locate

_JOINT_KIND: Final[Mapping[int, str]] = {
    int(mujoco.mjtJoint.mjJNT_FREE): "free",
    int(mujoco.mjtJoint.mjJNT_BALL): "ball",
    int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
    int(mujoco.mjtJoint.mjJNT_HINGE): "hinge",
}


def _frozen(values: ArrayLike) -> IndexArray:
    arr = np.array(values, dtype=np.intp)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class RobotModel:
    """A compiled MuJoCo model of one robot with the TOML's joint order mapped into it.

    All index arrays have shape ``(n_joints,)`` and are in TOML (= Skeleton DOF) order:
    ``joint_ids[i]`` is the MuJoCo joint id of DOF ``i``, ``qpos_adr[i]`` its address in
    ``MjData.qpos`` (rad), ``dof_adr[i]`` its address in the dof vectors ``qvel`` (rad/s),
    ``qacc`` and ``qfrc_applied`` (N.m). ``actuator_ids[i]`` is the motor named after the joint
    (``MjData.ctrl`` index, N.m), or ``actuator_ids`` is None when the MJCF has no such motors.
    ``root_joint_id`` is the free joint of a floating base, -1 for a fixed base. The TOML
    limits are already applied to ``model``.
    """

    name: str
    model: Any  # mujoco.MjModel (the bindings ship no type stubs)
    skeleton: Skeleton
    joint_names: tuple[str, ...]
    joint_ids: IndexArray
    qpos_adr: IndexArray
    dof_adr: IndexArray
    actuator_ids: IndexArray | None
    root_joint_id: int
    config_path: Path
    mjcf_path: Path
    #: every file the model loads (the model, its includes, meshes, textures): the robot hash
    model_files: tuple[Path, ...] = ()
    #: an imported model (``[robot] model``): rebuilt through its load-time edits
    imported: bool = False
    #: the robot config it was loaded from (None for a model bound by hand)
    config: RobotConfig | None = None

    def __post_init__(self) -> None:
        n = len(self.joint_names)
        arrays = {"joint_ids": self.joint_ids, "qpos_adr": self.qpos_adr,
                  "dof_adr": self.dof_adr}
        if self.actuator_ids is not None:
            arrays["actuator_ids"] = self.actuator_ids
        for key, arr in arrays.items():
            if arr.shape != (n,):
                raise SkeletonError(
                    f"RobotModel {self.name}: {key} has shape {arr.shape}, expected ({n},)"
                )

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def floating_base(self) -> bool:
        return self.root_joint_id >= 0

    def joint_positions(self, data: Any) -> NDArray[np.float64]:
        """Joint angles (rad), shape (n_joints,), TOML order, copied out of ``data.qpos``."""
        return np.asarray(data.qpos[self.qpos_adr], dtype=np.float64)

    def joint_velocities(self, data: Any) -> NDArray[np.float64]:
        """Joint velocities (rad/s), shape (n_joints,), TOML order, from ``data.qvel``."""
        return np.asarray(data.qvel[self.dof_adr], dtype=np.float64)

    def set_joint_positions(self, data: Any, angles_rad: ArrayLike) -> None:
        """Write joint angles (rad, shape (n_joints,), TOML order) into ``data.qpos``."""
        values = np.asarray(angles_rad, dtype=np.float64)
        if values.shape != (self.n_joints,):
            raise SkeletonError(
                f"robot {self.name}: angles_rad has shape {values.shape}, "
                f"expected ({self.n_joints},)"
            )
        data.qpos[self.qpos_adr] = values


def models_dir() -> Traversable:
    """The directory of the MJCF models shipped in this package (``sim/models``)."""
    return resources.files("aer_robot.sim") / "models"


def apply_joint_limits(
    model: Any, joint_ids: ArrayLike, lower_rad: ArrayLike, upper_rad: ArrayLike
) -> None:
    """Write joint limits into a compiled model: ``jnt_range`` rows and ``jnt_limited`` = 1.

    Args:
        model: a ``mujoco.MjModel``; edited in place.
        joint_ids: MuJoCo joint ids, shape (n,).
        lower_rad, upper_rad: limits in rad, shape (n,) each, lower < upper.
    """
    ids = np.asarray(joint_ids, dtype=np.intp)
    lo = np.asarray(lower_rad, dtype=np.float64)
    hi = np.asarray(upper_rad, dtype=np.float64)
    if not ids.shape == lo.shape == hi.shape or ids.ndim != 1:
        raise SkeletonError(
            f"apply_joint_limits: joint_ids {ids.shape}, lower_rad {lo.shape} and "
            f"upper_rad {hi.shape} must be equal 1-D shapes"
        )
    if not np.all(lo < hi):
        bad = [int(j) for j, a, b in zip(ids, lo, hi, strict=True) if not a < b]
        raise SkeletonError(f"apply_joint_limits: lower_rad not below upper_rad for joints {bad}")
    model.jnt_range[ids, 0] = lo
    model.jnt_range[ids, 1] = hi
    model.jnt_limited[ids] = 1


_MODELS: weakref.WeakKeyDictionary[RobotConfig, tuple[tuple[float, ...], RobotModel]] = (
    weakref.WeakKeyDictionary())


def _model_stamps(rm: RobotModel) -> tuple[float, ...]:
    return tuple(p.stat().st_mtime if p.exists() else -1.0
                 for p in (rm.mjcf_path, *rm.model_files))


def load_robot_model(robot: RobotConfig | str | Path, *, mjcf_dir: Path | None = None
                     ) -> RobotModel:
    """Compile a robot's MJCF and bind it to its robot config.

    One robot config has one RobotModel (the shape solver, the balance controller and the
    simulator share it; its MjModel is not to be edited, copy it first), compiled again
    only when a model file changes. With ``mjcf_dir`` the model is compiled afresh.

    Args:
        robot: a :class:`~aer_robot.robot_config.RobotConfig`, or a shipped robot name
            (``"aer_humanoid"``) or a path to a robot TOML (read once, ``load_robot_config``).
        mjcf_dir: where to look for the TOML's ``mjcf`` file; default this package's
            ``models`` directory (tests point it elsewhere).

    Raises:
        InputError: the TOML lacks ``[robot] mjcf``, the MJCF file is missing or does not
            compile, or a TOML joint is missing from the MJCF (located at the TOML line).
        SkeletonError: the MJCF has hinges the TOML lacks, joints that are not hinges, a
            free joint that disagrees with ``floating_base``, a joint range of its own, or
            motors that do not match the joints.
    """
    config = load_robot_config(robot)
    if mjcf_dir is None:
        hit = _MODELS.get(config)
        if hit is not None and hit[0] == _model_stamps(hit[1]):
            return hit[1]
    rm = _compile(config, mjcf_dir)
    rm = RobotModel(**{**rm.__dict__, "config": config})
    if mjcf_dir is None:
        _MODELS[config] = (_model_stamps(rm), rm)
    return rm


def _compile(config: RobotConfig, mjcf_dir: Path | None) -> RobotModel:
    config_path, text, skeleton = config.path, config.text, config.skeleton
    robot_table = config.robot_table
    src = str(config_path)
    if "model" in robot_table:
        return _load_imported(config, skeleton, text, robot_table)

    mjcf = robot_table.get("mjcf")
    if not isinstance(mjcf, str) or not mjcf or Path(mjcf).name != mjcf:
        line, col = locate(text, "mjcf" if "mjcf" in robot_table else "[robot]")
        raise InputError(SourceLocation(src, line, col), f"mjcf = {mjcf!r}",
                         'a model file name in sim/models (mjcf = "aer_humanoid.xml"), or '
                         'model = "path/to/robot.xml" relative to this file (an imported robot, '
                         "aer robot import)")
    floating = robot_table.get("floating_base", False)
    if not isinstance(floating, bool):
        line, col = locate(text, "floating_base")
        raise InputError(SourceLocation(src, line, col), f"floating_base = {floating!r}",
                         "true or false")

    directory: Traversable = models_dir() if mjcf_dir is None else mjcf_dir
    ref = directory / mjcf
    if not ref.is_file():
        known = sorted(p.name for p in directory.iterdir() if p.name.endswith(".xml"))
        line, col = locate(text, "mjcf")
        raise InputError(SourceLocation(src, line, col), f"model file {mjcf!r}",
                         f"one of the models in {directory}: {known}",
                         suggestion=did_you_mean(mjcf, known))
    with resources.as_file(ref) as mjcf_path:
        try:
            model = mujoco.MjModel.from_xml_path(str(mjcf_path))
        except ValueError as exc:
            raise InputError(SourceLocation(str(mjcf_path)), f"a model MuJoCo rejects ({exc})",
                             "an MJCF model that compiles") from None
        path = Path(mjcf_path)
    from aer_robot.sim.robot_import.source import model_files

    rm = _bind(model, skeleton, text=text, config_path=config_path, mjcf_path=path,
               floating_base=floating)
    return RobotModel(**{**rm.__dict__, "model_files": tuple(model_files(path))})


def robot_spec(rm: RobotModel) -> Any:
    """A fresh ``MjSpec`` of a robot's model (with an imported model's load-time edits), for
    code that adds to the model and recompiles (the rehearsal's actuators, a stand weld)."""
    if rm.imported:
        from aer_robot.sim.robot_import.edit import edited_spec

        binding = (rm.config or load_robot_config(rm.config_path)).model_binding
        assert binding is not None
        return edited_spec(binding, str(rm.config_path))[0]
    return mujoco.MjSpec.from_file(str(rm.mjcf_path))


def _load_imported(config: RobotConfig, skeleton: Skeleton, text: str,
                   robot_table: Mapping[str, Any]) -> RobotModel:
    """An imported robot: its model read where it lies and edited at load time."""
    from aer_robot.sim.robot_import.edit import edited_spec

    config_path = config.path
    binding = config.model_binding
    assert binding is not None
    floating = robot_table.get("floating_base", False)
    if not isinstance(floating, bool):
        line, col = locate(text, "floating_base")
        raise InputError(SourceLocation(str(config_path), line, col),
                         f"floating_base = {floating!r}", "true or false")
    spec, loaded = edited_spec(binding, str(config_path))
    try:
        model = spec.compile()
    except ValueError as exc:
        raise InputError(SourceLocation(str(binding.path)),
                         f"a model that does not compile after the load-time edits ({exc})",
                         "a model that compiles") from None
    rm = _bind(model, skeleton, text=text, config_path=config_path, mjcf_path=binding.path,
               floating_base=floating, imported=True)
    return RobotModel(**{**rm.__dict__, "model_files": tuple(loaded.files), "imported": True})


def _bind(model: Any, skeleton: Skeleton, *, text: str, config_path: Path, mjcf_path: Path,
          floating_base: bool, imported: bool = False) -> RobotModel:
    mj = mjcf_path.name
    hinges: dict[str, int] = {}
    free: list[int] = []
    for jid in range(model.njnt):
        name = model.joint(jid).name
        kind = _JOINT_KIND.get(int(model.jnt_type[jid]), "unknown")
        if kind == "free":
            free.append(jid)
        elif kind == "hinge":
            hinges[name] = jid
        else:
            raise SkeletonError(
                f"{mjcf_path}: joint {name!r} is a {kind} joint; a robot joint is a hinge "
                "driven by one servo"
            )
    if floating_base and len(free) != 1:
        raise SkeletonError(
            f"{config_path} says floating_base = true, but {mj} has {len(free)} free joints "
            "(expected one, on the root body; for an imported URDF set [model] "
            "add_free_joint = true)"
        )
    if not floating_base and free:
        raise SkeletonError(
            f"{config_path} says floating_base = false, but {mj} has a free joint "
            f"{model.joint(free[0]).name!r}"
        )

    missing = [n for n in skeleton.dof_names if n not in hinges]
    if missing:
        line, col = locate(text, f'name = "{missing[0]}"')
        raise InputError(
            SourceLocation(str(config_path), line, col),
            f"joint(s) {missing} that the model {mj} lacks",
            f"hinge joints of {mj} (it has {len(hinges)})",
            suggestion=did_you_mean(missing[0], hinges),
        )
    extra = [n for n in hinges if n not in skeleton.dof_index_map]
    if extra and imported:
        raise SkeletonError(
            f"{mjcf_path}: model joint(s) {extra} have no [[joint]] with model_joint = ... in "
            f"{config_path}; every model joint needs one (re-run aer robot import)"
        )
    if extra:
        raise SkeletonError(
            f"{mjcf_path}: hinge joint(s) {extra} have no [[joint]] entry in {config_path}; "
            "every model joint needs one (its limits and servo are declared there)"
        )

    names = skeleton.dof_names
    joint_ids = _frozen([hinges[n] for n in names])
    preset = [n for n, j in zip(names, joint_ids, strict=True) if model.jnt_limited[j]]
    if preset:
        raise SkeletonError(
            f"{mjcf_path}: joint(s) {preset} carry a range in the MJCF; joint limits live only "
            f"in the robot TOML ({config_path}), remove the MJCF range"
        )
    apply_joint_limits(model, joint_ids, skeleton.lower_rad, skeleton.upper_rad)

    return RobotModel(
        name=skeleton.robot,
        model=model,
        skeleton=skeleton,
        joint_names=names,
        joint_ids=joint_ids,
        qpos_adr=_frozen(model.jnt_qposadr[joint_ids]),
        dof_adr=_frozen(model.jnt_dofadr[joint_ids]),
        actuator_ids=_joint_motors(model, names, joint_ids, mjcf_path),
        root_joint_id=free[0] if free else -1,
        config_path=config_path,
        mjcf_path=mjcf_path,
    )


def _joint_motors(model: Any, names: tuple[str, ...], joint_ids: IndexArray,
                  mjcf_path: Path) -> IndexArray | None:
    """Ids of the actuators named after the joints (TOML order), None when there are none."""
    ids = [int(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n)) for n in names]
    if all(i < 0 for i in ids):
        return None
    lacking = [n for n, i in zip(names, ids, strict=True) if i < 0]
    if lacking:
        raise SkeletonError(
            f"{mjcf_path}: joints {lacking} have no actuator named after them, while others "
            "do; give every joint its motor or none"
        )
    for n, a, j in zip(names, ids, joint_ids, strict=True):
        if (int(model.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT)
                or int(model.actuator_trnid[a, 0]) != int(j)):
            raise SkeletonError(f"{mjcf_path}: actuator {n!r} does not drive joint {n!r}")
    return _frozen(ids)


__all__ = ["RobotModel", "apply_joint_limits", "load_robot_model", "models_dir", "robot_spec"]
