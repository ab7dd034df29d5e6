"""Reading a user's robot model (MJCF with its includes, or URDF) as an ``MjSpec`` (thesis 7.5).

The model is read where it lies and never written: what the project needs changed is changed
in the spec, at load time. Here: asset files are resolved (``package://`` paths of a URDF are
looked for beside the model and its parents), a mesh that cannot be found is replaced by a box
fitted to its link's inertia (or a capsule along the link's joint-to-joint segment when the
link has no inertia of its own), named in a warning; and :func:`model_files` lists every file
the model loads, so the robot hash covers them all (an edit of an ``<include>``d file or a
mesh changes the hash, docs/rehearsal.md).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import mujoco
import numpy as np

from aer_robot.errors import InputError, SourceLocation

URDF_SUFFIXES: Final = (".urdf",)
#: the smallest half-size of a replacement primitive (m)
MIN_HALF_M: Final = 0.004


@dataclass
class LoadedSpec:
    """A model file read into a spec, with what was done to make it compile."""

    spec: Any  # mujoco.MjSpec
    path: Path
    is_urdf: bool
    files: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    replaced_meshes: list[str] = field(default_factory=list)


def is_urdf(path: Path) -> bool:
    if path.suffix.lower() in URDF_SUFFIXES:
        return True
    try:
        head = path.read_text(encoding="utf-8", errors="replace")[:4000]
    except OSError:
        return False
    return "<robot" in head and "<mujoco" not in head


def _unreadable(path: Path, why: str) -> InputError:
    return InputError(SourceLocation(str(path)), why, "an MJCF or URDF robot model")


def _candidates(base: Path, name: str) -> list[Path]:
    """Where a model's asset file may lie: as written, relative to the model and its parents
    (a ``package://pkg/...`` path has its package name dropped or kept), then by file name."""
    raw = name
    for prefix in ("package://", "file://", "model://"):
        if raw.startswith(prefix):
            raw = raw[len(prefix):]
    rel = Path(raw)
    out = [rel] if rel.is_absolute() else []
    parts = rel.parts
    tails = [Path(*parts[i:]) for i in range(len(parts))] if parts else []
    for d in (base, *list(base.parents)[:3]):
        out += [d / t for t in tails]
    out.append(base / rel.name)
    return out


def resolve_asset(base: Path, name: str) -> Path | None:
    for c in _candidates(base, name):
        if c.is_file():
            return c.resolve()
    return None


def _includes(path: Path, top_dir: Path, seen: set[Path]) -> list[Path]:
    """The MJCF files an MJCF includes, recursively (paths relative to the top model's dir)."""
    out: list[Path] = []
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError):
        return out
    for inc in root.iter("include"):
        f = inc.get("file")
        if not f:
            continue
        p = (top_dir / f).resolve()
        if p in seen or not p.is_file():
            continue
        seen.add(p)
        out.append(p)
        out += _includes(p, top_dir, seen)
    return out


