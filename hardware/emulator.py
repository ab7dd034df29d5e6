"""An emulated Dynamixel bus on a pseudo-terminal, driven by a plant, with faults (issue 6).

The unmodified dynamixel-sdk opens ports with ``serial.Serial(port=name)``, so a
pseudo-terminal's slave path is a port it can use (shared/reference/dynamixel.md; the seam
craft.md recommends). :class:`Emulator` owns the pty's master side and plays every servo of
a robot config (or of an explicit list) on it:

- **Protocols**: Protocol 2.0 (ping and broadcast ping, read, write, reg write + action,
  factory reset with options, reboot, clear, sync read/write, fast sync read, bulk
  read/write, fast bulk read) and 1.0 (ping, read, write, reg write, action, reset, sync
  write, bulk read on MX), with stuffing, CRC and checksums from :mod:`hardware.protocol`;
  each servo's control table and error answers from :mod:`hardware.servo`.
- **Bus rules**: broadcast gets replies only for ping and the (sync/bulk/fast) reads;
  Status Return Level 0/1/2; sync and bulk replies in list order; a fast read is one chain
  that breaks at the first servo that cannot answer; a servo hears only at its own baud
  rate (the host's rate is read from the pty's termios, which pyserial sets); a packet
  whose bytes stop arriving is dropped after ``interbyte_timeout_s`` (real devices: 1.5 ms;
  the default is longer because a host process can be descheduled between writes).
- **Timing**: with ``pace_baud`` the bus is one half-duplex wire: every byte occupies
  10 bits at that rate, each reply waits for its servo's Return Delay Time, and a reply is
  released to the host when its last byte would have arrived. Without it replies are
  immediate.
- **Plant**: :class:`~hardware.plant.SimplePlant` or :class:`~hardware.plant.MujocoPlant`,
  stepped with the firmware (:class:`~hardware.firmware.FirmwareBank`). ``realtime=True``
  keeps plant time with the wall clock; otherwise the plant runs in lockstep with the
  streamer: a cycle is its Sync/Bulk Writes then its reads, and the first read after a
  write advances the plant ``lockstep_step_s`` (one control period) under every group's
  new commands before it is answered, as fast as the host can go.
- **Bus watchdog** (wall clock), hardware errors and shutdown, **faults**
  (:mod:`hardware.faults`) by servo and plant time.
- **Observability**: a packet log (file or stdout), counters, and a control channel (a Unix
  socket speaking JSON lines) to read the plant state, push or hold a joint, inject faults.

Use it as a context manager from Python (:func:`emulated_bus`, :func:`emulated_port`),
from pytest (``hardware.pytest_plugin``) or from the command line (``aer bus serve``,
:func:`hardware.cli.serve`).
"""

from __future__ import annotations

import contextlib
import gc
import json
import math
import os
import pty
import random
import select
import signal
import socket
import subprocess
import sys
import tempfile
import termios
import threading
import time
import tty
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Final

import numpy as np
from hardware.faults import FaultKind, FaultSpec
from hardware.plant import MujocoPlant, Plant, SimplePlant
from hardware.servo import EmulatedServo, Fault
from numpy.typing import NDArray

from aer_robot.errors import AerError, InputError, SourceLocation, did_you_mean
from hardware.dynamixel import protocol as P
from hardware.dynamixel.control_table import HW_OVERLOAD, Family, Reg, ServoModel
from hardware.dynamixel.errors import DeviceError
from hardware.dynamixel.firmware import FirmwareBank
from hardware.dynamixel.models import servo_model
from hardware.errors import HardwareError

FloatArray = NDArray[np.float64]

P2_MAX_ID: Final = 252  # Protocol 2.0 IDs 0-252 (253 reserved, 254 broadcast)
P1_MAX_ID: Final = 253  # Protocol 1.0 IDs 0-253 (254 broadcast)

#: termios speed constants -> bits per second
_TERMIOS_BAUD: Final = {getattr(termios, f"B{b}"): b for b in (
    9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000,
    1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000) if hasattr(termios, f"B{b}")}
WATCHDOG_CHECK_S: Final = 0.002
#: how far a servo's baud rate may be from the host's and still be heard (UART framing
#: tolerates a few percent: Protocol 1 value 34 is 57143 bit/s, which hears a 57600 host)
BAUD_TOLERANCE: Final = 0.03


def baud_value_near(model: ServoModel, bps: int) -> int | None:
    """The model's Baud Rate register value nearest ``bps`` within :data:`BAUD_TOLERANCE`
    (None: the model cannot run at that rate)."""
    best = min(model.baud_table.items(), key=lambda vb: abs(vb[1] - bps))
    return best[0] if abs(best[1] - bps) <= BAUD_TOLERANCE * bps else None


def bauds_match(servo_bps: int, host_bps: int) -> bool:
    return abs(servo_bps - host_bps) <= BAUD_TOLERANCE * host_bps


def baud_rates_text(model: ServoModel) -> str:
    """The rates a model runs at, short enough for an error message."""
    rates = sorted(set(model.baud_table.values()))
    if len(rates) <= 12:
        return f"one of {rates}"
    return (f"2000000/(value+1) bit/s, {rates[0]}-{rates[-1]} (within "
            f"{BAUD_TOLERANCE:.0%}: 57600, 115200, 1000000 work)")


@dataclass(frozen=True)
class ServoConfig:
    """One emulated servo and the plant joint it drives (``joint`` index into the plant)."""

    servo_id: int
    model: str
    joint: int = -1
    name: str = ""
    direction: int = 1
    zero_offset_rad: float = 0.0
    lower_rad: float = -math.pi
    upper_rad: float = math.pi
    rest_rad: float = 0.0
    firmware_version: int | None = None
    baud_bps: int | None = None
    return_delay_us: float | None = None


_LOCKSTEP_READS: Final = frozenset({P.READ, P.SYNC_READ, P.FAST_SYNC_READ, P.BULK_READ,
                                    P.FAST_BULK_READ})
PACED_SPIN_S: Final = 1.5e-3  # poll instead of sleeping this close to a paced reply


