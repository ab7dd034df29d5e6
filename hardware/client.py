"""The register-level bus client on the real, unmodified dynamixel-sdk (issue 5).

:class:`Bus` opens a port (a USB adapter or the emulator's pseudo-terminal) with the SDK's
``PortHandler`` and ``PacketHandler``: ping, scan (broadcast ping on Protocol 2, ID by ID on
Protocol 1), read/write of registers *by name* through the control tables, reboot, factory
reset and the latency-timer check (:mod:`aer_robot.hardware.latency`); reads and writes are retried
on
a lost reply. Errors carry data (:class:`~aer_robot.hardware.errors.CommError`,
:class:`~aer_robot.hardware.errors.ServoError`). The per-cycle path is
:mod:`aer_robot.hardware.stream_bus`.
"""

from __future__ import annotations

import contextlib
import os
import termios
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Final

import dynamixel_sdk as sdk

from aer_robot.hardware.dynamixel import errors as device
from aer_robot.hardware.dynamixel.control_table import Reg, ServoModel
from aer_robot.hardware.dynamixel.models import model_by_number
from aer_robot.hardware.dynamixel.protocol import ERROR_NAMES, STATUS
from aer_robot.hardware.errors import CommError, ControlTableError, ServoError
from aer_robot.hardware.latency import LatencyReport, check_latency_timer

COMM_SUCCESS: Final = sdk.COMM_SUCCESS
_RETRY_RESULTS: Final = frozenset({sdk.COMM_RX_TIMEOUT, sdk.COMM_RX_CORRUPT})
_SDK_LATENCY_MS: Final = float(sdk.port_handler.LATENCY_TIMER)
#: the SDK's reply timeout past a reply's wire time: two latency timers + 2 ms (34 ms)
SDK_REPLY_TIMEOUT_S: Final = 1e-3 * (2.0 * _SDK_LATENCY_MS + 2.0)
#: what the SDK's port calls raise: pyserial's SerialException (an OSError), a setting the
#: port refuses (ValueError), termios on a terminal that went away, and AttributeError on a
#: port that was never opened (the SDK's ``ser`` is None until then)
_PORT_ERRORS: Final = (OSError, ValueError, termios.error, AttributeError)



def error_text(protocol: int, error: int) -> str:
    """A status error byte in words."""
    if protocol == 2:
        parts = []
        num = error & 0x7F
        if num:
            parts.append(ERROR_NAMES.get(num, f"error {num}"))
        if error & 0x80:
            parts.append("alert (hardware error)")
        return ", ".join(parts) or "no error"
    names = ["input voltage", "angle limit", "overheating", "range", "checksum", "overload",
             "instruction"]
    return ", ".join(n for b, n in enumerate(names) if error & (1 << b)) or "no error"


@dataclass(frozen=True)
class ServoInfo:
    servo_id: int
    model_number: int
    firmware: int
    model: ServoModel | None

    @property
    def model_name(self) -> str:
        return self.model.name if self.model else f"unknown model {self.model_number}"


class _PortHandler(sdk.PortHandler):  # type: ignore[misc]
    """The SDK's port handler with its :class:`Bus`'s reply timeout: a reply may come until
    ``reply_timeout_ms`` after its wire time (the SDK's own: :data:`SDK_REPLY_TIMEOUT_S`).
    Only the SDK's per-packet timeout changes; its broadcast ping keeps its fixed window."""

    def __init__(self, port_name: str, reply_timeout_ms: float) -> None:
        super().__init__(port_name)
        self.reply_timeout_ms = reply_timeout_ms

    def setPacketTimeout(self, packet_length: int) -> None:  # the SDK's method name
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.reply_timeout_ms


