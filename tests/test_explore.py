"""``aer explore`` (issue 16.1): the variant product, failed variants, an interrupted run
and the chosen variant's edits file. Variants are kept cheap: the wave scene, kinematic,
no video or report unless the test is about them."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aer_robot.cli import main
from aer_robot.formats.properties import parse_property_lines
from aer_robot.sim.explore.variants import parse_vary, variants

TENSION = "SetTension {* * * r_shoulder_*} ABS [50, 150, 400]"
CHEAP = ["--mode", "kinematic", "--no-video", "--no-report", "--no-grid", "--no-progress"]


def rows(folder: Path) -> list[dict[str, str]]:
    with (folder / "results.csv").open(encoding="utf-8", newline="") as f:
        return list(csv.DictReader(f))


def test_the_variants_are_the_product_of_the_axes() -> None:
    grid = variants("wave", ["none", "old_man"], ["none", "wave_tension"],
                    [TENSION, "SetHoldTime {greet_wave 2 0} ABS [0.5, 1.5]"])
    assert len(grid) == 2 * 2 * 3 * 2
    assert [v.id for v in grid[:3]] == ["v01", "v02", "v03"]
    combos = {(v.sketch, v.edits and Path(v.edits).name, *v.vary_values) for v in grid}
    assert len(combos) == len(grid)  # every combination once
    assert (None, None, "50", "0.5") in combos
    assert ("old_man", "wave_tension.edits", "400", "1.5") in combos
    last = grid[-1]
    assert (last.sketch, last.vary_values) == ("old_man", ("400", "1.5"))
    # the variant's own edits file: the edits file's lines, then the varied lines, last
    calls = parse_property_lines(last.edits_text, last.edits_name)
    assert [c.line_text.strip() for c in calls[-2:]] == [
        "SetTension {* * * r_shoulder_*} ABS 400", "SetHoldTime {greet_wave 2 0} ABS 1.5"]
    assert len(calls) > 2 and calls[0].name.text == "SetTensionValues"
    first = parse_property_lines(grid[0].edits_text, "x")  # no edits file: the varied lines
    assert [c.line_text.strip() for c in first] == [
        "SetTension {* * * r_shoulder_*} ABS 50", "SetHoldTime {greet_wave 2 0} ABS 0.5"]

def test_vary_lines_are_checked(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    v = parse_vary("SetTension {* * * 20-22, 29-31} ABS [loose, very_tense]")
    assert v.values == ("loose", "very_tense")  # the pattern's commas are not the list's
    assert v.line("loose") == "SetTension {* * * 20-22, 29-31} ABS loose"
    for bad, what in (("SetTension {*} ABS 3", "no [value, ...] list"),
                      ("SetTension {*} ABS [1, 2] [3]", "a second value list"),
                      ("SetTension {*} ABS [1, , 2]", "an empty value"),
                      ("SetTension {*} ABS [1, 1]", "a value given twice")):
        code = main(["explore", "wave", "--vary", bad, "--out", str(tmp_path / "x"), *CHEAP])
        err = capsys.readouterr().err
        assert code == 2, bad
        assert err.startswith("error: --vary 1:1:") and what in err, err
        assert "Traceback" not in err
    assert main(["explore", "wave", "--sketch", "old_mann", "--out", str(tmp_path)]) == 2
    assert "did you mean 'old_man'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()  # bad input: nothing ran


@pytest.fixture(scope="module")
def explored(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int]:
    """A small grid with one value the planner cannot bind: 2 sketches x 2 values."""
    out = tmp_path_factory.mktemp("explore") / "out"
    code = main(["explore", "wave", "--sketch", "none", "--sketch", "old_man", "--vary",
                 "SetTension {* * * r_shoulder_*} ABS [150, bogus]", "--workers", "2",
                 "--out", str(out), *CHEAP])
    return out, code


def test_a_failed_variant_is_a_row_with_its_error(explored: tuple[Path, int]) -> None:
    out, code = explored
    assert code == 1  # some variant failed; the run went on
    table = {r["variant"]: r for r in rows(out)}
    assert sorted(table) == ["v01", "v02", "v03", "v04"]
    for vid in ("v02", "v04"):  # the 'bogus' tension
        r = table[vid]
        assert (r["status"], r["vary1"], r["validated"]) == ("failed", "bogus", "")
        assert f"{out}/variants/{vid}/{vid}.edits:4:37: found 'bogus'" in r["error"]
        assert (out / "variants" / vid / f"{vid}.edits").is_file()  # the file it names
    for vid, sketch in (("v01", "none"), ("v03", "old_man")):
        r = table[vid]
        assert (r["status"], r["sketch"], r["error"]) == ("ok", sketch, "")
        assert r["validated"] in ("yes", "no") and r["worst_check"]
        assert float(r["duration_s"]) > 1 and float(r["range_max_rad"]) > 0.1
        assert len(r["plan_hash"]) == 64
    # old_man stretches the timing (Table 9.1: SetDuration REL 1.8)
    assert float(table["v03"]["plan_duration_s"]) > 1.5 * float(table["v01"]["plan_duration_s"])
    page = (out / "index.html").read_text(encoding="utf-8")
    assert page.count("<tr class='variant'") == 4 and "found &#x27;bogus&#x27;" in page


def test_the_chosen_edits_file_replans_to_the_variants_plan(
        explored: tuple[Path, int], tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from aer_robot.planning import plan_scene

    out, _ = explored
    monkeypatch.chdir(tmp_path)
    assert main(["explore", "choose", str(out), "v03"]) == 0
    said = capsys.readouterr().out
    chosen = tmp_path / "v03.edits"
    assert "re-plan: aer plan wave --sketch old_man --edits v03.edits" in said
    plan = plan_scene("wave", ["old_man"], [str(chosen)], None).dumps()
    assert plan == (out / "variants" / "v03" / "plan.json").read_text(encoding="utf-8")
    # under another name only the edits file's label differs (the plan records its name)
    assert main(["explore", "choose", str(out), "v03", "-o", "chosen.edits"]) == 0
    assert (tmp_path / "chosen.edits").read_bytes() == chosen.read_bytes()
    assert "edits:chosen.edits" in capsys.readouterr().out
    other = plan_scene("wave", ["old_man"], ["chosen.edits"], None).dumps()
    assert other != plan and other.replace("edits:chosen.edits", "edits:v03.edits") == plan
    assert main(["explore", "choose", str(out), "v3"]) == 2
    assert "no variant 'v3'" in capsys.readouterr().err
    assert main(["explore", "choose", str(tmp_path), "v03"]) == 2  # not a run's folder


def test_explore_takes_the_common_output_option(
        explored: tuple[Path, int], tmp_path: Path, capsys: pytest.CaptureFixture[str]
        ) -> None:
    """-o/--out as on every command (issue 15.6): ``choose -o -`` writes the edits text
    to standard output and its notes to standard error; a run's folder cannot be '-'."""
    out, _ = explored
    assert main(["explore", "choose", str(out), "v03", "-o", "-"]) == 0
    cap = capsys.readouterr()
    src = out / "variants" / "v03" / "v03.edits"
    assert cap.out == src.read_text(encoding="utf-8")
    assert "wrote standard output (variant v03: sketch old_man" in cap.err
    assert "re-plan: aer plan wave --sketch old_man --edits FILE" in cap.err
    assert not Path("-").exists()
    assert main(["explore", "wave", "-o", "-", *CHEAP]) == 2
    assert "error: --out" in capsys.readouterr().err and not Path("-").exists()


