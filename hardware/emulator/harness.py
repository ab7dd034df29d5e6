"""Running an emulated bus from Python and pytest: :func:`build_emulator`,
:func:`emulated_bus` and :func:`emulated_port` (in this process or as ``python -m
aer_robot.hardware.emulator``), and the :class:`BusHandle` they yield."""

from __future__ import annotations

import contextlib
import signal
import subprocess
import sys
import tempfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from aer_robot.hardware.emulator.config import ServoConfig, servos_from_robot
from aer_robot.hardware.emulator.control import ControlClient
from aer_robot.hardware.emulator.faults import FaultSpec, faults_from
from aer_robot.hardware.emulator.transport import Emulator
from aer_robot.hardware.errors import HardwareError


def build_emulator(robot: str | Path | None = None, *, servos: Sequence[ServoConfig] = (),
                   plant: str = "simple", **kw: Any) -> Emulator:
    """An :class:`Emulator` for a robot config (its servos, protocol and baud) or a servo
    list."""
    if robot is not None and not servos:
        cfgs, _proto, baud = servos_from_robot(robot)
        kw.setdefault("baud_bps", baud)
        return Emulator(cfgs, plant=plant, robot=robot, **kw)
    if not servos:
        raise HardwareError("build_emulator needs a robot or a servo list")
    return Emulator(servos, plant=plant, robot=robot, **kw)



@dataclass
class BusHandle:
    """A running emulated bus: ``port`` for the SDK; ``control`` talks to it; ``emulator``
    is the object itself when it runs in this process (None in a subprocess)."""

    port: str
    control_path: Path
    emulator: Emulator | None = None
    process: subprocess.Popen[str] | None = None
    _client: ControlClient | None = None

    @property
    def control(self) -> ControlClient:
        if self._client is None:
            self._client = ControlClient(self.control_path)
        return self._client

    def request(self, **req: Any) -> dict[str, Any]:
        if self.emulator is not None:
            reply = self.emulator.control(req)
            if not reply.get("ok"):
                raise HardwareError(f"emulator control: {reply.get('error')}")
            return reply
        return self.control.request(**req)

    def __fspath__(self) -> str:
        return self.port


@contextlib.contextmanager
def emulated_bus(robot: str | Path | None = "aer_torso", *, servos: Sequence[ServoConfig] = (),
                 plant: str = "simple", in_process: bool = True, realtime: bool = False,
                 pace_baud: int | None = None, faults: Sequence[FaultSpec | str] = (),
                 link: Path | None = None, log: Path | None = None, **kw: Any
                 ) -> Iterator[BusHandle]:
    """Run an emulated bus for the duration of a ``with`` block; yields a :class:`BusHandle`.

    ``in_process=True`` serves from a thread of this process (fast to start, the emulator
    object is inspectable); ``False`` starts ``python -m aer_robot.hardware.emulator`` (its own
    core:
    what benchmarks and the command line use).
    """
    specs = faults_from(faults)
    tmp = Path(tempfile.mkdtemp(prefix="aer-bus-"))
    control = tmp / "control.sock"
    if in_process:
        stream = log.open("w", encoding="utf-8") if log is not None else None
        emu = build_emulator(robot, servos=servos, plant=plant, realtime=realtime,
                             pace_baud=pace_baud, faults=specs, log=stream, **kw)
        port = emu.start(link=link, control=control)
        # the SDK busy-waits in Python: hand the GIL over often so the emulator thread
        # answers within a fraction of a millisecond instead of a 5 ms switch interval
        switch = sys.getswitchinterval()
        sys.setswitchinterval(0.0002)
        try:
            yield BusHandle(port=port, control_path=control, emulator=emu)
        finally:
            sys.setswitchinterval(switch)
            emu.close()
            if stream is not None:
                stream.close()
            with contextlib.suppress(OSError):
                tmp.rmdir()
        return
    args = [sys.executable, "-m", "aer_robot.hardware.emulator", "--plant", plant,
            "--control", str(control)]
    if robot is not None:
        args += ["--robot", str(robot)]
    if servos:
        args += ["--servos", ",".join(f"{s.servo_id}:{s.model}" for s in servos)]
    if realtime:
        args.append("--realtime")
    if pace_baud:
        args += ["--pace-baud", str(pace_baud)]
    for f in specs:
        args += ["--fault", f.to_text()]
    if link is not None:
        args += ["--link", str(link)]
    if log is not None:
        args += ["--log", str(log)]
    flags = {"baud_bps": "--baud", "baud": "--baud", "lockstep_step_s": "--lockstep-step",
             "state_path": "--state", "seed": "--seed", "plant_base": "--base",
             "watchdog_clock": "--watchdog-clock"}
    for key, val in kw.items():
        if key not in flags:
            raise HardwareError(f"emulated_bus(in_process=False) cannot pass {key!r}; it "
                                f"takes {sorted(flags)}")
        args += [flags[key], str(val)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    try:
        port = ""
        assert proc.stdout is not None
        while True:
            line = proc.stdout.readline()
            if not line:
                raise HardwareError(f"the emulator exited ({proc.wait()}) before its port")
            if line.startswith("PORT "):
                port = line.split(None, 1)[1].strip()
            if line.startswith("READY"):
                break
        handle = BusHandle(port=port, control_path=control, process=proc)
        yield handle
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
            try:
                proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                proc.kill()
        with contextlib.suppress(OSError):
            control.unlink()
            tmp.rmdir()


@contextlib.contextmanager
def emulated_port(robot: str | Path | None = "aer_torso", **kw: Any) -> Iterator[str]:
    """Like :func:`emulated_bus` but yields only the port path."""
    with emulated_bus(robot, **kw) as h:
        yield h.port


__all__ = ["BusHandle", "build_emulator", "emulated_bus", "emulated_port"]
