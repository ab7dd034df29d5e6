"""The rehearsal report page (report.html) works in a real browser: headless Chromium runs
its script, shows the validation table and the provenance of the joint the URL asks for."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from aer_robot.cli import main

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]


def dump_dom(url: str, profile: Path) -> str:
    assert CHROMIUM, "chromium is installed by .ci/run (Debian package chromium)"
    out = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}",
                          "--virtual-time-budget=3000", "--dump-dom", url],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    return out.stdout


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("page")
    rc = main(["rehearse", "greeting", "--mode", "kinematic", "--report", str(out),
               "--no-progress", "--sketch", "old_man", "--size", "160x120"])
    assert rc in (0, 1)
    return out


@pytest.mark.skipif(CHROMIUM is None and not os.environ.get("CI"),
                    reason="needs Debian's chromium (.ci/run installs it; in CI this fails)")
def test_page_renders_checks_and_provenance(report_dir: Path, tmp_path: Path) -> None:
    page = report_dir / "report.html"
    report = json.loads((report_dir / "report.json").read_text())
    dom = dump_dom(page.as_uri() + "#dof=r_forearm_yaw", tmp_path / "profile")
    assert ("VALIDATED" if report["validated"] else "NOT VALIDATED") in dom
    assert dom.count("<tr class=\"check\">") == len(report["checks"])
    # the script ran: the provenance table for the joint of the URL was built in the page
    assert "<table class=\"prov\">" in dom
    assert "{wave 0 0 r_forearm_yaw 0}" in dom
    assert "SetShake" in dom and "sketch:old_man" in dom  # the old man's forearm shake
    assert "contact_sheet.png" in dom and (report_dir / "contact_sheet.png").is_file()
    # without a hash the page opens on the busiest track
    dom2 = dump_dom(page.as_uri(), tmp_path / "profile2")
    assert "<table class=\"prov\">" in dom2
