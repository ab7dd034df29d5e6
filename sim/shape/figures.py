"""The thesis's chapter 5 figures on the robot (docs/shape.md): which poses each image shows.

Fig 5.3 (spine classes), 5.6 (keen reach grid), 5.7 (keen reach intensities), 5.9 (low
target: stand or crouch), 5.10 (Alberts' posture range), 5.11 (reactions), 5.12 (strong
recoil intensities), 5.13 (four reach postures), 9.1 (the sketches' default postures).
Run ``MUJOCO_GL=egl python -m aer_robot.sim.shape.figures [DIR]`` to regenerate them.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from aer_robot.posture import load_posture
from aer_robot.properties.shape import posture_values
from aer_robot.shipped import configs_dir
from aer_robot.sim.shape.contact_sheet import (
    FRONT,
    SIDE,
    THREE_QUARTER,
    Frame,
    View,
    contact_sheet,
)
from aer_robot.sim.shape.solver import THESIS_HEIGHT_M, BodyShapeSolver, ShapeSpec

#: Fig 5.6's target grid in the thesis's metres: columns (lateral, + left), rows (height)
GRID_COLUMNS_M = (0.5, 0.3, 0.0, -0.3, -0.5)
GRID_ROWS_M = (1.2, 1.0, 0.8)
GRID_DEPTH_M = 0.5


def grid_targets(solver: BodyShapeSolver) -> list[tuple[str, np.ndarray]]:
    """Fig 5.6's targets scaled to the robot (robot world frame, m), row by row from the top.

    Columns at +-50, +-30 and 0 cm, rows 20 cm apart, at one depth, except that the top row's
    middle three move out (10 cm for the middle one, 5 cm for its neighbours) as the thesis
    did to keep the hand off the chest."""
    s = solver.body.height_m / THESIS_HEIGHT_M
    c = solver.centre_xy
    out = []
    for r in GRID_ROWS_M:
        for col in GRID_COLUMNS_M:
            depth = GRID_DEPTH_M
            if r == GRID_ROWS_M[0] and col == 0.0:
                depth += 0.10
            elif r == GRID_ROWS_M[0] and abs(col) == 0.3:
                depth += 0.05
            p = np.array([c[0] + depth * s, c[1] + col * s, r * s])
            out.append((f"{col * 100:+.0f} cm, {r:.1f} m", p))
    return out


def _reach_frame(solver: BodyShapeSolver, name: str, i: float, p: np.ndarray, title: str
                 ) -> Frame:
    """A solved reach with what the solver said about it in the title."""
    sol = solver.solve_shape_set(name, i, p)
    err = max(sol.reach_error_m.values(), default=0.0)
    notes = []
    if any("working range" in w for w in sol.warnings):
        notes.append("outside range")
    if err > 0.01:
        notes.append(f"{err * 100:.1f} cm short")
    return Frame(sol.qpos, title + (f" ({', '.join(notes)})" if notes else ""), [p])


def _posture(name: str) -> dict[str, float | str | bool]:
    return dict(posture_values(dict(load_posture(configs_dir() / "postures" / name).values)))


def make_all(out: Path, robot: str = "aer_humanoid") -> list[Path]:
    solver = BodyShapeSolver(robot)
    body = solver.body
    paths: list[Path] = []
    w, h = 250, 330

    # Fig 5.3: the five classes, coronal (front) and sagittal (side)
    frames = []
    for plane, key in (("CorClass", "CorAmp"), ("SagClass", "SagAmp")):
        for cls in ("LargeC", "SmallC", "LargeS", "SmallS", "Straight"):
            spec = ShapeSpec(values={plane: cls, key: 2.5})
            frames.append(Frame(solver.solve(spec).qpos, f"{plane[:3].lower()} {cls}"))
    cor = frames[:5]
    sag = frames[5:]
    paths.append(contact_sheet(body, cor, out / "shape_spine_coronal.png", view=FRONT,
                               title="Coronal shape classes, amplitude 2.5 (Fig 5.3)",
                               width=w, height=h))
    paths.append(contact_sheet(body, sag, out / "shape_spine_sagittal.png", view=SIDE,
                               title="Sagittal shape classes, amplitude 2.5", width=w, height=h))

    # Fig 5.10: Alberts' posture range
    frames = [Frame(solver.solve_shape_set("alberts", i).qpos, f"i = {i:+.2f}")
              for i in (-1.0, -0.5, 0.0, 0.5, 0.75, 1.0)]
    paths.append(contact_sheet(body, frames, out / "shape_posture_range.png",
                               view=View(100.0, -6.0, 1.3),
                               title="Alberts' posture range: soldier, neutral, old man "
                                     "(Table 5.6, Fig 5.10)", width=w, height=h))

    # Fig 5.12: strong recoil intensities, object ahead and to the left
    obj = np.array([0.28, 0.12, 0.45])
    frames = [Frame(solver.solve_shape_set("strong_recoil", i, obj).qpos, f"i = {i:.2f}", [obj])
              for i in (0.25, 0.5, 0.75, 1.0)]
    paths.append(contact_sheet(body, frames, out / "shape_recoil.png", view=THREE_QUARTER,
                               title="Strong recoil from the red object (Table 5.7, Fig 5.12)",
                               width=w, height=h))

    # Fig 5.11: four reactions to one object
    frames = [Frame(solver.solve_shape_set(n, 0.8, obj).qpos, t, [obj]) for n, t in
              (("recoil", "recoil (Large C)"), ("strong_recoil", "strong recoil"),
               ("interest_s", "interest (Large S)"), ("interest_c", "interest (Large C)"))]
    paths.append(contact_sheet(body, frames, out / "shape_reactions.png", view=THREE_QUARTER,
                               title="Reactions to an object, i = 0.8 (Fig 5.11)",
                               width=w, height=h))

    # Fig 5.13: four reach postures for one target
    tgt = np.array([0.22, -0.12, 0.42])
    frames = [_reach_frame(solver, n, i, tgt, t) for n, i, t in
              (("reach", 0.7, "default reach"), ("beauty_line", 0.8, "beauty line"),
               ("keen_reach", 0.7, "keen reach"), ("wary_reach", 0.8, "wary reach"))]
    paths.append(contact_sheet(body, frames, out / "shape_reach_postures.png",
                               view=View(118.0, -10.0, 1.3),
                               title="Four reach postures, one target (Fig 5.13)",
                               width=w, height=h))

    # Fig 5.6: the keen reach grid at i = 0.7
    frames = []
    for title, p in grid_targets(solver):
        frames.append(_reach_frame(solver, "keen_reach", 0.7, p, title))
    paths.append(contact_sheet(body, frames, out / "shape_keen_grid.png", cols=5, view=FRONT,
                               title="Keen reach, i = 0.7, Fig 5.6's grid scaled to the robot",
                               width=220, height=290))

    # Fig 5.7 and 5.9: intensities, a low target standing and crouching
    low = np.array([0.2, -0.1, 0.16])
    near = np.array([0.21, -0.1, 0.44])
    frames = [_reach_frame(solver, "keen_reach", i, near, f"keen i = {i:.1f}")
              for i in (0.1, 0.4, 0.7)]
    frames.append(_reach_frame(solver, "keen_reach", 0.7, low, "low: bend over"))
    frames.append(_reach_frame(solver, "keen_reach_crouch", 0.7, low, "low: crouch"))
    paths.append(contact_sheet(body, frames, out / "shape_keen_intensity.png", view=SIDE,
                               title="Keen reach at i = 0.1, 0.4, 0.7 (Fig 5.7); a low target "
                                     "(Fig 5.9)", width=w, height=h))

    # Fig 9.1: default postures of the sketches
    frames = [Frame(solver.solve(ShapeSpec()).qpos, "default")]
    for name, title in (("oldMan.shp", "old man"), ("energetic.shp", "energetic"),
                        ("dejected.shp", "dejected")):
        frames.append(Frame(solver.solve(ShapeSpec(default=_posture(name))).qpos, title))
    paths.append(contact_sheet(body, frames, out / "shape_sketch_postures.png",
                               view=View(125.0, -8.0, 1.3),
                               title="Default postures of the sketches (Tables 9.2, 9.4, 9.6, "
                                     "Fig 9.1)", width=w, height=h))

    # beauty line both ways
    frames = [Frame(solver.solve_shape_set("beauty_line", i).qpos, f"i = {i:+.1f}")
              for i in (-0.9, -0.5, 0.5, 0.9)]
    paths.append(contact_sheet(body, frames, out / "shape_beauty_line.png", view=FRONT,
                               title="Beauty line: the bent knee switches with the sign",
                               width=w, height=h))
    return paths


def _main(argv: Sequence[str] | None = None) -> int:
    os.environ.setdefault("MUJOCO_GL", "egl")
    out = Path(argv[0]) if argv else Path("docs/images")
    for p in make_all(out):
        print(p)
    return 0


if __name__ == "__main__":
    import sys

    raise SystemExit(_main(sys.argv[1:]))


__all__ = ["GRID_COLUMNS_M", "GRID_DEPTH_M", "GRID_ROWS_M", "grid_targets", "make_all"]
