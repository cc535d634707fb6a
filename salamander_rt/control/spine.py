"""Spine controllers: each maps the tick's inputs to one spine target angle (rad).

``off`` holds the spine straight (the paper's 8-joint configuration; the twin also locks the joint).
``sine`` is the phase-locked analytic baseline ``A sin(2π (phase − lag))``. The ONNX policy
controller plugs in behind the same interface.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from salamander_rt.backends.frames import SensorFrame
from salamander_rt.config import RobotConfig
from salamander_rt.errors import ConfigError
from salamander_rt.frozen import direct_init
from salamander_rt.mocap.base import MocapPose


@direct_init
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

    def reset(self) -> None:  # noqa: B027 - optional hook
        """A new walk begins; stateless controllers have nothing to forget."""

    @property
    def target_xy_m(self) -> tuple[float, float] | None:
        """Where the controller steers (mocap frame, m); ``None`` if it does not steer."""
        return None

    def set_target(self, target_xy_m: tuple[float, float]) -> None:
        raise NotImplementedError(f"the {self.name} spine has no target")


class JointTargets(ABC):
    """Overrides the walking targets of ``joint_names`` after gait and spine (the pure-RL baselines,
    whose policy drives the legs, or legs and spine); must not do I/O."""

    joint_names: tuple[str, ...]

    @abstractmethod
    def targets(self, tick: SpineInput) -> NDArray[np.float64]:
        """Targets (rad) for ``joint_names``, in that order."""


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


SPINE_CONTROLLERS = ("off", "sine", "policy")


def make_spine_controller(
    name: str,
    robot: RobotConfig,
    *,
    policy: Path | None = None,
    target_xy_m: tuple[float, float] = (2.0, 0.0),
    events: Callable[[float, int, str], None] | None = None,
) -> SpineController:
    """Build the named controller from the robot config; ``policy`` is the ONNX file of ``policy``
    (default: the shipped ``policies/spine_sac.onnx``), validated here, before any servo moves."""
    rest = next(joint.rest_rad for joint in robot.joints if joint.name == "spine")
    if name == "off":
        return OffSpine(rest)
    if name == "sine":
        return SineSpine(robot.sine_spine.amplitude_rad, robot.sine_spine.phase_lag)
    if name == "policy":
        from salamander_rt.control.policy import DEFAULT_POLICY, OnnxPolicy, PolicySpine

        return PolicySpine(OnnxPolicy(policy or DEFAULT_POLICY, robot, target_xy_m, events=events))
    raise ConfigError("--spine", name, f"unknown spine controller; available: {', '.join(SPINE_CONTROLLERS)}")
