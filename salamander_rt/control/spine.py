"""Spine controllers: each maps the tick's inputs to one spine target angle (rad).

``off`` holds the spine straight (the paper's 8-joint configuration; the twin also locks the joint).
``sine`` is the phase-locked analytic baseline ``A sin(2π (phase − lag))``. The ONNX policy
controller plugs in behind the same interface.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

from salamander_rt.backends.frames import SensorFrame
from salamander_rt.config import RobotConfig
from salamander_rt.errors import ConfigError
from salamander_rt.mocap.base import MocapPose


@dataclass(frozen=True)
class SpineInput:
    """What a spine controller may look at in one tick."""

    phase: float
    frame: SensorFrame
    mocap: MocapPose | None


class SpineController(ABC):
    """Returns the spine target in rad; must not do I/O."""

    name: str
    locks_spine: bool = False
    """True when the controller means the rigid 8-joint configuration."""

    @abstractmethod
    def target(self, tick: SpineInput) -> float: ...


class OffSpine(SpineController):
    """Spine held straight at its rest angle."""

    name = "off"
    locks_spine = True

    def __init__(self, rest_rad: float = 0.0) -> None:
        self.rest_rad = rest_rad

    def target(self, tick: SpineInput) -> float:
        return self.rest_rad


class SineSpine(SpineController):
    """``amplitude_rad · sin(2π (phase − phase_lag))``, phase-locked to the gait."""

    name = "sine"

    def __init__(self, amplitude_rad: float, phase_lag: float) -> None:
        self.amplitude_rad = amplitude_rad
        self.phase_lag = phase_lag

    def target(self, tick: SpineInput) -> float:
        return self.amplitude_rad * math.sin(2.0 * math.pi * (tick.phase - self.phase_lag))


SPINE_CONTROLLERS = ("off", "sine")


def make_spine_controller(name: str, robot: RobotConfig) -> SpineController:
    """Build the named controller from the robot config."""
    rest = next(joint.rest_rad for joint in robot.joints if joint.name == "spine")
    if name == "off":
        return OffSpine(rest)
    if name == "sine":
        return SineSpine(robot.sine_spine.amplitude_rad, robot.sine_spine.phase_lag)
    raise ConfigError("--spine", name, f"unknown spine controller; available: {', '.join(SPINE_CONTROLLERS)}")
