"""Side-by-side comparison of one scene under several sketches or edit sets (thesis 9.3).

The thesis's exploration workflow is to switch character sketches and compare (Fig 9.2).
:func:`compare` rehearses each variant, writes one video with the variants side by side in
time (each panel captioned with its variant and its validation verdict), one contact sheet
(a row per variant at the same moments, scaled to each variant's length so the same action
lines up), and a table of the key differences: timing (length), extent (joint range
actually performed), speed and tension.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aer_robot.brep import BRep
from aer_robot.sim.errors import SimError
from aer_robot.sim.rehearsal import Rehearsal
from aer_robot.sim.render import caption_font, overlay_text, render_frames
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.validate import validate


@dataclass(frozen=True)
class Variant:
    label: str
    brep: BRep


@dataclass(frozen=True)
class VariantMetrics:
    label: str
    duration_s: float
    range_rad: float  # mean over moving joints of the performed range of motion
    peak_speed_rad_s: float  # mean over moving joints of the peak joint speed
    mean_tension_nm_per_rad: float  # over moving joints and time
    tracking_rms_rad: float

    def row(self) -> list[str]:
        return [self.label, f"{self.duration_s:.2f}", f"{self.range_rad:.3f}",
                f"{self.peak_speed_rad_s:.2f}", f"{self.mean_tension_nm_per_rad:.2f}",
                f"{self.tracking_rms_rad:.3f}"]


HEADER = ["variant", "length (s)", "mean range (rad)", "mean peak speed (rad/s)",
          "mean tension (N.m/rad)", "tracking RMS (rad)"]


def metrics(label: str, r: Rehearsal, moving: np.ndarray) -> VariantMetrics:
    q = r.q_rad[:, moving]
    dt = np.diff(r.t_s)
    speed = np.abs(np.diff(q, axis=0)) / np.where(dt > 0, dt, 1.0)[:, None]
    err = r.q_rad[:, moving] - r.q_plan_rad[:, moving]
    return VariantMetrics(
        label=label, duration_s=r.duration_s,
        range_rad=float(np.mean(q.max(axis=0) - q.min(axis=0))),
        peak_speed_rad_s=float(np.mean(speed.max(axis=0))) if speed.size else 0.0,
        mean_tension_nm_per_rad=float(np.mean(r.tension[:, moving])),
        tracking_rms_rad=float(np.sqrt(np.mean(err**2))),
    )


def compare(variants: Sequence[Variant], out_dir: Path, *, robot: str | None = None,
            mode: str = "kinematic", video: bool = True, columns: int = 6,
            width: int = 320, height: int = 400, fps: float = 20.0, caption: bool = True,
            on_progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Rehearse and validate each variant; write compare.mp4 (with ``caption`` each panel
    names its variant and verdict), compare_sheet.png and compare.json/.md. ``on_progress``
    hears a line before each rehearsal and rendering and each file's path as it is
    written."""
    say = on_progress or (lambda _text: None)
    if len(variants) < 2:
        raise SimError("compare needs at least two variants (e.g. two --sketch options)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rehearsals = []
    for k, v in enumerate(variants, 1):
        say(f"rehearsing variant {k}/{len(variants)} ({mode}): {v.label} ...")
        rehearsals.append(rehearse(v.brep, robot or v.brep.skeleton.robot, mode,
                                   progress=False))
    base_q = rehearsals[0].q_plan_rad
    moving = np.nonzero(np.ptp(base_q, axis=0) > 1e-3)[0]
    for r in rehearsals[1:]:
        moving = np.union1d(moving, np.nonzero(np.ptp(r.q_plan_rad, axis=0) > 1e-3)[0])
    table = [metrics(v.label, r, moving) for v, r in zip(variants, rehearsals, strict=True)]
    validated = [bool(validate(r).validated) for r in rehearsals]
    paths: dict[str, Any] = {}

    # contact sheet: a row per variant at the same fractions of each one's length
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    say("rendering the contact sheet ...")
    fracs = np.linspace(0.0, 1.0, columns)
    fig, axes = plt.subplots(len(variants), columns,
                             figsize=(columns * 1.9, len(variants) * 2.5), squeeze=False)
    for row, (v, r) in enumerate(zip(variants, rehearsals, strict=True)):
        idx = [round(float(f) * (r.frame_t_s.size - 1)) for f in fracs]
        for col, img in enumerate(render_frames(r, width=width, height=height, frames=idx)):
            ax = axes[row][col]
            ax.imshow(img)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(f"{r.frame_t_s[idx[col]]:.1f} s", fontsize=8)
            if col == 0:
                ax.set_ylabel(v.label, fontsize=9)
    fig.suptitle("same moments of the performance (fractions of each variant's length)",
                 fontsize=9)
    fig.tight_layout()
    paths["contact_sheet"] = out / "compare_sheet.png"
    fig.savefig(paths["contact_sheet"], dpi=90)
    plt.close(fig)
    say(f"wrote {paths['contact_sheet']}")

    if video:
        import imageio.v2 as imageio

        say(f"rendering the side-by-side video of {len(variants)} variants ...")
        total = max(r.duration_s for r in rehearsals)
        times = np.arange(0.0, total + 1e-9, 1.0 / fps)
        streams = []
        font = caption_font(height) if caption else None
        for v, r, ok in zip(variants, rehearsals, validated, strict=True):
            at = np.clip(np.searchsorted(r.frame_t_s, times), 0, r.frame_t_s.size - 1)
            frames = render_frames(r, width=width, height=height, frames=[int(i) for i in at])
            lines = [v.label, "validated" if ok else "NOT VALIDATED"]
            streams.append([img if font is None else overlay_text(img, lines, font)
                            for img in frames])
        paths["video"] = out / "compare.mp4"
        writer = imageio.get_writer(str(paths["video"]), fps=fps, codec="libx264",
                                    quality=7, macro_block_size=8)
        try:
            for k in range(times.size):
                writer.append_data(np.hstack([s[k] for s in streams]))
        finally:
            writer.close()
        say(f"wrote {paths['video']}")

    md = ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    md += ["| " + " | ".join(m.row()) + " |" for m in table]
    paths["table"] = out / "compare.md"
    paths["table"].write_text("\n".join(md) + "\n", encoding="utf-8")
    data = {"mode": mode,
            "variants": [{**m.__dict__, "validated": ok}
                         for m, ok in zip(table, validated, strict=True)],
            "moving_joints": [rehearsals[0].dof_names[i] for i in moving]}
    paths["json"] = out / "compare.json"
    paths["json"].write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    say(f"wrote {paths['table']}")
    say(f"wrote {paths['json']}")
    return {"table": table, "paths": paths, "markdown": "\n".join(md)}
