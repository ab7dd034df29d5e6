"""A report page per rehearsal (the Review step of 7.1's Perform-Review-Update loop).

``report.html`` sits beside what :func:`aer_robot.sim.render.write_report_dir` writes: the
video; the plan's actions and, per moving joint, planned against simulated angle (inline
SVG) on the video's time, with a cursor, click-to-seek and the joint's provenance; the audio
waveform and beats; the contact sheet, validation table and plots. A single static file,
data embedded as JSON. docs/rehearsal.md, "report.html: a report you can scrub".
"""

from __future__ import annotations

import html
import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from aer_robot.brep import BRep

if TYPE_CHECKING:
    from aer_robot.sim.rehearsal import Rehearsal

_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>aer-robot rehearsal: @@TITLE@@</title>
<style>
body { font-family: system-ui, sans-serif; margin: 1.5em; color: #222; max-width: 1240px; }
h1 { font-size: 1.4em; } h2 { font-size: 1.1em; margin-top: 1.6em; }
table { border-collapse: collapse; font-size: 0.9em; }
td, th { border: 1px solid #ccc; padding: 3px 7px; text-align: left; vertical-align: top; }
.ok { color: #176b1e; font-weight: bold; } .fail { color: #b00020; font-weight: bold; }
.warn { color: #a05a00; font-weight: bold; }
img, video { max-width: 100%; border: 1px solid #ddd; }
.verdict { font-size: 1.2em; padding: 0.4em 0.8em; display: inline-block; }
code { background: #f3f3f3; padding: 0 3px; }
dl.head { display: grid; grid-template-columns: max-content auto; gap: 2px 12px; }
dl.head dt { font-weight: bold; } dl.head dd { margin: 0; }
.plots { display: flex; flex-wrap: wrap; gap: 6px; }
svg.plot { background: #fff; border: 1px solid #ddd; cursor: crosshair; }
svg.plot text { font-size: 10px; fill: #333; } svg.plot .span-label { fill: #555; }
svg.plot .cursor { stroke: #d00; stroke-width: 1.5; }
tr.active td { background: #fff3c4; }
#now { font-family: monospace; }
</style></head><body>
<h1 id="title">Rehearsal of @@TITLE@@</h1>
<dl class="head" id="head">@@HEAD@@</dl>
<p class="verdict @@VERDICT_CLASS@@" id="verdict">@@VERDICT@@</p>
<p>@@SUMMARY@@</p>
@@VIDEO@@
<p>time <span id="now">0.00 s</span> <span id="playing"></span></p>
<h2>Timeline and plots</h2>
<p>The plots share the video's time: the red cursor follows playback, a click seeks the
video there and shows the clicked joint's provenance at that time (below). Shaded: the
actions that move the joint.</p>
<div class="plots" id="plots"></div>
<h2>Contact sheet</h2>
<img id="contact-sheet" src="@@CONTACT_SHEET@@" alt="contact sheet">
<h2>Validation</h2>
<table id="checks"><tr><th>check</th><th>result</th><th>figures</th></tr>
@@CHECK_ROWS@@
</table>
<h2>Plot images</h2>
@@PLOT_IMAGES@@
<h2>Provenance</h2>
<p>Why a joint moves as it does: every transition element of the selected track, with the
property, channel and label pattern that set each attribute (in merge order); the element
playing at the selected time is highlighted.</p>
<label for="dof">joint or signal: </label><select id="dof"></select>
<p id="prov-at"></p>
<div id="provenance"></div>
<script id="plan-data" type="application/json">@@PLAN_DATA@@</script>
<script id="time-data" type="application/json">@@TIME_DATA@@</script>
<script>
const plan = JSON.parse(document.getElementById("plan-data").textContent);
const td = JSON.parse(document.getElementById("time-data").textContent);
const select = document.getElementById("dof");
const box = document.getElementById("provenance");
const video = document.getElementById("video");
const NS = "http://www.w3.org/2000/svg";
const W = 380, H = 120, L = 44, R = 8, T = 14, B = 18;
let selectedT = null;
function esc(s) { return String(s).replace(/[&<>"]/g, c => ({"&": "&amp;", "<": "&lt;",
  ">": "&gt;", '"': "&quot;"})[c]); }
function endOf(e) { return e.start_s + e.duration_s + e.hold_s; }
function activeAt(els, t) {
  let best = -1;
  els.forEach((e, i) => { if (e.start_s <= t + 1e-9) best = i; });
  return best;
}
function show(name) {
  const els = plan.tracks[name] || [];
  const at = document.getElementById("prov-at");
  if (!els.length) { box.innerHTML = "<p>No transition element acts on " + esc(name) +
    ".</p>"; at.textContent = ""; return; }
  const act = selectedT === null ? -1 : activeAt(els, selectedT);
  at.textContent = act < 0 ? "" : name + " at t = " + selectedT.toFixed(2) + " s: element " +
    els[act].label + (selectedT > endOf(els[act]) ? " (its target reached, held)" : "");
  let h = "<table class='prov'><tr><th>element</th><th>time (s)</th><th>value</th>" +
          "<th>attribute</th><th>property</th><th>channel</th><th>level</th><th>params</th></tr>";
  els.forEach((e, idx) => {
    const attrs = Object.keys(e.provenance).sort();
    const n = Math.max(1, attrs.reduce((a, k) => a + e.provenance[k].length, 0));
    const cls = idx === act ? " class='active'" : "";
    let first = true;
    const rows = [];
    for (const k of attrs) for (const p of e.provenance[k]) rows.push([k, p]);
    if (!rows.length) rows.push(["", ["", "", "", ""]]);
    for (const [k, p] of rows) {
      h += "<tr" + cls + " data-element='" + idx + "'>";
      if (first) h += "<td rowspan=" + n + ">" + esc(e.label) + "</td><td rowspan=" + n + ">" +
        e.start_s.toFixed(3) + " + " + e.duration_s.toFixed(3) + " + " + e.hold_s.toFixed(3) +
        "</td><td rowspan=" + n + ">" + (e.value === null ? "(stays)" : e.value.toFixed(4)) +
        "</td>";
      first = false;
      h += "<td>" + esc(k) + "</td><td>" + esc(p[0]) + "</td><td>" + esc(p[1]) + "</td><td>" +
           esc(p[2]) + "</td><td>" + esc(p[3]) + "</td></tr>";
    }
  });
  box.innerHTML = h + "</table>";
}
for (const name of Object.keys(plan.tracks)) {
  const o = document.createElement("option"); o.value = name; o.textContent = name +
    " (" + plan.tracks[name].length + ")"; select.appendChild(o);
}
const fromHash = new URLSearchParams(location.hash.slice(1)).get("dof");
select.value = (fromHash && plan.tracks[fromHash]) ? fromHash : plan.first;
select.addEventListener("change", () => { show(select.value); location.hash = "dof=" +
  select.value; });
show(select.value);

// ---- plots on the video's time ----
const t0 = td.t_start_s, t1 = Math.max(td.t_end_s, td.t_start_s + 1e-6);
function xOf(t) { return L + (t - t0) / (t1 - t0) * (W - L - R); }
function tOf(x) { return t0 + (x - L) / (W - L - R) * (t1 - t0); }
function el(tag, attrs, parent) {
  const e = document.createElementNS(NS, tag);
  for (const k in attrs) e.setAttribute(k, attrs[k]);
  if (parent) parent.appendChild(e);
  return e;
}
const PALETTE = ["#cfe3ff", "#ffe0c2", "#d8f2d0", "#f6d3f0", "#fff1a8", "#d9d9f7", "#ffd6d6"];
const spanColour = {};
td.spans.forEach((s, i) => { spanColour[s.name] = PALETTE[i % PALETTE.length]; });
const cursors = [];
function drawPlot(p) {
  const h = p.kind === "timeline" ? 18 + 16 * p.lanes.length : H;
  // data-t0/t1: the plan times at svg x = data-x0/x1 (px), the time axis of every plot
  const svg = el("svg", {width: W, height: h, class: "plot", "data-plot": p.id,
                         "data-dof": p.dof || "", "data-t0": t0, "data-t1": t1,
                         "data-x0": L, "data-x1": W - R});
  el("title", {}, svg).textContent = p.title;
  if (p.kind === "timeline") {
    p.lanes.forEach((lane, li) => {
      const y = 14 + 16 * li;
      el("text", {x: 2, y: y + 11}, svg).textContent = lane;
      for (const s of td.spans.filter(s => s.track === lane)) {
        const r = el("rect", {x: xOf(s.start_s), y: y, height: 14, class: "span",
          width: Math.max(1, xOf(s.end_s) - xOf(s.start_s)), fill: spanColour[s.name],
          stroke: "#999", "data-action": s.name}, svg);
        el("title", {}, r).textContent = s.name + " " + s.start_s.toFixed(2) + "-" +
          s.end_s.toFixed(2) + " s";
        el("text", {x: xOf(s.start_s) + 2, y: y + 11, class: "span-label"}, svg).textContent =
          s.name;
      }
    });
    el("text", {x: L + 4, y: 10}, svg).textContent = p.title;
  } else {
    const ys = p.series.flatMap(s => s.y).filter(v => v !== null);
    let lo = Math.min(...ys), hi = Math.max(...ys);
    if (!isFinite(lo)) { lo = -1; hi = 1; }
    if (hi - lo < 1e-9) { lo -= 0.5; hi += 0.5; }
    const yOf = v => T + (hi - v) / (hi - lo) * (H - T - B);
    for (const s of td.spans.filter(s => (p.actions || []).includes(s.name))) {
      el("rect", {x: xOf(s.start_s), y: T, width: Math.max(1, xOf(s.end_s) - xOf(s.start_s)),
                  height: H - T - B, fill: spanColour[s.name], class: "span",
                  "data-action": s.name}, svg);
      el("text", {x: xOf(s.start_s) + 2, y: T + 10, class: "span-label"}, svg).textContent =
        s.name;
    }
    el("rect", {x: L, y: T, width: W - L - R, height: H - T - B, fill: "none",
                stroke: "#bbb"}, svg);
    for (const b of (p.beats_s || [])) el("line", {x1: xOf(b), x2: xOf(b), y1: T,
      y2: H - B, stroke: "#e377c2", "stroke-width": 0.8, class: "beat", "data-t": b}, svg);
    p.series.forEach((s, si) => {
      let d = "";
      let pen = false;
      s.y.forEach((v, i) => {
        if (v === null) { pen = false; return; }
        d += (pen ? "L" : "M") + xOf(p.t[i]).toFixed(1) + " " + yOf(v).toFixed(1);
        pen = true;
      });
      el("path", {d: d, fill: "none", stroke: s.colour, "stroke-width": 1.2,
                  "stroke-dasharray": s.dash ? "4 2" : "none", class: "series",
                  "data-series": s.label}, svg);
    });
    el("text", {x: L + 4, y: 10}, svg).textContent = p.title + " (" + p.unit + ")";
    el("text", {x: 2, y: T + 8}, svg).textContent = hi.toPrecision(3);
    el("text", {x: 2, y: H - B}, svg).textContent = lo.toPrecision(3);
    el("text", {x: L + 4, y: H - 4}, svg).textContent = t0.toFixed(1) + " s";
    el("text", {x: W - R - 30, y: H - 4}, svg).textContent = t1.toFixed(1) + " s";
  }
  const c = el("line", {x1: xOf(t0), x2: xOf(t0), y1: 0, y2: h, class: "cursor",
                        "data-t": t0}, svg);
  cursors.push(c);
  svg.addEventListener("click", ev => {
    const rect = svg.getBoundingClientRect();
    const t = Math.min(t1, Math.max(t0, tOf(ev.clientX - rect.left)));
    seek(t, p.dof || null);
  });
  document.getElementById("plots").appendChild(svg);
}
function setCursor(t) {
  for (const c of cursors) {
    const x = xOf(Math.min(t1, Math.max(t0, t)));
    c.setAttribute("x1", x); c.setAttribute("x2", x); c.setAttribute("data-t", t);
  }
  document.getElementById("now").textContent = t.toFixed(2) + " s";
  const names = td.spans.filter(s => s.start_s <= t && t <= s.end_s).map(s => s.name);
  document.getElementById("playing").textContent = names.length ? "playing: " +
    names.join(", ") : "";
}
function seek(t, dof) {
  // video time v shows plan time t_start_s + v
  if (video) video.currentTime = t - t0;
  setCursor(t);
  selectedT = t;
  if (dof && plan.tracks[dof]) { select.value = dof; location.hash = "dof=" + dof; }
  show(select.value);
}
td.plots.forEach(drawPlot);
if (video) {
  const follow = () => setCursor(t0 + video.currentTime);
  video.addEventListener("timeupdate", follow);
  video.addEventListener("seeked", follow);
  const tick = () => { follow(); if (!video.paused) requestAnimationFrame(tick); };
  video.addEventListener("play", () => requestAnimationFrame(tick));
}
setCursor(t0);
</script>
</body></html>
"""

#: at most this many samples per series on the page (the CSV has every frame)
PAGE_SAMPLES = 400


@dataclass(frozen=True)
class ActionSpan:
    """An action of the plan on the time line: from its first transition element's start
    to its last element's end (start + duration + hold), and its script track."""

    name: str
    track: str
    start_s: float
    end_s: float

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "track": self.track, "start_s": round(self.start_s, 4),
                "end_s": round(self.end_s, 4)}


def action_spans(brep: BRep) -> list[ActionSpan]:
    """The plan's actions as time spans (in start order). Two instances of one action name
    are one span, from the first's start to the last's end."""
    lo: dict[str, float] = {}
    hi: dict[str, float] = {}
    for elements in brep.tracks.values():
        for e in elements:
            name = str(e.label.action)
            end = e.start_s + e.duration_s + e.hold_s
            lo[name] = min(lo.get(name, e.start_s), e.start_s)
            hi[name] = max(hi.get(name, end), end)
    tracks = {str(a.get("name")): str(a.get("track") or "") for a in
              brep.meta.get("actions", []) if isinstance(a, dict)}
    spans = [ActionSpan(n, tracks.get(n) or "actions", lo[n], hi[n]) for n in lo]
    return sorted(spans, key=lambda s: (s.start_s, s.name))


def playing(spans: Sequence[ActionSpan], t_s: float) -> list[str]:
    """The names of the spans that contain plan time ``t_s``."""
    return [s.name for s in spans if s.start_s <= t_s <= s.end_s]


def _names(items: Any) -> list[str]:
    return [str(x).split(":", 1)[-1] for x in items or []]


def variant_title(brep: BRep, mode: str | None = None) -> str:
    """``scene + sketch a + edits b`` (and ``, mode``): which variant this is."""
    scene = str(brep.meta.get("scene") or f"plan {brep.plan_hash()[:12]}")
    scene = scene.removesuffix(".scene")
    parts = [scene] + [f"sketch {n}" for n in _names(brep.meta.get("sketches"))] + [
        f"edits {n}" for n in _names(brep.meta.get("edits"))]
    return " + ".join(parts) + (f", {mode}" if mode else "")


def round_figures(value: Any, digits: int = 4) -> Any:
    """``value`` with every float rounded to ``digits`` significant digits (lists and
    dicts recursively), for display."""
    if isinstance(value, bool) or value is None or isinstance(value, int | str):
        return value
    if isinstance(value, float):
        return float(f"{value:.{digits}g}") if math.isfinite(value) else value
    if isinstance(value, dict):
        return {k: round_figures(v, digits) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [round_figures(v, digits) for v in value]
    return value


def _figure_text(value: Any, limit: int = 80) -> str:
    text = json.dumps(round_figures(value), separators=(", ", ": "))
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _decimate(n: int) -> NDArray[np.intp]:
    stride = max(1, math.ceil(n / PAGE_SAMPLES))
    idx = np.arange(0, n, stride)
    if n and idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def _series(y: NDArray[Any], idx: NDArray[np.intp], scale: float = 1.0) -> list[float | None]:
    return [round(float(v) * scale, 4) if math.isfinite(float(v)) else None for v in y[idx]]


def time_page_data(rehearsal: Rehearsal | None, brep: BRep) -> dict[str, Any]:
    """What the page plots on the video's time: the action spans, a timeline of them, and
    per moving joint planned vs simulated angle (and the balance margin when legged), on
    plan time; video time v is plan time ``t_start_s + v``."""
    spans = action_spans(brep)
    lanes = list(dict.fromkeys(s.track for s in spans))
    plots: list[dict[str, Any]] = [{"id": "timeline", "kind": "timeline", "title": "actions",
                                    "lanes": lanes}]
    if rehearsal is None:
        end = max([s.end_s for s in spans] + [brep.duration_s])
        plots += waveform_plots(brep, 0.0, end)
        return {"t_start_s": 0.0, "t_end_s": end, "spans": [s.to_json() for s in spans],
                "plots": plots}
    from aer_robot.sim.render import moving_dofs

    r = rehearsal
    rows = np.asarray(r.frame_index)
    idx = _decimate(rows.size)
    t = [round(float(v), 4) for v in r.frame_t_s[idx]]
    acting: dict[str, list[str]] = {}
    for name, elements in brep.tracks.items():
        acting[name] = sorted({str(e.label.action) for e in elements})
    for j in moving_dofs(r):
        name = r.dof_names[j]
        plots.append({"id": f"dof-{name}", "kind": "line", "title": name, "dof": name,
                      "unit": "rad", "t": t, "actions": acting.get(name, []), "series": [
                          {"label": "planned", "y": _series(r.q_plan_rad[rows, j], idx),
                           "colour": "#666", "dash": True},
                          {"label": "simulated", "y": _series(r.q_rad[rows, j], idx),
                           "colour": "#1f77b4", "dash": False}]})
    if r.sim.floating_base and r.sim.has_feet:
        from aer_robot.sim.validate import support_margin

        margin = np.array([support_margin(r.com_m[f, :2], r.support_polygons[f])
                           for f in range(r.frame_t_s.size)])
        plots.append({"id": "balance", "kind": "line", "title": "balance margin",
                      "unit": "mm", "t": t, "actions": [], "series": [
                          {"label": "margin", "y": _series(margin, idx, 1000.0),
                           "colour": "#2ca02c", "dash": False}]})
    t_start = float(r.frame_t_s[0]) if r.frame_t_s.size else 0.0
    t_end = float(r.frame_t_s[-1]) if r.frame_t_s.size else 0.0
    plots += waveform_plots(brep, t_start, t_end)
    return {"t_start_s": t_start, "t_end_s": t_end,
            "spans": [s.to_json() for s in spans], "plots": plots}


def waveform_plots(brep: BRep, start_s: float, end_s: float) -> list[dict[str, Any]]:
    """The row under the plots when the plan's scene names audio: its waveform (the peak
    amplitude per bin, drawn above and below zero) on plan time, the detected beats
    listed in ``beats_s``; no row without audio."""
    from aer_robot.audio import plan_audio

    clip = plan_audio(brep.meta)
    if clip is None or end_s <= start_s:
        return []
    t, peak = clip.envelope(start_s, end_s, PAGE_SAMPLES)
    entry = brep.meta.get("audio", {})
    beats = [b for b in entry.get("beats_s", []) if start_s <= b <= end_s]
    up = [round(float(v), 4) for v in peak]
    return [{"id": "audio", "kind": "line", "title": f"audio {entry.get('file', '')}",
             "unit": "peak", "t": [round(float(v), 4) for v in t], "actions": [],
             "beats_s": beats, "series": [
                 {"label": "peak", "y": up, "colour": "#7f7f7f", "dash": False},
                 {"label": "-peak", "y": [-v for v in up], "colour": "#7f7f7f",
                  "dash": False}]}]


def _label(lb: dict[str, Any]) -> str:
    parts = [str(lb["action"])]
    for k in ("cycle", "pose"):
        parts.append("*" if lb[k] < 0 else str(lb[k]))
    parts.append(lb["dof"] or "*")
    if lb["rep"] >= 0:
        parts.append(str(lb["rep"]))
    return "{" + " ".join(parts) + "}"


def plan_page_data(brep: BRep) -> dict[str, Any]:
    """The provenance the page shows: per track, each element's label, times, value and
    provenance records (a subset of the plan JSON)."""
    tracks: dict[str, list[dict[str, Any]]] = {}
    for name, elements in brep.tracks.items():
        if not elements:
            continue
        tracks[name] = [{
            "label": _label(e.label.to_json()), "start_s": e.start_s,
            "duration_s": e.duration_s, "hold_s": e.hold_s, "value": e.value,
            "provenance": {k: [p.to_json() for p in v] for k, v in e.provenance.items()},
        } for e in elements]
    first = max(tracks, key=lambda k: len(tracks[k])) if tracks else ""
    return {"tracks": tracks, "first": first}


def write_report_html(out_dir: Path, report: dict[str, Any], brep: BRep,
                      files: dict[str, Path], rehearsal: Rehearsal | None = None) -> Path:
    """Write ``report.html`` into ``out_dir`` linking the given files (by their names); with
    ``rehearsal`` the page plots its trajectory on the video's time."""
    out = Path(out_dir)
    rel = {k: Path(v).relative_to(out).as_posix() if Path(v).is_relative_to(out)
           else Path(v).as_uri() for k, v in files.items()}
    rows = []
    for c in report["checks"]:
        if not c.get("applicable", True):
            cls, word = "warn", "n/a"
        elif c["ok"]:
            cls, word = "ok", "ok"
        else:
            cls, word = ("fail", "FAIL") if c.get("severity", "error") == "error" else (
                "warn", "warn")
        figures = {k: v for k, v in c.items() if k not in ("name", "ok", "message",
                                                              "severity", "applicable")}
        fig_txt = ", ".join(f"{k}={_figure_text(v)}" for k, v in figures.items())
        rows.append(f"<tr class='check'><td>{html.escape(c['name'])}</td>"
                    f"<td class='{cls}'>{word}</td><td>{html.escape(c.get('message', ''))}"
                    f"<br><small class='figures'>{html.escape(fig_txt)}</small></td></tr>")
    images = "\n".join(f"<p><img src='{html.escape(v)}' alt='{html.escape(k)}'></p>"
                       for k, v in rel.items() if k in ("tracking", "gains", "balance"))
    video = (f"<video id='video' src='{html.escape(rel['video'])}' controls loop muted "
             "autoplay playsinline preload='auto'></video>" if "video" in rel else
             "<p>(no video: rehearse with -o DIR and without --no-video to see it "
             "here)</p>")
    m = report.get("metrics", {})
    summary = (f"{m.get('sim_duration_s', 0):.2f} s simulated at "
               f"{m.get('realtime_factor', 0):.0f}x real time; plan "
               f"<code>{html.escape(str(report.get('plan_hash', ''))[:12])}</code>")
    ground = m.get("ground") if report.get("mode") == "dynamic" else None
    if ground is not None:
        summary += f"; ground <code>{html.escape(str(ground))}</code>"
    if ground == "sticky":
        summary += (" <b class='warn'>(sticky ground welds the feet, 7.7: a rehearsal "
                    "shortcut for exploration, not a verdict for the streamer; rehearse "
                    "with --ground floor)</b>")
    if "trajectory" in rel:
        summary += f"; <a href='{html.escape(rel['trajectory'])}'>trajectory.csv</a>"
    scene = str(brep.meta.get("scene") or "(a plan without a scene)").removesuffix(".scene")
    head_items = [("scene", scene),
                  ("sketches", ", ".join(_names(brep.meta.get("sketches"))) or "none"),
                  ("edits", ", ".join(_names(brep.meta.get("edits"))) or "none"),
                  ("robot", str(report.get("robot") or brep.skeleton.robot)),
                  ("mode", str(report.get("mode", "")))]
    head = "".join(f"<dt>{html.escape(k)}</dt><dd id='head-{k}'>{html.escape(v)}</dd>"
                   for k, v in head_items)
    data = json.dumps(plan_page_data(brep), separators=(",", ":")).replace("</", "<\\/")
    tdata = json.dumps(time_page_data(rehearsal, brep), separators=(",", ":"),
                       allow_nan=False).replace("</", "<\\/")
    fields = {
        "TITLE": html.escape(variant_title(brep)),
        "HEAD": head,
        "VERDICT": "VALIDATED" if report["validated"] else "NOT VALIDATED",
        "VERDICT_CLASS": "ok" if report["validated"] else "fail",
        "SUMMARY": summary, "VIDEO": video,
        "CONTACT_SHEET": html.escape(rel.get("contact_sheet", "contact_sheet.png")),
        "CHECK_ROWS": "\n".join(rows), "PLOT_IMAGES": images,
        "PLAN_DATA": data, "TIME_DATA": tdata,
    }
    page = re.sub(r"@@([A-Z_]+)@@", lambda mt: fields[mt.group(1)], _PAGE)
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