def test_ctrl_c_keeps_the_finished_rows(tmp_path: Path) -> None:
    """A real SIGINT to a real ``aer explore``: exit 130, the finished rows stay."""
    out = tmp_path / "out"
    values = ", ".join(str(50 + 10 * k) for k in range(12))
    cmd = [sys.executable, "-m", "aer_robot.cli", "explore", "wave", "--sketch", "none",
           "--sketch", "old_man", "--vary", f"SetTension {{* * * r_shoulder_*}} ABS [{values}]",
           "--workers", "1", "-o", str(out), *CHEAP]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "MUJOCO_GL": "egl"})
    try:
        deadline = time.monotonic() + 300.0  # far above any scheduling delay
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / "results.csv").is_file() and len(rows(out)) >= 1:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, stderr
    assert "interrupted: " in stderr and "Traceback" not in stderr
    kept = rows(out)
    assert 1 <= len(kept) < 24
    assert all(r["status"] == "ok" and len(r["plan_hash"]) == 64 for r in kept)
    page = (out / "index.html").read_text(encoding="utf-8")
    assert "interrupted" in page and page.count("<tr class='variant'") == len(kept)


def test_gallery_with_videos_reports_and_the_contact_grid(tmp_path: Path) -> None:
    import imageio.v2 as imageio

    out = tmp_path / "out"
    code = main(["explore", "wave", "--sketch", "none", "--sketch", "energetic", "--mode",
                 "kinematic", "--end", "1.0", "--workers", "2", "--no-progress", "--out",
                 str(out)])
    assert code == 0
    page = (out / "index.html").read_text(encoding="utf-8")
    for vid in ("v01", "v02"):
        vdir = out / "variants" / vid
        for name in ("rehearsal.mp4", "report.html", "report.json", "plan.json",
                     "strip.png", f"{vid}.edits"):
            assert (vdir / name).is_file(), name
        assert f"src='variants/{vid}/rehearsal.mp4'" in page
        assert f"href='variants/{vid}/report.html'" in page
        assert f"download href='variants/{vid}/{vid}.edits'" in page
        assert f"aer explore choose {out.resolve()} {vid} -o {vid}.edits" in page
    for metric in ("duration_s", "peak_speed_rad_s", "tracking_rms_rad"):
        assert f">{metric}</th>" in page  # a sortable column
    # each variant's report.html has the joint plots of aer rehearse -o (issue 15.2)
    moved = _joint_plots_on(out / "variants" / "v01" / "report.html")
    assert "r_shoulder_pitch" in moved, moved  # the wave moves the right arm
    grid = imageio.imread(out / "contact_grid.png")
    strip = imageio.imread(out / "variants" / "v01" / "strip.png")
    assert strip.shape[1] == 6 * 160 and grid.shape[0] > 2 * 100


