"""Offscreen rendering, plots and the report directory of a rehearsal (thesis 6.4, 7.5).

The thesis judges motion by watching it (6.3.3), so a rehearsal ends in :func:`write_video`
(MP4 offscreen under ``MUJOCO_GL=egl``, a following camera, timecode and actions on each
frame, the scene's audio by :func:`mux_audio`), :func:`write_contact_sheet`, the plots
(:func:`plot_tracking`, :func:`plot_gains`, :func:`plot_balance`), the data
(:func:`write_trajectory_csv`, :func:`export_trajectory`: MCAP or CSV) and
:func:`write_report_dir`, which writes them all in one directory. docs/rehearsal.md,
"Rendering and the report directory" and "sim/render.py".
"""

from __future__ import annotations

import csv
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import mujoco
import numpy as np
from numpy.typing import NDArray

from aer_robot.sim.errors import SimError
from aer_robot.sim.rehearsal import Rehearsal, moving_dofs
from aer_robot.sim.report_html import ActionSpan, action_spans, playing, variant_title
from aer_robot.sim.validate import ValidationReport, support_margin

if TYPE_CHECKING:
    from aer_robot.audio import AudioClip
    from aer_robot.brep import BRep

Image = NDArray[np.uint8]
AUTO_CAMERA: Final = "auto"


def _frame_stride(rehearsal: Rehearsal, fps: float) -> int:
    return max(1, round(rehearsal.frame_rate_hz / fps))


def _camera(rehearsal: Rehearsal, camera: str) -> Any:
    """A model camera by name, or for ``"auto"`` a free camera 20 degrees off the robot's
    front that frames its whole height and follows its centre of mass."""
    m = rehearsal.model
    if camera != AUTO_CAMERA:
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            from aer_robot.errors import InputError, SourceLocation

            names = [m.camera(i).name for i in range(m.ncam)]
            raise InputError(SourceLocation("--camera"), f"camera {camera!r}, which robot "
                             f"{rehearsal.robot} lacks", "one of its cameras "
                             f"{names} or {AUTO_CAMERA!r}")
        return camera
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    height = float(np.max(rehearsal.com_m[:, 2])) * 2.0 if rehearsal.com_m.size else 0.7
    cam.distance = max(0.5, 1.5 * height)
    cam.azimuth = 160.0
    cam.elevation = -12.0
    return cam


def check_camera(rehearsal: Rehearsal, camera: str) -> None:
    """Refuse (exit 2, naming ``--camera``) a camera the rehearsal's model lacks."""
    _camera(rehearsal, camera)


#: the renderers kept open in this process once :func:`keep_renderers` was called, by
#: (the model's visual assets, width, height): a rehearsal's model is a copy of its robot's
_KEPT: dict[tuple[bytes, int, int], Any] = {}
_KEEP = False
_KEEP_MAX = 4


def keep_renderers() -> None:
    """Keep each offscreen renderer open for the rest of this process (one per robot's
    look and size, at most four): a worker rendering variant after variant of one robot
    opens one GL context, not one per video or sheet (``aer explore``). Closed at exit."""
    global _KEEP
    if not _KEEP:
        import atexit

        atexit.register(_close_kept)
    _KEEP = True


def _close_kept() -> None:
    for renderer in _KEPT.values():
        renderer.close()
    _KEPT.clear()


def _assets_key(m: Any) -> bytes:
    """What a GL context takes from a model when it is made (textures, meshes, height
    fields, skins, the planes' grids, buffer and quality settings): models alike in these
    (copies of one robot's) can share a renderer."""
    import hashlib

    digest = hashlib.blake2b(digest_size=16)
    planes = np.asarray(m.geom_type) == mujoco.mjtGeom.mjGEOM_PLANE
    for part in (m.tex_data, m.tex_width, m.tex_height, m.tex_nchannel, m.mesh_vert,
                 m.mesh_face, m.mesh_normal, m.mesh_texcoord, m.hfield_data, m.skin_vert,
                 m.skin_face, m.geom_size[planes], m.geom_matid[planes], m.mat_texrepeat,
                 m.mat_texid, m.flex_vert if hasattr(m, "flex_vert") else np.zeros(0)):
        arr = np.ascontiguousarray(part)
        digest.update(str(arr.shape).encode())
        digest.update(arr.tobytes())
    q, g = m.vis.quality, m.vis.global_
    digest.update(repr((q.shadowsize, q.offsamples, q.numslices, q.numstacks, q.numquads,
                        g.offwidth, g.offheight, m.vis.map.zfar, m.vis.map.znear,
                        m.stat.extent)).encode())
    return digest.digest()


