"""The ``dynamixel`` backend: the real bus through a U2D2 (or the pty emulator), via dynamixel-sdk.

Per tick and bus (the bus plan in ``docs/architecture.md``): ``read`` = one Protocol 2.0 Sync Read
of the 6 bytes at address 37 (position, speed, load) from the XL-320s plus one Protocol 1.0 read of
the 6 bytes at address 36 from the AX-12A; ``write`` = one Protocol 2.0 Sync Write of goal positions
plus one Protocol 1.0 write. Every ``health_poll_every_ticks`` ticks (and at arming) the same two
reads run on to the temperature register (XL-320 37–46, AX-12A 36–43), so every servo's voltage and
temperature come with that tick's feedback: 34 more bytes on the wire, no extra transaction. Alarms
need no poll: every status packet's error byte carries them (Protocol 2.0 alert bit → Hardware Error
Status; Protocol 1.0 overload/overheating/input voltage bits). A missing reply is retried while the
tick's read budget lasts, then the joint is marked stale (its last value is kept); stale for more
than ``stale_budget_ticks`` in a row while torque is on, or any servo alarm, raises
:class:`BackendError`, which the loop takes to its safe stop.

A servo that browns out is silent while it boots, then answers with its RAM at the power-on defaults.
So when a servo answers again after :data:`REBOOT_CHECK_TICKS` or more ticks without a reply while
torque is on, its Torque Enable and the Torque Limit arming wrote are read back once
(:func:`~salamander_rt.backends.dynamixel.arming.read_back_settings`): torque off, or another limit,
means it rebooted, and the frame says so (``SensorFrame.rebooted``) until torque is enabled again; the
supervisor's ``reboot`` check reacts as ``[safety] reboot_reaction`` says. A lost reply (one tick) is
not checked: a brown-out is never that short.
"""

from __future__ import annotations

import logging
import math
import time
from functools import partial

import numpy as np
from numpy.typing import NDArray

from salamander_rt.backends.base import Backend, State
from salamander_rt.backends.dynamixel.arming import (
    ARMING_ATTEMPTS,
    ServoLink,
    check_angle_limits,
    check_latency_timers,
    check_presence,
    configure,
    make_links,
    read_back_settings,
    read_status_return_levels,
    read_value,
    refuse,
    torque_off,
)
from salamander_rt.backends.dynamixel.bus import DxlBus, Reply, read_bytes, sync_read2_bytes
from salamander_rt.backends.dynamixel.overlap import Transaction, run_overlapped
from salamander_rt.backends.dynamixel.port import DEFAULT_LATENCY_TIMER_MS, MonotonicPortHandler, latency_timer_ms
from salamander_rt.config.calibration import Calibration
from salamander_rt.core.errors import BackendError, ServoAlarm
from salamander_rt.core.frames import JointCommand, SensorFrame
from salamander_rt.servos.protocol.alarms import Alarm, from_protocol1_error, labels
from salamander_rt.servos.protocol.protocol2 import ALERT_BIT
from salamander_rt.servos.tables import FEEDBACK_BLOCK, Field
from salamander_rt.servos.units import (
    VOLTS_PER_UNIT,
    load_raw_to_estimate,
    rad_to_ticks,
    speed_raw_to_rad_s,
    ticks_to_rad,
)

log = logging.getLogger(__name__)

STRICT_READ_TIMEOUT_S = 0.1
"""Arming reads (``strict``) retry for at most this long before refusing."""


FEEDBACK_BYTES = 6
"""Present position, speed and load (``FEEDBACK_BLOCK``), 2 bytes each, on both models."""
REBOOT_CHECK_TICKS = 2
"""A servo silent for at least this many ticks while armed has its settings read back when it answers."""


