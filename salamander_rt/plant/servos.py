"""The plant's servos as the bus sees them: each joint's control table (:mod:`.firmware`, the register
rules and alarms) wired to the :class:`~.robot.PlantRobot`'s physics.

- :meth:`PlantServos.written`: the host wrote a servo's registers (or it rebooted) → the laws' inputs
  (goal, torque enable, Torque Limit, Punch, P/I/D, compliance margins and slopes) follow the table.
- :meth:`PlantServos.refresh`: before a read → Present Position (the firmware's own reading), Present
  Speed (quantised), Present Load (the applied PWM), Present Voltage (the sagging rail) and Present
  Temperature (the winding) from the physics; the firmware's alarms fire from them as its registers
  say: above the Temperature Limit the overheating alarm, outside the Min/Max Voltage Limit the input
  voltage alarm, each once per episode (edge), torque off if the Shutdown register selects it.

Both the emulator (behind the pty, in wall-clock time) and the lock-step ``plant`` backend (in
simulated time) use this, so the registers act on the plant the same way in both.
"""

from __future__ import annotations

import math
import struct
from typing import Any

from salamander_rt.plant.firmware import EmulatedServo
from salamander_rt.plant.robot import PlantRobot
from salamander_rt.servos.protocol.alarms import Alarm
from salamander_rt.servos.tables import Field
from salamander_rt.servos.units import voltage_raw_to_v

SENSOR_EVERY_S = 0.05
"""Voltage, temperature and the alarms they raise are refreshed this often (plant time)."""

_FEEDBACK = struct.Struct("<HHH")