def _joint_plots_on(page_path: Path) -> set[str]:
    """The joints report.html plots (planned and simulated angle on the video's time): from
    the page's data, and, where Debian's chromium is, from the SVG its script draws."""
    import json
    import re
    import shutil

    text = page_path.read_text(encoding="utf-8")
    m = re.search(r'<script id="time-data" type="application/json">(.*?)</script>', text,
                  re.S)
    assert m is not None
    plots = [p for p in json.loads(m.group(1))["plots"] if p["id"].startswith("dof-")]
    for p in plots:  # planned and simulated, with samples
        assert [s["label"] for s in p["series"]] == ["planned", "simulated"]
        assert len(p["t"]) > 2 and all(len(s["y"]) == len(p["t"]) for s in p["series"])
    names = {p["dof"] for p in plots}
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is not None:
        dom = subprocess.run(
            [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run",
             "--disable-background-networking", "--disable-component-update",
             f"--user-data-dir={page_path.parent / '.chromium'}", "--dump-dom",
             page_path.resolve().as_uri()], capture_output=True, text=True, timeout=300,
            check=True).stdout
        drawn = set(re.findall(r'<svg[^>]*data-plot="dof-([A-Za-z0-9_.-]+)"', dom))
        assert drawn == names, (drawn, names)
    return names
