"""``aer explore --cluster``: the same grid through a local Ray cluster the test starts
(issue 16.1). Ray is the optional extra ``aer-robot[cluster]`` (in the test extras)."""

from __future__ import annotations

import contextlib
import csv
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from aer_robot.cli import main

pytest.importorskip("ray", reason="aer explore --cluster needs Ray: pip install "
                    "\"aer-robot[cluster]\" (the test extras include it)")

GRID = ["explore", "wave", "--sketch", "none", "--sketch", "old_man", "--vary",
        "SetTension {* * * r_shoulder_*} ABS [50, 150]", "--mode", "kinematic",
        "--no-video", "--no-report", "--no-progress"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def cluster(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """A one-node Ray cluster with 2 CPUs, in its own session so that it, and only it,
    is stopped afterwards (by its process group, not ``ray stop``, which stops every
    cluster on the machine)."""
    port = _free_port()
    temp = Path(f"/tmp/aer-ray-{os.getpid()}")  # short: Ray's socket paths must fit
    ray_bin = Path(sys.executable).with_name("ray")
    log = tmp_path_factory.mktemp("ray") / "head.log"
    with log.open("w") as out:
        head = subprocess.Popen(
            [str(ray_bin), "start", "--head", "--block", f"--port={port}", "--num-cpus=2",
             "--include-dashboard=false", "--disable-usage-stats", f"--temp-dir={temp}"],
            stdout=out, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 180.0  # far above any start-up time
        while "Ray runtime started" not in log.read_text() and time.monotonic() < deadline:
            assert head.poll() is None, log.read_text()
            time.sleep(0.2)
        assert "Ray runtime started" in log.read_text(), log.read_text()
        yield f"127.0.0.1:{port}"
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            head.wait(timeout=30)
        with contextlib.suppress(ProcessLookupError):  # whatever of its session is left
            os.killpg(head.pid, signal.SIGKILL)
        head.wait(timeout=30)


def _rows(folder: Path) -> dict[str, dict[str, str]]:
    with (folder / "results.csv").open(encoding="utf-8", newline="") as f:
        return {r["variant"]: r for r in csv.DictReader(f)}


def test_the_grid_runs_on_a_ray_cluster(cluster: str, tmp_path: Path) -> None:
    assert main([*GRID, "--cluster", cluster, "--out", str(tmp_path / "ray")]) == 0
    assert main([*GRID, "--workers", "2", "--out", str(tmp_path / "local")]) == 0
    on_ray, local = _rows(tmp_path / "ray"), _rows(tmp_path / "local")
    assert sorted(on_ray) == ["v01", "v02", "v03", "v04"]
    for vid, row in on_ray.items():
        assert row["status"] == "ok", row["error"]
        # the same variant, planned and rehearsed on the cluster: the same plan and verdict
        for col in ("plan_hash", "validated", "worst_check", "duration_s", "range_max_rad"):
            assert row[col] == local[vid][col], (vid, col)
        # what the actor wrote came back to this machine
        assert (tmp_path / "ray" / "variants" / vid / "strip.png").is_file()
        assert (tmp_path / "ray" / "variants" / vid / "plan.json").is_file()
    assert (tmp_path / "ray" / "contact_grid.png").is_file()


def test_an_unreachable_cluster_is_an_error_not_a_traceback(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    code = main([*GRID, "--cluster", f"127.0.0.1:{_free_port()}", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 4 and "cannot reach the Ray cluster" in err, err
    assert not (tmp_path / "results.csv").exists()  # refused before any variant
    assert main([*GRID, "--cluster", "head-without-port", "--out", str(tmp_path)]) == 2
    assert "--cluster: found 'head-without-port', expected HOST:PORT" in capsys.readouterr().err
