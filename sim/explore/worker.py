"""One variant, planned, rehearsed and validated in a worker process (thesis 7.5, 9.3).

:func:`run_variant` (called by the local pool and by a Ray actor) writes ``ID.edits``, plans
the scene, rehearses and validates (``report.json``; with ``report`` the report directory,
with ``video`` the video) and the contact grid's row (``strip.png``, from the video's
frames: each frame is rendered once), and ``timing.json`` (CPU seconds per phase), all in
a scratch folder returned as bytes with the results row: a Ray worker needs no shared
folder. A variant that cannot be planned or rehearsed comes back as a row with its error.
"""

from __future__ import annotations

import json
import os
import resource
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from aer_robot.errors import AerError
from aer_robot.sim.explore.variants import NONE, Variant

#: the metrics columns of results.csv, in order (units in the names)
METRICS: tuple[str, ...] = (
    "plan_duration_s", "duration_s", "range_mean_rad", "range_max_rad", "peak_speed_rad_s",
    "peak_torque_nm", "mean_tension_nm_per_rad", "min_balance_margin_m", "tracking_rms_rad",
    "tracking_max_rad", "wall_time_s",
)


@dataclass(frozen=True)
class Settings:
    """How every variant of one exploration is rehearsed and what is written for it."""

    scene: str
    out_dir: str = "."  # the --out folder as given: error messages name files in it
    robot: str | None = None
    mode: str = "dynamic"
    ground: str = "floor"
    actuator: str = "antagonistic"
    balance: bool = True
    end_s: float | None = None
    report: bool = True
    video: bool = True
    grid: bool = True
    grid_columns: int = 6
    thumb_width: int = 160
    thumb_height: int = 200
    threads: int = 1  # the cores of this worker's share: x264's and llvmpipe's threads