def _open_renderer(m: Any, width: int, height: int) -> tuple[Any, bool]:
    """A renderer for the model at that size, and whether it is kept (not to be closed)."""
    key = (_assets_key(m), width, height) if _KEEP else (b"", width, height)
    if key in _KEPT:  # each frame is drawn whole between yields: iterators may share it
        return _KEPT[key], True
    try:
        renderer = mujoco.Renderer(m, height=height, width=width)
    except (ImportError, RuntimeError, AttributeError, mujoco.FatalError) as exc:
        # what mujoco's EGL / OSMesa / GLFW backends raise when no context can be made
        raise SimError(f"cannot open an offscreen GL context ({exc}); set MUJOCO_GL=egl") from None
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    if _KEEP:
        while len(_KEPT) >= _KEEP_MAX:  # the oldest goes
            _KEPT.pop(next(iter(_KEPT))).close()
        _KEPT[key] = renderer
    return renderer, _KEEP


def render_frames(rehearsal: Rehearsal, *, width: int = 640, height: int = 480,
                  camera: str = AUTO_CAMERA, frames: Sequence[int] | None = None
                  ) -> Iterator[Image]:
    """RGB images (height, width, 3) of the rehearsal's frames (all, or the given indices)."""
    m = rehearsal.model
    cam = _camera(rehearsal, camera)
    if isinstance(cam, str):  # a camera of the model
        name = cam
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_CAMERA, name)
        follow = False
    else:
        follow = True
    d = mujoco.MjData(m)
    option = mujoco.MjvOption()
    renderer, kept = _open_renderer(m, width, height)
    try:
        idx = range(rehearsal.frame_t_s.size) if frames is None else frames
        for f in idx:
            d.qpos[:] = rehearsal.frame_qpos[f]
            mujoco.mj_forward(m, d)
            if follow:
                com = rehearsal.com_m[f]
                cam.lookat[:] = (com[0], com[1], max(float(com[2]), 0.05))
            # this rehearsal's model, whichever model the (kept) renderer was made for
            mujoco.mjv_updateScene(m, d, option, None, cam, mujoco.mjtCatBit.mjCAT_ALL.value,
                                   renderer.scene)
            yield np.array(renderer.render())
    finally:
        if not kept:
            renderer.close()


def video_frames(rehearsal: Rehearsal, fps: float = 25.0) -> range:
    """The indices of the frames :func:`write_video` shows at ``fps``."""
    return range(0, rehearsal.frame_t_s.size, _frame_stride(rehearsal, fps))


def nearest_frames(picks: Sequence[int], among: range) -> list[int]:
    """Each of ``picks`` moved to the nearest index in ``among`` (a video's frames: at most
    half a video frame away), so a sheet can show frames the video already rendered."""
    last = len(among) - 1
    return [among[min(last, max(0, round((p - among.start) / among.step)))] for p in picks]


@dataclass
class FrameTap:
    """Keeps the frames ``wanted`` as a video renders them (before its captions): the
    contact sheet and the explore strip take their pictures from the video's frames."""

    wanted: set[int]
    images: dict[int, Image] = field(default_factory=dict)

    def __call__(self, frame: int, img: Image) -> None:
        if frame in self.wanted:
            self.images[frame] = img


