"""The ``dynamixel`` backend: the real bus through a U2D2 (or the pty emulator), via dynamixel-sdk.

Per tick and bus (the bus plan in ``docs/architecture.md``): ``read`` = one Protocol 2.0 Sync Read
of the 6 bytes at address 37 (position, speed, load) from the XL-320s plus one Protocol 1.0 read of
the 6 bytes at address 36 from the AX-12A, and every ``health_poll_every_ticks`` one servo's voltage,
temperature and alarms; ``write`` = one Protocol 2.0 Sync Write of goal positions plus one Protocol
1.0 write. A missing reply is retried while the tick's read budget lasts, then the joint is marked
stale (its last value is kept); stale for more than ``stale_budget_ticks`` in a row, or any servo
alarm, raises :class:`BackendError`, which the loop takes to its safe stop.
"""

from __future__ import annotations

import logging
import math
import time

import numpy as np
from numpy.typing import NDArray

from salamander_rt.backends.base import Backend
from salamander_rt.backends.dxl_arming import (
    ServoLink,
    check_angle_limits,
    check_latency_timers,
    check_presence,
    configure,
    make_links,
    read_status_return_levels,
    read_value,
    refuse,
    torque_off,
)
from salamander_rt.backends.dxl_bus import DxlBus, Reply
from salamander_rt.backends.dxl_port import DEFAULT_LATENCY_TIMER_MS, latency_timer_ms
from salamander_rt.backends.frames import JointCommand, SensorFrame
from salamander_rt.config import Calibration
from salamander_rt.errors import BackendError
from salamander_rt.servos.tables import FEEDBACK_BLOCK, Field
from salamander_rt.servos.units import load_raw_to_estimate, rad_to_ticks, speed_raw_to_rad_s, ticks_to_rad

log = logging.getLogger(__name__)

STRICT_READ_TIMEOUT_S = 0.1
"""Arming reads (``strict``) retry for at most this long before refusing."""

P2_ALERT = 0x80
P1_ALARM_BITS = {0x20: "overload", 0x04: "overheating", 0x01: "input voltage"}
HW_ERROR_BITS = {0x01: "overload", 0x02: "overheating", 0x04: "input voltage"}


