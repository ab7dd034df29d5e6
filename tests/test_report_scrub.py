"""A report you can scrub (issue 15, 2): report.html's plots share the video's time. Headless
Chromium, driven over the DevTools protocol (``--remote-debugging-pipe``: real, trusted
mouse clicks), plays the page: a click on a plot seeks the video to the clicked time and
shows the joint's provenance there, the cursor follows the video's currentTime, the
actions are shaded and named, the header names the variant, the figures are rounded; the
video carries the timecode and the actions, the contact sheet's title names the scene."""

from __future__ import annotations

import fcntl
import json
import os
import re
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from aer_robot.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--autoplay-policy=no-user-gesture-required", "--remote-debugging-pipe"]
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None and not os.environ.get("CI"),
    reason="needs Debian's chromium (.ci/run installs it; in CI this fails)")
TIMEOUT_S = 120.0  # far above any page's load or seek on a loaded machine


class Browser:
    """Chromium over the DevTools protocol on a pipe (fd 3 in, fd 4 out, NUL-framed JSON)."""

    def __init__(self, profile: Path) -> None:
        assert CHROMIUM, "chromium is installed by .ci/run (Debian package chromium)"
        to_r, self._to_w = os.pipe()
        self._from_r, from_w = os.pipe()

        def child_fds() -> None:  # in the child, before exec: its fds 3 and 4 the pipes
            a = fcntl.fcntl(to_r, fcntl.F_DUPFD, 10)  # out of the way of 3 and 4 first
            b = fcntl.fcntl(from_w, fcntl.F_DUPFD, 10)
            os.dup2(a, 3)  # dup2 makes them inheritable; the pipes' own fds are not
            os.dup2(b, 4)

        # close_fds=False: Popen would close 3 and 4 after preexec_fn; os.pipe's fds are
        # non-inheritable, so only 3 and 4 (and the std streams) reach chromium
        self.proc = subprocess.Popen([CHROMIUM, *FLAGS, f"--user-data-dir={profile}",
                                      "about:blank"], close_fds=False,
                                     preexec_fn=child_fds, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL)
        os.close(to_r)
        os.close(from_w)
        self._buf = b""
        self._id = 0
        self.session: str | None = None

    def send(self, method: str, params: dict[str, Any] | None = None, *,
             session: bool = True) -> dict[str, Any]:
        self._id += 1
        msg: dict[str, Any] = {"id": self._id, "method": method, "params": params or {}}
        if session and self.session:
            msg["sessionId"] = self.session
        os.write(self._to_w, json.dumps(msg).encode() + b"\0")
        while True:
            reply = self._read()
            if reply.get("id") == self._id:
                assert "error" not in reply, (method, reply["error"])
                return dict(reply.get("result", {}))

    def _read(self) -> dict[str, Any]:
        while b"\0" not in self._buf:
            chunk = os.read(self._from_r, 1 << 16)
            assert chunk, "chromium closed the DevTools pipe"
            self._buf += chunk
        raw, self._buf = self._buf.split(b"\0", 1)
        return dict(json.loads(raw))

    def open(self, url: str) -> None:
        target = self.send("Target.createTarget", {"url": "about:blank"}, session=False)
        self.session = self.send("Target.attachToTarget", {
            "targetId": target["targetId"], "flatten": True}, session=False)["sessionId"]
        self.send("Page.enable")
        self.send("Runtime.enable")
        self.send("Emulation.setDeviceMetricsOverride", {
            "width": 1280, "height": 900, "deviceScaleFactor": 1, "mobile": False})
        self.send("Page.navigate", {"url": url})
        self.wait("document.readyState === 'complete' && !!document.getElementById('plots')")

    def js(self, expression: str) -> Any:
        """Evaluate (awaiting a promise) in the page; the value."""
        out = self.send("Runtime.evaluate", {"expression": expression, "awaitPromise": True,
                                             "returnByValue": True})
        assert "exceptionDetails" not in out, out["exceptionDetails"]
        return out["result"].get("value")

    def wait(self, condition: str) -> None:
        """Poll until ``condition`` is true in the page (timeout far above any load)."""
        deadline = time.monotonic() + TIMEOUT_S
        while not self.js(f"!!({condition})"):
            assert time.monotonic() < deadline, f"page never reached: {condition}"
            time.sleep(0.05)

    def click(self, x: float, y: float) -> None:
        for kind in ("mouseMoved", "mousePressed", "mouseReleased"):
            self.send("Input.dispatchMouseEvent", {"type": kind, "x": x, "y": y,
                                                   "button": "left", "clickCount": 1})

    def close(self) -> None:
        self.proc.terminate()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._to_w)
        os.close(self._from_r)


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("scrub")
    mp = pytest.MonkeyPatch()
    mp.setenv("AER_VALIDATION_DIR", str(out / "v"))
    try:
        rc = main(["rehearse", "wave", "--mode", "kinematic", "-o", str(out / "r"),
                   "--no-progress", "--size", "160x120"])
    finally:
        mp.undo()
    assert rc in (0, 1)
    return out / "r"


