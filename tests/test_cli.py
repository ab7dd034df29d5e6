"""The aer command: plan, sample, explain, properties, and its error reporting."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from aer_robot.cli import main
from aer_robot.cli.properties import properties_markdown


def test_plan_sample_explain(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plan = tmp_path / "plan.json"
    assert main(["plan", "greeting", "--sketch", "energetic", "-o", str(plan), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    data = json.loads(plan.read_text())
    assert data["format"] == "aer-brep/1" and summary["plan_hash"]
    assert data["meta"]["sketches"] == ["sketch:energetic"]

    traj = tmp_path / "t.csv"
    assert main(["sample", str(plan), "--rate", "50", "-o", str(traj)]) == 0
    rows = list(csv.reader(traj.open()))
    assert rows[0][0] == "t" and rows[0][1] == data["dofs"][0]["name"]
    assert len(rows[0]) == 1 + len(data["dofs"])
    assert len(rows) - 1 == int(data["duration_s"] * 50 + 1e-9) + 1
    capsys.readouterr()

    assert main(["explain", str(plan), "--dof", "r_shoulder_roll", "--at", "0.3"]) == 0
    out = capsys.readouterr().out
    assert "{wave 0 0 r_shoulder_roll 0} (moving)" in out
    assert "sketch:energetic" in out and "SetDuration" in out
    assert main(["explain", str(plan), "--dof", "r_shoulder_roll", "--json"]) == 0
    elements = json.loads(capsys.readouterr().out)
    assert len(elements) == len(data["tracks"]["r_shoulder_roll"])


def test_errors_name_the_place_and_exit_2(tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.sketch"
    bad.write_text("SetDuration {*} REL 1.8\nVaryExtnt {*} 0.8\n")
    rc = main(["plan", "greeting", "--sketch", str(bad), "-o", str(tmp_path / "p.json")])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"{bad}:2:1" in err and "VaryExtent" in err
    assert not (tmp_path / "p.json").exists()  # nothing half-done
    assert main(["plan", "greting", "-o", str(tmp_path / "p.json")]) == 2
    assert "greeting" in capsys.readouterr().err
    (tmp_path / "x.json").write_text("{not json")
    assert main(["sample", str(tmp_path / "x.json"), "--rate", "10", "-o", "o.csv"]) == 2


def test_properties_reference_is_generated_and_current(repo: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    assert main(["properties"]) == 0
    listing = capsys.readouterr().out
    for name in ("SetDuration", "VarySuccession", "SetTensionValues", "VaryAmplitude"):
        assert name in listing
    doc = (repo / "docs" / "properties.md").read_text()
    assert doc.strip() == properties_markdown().strip(), (
        "docs/properties.md is stale: regenerate with `aer properties --markdown`")


def test_rehearse_kinematic_writes_report(tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "rep"
    rc = main(["rehearse", "greeting", "--mode", "kinematic", "--report", str(out), "--json",
               "--no-progress"])
    report = json.loads(capsys.readouterr().out)
    assert rc == (0 if report["validated"] else 1)
    assert report["mode"] == "kinematic" and report["metrics"]["realtime_factor"] > 1
    assert {c["name"] for c in report["checks"]} >= {"joint_limits", "self_collision",
                                                      "tracking"}
    saved = json.loads((out / "report.json").read_text())
    assert saved["plan_hash"] == report["plan_hash"]
    assert (out / "contact_sheet.png").stat().st_size > 10_000


def test_demo_runs_end_to_end(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                              monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("AER_VALIDATION_DIR", str(tmp_path / "verdicts"))
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--no-video", "--no-progress"])
    text = capsys.readouterr().out
    assert rc == 0, text
    assert "VALIDATED" in text and str(out / "report.json") in text
    assert json.loads((out / "report.json").read_text())["validated"] is True
    assert list((tmp_path / "verdicts").glob("*.json"))  # the streamer's record exists
    assert (out / "plots" / "tracking.png").is_file()


def test_tension_scale_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import tomllib

    out = tmp_path / "scale.toml"
    assert main(["tension-scale", "--robot", "aer_torso", "--joints", "r_elbow_pitch",
                 "neck_yaw", "-o", str(out), "--plot", str(tmp_path / "c.png")]) == 0
    data = tomllib.loads(out.read_text())
    for joint in ("r_elbow_pitch", "neck_yaw"):
        levels = data["joint"][joint]
        values = [levels[k] for k in ("very_loose", "loose", "medium", "tense", "very_tense")]
        assert values == sorted(values) and values[0] > 0  # tenser levels need more tension
    assert (tmp_path / "c.png").stat().st_size > 5000
    capsys.readouterr()
    # a floating base is pinned at its standing pose (issue 12.9), and the output says so
    assert main(["tension-scale", "--robot", "aer_humanoid", "--joints", "l_elbow_pitch",
                 "-o", str(out)]) == 0
    assert "floating base was pinned" in capsys.readouterr().out
    assert "floating base was pinned" in out.read_text()


def test_watch_replans_on_change(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import threading
    import time

    from aer_robot.cli import build_parser
    from aer_robot.sim.commands.rehearse import WatchEvent, watch

    monkeypatch.setenv("AER_VALIDATION_DIR", str(tmp_path / "verdicts"))
    edits = tmp_path / "live.edits"
    edits.write_text("SetDuration {*} REL 1.0\n")
    args = build_parser().parse_args(["rehearse", "greeting", "--mode", "kinematic",
                                      "--edits", str(edits), "--no-progress"])
    events: list[WatchEvent] = []
    stop = threading.Event()
    th = threading.Thread(target=watch, args=(args,),
                          kwargs={"on_event": events.append, "should_stop": stop.is_set})
    th.start()

    def wait_for(n: int) -> None:
        # each rehearsal may take long on a loaded machine: a bound far above it
        deadline = time.monotonic() + 300
        while len(events) < n and time.monotonic() < deadline:
            time.sleep(0.02)
        assert len(events) >= n, f"{len(events)} of {n} watch events"

    try:
        wait_for(1)
        first = events[0]
        time.sleep(0.05)
        edits.write_text("SetDuration {*} REL 2.0\n")  # slower: a longer performance
        wait_for(2)
        edits.write_text("SetDuraton {*} REL 2.0\n")  # a typo is reported, watching goes on
        wait_for(3)
    finally:
        stop.set()
        th.join(timeout=30)
    assert first.ok and events[1].ok
    d1 = first.report.metrics["sim_duration_s"]
    d2 = events[1].report.metrics["sim_duration_s"]
    assert d2 > 1.5 * d1
    assert not events[2].ok and "did you mean 'SetDuration'" in events[2].text


def test_compare_tabulates_sketch_differences(tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["compare", "greeting", "--sketch", "old_man", "--sketch", "energetic",
               "--no-base", "--no-video", "--out", str(tmp_path), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    old, energetic = out["variants"]
    assert old["label"] == "sketch old_man" and energetic["label"] == "sketch energetic"
    assert old["duration_s"] > 2 * energetic["duration_s"]  # x1.8 vs x0.8 (and holds)
    assert old["range_rad"] < energetic["range_rad"]  # extent 0.8 vs 1.3
    assert old["peak_speed_rad_s"] < energetic["peak_speed_rad_s"]
    assert (tmp_path / "compare_sheet.png").stat().st_size > 20_000
    assert "| sketch old_man |" in (tmp_path / "compare.md").read_text()
