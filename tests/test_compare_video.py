"""``aer compare``'s side-by-side video (thesis 9.3): each panel is captioned with its
variant and its validation verdict. The video is read back (imageio): the first frame's
caption band differs from the same frame rendered without captions, the picture below it
does not, and the video has a frame per 1/fps of the longest variant. Kinematic rehearsals
of the wave at a small size keep it cheap."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from aer_robot.planning import plan_scene
from aer_robot.sim.compare import Variant, compare

WIDTH, HEIGHT, FPS = 160, 200, 5.0


@pytest.fixture(scope="module")
def videos(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    variants = [Variant("base", plan_scene("wave", [], [], None)),
                Variant("sketch energetic", plan_scene("wave", ["energetic"], [], None))]
    out = tmp_path_factory.mktemp("compare")
    for name, caption in (("captioned", True), ("plain", False)):
        compare(variants, out / name, mode="kinematic", width=WIDTH, height=HEIGHT, fps=FPS,
                caption=caption)
    return out / "captioned", out / "plain"


def _frames(path: Path) -> list[np.ndarray]:
    import imageio.v2 as imageio

    with imageio.get_reader(str(path)) as reader:
        return [np.asarray(f, dtype=np.int16) for f in reader]


def test_each_panel_is_captioned_and_the_video_has_every_frame(
        videos: tuple[Path, Path]) -> None:
    captioned, plain = videos
    table = json.loads((captioned / "compare.json").read_text(encoding="utf-8"))
    assert [v["label"] for v in table["variants"]] == ["base", "sketch energetic"]
    assert all(isinstance(v["validated"], bool) for v in table["variants"])
    frames = _frames(captioned / "compare.mp4")
    longest_s = max(v["duration_s"] for v in table["variants"])
    assert len(frames) == np.arange(0.0, longest_s + 1e-9, 1.0 / FPS).size
    assert len(_frames(plain / "compare.mp4")) == len(frames)
    first, bare = frames[0], _frames(plain / "compare.mp4")[0]
    assert first.shape == (HEIGHT, 2 * WIDTH, 3)
    band = 2 * (HEIGHT // 24) + 8  # two caption lines (label, verdict) and their padding
    for k in range(2):  # each panel: its band is drawn, the picture under it is the same
        panel = np.s_[:, k * WIDTH:(k + 1) * WIDTH]
        top = np.abs(first[panel][:band] - bare[panel][:band]).mean()
        below = np.abs(first[panel][band + 8:] - bare[panel][band + 8:]).mean()
        assert top > 10.0, (k, top)
        assert below < 2.0, (k, below)
    # the labels differ in length: so do the panels' dark bands
    dark = [(first[:band, k * WIDTH:(k + 1) * WIDTH].sum(axis=2) < 200).sum()
            for k in range(2)]
    assert dark[1] > dark[0], dark