@pytest.fixture
def page(report_dir: Path, tmp_path: Path) -> Iterator[Browser]:
    b = Browser(tmp_path / "profile")
    try:
        b.open((report_dir / "report.html").as_uri())
        # the page's video loads (H.264 in Debian's chromium): else nothing can be scrubbed
        b.wait("document.getElementById('video').readyState >= 1")
        yield b
    finally:
        b.close()


SEEKED = ("new Promise(r => { const v = document.getElementById('video'); "
          "if (!v.seeking) r(true); else v.addEventListener('seeked', () => r(true), "
          "{once: true}); })")


def plot_geometry(b: Browser, plot: str) -> dict[str, float]:
    return dict(b.js(f"""(() => {{ const s = document.querySelector('svg[data-plot="{plot}"]');
        s.scrollIntoView({{block: 'center'}}); const r = s.getBoundingClientRect();
        return {{left: r.left, top: r.top, height: r.height,
                 t0: +s.dataset.t0, t1: +s.dataset.t1, x0: +s.dataset.x0,
                 x1: +s.dataset.x1}}; }})()"""))


def client_x(g: dict[str, float], t_s: float) -> float:
    return g["left"] + g["x0"] + (t_s - g["t0"]) / (g["t1"] - g["t0"]) * (g["x1"] - g["x0"])


@needs_chromium
def test_click_on_a_plot_seeks_the_video_and_shows_provenance(page: Browser) -> None:
    b = page
    b.js("document.getElementById('video').pause()")
    g = plot_geometry(b, "dof-r_elbow_pitch")
    assert g["t0"] == 0.0 and 3.0 < g["t1"] < 4.0  # the wave: 3.6 s
    seconds_per_px = (g["t1"] - g["t0"]) / (g["x1"] - g["x0"])
    for want_s in (2.5, 0.8):
        b.click(client_x(g, want_s), g["top"] + g["height"] / 2)
        b.js(SEEKED)
        got = b.js("document.getElementById('video').currentTime")
        assert abs(got - want_s) <= seconds_per_px, (got, want_s)
    # the click chose the joint and the time: its provenance, the element playing marked
    assert b.js("document.getElementById('dof').value") == "r_elbow_pitch"
    assert b.js("document.querySelectorAll('#provenance tr.active').length") >= 1
    at = b.js("document.getElementById('prov-at').textContent")
    m = re.match(r"r_elbow_pitch at t = (\d+\.\d\d) s: element \{greet_wave ", at)
    assert m and abs(float(m.group(1)) - 0.8) <= seconds_per_px + 0.005, at
    # and the cursor sits where the click was
    cursor_t = float(b.js("document.querySelector('svg[data-plot=\"dof-r_elbow_pitch\"] "
                          ".cursor').dataset.t"))
    assert abs(cursor_t - 0.8) <= seconds_per_px
    # the timeline strip seeks too
    tl = plot_geometry(b, "timeline")
    b.click(client_x(tl, 3.0), tl["top"] + tl["height"] - 4)
    b.js(SEEKED)
    assert abs(b.js("document.getElementById('video').currentTime") - 3.0) <= seconds_per_px


@needs_chromium
def test_cursor_follows_the_video(page: Browser) -> None:
    b = page
    b.js("document.getElementById('video').pause()")
    g = plot_geometry(b, "dof-r_elbow_pitch")
    for t_s in (1.25, 3.0):
        b.js(f"document.getElementById('video').currentTime = {t_s}")
        b.js(SEEKED)
        b.wait(f"Math.abs(+document.querySelector('.cursor').dataset.t - {t_s}) < 1e-6")
        xs = b.js("[...document.querySelectorAll('svg.plot .cursor')].map("
                  "c => +c.getAttribute('x1'))")
        want_x = g["x0"] + t_s / (g["t1"] - g["t0"]) * (g["x1"] - g["x0"])
        assert len(xs) >= 2 and np.allclose(xs, want_x, atol=1e-6), (xs, want_x)
        assert b.js("document.getElementById('now').textContent") == f"{t_s:.2f} s"
    # playing: after a pause the cursor is at the video's time
    b.js("document.getElementById('video').currentTime = 0.5")
    b.js(SEEKED)
    b.js("document.getElementById('video').play()")
    b.wait("document.getElementById('video').currentTime > 0.7")
    b.js("new Promise(r => { const v = document.getElementById('video'); "
         "v.addEventListener('pause', () => setTimeout(() => r(true), 0), {once: true}); "
         "v.pause(); })")
    v_t = b.js("document.getElementById('video').currentTime")
    b.wait(f"Math.abs(+document.querySelector('.cursor').dataset.t - {v_t}) < 1e-6")


