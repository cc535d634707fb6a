"""The plant's robot: nine servos (firmware law, DC motor, friction, supply rail, winding) on one body.

One :meth:`PlantRobot.step` is one physics step, in this order::

    present  = sensing.position_ticks(output angle)        the firmware's own reading (ADC noise)
    duty     = laws.duty(registers, present)               compliance / PID → PWM, capped by Torque Limit
    volts    = supply.solve(duty, motor speed)             each rail's terminal voltage (sags with current)
    drive    = motors.evaluate(duty, volts, motor speed)   drive torque, back-EMF damping, current, i²R
    budget   = friction(motor speed, τ motor, τ external)   BAM's budget (τ external: the play's stops)
    engine.step(drive, damping, budget)                    the body and the ground integrate one step

and every :data:`THERMAL_EVERY_STEPS` steps the windings integrate the copper loss of those steps and
the motors derate. Duties are in the servo's tick direction (+ = towards higher ticks); the joint frame
is the joint's calibration ``sign`` times that, as on the real robot.

:class:`PlantRobot` knows registers only as :class:`~salamander_rt.plant.servo_law.LawRegisters` (the
laws' inputs) and reports what the sensors would: :meth:`present_registers`. The servos' control
tables and their rules (alarms, Shutdown) are :mod:`.firmware`'s; :mod:`.servos` ties the two.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from salamander_rt.config.calibration import Calibration
from salamander_rt.plant.config import PlantConfig
from salamander_rt.plant.engine import BodyEngine
from salamander_rt.plant.friction import FrictionBank
from salamander_rt.plant.motor import MotorBank
from salamander_rt.plant.sensing import ServoSensing
from salamander_rt.plant.servo_law import FirmwareLaws, LawRegisters
from salamander_rt.plant.supply import SupplyBank
from salamander_rt.plant.thermal import ThermalBank
from salamander_rt.servos.units import rad_to_ticks

if TYPE_CHECKING:
    from salamander_rt.sim.terrain import TerrainPreset

THERMAL_EVERY_STEPS = 10
"""The windings integrate the copper loss every this many physics steps (10 ms at 1 ms): their time
constants are minutes, the loss is averaged over the steps, so nothing is lost by not doing it each step."""


def make_engine(calibration: Calibration, plant: PlantConfig, terrain: TerrainPreset | None = None) -> BodyEngine:
    """The body engine the plant file names, with each servo's play and rotor inertia."""
    models = [j.servo.name for j in calibration.robot.joints]
    backlash = np.array([math.radians(plant.servos[m].backlash_deg) for m in models])
    armature = np.array([plant.servos[m].motor.armature_kgm2 for m in models])
    engine = plant.engine
    if engine.name == "bullet":
        if terrain is not None:
            from salamander_rt.core.errors import ConfigError

            raise ConfigError(str(plant.source), "engine.name", "the Bullet body has flat ground only; use mujoco")
        from salamander_rt.plant.engine_bullet import BulletBody

        return BulletBody(
            calibration,
            timestep_s=engine.timestep_s,
            solver_iterations=engine.solver_iterations,
            floor_friction=engine.floor_friction,
            foot_friction=engine.foot_friction,
            backlash_rad=backlash,
            armature_kgm2=armature,
        )
    from salamander_rt.plant.engine_mujoco import MuJoCoBody

    return MuJoCoBody(
        calibration,
        timestep_s=engine.timestep_s,
        floor_friction=engine.floor_friction,
        foot_friction=engine.foot_friction,
        backlash_rad=backlash,
        armature_kgm2=armature,
        terrain=terrain,
    )


