"""Contact sheets of solved poses (thesis Figs 5.3, 5.6, 5.10, 5.12, 5.13 on the robot).

Renders each pose with ``mujoco.Renderer`` (off screen: set ``MUJOCO_GL=egl`` on a machine
without a display; shadows are switched off, which is both faster and clearer for
comparing shapes), marks targets with small red boxes as the thesis's figures do, and lays
the frames out in a grid with titles (matplotlib, Agg). ``python -m aer_robot.sim.shape.figures``
regenerates every image docs/shape.md shows.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from aer_robot.arrays import FloatArray
from aer_robot.sim.shape.body import ShapeBody


@dataclass
class Frame:
    """One pose to draw: full ``qpos``, a title, target points (world, m)."""

    qpos: FloatArray
    title: str = ""
    markers: list[FloatArray] = field(default_factory=list)


@dataclass(frozen=True)
class View:
    azimuth_deg: float = 150.0
    elevation_deg: float = -12.0
    distance_m: float = 1.25
    lookat: tuple[float, float, float] = (0.05, 0.0, 0.33)


FRONT = View(180.0, -8.0, 1.25)
SIDE = View(90.0, -8.0, 1.25)
THREE_QUARTER = View(145.0, -14.0, 1.3)


def render_frames(body: ShapeBody, frames: Sequence[Frame], view: View = THREE_QUARTER, *,
                  width: int = 320, height: int = 420) -> list[np.ndarray]:
    """RGB images (height, width, 3) of each frame."""
    m = body.model
    d = mujoco.MjData(m)
    renderer = mujoco.Renderer(m, height=height, width=width)
    cam = mujoco.MjvCamera()
    cam.type = int(mujoco.mjtCamera.mjCAMERA_FREE)
    cam.azimuth, cam.elevation, cam.distance = view.azimuth_deg, view.elevation_deg, view.distance_m
    cam.lookat[:] = view.lookat
    opt = mujoco.MjvOption()
    out = []
    try:
        for f in frames:
            d.qpos[:] = f.qpos
            mujoco.mj_kinematics(m, d)
            renderer.update_scene(d, cam, opt)
            scene = renderer.scene
            scene.flags[int(mujoco.mjtRndFlag.mjRND_SHADOW)] = 0
            for p in f.markers:
                if scene.ngeom >= scene.maxgeom:
                    break
                g = scene.geoms[scene.ngeom]
                mujoco.mjv_initGeom(g, int(mujoco.mjtGeom.mjGEOM_BOX), np.full(3, 0.012),
                                    np.asarray(p, dtype=np.float64), np.eye(3).reshape(9),
                                    np.array([0.9, 0.1, 0.1, 1.0], dtype=np.float32))
                scene.ngeom += 1
            out.append(np.array(renderer.render()))
    finally:
        renderer.close()
    return out


def contact_sheet(body: ShapeBody, frames: Sequence[Frame], path: str | Path, *,
                  title: str = "", cols: int | None = None, view: View = THREE_QUARTER,
                  width: int = 320, height: int = 420) -> Path:
    """Render the frames into one PNG with a title per frame; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    images = render_frames(body, frames, view, width=width, height=height)
    n = len(images)
    cols = cols or n
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(cols * width / 100, rows * height / 100 + 0.5),
                             dpi=100, squeeze=False)
    for k, ax in enumerate(axes.flat):
        ax.axis("off")
        if k < n:
            ax.imshow(images[k])
            ax.set_title(frames[k].title, fontsize=9)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p)
    plt.close(fig)
    return p


__all__ = ["FRONT", "SIDE", "THREE_QUARTER", "Frame", "View", "contact_sheet", "render_frames"]
