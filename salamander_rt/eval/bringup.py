"""First power-on helpers: a dry run that only reads, and a slow move to a named pose."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from salamander_rt.backends.base import Backend
from salamander_rt.backends.frames import JointCommand
from salamander_rt.config import RobotConfig
from salamander_rt.control.ramp import smooth_step
from salamander_rt.control.safety import Safety
from salamander_rt.mocap.base import MocapSource
from salamander_rt.record.tick import TickRecord
from salamander_rt.runtime.clock import Clock
from salamander_rt.runtime.timing import TickTimer

POSES = ("rest", "zero")


def dry_run(
    backend: Backend,
    robot: RobotConfig,
    clock: Clock,
    duration_s: float,
    *,
    observers: Sequence[Callable[[TickRecord], None]] = (),
    mocap: MocapSource | None = None,
) -> int:
    """Arm (torque stays off), read every servo at the control rate for ``duration_s``, log it; no write.

    The backend never leaves CONFIGURED, so a write cannot happen: ``Backend.write`` requires ACTIVE."""
    source = mocap if mocap is not None else backend.mocap()
    ticks = 0
    with backend:
        timer = TickTimer(robot.control_period_s, clock.now())
        slot = 0
        while slot < round(duration_s / robot.control_period_s):
            lateness = clock.wait_until(timer.deadline(slot))
            now = clock.now()
            frame = backend.read()
            pose = source.latest() if source is not None else None
            record = TickRecord(
                ticks, "dry", now, 0.0, 0.0, frame, pose, JointCommand(frame.position_rad), lateness, timer.overruns
            )
            for observer in observers:
                observer(record)
            ticks += 1
            slot = timer.finish_tick(slot, lateness, 0.0, clock.now())
    return ticks


def pose_target(robot: RobotConfig, name: str) -> NDArray[np.float64]:
    if name == "rest":
        return np.array([j.rest_rad for j in robot.joints])
    return np.zeros(len(robot.joints))


def move_to_pose(
    backend: Backend, robot: RobotConfig, clock: Clock, target: NDArray[np.float64], ramp_s: float, hold_s: float
) -> None:
    """Torque on, a cosine ramp from where the joints are to ``target`` over ``ramp_s``, hold for
    ``hold_s`` (Ctrl-C ends the hold early), torque off. Every command goes through the safety limits."""
    safety = Safety(robot)
    period = robot.control_period_s
    with backend:
        backend.enable_torque()
        start = backend.read().position_rad
        timer = TickTimer(period, clock.now())
        ramp, total = max(1, round(ramp_s / period)), round((ramp_s + hold_s) / period)
        slot = 0
        try:
            while slot < total:
                lateness = clock.wait_until(timer.deadline(slot))
                backend.read()
                alpha = smooth_step((slot + 1) / ramp)
                backend.write(safety.apply(start + alpha * (target - start)))
                slot = timer.finish_tick(slot, lateness, 0.0, clock.now())
        except KeyboardInterrupt:
            pass