def fit_image(img: Image, width: int, height: int) -> Image:
    """``img`` at ``width`` x ``height``: the centre cropped to that aspect (the same camera,
    a narrower or shorter field of view), then resampled (Lanczos)."""
    from PIL import Image as PILImage

    h, w = img.shape[:2]
    if (w, h) == (width, height):
        return img
    if w * height > width * h:  # too wide: keep the middle columns
        cw = round(h * width / height)
        img = img[:, (w - cw) // 2:(w - cw) // 2 + cw]
    elif w * height < width * h:  # too tall: keep the middle rows
        ch = round(w * height / width)
        img = img[(h - ch) // 2:(h - ch) // 2 + ch]
    pic = PILImage.fromarray(np.ascontiguousarray(img))
    return np.asarray(pic.resize((width, height), PILImage.Resampling.LANCZOS), dtype=np.uint8)


def _overlay_font(size_px: int) -> Any:
    from PIL import ImageFont

    font = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / "DejaVuSansMono.ttf"
    return ImageFont.truetype(str(font), size_px)


def caption_font(height_px: int) -> Any:
    """The captions' font for frames ``height_px`` high (a 24th of it, at least 9 px)."""
    return _overlay_font(max(9, height_px // 24))


def overlay_text(img: Image, lines: Sequence[str], font: Any) -> Image:
    """``img`` with ``lines`` burnt in at its top left, white on a dark band."""
    from PIL import Image as PILImage
    from PIL import ImageDraw

    pic = PILImage.fromarray(img)
    draw = ImageDraw.Draw(pic, "RGBA")
    pad = max(2, font.size // 4)
    y = pad
    for line in lines:
        if not line:
            continue
        box = draw.textbbox((pad, y), line, font=font)
        draw.rectangle((box[0] - pad, box[1] - pad // 2, box[2] + pad, box[3] + pad // 2),
                       fill=(0, 0, 0, 150))
        draw.text((pad, y), line, font=font, fill=(255, 255, 255, 255))
        y = box[3] + pad
    return np.asarray(pic, dtype=np.uint8)


def frame_caption(t_s: float, spans: Sequence[ActionSpan]) -> list[str]:
    """The burnt-in caption at plan time ``t_s``: the timecode, the actions playing."""
    minutes, seconds = divmod(max(0.0, t_s), 60.0)
    names = playing(spans, t_s)
    return [f"{int(minutes):02d}:{seconds:05.2f}", ", ".join(names)]


def write_video(rehearsal: Rehearsal, path: Path, *, fps: float = 25.0, width: int = 640,
                height: int = 480, camera: str = AUTO_CAMERA,
                brep: BRep | None = None, caption: bool = True, audio: bool = True,
                on_frame: Callable[[int, Image], None] | None = None,
                preset: str | None = None, threads: int | None = None) -> Path:
    """Render the rehearsal to an MP4 at about ``fps`` frames per second (real time): video
    time t shows plan time ``frame_t_s[0] + t``. With ``caption`` each frame carries its
    timecode (mm:ss.ss, plan time) and the names of the actions of ``brep`` playing. With
    ``audio`` and a plan whose scene names audio (``meta.audio``), the video carries that
    sound on the same time (:func:`mux_audio`). ``on_frame(index, image)`` sees each frame
    as rendered, before its caption (a :class:`FrameTap`); ``preset`` and ``threads`` are
    x264's (default: its own, ``medium`` and as many threads as it likes)."""
    try:
        import imageio.v2 as imageio
    except ImportError:
        raise SimError("writing video needs imageio and imageio-ffmpeg: pip install "
                       "'aer-robot[video]'") from None
    stride = _frame_stride(rehearsal, fps)
    actual = rehearsal.frame_rate_hz / stride
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    spans = action_spans(brep) if brep is not None else []
    font = caption_font(height) if caption else None
    x264 = ([] if preset is None else ["-preset", preset]) + (
        [] if threads is None else ["-threads", str(threads)])
    writer = imageio.get_writer(str(path), fps=actual, codec="libx264", quality=7,
                                macro_block_size=2, output_params=x264 or None)
    try:
        frames = video_frames(rehearsal, fps)
        for f, img in zip(frames, render_frames(rehearsal, width=width, height=height,
                                                camera=camera, frames=frames), strict=True):
            if on_frame is not None:
                on_frame(f, img)
            if font is not None:
                img = overlay_text(img, frame_caption(float(rehearsal.frame_t_s[f]), spans),
                                   font)
            writer.append_data(img)
    finally:
        writer.close()
    if audio and brep is not None:
        from aer_robot.audio import plan_audio

        clip = plan_audio(brep.meta)
        if clip is not None:
            t0 = float(rehearsal.frame_t_s[0]) if rehearsal.frame_t_s.size else 0.0
            n_frames = len(range(0, rehearsal.frame_t_s.size, stride))
            mux_audio(path, clip, t0, t0 + n_frames / actual)
    return path


def mux_audio(video: Path, clip: AudioClip, start_s: float, end_s: float) -> Path:
    """Add ``clip``'s sound from plan time ``start_s`` to ``end_s`` to the MP4 ``video``
    (whose time 0 shows plan time ``start_s``) as an AAC track, in place. The clip's offset
    is applied by taking its samples of that window (silence where it has none), so the
    sound lines up however the file and the plan start; the video stream is copied."""
    import subprocess
    import tempfile

    import imageio_ffmpeg

    from aer_robot.audio import write_wav

    video = Path(video)
    with tempfile.TemporaryDirectory(prefix="aer-audio-") as tmp:
        wav = write_wav(Path(tmp) / "audio.wav", clip.window(start_s, end_s), clip.rate_hz)
        muxed = Path(tmp) / video.name
        done = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-loglevel",
                               "error", "-y", "-i", str(video), "-i", str(wav), "-map", "0:v:0",
                               "-map", "1:a:0", "-c:v", "copy", "-c:a", "aac", "-b:a", "128k",
                               "-shortest", str(muxed)], capture_output=True, text=True,
                              check=False)
        if done.returncode != 0:
            raise SimError(f"adding the audio {clip.path} to {video} failed: "
                           f"{done.stderr.strip()[-300:]}")
        muxed.replace(video)
    return video


def contact_sheet_frames(rehearsal: Rehearsal, n_frames: int = 12,
                         among: range | None = None) -> list[int]:
    """The frames of :func:`write_contact_sheet`: ``n_frames`` evenly spaced, each moved
    to the nearest of ``among`` (a video's frames) if given."""
    n_all = rehearsal.frame_t_s.size
    picks = [int(i) for i in np.linspace(0, n_all - 1, min(n_frames, n_all)).round()]
    if among is not None:
        picks = nearest_frames(picks, among)
    return sorted(set(picks))


def write_contact_sheet(rehearsal: Rehearsal, path: Path, *, n_frames: int = 12,
                        columns: int = 4, width: int = 320, height: int = 240,
                        camera: str = AUTO_CAMERA, title: str | None = None,
                        images: dict[int, Image] | None = None) -> Path:
    """A grid of ``n_frames`` evenly spaced frames, each labelled with its time; ``title``
    (default: robot and mode) heads it, e.g. :func:`aer_robot.sim.report_html.variant_title`.
    With ``images`` (frames already rendered, e.g. a video's by a :class:`FrameTap`) the
    sheet shows those, scaled to ``width`` x ``height``, rendering none."""
    if images:
        picks = sorted(images)
        images_ = [fit_image(images[f], width, height) for f in picks]
    else:
        picks = contact_sheet_frames(rehearsal, n_frames)
        images_ = list(render_frames(rehearsal, width=width, height=height, camera=camera,
                                     frames=picks))
    images = dict(zip(picks, images_, strict=True))
    rows = math.ceil(len(images) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * width / 100, rows * height / 100),
                             dpi=100, squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, f in zip(axes.ravel(), picks, strict=False):
        ax.imshow(images[f])
        ax.set_title(f"t = {rehearsal.frame_t_s[f]:.2f} s", fontsize=8)
    fig.suptitle(title or f"{rehearsal.robot} - {rehearsal.mode} rehearsal", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97))
    return _save(fig, path)


def _save(fig: Any, path: Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _dof_grid(r: Rehearsal, columns: int) -> tuple[Any, Any, list[tuple[Any, int]]]:
    """A figure with one small axes per moving DOF (:func:`moving_dofs`), the rest hidden:
    (figure, the axes grid, [(axes, DOF index)])."""
    dofs = moving_dofs(r) or [0]
    rows = math.ceil(len(dofs) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4 * columns, 2.2 * rows), sharex=True,
                             squeeze=False)
    for ax in axes.ravel()[len(dofs):]:
        ax.set_visible(False)
    return fig, axes, list(zip(axes.ravel(), dofs, strict=False))


def plot_tracking(rehearsal: Rehearsal, path: Path, *, columns: int = 4) -> Path:
    """Planned (dashed) vs simulated (solid) angle of every DOF that moves."""
    r = rehearsal
    fig, axes, cells = _dof_grid(r, columns)
    for ax, j in cells:
        ax.plot(r.t_s, r.q_plan_rad[:, j], "--", color="0.4", lw=1, label="planned")
        ax.plot(r.t_s, r.q_rad[:, j], color="C0", lw=1, label="simulated")
        ax.set_title(r.dof_names[j], fontsize=9)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)", fontsize=8)
    fig.suptitle("joint angles (rad): planned vs simulated", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97))
    return _save(fig, path)


def plot_gains(rehearsal: Rehearsal, path: Path, *, columns: int = 4) -> Path:
    """Tension T = kL + kH and the two spring gains over time for the moving DOFs."""
    r = rehearsal
    fig, axes, cells = _dof_grid(r, columns)
    for ax, j in cells:
        ax.plot(r.t_s, r.tension[:, j], color="k", lw=1, label="T = kL + kH")
        ax.plot(r.t_s, r.k_low[:, j], color="C1", lw=0.8, label="kL")
        ax.plot(r.t_s, r.k_high[:, j], color="C2", lw=0.8, label="kH")
        ax.set_title(r.dof_names[j], fontsize=9)
        ax.tick_params(labelsize=7)
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("gains (N.m/rad) over time", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97))
    return _save(fig, path)


