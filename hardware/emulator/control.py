"""The emulated bus's control channel: JSON lines on a Unix socket to read the plant state,
push or hold a joint, inject faults, advance the plant (server side :class:`ControlledBus`,
client :class:`ControlClient`; docs/hardware.md, "The emulated bus")."""

from __future__ import annotations

import contextlib
import json
import socket
import time
from pathlib import Path
from typing import Any

from aer_robot.errors import AerError
from aer_robot.hardware.emulator.dispatch import PacketBus
from aer_robot.hardware.emulator.faults import FaultSpec, parse_fault
from aer_robot.hardware.errors import HardwareError


class ControlledBus(PacketBus):
    """The control channel, server side (see the module docstring)."""

    # ----- control channel -----------------------------------------------------------
    def _accept_control(self) -> None:
        assert self._ctl is not None
        with contextlib.suppress(BlockingIOError):
            conn, _ = self._ctl.accept()
            conn.setblocking(False)
            self._ctl_clients.append((conn, bytearray()))

    def _serve_control(self, conn: socket.socket) -> None:
        entry = next((e for e in self._ctl_clients if e[0] is conn), None)
        if entry is None:
            return
        try:
            data = conn.recv(65536)
        except BlockingIOError:
            return
        except ConnectionResetError:
            data = b""
        if not data:
            conn.close()
            self._ctl_clients.remove(entry)
            return
        buf = entry[1]
        buf += data
        while b"\n" in buf:
            line, _, rest = bytes(buf).partition(b"\n")
            buf[:] = rest
            try:
                reply = self.control(json.loads(line))
            except (ValueError, KeyError, TypeError, AttributeError, AerError) as exc:
                # a malformed request (bad JSON, a missing or mistyped field, an unknown
                # joint, a bad fault spec) is answered with an error; the bus keeps serving
                reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
            conn.sendall((json.dumps(reply) + "\n").encode())

    def _joint_index(self, req: dict[str, Any]) -> int:
        if "joint" in req:
            j = req["joint"]
            if isinstance(j, int):
                return j
            return list(self.plant.joint_names).index(str(j))
        sid = int(req["id"])
        for i, c in enumerate(self.configs):
            if c.servo_id == sid or self.servos[i].servo_id == sid:
                return int(self.joint_of[i])
        raise HardwareError(f"no servo with ID {sid}")

    def control(self, req: dict[str, Any]) -> dict[str, Any]:
        """Handle one control request (the same dict the socket speaks)."""
        cmd = req.get("cmd")
        with self._lock:
            if cmd == "state":
                return {"ok": True, **self.state()}
            if cmd == "push":
                self.plant.push(self._joint_index(req), float(req.get("torque_nm", 0.0)))
                return {"ok": True}
            if cmd == "hold":
                self.plant.hold(self._joint_index(req), float(req["angle_rad"]))
                return {"ok": True}
            if cmd == "release":
                self.plant.release(self._joint_index(req))
                return {"ok": True}
            if cmd == "fault":
                spec = parse_fault(str(req["spec"]))
                if req.get("relative", True):
                    spec = FaultSpec(spec.kind, spec.servo_id, spec.at_s + self.bank.time_s,
                                     spec.for_s, spec.probability, spec.delay_s, spec.value)
                self.faults.append(spec)
                return {"ok": True, "fault": spec.to_text()}
            if cmd == "advance":
                return {"ok": True, "steps": self.advance(float(req.get("seconds", 0.0)))}
            if cmd == "stats":
                return {"ok": True, "stats": self.stats.to_json(), "log": self.log.lines()}
            if cmd == "quit":
                self._stop.set()
                return {"ok": True}
        return {"ok": False, "error": f"unknown command {cmd!r}; commands: state push hold "
                                      "release fault advance stats quit"}

    def state(self) -> dict[str, Any]:
        b = self.bank
        return {
            "time_s": b.time_s,
            "joint_names": list(self.plant.joint_names),
            "angles_rad": self.plant.angles_rad().tolist(),
            "velocities_rad_s": self.plant.velocities_rad_s().tolist(),
            "servos": [{
                "id": s.servo_id, "model": s.model.name, "torque_on": bool(b.torque_on[i]),
                "temperature_c": float(b.present_temperature()[i]),
                "voltage_v": float(b.input_voltage[i]), "hw_error": int(b.hw_error[i]),
                "current_a": float(b.current_a[i]), "torque_nm": float(b.torque_nm[i]),
                "watchdog_tripped": bool(b.watchdog_tripped[i]), "deaf": bool(self.deaf[i]),
            } for i, s in enumerate(self.servos)],
        }


class ControlClient:
    """JSON-lines client of an emulator's control socket."""

    def __init__(self, path: Path | str, timeout_s: float = 10.0) -> None:
        self.sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        self.sock.settimeout(timeout_s)
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                self.sock.connect(str(path))
                break
            except (FileNotFoundError, ConnectionRefusedError):
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.02)
        self._buf = b""

    def request(self, **req: Any) -> dict[str, Any]:
        self.sock.sendall((json.dumps(req) + "\n").encode())
        while b"\n" not in self._buf:
            chunk = self.sock.recv(1 << 20)
            if not chunk:
                raise HardwareError("the emulator closed its control channel")
            self._buf += chunk
        line, _, self._buf = self._buf.partition(b"\n")
        reply: dict[str, Any] = json.loads(line)
        if not reply.get("ok"):
            raise HardwareError(f"emulator control: {reply.get('error')}")
        return reply

    def close(self) -> None:
        self.sock.close()


__all__ = ["ControlClient", "ControlledBus"]
