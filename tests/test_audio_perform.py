"""Playing a scene's audio with ``aer perform`` (issue 15.4): the sound's start is scheduled
on the streamer's clock at its first plan cycle's send, the PCM is the plan window's, and
without a sound device the performance goes on silently with one warning.

This machine has no PortAudio device (nor, in CI, necessarily sounddevice), so what is
tested is the scheduling on the real streamer against the emulated bus in lockstep, the
PCM preparation and the buffer arithmetic the sound callback uses; not audible output."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aer_robot.audio import AudioClip, load_audio, write_wav
from aer_robot.cli import main
from aer_robot.clocks import LockstepClock
from aer_robot.hardware.audio_player import AudioPlayer, buffer_frames, performance_pcm, player_for
from aer_robot.hardware.emulator import emulated_bus
from aer_robot.hardware.perform import perform, plan_without_solver
from aer_robot.hardware.robot import load_robot_hardware
from aer_robot.hardware.telemetry import PHASE_PLAN, read_log
from aer_robot.hardware.testing import (
    TEST_REPLY_TIMEOUT_S,
    TEST_WATCHDOG_S,
    emulated_bus_options,
    write_rig,
)


def quiet(_: str) -> None:
    pass


def rig_with_audio(tmp_path: Path, offset_s: float = 0.25) -> tuple[Path, Path]:
    robot, scene = write_rig(tmp_path, ("XM430-W350", "XL430-W250"))
    t = np.arange(22050 * 3) / 22050
    write_wav(tmp_path / "tone.wav", 0.3 * np.sin(2 * np.pi * 440 * t), 22050)
    scene.write_text(scene.read_text() + f"audio tone.wav offset {offset_s}\n",
                     encoding="utf-8")
    return robot, scene


def test_start_is_the_first_plan_cycle_on_the_streamer_clock(tmp_path: Path) -> None:
    robot, scene = rig_with_audio(tmp_path)
    brep = plan_without_solver(scene, robot)
    assert brep.meta["audio"]["offset_s"] == 0.25
    hw = load_robot_hardware(robot)
    clock = LockstepClock()
    player = AudioPlayer(np.zeros((10, 1), dtype=np.float32), 22050, clock, realtime=False,
                         out=quiet)
    log = tmp_path / "run.tel"

    def attach(performer: object) -> None:
        performer.on_plan_start = player.schedule  # type: ignore[attr-defined]

    opts = emulated_bus_options(start_s=0.5, soft_start_s=0.4, soft_stop_s=0.2)
    with emulated_bus(robot) as h:
        res = perform(brep, hw, h.port, force=True, clock=clock, telemetry=log, options=opts,
                      out=quiet, on_performer=attach)
    assert res.ok
    r = read_log(log).records
    plan = r[r["phase"] == PHASE_PLAN]
    # the lockstep clock starts at 0 with torque on, so t_s is the clock's own time: the
    # sound starts exactly when the first plan cycle is sent, at the plan time it sends
    assert player.scheduled_start_s == plan["t_s"][0]
    assert player.scheduled_plan_s == pytest.approx(plan["plan_t_s"][0]) == pytest.approx(0.5)
    # after the soft start (at least 0.4 s of cycles), not at the clock's zero
    assert player.scheduled_start_s is not None and player.scheduled_start_s >= 0.4


def test_performance_pcm_is_the_plan_window_at_the_offset() -> None:
    samples = np.zeros((1000, 2), dtype=np.float32)
    samples[100] = (1.0, -1.0)  # file time 0.1 s at 1 kHz
    clip = AudioClip(samples, 1000, "x.wav", offset_s=0.25)  # -> plan time 0.35 s
    pcm = performance_pcm(clip, 0.3, 0.8)  # a performance from --start 0.3 to --end 0.8
    assert pcm.shape == (500, 2) and int(np.argmax(pcm[:, 0])) == 50
    looped = performance_pcm(clip, 0.3, 0.8, loops=3)
    assert looped.shape == (1500, 2)
    assert list(np.flatnonzero(looped[:, 0])) == [50, 550, 1050]


def test_buffer_arithmetic_places_sample_zero_at_the_start() -> None:
    # a buffer of 256 frames reaching the DAC 10 ms before the start at 1 kHz: 10 frames of
    # silence, then samples 0..245
    assert buffer_frames(9.990, 10.0, 1000, 256, 5000) == (10, 0, 246)
    # entirely before the start: silence
    assert buffer_frames(5.0, 10.0, 1000, 256, 5000) == (256, 0, 0)
    # later: the samples of that moment
    assert buffer_frames(11.5, 10.0, 1000, 256, 5000) == (0, 1500, 256)
    # at the end of the PCM: what is left, then silence
    assert buffer_frames(14.9, 10.0, 1000, 256, 5000) == (0, 4900, 100)
    assert buffer_frames(20.0, 10.0, 1000, 256, 5000)[2] == 0


def test_no_sound_output_warns_once_and_goes_on(tmp_path: Path) -> None:
    """A real-time player on this machine: sounddevice absent, PortAudio absent or no
    device, each gives one warning naming what is missing and open() is False; a
    lockstep clock never plays and says so."""
    lines: list[str] = []
    wav = tmp_path / "a.wav"
    write_wav(wav, np.zeros(2205), 22050)
    clip = load_audio(wav)
    player = player_for(clip, 0.0, 0.1, 1, LockstepClock(), realtime=False, out=lines.append)
    assert not player.playing and lines == [
        "warning: audio: the clock is virtual (lockstep): the start is scheduled, no sound "
        "plays"]
    lines.clear()
    live = player_for(clip, 0.0, 0.1, 1, LockstepClock(), realtime=True, out=lines.append)
    try:
        if live.playing:
            pytest.skip("this machine has a sound output: nothing to warn about")
        assert len(lines) == 1 and lines[0].startswith("warning: audio: ")
        assert ("sounddevice is not installed" in lines[0] or "PortAudio is missing" in lines[0]
                or "no sound output" in lines[0]) and "performing silently" in lines[0]
    finally:
        live.close()


def test_perform_command_audio_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                       ) -> None:
    robot, scene = rig_with_audio(tmp_path)
    common = ["--robot", str(robot), "--lockstep", "--soft-start", "0.3", "--soft-stop", "0.2",
              "--force", "--watchdog", str(TEST_WATCHDOG_S), "--reply-timeout",
              str(TEST_REPLY_TIMEOUT_S)]
    with emulated_bus(robot) as h:
        assert main(["perform", str(scene), "--port", h.port, *common]) == 0
        out = capsys.readouterr().out
        assert "audio: " in out and "tone.wav from plan time 0 s" in out
        assert "the clock is virtual (lockstep)" in out
        assert main(["perform", str(scene), "--port", h.port, "--no-audio", *common]) == 0
        assert "audio" not in capsys.readouterr().out
    mute, _ = write_rig(tmp_path / "mute", ("XM430-W350",))
    assert main(["perform", str(tmp_path / "mute" / "rig.scene"), "--robot", str(mute),
                 "--port", "/dev/null", "--audio", "--lockstep", "--force"]) == 2
    err = capsys.readouterr()
    assert "--audio" in err.err + err.out and "names no audio" in err.err + err.out


def test_live_bus_clock_holds_the_sound_through_the_soft_start() -> None:
    """aer live --port: the session clock reads 0 until the soft start ends; the sound
    callback (driven here with PortAudio's time fields as plain numbers) stays silent
    until then, and afterwards plays the samples of the session's time plus the output
    latency."""
    from types import SimpleNamespace

    from aer_robot.hardware.live_output import SessionClock

    inner = LockstepClock()
    clock = SessionClock(inner)
    pcm = (np.arange(4000, dtype=np.float32) / 4000.0)[:, None]  # sample k reads k / 4000
    player = AudioPlayer(pcm, 1000, clock, realtime=True, out=quiet)
    player.schedule(0.0, 0.0)  # session time 0: the first cycle
    buf = np.full((64, 1), -1.0, dtype=np.float32)
    latency = SimpleNamespace(currentTime=50.0, outputBufferDacTime=50.02)  # 20 ms
    inner.sleep_until(3.0)  # the soft start runs on the inner clock
    player._callback(buf, 64, latency, None)
    assert np.all(buf == 0.0)  # the session has not started: silence
    clock.origin = inner.now()  # the soft start ends: session time 0
    inner.sleep_until(3.5)  # 0.5 s into the session
    player._callback(buf, 64, latency, None)
    # this buffer reaches the DAC at session time 0.52 s: samples 520..583
    assert buf[0, 0] == pytest.approx(520 / 4000) and buf[-1, 0] == pytest.approx(583 / 4000)