@dataclass
class Stats:
    packets_in: int = 0
    packets_out: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    damaged_in: int = 0
    dropped_replies: int = 0
    collisions: int = 0  # replies of servos sharing an ID and a baud rate
    corrupted_replies: int = 0
    delayed_replies: int = 0
    watchdog_trips: int = 0
    plant_steps: int = 0
    realtime_overruns: int = 0
    # paced replies written after their wire-schedule time (the emulator's own lateness)
    late_replies: int = 0
    reply_lateness_s: float = 0.0
    max_reply_lateness_s: float = 0.0
    busy_s: float = 0.0  # CPU time (its thread's) spent handling packets
    by_instruction: dict[str, int] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        return dict(self.__dict__)


class PacketLog:
    """One line per packet: ``t_s dir protocol id instruction bytes hex`` (dir ``>`` to the
    servos, ``<`` from them). Keeps the last ``keep`` packets in memory too, formatted only
    when asked for (:meth:`lines`)."""

    def __init__(self, stream: IO[str] | None = None, keep: int = 200) -> None:
        self.stream = stream
        self._recent: deque[tuple[float, str, int, bytes]] = deque(maxlen=keep)

    @staticmethod
    def format(t_s: float, direction: str, protocol: int, data: bytes) -> str:
        pid = data[4] if protocol == 2 and len(data) > 4 else (data[2] if len(data) > 2 else -1)
        code = data[7] if protocol == 2 and len(data) > 7 else (data[4] if len(data) > 4 else -1)
        name = P.INSTRUCTION_NAMES.get(code, f"0x{code:02x}") if direction == ">" else (
            "status" if protocol == 1 else P.INSTRUCTION_NAMES.get(code, "status"))
        return f"{t_s:10.6f} {direction} P{protocol} id={pid:3d} {name:<15} {len(data):4d} " \
               f"{P.hexdump(data[:48])}{' ...' if len(data) > 48 else ''}"

    def write(self, t_s: float, direction: str, protocol: int, data: bytes) -> None:
        self._recent.append((t_s, direction, protocol, data))
        if self.stream is not None:
            self.stream.write(self.format(t_s, direction, protocol, data) + "\n")
            self.stream.flush()

    def lines(self) -> list[str]:
        """The last packets, formatted."""
        return [self.format(*p) for p in list(self._recent)]


def servos_from_robot(robot: str | Path) -> tuple[list[ServoConfig], int, int]:
    """The servo list, protocol and baud of a robot config (joint i drives plant joint i)."""
    from hardware.robot import load_robot_hardware

    hw = load_robot_hardware(robot)
    servos = [ServoConfig(servo_id=j.servo_id, model=j.model.name, joint=j.index, name=j.name,
                          direction=j.direction, zero_offset_rad=j.zero_offset_rad,
                          lower_rad=j.lower_rad, upper_rad=j.upper_rad, rest_rad=j.rest_rad)
              for j in hw.joints]
    return servos, hw.bus.protocol, hw.bus.baud_bps


def parse_servo_list(text: str, where: SourceLocation | None = None) -> list[ServoConfig]:
    """``1:XM430-W350,2:AX-12A`` (id:model, comma separated) -> servo configs; bad input
    raises :class:`~aer_robot.errors.InputError` at ``where`` (default ``--servos``)."""
    from hardware.dynamixel.models import MODELS

    where = where or SourceLocation("--servos")
    out: list[ServoConfig] = []
    for k, part in enumerate(filter(None, (p.strip() for p in text.split(",")))):
        sid_text, colon, model_name = (x.strip() for x in part.partition(":"))
        if not colon or not sid_text or not model_name:
            raise InputError(where, repr(part), "ID:MODEL (e.g. 1:XM430-W350), comma "
                             "separated")
        try:
            model = servo_model(model_name)
        except DeviceError:
            raise InputError(where, f"servo model {model_name!r}", f"one of {sorted(MODELS)}",
                             suggestion=did_you_mean(model_name, MODELS)) from None
        top = P2_MAX_ID if model.protocol == 2 else P1_MAX_ID
        try:
            sid = int(sid_text)
        except ValueError:
            sid = -1
        if not 0 <= sid <= top:
            raise InputError(where, f"servo ID {sid_text!r} in {part!r}",
                             f"an ID 0-{top} (Protocol {model.protocol})")
        if any(c.servo_id == sid for c in out):
            raise InputError(where, f"servo ID {sid} twice", "each ID once")
        out.append(ServoConfig(servo_id=sid, model=model.name, joint=k))
    if not out:
        raise InputError(where, repr(text), "at least one ID:MODEL")
    return out


