"""``aer explore``'s worker renders each frame once (issue 16.1): the video's frames feed the
contact sheet and the strip; one renderer per worker across variants; each worker's threads
sized to its share of the cores; CPU seconds per phase in ``timing.json``. Kinematic
rehearsals of the wave scene, cut short, keep it cheap."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from aer_robot.sim.explore.variants import variants
from aer_robot.sim.explore.worker import (
    Settings,
    run_variant,
    strip_times,
    thread_env,
    thread_share,
)


@pytest.fixture(scope="module")
def wave() -> Any:
    from aer_robot.planning import plan_scene
    from aer_robot.sim.simulate import rehearse

    brep = plan_scene("wave", [], [], None)
    return rehearse(brep, brep.meta.get("robot_config") or brep.skeleton.robot, "kinematic",
                    end_s=2.0)


def test_the_thread_share_is_the_cores_over_the_workers(monkeypatch: pytest.MonkeyPatch
                                                         ) -> None:
    assert [thread_share(2, n) for n in (1, 2, 3, 4)] == [2, 1, 1, 1]
    assert [thread_share(8, n) for n in (1, 2, 3, 8, 16)] == [8, 4, 2, 1, 1]
    for name in ("LP_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                 "MKL_NUM_THREADS"):
        monkeypatch.delenv(name, raising=False)
    assert thread_env(4) == {"LP_NUM_THREADS": "4", "OMP_NUM_THREADS": "4",
                             "OPENBLAS_NUM_THREADS": "4", "MKL_NUM_THREADS": "4"}
    # a share of one core: llvmpipe rasterises in the worker's own thread
    assert thread_env(1)["LP_NUM_THREADS"] == "0" and thread_env(1)["OMP_NUM_THREADS"] == "1"
    monkeypatch.setenv("LP_NUM_THREADS", "3")  # the user's setting stands
    assert "LP_NUM_THREADS" not in thread_env(2)


def test_the_video_frames_feed_the_sheet_and_the_strip(wave: Any, tmp_path: Path) -> None:
    """A tapped frame is the frame the video rendered (a render of the same index, before
    the caption); the sheet's and the strip's picks are video frames, half a frame from the even
    spacing at most; a strip cut from a 640 x 480 frame matches one rendered at its size."""
    from aer_robot.sim.render import (
        FrameTap,
        contact_sheet_frames,
        fit_image,
        render_frames,
        video_frames,
        write_video,
    )

    r = wave
    shown = video_frames(r)
    assert shown.step == 2  # 50 Hz frames, a 25 fps video
    picks = strip_times(r, 6, shown)
    even = strip_times(r, 6)
    assert all(p in shown for p in picks)
    assert all(abs(p - e) <= 1 for p, e in zip(picks, even, strict=True))
    sheet = contact_sheet_frames(r, among=shown)
    assert len(sheet) == 12 and set(sheet) <= set(shown)
    tap = FrameTap(set(picks))
    seen: list[int] = []

    def both(f: int, img: np.ndarray) -> None:
        seen.append(f)
        tap(f, img)

    write_video(r, tmp_path / "v.mp4", on_frame=both, preset="veryfast",
                threads=1)
    assert seen == list(shown) and sorted(tap.images) == sorted(set(picks))
    again = next(render_frames(r, frames=[picks[2]])).astype(int)
    # uncaptioned, as rendered (llvmpipe may round a few pixels by 1 after other frames)
    off = np.abs(tap.images[picks[2]].astype(int) - again)
    assert off.max() <= 1 and np.count_nonzero(off) < 0.001 * off.size
    native = next(render_frames(r, width=160, height=200, frames=[picks[2]]))
    cut = fit_image(tap.images[picks[2]], 160, 200)
    assert cut.shape == native.shape == (200, 160, 3)
    # the same camera's view: a wrong crop (say the left 384 columns) is far off
    assert np.abs(cut.astype(int) - native.astype(int)).mean() < 4
    wrong = fit_image(np.ascontiguousarray(tap.images[picks[2]][:, :384]), 160, 200)
    assert np.abs(wrong.astype(int) - native.astype(int)).mean() > \
        2 * np.abs(cut.astype(int) - native.astype(int)).mean()
    # x264 ran with the preset and the thread count given (its settings are in the file)
    data = (tmp_path / "v.mp4").read_bytes()
    assert b"threads=1 " in data and b"subme=2" in data  # veryfast's subpel refinement


def test_a_worker_keeps_one_renderer_and_times_its_phases(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Two variants of one model in one process: one renderer (per model and size) serves
    both, every output is written, and timing.json holds each phase's CPU seconds."""
    from aer_robot.sim import render
    from aer_robot.sim.explore.worker import warm_up

    monkeypatch.setattr(render, "_KEEP", render._KEEP)  # as it was, after the test
    render._close_kept()
    warm_up()  # as a worker starts: keeps its renderers
    grid = variants("wave", ["none"], [], ["SetTension {* * * r_shoulder_*} ABS [50, 400]"])
    settings = Settings(scene="wave", out_dir=str(tmp_path), mode="kinematic", end_s=1.0,
                        threads=1)
    results = [run_variant(v, settings) for v in grid]
    assert [res.row["status"] for res in results] == ["ok", "ok"], results[0].row
    assert len(render._KEPT) == 1  # the video's renderer, kept: 640 x 480 of one model
    for res in results:
        for name in ("rehearsal.mp4", "contact_sheet.png", "strip.png", "report.html",
                     "plots/tracking.png", "timing.json"):
            assert name in res.files, name
        timing = json.loads(res.files["timing.json"])
        assert timing["threads"] == 1
        phases = timing["phases"]
        assert set(phases) == {"plan", "rehearse", "plots", "video", "sheet", "report_html",
                               "strip"}
        assert phases["video"]["cpu_s"] > 0 and phases["video"]["child_cpu_s"] > 0  # ffmpeg
        assert all(p["cpu_s"] >= 0 and p["wall_s"] >= 0 for p in phases.values())
    import imageio.v2 as imageio

    sheet = imageio.imread(results[0].files["contact_sheet.png"])
    strip = imageio.imread(results[0].files["strip.png"])
    assert sheet.shape[0] > 240 and strip.shape[:2] == (200, 6 * 160)
    render._close_kept()
    assert not render._KEPT


def test_workers_get_their_share_in_their_environment(tmp_path: Path) -> None:
    """The spawned workers see the thread variables of their share (2 workers on this
    machine's cores), and this process's environment is as it was."""
    from aer_robot.sim.explore.runner import default_workers, run_local
    from aer_robot.sim.explore.variants import Variant
    from aer_robot.sim.explore.worker import VariantResult

    before = dict(os.environ)
    got: list[VariantResult] = []

    def keep(_: Variant, res: VariantResult) -> None:
        got.append(res)

    grid = variants("wave", ["none", "old_man"], [], [])
    settings = Settings(scene="wave", out_dir=str(tmp_path), mode="kinematic", end_s=0.5,
                        report=False, video=False, grid=False)
    run_local(grid, settings, 2, keep)
    assert dict(os.environ) == before
    assert [r.row["status"] for r in got] == ["ok", "ok"]
    share = thread_share(default_workers(), 2)
    for res in got:
        timing = json.loads(res.files["timing.json"])
        assert timing["threads"] == share
        assert timing["env"]["OMP_NUM_THREADS"] == os.environ.get("OMP_NUM_THREADS",
                                                                   str(share))
        assert timing["env"]["LP_NUM_THREADS"] == os.environ.get(
            "LP_NUM_THREADS", str(share if share > 1 else 0))