def _inertia_box(body: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Half sizes, position and orientation of the box with a link's mass and inertia."""
    mass = float(body.mass)
    if not body.explicitinertial or mass <= 0:
        return None
    quat = np.array(body.iquat, dtype=float)
    inertia = np.array(body.inertia, dtype=float)
    full = np.array(body.fullinertia, dtype=float)
    if np.all(np.isfinite(full)) and np.any(full != 0):
        # a URDF's full inertia: its principal axes give the box's frame
        ixx, iyy, izz, ixy, ixz, iyz = full
        tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        inertia, axes = np.linalg.eigh(tensor)
        if np.linalg.det(axes) < 0:
            axes[:, 0] = -axes[:, 0]
        mat_quat = np.zeros(4)
        mujoco.mju_mat2Quat(mat_quat, np.ascontiguousarray(axes).reshape(9))
        quat = mujoco_quat_mul(quat, mat_quat)
    if not np.all(inertia > 0):
        return None
    ix, iy, iz = inertia
    sq = 6.0 / mass * np.array([iy + iz - ix, ix + iz - iy, ix + iy - iz])
    half = np.sqrt(np.clip(sq, (2 * MIN_HALF_M) ** 2, None)) / 2.0
    return half, np.array(body.ipos, dtype=float), quat


def mujoco_quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    return out


def _replace_geom(geom: Any, body: Any) -> str:
    fitted = _inertia_box(body)
    geom.meshname = ""
    if fitted is not None:
        half, pos, quat = fitted
        geom.type = mujoco.mjtGeom.mjGEOM_BOX
        geom.size = half
        geom.pos = pos
        geom.quat = quat
        how = "a box fitted to the link's inertia"
    else:
        child = body.first_body()
        end = np.array(child.pos, dtype=float) if child is not None else np.array(
            [0.0, 0.0, -0.03])
        if float(np.linalg.norm(end)) < 2 * MIN_HALF_M:
            end = np.array([0.0, 0.0, -0.03])
        geom.type = mujoco.mjtGeom.mjGEOM_CAPSULE
        geom.fromto = np.concatenate([np.zeros(3), end])
        geom.size = np.array([0.012, 0.0, 0.0])
        how = "a capsule along the link's joint-to-joint segment"
    # a stand-in does not collide: only the soles the importer adds touch the floor
    geom.contype = 0
    geom.conaffinity = 0
    if geom.mass > 0:
        geom.mass = 0.0
    return how


def open_model(path: Path) -> LoadedSpec:
    """Read an MJCF (a scene that includes the robot is fine) or a URDF into a spec whose
    asset files are resolved or replaced; raises InputError when it cannot be parsed."""
    path = Path(path)
    if not path.is_file():
        raise InputError(SourceLocation(str(path)), "no such file",
                         "an MJCF or URDF robot model")
    urdf = is_urdf(path)
    try:
        if urdf:
            spec = mujoco.MjSpec.from_string(path.read_text(encoding="utf-8"))
        else:
            spec = mujoco.MjSpec.from_file(str(path))
    except (ValueError, UnicodeDecodeError) as exc:
        raise _unreadable(path, f"a model MuJoCo cannot read ({exc})") from None
    # stand-ins for missing meshes are visual: keep them
    spec.compiler.discardvisual = False
    loaded = LoadedSpec(spec=spec, path=path.resolve(), is_urdf=urdf, files=[path.resolve()])
    if not urdf:
        loaded.files += _includes(path, path.parent, {path.resolve()})
    base = path.parent
    compiler_dirs = {"mesh": spec.meshdir, "texture": spec.texturedir}
    replaced: dict[str, str] = {}
    for kind, items in (("mesh", list(spec.meshes)), ("hfield", list(spec.hfields)),
                        ("texture", list(spec.textures)), ("skin", list(spec.skins))):
        sub = compiler_dirs.get(kind, "") or ""
        for item in items:
            name = str(getattr(item, "file", "") or "")
            if not name:
                continue
            found = resolve_asset(base / sub, name) or resolve_asset(base, name)
            if found is not None:
                item.file = str(found)
                loaded.files.append(found)
                continue
            if kind == "mesh":
                replaced[item.name] = name
                spec.delete(item)
            elif kind == "texture":
                loaded.warnings.append(f"{path}: texture file {name!r} not found: left out")
                for mat in spec.materials:
                    if item.name in list(mat.textures):
                        mat.textures = ["" for _ in mat.textures]
                spec.delete(item)
            else:
                raise _unreadable(path, f"a {kind} file {name!r} that cannot be found")
    if replaced:
        for geom in list(spec.geoms):
            mesh = str(geom.meshname)
            if mesh in replaced:
                body = geom.parent
                how = _replace_geom(geom, body)
                loaded.replaced_meshes.append(mesh)
                loaded.warnings.append(
                    f"{path}: mesh {replaced[mesh]!r} (geom of link {body.name!r}) not found: "
                    f"replaced by {how}")
    loaded.files = sorted(set(loaded.files))
    return loaded


def model_files(path: Path) -> list[Path]:
    """Every file the model at ``path`` loads (itself, its includes, its assets found)."""
    return open_model(path).files


__all__ = ["LoadedSpec", "is_urdf", "model_files", "open_model", "resolve_asset"]