class DynamixelBackend(Backend):
    """Dynamixel servos on one or two U2D2 ports; ``port`` overrides the port of a single-bus config."""

    name = "dynamixel"

    def __init__(
        self,
        calibration: Calibration,
        *,
        port: str | None = None,
        port_class: type[MonotonicPortHandler] | None = None,
    ) -> None:
        """``port_class`` replaces the serial port handler (``bench/host_cpu.py`` passes the SDK's
        spinning read path)."""
        super().__init__(calibration)
        robot = calibration.robot
        self.config = robot.dynamixel
        self.period_s = robot.control_period_s
        bus_configs = list(robot.buses)
        if port is not None:
            if len(bus_configs) != 1:
                names = ", ".join(b.name for b in bus_configs)
                raise BackendError(
                    f"--port names one port but robot.toml has {len(bus_configs)} buses ({names}); "
                    "set their ports there"
                )
            bus_configs = [
                type(bus_configs[0])(bus_configs[0].name, port, bus_configs[0].baud, bus_configs[0].mixed_protocols)
            ]
        self.buses = {
            b.name: DxlBus(b.name, b.port, b.baud, latency_timer_ms(b.port) or DEFAULT_LATENCY_TIMER_MS, port_class)
            for b in bus_configs
        }
        self.links = make_links(robot.joints, self.buses)
        n = len(self.links)
        self._position = np.zeros(n)
        self._velocity = np.zeros(n)
        self._load = np.zeros(n)
        self._voltage = np.full(n, math.nan)
        self._temperature = np.full(n, math.nan)
        self._stale_run = np.zeros(n, dtype=np.int64)
        self._rebooted = np.zeros(n, dtype=bool)
        self._reboot_check = np.zeros(n, dtype=bool)
        """Joints whose silence while armed has ended and whose settings are still to be read back."""
        self.stale_reads = np.zeros(n, dtype=np.int64)
        self.longest_stale_run = np.zeros(n, dtype=np.int64)
        """Per joint, the most consecutive ticks without a reply so far (how close the budget came)."""
        self.retries = 0
        self.health_reads = 0
        """Ticks whose feedback read carried voltage and temperature (arming reads included)."""
        self._tick = 0
        self._sign = np.array([link.joint.sign for link in self.links], dtype=np.float64)
        self._offset = np.array([link.joint.zero_offset_rad for link in self.links])
        self._xl = {
            bus: [link for link in self.links if link.bus is bus and link.protocol == 2] for bus in self.buses.values()
        }
        self._ax = {
            bus: [link for link in self.links if link.bus is bus and link.protocol == 1] for bus in self.buses.values()
        }
        self._links_of = {bus: [link for link in self.links if link.bus is bus] for bus in self.buses.values()}
        self._first_reads: dict[tuple[bool, bool], list[list[Transaction]]] = {}
        """Each bus's feedback transactions by ``(health, strict)``, built once."""

    # -- lifecycle hooks ------------------------------------------------------------------------------
    def _open(self) -> None:
        buses = list(self.buses.values())
        self._stale_run[:] = 0
        self._rebooted[:] = False
        self._reboot_check[:] = False
        try:
            for bus in buses:
                bus.open()
            refuse(check_latency_timers(buses, self.config))
            refuse(check_presence(self.links))
            read_status_return_levels(self.links)
            torque_off(self.links)
            refuse(configure(self.links, self.config))
            for bus in buses:
                bus.port.return_delay_ms = self.config.return_delay_time_us / 1000.0
            refuse(check_angle_limits(self.links))
            self._read_all(strict=True)
        except BaseException:
            for bus in buses:
                bus.close()
            raise
        log.info("armed %d servos on %s", len(self.links), ", ".join(b.port_name for b in buses))

    def _enable_torque(self) -> None:
        self._rebooted[:] = False
        self._reboot_check[:] = False
        self._read_all(strict=True)
        hold = JointCommand(self._position.copy())
        self._write(hold)  # goal = present, so torque-on does not jump
        for bus in self.buses.values():
            if self._xl[bus]:
                reg = self._xl[bus][0].table[Field.TORQUE_ENABLE]
                bus.sync_write2(reg.address, 1, {link.servo_id: 1 for link in self._xl[bus]})
            for link in self._ax[bus]:
                link.write(Field.TORQUE_ENABLE, 1)
        off_links = [link for link in self.links if not self._torque_is_on(link)]
        for _ in range(ARMING_ATTEMPTS - 1):  # a lost write is not answered at status return level 1
            if not off_links:
                break
            for link in off_links:
                link.write(Field.TORQUE_ENABLE, 1)
            off_links = [link for link in off_links if not self._torque_is_on(link)]
        off = [link.label() for link in off_links]
        if off:
            torque_off(self.links)
            raise BackendError(
                "torque did not turn on for " + "; ".join(off) + " — read its alarms with `salamander-rt scan`"
            )

    def _disable_torque(self) -> None:
        errors = []
        for bus in self.buses.values():
            try:
                if self._xl[bus]:
                    reg = self._xl[bus][0].table[Field.TORQUE_ENABLE]
                    bus.sync_write2(reg.address, 1, {link.servo_id: 0 for link in self._xl[bus]})
                for link in self._ax[bus]:
                    link.write(Field.TORQUE_ENABLE, 0)
            except BackendError as exc:
                errors.append(str(exc))
        if errors:
            log.error("torque-off could not be sent: %s", "; ".join(errors))

    def _close(self) -> None:
        for bus in self.buses.values():
            bus.close()

    # -- per tick ---------------------------------------------------------------------------------------
    def _read(self) -> SensorFrame:
        fresh = self._read_all(strict=False)
        stale = ~fresh
        armed = self.state is State.ACTIVE
        if armed:
            self._reboot_check |= fresh & (self._stale_run >= REBOOT_CHECK_TICKS)
            if self._reboot_check.any():
                self._read_back(fresh)
        self._stale_run = np.where(stale, self._stale_run + 1, 0)
        self.stale_reads += stale
        np.maximum(self.longest_stale_run, self._stale_run, out=self.longest_stale_run)
        budget = self.config.stale_budget_ticks
        over = np.flatnonzero(self._stale_run > budget) if armed else np.empty(0, dtype=np.intp)
        if len(over) == 1:
            i = int(over[0])
            raise BackendError(
                f"{self.links[i].label()} gave no reply for {self._stale_run[i]} ticks in a row "
                f"(budget {budget}) — check its cable and power"
            )
        if len(over) > 1:  # in the same tick: name every one
            links = [self.links[int(i)] for i in over]
            ports = ", ".join(dict.fromkeys(link.bus.port_name for link in links))
            names = ", ".join(f"{link.servo_id} ({link.joint.name}, {link.joint.servo.name})" for link in links)
            raise BackendError(
                f"servos {names} on {ports} gave no reply for {int(self._stale_run[over].max())} ticks in a row "
                f"(budget {budget}) — check their cables and power"
            )
        self._tick += 1
        return SensorFrame(
            time.monotonic(),
            self._position.copy(),
            self._velocity.copy(),
            self._load.copy(),
            stale,
            voltage_v=self._voltage.copy(),
            temperature_c=self._temperature.copy(),
            rebooted=self._rebooted.copy(),
        )

    def _read_back(self, fresh: NDArray[np.bool_]) -> None:
        """The settings of each servo whose silence has just ended (one read each, on this tick: it answers
        again); an unanswered read is tried again on the next tick it answers."""
        for i in np.flatnonzero(self._reboot_check & fresh):
            link = self.links[i]
            found = read_back_settings(link, self.config)
            if found is None:
                continue
            self._reboot_check[i] = False
            if found:
                self._rebooted[i] = True
                log.error(
                    "%s rebooted (a brown-out?): after %d ticks without a reply it answers with %s — its RAM is "
                    "back at the power-on defaults; check its supply, then arm again",
                    link.label(),
                    self._stale_run[i],
                    found,
                )

    def _write(self, command: JointCommand) -> None:
        ticks = rad_to_ticks(command.position_rad, self._sign, self._offset).tolist()
        for bus in self.buses.values():
            xl = self._xl[bus]
            if xl:
                goals = {link.servo_id: ticks[link.index] for link in xl}
                bus.sync_write2(xl[0].table[Field.GOAL_POSITION].address, 2, goals)
            for link in self._ax[bus]:
                link.write(Field.GOAL_POSITION, ticks[link.index])

    def stats(self) -> dict[str, object]:
        return {
            "retries": self.retries,
            "health_reads": self.health_reads,
            "stale_reads": {
                link.joint.name: int(self.stale_reads[link.index])
                for link in self.links
                if self.stale_reads[link.index]
            },
            "longest_stale_run": int(self.longest_stale_run.max()),
            "transactions": sum(bus.transactions for bus in self.buses.values()),
            "failed_transactions": sum(bus.failures for bus in self.buses.values()),
            "failed_by_joint": {
                link.joint.name: n for link in self.links if (n := link.bus.failures_by_id.get(link.servo_id, 0))
            },
        }

    # -- helpers ----------------------------------------------------------------------------------------
    def _read_all(self, strict: bool) -> NDArray[np.bool_]:
        """One feedback read of every servo (run on to voltage and temperature when the health poll is
        due or ``strict``), then retries of the missing ones while the read budget allows a whole retry;
        returns which joints got a fresh reply. The buses' transactions are on their wires at the same
        time (:mod:`~salamander_rt.backends.dynamixel.overlap`); replies are decoded after the last one,
        so each read goes on the wire as soon as the one before it on its bus has ended."""
        start = time.monotonic()
        health = strict or self._tick % self.config.health_poll_every_ticks == 0
        replies = run_overlapped(self._feedback_transactions(health, strict))
        for bus in self.buses.values():
            self.retries += self._retry_missing(bus, replies, health, strict, start)
        if strict and len(replies) < len(self.links):
            missing = ", ".join(link.label() for link in self.links if link.index not in replies)
            raise BackendError(f"no feedback from {missing}")
        self.health_reads += health
        return self._take(replies, health)

    def _feedback_transactions(self, health: bool, strict: bool) -> list[list[Transaction]]:
        """Each bus's feedback read: one Sync Read of its XL-320s, one read per AX-12A."""
        key = (health, strict)
        if key not in self._first_reads:
            self._first_reads[key] = [
                [
                    *([self._sync_transaction(bus, xl, health)] if (xl := self._xl[bus]) else []),
                    *(self._one_transaction(link, health, strict) for link in self._ax[bus]),
                ]
                for bus in self.buses.values()
            ]
        return self._first_reads[key]

    def _sync_transaction(self, bus: DxlBus, xl: list[ServoLink], health: bool) -> Transaction:
        ids, address, length = (
            [link.servo_id for link in xl],
            self._feedback_address(xl[0]),
            self._read_length(xl[0], health),
        )

        def send() -> bool:
            bus.send_sync_read2(address, length, ids)
            return True

        def receive() -> dict[int, Reply]:
            got = bus.receive_sync_read2(length, ids)
            return {link.index: got[link.servo_id] for link in xl if link.servo_id in got}

        return Transaction(bus, send, receive, bus.wire_s(sync_read2_bytes(len(ids), length)))

    def _one_transaction(self, link: ServoLink, health: bool, strict: bool) -> Transaction:
        address, length = self._feedback_address(link), self._read_length(link, health)

        def receive() -> dict[int, Reply]:
            reply = link.bus.receive_read(link.protocol, link.servo_id, length, flush_late=strict)
            return {} if reply is None else {link.index: reply}

        send = partial(link.bus.send_read, link.protocol, link.servo_id, address, length)
        return Transaction(link.bus, send, receive, link.bus.wire_s(read_bytes(link.protocol, length)))

    def _retry_missing(self, bus: DxlBus, replies: dict[int, Reply], health: bool, strict: bool, start: float) -> int:
        """Reads again, one by one, each joint of ``bus`` without a reply while the read budget allows a
        whole read (while arming, up to ``STRICT_READ_TIMEOUT_S``); adds what came to ``replies`` and
        returns the retries it took."""
        budget_s = self.config.read_budget_fraction * self.period_s
        retries = 0
        for link in self._links_of[bus]:
            while link.index not in replies and (strict or self._time_left(start, budget_s, link) > 0):
                retries += 1
                self._keep(replies, link, self._read_one(link, health, strict))
                if strict and link.index not in replies and time.monotonic() - start > STRICT_READ_TIMEOUT_S:
                    break
        return retries

    def _read_one(self, link: ServoLink, health: bool, strict: bool) -> Reply | None:
        address, length = self._feedback_address(link), self._read_length(link, health)
        return link.bus.read(link.protocol, link.servo_id, address, length, flush_late=strict)

    @staticmethod
    def _read_length(link: ServoLink, health: bool) -> int:
        """The feedback block, or with ``health`` on to Present Temperature (voltage is just before it)."""
        if not health:
            return FEEDBACK_BYTES
        return link.table[Field.PRESENT_TEMPERATURE].address + 1 - link.table[FEEDBACK_BLOCK[0]].address

    @staticmethod
    def _keep(replies: dict[int, Reply], link: ServoLink, reply: Reply | None) -> None:
        if reply is not None:
            replies[link.index] = reply

    @staticmethod
    def _feedback_address(link: ServoLink) -> int:
        return link.table[FEEDBACK_BLOCK[0]].address

    @staticmethod
    def _time_left(start: float, budget_s: float, link: ServoLink) -> float:
        """Budget left after one more worst-case read of ``link`` (its timeout)."""
        return budget_s - (time.monotonic() - start) - link.bus.port.timeout_ms(17) / 1000.0

    def _take(self, replies: dict[int, Reply], health: bool) -> NDArray[np.bool_]:
        """Check every reply's error byte for alarms, then decode them all at once; returns which
        joints got a fresh reply."""
        fresh = np.zeros(len(self.links), dtype=bool)
        for i, reply in replies.items():
            if reply.error:
                self._check_alarm(self.links[i], reply.error)
        if not replies:
            return fresh
        index = np.fromiter(replies, dtype=np.int64, count=len(replies))
        raw = np.frombuffer(b"".join(r.data[:FEEDBACK_BYTES] for r in replies.values()), dtype="<u2").reshape(-1, 3)
        sign = self._sign[index]
        self._position[index] = ticks_to_rad(raw[:, 0], sign, self._offset[index])
        self._velocity[index] = speed_raw_to_rad_s(raw[:, 1], sign)
        self._load[index] = load_raw_to_estimate(raw[:, 2], sign)
        if health:  # the last two bytes: Present Voltage (0.1 V) and Present Temperature (°C)
            tail = np.frombuffer(b"".join(r.data[-2:] for r in replies.values()), dtype=np.uint8).reshape(-1, 2)
            self._voltage[index] = tail[:, 0] * VOLTS_PER_UNIT
            self._temperature[index] = tail[:, 1]
        fresh[index] = True
        return fresh

    def _check_alarm(self, link: ServoLink, error: int) -> None:
        if link.protocol == 2 and error & ALERT_BIT:
            reg = link.table[Field.HARDWARE_ERROR_STATUS]
            status = None
            for _ in range(ARMING_ATTEMPTS):  # the alarm ends the run anyway: naming it is worth a retry
                status = link.bus.read(2, link.servo_id, reg.address, 1, flush_late=False)
                if status is not None:
                    break
            if status is None:
                what = "its hardware error status did not arrive (read it with `salamander-rt scan`)"
            else:
                bits = status.data[0]
                what = f"{', '.join(labels(Alarm(bits)) or ['unknown'])} (hardware error status {bits:#04x})"
            raise ServoAlarm(
                f"{link.label()} raised an alarm: {what}",
                "it has turned its torque off — find the cause, then reboot or power-cycle the servo",
            )
        alarms = labels(from_protocol1_error(error)) if link.protocol == 1 else []
        if alarms:
            raise ServoAlarm(f"{link.label()} raised an alarm: {', '.join(alarms)} (error byte {error:#04x})")

    def _torque_is_on(self, link: ServoLink) -> bool:
        return read_value(link, Field.TORQUE_ENABLE) == 1
