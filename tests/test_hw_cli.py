"""The hardware commands (aer_robot.hardware.commands) end to end: ``aer bus serve`` as a
subprocess with a
stable link and its control channel, ``scan``, ``servo get|set``, ``bus budget``,
``perform`` (lockstep) and ``telemetry`` on its log."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from aer_robot.cli import main
from aer_robot.hardware.commands.bus import budget_report
from aer_robot.hardware.emulator import ControlClient
from aer_robot.hardware.testing import TEST_REPLY_TIMEOUT_S, TEST_WATCHDOG_S, write_rig


@pytest.fixture
def served(tmp_path: Path) -> Iterator[tuple[Path, Path, Path]]:
    """``python -m aer_robot.hardware.emulator`` serving a rig, reached through a symlink."""
    robot, scene = write_rig(tmp_path)
    link = tmp_path / "dxl"
    proc = subprocess.Popen([sys.executable, "-m", "aer_robot.hardware.emulator",
                             "--robot", str(robot),
                             "--link", str(link), "--log", str(tmp_path / "packets.log")],
                            stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    lines = []
    for line in proc.stdout:
        lines.append(line.strip())
        if line.startswith("READY"):
            break
    assert any(x.startswith("PORT /dev/pts/") for x in lines), lines
    assert f"LINK {link}" in lines and link.is_symlink()
    try:
        yield link, robot, scene
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
    assert not link.exists()  # the link goes with the bus


def test_serve_scan_servo_get_set(served: tuple[Path, Path, Path],
                                  capsys: pytest.CaptureFixture[str]) -> None:
    link, _, _ = served
    assert main(["scan", "--port", str(link)]) == 0
    out = capsys.readouterr().out
    assert "ID   1 XM430-W350" in out and "ID   3 XL430-W250" in out
    assert main(["servo", "get", "--port", str(link), "--id", "1", "present_temperature"]) == 0
    assert "present_temperature @ 146: 25" in capsys.readouterr().out
    assert main(["servo", "set", "--port", str(link), "--id", "1", "position_p_gain",
                 "900"]) == 0
    assert "position_p_gain := 900" in capsys.readouterr().out
    assert main(["servo", "get", "--port", str(link), "--id", "2", "table"]) == 0
    assert "goal_position" in capsys.readouterr().out
    # a misspelt register is bad input (2), and the did-you-mean names the register
    assert main(["servo", "get", "--port", str(link), "--id", "1", "goal_positon"]) == 2
    err = capsys.readouterr().err
    assert "REGISTER: found register 'goal_positon'" in err, err
    assert "(did you mean 'goal_position'?)" in err and "<Reg." not in err, err
    ctl = ControlClient(str(link) + ".ctl")
    state = ctl.request(cmd="state")
    assert [s["model"] for s in state["servos"]] == ["XM430-W350", "XM430-W350", "XL430-W250"]
    ctl.close()


def test_perform_and_telemetry_commands(served: tuple[Path, Path, Path], tmp_path: Path,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    link, robot, scene = served
    log = tmp_path / "run.tel"
    code = main(["perform", str(scene), "--robot", str(robot), "--port", str(link),
                 "--lockstep", "--soft-start", "0.3", "--soft-stop", "0.2",
                 "--telemetry", str(log)])
    out = capsys.readouterr().out
    assert code == 1 and "refused" in out and "no MuJoCo model" in out
    code = main(["perform", str(scene), "--robot", str(robot), "--port", str(link),
                 "--lockstep", "--soft-start", "0.3", "--soft-stop", "0.2", "--force",
                 "--telemetry", str(log), "--watchdog", str(TEST_WATCHDOG_S),
                 "--reply-timeout", str(TEST_REPLY_TIMEOUT_S)])  # far above any stall
    out = capsys.readouterr().out
    assert code == 0, out
    assert "performed 151 plan cycles" in out
    png = tmp_path / "run.png"
    assert main(["telemetry", str(log), "--plot", str(png)]) == 0
    out = capsys.readouterr().out
    assert "tracking RMS" in out and png.is_file()
    assert main(["telemetry", str(log), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["phases"]["plan"] == 151
    packets = (tmp_path / "packets.log").read_text().splitlines()
    assert any(" > P2 id=254 sync_write " in line for line in packets)
    assert any(" < P2 id=254 status " in line for line in packets)  # fast sync read replies


def test_budget(capsys: pytest.CaptureFixture[str]) -> None:
    rep = budget_report("aer_humanoid")
    # 31 X430 + 8 X330: two groups; Sync Write 14 + N(1 + 10), Fast Sync Read 8 + N(L + 4)
    assert [len(g["ids"]) for g in rep["groups"]] == [31, 8]
    g0, g1 = rep["groups"]
    assert g0["write_bytes"] == 14 + 31 * 11 and g0["read_reply_bytes"] == 8 + 31 * 19
    assert g1["write_bytes"] == 14 + 8 * 11 and g1["read_reply_bytes"] == 8 + 8 * 14
    assert rep["bytes_per_cycle"] == sum(g["write_bytes"] + g["read_request_bytes"]
                                         + g["read_reply_bytes"] for g in rep["groups"])
    assert rep["max_rate_hz"] == pytest.approx(2_000_000 / (10 * rep["bytes_per_cycle"]))
    assert main(["bus", "budget", "--robot", "aer_small20"]) == 0
    assert "fits" in capsys.readouterr().out


def test_in_process_api_yields_a_port() -> None:
    from aer_robot.hardware.emulator import emulated_port

    with emulated_port("aer_small20") as port:
        assert Path(port).exists()
    time.sleep(0.01)


def test_a_device_error_reaches_aer_as_a_hardware_error() -> None:
    """The device layer's errors are no AerError (it imports nothing of AER): every hardware
    command is wrapped so one that escapes is a HardwareError, which ``aer``'s one error
    map reports as exit 4 without importing the hardware layer; the hardware layer's own
    errors (AerErrors already) pass unchanged."""
    import argparse

    from aer_robot.errors import AerError
    from aer_robot.hardware.commands.report import reported
    from aer_robot.hardware.dynamixel.errors import CodecError as DeviceCodecError
    from aer_robot.hardware.errors import ControlTableError, HardwareError

    def device_fault(_args: argparse.Namespace) -> int:
        raise DeviceCodecError("a reply with a bad CRC")

    with pytest.raises(HardwareError, match="bad CRC") as caught:
        reported(device_fault)(argparse.Namespace())
    assert isinstance(caught.value, AerError)
    assert isinstance(caught.value.__cause__, DeviceCodecError)

    def hardware_fault(_args: argparse.Namespace) -> int:
        raise ControlTableError("XM430-W350 has no register 'x'")

    with pytest.raises(ControlTableError):
        reported(hardware_fault)(argparse.Namespace())