#: x264's preset for the variants' videos: at their CRF 15, ``veryfast`` costs about 0.4 of
#: the default ``medium``'s CPU for a file no larger and 0.5 dB less PSNR (42.2 dB)
VIDEO_PRESET = "veryfast"
#: the environment variables that size the thread pools a worker's libraries start
THREAD_VARIABLES = ("LP_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                    "MKL_NUM_THREADS")


def thread_share(cores: int, workers: int) -> int:
    """The cores each of ``workers`` workers may keep busy: ``cores // workers``, at least 1
    (a worker's own thread plus its renderer's and encoder's threads stay within it)."""
    return max(1, cores // max(1, workers))


def thread_env(threads: int) -> dict[str, str]:
    """The variables that size a worker's thread pools to ``threads`` cores (a variable
    the user set keeps its value): Mesa's llvmpipe rasterises on
    ``LP_NUM_THREADS`` threads (0: in the calling thread, for a share of one core), OpenMP
    and the BLAS libraries on ``threads``."""
    env = {name: str(threads) for name in THREAD_VARIABLES}
    env["LP_NUM_THREADS"] = str(threads if threads > 1 else 0)
    return {k: v for k, v in env.items() if k not in os.environ}


@dataclass
class PhaseClock:
    """CPU seconds per phase of one variant: the worker's own (its threads included: the
    renderer's) and its children's (ffmpeg, once it has exited), and wall seconds."""

    phases: dict[str, dict[str, float]] = field(default_factory=dict)
    _name: str | None = None
    _start: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @staticmethod
    def _now() -> tuple[float, float, float]:
        me = resource.getrusage(resource.RUSAGE_SELF)
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return (me.ru_utime + me.ru_stime, kids.ru_utime + kids.ru_stime, time.perf_counter())

    def __call__(self, name: str | None) -> None:
        """End the running phase and start ``name`` (None: just end)."""
        now = self._now()
        if self._name is not None:
            done = self.phases.setdefault(self._name, {"cpu_s": 0.0, "child_cpu_s": 0.0,
                                                       "wall_s": 0.0})
            for key, a, b in zip(("cpu_s", "child_cpu_s", "wall_s"), self._start, now,
                                 strict=True):
                done[key] += b - a
        self._name, self._start = name, now


@dataclass(frozen=True)
class VariantResult:
    """A finished variant: its results row and its files (path under its folder -> bytes)."""

    row: dict[str, Any]
    files: dict[str, bytes]


def base_row(variant: Variant) -> dict[str, Any]:
    """The columns that say which variant a row is."""
    return {
        "variant": variant.id,
        "sketch": Path(variant.sketch).stem if variant.sketch and Path(variant.sketch).is_file()
        else (variant.sketch or NONE),
        "edits": Path(variant.edits).name if variant.edits else NONE,
        "vary": "; ".join(v.line(val) for v, val in variant.vary),
        **{f"vary{i + 1}": val for i, (_, val) in enumerate(variant.vary)},
    }


def failed(variant: Variant, error: str) -> VariantResult:
    """The row of a variant that failed (planning, rehearsal or its worker)."""
    row = {**base_row(variant), "status": "failed", "validated": "", "error": error}
    return VariantResult(row, {variant.edits_name: variant.edits_text.encode("utf-8")})


def warm_up(threads: int | None = None) -> None:
    """Import what every variant needs, once per worker process, and keep its renderers
    open across variants; with ``threads``, size its thread pools (:func:`thread_env`;
    before any GL context is made, so llvmpipe reads it)."""
    if threads is not None:
        os.environ.update(thread_env(threads))
    import aer_robot.sim.balance_control
    import aer_robot.sim.render
    import aer_robot.sim.report_html
    import aer_robot.sim.simulate
    import aer_robot.sim.validate

    aer_robot.sim.render.keep_renderers()


def run_variant(variant: Variant, settings: Settings) -> VariantResult:
    """Plan, rehearse and validate one variant (an error of our own is a failed row)."""
    with tempfile.TemporaryDirectory(prefix=f"aer-explore-{variant.id}-") as tmp:
        folder = Path(tmp)
        try:
            row = _run(variant, settings, folder)
        except AerError as exc:  # name the file as it will be kept, not the scratch copy
            kept = Path(settings.out_dir) / "variants" / variant.id
            return failed(variant, f"error: {str(exc).replace(str(folder), str(kept))}")
        files = {p.relative_to(folder).as_posix(): p.read_bytes()
                 for p in sorted(folder.rglob("*")) if p.is_file()}
    return VariantResult(row, files)


def _run(variant: Variant, s: Settings, folder: Path) -> dict[str, Any]:
    from aer_robot.planning import plan_scene
    from aer_robot.sim.balance_control import balance_controllers
    from aer_robot.sim.simulate import rehearse
    from aer_robot.sim.validate import validate

    clock = PhaseClock()
    clock("plan")
    edits = folder / variant.edits_name
    edits.write_text(variant.edits_text, encoding="utf-8")
    t0 = time.perf_counter()
    brep = plan_scene(s.scene, [variant.sketch] if variant.sketch else [], [str(edits)],
                      s.robot)
    (folder / "plan.json").write_text(brep.dumps(), encoding="utf-8")
    clock("rehearse")
    robot = brep.meta.get("robot_config") or brep.skeleton.robot
    controllers = balance_controllers(brep, robot, s.mode, s.ground) if s.balance else []
    end_s = None if s.end_s is None else min(s.end_s, brep.duration_s)
    rehearsal = rehearse(brep, robot, s.mode, ground=s.ground, actuator=s.actuator,
                         controllers=controllers, end_s=end_s)
    report = validate(rehearsal)
    (folder / "report.json").write_text(report.dumps(), encoding="utf-8")
    from aer_robot.sim.render import FrameTap, video_frames

    # the strip's frames come from the video's (the nearest of them) as it renders them
    tap = (FrameTap(set(strip_times(rehearsal, s.grid_columns, video_frames(rehearsal))))
           if s.grid and s.video else None)
    if s.report:
        from aer_robot.sim.render import write_report_dir
        from aer_robot.sim.report_html import write_report_html

        # with the plan: the video's action captions and the sheet's title; with the
        # rehearsal: the page's joint plots on the video's time (as aer rehearse -o)
        paths = write_report_dir(rehearsal, report, folder, video=s.video, brep=brep, tap=tap,
                                 preset=VIDEO_PRESET, threads=s.threads, mark=clock)
        clock("report_html")
        write_report_html(folder, report.to_json(), brep, paths, rehearsal)
    elif s.video:
        from aer_robot.sim.render import write_video

        clock("video")
        write_video(rehearsal, folder / "rehearsal.mp4", on_frame=tap, preset=VIDEO_PRESET,
                    threads=s.threads)
    if s.grid:
        clock("strip")
        _write_strip(rehearsal, s, folder / "strip.png", tap)
    clock(None)
    (folder / "timing.json").write_text(json.dumps(
        {"threads": s.threads, "env": {k: os.environ.get(k, "") for k in THREAD_VARIABLES},
         "phases": clock.phases}, indent=1), encoding="utf-8")
    worst, detail = _worst(report)
    return {**base_row(variant), "status": "ok", "validated": report.validated,
            "worst_check": worst, "worst_detail": detail, "plan_hash": report.plan_hash,
            **metrics(rehearsal, report, brep.duration_s, time.perf_counter() - t0),
            "error": ""}


def _worst(report: Any) -> tuple[str, str]:
    """The failing error check, else the first warning, else ``none``."""
    bad = [c for c in report.checks if c.applicable and not c.ok]
    bad.sort(key=lambda c: c.severity != "error")
    return (bad[0].name, bad[0].message) if bad else (NONE, "")


def metrics(r: Any, report: Any, plan_duration_s: float, wall_s: float) -> dict[str, Any]:
    """The metrics of a rehearsal over the joints its plan moves (results.csv)."""
    moving = np.nonzero(np.ptp(r.q_plan_rad, axis=0) > 1e-3)[0]
    q = np.asarray(r.q_rad)[:, moving]
    err = q - np.asarray(r.q_plan_rad)[:, moving]
    dt = np.diff(r.t_s)
    speed = np.abs(np.diff(q, axis=0)) / np.where(dt > 0, dt, 1.0)[:, None]
    torque = np.abs(np.asarray(r.torque_applied_nm)[:, moving])
    rng = q.max(axis=0) - q.min(axis=0) if q.size else np.zeros(1)
    margin = report.metrics.get("min_balance_margin_m")
    return {
        "plan_duration_s": plan_duration_s, "duration_s": r.duration_s,
        "range_mean_rad": float(np.mean(rng)), "range_max_rad": float(np.max(rng)),
        "peak_speed_rad_s": float(speed.max()) if speed.size else 0.0,
        "peak_torque_nm": float(np.nanmax(torque)) if np.isfinite(torque).any() else None,
        "mean_tension_nm_per_rad": float(np.mean(r.tension[:, moving])) if q.size else 0.0,
        "min_balance_margin_m": margin,
        "tracking_rms_rad": float(np.sqrt(np.mean(err**2))) if err.size else 0.0,
        "tracking_max_rad": float(np.max(np.abs(err))) if err.size else 0.0,
        "wall_time_s": wall_s,
    }


def strip_times(r: Any, columns: int, among: range | None = None) -> list[int]:
    """The frames of the contact grid: the same fractions of each variant's length, so the
    same action lines up when a sketch stretches the timing (as ``aer compare``); each
    moved to the nearest of ``among`` (the video's frames) if given."""
    from aer_robot.sim.render import nearest_frames

    n = int(r.frame_t_s.size)
    picks = [round(float(f) * (n - 1)) for f in np.linspace(0.0, 1.0, columns)]
    return picks if among is None else nearest_frames(picks, among)


def _write_strip(r: Any, s: Settings, path: Path, tap: Any | None) -> None:
    import imageio.v2 as imageio

    from aer_robot.sim.render import fit_image, render_frames, video_frames

    if tap is not None:  # the video rendered them: scale them down
        picks = strip_times(r, s.grid_columns, video_frames(r))
        frames = [fit_image(tap.images[f], s.thumb_width, s.thumb_height) for f in picks]
    else:
        frames = list(render_frames(r, width=s.thumb_width, height=s.thumb_height,
                                    frames=strip_times(r, s.grid_columns)))
    imageio.imwrite(path, np.hstack(frames))


__all__ = ["METRICS", "THREAD_VARIABLES", "VIDEO_PRESET", "PhaseClock", "Settings",
           "VariantResult", "base_row", "failed", "metrics", "run_variant", "strip_times",
           "thread_env", "thread_share", "warm_up"]
