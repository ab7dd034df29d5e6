"""The emulated bus's state: its servos, firmware bank and plant, who hears a packet, faults
by plant time and the bus watchdog (issue 6). :class:`BusCore` is the base the packet
dispatch (:mod:`.dispatch`), control channel (:mod:`.control`) and pty transport
(:mod:`.transport`) build on."""

from __future__ import annotations

import random
import socket
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO

import numpy as np

from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.control_table import HW_OVERLOAD, Family, Reg, ServoModel
from aer_robot.hardware.dynamixel.firmware import FirmwareBank
from aer_robot.hardware.dynamixel.models import servo_model
from aer_robot.hardware.emulator.config import (
    ServoConfig,
    baud_rates_text,
    baud_value_near,
    bauds_match,
)
from aer_robot.hardware.emulator.faults import FaultKind, FaultSpec
from aer_robot.hardware.emulator.observe import PacketLog, Stats
from aer_robot.hardware.emulator.persistence import load_state, save_state
from aer_robot.hardware.emulator.plant import MujocoPlant, Plant, SimplePlant
from aer_robot.hardware.emulator.servo import EmulatedServo
from aer_robot.hardware.errors import HardwareError


class BusCore:
    """The emulated bus's state and rules (see the module docstring); :class:`~.transport.Emulator`
    is the whole bus.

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
        watchdog_clock: what the bus watchdog runs on: ``"wall"`` (the monotonic clock, as
            on a real servo) or ``"plant"`` (emulated time: in lockstep only the host's
            cycles advance it, so no pause of a loaded machine trips it; a test trips it
            on purpose with :meth:`check_watchdogs` at a later time).
    """

    def __init__(
        self, servos: Sequence[ServoConfig], *, plant: str | Plant = "simple",
        robot: str | Path | None = None, baud_bps: int = 1_000_000, realtime: bool = False,
        pace_baud: int | None = None, lockstep_step_s: float = 0.01,
        faults: Sequence[FaultSpec] = (), seed: int = 0, log: IO[str] | None = None,
        interbyte_timeout_s: float = 0.05, state_path: Path | None = None,
        plant_base: str = "stand", supply_v: Sequence[float] | None = None,
        reboot_time_s: float = 0.1, ambient_c: float = 25.0, watchdog_clock: str = "wall",
    ) -> None:
        if watchdog_clock not in ("wall", "plant"):
            raise HardwareError(f"watchdog_clock {watchdog_clock!r}: expected 'wall' or "
                                "'plant'")
        self.watchdog_clock = watchdog_clock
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
        self._joints_unique = len(set(self.joint_of.tolist())) == len(self.joint_of)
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
        # (protocol, host baud) -> who hears by protocol and baud, the boot ends, the last one
        self._masks: dict[tuple[int, int | None], tuple[np.ndarray, np.ndarray, float]] = {}
        self._group_plans: dict[tuple[object, ...], object] = {}  # groups.py's cached plans
        #: Sync Write and Fast Sync Read group-wise (:mod:`.groups`); False: servo by servo,
        #: the reference the tests compare it with
        self.group_wise = True
        self._last_tx_s = 0.0
        for s in self.servos:
            s.on_identity_change = self._identity_changed
        self.protocols = sorted({m.protocol for m in self.models})
        self.decoders = {p: P.Decoder(p) for p in self.protocols}
        self.last_heard_s = np.full(len(self.servos), self.watchdog_now())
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
        self._rx_since_flush = True  # bytes came since the host's last output flush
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
        """The EEPROM images of the state file (:func:`~.persistence.load_state`)."""
        return load_state(self.state_path, self.configs, self.models)

    def save_state(self) -> None:
        """Write every servo's EEPROM image (:func:`~.persistence.save_state`)."""
        save_state(self.state_path, self.configs, self.servos)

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
        if self._joints_unique:  # one servo per joint: add.at's sums are 0.0 + x
            tau[self.joint_of] += self.direction * tau_shaft
        else:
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
        self._masks.clear()

    def _hear_mask(self, protocol: int, now_s: float) -> np.ndarray:
        """:meth:`_hears` of every servo at once, as a bool array."""
        key = (protocol, self.host_baud)
        got = self._masks.get(key)
        if got is None:
            if self._by_id is None:
                self._servo_table()
            hb = self.host_baud
            static = np.array([s.protocol == protocol and (hb is None or bauds_match(
                self._bauds[k], hb)) for k, s in enumerate(self.servos)], dtype=bool)
            # a reboot goes through power_on, which clears this cache before the servo's
            # busy_until_s is set: the next packet rebuilds it with the boot's end
            busy = np.array([s.busy_until_s for s in self.servos])
            got = self._masks[key] = (static, busy, float(busy.max()))
        mask, busy, busy_max = got
        if now_s < busy_max:
            mask = mask & (busy <= now_s)
        if self.deaf.any():
            mask = mask & ~self.deaf
        return mask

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
        self._masks.clear()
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


    def _touch_watchdog(self, frame: P.Frame, proto: int, now: float) -> None:
        """A packet refreshes the bus watchdog of the servos it reaches: every servo that
        hears it (protocol, baud, not deaf) for a broadcast, else those with its ID."""
        heard_s = self.watchdog_now(now)
        if frame.packet_id == P.BROADCAST_ID:
            self.last_heard_s[self._hear_mask(proto, now)] = heard_s
            return
        for i in self._servos_with(frame.packet_id, proto, now):
            self.last_heard_s[i] = heard_s

    def watchdog_now(self, wall_s: float | None = None) -> float:
        """The bus watchdog's time now (``watchdog_clock``): the plant's time, or the wall
        clock (``wall_s``, else :func:`time.monotonic`)."""
        if self.watchdog_clock == "plant":
            return self.bank.time_s
        return time.monotonic() if wall_s is None else wall_s

    def check_watchdogs(self, now_s: float | None = None) -> None:
        """Trip the bus watchdog of every servo that has not heard a packet in time, at
        ``now_s`` on the watchdog's clock (:meth:`watchdog_now` if None)."""
        now = self.watchdog_now() if now_s is None else now_s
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


__all__ = ["BusCore"]
