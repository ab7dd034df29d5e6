"""Audio a scene plays to: reading it, finding its beats, preparing it for a take (8.3).

A scene may name a recording (``audio FILE [offset S]``) and lock poses to its beats
(``SyncToBeats``), beside the thesis's tempo (SetRhythm). numpy and the standard library
only, so the core can use it: WAV is read here, any other format is decoded by
imageio-ffmpeg's ffmpeg. :func:`detect_beats` follows Ellis (2007): spectral-flux onsets,
tempo by autocorrelation, beats by dynamic programming. ``offset S`` is the plan time of the
file's first sample. Formats, the beat tracker and time: docs/core.md, "aer_robot/audio.py".
"""

from __future__ import annotations

import math
import struct
import subprocess
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray

from aer_robot.arrays import FloatArray
from aer_robot.errors import InputError, SourceLocation

#: the onset envelope's hop (s): beats are located to about a hop
HOP_S: Final = 0.005
#: the analysis window (s)
WINDOW_S: Final = 0.023
#: tempo search range (BPM) and the prior's centre
TEMPO_MIN_BPM: Final = 40.0
TEMPO_MAX_BPM: Final = 240.0
TEMPO_PRIOR_BPM: Final = 120.0
#: how strongly the beat tracker keeps the period (Ellis's tightness)
TIGHTNESS: Final = 100.0
#: the longest audio a scene may name (s)
MAX_AUDIO_S: Final = 3600.0

_PCM: Final = 1
_FLOAT: Final = 3
_EXTENSIBLE: Final = 0xFFFE


@dataclass(frozen=True)
class AudioClip:
    """Decoded audio: ``samples`` (frames x channels, float32 in [-1, 1]) at ``rate_hz``,
    placed at plan time ``offset_s``."""

    samples: NDArray[np.float32]
    rate_hz: int
    path: str
    offset_s: float = 0.0

    @property
    def channels(self) -> int:
        return int(self.samples.shape[1])

    @property
    def duration_s(self) -> float:
        return float(self.samples.shape[0]) / self.rate_hz

    @property
    def end_s(self) -> float:
        """The plan time at which the file ends."""
        return self.offset_s + self.duration_s

    def mono(self) -> NDArray[np.float64]:
        out: NDArray[np.float64] = np.asarray(self.samples, dtype=np.float64).mean(axis=1)
        return out

    def window(self, start_s: float, end_s: float) -> NDArray[np.float32]:
        """The samples that play from plan time ``start_s`` to ``end_s`` (zeros where the
        file has none: before ``offset_s`` and after its end)."""
        n = max(0, round((end_s - start_s) * self.rate_hz))
        out = np.zeros((n, self.channels), dtype=np.float32)
        first = round((start_s - self.offset_s) * self.rate_hz)  # file frame at start_s
        lo, hi = max(0, first), min(self.samples.shape[0], first + n)
        if hi > lo:
            out[lo - first:hi - first] = self.samples[lo:hi]
        return out

    def envelope(self, start_s: float, end_s: float, points: int) -> tuple[FloatArray,
                                                                          FloatArray]:
        """A downsampled envelope of plan time [start_s, end_s]: ``points`` bin centres (s)
        and the peak absolute amplitude in each bin (0..1), for drawing a waveform."""
        points = max(1, points)
        x = np.abs(self.window(start_s, end_s)).max(axis=1) if self.samples.size else \
            np.zeros(0, dtype=np.float32)
        edges = np.linspace(0, x.size, points + 1).astype(np.intp)
        peak = np.zeros(points)
        for i in range(points):
            if edges[i + 1] > edges[i]:
                peak[i] = float(x[edges[i]:edges[i + 1]].max())
        t = start_s + (np.arange(points) + 0.5) * (end_s - start_s) / points
        return t, peak