@needs_chromium
def test_spans_header_and_figures(page: Browser, report_dir: Path) -> None:
    b = page
    # the timeline names the action; the elbow's plot shades it
    assert "greet_wave" in b.js("[...document.querySelectorAll('svg[data-plot=\"timeline\"] "
                                ".span-label')].map(t => t.textContent).join(',')")
    assert b.js("document.querySelectorAll('svg[data-plot=\"dof-r_elbow_pitch\"] "
                "rect.span[data-action=\"greet_wave\"]').length") == 1
    assert b.js("document.querySelectorAll('svg.plot path.series').length") >= 4
    head = {k: b.js(f"document.getElementById('head-{k}').textContent")
            for k in ("scene", "sketches", "edits", "robot", "mode")}
    assert head == {"scene": "wave", "sketches": "none", "edits": "none",
                    "robot": "aer_humanoid", "mode": "kinematic"}, head
    assert b.js("document.title").endswith(": wave")
    figures = b.js("[...document.querySelectorAll('small.figures')].map("
                   "s => s.textContent).join(' ')")
    numbers = re.findall(r"\d+\.\d+", figures)
    checks = json.loads((report_dir / "report.json").read_text())["checks"]
    margin = next(c["min_margin_m"] for c in checks if c["name"] == "balance")
    assert f"min_margin_m={float(f'{margin:.4g}')!r}" in figures  # 4 significant digits
    long = [n for n in numbers if len(n.replace(".", "").lstrip("0")) > 4]
    assert not long, long
    # the video seen by the page is the report's own
    assert b.js("document.getElementById('video').getAttribute('src')") == "rehearsal.mp4"
    assert (report_dir / "plots" / "tracking.png").is_file()  # the PNG plots stay


def test_header_and_title_name_the_sketch(tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch) -> None:
    """Without a browser: the page's header, the contact sheet's title, the video's
    caption (its timecode and the actions playing) for a sketched variant."""
    from aer_robot.planning import plan_scene
    from aer_robot.sim.render import frame_caption
    from aer_robot.sim.report_html import action_spans, round_figures, variant_title

    brep = plan_scene("greeting", ["old_man"], [], None)
    assert variant_title(brep, "dynamic") == "greeting + sketch old_man, dynamic"
    spans = action_spans(brep)
    wave = next(s for s in spans if s.name == "wave")
    assert wave.start_s == 0.0 and wave.end_s > 1.0 and wave.track == "arms"
    mid = 0.5 * (wave.start_s + wave.end_s)
    cap = frame_caption(mid, spans)
    assert re.fullmatch(r"\d\d:\d\d\.\d\d", cap[0]) and "wave" in cap[1].split(", ")
    assert frame_caption(75.5, spans)[0] == "01:15.50"
    assert round_figures({"a": 0.123456789, "b": [1.0000001, 7], "c": "x"}) == {
        "a": 0.1235, "b": [1.0, 7], "c": "x"}


def test_video_carries_timecode_and_camera_size(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """``--video`` with ``--size``: the MP4 is that size and its frames carry a caption
    (the top-left band differs from the uncaptioned render of the same frame)."""
    import imageio.v2 as imageio

    from aer_robot.planning import plan_scene
    from aer_robot.sim.render import render_frames
    from aer_robot.sim.simulate import rehearse

    monkeypatch.setenv("AER_VALIDATION_DIR", str(tmp_path / "v"))
    mp4 = tmp_path / "wave.mp4"
    assert main(["rehearse", "wave", "--mode", "kinematic", "--video", str(mp4),
                 "--size", "160x96", "--no-progress"]) in (0, 1)
    reader = imageio.get_reader(str(mp4))
    try:
        assert reader.get_meta_data()["size"] == (160, 96)
        frame = reader.get_data(10)
    finally:
        reader.close()
    brep = plan_scene("wave", [], [], None)
    r = rehearse(brep, brep.meta.get("robot_config") or brep.skeleton.robot, "kinematic")
    plain = next(render_frames(r, width=160, height=96, frames=[20]))  # 50 Hz: video 10
    band = (slice(0, 10), slice(0, 40))
    assert np.abs(frame[band].astype(int) - plain[band].astype(int)).mean() > 20
    assert np.abs(frame[60:, 60:].astype(int) - plain[60:, 60:].astype(int)).mean() < 10
    # a camera the model lacks is bad input, named
    assert main(["rehearse", "wave", "--mode", "kinematic", "--video", str(mp4),
                 "--camera", "nosuch", "--no-progress"]) == 2
    assert "--camera" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(["rehearse", "wave", "--video", str(mp4), "--size", "161x96"])
    assert exc.value.code == 2
