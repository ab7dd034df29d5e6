"""The rehearsal's trajectory as data (issue 13, 6): ``aer rehearse --report DIR`` writes
trajectory.csv: t_s, each joint simulated and planned, the centre of mass and the balance
margin (docs/rehearsal.md)."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from aer_robot.cli import main
from aer_robot.planning import plan_scene
from aer_robot.sim.render import write_trajectory_csv
from aer_robot.sim.simulate import rehearse
from aer_robot.sim.validate import support_margin


def test_trajectory_csv_columns_and_values(tmp_path: Path) -> None:
    brep = plan_scene("greeting", [], [], None)
    r = rehearse(brep, "aer_humanoid", "dynamic", ground="floor", end_s=1.0)
    path = write_trajectory_csv(r, tmp_path / "trajectory.csv")
    with path.open(encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array([[float(x) for x in row] for row in rows[1:]])
    want = ["t_s"] + [c for n in r.dof_names for c in (n, f"{n}_plan")] + [
        "com_x_m", "com_y_m", "com_z_m", "balance_margin_m"]
    assert header == want
    assert body.shape == (r.frame_t_s.size, len(want))
    np.testing.assert_array_equal(body[:, 0], r.frame_t_s)
    j = r.dof_names.index("r_elbow_pitch")
    col = header.index("r_elbow_pitch")
    np.testing.assert_array_equal(body[:, col], r.q_rad[r.frame_index, j])
    np.testing.assert_array_equal(body[:, col + 1], r.q_plan_rad[r.frame_index, j])
    np.testing.assert_array_equal(body[:, -4:-1], r.com_m)
    f = r.frame_t_s.size // 2
    assert math.isclose(body[f, -1], support_margin(r.com_m[f, :2], r.support_polygons[f]))
    assert np.all(body[:, -1] > 0.03)  # the COM well inside the feet


def test_rehearse_report_writes_trajectory_csv(tmp_path: Path, monkeypatch: object) -> None:
    import pytest

    mp = pytest.MonkeyPatch()
    mp.setenv("AER_VALIDATION_DIR", str(tmp_path / "v"))
    try:
        code = main(["rehearse", "wave", "--mode", "kinematic", "--report",
                     str(tmp_path / "out"), "--no-progress", "--no-video"])
    finally:
        mp.undo()
    assert code in (0, 1)
    text = (tmp_path / "out" / "trajectory.csv").read_text(encoding="utf-8").splitlines()
    assert text[0].startswith("t_s,") and text[0].endswith(",balance_margin_m")
    assert len(text) > 10
