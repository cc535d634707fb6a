"""One emulated servo: control-table memory with the rules the real firmware applies.

Error reporting (documented choices where the e-Manual is silent):

======================================  ==========================  =========================
situation                               Protocol 2.0 (XL-320)       Protocol 1.0 (AX-12A)
======================================  ==========================  =========================
address/length past the table           4 data range                bit 3 range
write to a read-only or undefined byte  7 access                    bit 3 range
write that splits a multi-byte register 5 data length               accepted byte-wise
value outside the register's limits     6 data limit                bit 3 range
goal outside CW/CCW angle limits        6 data limit                bit 1 angle limit (ignored)
EEPROM write while torque is on         7 access                    allowed (unless LOCK = 1:
                                                                    bit 3 range)
unsupported instruction                 2 instruction               bit 6 instruction
alarm active (shutdown)                 alert bit 7 on every reply  bit 5/2/0 on every reply
======================================  ==========================  =========================

Alarms (overload, overheating, input voltage) that the Shutdown register selects turn torque off
and set Torque Limit to 0; on the XL-320 only a reboot clears them, on the AX-12A writing a
non-zero Torque Limit does once the condition is gone.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from salamander_rt.servos.protocol import protocol1 as p1
from salamander_rt.servos.protocol import protocol2 as p2
from salamander_rt.servos.protocol.alarms import PROTOCOL1_BITS, Alarm
from salamander_rt.servos.tables import Area, ControlTable, Field, Register
from salamander_rt.servos.units import baud_from_register, voltage_raw_to_v

P1Error = p1.ErrorBit
P2Error = p2.ErrorCode
P2_ALERT = p2.ALERT_BIT


_AX_SHUTDOWN_BITS = {Alarm.OVERLOAD: 1 << 5, Alarm.OVERHEATING: 1 << 2, Alarm.INPUT_VOLTAGE: 1 << 0}


@dataclass
class ServoJournal:
    """What the servo was told, for tests to check afterwards."""

    torque_ever_enabled: bool = False
    torque_enable_writes: int = 0
    torque_disable_writes: int = 0
    goal_writes: int = 0
    eeprom_writes: list[str] = field(default_factory=list)
    alarms: list[str] = field(default_factory=list)
    writes: list[str] = field(default_factory=list)
    """Every register write but goal positions, in order, as ``NAME=value``."""
    temperature_reads: int = 0
    """Reads that covered Present Temperature (the host's health poll)."""
    brown_outs: int = 0
    """Resets by a supply drop-out (:meth:`EmulatedServo.brown_out`)."""


class EmulatedServo:
    """Memory and rules of one servo; ``read``/``write`` return the protocol's error code."""

    def __init__(self, table: ControlTable, servo_id: int, firmware: int = 30) -> None:
        self.table = table
        self.protocol = table.protocol
        self.firmware = firmware
        self.memory = bytearray(table.size)
        self.journal = ServoJournal()
        self._temperature_address = table[Field.PRESENT_TEMPERATURE].address
        self._goal_register = table[Field.GOAL_POSITION]
        self._goal_address = self._goal_register.address
        assert self._goal_register.size == 2, "goal positions are 2 bytes on every model here"
        self._angle_limits = (table[Field.CW_ANGLE_LIMIT], table[Field.CCW_ANGLE_LIMIT])
        """Looked up once: every goal write checks them (the table is fixed; the memory is read each time)."""
        self.alarm = Alarm(0)
        self.voltage_v = 7.4 if table.protocol == 2 else 12.0
        self.temperature_c = 30.0
        self._registered: tuple[int, bytes] | None = None
        self.connected = True
        """False while the servo is not plugged into the bus (the emulator's one-at-a-time mode)."""
        self.powered = True
        """False while it boots after a brown-out (:meth:`brown_out`): it neither hears nor answers."""
        self.factory_reset(keep_id=False)
        self.set(Field.ID, servo_id)

    # -- raw access (no rules) ------------------------------------------------------------------
    def get(self, name: Field) -> int:
        return self._value(self.table[name])

    def _value(self, reg: Register) -> int:
        return int.from_bytes(self.memory[reg.address : reg.address + reg.size], "little")

    @property
    def goal_ticks(self) -> int:
        """The Goal Position register (read every tick: no table lookup)."""
        return self._value(self._goal_register)

    def set(self, name: Field, value: int) -> None:
        reg = self.table[name]
        self.memory[reg.address : reg.address + reg.size] = int(value).to_bytes(reg.size, "little")

    @property
    def servo_id(self) -> int:
        return self.get(Field.ID)

    @property
    def baud_hz(self) -> float:
        """The line speed the servo listens at, from its Baud Rate register."""
        return baud_from_register(self.table.model, self.get(Field.BAUD_RATE))

    @property
    def torque_enabled(self) -> bool:
        return self.get(Field.TORQUE_ENABLE) == 1

    @property
    def status_return_level(self) -> int:
        return self.get(Field.STATUS_RETURN_LEVEL)

    @property
    def return_delay_s(self) -> float:
        return self.get(Field.RETURN_DELAY_TIME) * 2e-6

    # -- lifecycle ----------------------------------------------------------------------------------
    def factory_reset(self, keep_id: bool = True, keep_baud: bool = False) -> None:
        servo_id = self.get(Field.ID)
        baud = self.get(Field.BAUD_RATE)
        for name, reg in self.table.registers.items():
            self.set(name, reg.default if reg.default is not None else 0)
        self.set(Field.FIRMWARE_VERSION, self.firmware)
        self.set(Field.GOAL_POSITION, 512)
        self.set(Field.PRESENT_POSITION, 512)
        self.set(Field.TORQUE_LIMIT, self.get(Field.MAX_TORQUE))
        if keep_id:
            self.set(Field.ID, servo_id)
        if keep_baud:
            self.set(Field.BAUD_RATE, baud)
        self.alarm = Alarm(0)
        self.refresh_sensors()

    def reboot(self) -> None:
        """RAM back to defaults (torque off), alarms cleared; EEPROM kept."""
        present = self.get(Field.PRESENT_POSITION)
        for name, reg in self.table.registers.items():
            if reg.area is Area.RAM and reg.default is not None:
                self.set(name, reg.default)
        self.set(Field.TORQUE_LIMIT, self.get(Field.MAX_TORQUE))
        self.set(Field.GOAL_POSITION, present)
        self.alarm = Alarm(0)
        self.refresh_sensors()

    def brown_out(self) -> None:
        """The supply dropped out: the servo resets (:meth:`reboot`: torque off, RAM at its defaults) and is
        unpowered until the caller sets :attr:`powered` again (its boot time)."""
        self.reboot()
        self.powered = False
        self.journal.brown_outs += 1

    # -- the rules ------------------------------------------------------------------------------------
    def read(self, address: int, length: int) -> tuple[int, bytes]:
        if length < 1 or address < 0 or address + length > self.table.size:
            return self._range_error(), b""
        self.refresh_sensors()
        self.journal.temperature_reads += address <= self._temperature_address < address + length
        return self.status_error(), bytes(self.memory[address : address + length])

    def write(self, address: int, data: bytes) -> int:
        """Apply a write (all or nothing); return the error for the status packet."""
        error = self.check_write(address, data)
        if error:
            return error
        self._apply(address, data)
        return self.status_error()

    def check_write(self, address: int, data: bytes) -> int:
        if not data or address < 0 or address + len(data) > self.table.size:
            return self._range_error()
        end = address + len(data)
        pos = address
        while pos < end:
            name = self.table.covering(pos)
            if name is None:
                return P2Error.ACCESS if self.protocol == 2 else P1Error.RANGE
            reg = self.table[name]
            if not reg.writable:
                return P2Error.ACCESS if self.protocol == 2 else P1Error.RANGE
            if reg.area is Area.EEPROM and self._eeprom_locked():
                return P2Error.ACCESS if self.protocol == 2 else P1Error.RANGE
            whole = pos == reg.address and reg.address + reg.size <= end
            if not whole:
                if self.protocol == 2:
                    return P2Error.DATA_LENGTH
                pos += 1
                continue
            value = int.from_bytes(data[pos - address : pos - address + reg.size], "little")
            error = self._goal_error(value) if name is Field.GOAL_POSITION else self._value_error(reg, value)
            if error:
                return error
            pos += reg.size
        return 0

    def write_goal(self, tick: int) -> int:
        """A Goal Position write under the same rules as :meth:`write` of its bytes (the register's range,
        the angle limits), without walking the table: the loop writes one goal per servo every tick."""
        error = self._goal_error(tick)
        if error:
            return error
        address = self._goal_address
        self.memory[address : address + 2] = tick.to_bytes(2, "little")
        self.journal.goal_writes += 1
        return self.status_error()

    def _value_error(self, reg: Register, value: int) -> int:
        if not reg.minimum <= value <= reg.maximum:
            return P2Error.DATA_LIMIT if self.protocol == 2 else P1Error.RANGE
        return 0

    def _goal_error(self, tick: int) -> int:
        error = self._value_error(self._goal_register, tick)
        if not error and not self._within_angle_limits(tick):
            return P2Error.DATA_LIMIT if self.protocol == 2 else P1Error.ANGLE_LIMIT
        return error

    def reg_write(self, address: int, data: bytes) -> int:
        error = self.check_write(address, data)
        if not error:
            self._registered = (address, bytes(data))
            self.set(Field.REGISTERED, 1)
        return error or self.status_error()

    def action(self) -> None:
        if self._registered is not None:
            address, data = self._registered
            self._registered = None
            self.set(Field.REGISTERED, 0)
            self._apply(address, data)

    def raise_alarm(self, alarm: Alarm) -> None:
        """A hardware alarm; if the Shutdown register selects it, torque goes off and the limit to 0."""
        self.alarm |= alarm
        self.journal.alarms.append(alarm.name or str(int(alarm)))
        if self.protocol == 2:
            self.set(Field.HARDWARE_ERROR_STATUS, int(self.alarm))
        if self._shutdown_selects(alarm):
            self.set(Field.TORQUE_ENABLE, 0)
            self.set(Field.TORQUE_LIMIT, 0)

    def set_supply_voltage(self, voltage_v: float) -> None:
        """A supply change; outside the voltage limits it raises the input-voltage alarm."""
        self.voltage_v = voltage_v
        low = voltage_raw_to_v(self.get(Field.MIN_VOLTAGE_LIMIT))
        high = voltage_raw_to_v(self.get(Field.MAX_VOLTAGE_LIMIT))
        if not low <= voltage_v <= high:
            self.raise_alarm(Alarm.INPUT_VOLTAGE)
        self.refresh_sensors()

    def status_error(self) -> int:
        """The error byte every status packet carries while an alarm is active."""
        if self.protocol == 2:
            return P2_ALERT if self.alarm else 0
        if not self.alarm:
            return 0
        bits = 0
        for alarm, bit in PROTOCOL1_BITS.items():
            if self.alarm & alarm:
                bits |= bit
        return bits

    def instruction_error(self) -> int:
        return P2Error.INSTRUCTION if self.protocol == 2 else P1Error.INSTRUCTION

    # -- internals --------------------------------------------------------------------------------------
    def _apply(self, address: int, data: bytes) -> None:
        end = address + len(data)
        before_torque = self.torque_enabled
        self.memory[address:end] = data
        for name in self.table.fields_in(address, end):
            self._on_written(name, before_torque)

    def _on_written(self, name: Field, torque_was_on: bool) -> None:
        reg = self.table[name]
        if name is not Field.GOAL_POSITION:
            self.journal.writes.append(f"{name.name}={self.get(name)}")
        if reg.area is Area.EEPROM:
            self.journal.eeprom_writes.append(name.name)
        if name is Field.TORQUE_ENABLE:
            if self.torque_enabled:
                if self.alarm and self._shutdown_selects(self.alarm):
                    self.set(Field.TORQUE_ENABLE, 0)  # a latched alarm keeps torque off
                else:
                    self.journal.torque_ever_enabled = True
                    self.journal.torque_enable_writes += 1
            else:
                self.journal.torque_disable_writes += 1
        elif name is Field.GOAL_POSITION:
            self.journal.goal_writes += 1
        elif name is Field.TORQUE_LIMIT and self.protocol == 1 and self.get(Field.TORQUE_LIMIT) > 0:
            self.alarm = Alarm(0)  # AX-12A: a non-zero torque limit clears a past shutdown

    def _eeprom_locked(self) -> bool:
        if self.protocol == 2:
            return self.torque_enabled
        return Field.LOCK in self.table and self.get(Field.LOCK) == 1

    def _within_angle_limits(self, tick: int) -> bool:
        cw, ccw = self._value(self._angle_limits[0]), self._value(self._angle_limits[1])
        if cw == 0 and ccw == 0:  # wheel mode: goal position is not used
            return True
        return cw <= tick <= ccw

    def _shutdown_selects(self, alarm: Alarm) -> bool:
        shutdown = self.get(Field.SHUTDOWN)
        if self.protocol == 2:
            return bool(shutdown & int(alarm))
        return any(shutdown & bit for a, bit in _AX_SHUTDOWN_BITS.items() if alarm & a)

    def _range_error(self) -> int:
        return P2Error.DATA_RANGE if self.protocol == 2 else P1Error.RANGE

    def refresh_sensors(self) -> None:
        """Present Voltage and Present Temperature from :attr:`voltage_v` and :attr:`temperature_c`."""
        self.set(Field.PRESENT_VOLTAGE, max(0, min(255, round(self.voltage_v * 10))))
        self.set(Field.PRESENT_TEMPERATURE, max(0, min(255, round(self.temperature_c))))