class DynamixelBackend(Backend):
    """Dynamixel servos on one or two U2D2 ports; ``port`` overrides the port of a single-bus config."""

    name = "dynamixel"

    def __init__(self, calibration: Calibration, *, port: str | None = None) -> None:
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
            b.name: DxlBus(b.name, b.port, b.baud, latency_timer_ms(b.port) or DEFAULT_LATENCY_TIMER_MS)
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
        self.stale_reads = np.zeros(n, dtype=np.int64)
        self.retries = 0
        self._tick = 0
        self._health_next = 0
        self._health_due = False
        self._last_read_s = 0.0
        self._xl = {
            bus: [link for link in self.links if link.bus is bus and link.protocol == 2] for bus in self.buses.values()
        }
        self._ax = {
            bus: [link for link in self.links if link.bus is bus and link.protocol == 1] for bus in self.buses.values()
        }

    # -- lifecycle hooks ------------------------------------------------------------------------------
    def _open(self) -> None:
        buses = list(self.buses.values())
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
        self._read_all(strict=True)
        hold = JointCommand(self._position.copy())
        self._write(hold)  # goal = present, so torque-on does not jump
        for bus in self.buses.values():
            if self._xl[bus]:
                reg = self._xl[bus][0].table[Field.TORQUE_ENABLE]
                bus.sync_write2(reg.address, 1, {link.servo_id: 1 for link in self._xl[bus]})
            for link in self._ax[bus]:
                link.write(Field.TORQUE_ENABLE, 1)
        off = [link.label() for link in self.links if not self._torque_is_on(link)]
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
        self._stale_run = np.where(stale, self._stale_run + 1, 0)
        self.stale_reads += stale
        worst = int(np.argmax(self._stale_run))
        if self._stale_run[worst] > self.config.stale_budget_ticks:
            link = self.links[worst]
            raise BackendError(
                f"{link.label()} gave no reply for {self._stale_run[worst]} ticks in a row "
                f"(budget {self.config.stale_budget_ticks}) — check its cable and power"
            )
        self._tick += 1
        self._health_due = self._health_due or self._tick % self.config.health_poll_every_ticks == 0
        budget_s = self.config.read_budget_fraction * self.period_s
        if self._health_due and self._time_left(time.monotonic() - self._last_read_s, budget_s, self.links[0]) > 0:
            self._poll_health()  # postponed to a later tick when this one has used its budget
            self._health_due = False
        return SensorFrame(
            time.monotonic(),
            self._position.copy(),
            self._velocity.copy(),
            self._load.copy(),
            stale,
            voltage_v=self._voltage.copy(),
            temperature_c=self._temperature.copy(),
        )

    def _write(self, command: JointCommand) -> None:
        for bus in self.buses.values():
            goals = {link.servo_id: self._goal_tick(link, command) for link in self._xl[bus]}
            if goals:
                bus.sync_write2(self._xl[bus][0].table[Field.GOAL_POSITION].address, 2, goals)
            for link in self._ax[bus]:
                link.write(Field.GOAL_POSITION, self._goal_tick(link, command))

    def stats(self) -> dict[str, object]:
        return {
            "retries": self.retries,
            "stale_reads": {
                link.joint.name: int(self.stale_reads[link.index])
                for link in self.links
                if self.stale_reads[link.index]
            },
            "transactions": sum(bus.transactions for bus in self.buses.values()),
            "failed_transactions": sum(bus.failures for bus in self.buses.values()),
        }

    # -- helpers ----------------------------------------------------------------------------------------
    def _goal_tick(self, link: ServoLink, command: JointCommand) -> int:
        j = link.joint
        return int(rad_to_ticks(command.position_rad[link.index], j.sign, j.zero_offset_rad))

    def _read_all(self, strict: bool) -> NDArray[np.bool_]:
        """One feedback read of every servo, then retries of the missing ones while the read budget
        allows a whole retry; returns which joints got a fresh reply."""
        start = time.monotonic()
        budget_s = self.config.read_budget_fraction * self.period_s
        fresh = np.zeros(len(self.links), dtype=bool)
        for bus in self.buses.values():
            xl = self._xl[bus]
            if xl:
                replies = bus.sync_read2(self._feedback_address(xl[0]), 6, [link.servo_id for link in xl])
                for link in xl:
                    fresh[link.index] = self._take(link, replies.get(link.servo_id))
            for link in self._ax[bus]:
                fresh[link.index] = self._take(
                    link, bus.read(1, link.servo_id, self._feedback_address(link), 6, flush_late=strict)
                )
        for link in self.links:
            while not fresh[link.index] and (strict or self._time_left(start, budget_s, link) > 0):
                self.retries += 1
                fresh[link.index] = self._take(
                    link,
                    link.bus.read(link.protocol, link.servo_id, self._feedback_address(link), 6, flush_late=strict),
                )
                if strict and not fresh[link.index] and time.monotonic() - start > STRICT_READ_TIMEOUT_S:
                    break
        if strict and not fresh.all():
            missing = ", ".join(link.label() for link in self.links if not fresh[link.index])
            raise BackendError(f"no feedback from {missing}")
        self._last_read_s = time.monotonic() - start
        return fresh

    @staticmethod
    def _feedback_address(link: ServoLink) -> int:
        return link.table[FEEDBACK_BLOCK[0]].address

    @staticmethod
    def _time_left(start: float, budget_s: float, link: ServoLink) -> float:
        """Budget left after one more worst-case read of ``link`` (its timeout)."""
        return budget_s - (time.monotonic() - start) - link.bus.port.timeout_ms(17) / 1000.0

    def _take(self, link: ServoLink, reply: Reply | None) -> bool:
        if reply is None:
            return False
        self._check_alarm(link, reply.error)
        d, j = reply.data, link.joint
        self._position[link.index] = float(ticks_to_rad(d[0] | d[1] << 8, j.sign, j.zero_offset_rad))
        self._velocity[link.index] = speed_raw_to_rad_s(d[2] | d[3] << 8, j.sign)
        self._load[link.index] = load_raw_to_estimate(d[4] | d[5] << 8, j.sign)
        return True

    def _check_alarm(self, link: ServoLink, error: int) -> None:
        if link.protocol == 2 and error & P2_ALERT:
            reg = link.table[Field.HARDWARE_ERROR_STATUS]
            status = link.bus.read(2, link.servo_id, reg.address, 1, flush_late=False)
            bits = status.data[0] if status is not None else 0
            names = [name for bit, name in HW_ERROR_BITS.items() if bits & bit] or ["unknown"]
            raise BackendError(
                f"{link.label()} raised an alarm: {', '.join(names)} (hardware error status {bits:#04x}); it has "
                "turned its torque off — find the cause, then reboot or power-cycle the servo"
            )
        alarms = [name for bit, name in P1_ALARM_BITS.items() if link.protocol == 1 and error & bit]
        if alarms:
            raise BackendError(f"{link.label()} raised an alarm: {', '.join(alarms)} (error byte {error:#04x})")

    def _torque_is_on(self, link: ServoLink) -> bool:
        return read_value(link, Field.TORQUE_ENABLE) == 1

    def _poll_health(self) -> None:
        link = self.links[self._health_next % len(self.links)]
        self._health_next += 1
        start = link.table[Field.PRESENT_VOLTAGE].address
        length = 6 if link.protocol == 2 else 2  # XL-320: 45..50 ends at the hardware error status
        reply = link.bus.read(link.protocol, link.servo_id, start, length, flush_late=False)
        if reply is None:
            return
        self._voltage[link.index] = reply.data[0] * 0.1
        self._temperature[link.index] = float(reply.data[1])
        self._check_alarm(link, reply.error | (P2_ALERT if link.protocol == 2 and reply.data[-1] else 0))
