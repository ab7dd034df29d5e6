"""The contact grid and the ``index.html`` gallery of an exploration (thesis 9.3, Fig 9.2).

``contact_grid.png`` puts every variant in a row at the same moments (the same fractions
of each one's length, as ``aer compare``). ``index.html`` is a static page: a table of the
variants, sortable by any column (click its header), each row with its contact-grid strip,
video and report, and a *choose* button that shows the ``aer explore choose`` command and
offers the variant's edits file as a download (a static page cannot write files).
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from aer_robot.sim.explore.worker import METRICS


def write_contact_grid(out: Path, rows: Sequence[dict[str, str]]) -> Path | None:
    """``contact_grid.png`` from each variant's ``strip.png`` (None if no variant has one)."""
    import imageio.v2 as imageio
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    strips = []
    for r in rows:
        p = out / "variants" / r["variant"] / "strip.png"
        strips.append((r, np.asarray(imageio.imread(p)) if p.is_file() else None))
    shapes = [s.shape for _, s in strips if s is not None]
    if not shapes:
        return None
    h, w = max(s[0] for s in shapes), max(s[1] for s in shapes)
    fig, axes = plt.subplots(len(strips), 1, figsize=(w / 90, len(strips) * (h / 90 + 0.3)),
                             squeeze=False)
    for ax, (r, img) in zip(axes[:, 0], strips, strict=True):
        ax.set_xticks([])
        ax.set_yticks([])
        if img is None:
            ax.imshow(np.full((h, w, 3), 235, dtype=np.uint8))
            ax.text(w / 2, h / 2, f"{r['variant']} failed", ha="center", va="center")
        else:
            ax.imshow(img)
        ax.set_ylabel(r["variant"], fontsize=9)
        ax.set_title(_title(r), fontsize=7, loc="left")
    fig.suptitle("every variant at the same moments (fractions of its length)", fontsize=9)
    fig.tight_layout()
    path = out / "contact_grid.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _title(r: dict[str, str]) -> str:
    parts = [f"sketch {r['sketch']}", f"edits {r['edits']}"]
    if r.get("vary"):
        parts.append(r["vary"])
    verdict = ("validated" if r.get("validated") == "yes" else
               f"not validated ({r.get('worst_check')})" if r.get("status") == "ok" else "failed")
    return " | ".join([*parts, verdict])


def write_index(out: Path, rows: Sequence[dict[str, str]], *, scene: str,
                command: str, finished: bool) -> Path:
    """``index.html``: the gallery of the rows (all of them, or those an interrupted run
    finished)."""
    folder = out.resolve()
    cols = ["variant", "sketch", "edits", "vary", "validated", "worst_check", *METRICS]
    head = "".join(f"<th data-col='{i}' title='sort by {html.escape(c)}'>{html.escape(c)}</th>"
                   for i, c in enumerate(cols))
    body = []
    for r in rows:
        vid = r["variant"]
        vdir = f"variants/{vid}"
        cells = []
        for c in cols:
            v = r.get(c, "")
            cls = ""
            if c == "validated":
                cls = " class='ok'" if v == "yes" else " class='fail'"
                v = v or "failed"
            cells.append(f"<td{cls} data-v='{html.escape(v)}'>{html.escape(v)}</td>")
        media = []
        if (out / vdir / "strip.png").is_file():
            media.append(f"<img class='strip' src='{vdir}/strip.png' alt='{vid}'>")
        if (out / vdir / "rehearsal.mp4").is_file():
            media.append(f"<video src='{vdir}/rehearsal.mp4' controls muted loop "
                         "preload='none' width='240'></video>")
        links = [f"<a href='{vdir}/{name}'>{label}</a>" for name, label in (
            ("report.html", "report"), ("summary.txt", "summary"), ("report.json", "json"),
            ("plan.json", "plan")) if (out / vdir / name).is_file()]
        if r.get("error"):
            media.append(f"<pre class='err'>{html.escape(r['error'])}</pre>")
        choose = (f"aer explore choose {_quote(str(folder))} {vid} -o {vid}.edits")
        edits = f"{vdir}/{vid}.edits"
        body.append(
            f"<tr class='variant' id='{vid}'>{''.join(cells)}"
            f"<td>{' '.join(media)}<br>{' · '.join(links)}</td>"
            f"<td><button onclick='choose(this)' data-cmd='{html.escape(choose)}'>choose"
            f"</button> <a download href='{edits}'>{vid}.edits</a>"
            f"<code class='cmd' hidden></code></td></tr>")
    grid = ("<p><img src='contact_grid.png' alt='contact grid' style='max-width:100%'></p>"
            if (out / "contact_grid.png").is_file() else "")
    note = "" if finished else ("<p class='fail'>interrupted: the variants that finished "
                                "are listed</p>")
    page = _PAGE.format(
        title=html.escape(f"aer explore: {scene}"), command=html.escape(command), note=note,
        n=len(rows), head=head, rows="\n".join(body), grid=grid)
    path = out / "index.html"
    path.write_text(page, encoding="utf-8")
    return path


def _quote(s: str) -> str:
    import shlex

    return shlex.quote(s)


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body{{font-family:sans-serif;margin:1em}} table{{border-collapse:collapse;font-size:12px}}
th,td{{border:1px solid #ccc;padding:3px 5px;vertical-align:top}}
th{{cursor:pointer;background:#eee}} th.asc::after{{content:" \\25B2"}}
th.desc::after{{content:" \\25BC"}} .ok{{color:#070}} .fail{{color:#b00}}
img.strip{{height:100px}} pre.err{{white-space:pre-wrap;max-width:40em;color:#b00}}
code.cmd{{display:block;background:#f6f6f6;padding:3px;user-select:all}}
</style></head><body>
<h1>{title}</h1>
<p><code>{command}</code>: {n} variants. Click a column's header to sort by it; <b>choose</b>
shows the command that writes the variant as an edits file (or download it).</p>
{note}
<table id="variants"><thead><tr>{head}<th>rehearsal</th><th>choose</th></tr></thead>
<tbody>
{rows}
</tbody></table>
{grid}
<script>
function choose(btn){{
  const code = btn.parentElement.querySelector("code.cmd");
  code.textContent = btn.dataset.cmd; code.hidden = false;
  if (navigator.clipboard) navigator.clipboard.writeText(btn.dataset.cmd).catch(() => {{}});
}}
document.querySelectorAll("#variants th[data-col]").forEach(th => th.addEventListener(
  "click", () => {{
    const col = +th.dataset.col, tbody = document.querySelector("#variants tbody");
    const asc = !th.classList.contains("asc");
    document.querySelectorAll("#variants th").forEach(h => h.classList.remove("asc", "desc"));
    th.classList.add(asc ? "asc" : "desc");
    const key = tr => tr.children[col].dataset.v;
    const rows = [...tbody.rows].sort((a, b) => {{
      const x = key(a), y = key(b), nx = parseFloat(x), ny = parseFloat(y);
      const c = (x === "" || y === "") ? (x === "") - (y === "")
        : (!isNaN(nx) && !isNaN(ny)) ? nx - ny : x.localeCompare(y);
      return asc ? c : -c;
    }});
    rows.forEach(r => tbody.appendChild(r));
  }}));
</script>
</body></html>
"""


__all__ = ["write_contact_grid", "write_index"]
