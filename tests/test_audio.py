"""Play to music (issue 15.4): a scene's audio, its beats, the beat lock, the video's audio
track and the report's waveform. Test audio is generated here (click tracks at a known
tempo and offset), never committed."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest
from numpy.typing import NDArray

from aer_robot.audio import detect_beats, load_audio, write_wav
from aer_robot.cli import main
from aer_robot.errors import InputError
from aer_robot.formats.scene import format_scene, parse_scene
from aer_robot.mpi import Planner
from aer_robot.scene import load_scene, shipped_registry

TOLERANCE_S = 0.020  # the brief: detected beats within 20 ms of the clicks
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def click_track(bpm: float, first_s: float, duration_s: float, rate_hz: int,
                noise: float = 0.01, seed: int = 0) -> tuple[NDArray[np.float64],
                                                           NDArray[np.float64]]:
    """Decaying 1.5 kHz clicks every beat from ``first_s`` over low noise; (samples, click
    times)."""
    n = int(duration_s * rate_hz)
    x = np.random.default_rng(seed).normal(0.0, noise, n)
    clicks = np.arange(first_s, duration_s - 0.05, 60.0 / bpm)
    t = np.arange(int(0.02 * rate_hz)) / rate_hz
    burst = np.sin(2 * np.pi * 1500.0 * t) * np.exp(-t / 0.004)
    for c in clicks:
        i = round(c * rate_hz)
        x[i:i + burst.size] += 0.8 * burst[:n - i]
    return x, clicks


def write_raw_wav(path: Path, frames: NDArray[np.float64], rate_hz: int, tag: int,
                  bits: int) -> Path:
    """A WAV the standard library cannot write (24-bit PCM, float): the RIFF by hand."""
    ch = frames.shape[1]
    if tag == 3:
        data = frames.astype(f"<f{bits // 8}").tobytes()
    else:  # 24-bit PCM
        v = np.round(np.clip(frames, -1, 1) * (2 ** 23 - 1)).astype("<i4").reshape(-1)
        data = np.stack([v & 0xFF, (v >> 8) & 0xFF, (v >> 16) & 0xFF], axis=1
                        ).astype(np.uint8).tobytes()
    block = ch * bits // 8
    fmt = (tag.to_bytes(2, "little") + ch.to_bytes(2, "little") + rate_hz.to_bytes(4, "little")
           + (rate_hz * block).to_bytes(4, "little") + block.to_bytes(2, "little")
           + bits.to_bytes(2, "little"))
    body = (b"WAVE" + b"fmt " + len(fmt).to_bytes(4, "little") + fmt + b"data"
            + len(data).to_bytes(4, "little") + data)
    path.write_bytes(b"RIFF" + len(body).to_bytes(4, "little") + body)
    return path


@pytest.mark.parametrize(("bpm", "first_s", "rate_hz", "offset_s"), [
    (120.0, 0.30, 22050, 0.0),
    (120.0, 0.30, 44100, 0.75),
    (97.0, 1.37, 44100, 0.5),
    (150.0, 0.11, 16000, -0.2),
    (72.0, 0.05, 48000, 0.0),
])
def test_click_track_beats_within_20_ms(tmp_path: Path, bpm: float, first_s: float,
                                        rate_hz: int, offset_s: float) -> None:
    x, clicks = click_track(bpm, first_s, 10.0, rate_hz)
    clip = load_audio(write_wav(tmp_path / "clicks.wav", x, rate_hz), offset_s)
    beats = detect_beats(clip)
    expected = clicks + offset_s
    expected = expected[expected >= 0.0]  # a negative offset skips the file's start
    assert beats.tempo_bpm == pytest.approx(bpm, rel=0.01)
    got = np.array(beats.times_s)
    assert got.size == expected.size, (got, expected)
    assert np.max(np.abs(got - expected)) < TOLERANCE_S


def test_wav_formats_read_alike(tmp_path: Path) -> None:
    """16-bit (stdlib writer), 24-bit PCM and 32/64-bit float stereo WAVs decode to the same
    samples and the same beats."""
    x, clicks = click_track(110.0, 0.2, 6.0, 22050)
    stereo = np.stack([x, 0.5 * x], axis=1)
    files = [write_wav(tmp_path / "s16.wav", stereo, 22050),
             write_raw_wav(tmp_path / "s24.wav", stereo, 22050, 1, 24),
             write_raw_wav(tmp_path / "f32.wav", stereo, 22050, 3, 32),
             write_raw_wav(tmp_path / "f64.wav", stereo, 22050, 3, 64)]
    clips = [load_audio(f) for f in files]
    for c in clips:
        assert c.channels == 2 and c.rate_hz == 22050 and c.samples.shape[0] == x.size
        assert np.max(np.abs(c.samples[:, 1] - 0.5 * np.clip(x, -1, 1))) < 1e-4
        got = np.array(detect_beats(c).times_s)
        assert got.size == clicks.size and np.max(np.abs(got - clicks)) < TOLERANCE_S


def test_other_formats_decode_through_ffmpeg(tmp_path: Path) -> None:
    x, clicks = click_track(120.0, 0.4, 6.0, 44100)
    wav = write_wav(tmp_path / "c.wav", x, 44100)
    flac = tmp_path / "c.flac"
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-y", "-i",
                    str(wav), str(flac)], check=True)
    clip = load_audio(flac)
    assert clip.rate_hz == 44100 and clip.channels == 1
    got = np.array(detect_beats(clip).times_s)
    assert got.size == clicks.size and np.max(np.abs(got - clicks)) < TOLERANCE_S


def test_bad_audio_files_are_input_errors(tmp_path: Path) -> None:
    junk = tmp_path / "junk.wav"
    junk.write_bytes(b"RIFF\x10\x00\x00\x00WAVEjunk")
    with pytest.raises(InputError, match=r"junk\.wav.*no 'data' chunk"):
        load_audio(junk)
    odd = write_raw_wav(tmp_path / "f16.wav", np.zeros((10, 1)), 8000, 3, 32)
    data = bytearray(odd.read_bytes())
    data[34:36] = (16).to_bytes(2, "little")  # float of 16 bits: not a format we read
    odd.write_bytes(bytes(data))
    with pytest.raises(InputError, match="float of 16 bits is not read"):
        load_audio(odd)
    text = tmp_path / "notes.txt"
    text.write_text("not audio\n")
    with pytest.raises(InputError, match="no audio stream"):
        load_audio(text)


def test_window_places_the_file_at_its_offset() -> None:
    from aer_robot.audio import AudioClip

    samples = np.zeros((1000, 1), dtype=np.float32)
    samples[250] = 1.0  # file time 0.25 s at 1 kHz
    clip = AudioClip(samples, 1000, "x.wav", offset_s=0.5)
    w = clip.window(0.0, 2.0)
    assert w.shape == (2000, 1) and int(np.argmax(w[:, 0])) == 750  # plan time 0.75 s
    assert int(np.argmax(clip.window(0.7, 0.8)[:, 0])) == 50
    negative = AudioClip(samples, 1000, "x.wav", offset_s=-0.2)
    assert int(np.argmax(negative.window(0.0, 1.0)[:, 0])) == 50


# ---- the scene line and the beat lock --------------------------------------------------


def test_audio_line_parses_and_round_trips() -> None:
    node = parse_scene("audio music.wav offset -0.25\ntrack a\n  0 wave\n", "s.scene")
    assert node.audio is not None and node.audio.file.text == "music.wav"
    assert node.audio.offset_s == -0.25
    again = parse_scene(format_scene(node), "s.scene")
    assert again.audio is not None and again.audio.offset_s == -0.25
    assert parse_scene("audio m.wav\n", "s.scene").audio.offset_s == 0.0  # type: ignore[union-attr]


@pytest.mark.parametrize(("text", "message"), [
    ("audio a.wav\naudio b.wav\n", "s.scene:2:1: .*second 'audio' line"),
    ("audio a.wav at 2\n", "s.scene:1:13: .*'offset' or the end of the line"),
    ("audio a.wav offset\n", "s.scene:1:19: .*offset in seconds"),
    ("audio a.wav offset soon\n", "s.scene:1:20: .*a number for the offset"),
    ("audio\n", "s.scene:1:6: .*'audio FILE \\[offset S\\]'"),
])
def test_bad_audio_lines(text: str, message: str) -> None:
    with pytest.raises(InputError, match=message):
        parse_scene(text, "s.scene")


def music_scene(folder: Path, *, offset_s: float = 0.2, lock: bool = True,
                bpm: float = 120.0) -> tuple[Path, NDArray[np.float64]]:
    """A scene dancing twist_hips to a generated click track; (scene, clicks in plan
    time)."""
    folder.mkdir(parents=True, exist_ok=True)
    x, clicks = click_track(bpm, 0.3, 8.0, 22050)
    write_wav(folder / "clicks.wav", x, 22050)
    lock_line = "set beat_lock on\n" if lock else ""
    scene = folder / "dance.scene"
    scene.write_text(f"robot aer_humanoid\naudio clicks.wav offset {offset_s}\n{lock_line}"
                     "track body\n  0.0 twist_hips\n", encoding="utf-8")
    return scene, clicks + offset_s


def test_beat_lock_puts_every_pose_on_a_click(tmp_path: Path) -> None:
    scene, clicks = music_scene(tmp_path, bpm=100.0)
    inputs = load_scene(scene)
    assert inputs.meta["audio"]["file"] == "clicks.wav"
    assert inputs.meta["audio"]["tempo_bpm"] == pytest.approx(100.0, rel=0.01)
    brep = Planner(shipped_registry()).plan(inputs)
    starts = sorted({e.start_s for e in brep.tracks["abdomen_yaw"]})
    # twist_hips: 2 cycles of 2 poses, one beat each; the first starts on the beat
    # nearest its script start (0 s), the first click at 0.5 s
    assert len(starts) == 4
    assert np.max(np.abs(np.array(starts) - clicks[:4])) < TOLERANCE_S
    first = brep.tracks["abdomen_yaw"][0]
    # the provenance names the scene's beat_lock line (SyncToBeats' poses, "(beats)")
    assert any(p.channel == "scene:dance.scene" and p.level.endswith("(beats)")
               for p in first.provenance["duration_s"])
    # without the lock the poses keep the action's own 0.5 s and start at 0
    plain, _ = music_scene(tmp_path / "plain", bpm=100.0, lock=False)
    unlocked = Planner(shipped_registry()).plan(load_scene(plain))
    assert unlocked.tracks["abdomen_yaw"][0].start_s == pytest.approx(0.0)


def test_beat_lock_without_audio_is_bad_input(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "mute.scene"
    scene.write_text("set beat_lock on\ntrack body\n  0.0 twist_hips\n", encoding="utf-8")
    assert main(["plan", str(scene), "-o", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err
    assert "mute.scene:1:" in err and "without audio" in err
    edits = tmp_path / "beats.edits"
    edits.write_text("SyncToBeats {twist_hips}\n", encoding="utf-8")
    scene.write_text("track body\n  0.0 twist_hips\n", encoding="utf-8")
    assert main(["plan", str(scene), "--edits", str(edits), "-o", str(tmp_path / "p.json")]) == 2
    assert "beats.edits:1:" in capsys.readouterr().err


def test_missing_audio_file_names_the_scene_line(tmp_path: Path,
                                                 capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "gone.scene"
    scene.write_text("track body\n  0.0 twist_hips\naudio gone.wav\n", encoding="utf-8")
    assert main(["plan", str(scene), "-o", str(tmp_path / "p.json")]) == 2
    err = capsys.readouterr().err
    assert "gone.scene:3:7" in err and "no audio file 'gone.wav'" in err


# ---- the video's audio track and the report's waveform ---------------------------------


@pytest.fixture(scope="module")
def music_report(tmp_path_factory: pytest.TempPathFactory
                 ) -> tuple[Path, NDArray[np.float64]]:
    """``aer rehearse -o`` of the click-track dance: (report folder, clicks in plan time)."""
    tmp = tmp_path_factory.mktemp("music")
    scene, clicks = music_scene(tmp / "scene")
    out = tmp / "out"
    rc = main(["rehearse", str(scene), "--mode", "kinematic", "-o", str(out), "--no-progress",
               "--size", "160x120"])
    assert rc in (0, 1)
    return out, clicks


def test_rehearsal_video_carries_the_audio_and_the_page_its_waveform(
        music_report: tuple[Path, NDArray[np.float64]]) -> None:
    out, clicks = music_report
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i",
                            str(out / "rehearsal.mp4")], capture_output=True, text=True)
    assert "Video: h264" in probe.stderr
    assert re.search(r"Audio: aac.*22050 Hz", probe.stderr), probe.stderr
    # the page's last plot row is the waveform, with the detected beats, on plan time
    page = (out / "report.html").read_text(encoding="utf-8")
    m = re.search(r"id=.time-data.[^>]*>(.*?)</script>", page, re.S)
    assert m is not None
    data = json.loads(m.group(1))
    wave = data["plots"][-1]
    assert wave["id"] == "audio" and wave["kind"] == "line"
    assert len(wave["t"]) == 400 and wave["t"][0] >= data["t_start_s"]
    t_end = data["t_end_s"] - TOLERANCE_S  # a click at the very end may fall either side
    beats = np.array([b for b in wave["beats_s"] if b <= t_end])
    in_view = clicks[(clicks >= data["t_start_s"]) & (clicks <= t_end)]
    assert beats.size == in_view.size and np.max(np.abs(beats - in_view)) < TOLERANCE_S
    peak = np.array(wave["series"][0]["y"])
    t = np.array(wave["t"])
    # loud at a click, quiet between (the envelope follows the sound, not a constant)
    at_click = peak[(t >= in_view[0]) & (t <= in_view[0] + 0.015)].max()
    between = peak[(t >= in_view[0] + 0.2) & (t <= in_view[0] + 0.3)].max()
    assert at_click > 0.3 and between < 0.1


@pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"),
                    reason="needs Debian's chromium (.ci/run installs it; in CI this fails)")
def test_page_draws_the_waveform_row_last(music_report: tuple[Path, NDArray[np.float64]],
                                          tmp_path: Path) -> None:
    """In a real browser the page's script draws the audio row under the joints' plots,
    on their time axis, with a tick per detected beat."""
    from test_report_page import dump_dom

    out, _ = music_report
    dom = dump_dom((out / "report.html").as_uri(), tmp_path / "profile")
    plots = re.findall(r'<svg [^>]*data-plot="([^"]+)"', dom)
    assert plots[0] == "timeline" and plots[-1] == "audio" and len(plots) > 2, plots
    audio = dom[dom.index('data-plot="audio"'):]
    audio = audio[:audio.index("</svg>")]
    assert audio.count('class="beat"') >= 4 and audio.count('class="series"') == 2


def test_mux_keeps_the_offset(tmp_path: Path) -> None:
    """The muxed track is the clip's window of the video's plan time: decoding it back, the
    first click sits at its plan time (offset + file time) from the video's start."""
    from aer_robot.audio import AudioClip
    from aer_robot.sim.render import mux_audio

    video = tmp_path / "v.mp4"
    import imageio.v2 as imageio

    w = imageio.get_writer(str(video), fps=25, codec="libx264", macro_block_size=2)
    for _ in range(50):  # 2 s of grey
        w.append_data(np.full((32, 32, 3), 128, dtype=np.uint8))
    w.close()
    samples = np.zeros((44100, 1), dtype=np.float32)
    samples[4410:4410 + 441, 0] = 0.9  # a 10 ms burst at file time 0.1 s
    mux_audio(video, AudioClip(samples, 44100, "b.wav", offset_s=0.6), 0.0, 2.0)
    back = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-loglevel", "error", "-i",
                           str(video), "-f", "f32le", "-ac", "1", "-ar", "44100", "-"],
                          capture_output=True, check=True).stdout
    pcm = np.frombuffer(back, dtype="<f4")
    onset_s = int(np.argmax(np.abs(pcm) > 0.3)) / 44100
    assert onset_s == pytest.approx(0.7, abs=0.01)


def test_a_live_take_leaves_the_beat_lock_out(tmp_path: Path) -> None:
    """A live take's time is the performance's: SyncToBeats in an edits file, like
    SetRhythm, is left out with a warning instead of planning against beats the take does
    not have (``set beat_lock`` is a scene setting, which a live session does not read)."""
    from aer_robot.live.session import build_planner

    scene, _ = music_scene(tmp_path, lock=False)
    (tmp_path / "beats.edits").write_text("SyncToBeats {twist_hips}\n", encoding="utf-8")
    scene.write_text(scene.read_text() + "edits beats.edits\n", encoding="utf-8")
    setup = build_planner(str(scene), warm=False)
    setup.planner.trigger("twist_hips", 0.0)
    warnings = setup.planner.timeline.warnings
    assert any("SyncToBeats is not part of a take" in w for w in warnings), warnings