def plot_balance(rehearsal: Rehearsal, path: Path) -> Path:
    """COM ground projection over the support polygons (left) and the margin over time."""
    r = rehearsal
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    seen: set[bytes] = set()
    for poly in r.support_polygons:
        key = poly.tobytes()
        if len(poly) < 2 or key in seen:
            continue
        seen.add(key)
        closed = np.vstack((poly, poly[:1]))
        ax.plot(closed[:, 0], closed[:, 1], color="C7", lw=0.6, alpha=0.6)
    sc = ax.scatter(r.com_m[:, 0], r.com_m[:, 1], c=r.frame_t_s, s=4, cmap="viridis")
    fig.colorbar(sc, ax=ax, label="t (s)")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("COM projection and support polygons")
    margin = np.array([support_margin(r.com_m[f, :2], r.support_polygons[f])
                       for f in range(r.frame_t_s.size)])
    ax2.plot(r.frame_t_s, np.where(np.isfinite(margin), margin * 1000, np.nan), color="C0")
    ax2.axhline(0.0, color="C3", lw=0.8)
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("margin (mm, > 0 inside)")
    ax2.set_title(f"balance margin ({r.ground} ground)")
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97))
    return _save(fig, path)


TRAJECTORY_COLUMNS_TAIL: Final = ("com_x_m", "com_y_m", "com_z_m", "balance_margin_m")


