"""The ``plant`` backend: the stand-in for the physical robot (:mod:`salamander_rt.plant`) in lock-step
with the control loop, for evaluation on a robot that is not the twin (``run --backend plant --plant
FILE``, ``eval --plant FILE``): hundreds of episodes in minutes, where the emulator needs real time.

The loop talks to the servos' own control tables (:mod:`salamander_rt.plant.firmware`, the register
rules and alarms), as the ``dynamixel`` backend does through the wire, without the wire: each
:meth:`write` writes the goal registers (the firmware applies its angle limits) and advances the plant
by one control period; each :meth:`read` takes the present registers and decodes them with the same
unit conversions (``servos/units.py``), so the loop sees position with the potentiometer's noise and
the tick's quantisation, the speed register's steps and the PWM as load. An alarm the plant's firmware
raises (over-temperature, input voltage) ends the run as on the robot (:class:`BackendError`). There
is no bus: replies are never missing or late (the emulator is for that).

Arming writes what the ``dynamixel`` backend's arming writes that acts on the plant: the Torque Limit
of ``[dynamixel] torque_limit``. The torso pose comes from the plant's motion capture (Motive's
latency, noise and dropouts in simulated time); :meth:`truth_pose` is the body's own, for metrics.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from salamander_rt.backends.base import Backend
from salamander_rt.config.calibration import Calibration
from salamander_rt.config.names import SPINE_JOINT
from salamander_rt.core.errors import BackendError, ServoAlarm
from salamander_rt.core.frames import JointCommand, MocapPose, SensorFrame
from salamander_rt.mocap.base import MocapSource
from salamander_rt.plant.config import PlantConfig
from salamander_rt.plant.firmware import EmulatedServo
from salamander_rt.plant.mocap import MotiveStream
from salamander_rt.plant.robot import PlantRobot
from salamander_rt.plant.servos import PlantServos
from salamander_rt.servos.protocol.alarms import Alarm, labels
from salamander_rt.servos.specs import MAX_TORQUE_UNITS
from salamander_rt.servos.tables import TABLES, Field
from salamander_rt.servos.units import VOLTS_PER_UNIT, FeedbackDecoder, TickEncoder


class PlantMocapSource(MocapSource):
    """The plant's torso as Motive streams it, in the plant's simulated time: the latest frame delivered
    by now (its capture stamp, its pose, tracking valid or not), ``None`` before the first."""

    def __init__(self, robot: PlantRobot, stream: MotiveStream, body: str = "torso") -> None:
        self.robot = robot
        self.stream = stream
        self.body = body
        self._latest: MocapPose | None = None

    def latest(self) -> MocapPose | None:
        frames = self.stream.poll(self.robot.time_s, self._pose)
        if frames:
            frame = frames[-1]
            self._latest = MocapPose(
                self.body,
                frame.capture_s,
                np.array(frame.position_m),
                np.array(frame.quaternion_wxyz),
                valid=frame.valid,
            )
        return self._latest

    def _pose(self, _capture_s: float) -> tuple[list[float], list[float]]:
        position, quaternion = self.robot.engine.mocap_pose()
        return position.tolist(), quaternion.tolist()


class PlantBackend(Backend):
    """The plant of ``plant`` as a backend (lock-step). ``spine_locked``: the 8-joint robot; ``seed`` draws
    the initial joint angles within ``±initial_noise_rad`` of rest and the heading within
    ``±initial_yaw_noise_rad`` (and seeds the plant's sensor noise and mocap); ``robot`` reuses a built
    plant (an evaluation opens one backend per episode)."""

    name = "plant"
    supports_lockstep = True

    def __init__(
        self,
        calibration: Calibration,
        *,
        plant: PlantConfig,
        spine_locked: bool = False,
        seed: int = 0,
        initial_noise_rad: float = 0.02,
        initial_yaw_noise_rad: float = 0.0,
        robot: PlantRobot | None = None,
    ) -> None:
        super().__init__(calibration)
        joints = calibration.robot.joints
        self.plant = plant
        self.robot = robot if robot is not None else PlantRobot(calibration, plant, seed=seed)
        self.memories = [(j.name, EmulatedServo(TABLES[j.servo.name], j.servo_id)) for j in joints]
        self.servos = PlantServos(self.robot, self.memories)
        period, step = calibration.robot.control_period_s, self.robot.timestep_s
        self.substeps = round(period / step)
        if self.substeps < 1 or abs(self.substeps * step - period) > 1e-9:
            raise BackendError(
                f"control period {period:g} s is not a multiple of the plant's physics step {step:g} s; change "
                "robot.control_rate_hz or the plant file's [engine] timestep_s"
            )
        self.spine_locked = spine_locked
        self._sign = np.array([j.sign for j in joints], dtype=np.float64)
        self._offset = np.array([j.zero_offset_rad for j in joints])
        self._decoder = FeedbackDecoder(self._sign, self._offset)
        self._encoder = TickEncoder(self._sign, self._offset)
        self._rest = np.array([j.rest_rad for j in joints])
        self._spine = self.joint_names.index(SPINE_JOINT)
        self._torque_limit = round(calibration.robot.dynamixel.torque_limit * MAX_TORQUE_UNITS)
        self._rng = np.random.default_rng(seed)
        self._seed = seed
        self.initial_noise_rad = initial_noise_rad
        self.initial_yaw_noise_rad = initial_yaw_noise_rad
        self._never_stale = np.zeros(len(joints), dtype=bool)
        self._never_stale.flags.writeable = False
        self._mocap = PlantMocapSource(self.robot, MotiveStream(plant.mocap, seed))

    # -- lifecycle -----------------------------------------------------------------------------------
    def _open(self) -> None:
        noise = self._rng.uniform(-self.initial_noise_rad, self.initial_noise_rad, size=self._rest.shape)
        if self.spine_locked:
            noise[self._spine] = 0.0
        yaw = float(self._rng.uniform(-self.initial_yaw_noise_rad, self.initial_yaw_noise_rad))
        self.robot.engine.set_spine_locked(self.spine_locked or self.plant.engine.spine_locked)
        self.robot.reset(self._rest + noise, yaw_rad=yaw, seed=self._seed)
        self._mocap.stream = MotiveStream(self.plant.mocap, self._seed, self.robot.time_s)
        self._mocap._latest = None
        for _, servo in self.memories:
            servo.reboot()  # power-on RAM: torque off, the firmware's default gains
            self._write_register(servo, Field.TORQUE_LIMIT, self._torque_limit)
        self.servos.refresh()

    def _enable_torque(self) -> None:
        position = self._present()[0]
        self._write_goals(position)  # goal = present, so torque-on does not jump
        for _, servo in self.memories:
            self._write_register(servo, Field.TORQUE_ENABLE, 1)
        off = [name for name, servo in self.memories if not servo.torque_enabled]
        if off:
            raise BackendError(f"torque did not turn on for {', '.join(off)}: a servo alarm is latched")

    def _disable_torque(self) -> None:
        for _, servo in self.memories:
            self._write_register(servo, Field.TORQUE_ENABLE, 0)

    def _close(self) -> None:
        pass

    # -- per tick ----------------------------------------------------------------------------------------
    def _read(self) -> SensorFrame:
        position, velocity, load = self._present()
        volts, temps = self.servos.health()
        voltage = np.array(volts, dtype=np.float64) * VOLTS_PER_UNIT
        temperature = np.array(temps, dtype=np.float64)
        self._check_alarms()
        return SensorFrame(
            self.robot.time_s, position, velocity, load, self._never_stale, voltage_v=voltage, temperature_c=temperature
        )

    def _write(self, command: JointCommand) -> None:
        self._write_goals(command.position_rad)
        self.servos.step(self.substeps)

    # -- the registers -----------------------------------------------------------------------------------
    def _present(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        self.servos.refresh()
        return self._decoder.decode(self.servos.feedback())

    def _write_goals(self, goal_rad: NDArray[np.float64]) -> None:
        ticks = self._encoder.ticks(goal_rad.tolist())
        written = self.servos.goal_written
        for (_, servo), tick in zip(self.memories, ticks, strict=True):
            servo.write_goal(tick)  # the firmware's goal rules (a goal past an angle limit is refused)
            written(servo)

    def _write_register(self, servo: EmulatedServo, name: Field, value: int) -> None:
        reg = servo.table[name]
        servo.write(reg.address, int(value).to_bytes(reg.size, "little"))  # the firmware's rules apply
        self.servos.written(servo)

    def _check_alarms(self) -> None:
        for name, servo in self.memories:
            if servo.alarm:
                where = f"servo {servo.servo_id} ({name}, {servo.table.model}) on the plant"
                raise ServoAlarm(
                    f"{where} raised an alarm: {', '.join(labels(Alarm(servo.alarm)))}",
                    "torque is off as its Shutdown register says — find the cause (heat, supply), then reboot "
                    "the servo",
                )

    # -- what else the plant offers ------------------------------------------------------------------
    def mocap(self) -> MocapSource:
        return self._mocap

    def truth_pose(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The tracked pivot and orientation as they are (no Motive latency, noise or dropout)."""
        return self.robot.engine.mocap_pose()

    def stats(self) -> dict[str, object]:
        return self.servos.summary()
