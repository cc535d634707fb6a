"""What one tick saw and decided: the unit the loop hands to observers and the recorder."""

from __future__ import annotations

from dataclasses import dataclass

from salamander_rt.backends.frames import JointCommand, SensorFrame
from salamander_rt.frozen import direct_init
from salamander_rt.mocap.base import MocapPose


@direct_init
@dataclass(frozen=True)
class TickRecord:
    """One tick: loop clock time at wake-up, run phase (settle/walk/stop), gait phase, what was read and
    commanded. ``frame.stamp_s`` and ``mocap.capture_time_s`` are on the backend's time base, which may
    differ from the loop clock (the twin's time in a real-time sim run); compare them with each other."""

    tick: int
    run_phase: str
    time_s: float
    walk_time_s: float
    gait_phase: float
    frame: SensorFrame
    mocap: MocapPose | None
    command: JointCommand
    lateness_s: float = 0.0
    overruns: int = 0
