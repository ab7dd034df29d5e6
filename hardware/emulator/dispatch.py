"""Packets on the emulated bus (issue 6): frames decoded, the wire's timing and lockstep,
replies scheduled with their faults, and the Protocol 2.0 and 1.0 instructions dispatched to
the servos (:mod:`.servo` decides what each servo answers)."""

from __future__ import annotations

import time
from typing import Final

import numpy as np

from aer_robot.hardware.dynamixel import protocol as P
from aer_robot.hardware.dynamixel.control_table import Family
from aer_robot.hardware.emulator import groups
from aer_robot.hardware.emulator.core import BusCore
from aer_robot.hardware.emulator.servo import Fault

_LOCKSTEP_READS: Final = frozenset({P.READ, P.SYNC_READ, P.FAST_SYNC_READ, P.BULK_READ,
                                    P.FAST_BULK_READ})


class PacketBus(BusCore):
    """The packet handling and instruction dispatch (see the module docstring)."""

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
    # ----- Protocol 2 ----------------------------------------------------------------
    def _status(self, i: int, fault: Fault, params: bytes = b"") -> tuple[int, bytes]:
        s = self.servos[i]
        return i, P.encode_status(s.protocol, s.servo_id, s.status_error(fault), params)

    def _targets(self, pid: int, protocol: int, now: float) -> list[int]:
        """The servos an instruction to ``pid`` reaches: every one that hears it for a
        broadcast, else every one with that ID that hears it."""
        if pid == P.BROADCAST_ID:
            return np.flatnonzero(self._hear_mask(protocol, now)).tolist()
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
                if self.group_wise and groups.sync_write(self, addr, n, bytes(body), now):
                    return out
                for k in range(0, len(body), n + 1):
                    for i in self._servos_with(body[k], 2, now):
                        self.servos[i].write(addr, bytes(body[k + 1:k + 1 + n]))
                return out
            if inst == P.FAST_SYNC_READ and self.group_wise:
                got = groups.fast_sync_read(self, addr, n, bytes(body), now)
                if got is not None:
                    return got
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


__all__ = ["PacketBus"]
