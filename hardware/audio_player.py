"""Playing a scene's audio with a performance (thesis 7.5's performance, with 8.3's music).

``aer perform`` and ``aer live`` play the recording a scene names so that the sound of plan
time t comes out when the streamer sends plan time t: the start is scheduled on the
streamer's clock (:mod:`aer_robot.hardware.perform.clocks`, ``Performer.on_plan_start``)
and each buffer's DAC time is mapped onto that clock. sounddevice (PortAudio) is optional
(``aer-robot[audio]``): without it or a device, one warning and the show goes on silently; a
lockstep clock schedules but plays nothing. docs/hardware.md, "hardware/audio_player.py".
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from aer_robot.audio import AudioClip
from aer_robot.clocks import Clock

Out = Callable[[str], None]


def performance_pcm(clip: AudioClip, start_s: float, end_s: float, loops: int = 1
                    ) -> NDArray[np.float32]:
    """The samples a performance of plan time [start_s, end_s) plays, ``loops`` times in a
    row (the streamer's ``--loops``): silence where the file has none."""
    one = clip.window(start_s, end_s)
    return np.tile(one, (max(1, loops), 1)) if loops > 1 else one


def buffer_frames(dac_time_s: float, start_s: float, rate_hz: int, frames: int,
                  total: int) -> tuple[int, int, int]:
    """For a buffer of ``frames`` whose first frame reaches the DAC at clock time
    ``dac_time_s``, with sample 0 due at ``start_s``: (silent frames first, index of the
    first sample to play, how many samples follow). Past the end the rest is silent."""
    first = round((dac_time_s - start_s) * rate_hz)  # sample index of the buffer's frame 0
    lead = min(frames, max(0, -first))
    index = max(0, first)
    count = max(0, min(frames - lead, total - index))
    return lead, index, count


@dataclass
class AudioPlayer:
    """Plays ``pcm`` (frames x channels at ``rate_hz``) from the clock time
    :meth:`schedule` gives on ``clock`` (see the module doc). ``realtime``: False for a
    virtual (lockstep) clock, on which nothing plays."""

    pcm: NDArray[np.float32]
    rate_hz: int
    clock: Clock | None = None
    realtime: bool = True
    out: Out = print
    #: the clock time of the first sample, and the plan time it plays (set by schedule)
    scheduled_start_s: float | None = None
    scheduled_plan_s: float | None = None
    warning: str | None = None
    _stream: Any = field(default=None, repr=False)
    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)

    def open(self) -> bool:
        """Open the sound output before the performance (so opening costs no time at the
        start; it plays silence until the scheduled start); False, with one warning, when
        there is none."""
        if not self.realtime:
            self._warn("audio: the clock is virtual (lockstep): the start is scheduled, "
                       "no sound plays")
            return False
        try:
            import sounddevice as sd
        except ImportError:
            self._warn("audio: sounddevice is not installed (pip install "
                       "'aer-robot[audio]'): performing silently")
            return False
        except OSError as exc:  # the module loads PortAudio at import
            self._warn(f"audio: PortAudio is missing ({exc}; Debian: apt install "
                       "libportaudio2): performing silently")
            return False
        try:
            self._stream = sd.OutputStream(samplerate=self.rate_hz, channels=self.pcm.shape[1],
                                           dtype="float32", callback=self._callback)
            self._stream.start()
        except (sd.PortAudioError, ValueError) as exc:
            self._stream = None
            self._warn(f"audio: no sound output ({exc}): performing silently")
            return False
        return True

    @property
    def playing(self) -> bool:
        return self._stream is not None

    def _warn(self, msg: str) -> None:
        self.warning = msg
        self.out(f"warning: {msg}")

    def schedule(self, start_clock_s: float, plan_t_s: float) -> None:
        """Sample 0 plays at time ``start_clock_s`` of ``clock`` (plan time ``plan_t_s``):
        the streamer's first plan cycle (``Performer.on_plan_start``)."""
        with self._lock:
            self.scheduled_start_s = float(start_clock_s)
            self.scheduled_plan_s = float(plan_t_s)

    def _callback(self, outdata: NDArray[np.float32], frames: int, time_info: Any,
                  status: Any) -> None:
        with self._lock:
            start, clock = self.scheduled_start_s, self.clock
        outdata.fill(0.0)
        if start is None or clock is None:
            return
        now = clock.now()
        if now == 0.0:  # a session clock standing at its zero (the bus's soft start)
            return
        # the DAC time of this buffer on the streamer's clock: now plus PortAudio's latency
        dac = now + float(time_info.outputBufferDacTime) - float(time_info.currentTime)
        lead, index, count = buffer_frames(dac, start, self.rate_hz, frames, self.pcm.shape[0])
        if count:
            outdata[lead:lead + count] = self.pcm[index:index + count]

    def close(self) -> None:
        """Stop the sound (at the end of the performance, or on a stop)."""
        stream, self._stream = self._stream, None
        if stream is not None:
            stream.stop()
            stream.close()


def player_for(clip: AudioClip, start_s: float, end_s: float, loops: int,
               clock: Clock | None, *, realtime: bool = True, out: Out = print) -> AudioPlayer:
    """A player of plan time [start_s, end_s) of ``clip`` on ``clock``, opened."""
    player = AudioPlayer(performance_pcm(clip, start_s, end_s, loops), clip.rate_hz, clock,
                         realtime, out)
    player.open()
    return player


__all__ = ["AudioPlayer", "buffer_frames", "performance_pcm", "player_for"]
