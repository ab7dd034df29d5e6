"""The register-level client's edges and the split-out latency check (hardware.client,
hardware.latency), on the real SDK and pyserial: nothing of ours is mocked."""

from __future__ import annotations

from pathlib import Path

import pytest

from hardware.client import Bus
from hardware.errors import CommError
from hardware.latency import check_latency_timer


def test_a_port_that_cannot_be_opened_is_a_comm_error(tmp_path: Path) -> None:
    missing = tmp_path / "no-such-tty"
    with pytest.raises(CommError, match="cannot open"):
        Bus(str(missing)).open()


def test_torque_off_best_effort_on_a_never_opened_port_reports_every_id() -> None:
    """The safety path may run after the port failed to open: it reports, never raises."""
    bus = Bus("/nonexistent/tty")
    assert bus.torque_off_best_effort([1, 2, 3]) == [1, 2, 3]


def test_latency_timer_read_from_sysfs(tmp_path: Path) -> None:
    dev = tmp_path / "dev" / "ttyUSB7"
    dev.parent.mkdir()
    dev.write_text("")
    sysfs = tmp_path / "sys"
    (sysfs / "ttyUSB7").mkdir(parents=True)
    (sysfs / "ttyUSB7" / "latency_timer").write_text("16\n")
    rep = check_latency_timer(str(dev), sysfs)
    assert rep.latency_ms == 16 and not rep.ok and "echo 1 | sudo tee" in rep.advice()
    (sysfs / "ttyUSB7" / "latency_timer").write_text("1\n")
    assert check_latency_timer(str(dev), sysfs).ok
    none = check_latency_timer(str(tmp_path / "dev" / "pts9"), sysfs)
    assert none.sysfs_path is None and none.ok and "nothing to set" in none.advice()