class Bus:
    """A Dynamixel bus on a port, through the dynamixel-sdk (see the module docstring).

    ``retries``: a register read or write whose reply timed out or arrived damaged is sent
    again up to this many times (both are idempotent; a busy host can miss the SDK's
    34 ms reply window). Pings, reboots and factory resets are sent once.
    ``reply_timeout_s``: how long past its wire time a reply may come, for the SDK's
    transactions and the streamer's wire path alike (None: the SDK's 34 ms). The emulated
    bus in tests on a loaded machine wants seconds: a host or bus process descheduled for
    a few hundred milliseconds must not lose a reply that is on its way."""

    def __init__(self, port: str, *, protocol: int = 2, baud_bps: int = 1_000_000,
                 retries: int = 2, reply_timeout_s: float | None = None) -> None:
        if protocol not in (1, 2):
            raise ControlTableError(f"protocol {protocol}: expected 1 or 2")
        self.port_name = str(port)
        self.protocol = protocol
        self.retries = max(int(retries), 0)
        self.baud_bps = baud_bps
        self.reply_timeout_s = SDK_REPLY_TIMEOUT_S if reply_timeout_s is None \
            else float(reply_timeout_s)
        if not self.reply_timeout_s > 0:
            raise ControlTableError(f"reply timeout {reply_timeout_s} s: expected > 0")
        self.port = _PortHandler(self.port_name, 1e3 * self.reply_timeout_s)
        self.ph = sdk.PacketHandler(float(protocol))
        self.models: dict[int, ServoModel] = {}
        self.firmware: dict[int, int] = {}
        self.is_open = False

    # ----- port ----------------------------------------------------------------------
    def open(self) -> Bus:
        try:
            opened = self.port.openPort()
        except _PORT_ERRORS as exc:
            raise CommError(f"cannot open {self.port_name}: {exc}") from None
        if not opened or not self.port.setBaudRate(self.baud_bps):
            raise CommError(f"cannot open {self.port_name} at {self.baud_bps} bit/s (the SDK "
                            "accepts 9600 ... 4,000,000)")
        self.is_open = True
        return self

    def close(self) -> None:
        if self.is_open:
            self.port.closePort()
            self.is_open = False

    def __enter__(self) -> Bus:
        return self.open() if not self.is_open else self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def set_baud(self, baud_bps: int) -> None:
        if not self.port.setBaudRate(baud_bps):
            raise CommError(f"the SDK refuses {baud_bps} bit/s")
        self.baud_bps = baud_bps

    # ----- helpers -------------------------------------------------------------------
    def _check(self, result: int, error: int, servo_id: int, what: str,
               register: str = "") -> None:
        if result != COMM_SUCCESS:
            raise CommError(f"servo {servo_id}: {what}: {self.ph.getTxRxResult(result)}",
                            ids=[servo_id], result=result)
        if error & (0x7F if self.protocol == 2 else 0x5A):
            # Protocol 2: an error number; Protocol 1: instruction/range/checksum/angle bits
            raise ServoError(f"servo {servo_id}: {what}: {error_text(self.protocol, error)}",
                             servo_id=servo_id, error=error, register=register)

    def model_of(self, servo_id: int) -> ServoModel:
        if servo_id not in self.models:
            self.ping(servo_id)
        return self.models[servo_id]

    # ----- instructions --------------------------------------------------------------
    def ping(self, servo_id: int) -> ServoInfo:
        """Ping one servo; learns its model (and firmware, Protocol 2)."""
        number, result, error = self.ph.ping(self.port, servo_id)
        self._check(result, error & 0x7F if self.protocol == 2 else 0, servo_id, "ping")
        model = None
        with contextlib.suppress(device.ControlTableError):
            model = model_by_number(number)
        fw = 0
        if model is not None:
            self.models[servo_id] = model
            data, result, error = self.ph.readTxRx(self.port, servo_id,
                                                   model[Reg.FIRMWARE_VERSION].address, 1)
            if result == COMM_SUCCESS and data:
                fw = int(data[0])
                self.firmware[servo_id] = fw
        return ServoInfo(servo_id, number, fw, model)

    def scan(self, ids: Iterable[int] | None = None) -> list[ServoInfo]:
        """Find the servos on the bus: broadcast ping on Protocol 2, else ping each ID
        (each missing ID costs the SDK's timeout, ~34 ms)."""
        found: list[ServoInfo] = []
        if self.protocol == 2 and ids is None:
            data, result = self.ph.broadcastPing(self.port)
            if result not in (COMM_SUCCESS, sdk.COMM_RX_TIMEOUT):
                raise CommError(f"broadcast ping: {self.ph.getTxRxResult(result)}",
                                result=result)
            for sid in sorted(data or {}):
                number, fw = data[sid]
                model = None
                with contextlib.suppress(device.ControlTableError):
                    model = model_by_number(number)
                if model is not None:
                    self.models[sid] = model
                self.firmware[sid] = fw
                found.append(ServoInfo(sid, number, fw, model))
            return found
        for sid in ids if ids is not None else range(0, 253 if self.protocol == 2 else 254):
            try:
                found.append(self.ping(sid))
            except CommError:
                continue
        return found

    def _read_txrx(self, servo_id: int, address: int, length: int) -> tuple[Any, int, int]:
        """One register read (:meth:`_read_once`), tried again (up to :attr:`retries`
        times) when the reply timed out, came damaged or was not this read's: a register
        read has no side effect."""
        for _ in range(self.retries):
            data, result, error = self._read_once(servo_id, address, length)
            if result not in _RETRY_RESULTS:
                return data, result, error
        return self._read_once(servo_id, address, length)

    def _read_once(self, servo_id: int, address: int, length: int) -> tuple[Any, int, int]:
        """The SDK's readTxRx (its request, then status packets until one comes from
        ``servo_id``), with the status checked: a status instruction (Protocol 2) that
        carries ``length`` bytes, or an error status without data. Anything else is the
        late reply of an earlier transaction (after a timeout, a reply of another length
        lands in the next read's window, and the SDK would return its bytes and CRC as
        the data): COMM_RX_CORRUPT, with the port cleared of what follows it."""
        result = self.ph.readTx(self.port, servo_id, address, length)
        if result != COMM_SUCCESS:
            return [], int(result), 0
        p2 = self.protocol == 2
        while True:
            rx, result = self.ph.rxPacket(self.port, False) if p2 else \
                self.ph.rxPacket(self.port)
            if result != COMM_SUCCESS or rx[4 if p2 else 2] == servo_id:
                break
        if result != COMM_SUCCESS:
            return [], int(result), 0
        if p2:  # header 3, reserved, ID, length (2), instruction, error, data, CRC (2)
            error, first, n_data = rx[8], 9, (rx[5] | rx[6] << 8) - 4
            ok = rx[7] == STATUS
        else:  # header 2, ID, length, error, data, checksum
            error, first, n_data = rx[4], 5, rx[3] - 2
            ok = True
        if ok and (n_data == length or (n_data == 0 and error)):
            return rx[first:first + n_data], COMM_SUCCESS, int(error)
        with contextlib.suppress(*_PORT_ERRORS):
            self.port.clearPort()
        return [], int(sdk.COMM_RX_CORRUPT), 0

    def _write_txrx(self, servo_id: int, address: int, data: bytes) -> tuple[int, int]:
        """The SDK's writeTxRx, tried again on a lost or damaged *status*: writing the same
        value to a register twice is the same as once."""
        for _ in range(self.retries):
            result, error = self.ph.writeTxRx(self.port, servo_id, address, len(data),
                                              list(data))
            if result not in _RETRY_RESULTS:
                return int(result), int(error)
        result, error = self.ph.writeTxRx(self.port, servo_id, address, len(data), list(data))
        return int(result), int(error)

    def read_raw(self, servo_id: int, address: int, length: int) -> bytes:
        data, result, error = self._read_txrx(servo_id, address, length)
        self._check(result, error, servo_id, f"read {address}+{length}")
        return bytes(data)

    def write_raw(self, servo_id: int, address: int, data: bytes) -> None:
        result, error = self._write_txrx(servo_id, address, data)
        self._check(result, error, servo_id, f"write {address}+{len(data)}")

    def read(self, servo_id: int, register: str) -> int:
        """A register by name (decoded: signed where the register is)."""
        r = self.model_of(servo_id)[register]
        data, result, error = self._read_txrx(servo_id, r.address, r.size)
        self._check(result, error, servo_id, f"read {r.name}", r.name)
        return r.decode(bytes(data))

    def write(self, servo_id: int, register: str, value: int) -> None:
        """Write a register by name; a value outside the table's range raises before
        anything is sent."""
        r = self.model_of(servo_id)[register]
        if not r.writable:
            raise ControlTableError(f"{r.name} of {self.models[servo_id].name} is read-only")
        if not r.check_static(int(value)):
            raise ControlTableError(f"{r.name} = {value}: outside {r.lo}..{r.hi}")
        data = r.encode(int(value))
        result, error = self._write_txrx(servo_id, r.address, data)
        self._check(result, error, servo_id, f"write {r.name} = {value}", r.name)

    def write_if_different(self, servo_id: int, register: str, value: int) -> bool:
        """Write only when the value differs (spares EEPROM writes); True if written."""
        if self.read(servo_id, register) == int(value):
            return False
        self.write(servo_id, register, value)
        return True

    def torque(self, servo_ids: Iterable[int], on: bool) -> None:
        self.write_all(servo_ids, Reg.TORQUE_ENABLE, 1 if on else 0)

    def write_all(self, servo_ids: Iterable[int], register: str, value: int) -> None:
        """``register`` := ``value`` on every servo of ``servo_ids``. On Protocol 1 (no bus
        watchdog: the servos should change together) one Sync Write (0x83, no status) per
        address the register has among their models, then each is read back and a servo
        that does not read ``value`` is written alone (:meth:`write`: retries, errors);
        on Protocol 2 one :meth:`write` each."""
        ids = list(servo_ids)
        if self.protocol == 1 and len(ids) > 1:
            groups: dict[tuple[int, int], list[int]] = {}
            for sid in ids:
                r = self.model_of(sid)[register]
                if not (r.writable and r.check_static(int(value))):
                    self.write(sid, register, value)  # raises its own clear error
                groups.setdefault((r.address, r.size), []).append(sid)
            for (address, size), members in groups.items():
                w = sdk.GroupSyncWrite(self.port, self.ph, address, size)
                for sid in members:
                    w.addParam(sid, list(self.model_of(sid)[register].encode(int(value))))
                with contextlib.suppress(*_PORT_ERRORS):
                    w.txPacket()
            ids = [sid for sid in ids if self._reads(sid, register) != int(value)]
        for sid in ids:
            self.write(sid, register, value)

    def _reads(self, servo_id: int, register: str) -> int | None:
        """:meth:`read`, or None where it failed (the caller writes that servo alone)."""
        try:
            return self.read(servo_id, register)
        except (CommError, ServoError):
            return None

    def torque_off_best_effort(self, servo_ids: Iterable[int]) -> list[int]:
        """Torque off every servo, continuing past failures; returns the ids that failed.
        Also broadcasts a Torque Enable = 0 write (no reply) for servos that missed it."""
        failed = []
        ids = list(servo_ids)
        # a transaction interrupted between its request and its reply (an exception while
        # a read was in flight) leaves the SDK's port marked busy, and then every call
        # returns COMM_PORT_BUSY without sending: free it, and drop any late reply
        self.port.is_using = False
        with contextlib.suppress(*_PORT_ERRORS):
            time.sleep(0.002)
            self.port.clearPort()
        for sid in ids:
            try:
                m = self.models.get(sid)
                addr = m[Reg.TORQUE_ENABLE].address if m else (64 if self.protocol == 2 else 24)
                result, _ = self.ph.write1ByteTxRx(self.port, sid, addr, 0)
                if result != COMM_SUCCESS:
                    failed.append(sid)
            except _PORT_ERRORS:
                failed.append(sid)
        with contextlib.suppress(*_PORT_ERRORS):
            addr = 64 if self.protocol == 2 else 24
            self.ph.write1ByteTxOnly(self.port, 0xFE, addr, 0)
        return failed

    def reboot(self, servo_id: int) -> None:
        result, error = self.ph.reboot(self.port, servo_id)
        self._check(result, error, servo_id, "reboot")

    def factory_reset(self, servo_id: int, option: int = 0x02) -> None:
        if self.protocol == 2:
            result, error = self.ph.factoryReset(self.port, servo_id, option)
        else:
            result, error = self.ph.factoryReset(self.port, servo_id)
        self._check(result, error, servo_id, "factory reset")

    def check_latency(self) -> LatencyReport:
        return check_latency_timer(self.port_name)


# ---------------------------------------------------------------------------------------
# Streaming
# ---------------------------------------------------------------------------------------

@contextlib.contextmanager
def torque_disabled(bus: Bus, ids: Sequence[int]) -> Iterator[None]:
    """Torque off for the block, restored to on afterwards (LeRobot's pattern)."""
    bus.torque(ids, False)
    try:
        yield
    finally:
        bus.torque(ids, True)


def wait_for_port(path: str, timeout_s: float = 5.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not os.path.exists(path):
        if time.monotonic() > deadline:
            raise CommError(f"port {path} did not appear within {timeout_s} s")
        time.sleep(0.01)


__all__ = [
    "COMM_SUCCESS", "SDK_REPLY_TIMEOUT_S", "Bus", "ServoInfo", "error_text", "torque_disabled",
    "wait_for_port",
]