class Emulator:
    """The emulated bus (see the module docstring).

    Args:
        servos: the servos; ``joint`` indexes the plant's joints (-1: its own joint).
        plant: ``"simple"``, ``"mujoco"`` (needs ``robot``) or a :class:`Plant`.
        robot: the robot config name or path the MuJoCo plant loads.
        baud_bps: the rate every servo is set to (EEPROM Baud Rate) unless its config says.
        realtime: plant time follows the wall clock; else lockstep (see the module docs).
        pace_baud: hold every byte for its wire time at this rate; None: no pacing.
        lockstep_step_s: plant time per cycle (writes, then a read) in lockstep mode.
        faults: faults to play.
        log: a text stream for the packet log.
        state_path: JSON file of EEPROM images, loaded at start and saved by :meth:`close`.
    """

    def __init__(
        self, servos: Sequence[ServoConfig], *, plant: str | Plant = "simple",
        robot: str | Path | None = None, baud_bps: int = 1_000_000, realtime: bool = False,
        pace_baud: int | None = None, lockstep_step_s: float = 0.01,
        faults: Sequence[FaultSpec] = (), seed: int = 0, log: IO[str] | None = None,
        interbyte_timeout_s: float = 0.05, state_path: Path | None = None,
        plant_base: str = "stand", supply_v: Sequence[float] | None = None,
        reboot_time_s: float = 0.1, ambient_c: float = 25.0,
    ) -> None:
        if not servos:
            raise HardwareError("an emulated bus needs at least one servo")
        ids = [s.servo_id for s in servos]
        if len(set(ids)) != len(ids):
            raise HardwareError(f"duplicate servo IDs on the emulated bus: {ids}")
        self.configs = tuple(servos)
        self.models: tuple[ServoModel, ...] = tuple(servo_model(s.model) for s in servos)
        self.bank = FirmwareBank(self.models, supply_v=supply_v, ambient_c=ambient_c)
        self.realtime = realtime
        self.pace_baud = pace_baud
        P.warm_up()
        self.lockstep_step_s = lockstep_step_s
        self.faults = list(faults)
        self.rng = random.Random(seed)
        self.log = PacketLog(log)
        self.stats = Stats()
        self._chain_delay_s = 0.0  # a fast read chain's longest reply delay (faults)
        self.interbyte_timeout_s = interbyte_timeout_s
        self.state_path = state_path
        self.reboot_time_s = reboot_time_s
        self.default_baud = baud_bps
        self.plant = self._make_plant(plant, robot, plant_base)
        n_j = self.plant.n_joints
        self.joint_of = np.array([s.joint if s.joint >= 0 else k for k, s in
                                  enumerate(servos)], dtype=np.intp)
        if np.any(self.joint_of >= n_j):
            raise HardwareError(f"servo bound to joint {int(self.joint_of.max())}, the plant "
                                f"has {n_j}")
        self.direction = np.array([float(s.direction) for s in servos])
        self.zero = np.array([s.zero_offset_rad for s in servos])
        eeproms = self._load_state()
        self.servos: list[EmulatedServo] = []
        self._sync_shaft()
        for k, (cfg, model) in enumerate(zip(servos, self.models, strict=True)):
            baud = cfg.baud_bps or baud_bps
            baud_value = baud_value_near(model, baud)
            if baud_value is None:
                raise HardwareError(f"servo {cfg.servo_id} ({model.name}) cannot run at "
                                    f"{baud} bit/s; it runs at {baud_rates_text(model)}")
            rd = None if cfg.return_delay_us is None else round(cfg.return_delay_us / 2)
            self.servos.append(EmulatedServo(
                model, self.bank, k, servo_id=cfg.servo_id,
                firmware_version=cfg.firmware_version, baud_value=baud_value,
                return_delay_units=rd, eeprom=eeproms.get(cfg.servo_id)))
        self._by_id: dict[tuple[int, int], tuple[int, ...]] | None = None
        self._bauds: list[int] = []
        self._last_tx_s = 0.0
        for s in self.servos:
            s.on_identity_change = self._identity_changed
        self.protocols = sorted({m.protocol for m in self.models})
        self.decoders = {p: P.Decoder(p) for p in self.protocols}
        self.last_heard_s = np.full(len(self.servos), time.monotonic())
        self.deaf = np.zeros(len(self.servos), dtype=bool)
        self._fault_state: dict[int, bool] = {}
        self.outbox: list[tuple[float, bytes]] = []
        self._write_since_read = False
        self.bus_free_s = 0.0
        self.host_baud: int | None = None
        self._master = -1
        self._slave = -1
        self.port = ""
        self.link: Path | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.RLock()
        self._t0 = time.monotonic()
        self._last_rx_s = 0.0
        self._ctl: socket.socket | None = None
        self._ctl_clients: list[tuple[socket.socket, bytearray]] = []
        self.control_path: Path | None = None

    # ----- construction helpers ------------------------------------------------------
    def _make_plant(self, plant: str | Plant, robot: str | Path | None, base: str) -> Plant:
        if not isinstance(plant, str):
            return plant
        n = len(self.configs)
        if plant == "simple":
            return SimplePlant(
                n, lower_rad=[c.lower_rad for c in self.configs],
                upper_rad=[c.upper_rad for c in self.configs],
                angles_rad=[c.rest_rad for c in self.configs],
                inertia_kg_m2=[0.002 + 0.05 * m.motor.stall_torque_nm ** 2 / 16.0
                               for m in self.models],
                gravity_nm=[0.05 * m.motor.stall_torque_nm for m in self.models],
                friction_nm=[0.005 * m.motor.stall_torque_nm for m in self.models],
                joint_names=[c.name or f"servo{c.servo_id}" for c in self.configs])
        if plant == "mujoco":
            if robot is None:
                raise HardwareError("the MuJoCo plant needs the robot config (robot=...)")
            mp = MujocoPlant(str(robot), base=base)
            emf = np.zeros(mp.n_joints)
            for c, m in zip(self.configs, self.models, strict=True):
                if 0 <= c.joint < mp.n_joints:
                    emf[c.joint] = m.motor.back_emf_damping_nm_s_per_rad
            # the firmware model produces back-EMF itself: take it out of the joint damping
            d = mp.model.dof_damping[mp.dof_adr]
            mp.model.dof_damping[mp.dof_adr] = np.maximum(d - emf, 0.0)
            return mp
        raise HardwareError(f"plant {plant!r}: expected 'simple' or 'mujoco'")

    def _load_state(self) -> dict[int, bytes]:
        """The EEPROM images of a state file (written by :meth:`save_state`); a file that is
        not one raises :class:`~aer_robot.errors.InputError`."""
        if self.state_path is None or not self.state_path.is_file():
            return {}
        path = str(self.state_path)
        try:
            data = json.loads(self.state_path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise InputError(SourceLocation(path, exc.lineno, exc.colno), exc.msg,
                             "an aer-bus-state/1 JSON file") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise InputError(SourceLocation(path), f"an unreadable file ({exc})",
                             "an aer-bus-state/1 JSON file") from None
        eeprom = data.get("eeprom") if isinstance(data, dict) else None
        if not isinstance(eeprom, dict):
            raise InputError(SourceLocation(path), "no 'eeprom' table",
                             "an aer-bus-state/1 JSON file")
        sizes = {c.servo_id: m.eeprom_end for c, m in zip(self.configs, self.models,
                                                           strict=True)}
        out = {}
        for key, hexs in eeprom.items():
            try:
                sid, image = int(key), bytes.fromhex(str(hexs))
            except ValueError:
                raise InputError(SourceLocation(path), f"eeprom entry {key!r}",
                                 "servo ID: hex EEPROM image") from None
            if sid in sizes and len(image) != sizes[sid]:
                raise InputError(SourceLocation(path), f"an EEPROM image of {len(image)} "
                                 f"bytes for servo {sid}", f"{sizes[sid]} bytes (its model)")
            out[sid] = image
        return out

    def save_state(self) -> None:
        """Write every servo's EEPROM image (keyed by its configured ID)."""
        if self.state_path is None:
            return
        data = {"format": "aer-bus-state/1", "eeprom": {
            str(cfg.servo_id): s.eeprom.hex() for cfg, s in zip(self.configs, self.servos,
                                                                 strict=True)}}
        tmp = self.state_path.with_suffix(".tmp")
        tmp.write_text(json.dumps(data, indent=1), encoding="utf-8")
        os.replace(tmp, self.state_path)

    # ----- plant ---------------------------------------------------------------------
    def _sync_shaft(self) -> None:
        q = self.plant.angles_rad()[self.joint_of]
        v = self.plant.velocities_rad_s()[self.joint_of]
        self.bank.shaft_rad[:] = self.direction * q + self.zero
        self.bank.shaft_rad_s[:] = self.direction * v

    @property
    def time_s(self) -> float:
        """Plant (emulated) time, s."""
        return self.bank.time_s

    def advance(self, duration_s: float) -> int:
        """Step firmware and plant by ``duration_s`` (whole plant steps); returns steps."""
        with self._lock:
            dt = self.plant.dt_s
            n = max(round(duration_s / dt), 0)
            for _ in range(n):
                self._step_once(dt)
            return n

    def _step_once(self, dt: float) -> None:
        q = self.plant.angles_rad()
        v = self.plant.velocities_rad_s()
        shaft = self.direction * q[self.joint_of] + self.zero
        shaft_v = self.direction * v[self.joint_of]
        tau_shaft = self.bank.step(dt, shaft, shaft_v)
        tau = np.zeros(self.plant.n_joints)
        np.add.at(tau, self.joint_of, self.direction * tau_shaft)
        self.plant.step(tau)
        self.stats.plant_steps += 1
        self._apply_faults()

    # ----- faults --------------------------------------------------------------------
    def add_fault(self, spec: FaultSpec) -> None:
        with self._lock:
            self.faults.append(spec)

    def _apply_faults(self) -> None:
        t = self.bank.time_s
        b = self.bank
        for k, f in enumerate(self.faults):
            if f.kind in (FaultKind.DROP_REPLY, FaultKind.CORRUPT_CRC, FaultKind.DELAY_REPLY):
                continue
            was = self._fault_state.get(k, False)
            now = f.active(t)
            if now == was:
                continue
            self._fault_state[k] = now
            b.touch()
            for i, s in enumerate(self.servos):
                if not f.applies_to(self.configs[i].servo_id):
                    continue
                if f.kind is FaultKind.REBOOT and now:
                    s.reboot(time.monotonic(), self.reboot_time_s)
                elif f.kind is FaultKind.NO_ANSWER:
                    self.deaf[i] = now
                elif f.kind is FaultKind.OVERLOAD:
                    b.forced_error[i] = HW_OVERLOAD if now else 0
                elif f.kind is FaultKind.OVERHEAT:
                    val = f.value if f.value is not None else float(b.temperature_limit[i]) + 1
                    b.temperature_override[i] = val if now else np.nan
                elif f.kind is FaultKind.BROWNOUT:
                    v = float(f.value or 0.0)
                    b.voltage_override[i] = v if now else np.nan
                    if v < b.reset_voltage[i]:
                        self.deaf[i] = now
                        if not now:
                            s.reboot(time.monotonic(), self.reboot_time_s)
                        else:
                            b.torque_on[i] = False
                            b.current_a[i] = 0.0

    def _reply_faults(self, i: int) -> tuple[bool, bool, float]:
        """(drop, corrupt, delay_s) for a reply of servo index ``i`` now."""
        t = self.bank.time_s
        sid = self.configs[i].servo_id
        drop = corrupt = False
        delay = 0.0
        for f in self.faults:
            if not f.applies_to(sid) or not f.active(t):
                continue
            if f.kind is FaultKind.DROP_REPLY and self.rng.random() < f.probability:
                drop = True
            elif f.kind is FaultKind.CORRUPT_CRC and self.rng.random() < f.probability:
                corrupt = True
            elif f.kind is FaultKind.DELAY_REPLY:
                delay = max(delay, f.delay_s)
        return drop, corrupt, delay

    # ----- who hears -----------------------------------------------------------------
    def _hears(self, i: int, protocol: int, now_s: float) -> bool:
        """Whether servo ``i`` receives a packet now: it speaks ``protocol``, is not deaf
        (fault) or booting, and its Baud Rate is the host's (each servo by itself)."""
        s = self.servos[i]
        if self.deaf[i] or s.protocol != protocol or now_s < s.busy_until_s:
            return False
        if self.host_baud is None:
            return True
        if self._by_id is None:
            self._servo_table()
        return bauds_match(self._bauds[i], self.host_baud)

    def _identity_changed(self) -> None:
        self._by_id = None

    def _servo_table(self) -> dict[tuple[int, int], tuple[int, ...]]:
        """(ID, protocol) -> every servo index with that ID, and each servo's baud rate;
        rebuilt whenever an ID or a baud rate changes (:meth:`_identity_changed`)."""
        # several servos may share an ID (a factory reset, a misconfiguration): each one
        # still hears only at its own baud rate, so the table keeps them all
        table: dict[tuple[int, int], tuple[int, ...]] = {}
        for k, s in enumerate(self.servos):
            key = (s.servo_id, s.protocol)
            table[key] = (*table.get(key, ()), k)
        self._bauds = [s.baud_bps for s in self.servos]
        self._by_id = table
        return table

    def _servos_with(self, servo_id: int, protocol: int, now_s: float) -> list[int]:
        """Every servo with ID ``servo_id`` that hears a ``protocol`` packet now (more than
        one: they all act on it, and their replies collide)."""
        table = self._by_id if self._by_id is not None else self._servo_table()
        return [i for i in table.get((servo_id, protocol), ()) if self._hears(i, protocol,
                                                                                now_s)]

    def _collide(self, replies: list[tuple[int, bytes]]) -> list[tuple[int, bytes]]:
        """Status packets that several servos send at once (same ID, same baud): on the
        half-duplex line the host gets one garbled packet (their bytes ANDed: the CRC or
        checksum no longer matches), counted in :attr:`Stats.collisions`."""
        if len(replies) <= 1:
            return replies
        self.stats.collisions += 1
        n = max(len(pkt) for _, pkt in replies)
        merged = bytearray(b"\xff" * n)
        for _, pkt in replies:
            for k, byte in enumerate(pkt):
                merged[k] &= byte
        merged[-1] ^= 0x5A  # identical replies would AND to themselves: still a collision
        return [(replies[0][0], bytes(merged))]

    # ----- packet handling -----------------------------------------------------------
    def handle_bytes(self, data: bytes, now_s: float | None = None) -> None:
        """Feed bytes from the host; queues replies in :attr:`outbox`."""
        now = time.monotonic() if now_s is None else now_s
        t0 = time.thread_time()
        with self._lock:
            self.stats.bytes_in += len(data)
            for proto, dec in self.decoders.items():
                for frame in dec.feed(data):
                    self._handle_frame(frame, proto, now)
            self.stats.busy_s += time.thread_time() - t0

    def _wire_s(self, n_bytes: int) -> float:
        return 0.0 if not self.pace_baud else n_bytes * 10.0 / self.pace_baud

    def _handle_frame(self, frame: P.Frame, proto: int, now: float) -> None:
        self.stats.packets_in += 1
        self.log.write(now - self._t0, ">", proto, frame.raw)
        name = frame.name if frame.ok else "damaged"
        self.stats.by_instruction[name] = self.stats.by_instruction.get(name, 0) + 1
        # the wire: this packet occupies the bus after whatever is on it
        start = max(now, self.bus_free_s)
        self.bus_free_s = start + self._wire_s(len(frame.raw))
        replies: list[tuple[int, bytes]] = []
        if not frame.ok:
            self.stats.damaged_in += 1
            if frame.packet_id != P.BROADCAST_ID:
                replies = self._collide([
                    (i, P.encode_status(proto, self.servos[i].servo_id,
                                        self.servos[i].status_error(Fault.CRC)))
                    for i in self._servos_with(frame.packet_id, proto, now)
                    if self.servos[i].status_return_level >= 2])
        else:
            self._touch_watchdog(frame, proto, now)
            self._chain_delay_s = 0.0
            if (not self.realtime and self._write_since_read
                    and frame.code in _LOCKSTEP_READS):
                # lockstep: a cycle is its writes (one per layout group), then its reads;
                # the first read after the writes advances the plant one control period
                # under every group's new commands, and then answers
                self._write_since_read = False
                for _ in range(max(round(self.lockstep_step_s / self.plant.dt_s), 0)):
                    self._step_once(self.plant.dt_s)
            replies = self._dispatch2(frame, now) if proto == 2 else self._dispatch1(frame, now)
            if frame.code in (P.SYNC_WRITE, P.BULK_WRITE):
                self._write_since_read = True
        fast = frame.ok and frame.code in (P.FAST_SYNC_READ, P.FAST_BULK_READ)
        self._schedule(replies, proto, now, chain=fast,
                       extra_delay_s=self._chain_delay_s if fast else 0.0)

    def _schedule(self, replies: list[tuple[int, bytes]], proto: int, now: float, *,
                  chain: bool = False, extra_delay_s: float = 0.0) -> None:
        """Queue replies. ``chain``: a fast read's one packet, whose members' drop and
        corrupt faults :meth:`_group2` already applied servo by servo; it waits
        ``extra_delay_s`` for its slowest member (a delayed servo later in the chain holds
        back the whole packet)."""
        for i, pkt in replies:
            drop, corrupt, delay = self._reply_faults(i) if (i >= 0 and not chain) else (
                False, False, 0.0)
            delay = max(delay, extra_delay_s)
            if drop:
                self.stats.dropped_replies += 1
                continue
            if corrupt:
                pkt = pkt[:-1] + bytes([pkt[-1] ^ 0xFF])
                self.stats.corrupted_replies += 1
            if delay > 0:
                self.stats.delayed_replies += 1
            rd = self.servos[i].return_delay_s if (self.pace_baud and i >= 0) else 0.0
            start = self.bus_free_s + rd + delay
            end = start + self._wire_s(len(pkt))
            self.bus_free_s = end
            release = end if (self.pace_baud or delay) else now
            self.outbox.append((release, pkt))
            self.stats.packets_out += 1
            self.stats.bytes_out += len(pkt)
            self.log.write(release - self._t0, "<", proto, pkt)

    def _touch_watchdog(self, frame: P.Frame, proto: int, now: float) -> None:
        """A packet refreshes the bus watchdog of the servos it reaches: every servo that
        hears it (protocol, baud, not deaf) for a broadcast, else those with its ID."""
        if frame.packet_id == P.BROADCAST_ID:
            for i in range(len(self.servos)):
                if self._hears(i, proto, now):
                    self.last_heard_s[i] = now
            return
        for i in self._servos_with(frame.packet_id, proto, now):
            self.last_heard_s[i] = now

    def check_watchdogs(self, now_s: float | None = None) -> None:
        """Trip the bus watchdog of every servo that has not heard a packet in time."""
        now = time.monotonic() if now_s is None else now_s
        b = self.bank
        with self._lock:
            for i, s in enumerate(self.servos):
                if s.model.family is not Family.X or b.watchdog_tripped[i] or not b.torque_on[i]:
                    continue
                wd = s.get(Reg.BUS_WATCHDOG)
                if wd <= 0:
                    continue
                if now - self.last_heard_s[i] > wd * 0.02:
                    b.watchdog_tripped[i] = True
                    held = b.hold_position(i)
                    s.set_raw(Reg.GOAL_POSITION, round(held))
                    s.set_raw(Reg.BUS_WATCHDOG, -1)
                    self.stats.watchdog_trips += 1

    # ----- Protocol 2 ----------------------------------------------------------------
    def _status(self, i: int, fault: Fault, params: bytes = b"") -> tuple[int, bytes]:
        s = self.servos[i]
        return i, P.encode_status(s.protocol, s.servo_id, s.status_error(fault), params)

    def _targets(self, pid: int, protocol: int, now: float) -> list[int]:
        """The servos an instruction to ``pid`` reaches: every one that hears it for a
        broadcast, else every one with that ID that hears it."""
        if pid == P.BROADCAST_ID:
            return [i for i in range(len(self.servos)) if self._hears(i, protocol, now)]
        return self._servos_with(pid, protocol, now)

    def _dispatch2(self, f: P.Frame, now: float) -> list[tuple[int, bytes]]:
        pid, inst, prm = f.packet_id, f.code, f.params
        bcast = pid == P.BROADCAST_ID
        out: list[tuple[int, bytes]] = []
        if inst == P.PING:
            if bcast:
                # each ID answers in its own slot; servos sharing an ID answer in the same
                # slot and collide
                by_id: dict[int, list[tuple[int, bytes]]] = {}
                for i in self._targets(pid, 2, now):
                    by_id.setdefault(self.servos[i].servo_id, []).append(
                        self._status(i, Fault.OK, self.servos[i].ping_params()))
                for sid in sorted(by_id):
                    out += self._collide(by_id[sid])
                return out
            return self._collide([self._status(j, Fault.OK, self.servos[j].ping_params())
                                  for j in self._targets(pid, 2, now)])
        if inst in (P.SYNC_READ, P.FAST_SYNC_READ, P.SYNC_WRITE, P.BULK_READ,
                    P.FAST_BULK_READ, P.BULK_WRITE):
            if not bcast:
                return self._collide([self._status(j, Fault.INSTRUCTION)
                                      for j in self._targets(pid, 2, now)])
            return self._group2(inst, prm, now)
        for i in self._targets(pid, 2, now):
            s = self.servos[i]
            reply_level = 2
            level = s.status_return_level  # as it was when the packet arrived
            params = b""
            if inst == P.READ:
                reply_level = 1
                if len(prm) != 4:
                    fault = Fault.LENGTH
                else:
                    addr = prm[0] | (prm[1] << 8)
                    n = prm[2] | (prm[3] << 8)
                    fault, params = s.read(addr, n)
            elif inst in (P.WRITE, P.REG_WRITE):
                if len(prm) < 3:
                    fault = Fault.LENGTH
                else:
                    addr = prm[0] | (prm[1] << 8)
                    fault = (s.write if inst == P.WRITE else s.reg_write)(addr, bytes(prm[2:]))
            elif inst == P.ACTION:
                fault = s.action()
            elif inst == P.FACTORY_RESET:
                # one parameter, 0xFF / 0x01 / 0x02; a malformed packet is refused with an
                # error status and changes nothing
                if len(prm) != 1:
                    fault = Fault.LENGTH
                elif prm[0] not in (0xFF, 0x01, 0x02):
                    fault = Fault.RANGE
                else:
                    if bcast and prm[0] == 0xFF:
                        continue  # firmware 42+: not by broadcast
                    if not bcast and level >= 2:
                        out.append(self._status(i, Fault.OK))
                    s.factory_reset(prm[0], now)
                    continue
            elif inst == P.REBOOT:
                if prm:
                    fault = Fault.LENGTH
                else:
                    if not bcast and level >= 2:
                        out.append(self._status(i, Fault.OK))
                    s.reboot(now, self.reboot_time_s)
                    continue
            elif inst == P.CLEAR:
                fault = s.clear(bytes(prm))
            else:
                fault = Fault.INSTRUCTION
            if not bcast and level >= reply_level:
                out.append(self._status(i, fault, params if fault is Fault.OK else b""))
        return out if bcast else self._collide(out)

    def _group2(self, inst: int, prm: bytes, now: float) -> list[tuple[int, bytes]]:
        out: list[tuple[int, bytes]] = []
        if inst in (P.SYNC_READ, P.FAST_SYNC_READ, P.SYNC_WRITE):
            if len(prm) < 4:
                return out
            addr = prm[0] | (prm[1] << 8)
            n = prm[2] | (prm[3] << 8)
            body = prm[4:]
            if inst == P.SYNC_WRITE:
                if n == 0 or len(body) % (n + 1):
                    return out
                for k in range(0, len(body), n + 1):
                    for i in self._servos_with(body[k], 2, now):
                        self.servos[i].write(addr, bytes(body[k + 1:k + 1 + n]))
                return out
            requests = [(sid, addr, n) for sid in body]
        elif inst == P.BULK_WRITE:
            k = 0
            while k + 5 <= len(prm):
                sid = prm[k]
                addr = prm[k + 1] | (prm[k + 2] << 8)
                n = prm[k + 3] | (prm[k + 4] << 8)
                data = bytes(prm[k + 5:k + 5 + n])
                k += 5 + n
                if len(data) == n:
                    for i in self._servos_with(sid, 2, now):
                        self.servos[i].write(addr, data)
            return out
        else:  # bulk reads
            if len(prm) % 5:
                return out
            requests = [(prm[k], prm[k + 1] | (prm[k + 2] << 8), prm[k + 3] | (prm[k + 4] << 8))
                        for k in range(0, len(prm), 5)]
        fast = inst in (P.FAST_SYNC_READ, P.FAST_BULK_READ)
        if not fast:
            for sid, addr, n in requests:
                answers = []
                for i in self._servos_with(sid, 2, now):
                    if self.servos[i].status_return_level < 1:
                        continue
                    fault, data = self.servos[i].read(addr, n)
                    answers.append(self._status(i, fault, data if fault is Fault.OK else b""))
                out += self._collide(answers)
            return out
        # fast read: one chain; each servo appends its segment after the previous one, so
        # the chain breaks at the first servo that cannot answer (the packet is cut there).
        # Faults are each member's own: a dropped member cuts the chain, a delayed one holds
        # the packet back, a corrupted one spoils its own segment's CRC
        segments: list[tuple[int, int, bytes]] = []
        corrupt_at: list[int] = []
        n_ok = 0
        first = -1
        for sid, addr, n in requests:
            members = [i for i in self._servos_with(sid, 2, now)
                       if self.servos[i].model.fast_read_ok(self.servos[i].firmware_version)
                       and self.servos[i].status_return_level >= 1]
            if len(members) > 1 and n_ok == len(segments):
                self.stats.collisions += 1  # two servos append at once: the chain breaks
            ok = n_ok == len(segments) and len(members) == 1
            if not ok:
                segments.append((0, sid, bytes(n)))
                continue
            i = members[0]
            drop, corrupt, delay = self._reply_faults(i)
            if drop:
                self.stats.dropped_replies += 1
                segments.append((0, sid, bytes(n)))
                continue
            fault, data = self.servos[i].read(addr, n)
            if corrupt:
                corrupt_at.append(len(segments))
            segments.append((self.servos[i].status_error(fault), sid,
                             data if fault is Fault.OK else bytes(n)))
            self._chain_delay_s = max(self._chain_delay_s, delay)
            n_ok += 1
            if first < 0:
                first = i
        if n_ok == 0:
            return out
        pkt = bytearray(P.encode_fast_reply(segments))
        for k in corrupt_at:
            # the segment's CRC as the host receives it (every later CRC was computed over
            # the true bytes, so the packet's CRC no longer matches either)
            end = 8 + sum(len(d) + 4 for _, _, d in segments[:k + 1])
            pkt[end - 2] ^= 0xFF
            pkt[end - 1] ^= 0xFF
            self.stats.corrupted_replies += 1
        if n_ok < len(segments):
            pkt = pkt[:8 + sum(len(d) + 4 for _, _, d in segments[:n_ok])]
        return [(first, bytes(pkt))]

    # ----- Protocol 1 ----------------------------------------------------------------
    def _dispatch1(self, f: P.Frame, now: float) -> list[tuple[int, bytes]]:
        pid, inst, prm = f.packet_id, f.code, f.params
        bcast = pid == P.BROADCAST_ID
        out: list[tuple[int, bytes]] = []
        if inst == P.SYNC_WRITE:
            if len(prm) < 2 or not bcast:
                return out
            addr, n = prm[0], prm[1]
            body = prm[2:]
            if n == 0 or len(body) % (n + 1):
                return out
            for k in range(0, len(body), n + 1):
                for i in self._servos_with(body[k], 1, now):
                    self.servos[i].write(addr, bytes(body[k + 1:k + 1 + n]))
            return out
        if inst == P.BULK_READ:
            if not bcast or len(prm) < 1 or (len(prm) - 1) % 3:
                return out
            for k in range(1, len(prm), 3):
                n, sid, addr = prm[k], prm[k + 1], prm[k + 2]
                answers = []
                for i in self._servos_with(sid, 1, now):
                    if self.servos[i].model.family is not Family.MX1:
                        continue
                    if self.servos[i].status_return_level < 1:
                        continue
                    fault, data = self.servos[i].read(addr, n)
                    answers.append(self._status(i, fault, data if fault is Fault.OK else b""))
                out += self._collide(answers)
            return out
        for i in self._targets(pid, 1, now):
            s = self.servos[i]
            level = 2
            srl = s.status_return_level  # as it was when the packet arrived
            params = b""
            if inst == P.PING:
                level = 0
                fault = Fault.OK
            elif inst == P.READ:
                level = 1
                if len(prm) != 2:
                    fault = Fault.LENGTH
                else:
                    fault, params = s.read(prm[0], prm[1])
            elif inst in (P.WRITE, P.REG_WRITE):
                if len(prm) < 2:
                    fault = Fault.LENGTH
                else:
                    fault = (s.write if inst == P.WRITE else s.reg_write)(prm[0], bytes(prm[1:]))
            elif inst == P.ACTION:
                fault = s.action()
            elif inst == P.FACTORY_RESET:
                if not bcast and srl >= 2:
                    out.append(self._status(i, Fault.OK))
                s.factory_reset(0xFF, now)
                continue
            else:
                fault = Fault.INSTRUCTION
            if not bcast and srl >= level:
                out.append(self._status(i, fault, params if fault is Fault.OK else b""))
        return out if bcast else self._collide(out)

    # ----- the pty and the serving loop ----------------------------------------------
    def open(self, link: Path | None = None, control: Path | None = None) -> str:
        """Create the pseudo-terminal; returns the slave path the host opens."""
        if self._master >= 0:
            return self.port
        link = None if link is None else Path(link)
        control = None if control is None else Path(control)
        # check the paths before creating anything (and never replace a file that is not
        # ours: only an old symlink or socket is removed)
        if link is not None and control is not None and \
                os.path.abspath(link) == os.path.abspath(control):
            raise InputError(SourceLocation("--control"), f"{str(control)!r}, the same path "
                             "as --link", "a path of its own")
        for path, option, kind in ((link, "--link", "a symlink"),
                                   (control, "--control", "a socket")):
            if path is None:
                continue
            if not path.parent.is_dir():
                raise InputError(SourceLocation(option), f"{str(path)!r}, whose folder "
                                 f"{str(path.parent)!r} does not exist",
                                 "a path in an existing folder")
            if path.exists() or path.is_symlink():
                ok = path.is_symlink() if option == "--link" else path.is_socket()
                if not ok:
                    raise InputError(SourceLocation(option), f"{str(path)!r}, an existing "
                                     f"file that is not {kind}",
                                     "a new path (or an old link/socket to replace)")
        self._master, self._slave = pty.openpty()
        tty.setraw(self._slave)
        os.set_blocking(self._master, False)
        self.port = os.ttyname(self._slave)
        option = "--link"
        try:
            if link is not None:
                with contextlib.suppress(FileNotFoundError):
                    link.unlink()
                link.symlink_to(self.port)
                self.link = link
            option = "--control"
            if control is not None:
                self._open_control(control)
        except OSError as exc:  # e.g. a folder we may not write to
            where = link if option == "--link" else control
            for fd in (self._master, self._slave):
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._master = self._slave = -1
            if self.link is not None:
                with contextlib.suppress(FileNotFoundError):
                    self.link.unlink()
                self.link = None
            raise InputError(SourceLocation(option), f"{str(where)!r} ({exc.strerror or exc})",
                             "a path this process can create") from None
        return self.port

    def _open_control(self, path: Path) -> None:
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            sock.bind(str(path))
        except OSError:
            sock.close()
            raise
        sock.listen(4)
        sock.setblocking(False)
        self._ctl = sock
        self.control_path = path

    def _read_host_baud(self) -> None:
        with contextlib.suppress(termios.error):
            attrs = termios.tcgetattr(self._master)
            self.host_baud = _TERMIOS_BAUD.get(attrs[5], self.host_baud)

    def serve(self, stop: threading.Event | None = None) -> None:
        """Run the bus until ``stop`` is set (or :meth:`stop` is called)."""
        if self._master < 0:
            self.open()
        stop = stop or self._stop
        # what exists now (models, tables) is permanent: the cyclic collector then only
        # walks the few objects a cycle creates, instead of pausing the bus for the heap
        gc.freeze()
        self._t0 = time.monotonic()
        wall0 = self._t0
        sim0 = self.bank.time_s
        last_wd = 0.0
        while not stop.is_set():
            now = time.monotonic()
            self._flush_outbox(now)
            if self.realtime:
                self._advance_realtime(now - wall0 + sim0)
            if now - last_wd >= WATCHDOG_CHECK_S:
                # bytes waiting in the pty arrived while this process was not running:
                # take them first, so a descheduled emulator does not trip watchdogs
                if select.select([self._master], [], [], 0)[0]:
                    self._read_master()
                self.check_watchdogs(time.monotonic())
                last_wd = now
            timeout = 0.01
            if self.outbox:
                timeout = max(0.0, min(r for r, _ in self.outbox) - now)
            if self.realtime:
                timeout = min(timeout, self.plant.dt_s)
            fds: list[Any] = [self._master]
            if self._ctl is not None:
                fds.append(self._ctl)
                fds += [c for c, _ in self._ctl_clients]
            if self.pace_baud and ((self.outbox and timeout < PACED_SPIN_S)
                                   or now - self._last_tx_s < PACED_SPIN_S):
                # spin for sub-select precision when a paced reply is due (a select
                # timeout wakes 50-150 us late, a tenth of a 4 Mbps cycle), and just
                # after a reply, when the host's next packet is about to come
                ready = select.select(fds, [], [], 0)[0]
                if not ready:
                    continue
            else:
                if self.pace_baud and self.outbox:
                    timeout -= 0.5 * PACED_SPIN_S  # wake early, then spin to the release
                ready = select.select(fds, [], [], max(timeout, 0.0))[0]
            for r in ready:
                if r == self._master:
                    self._read_master()
                elif r is self._ctl:
                    self._accept_control()
                else:
                    self._serve_control(r)
            if (self.decoders and any(d.pending for d in self.decoders.values())
                    and time.monotonic() - self._last_rx_s > self.interbyte_timeout_s):
                for d in self.decoders.values():
                    d.reset()

    def _read_master(self) -> None:
        try:
            data = os.read(self._master, 65536)
        except BlockingIOError:
            return
        except OSError:
            time.sleep(0.001)  # no slave open yet (EIO): wait for the host
            return
        if not data:
            return
        now = time.monotonic()
        self._last_rx_s = now
        self._read_host_baud()
        self.handle_bytes(data, now)
        self._flush_outbox(time.monotonic())

    def _flush_outbox(self, now: float) -> None:
        if not self.outbox:
            return
        with self._lock:
            due = [p for p in self.outbox if p[0] <= now]
            if not due:
                return
            self.outbox = [p for p in self.outbox if p[0] > now]
        if self.pace_baud:
            st = self.stats
            for release, _ in due:
                late = now - release
                if late > 1e-4:
                    st.late_replies += 1
                st.reply_lateness_s += late
                st.max_reply_lateness_s = max(st.max_reply_lateness_s, late)
        data = b"".join(pkt for _, pkt in sorted(due, key=lambda x: x[0]))
        with contextlib.suppress(OSError):
            os.write(self._master, data)
        self._last_tx_s = time.monotonic()

    def _advance_realtime(self, target_s: float) -> None:
        dt = self.plant.dt_s
        behind = target_s - self.bank.time_s
        if behind > 0.25:  # fell far behind (e.g. suspended): skip, do not burst
            self.bank.time_s = target_s - dt
            self.stats.realtime_overruns += 1
        steps = 0
        with self._lock:
            while self.bank.time_s + dt <= target_s + 1e-12 and steps < 50:
                self._step_once(dt)
                steps += 1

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
            except Exception as exc:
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
                from hardware.faults import parse_fault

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

    # ----- lifecycle -----------------------------------------------------------------
    def start(self, link: Path | None = None, control: Path | None = None) -> str:
        """Open the pty and serve in a daemon thread; returns the port path."""
        port = self.open(link, control)
        self._stop.clear()
        self._thread = threading.Thread(target=self.serve, name="dxl-emulator", daemon=True)
        self._thread.start()
        return port

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
            self._thread = None

    def close(self) -> None:
        self.stop()
        self.save_state()
        for fd in (self._master, self._slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master = self._slave = -1
        if self.link is not None:
            with contextlib.suppress(FileNotFoundError):
                self.link.unlink()
        if self._ctl is not None:
            self._ctl.close()
            for c, _ in self._ctl_clients:
                c.close()
            if self.control_path is not None:
                with contextlib.suppress(FileNotFoundError):
                    self.control_path.unlink()

    def __enter__(self) -> Emulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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


# ---------------------------------------------------------------------------------------
# Python API: context managers and a control client
# ---------------------------------------------------------------------------------------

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
    object is inspectable); ``False`` starts ``python -m hardware.emulator`` (its own core:
    what benchmarks and the command line use).
    """
    from hardware.faults import faults_from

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
    args = [sys.executable, "-m", "hardware.emulator", "--plant", plant,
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
             "state_path": "--state", "seed": "--seed", "plant_base": "--base"}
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


# ---------------------------------------------------------------------------------------
# Command line: python -m hardware.emulator (what `aer bus serve` runs)
# ---------------------------------------------------------------------------------------

def main(argv: Sequence[str] | None = None,
         out: Callable[[str], None] = lambda s: print(s, flush=True)) -> int:
    from hardware.cli import EXIT_ERROR, EXIT_INPUT, serve, serve_parser

    args = serve_parser().parse_args(argv)
    try:
        return serve(args, out=out)
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except (AerError, DeviceError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