def write_trajectory_csv(rehearsal: Rehearsal, path: Path | str) -> Path:
    """The rehearsal's trajectory as CSV, one row per frame (docs/rehearsal.md).

    Columns: ``t_s``; for each joint (DOF order) ``<joint>`` (simulated angle, rad) and
    ``<joint>_plan`` (planned angle, rad); ``com_x_m``, ``com_y_m``, ``com_z_m`` (the centre
    of mass, world, m); ``balance_margin_m`` (signed distance of the COM projection from the
    support polygon, positive inside; ``-inf`` with no support, ``nan`` on a fixed base).
    """
    r = rehearsal
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    rows = np.asarray(r.frame_index)
    q, q_plan = r.q_rad[rows], r.q_plan_rad[rows]
    legged = r.sim.floating_base and r.sim.has_feet
    header = ["t_s"]
    for name in r.dof_names:
        header += [name, f"{name}_plan"]
    header += list(TRAJECTORY_COLUMNS_TAIL)
    with out.open("w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(header)
        for i in range(rows.size):
            margin = (support_margin(r.com_m[i, :2], r.support_polygons[i]) if legged
                      else math.nan)
            row = [repr(float(r.frame_t_s[i]))]
            for j in range(len(r.dof_names)):
                row += [repr(float(q[i, j])), repr(float(q_plan[i, j]))]
            row += [repr(float(v)) for v in r.com_m[i]] + [repr(float(margin))]
            w.writerow(row)
    return out


def trajectory_channels(rehearsal: Rehearsal, brep: BRep | None = None) -> list[Any]:
    """The rehearsal as MCAP channels (:mod:`aer_robot.export`), one message per frame at
    its plan time: ``/joints/<joint>`` (``angle_rad`` simulated, ``plan_rad`` planned),
    ``/com`` (``x_m``, ``y_m``, ``z_m``), ``/balance`` (``margin_m``: null on a fixed base
    or with no support), ``/actions`` (``playing``: the names of ``brep``'s actions)."""
    from aer_robot.export import Channel, json_number, number_schema, seconds_to_ns

    r = rehearsal
    rows = np.asarray(r.frame_index)
    t_ns = [seconds_to_ns(t) for t in r.frame_t_s]
    q, q_plan, com = r.q_rad[rows], r.q_plan_rad[rows], r.com_m
    margin = _margins(r)
    joint_schema = number_schema("one joint in one frame", {
        "angle_rad": "simulated angle (rad)", "plan_rad": "planned angle (rad)"})

    def joint(j: int) -> Iterator[tuple[int, dict[str, Any]]]:
        for i, t in enumerate(t_ns):
            yield t, {"angle_rad": json_number(q[i, j]), "plan_rad": json_number(q_plan[i, j])}

    channels = [Channel(f"/joints/{name}", "aer.rehearsal.Joint", joint_schema, joint(j))
                for j, name in enumerate(r.dof_names)]
    channels.append(Channel("/com", "aer.rehearsal.Com", number_schema(
        "centre of mass (world)", {"x_m": "x (m)", "y_m": "y (m)", "z_m": "z (m)"}),
        ((t, {"x_m": json_number(com[i, 0]), "y_m": json_number(com[i, 1]),
              "z_m": json_number(com[i, 2])}) for i, t in enumerate(t_ns))))
    channels.append(Channel("/balance", "aer.rehearsal.Balance", number_schema(
        "balance", {"margin_m": "COM projection's distance inside the support polygon (m)"}),
        ((t, {"margin_m": json_number(margin[i])}) for i, t in enumerate(t_ns))))
    spans = action_spans(brep) if brep is not None else []
    channels.append(Channel("/actions", "aer.rehearsal.Actions", {
        "title": "the actions playing", "type": "object", "required": ["playing"],
        "properties": {"playing": {"type": "array", "items": {"type": "string"}}}},
        ((t, {"playing": playing(spans, float(r.frame_t_s[i]))})
         for i, t in enumerate(t_ns))))
    return channels


def _margins(r: Rehearsal) -> NDArray[np.float64]:
    legged = r.sim.floating_base and r.sim.has_feet
    return np.array([support_margin(r.com_m[i, :2], r.support_polygons[i]) if legged
                     else math.nan for i in range(r.frame_t_s.size)], dtype=np.float64)


def export_trajectory(rehearsal: Rehearsal, path: Path | str, *,
                      brep: BRep | None = None) -> Path:
    """The trajectory as ``.mcap`` (:func:`trajectory_channels`; log time the plan time in
    ns) or ``.csv`` (:func:`write_trajectory_csv`), chosen by the suffix."""
    from aer_robot.export import write_mcap

    out = Path(path)
    if out.suffix.lower() == ".csv":
        return write_trajectory_csv(rehearsal, out)
    if out.suffix.lower() != ".mcap":
        raise SimError(f"{out}: expected a file name ending in .mcap or .csv")
    r = rehearsal
    meta = {"aer-rehearsal": {"robot": r.robot, "mode": r.mode, "ground": r.ground,
                              "plan_hash": r.plan_hash,
                              "dof_names": ",".join(r.dof_names)}}
    if brep is not None:
        meta["aer-rehearsal"]["title"] = variant_title(brep, r.mode)
    return write_mcap(out, trajectory_channels(r, brep), metadata=meta)


def write_report_dir(rehearsal: Rehearsal, report: ValidationReport, out_dir: Path, *,
                     video: bool = True, camera: str = AUTO_CAMERA, brep: BRep | None = None,
                     width: int = 640, height: int = 480, tap: FrameTap | None = None,
                     preset: str | None = None, threads: int | None = None,
                     mark: Callable[[str], None] | None = None) -> dict[str, Path]:
    """Write report.json, summary.txt, trajectory.csv, plots/*.png, contact_sheet.png and
    (with ``video``) rehearsal.mp4 (``width`` x ``height``, captioned with ``brep``'s
    actions; ``preset``, ``threads``: x264's) into ``out_dir``; returns the paths by name.
    With ``brep`` the contact sheet's title names the scene, sketches and edits. With a
    video, each frame is rendered once: the sheet shows the video's frames nearest its
    picks (and ``tap`` keeps the frames it wants too). ``mark(phase)`` is called as each
    phase starts (``plots``, ``video``, ``sheet``: a caller's CPU clock)."""
    mark = mark or (lambda phase: None)
    mark("plots")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    paths["report"] = out / "report.json"
    paths["report"].write_text(report.dumps(), encoding="utf-8")
    paths["summary"] = out / "summary.txt"
    paths["summary"].write_text(report.summary(), encoding="utf-8")
    paths["trajectory"] = write_trajectory_csv(rehearsal, out / "trajectory.csv")
    plots = out / "plots"
    paths["tracking"] = plot_tracking(rehearsal, plots / "tracking.png")
    paths["gains"] = plot_gains(rehearsal, plots / "gains.png")
    if rehearsal.sim.floating_base and rehearsal.sim.has_feet:
        paths["balance"] = plot_balance(rehearsal, plots / "balance.png")
    title = (f"{variant_title(brep, rehearsal.mode)} on {rehearsal.robot}" if brep is not None
             else None)
    sheet: dict[int, Image] | None = None
    if video:
        picks = contact_sheet_frames(rehearsal, among=video_frames(rehearsal))
        mine = FrameTap(set(picks))

        def both(f: int, img: Image) -> None:
            mine(f, img)
            if tap is not None:
                tap(f, img)

        mark("video")
        paths["video"] = write_video(rehearsal, out / "rehearsal.mp4", camera=camera,
                                     brep=brep, width=width, height=height, on_frame=both,
                                     preset=preset, threads=threads)
        sheet = mine.images
    mark("sheet")
    paths["contact_sheet"] = write_contact_sheet(rehearsal, out / "contact_sheet.png",
                                                 camera=camera, title=title, images=sheet)
    return paths


__all__ = ["FrameTap", "caption_font", "check_camera", "contact_sheet_frames",
           "export_trajectory", "fit_image", "frame_caption", "keep_renderers", "moving_dofs",
           "mux_audio", "nearest_frames", "overlay_text", "plot_balance", "plot_gains",
           "plot_tracking", "render_frames", "trajectory_channels", "video_frames",
           "write_contact_sheet", "write_report_dir", "write_trajectory_csv", "write_video"]