class PlantRobot:
    """The robot of ``plant`` with the joints of ``calibration`` (their sign and zero offset say how the
    potentiometers are mounted: the emulator passes its own truth here), seeded sensor noise."""

    def __init__(
        self,
        calibration: Calibration,
        plant: PlantConfig,
        *,
        seed: int = 0,
        terrain: TerrainPreset | None = None,
        engine: BodyEngine | None = None,
    ) -> None:
        joints = calibration.robot.joints
        self.plant = plant
        self.joint_names = tuple(j.name for j in joints)
        self.models = tuple(j.servo.name for j in joints)
        servos = [plant.servos[m] for m in self.models]
        self.engine = engine if engine is not None else make_engine(calibration, plant, terrain)
        if plant.engine.spine_locked:
            self.engine.set_spine_locked(True)
        self.timestep_s = self.engine.timestep_s
        self.sign = [float(j.sign) for j in joints]
        self._sign = np.array(self.sign)
        self._offset = np.array([j.zero_offset_rad for j in joints])
        self.rest_rad = np.array([j.rest_rad for j in joints])
        self.laws = FirmwareLaws([s.law for s in servos], [s.error_gain for s in servos])
        self.registers = LawRegisters.defaults(self.laws.laws, self.ticks_of(self.rest_rad))
        self.motors = MotorBank([s.motor for s in servos], [s.temperature_derating for s in servos])
        self.friction = FrictionBank([s.friction for s in servos])
        rail_models = list(dict.fromkeys(self.models))
        self.rail_models = tuple(rail_models)
        self.supply = SupplyBank([plant.supply[m] for m in rail_models], [rail_models.index(m) for m in self.models])
        self.thermal = ThermalBank([s.thermal for s in servos], plant.ambient_c, [s.thermal_enabled for s in servos])
        self.sensing = ServoSensing(
            self._sign, self._offset, [s.position_noise_ticks for s in servos], np.random.default_rng(seed)
        )
        n = len(joints)
        self.duty = [0.0] * n
        """The last step's PWM duties, tick direction (what Present Load reports)."""
        self.present_ticks = self.ticks_of(self.rest_rad)
        """The firmware's last position reading (what Present Position reports)."""
        self._loss_j = [0.0] * n
        self._steps = 0
        self.steps = 0
        """Physics steps since :meth:`reset`."""

    def ticks_of(self, angle_rad: NDArray[np.float64]) -> list[int]:
        """Noise-free servo ticks of joint angles (the goal registers of a pose)."""
        ticks: list[int] = rad_to_ticks(angle_rad, self._sign, self._offset).tolist()
        return ticks

    def reset(
        self,
        joint_rad: NDArray[np.float64],
        *,
        yaw_rad: float = 0.0,
        xy_m: tuple[float, float] = (0.0, 0.0),
        seed: int | None = None,
    ) -> None:
        """The body at ``joint_rad``, windings at ambient, the laws' state cleared (a power cycle's RAM is
        the firmware's business: :mod:`.firmware`). ``seed``: the sensor noise restarts from it, as in a
        plant built with it (an evaluation reuses one plant for many episodes, and an episode's noise
        must depend on its own seed, not on which episodes the worker ran before); ``None`` continues
        the noise where it is."""
        if seed is not None:
            self.sensing.reseed(np.random.default_rng(seed))
        self.engine.reset(joint_rad, yaw_rad=yaw_rad, xy_m=xy_m)
        self.thermal.reset()
        self.motors.set_temperatures(self.thermal.temperature_c)
        self.laws.reset()
        self.present_ticks = self.sensing.firmware_ticks(self.engine.servo_state()[0])
        self.duty = [0.0] * len(self.duty)
        self._loss_j = [0.0] * len(self._loss_j)
        self._steps = 0
        self.steps = 0

    def step(self, count: int = 1) -> None:
        """``count`` physics steps (the module docstring's order)."""
        engine, dt = self.engine, self.timestep_s
        registers, enabled, sign = self.registers, self.registers.torque_enabled, self.sign
        motors, supply = self.motors, self.supply
        for _ in range(count):
            output_rad, speed, external = engine.servo_state()
            self.present_ticks = self.sensing.firmware_ticks(output_rad)
            duty_ticks = self.laws.duty(registers, self.present_ticks, dt)
            self.duty = duty_ticks
            duty = [d * s for d, s in zip(duty_ticks, sign, strict=True)]
            supply.solve(duty, speed, motors.kt, motors.resistance_ohm, enabled)
            motors.evaluate(duty, supply.servo_v, speed, enabled)
            budget = self.friction.evaluate(speed, motors.motor_torque_nm(speed), external)
            engine.step(motors.drive_nm, motors.damping_nms, budget)  # type: ignore[arg-type]
            loss = self._loss_j
            for i, watts in enumerate(motors.copper_loss_w):
                loss[i] += watts * dt
            self._steps += 1
            self.steps += 1
            if self._steps == THERMAL_EVERY_STEPS:
                self._integrate_heat()

    def _integrate_heat(self) -> None:
        span_s = self._steps * self.timestep_s
        power = [joules / span_s for joules in self._loss_j]
        self.motors.set_temperatures(self.thermal.step(power, span_s))
        self._loss_j = [0.0] * len(self._loss_j)
        self._steps = 0

    @property
    def time_s(self) -> float:
        return self.engine.time_s

    @property
    def temperature_c(self) -> list[float]:
        """Winding temperatures (°C), joint-table order."""
        return self.thermal.temperature_c

    @property
    def servo_voltage_v(self) -> list[float]:
        """The rail voltage each servo sees now (V)."""
        return self.supply.servo_v

    def mechanical_power_w(self) -> float:
        """``Σ |τ · ω|`` over the servos: each motor's torque times its motor-side speed (W)."""
        speed = self.engine.servo_state()[1]
        return sum(abs(t * w) for t, w in zip(self.motors.motor_torque_nm(speed), speed, strict=True))

    def present_registers(self) -> tuple[list[int], list[int], list[int]]:
        """Present Position (the firmware's last reading), Present Speed (the output's, quantised) and
        Present Load (the applied PWM) as register values, joint-table order."""
        _, output_speed = self.engine.output_state()
        return (
            list(self.present_ticks),
            self.sensing.speed_raw(output_speed.tolist()),
            self.sensing.load_raw(self.duty),
        )
