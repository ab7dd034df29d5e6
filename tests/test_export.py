"""Standard data out (issue 15, 5): ``aer telemetry LOG --export FILE.mcap|.csv`` and
``aer rehearse ... --export FILE.mcap|.csv``, read back with the ``mcap`` library's reader
(what Foxglove reads) and the csv module, against the log and the rehearsal."""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
from collections import defaultdict
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from aer_robot.cli import main
from aer_robot.hardware.telemetry import CYCLE_FIELDS, JOINT_FIELDS, read_log
from aer_robot.hardware.testing import write_rig


def read_mcap(path: Path) -> tuple[dict[str, Any], dict[str, list[tuple[int, Any]]], Any]:
    """(channels by topic, messages by topic as (log_time_ns, decoded JSON), summary)."""
    msgs: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        channels = {c.topic: c for c in summary.channels.values()}
        for schema, channel, message in reader.iter_messages(log_time_order=True):
            assert schema is not None and schema.encoding == "jsonschema"
            assert channel.message_encoding == "json"
            json.loads(schema.data)  # the schema is JSON
            msgs[channel.topic].append((message.log_time, json.loads(message.data)))
    return channels, msgs, summary


@pytest.fixture(scope="module")
def performed_log(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A real performance log: the rig on the emulated bus (lockstep), via ``aer perform``."""
    tmp = tmp_path_factory.mktemp("perf")
    robot, scene = write_rig(tmp)
    link = tmp / "dxl"
    proc = subprocess.Popen([sys.executable, "-m", "aer_robot.hardware.emulator",
                             "--robot", str(robot),
                             "--link", str(link)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    for line in proc.stdout:
        if line.startswith("READY"):
            break
    try:
        log = tmp / "run.tel"
        code = main(["perform", str(scene), "--robot", str(robot), "--port", str(link),
                     "--lockstep", "--soft-start", "0.3", "--soft-stop", "0.2", "--force",
                     "--telemetry", str(log)])
        assert code == 0
        yield log
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0


def test_telemetry_export_mcap(performed_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    assert main(["telemetry", str(performed_log), "--export", str(out)]) == 0
    log = read_log(performed_log)
    r = log.records
    channels, msgs, summary = read_mcap(out)
    assert set(channels) == {"/cycle", "/events"} | {f"/joints/{j}" for j in log.joints}
    want_ns = [round(float(t) * 1e9) for t in r["t_s"]]
    assert summary.statistics.message_count == len(r) * (len(log.joints) + 1) + len(log.events)
    cyc = msgs["/cycle"]
    assert len(cyc) == len(r)
    assert [t for t, _ in cyc] == want_ns  # log time: the performance's clock, ns
    assert set(cyc[0][1]) == set(CYCLE_FIELDS)
    assert [m["phase"] for _, m in cyc] == r["phase"].tolist()
    assert [m["cycle"] for _, m in cyc] == r["cycle"].tolist()
    for j, name in enumerate(log.joints):
        got = msgs[f"/joints/{name}"]
        assert len(got) == len(r) and set(got[0][1]) == set(JOINT_FIELDS)
        for field in ("plan_rad", "cmd_rad", "meas_rad", "temperature_c"):
            vals = np.array([np.nan if m[field] is None else m[field] for _, m in got])
            np.testing.assert_array_equal(vals, r[field][:, j].astype(np.float64))
    # the plan moved something: the values carry the motion, not constants
    assert np.ptp(r["plan_rad"]) > 0.05
    assert len(msgs["/events"]) == len(log.events)
    meta = {}
    with out.open("rb") as f:
        for rec in make_reader(f).iter_metadata():
            meta[rec.name] = rec.metadata
    assert json.loads(meta["aer-telemetry"]["joints"]) == log.joints


def test_telemetry_export_csv(performed_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.csv"
    assert main(["telemetry", str(performed_log), "--export", str(out)]) == 0
    log = read_log(performed_log)
    with out.open(encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], rows[1:]
    assert header[:6] == ["t_s", *CYCLE_FIELDS]
    assert len(header) == 6 + len(log.joints) * len(JOINT_FIELDS)
    assert len(body) == len(log.records)
    j = log.joints[1]
    col = header.index(f"{j}.meas_rad")
    np.testing.assert_array_equal([float(row[col]) for row in body],
                                  log.column("meas_rad", j).astype(np.float64))
    assert [float(row[0]) for row in body] == log.records["t_s"].tolist()


def test_telemetry_export_bad_suffix(performed_log: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["telemetry", str(performed_log), "--export", str(tmp_path / "x.bag")]) == 2
    err = capsys.readouterr().err
    assert "--export" in err and ".mcap or .csv" in err and "Traceback" not in err


def test_rehearse_export_mcap_and_csv(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from aer_robot.planning import plan_scene
    from aer_robot.sim.simulate import rehearse

    monkeypatch.setenv("AER_VALIDATION_DIR", str(tmp_path / "v"))
    out = tmp_path / "wave.mcap"
    code = main(["rehearse", "wave", "--mode", "kinematic", "--export", str(out),
                 "--no-progress"])
    assert code in (0, 1)
    # the same rehearsal again, to compare values (kinematic playback is deterministic)
    brep = plan_scene("wave", [], [], None)
    r = rehearse(brep, brep.meta.get("robot_config") or brep.skeleton.robot, "kinematic")
    channels, msgs, _ = read_mcap(out)
    assert {f"/joints/{n}" for n in r.dof_names} <= set(channels)
    assert {"/com", "/balance", "/actions"} <= set(channels)
    j = r.dof_names.index("r_elbow_pitch")
    got = msgs["/joints/r_elbow_pitch"]
    assert len(got) == r.frame_t_s.size
    assert [t for t, _ in got] == [round(float(t) * 1e9) for t in r.frame_t_s]
    np.testing.assert_array_equal([m["angle_rad"] for _, m in got],
                                  r.q_rad[r.frame_index, j])
    np.testing.assert_array_equal([m["plan_rad"] for _, m in got],
                                  r.q_plan_rad[r.frame_index, j])
    assert np.ptp([m["plan_rad"] for _, m in got]) > 0.1  # the wave moves the elbow
    acts = [m["playing"] for _, m in msgs["/actions"]]
    assert any(a == ["greet_wave"] for a in acts) and acts[-1] in ([], ["greet_wave"])
    assert all(m["margin_m"] is None or math.isfinite(m["margin_m"])
               for _, m in msgs["/balance"])
    csv_out = tmp_path / "wave.csv"
    assert main(["rehearse", "wave", "--mode", "kinematic", "--export", str(csv_out),
                 "--no-progress"]) in (0, 1)
    head = csv_out.read_text(encoding="utf-8").splitlines()[0]
    assert head.startswith("t_s,") and head.endswith(",balance_margin_m")