def write_wav(path: Path | str, samples: NDArray[np.floating] | NDArray[np.integer],
              rate_hz: int) -> Path:
    """Write 16-bit PCM WAV (``samples``: frames, or frames x channels, in [-1, 1])."""
    import wave

    a = np.asarray(samples, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    pcm = np.round(np.clip(a, -1.0, 1.0) * 32767.0).astype("<i2")
    p = Path(path)
    with wave.open(str(p), "wb") as w:
        w.setnchannels(a.shape[1])
        w.setsampwidth(2)
        w.setframerate(int(rate_hz))
        w.writeframes(pcm.tobytes())
    return p


def _bad(path: str, what: str, loc: SourceLocation | None = None) -> InputError:
    return InputError(loc or SourceLocation(path), f"audio file {path!r}: {what}",
                      "a WAV file (PCM 8/16/24/32-bit or float 32/64-bit), or a format "
                      "ffmpeg decodes (mp3, flac, ogg, ...)")


def _read_wav(data: bytes, path: str, loc: SourceLocation | None) -> tuple[NDArray[np.float32],
                                                                          int]:
    if len(data) < 12 or data[:4] != b"RIFF" or data[8:12] != b"WAVE":
        raise _bad(path, "not a RIFF WAVE file", loc)
    pos = 12
    fmt: tuple[int, int, int, int] | None = None
    while pos + 8 <= len(data):
        cid = data[pos:pos + 4]
        (size,) = struct.unpack_from("<I", data, pos + 4)
        body = data[pos + 8:pos + 8 + size]
        if cid == b"fmt ":
            if len(body) < 16:
                raise _bad(path, "a short 'fmt ' chunk", loc)
            tag, channels, rate, _, _, bits = struct.unpack_from("<HHIIHH", body)
            if tag == _EXTENSIBLE and len(body) >= 26:
                (tag,) = struct.unpack_from("<H", body, 24)  # the sub-format GUID's first 2
            fmt = (tag, channels, rate, bits)
        elif cid == b"data":
            if fmt is None:
                raise _bad(path, "a 'data' chunk before its 'fmt ' chunk", loc)
            return _decode(body, fmt, path, loc)
        pos += 8 + size + (size & 1)
    raise _bad(path, "no 'data' chunk", loc)


def _decode(body: bytes, fmt: tuple[int, int, int, int], path: str,
            loc: SourceLocation | None) -> tuple[NDArray[np.float32], int]:
    tag, channels, rate, bits = fmt
    if channels < 1 or rate < 1:
        raise _bad(path, f"{channels} channels at {rate} Hz", loc)
    width = bits // 8
    usable = len(body) - len(body) % (width * channels) if width else 0
    raw = body[:usable]
    x: NDArray[np.float64]
    if tag == _PCM and bits == 8:
        x = (np.frombuffer(raw, dtype=np.uint8).astype(np.float64) - 128.0) / 128.0
    elif tag == _PCM and bits in (16, 32):
        x = np.frombuffer(raw, dtype=f"<i{width}").astype(np.float64) / float(2 ** (bits - 1))
    elif tag == _PCM and bits == 24:
        b = np.frombuffer(raw, dtype=np.uint8).reshape(-1, 3).astype(np.int32)
        v = b[:, 0] | (b[:, 1] << 8) | (b[:, 2] << 16)
        x = np.where(v >= 1 << 23, v - (1 << 24), v).astype(np.float64) / float(1 << 23)
    elif tag == _FLOAT and bits in (32, 64):
        x = np.frombuffer(raw, dtype=f"<f{width}").astype(np.float64)
    else:
        kind = {1: "integer PCM", 3: "float"}.get(tag, f"format tag {tag}")
        raise _bad(path, f"{kind} of {bits} bits is not read", loc)
    if not np.all(np.isfinite(x)):
        raise _bad(path, "samples that are not finite", loc)
    return np.clip(x, -1.0, 1.0).astype(np.float32).reshape(-1, channels), rate


def _ffmpeg_decode(path: str, loc: SourceLocation | None) -> tuple[NDArray[np.float32], int]:
    try:
        import imageio_ffmpeg
    except ImportError:
        raise _bad(path, "not a WAV file, and imageio-ffmpeg (its ffmpeg decodes other "
                   "formats) is not installed", loc) from None
    exe = imageio_ffmpeg.get_ffmpeg_exe()
    probe = subprocess.run([exe, "-hide_banner", "-i", path], capture_output=True, text=True,
                           check=False)
    rate, channels = 44100, 2
    for line in probe.stderr.splitlines():
        if "Audio:" in line:
            parts = [p.strip() for p in line.split("Audio:", 1)[1].split(",")]
            for p in parts:
                if p.endswith(" Hz") and p[:-3].isdigit():
                    rate = int(p[:-3])
            channels = 1 if "mono" in parts else 2
            break
    else:
        raise _bad(path, "ffmpeg finds no audio stream in it", loc)
    out = subprocess.run([exe, "-hide_banner", "-loglevel", "error", "-i", path, "-f", "f32le",
                          "-acodec", "pcm_f32le", "-ac", str(channels), "-ar", str(rate), "-"],
                         capture_output=True, check=False)
    if out.returncode != 0:
        raise _bad(path, f"ffmpeg cannot decode it ({out.stderr.decode(errors='replace')[:200]})",
                   loc)
    x = np.frombuffer(out.stdout[:len(out.stdout) - len(out.stdout) % (4 * channels)],
                      dtype="<f4")
    return np.clip(x, -1.0, 1.0).astype(np.float32).reshape(-1, channels), rate


def load_audio(path: Path | str, offset_s: float = 0.0,
               loc: SourceLocation | None = None) -> AudioClip:
    """Decode ``path`` (WAV here, anything else through ffmpeg), placed at plan time
    ``offset_s``; errors name ``loc`` (the scene line) when given."""
    p = str(path)
    try:
        with open(p, "rb") as f:
            head = f.read(12)
            rest = f.read() if head[:4] == b"RIFF" else b""
    except OSError as exc:
        raise InputError(loc or SourceLocation(p), f"audio file {p!r}: {exc.strerror}",
                         "a readable audio file, relative to the scene") from None
    samples, rate = (_read_wav(head + rest, p, loc) if head[:4] == b"RIFF"
                     else _ffmpeg_decode(p, loc))
    if samples.shape[0] == 0:
        raise _bad(p, "no samples", loc)
    if samples.shape[0] / rate > MAX_AUDIO_S:
        raise _bad(p, f"{samples.shape[0] / rate:.0f} s long (at most {MAX_AUDIO_S:.0f} s)", loc)
    return AudioClip(samples, rate, p, float(offset_s))


# ---------------------------------------------------------------------------------------
# Beats (Ellis 2007)
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Beats:
    """The beats found in a clip: ``times_s`` in plan time (the clip's offset added; those
    before plan time 0 dropped), the tempo, and the onset envelope they came from."""

    times_s: tuple[float, ...]
    tempo_bpm: float

    def to_json(self) -> dict[str, object]:
        return {"tempo_bpm": round(self.tempo_bpm, 3),
                "beats_s": [round(t, 4) for t in self.times_s]}


def onset_envelope(x: FloatArray, rate_hz: int) -> tuple[FloatArray, float, float]:
    """Spectral flux of mono ``x``: one value per hop, the hop (s) and the latency (s) to
    add to a frame's centre to get the onset's time. Frame k is centred on sample k x hop;
    the flux of a log spectrum peaks when an onset is about a quarter window before the
    centre (measured on clicks), so the latency is a quarter window."""
    hop = max(1, round(HOP_S * rate_hz))
    n_fft = 1 << max(6, math.ceil(math.log2(WINDOW_S * rate_hz)))
    # reflected ends: a file that starts or ends loud is no onset
    half = min(n_fft // 2, max(x.size - 1, 0))
    pad = np.pad(x, (n_fft // 2, n_fft // 2), mode="reflect" if half == n_fft // 2 else
                 "constant")
    n_frames = 1 + (pad.size - n_fft) // hop
    if n_frames < 2:
        return np.zeros(max(n_frames, 0)), hop / rate_hz, 0.0
    idx = np.arange(n_fft)[None, :] + hop * np.arange(n_frames)[:, None]
    window = np.hanning(n_fft)
    envelope = np.empty(n_frames)
    prev: FloatArray | None = None
    step = 2048  # frames per block: bounded memory for long files
    for b in range(0, n_frames, step):
        spec = np.abs(np.fft.rfft(pad[idx[b:b + step]] * window, axis=1))
        logmag = np.log1p(1000.0 * spec)
        before = np.vstack([logmag[:1] if prev is None else prev[None, :], logmag[:-1]])
        envelope[b:b + step] = np.maximum(logmag - before, 0.0).mean(axis=1)
        prev = logmag[-1]
    # frames that reach past either end compare the file with its reflection: no onset
    # there (set to the typical level for the baseline below, then to 0)
    edge = min(envelope.size // 2, n_fft // (2 * hop) + 1)
    envelope[:edge] = envelope[-edge:] = float(np.median(envelope))
    # a steady noise floor has flux too: keep only what rises above the local mean (0.4 s)
    width = max(3, round(0.4 / (hop / rate_hz)) | 1)
    kernel = np.ones(width) / width
    baseline = np.convolve(np.pad(envelope, width // 2, mode="edge"), kernel, mode="valid")
    envelope = np.maximum(envelope - baseline, 0.0)
    envelope[:edge] = envelope[-edge:] = 0.0
    return envelope, hop / rate_hz, (n_fft / 4) / rate_hz


def estimate_period(envelope: FloatArray, hop_s: float) -> float:
    """The beat period in hops (fractional): the autocorrelation peak of the envelope in
    the tempo range, weighted by a log-Gaussian around 120 BPM."""
    o = envelope - envelope.mean()
    n = o.size
    max_lag = min(n - 1, math.ceil(60.0 / TEMPO_MIN_BPM / hop_s))
    min_lag = max(1, math.floor(60.0 / TEMPO_MAX_BPM / hop_s))
    if max_lag <= min_lag + 1:
        raise ValueError("too short to find a tempo")
    spec = np.fft.rfft(o, 2 * n)
    ac = np.fft.irfft(spec * np.conj(spec))[:max_lag + 2]
    lags = np.arange(ac.size, dtype=np.float64)
    prior_lag = 60.0 / TEMPO_PRIOR_BPM / hop_s
    with np.errstate(divide="ignore"):
        weight = np.exp(-0.5 * np.log2(np.maximum(lags, 1e-9) / prior_lag) ** 2)
    score = ac * weight
    score[:min_lag] = -np.inf
    score[max_lag + 1:] = -np.inf
    k = int(np.argmax(score))
    # refine on the raw autocorrelation (the period itself, not the weighted peak)
    lo, hi = max(k - 2, 1), min(k + 2, ac.size - 2)
    k = lo + int(np.argmax(ac[lo:hi + 1]))
    a, b, c = ac[k - 1], ac[k], ac[k + 1]
    den = a - 2 * b + c
    frac = 0.5 * (a - c) / den if den < 0 else 0.0
    return float(k + max(-0.5, min(0.5, frac)))


def track_beats(envelope: FloatArray, period: float) -> list[int]:
    """Ellis's dynamic programme: the frames of the best beat sequence at ``period``."""
    n = envelope.size
    o = envelope / (envelope.std() or 1.0)
    score = o.copy()
    back = np.full(n, -1, dtype=np.intp)
    lo_off, hi_off = max(1, round(period / 2)), max(2, round(2 * period))
    offsets = np.arange(lo_off, hi_off + 1)
    penalty = -TIGHTNESS * np.log(offsets / period) ** 2
    for t in range(n):
        cand = t - offsets
        ok = cand >= 0
        if not ok.any():
            continue
        vals = np.where(ok, score[np.maximum(cand, 0)] + penalty, -np.inf)
        j = int(np.argmax(vals))
        if vals[j] > 0:
            score[t] = o[t] + vals[j]
            back[t] = cand[j]
    # the last beat: the best score within the final period
    tail = max(0, n - round(period))
    t = tail + int(np.argmax(score[tail:]))
    beats = [t]
    while back[t] >= 0:
        t = int(back[t])
        beats.append(t)
    return beats[::-1]


def detect_beats(clip: AudioClip) -> Beats:
    """The beats of ``clip`` in plan time (see the module doc)."""
    env, hop_s, latency_s = onset_envelope(clip.mono(), clip.rate_hz)
    if env.size < 4 or float(env.max()) <= 0.0:
        return Beats((), 0.0)
    try:
        period = estimate_period(env, hop_s)
    except ValueError:
        return Beats((), 0.0)
    frames = track_beats(env, period)
    # refine each beat to the envelope's peak within a quarter period, sub-hop (parabola)
    reach = max(1, round(period / 4))
    refined: list[float] = []
    strength: list[float] = []
    for f in frames:
        lo, hi = max(0, f - reach), min(env.size - 1, f + reach)
        k = lo + int(np.argmax(env[lo:hi + 1]))
        frac = 0.0
        if 0 < k < env.size - 1:
            a, b, c = env[k - 1], env[k], env[k + 1]
            den = a - 2 * b + c
            frac = 0.5 * (a - c) / den if den < 0 else 0.0
        refined.append((k + max(-0.5, min(0.5, frac))) * hop_s + latency_s)
        strength.append(float(env[k]))
    # beats over silence at either end carry no onset: drop them
    s = np.array(strength)
    floor = 0.3 * float(np.median(s)) if s.size else 0.0
    keep = np.flatnonzero(s > floor)
    if keep.size:
        refined = refined[keep[0]:keep[-1] + 1]
    times = [float(t + clip.offset_s) for t in refined if t + clip.offset_s >= 0.0]
    return Beats(tuple(times), 60.0 / (period * hop_s))


__all__ = [
    "AudioClip",
    "Beats",
    "detect_beats",
    "estimate_period",
    "load_audio",
    "onset_envelope",
    "plan_audio",
    "track_beats",
    "write_wav",
]


def plan_audio(meta: dict[str, object], source: str = "<plan>") -> AudioClip | None:
    """The clip a plan's ``meta["audio"]`` names (written by the scene loader), or None if
    the plan has none; a file that is gone is an InputError naming it and ``source``."""
    entry = meta.get("audio")
    if not isinstance(entry, dict):
        return None
    path = str(entry.get("path", ""))
    offset = entry.get("offset_s", 0.0)
    if not Path(path).is_file():
        raise InputError(SourceLocation(source), f"the plan's audio file {path!r} is gone",
                         "the audio file the scene named (re-plan the scene, or pass "
                         "--no-audio)")
    return load_audio(path, float(offset) if isinstance(offset, int | float) else 0.0)