class PlantServos:
    """``servos`` (joint name, control table) on ``robot``; the tables' goals start at the robot's rest."""

    def __init__(self, robot: PlantRobot, servos: list[tuple[str, EmulatedServo]]) -> None:
        self.robot = robot
        self.servos = servos
        self._index = {id(servo): robot.joint_names.index(name) for name, servo in servos}
        self._by_joint = [(self._index[id(servo)], servo) for _, servo in servos]
        self._refreshed_at_step = -1
        self._sensors_at_s = -math.inf
        self._feedback = []
        """``(joint index, servo, its memory slice)`` of Present Position, Speed and Load (contiguous on
        both models: 6 bytes)."""
        self._moving: dict[int, int] = {}
        self._law_fields = {id(servo): self._law_spans(servo) for _, servo in servos}
        """Per servo: (the laws' register list, the register's memory span) for every register a law reads:
        the goals are written every tick, so :meth:`written` reads memory directly, not field by field."""
        for i, servo in self._by_joint:
            start = servo.table[Field.PRESENT_POSITION].address
            assert servo.table[Field.PRESENT_LOAD].address == start + 4, "the feedback block is contiguous"
            self._feedback.append((i, servo, slice(start, start + 6)))
            self._moving[id(servo)] = servo.table[Field.MOVING].address
        self._health = [
            (i, servo, (servo.table[Field.PRESENT_VOLTAGE].address, servo.table[Field.PRESENT_TEMPERATURE].address))
            for i, servo in self._by_joint
        ]
        self.alarms: list[tuple[float, str, str]] = []
        """``(plant time, joint, alarm)`` of every alarm the physics raised, in order."""
        self.max_temperature_c = list(robot.temperature_c)
        self.min_voltage_v = list(robot.servo_voltage_v)
        rest = robot.ticks_of(robot.rest_rad)
        for i, servo in self._by_joint:
            servo.set(Field.GOAL_POSITION, rest[i])
            servo.set(Field.PRESENT_POSITION, rest[i])
            self.written(servo)

    def _law_spans(self, servo: EmulatedServo) -> list[tuple[list[Any], int, int]]:
        registers = self.robot.registers
        fields: list[tuple[list[Any], Field]] = [
            (registers.goal_ticks, Field.GOAL_POSITION),
            (registers.torque_enabled, Field.TORQUE_ENABLE),
            (registers.torque_limit, Field.TORQUE_LIMIT),
            (registers.punch, Field.PUNCH),
        ]
        if Field.P_GAIN in servo.table:
            fields += [(registers.p_gain, Field.P_GAIN), (registers.i_gain, Field.I_GAIN)]
            fields += [(registers.d_gain, Field.D_GAIN)]
        if Field.CW_COMPLIANCE_MARGIN in servo.table:
            fields += [(registers.cw_margin, Field.CW_COMPLIANCE_MARGIN)]
            fields += [(registers.ccw_margin, Field.CCW_COMPLIANCE_MARGIN)]
            fields += [(registers.cw_slope, Field.CW_COMPLIANCE_SLOPE)]
            fields += [(registers.ccw_slope, Field.CCW_COMPLIANCE_SLOPE)]
        spans = []
        for column, name in fields:
            reg = servo.table[name]
            spans.append((column, reg.address, reg.address + reg.size))
        return spans

    def written(self, servo: EmulatedServo) -> None:
        """``servo``'s registers changed (a write, an action, a reboot, a shutdown): the law follows."""
        i = self._index.get(id(servo))
        if i is None:
            return
        memory = servo.memory
        for column, start, end in self._law_fields[id(servo)]:
            column[i] = int.from_bytes(memory[start:end], "little")
        torque = self.robot.registers.torque_enabled
        torque[i] = torque[i] == 1

    def goal_written(self, servo: EmulatedServo) -> None:
        """``servo``'s Goal Position alone changed (:meth:`EmulatedServo.write_goal`, every tick): only
        the goal follows (what :meth:`written` would find, without re-reading the other registers)."""
        i = self._index.get(id(servo))
        if i is not None:
            self.robot.registers.goal_ticks[i] = servo.goal_ticks

    def step(self, count: int) -> None:
        """``count`` physics steps."""
        self.robot.step(count)

    def refresh(self) -> None:
        """Present values from the physics (skipped if no step since the last): the feedback block
        (position, speed, load) every time; voltage, temperature and the firmware's alarms at most every
        :data:`SENSOR_EVERY_S` of plant time (the windings change over minutes, a health poll reads them
        every tens of ms)."""
        robot = self.robot
        if self._refreshed_at_step == robot.steps:
            return
        self._refreshed_at_step = robot.steps
        position, speed, load = robot.present_registers()
        for i, servo, block in self._feedback:
            servo.memory[block] = _FEEDBACK.pack(position[i], speed[i], load[i])
            servo.memory[self._moving[id(servo)]] = 1 if speed[i] & 0x3FF else 0
        if robot.time_s - self._sensors_at_s < SENSOR_EVERY_S:
            return
        self._sensors_at_s = robot.time_s
        volts, temps = robot.servo_voltage_v, robot.temperature_c
        for i, servo in self._by_joint:
            servo.voltage_v, servo.temperature_c = volts[i], temps[i]
            if temps[i] > self.max_temperature_c[i]:
                self.max_temperature_c[i] = temps[i]
            if volts[i] < self.min_voltage_v[i]:
                self.min_voltage_v[i] = volts[i]
            self._alarms(i, servo)
            servo.refresh_sensors()

    def feedback(self) -> list[tuple[int, int, int]]:
        """Present Position, Speed and Load as the control tables hold them now, joint-table order (what a
        read of the feedback block returns, without the wire)."""
        out: list[tuple[int, int, int]] = [(0, 0, 0)] * len(self._feedback)
        for i, servo, block in self._feedback:
            out[i] = _FEEDBACK.unpack_from(servo.memory, block.start)
        return out

    def health(self) -> tuple[list[int], list[int]]:
        """Present Voltage (0.1 V) and Present Temperature (°C) registers, joint-table order."""
        volts, temps = [0] * len(self._feedback), [0] * len(self._feedback)
        for i, servo, address in self._health:
            volts[i], temps[i] = servo.memory[address[0]], servo.memory[address[1]]
        return volts, temps

    def _alarms(self, i: int, servo: EmulatedServo) -> None:
        found = Alarm(0)
        if servo.temperature_c > servo.get(Field.TEMPERATURE_LIMIT) and not servo.alarm & Alarm.OVERHEATING:
            found |= Alarm.OVERHEATING
        low = voltage_raw_to_v(servo.get(Field.MIN_VOLTAGE_LIMIT))
        high = voltage_raw_to_v(servo.get(Field.MAX_VOLTAGE_LIMIT))
        if not low <= servo.voltage_v <= high and not servo.alarm & Alarm.INPUT_VOLTAGE:
            found |= Alarm.INPUT_VOLTAGE
        for alarm in (Alarm.OVERHEATING, Alarm.INPUT_VOLTAGE):
            if found & alarm:
                servo.raise_alarm(alarm)
                self.alarms.append((self.robot.time_s, self.robot.joint_names[i], alarm.label))
        if found:
            self.written(servo)  # a shutdown turned torque off and the limit to 0

    def summary(self) -> dict[str, object]:
        """What the plant did, for the emulator's journal and the backend's stats."""
        return {
            "plant_time_s": self.robot.time_s,
            "engine": self.robot.plant.engine.name,
            "max_temperature_c": {self.robot.joint_names[i]: round(t, 2) for i, t in enumerate(self.max_temperature_c)},
            "min_voltage_v": {self.robot.joint_names[i]: round(v, 3) for i, v in enumerate(self.min_voltage_v)},
            "alarms": [{"time_s": round(t, 3), "joint": j, "alarm": a} for t, j, a in self.alarms],
        }
