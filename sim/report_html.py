"""A report page per rehearsal (the Review step of 7.1's Perform-Review-Update loop).

``report.html`` sits beside the files :func:`sim.render.write_report_dir` writes and links
them: the video, the contact sheet, the plots, the validation table, and the plan's
provenance for a selected joint (``report.html#dof=r_elbow_pitch`` opens on that joint):
which property from which channel set each attribute of each of its transition elements.
It is a single static file (no server, no network): data is embedded as JSON.
"""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

from aer_robot.brep import BRep

_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<title>aer-robot rehearsal: {title}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5em; color: #222; max-width: 1200px; }}
h1 {{ font-size: 1.4em; }} h2 {{ font-size: 1.1em; margin-top: 1.6em; }}
table {{ border-collapse: collapse; font-size: 0.9em; }}
td, th {{ border: 1px solid #ccc; padding: 3px 7px; text-align: left; vertical-align: top; }}
.ok {{ color: #176b1e; font-weight: bold; }} .fail {{ color: #b00020; font-weight: bold; }}
.warn {{ color: #a05a00; font-weight: bold; }}
img, video {{ max-width: 100%; border: 1px solid #ddd; }}
.verdict {{ font-size: 1.2em; padding: 0.4em 0.8em; display: inline-block; }}
code {{ background: #f3f3f3; padding: 0 3px; }}
</style></head><body>
<h1>Rehearsal of {title}</h1>
<p class="verdict {verdict_class}" id="verdict">{verdict}</p>
<p>{summary_line}</p>
{video}
<h2>Contact sheet</h2>
<img id="contact-sheet" src="{contact_sheet}" alt="contact sheet">
<h2>Validation</h2>
<table id="checks"><tr><th>check</th><th>result</th><th>figures</th></tr>
{check_rows}
</table>
<h2>Plots</h2>
{plots}
<h2>Provenance</h2>
<p>Why a joint moves as it does: every transition element of the selected track, with the
property, channel and label pattern that set each attribute (in merge order).</p>
<label for="dof">joint or signal: </label><select id="dof"></select>
<div id="provenance"></div>
<script id="plan-data" type="application/json">{plan_data}</script>
<script>
const plan = JSON.parse(document.getElementById("plan-data").textContent);
const select = document.getElementById("dof");
const box = document.getElementById("provenance");
function esc(s) {{ return String(s).replace(/[&<>"]/g, c => ({{"&": "&amp;", "<": "&lt;",
  ">": "&gt;", '"': "&quot;"}})[c]); }}
function show(name) {{
  const els = plan.tracks[name] || [];
  if (!els.length) {{ box.innerHTML = "<p>No transition element acts on " + esc(name) +
    ".</p>"; return; }}
  let h = "<table class='prov'><tr><th>element</th><th>time (s)</th><th>value</th>" +
          "<th>attribute</th><th>property</th><th>channel</th><th>level</th><th>params</th></tr>";
  for (const e of els) {{
    const attrs = Object.keys(e.provenance).sort();
    const n = Math.max(1, attrs.reduce((a, k) => a + e.provenance[k].length, 0));
    let first = true;
    for (const k of attrs) for (const p of e.provenance[k]) {{
      h += "<tr>";
      if (first) h += "<td rowspan=" + n + ">" + esc(e.label) + "</td><td rowspan=" + n + ">" +
        e.start_s.toFixed(3) + " + " + e.duration_s.toFixed(3) + " + " + e.hold_s.toFixed(3) +
        "</td><td rowspan=" + n + ">" + (e.value === null ? "(stays)" : e.value.toFixed(4)) +
        "</td>";
      first = false;
      h += "<td>" + esc(k) + "</td><td>" + esc(p[0]) + "</td><td>" + esc(p[1]) + "</td><td>" +
           esc(p[2]) + "</td><td>" + esc(p[3]) + "</td></tr>";
    }}
  }}
  box.innerHTML = h + "</table>";
}}
for (const name of Object.keys(plan.tracks)) {{
  const o = document.createElement("option"); o.value = name; o.textContent = name +
    " (" + plan.tracks[name].length + ")"; select.appendChild(o);
}}
const fromHash = new URLSearchParams(location.hash.slice(1)).get("dof");
select.value = (fromHash && plan.tracks[fromHash]) ? fromHash : plan.first;
select.addEventListener("change", () => {{ show(select.value); location.hash = "dof=" +
  select.value; }});
show(select.value);
</script>
</body></html>
"""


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
                      files: dict[str, Path]) -> Path:
    """Write ``report.html`` into ``out_dir`` linking the given files (by their names)."""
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
        fig_txt = ", ".join(f"{k}={json.dumps(v)[:60]}" for k, v in figures.items())
        rows.append(f"<tr class='check'><td>{html.escape(c['name'])}</td>"
                    f"<td class='{cls}'>{word}</td><td>{html.escape(c.get('message', ''))}"
                    f"<br><small>{html.escape(fig_txt)}</small></td></tr>")
    plots = "\n".join(f"<p><img src='{html.escape(v)}' alt='{html.escape(k)}'></p>"
                      for k, v in rel.items() if k in ("tracking", "gains", "balance"))
    video = (f"<video id='video' src='{html.escape(rel['video'])}' controls loop muted "
             "autoplay playsinline></video>" if "video" in rel else
             "<p>(no video: rehearse with a video to see it here)</p>")
    m = report.get("metrics", {})
    summary = (f"robot <code>{html.escape(str(report.get('robot')))}</code>, mode "
               f"{html.escape(str(report.get('mode')))}, {m.get('sim_duration_s', 0):.2f} s "
               f"simulated at {m.get('realtime_factor', 0):.0f}x real time; plan "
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
    data = json.dumps(plan_page_data(brep), separators=(",", ":")).replace("</", "<\\/")
    page = _PAGE.format(
        title=html.escape(str(brep.meta.get("scene", brep.skeleton.robot))),
        verdict="VALIDATED" if report["validated"] else "NOT VALIDATED",
        verdict_class="ok" if report["validated"] else "fail",
        summary_line=summary, video=video,
        contact_sheet=html.escape(rel.get("contact_sheet", "contact_sheet.png")),
        check_rows="\n".join(rows), plots=plots, plan_data=data)
    path = out / "report.html"
    path.write_text(page, encoding="utf-8")
    return path
