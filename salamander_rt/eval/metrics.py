"""The paper's task metrics, computed from a torso trajectory in the start frame.

Definitions (``docs/architecture.md#metrics``; the paper's section 3):

- **MDB** — minimum distance (m, in the ground plane) from the torso to the target over the trajectory.
- **DY** — maximum lateral deviation ``max |y − y₀|`` (m) over the trajectory.
- **ATB** — average number of control timesteps to reach the goal, over successful episodes only.
- **success** — ``MDB ≤ 0.15 m`` and ``DY ≤ 0.05 m``.
- forward displacement — ``x_end − x₀`` (m) along the start heading (the x axis points at the target).
- heading change — mean yaw over the final gait cycle minus the start yaw (deg); averaging over a
  cycle removes the spine's periodic yaw so the number is the net turn.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

SUCCESS_MDB_M = 0.15
SUCCESS_DY_M = 0.05
GOAL_RADIUS_M = SUCCESS_MDB_M
"""The goal counts as reached once the torso is this close to the target."""


def min_distance_to_target_m(xy_m: ArrayLike, target_xy_m: ArrayLike) -> float:
    """MDB: the closest the trajectory (N × 2) comes to the target."""
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    return float(np.min(np.linalg.norm(xy - np.asarray(target_xy_m, dtype=np.float64), axis=1)))


def max_lateral_deviation_m(xy_m: ArrayLike) -> float:
    """DY: the largest |y − y₀| along the trajectory."""
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    return float(np.max(np.abs(xy[:, 1] - xy[0, 1])))


def first_goal_index(xy_m: ArrayLike, target_xy_m: ArrayLike, radius_m: float = GOAL_RADIUS_M) -> int | None:
    """Index of the first sample within ``radius_m`` of the target, or ``None``."""
    xy = np.asarray(xy_m, dtype=np.float64).reshape(-1, 2)
    inside = np.linalg.norm(xy - np.asarray(target_xy_m, dtype=np.float64), axis=1) <= radius_m
    hits = np.flatnonzero(inside)
    return int(hits[0]) if hits.size else None


def is_success(mdb_m: float, dy_m: float) -> bool:
    return mdb_m <= SUCCESS_MDB_M and dy_m <= SUCCESS_DY_M


def average_timesteps_to_goal(timesteps: Sequence[int | None]) -> float | None:
    """ATB over the episodes that reached the goal (``None`` entries did not); ``None`` if none did."""
    reached = [t for t in timesteps if t is not None]
    return float(np.mean(reached)) if reached else None


def heading_change_deg(yaw_rad: ArrayLike, window: int) -> float:
    """Net heading change: mean unwrapped yaw over the last ``window`` samples minus the first yaw."""
    yaw = np.unwrap(np.asarray(yaw_rad, dtype=np.float64))
    window = max(1, min(window, yaw.size))
    return math.degrees(float(np.mean(yaw[-window:]) - yaw[0]))


@dataclass(frozen=True)
class RunMetrics:
    """The metrics of one walk; the keys are those of ``run --json``."""

    forward_displacement_m: float
    mean_speed_m_s: float
    heading_change_deg: float
    mdb_m: float
    dy_m: float
    reached_goal: bool
    time_to_goal_s: float | None
    success: bool

    def as_dict(self) -> dict[str, float | bool | None]:
        return asdict(self)


def trajectory_metrics(
    times_s: NDArray[np.float64],
    xy_m: NDArray[np.float64],
    yaw_rad: NDArray[np.float64],
    target_xy_m: ArrayLike,
    cycle_samples: int,
) -> RunMetrics:
    """All metrics of one walk from its torso samples (times from the walk's start)."""
    duration_s = float(times_s[-1] - times_s[0]) if len(times_s) > 1 else 0.0
    forward = float(xy_m[-1, 0] - xy_m[0, 0])
    mdb = min_distance_to_target_m(xy_m, target_xy_m)
    dy = max_lateral_deviation_m(xy_m)
    goal = first_goal_index(xy_m, target_xy_m)
    return RunMetrics(
        forward_displacement_m=forward,
        mean_speed_m_s=forward / duration_s if duration_s > 0 else 0.0,
        heading_change_deg=heading_change_deg(yaw_rad, cycle_samples),
        mdb_m=mdb,
        dy_m=dy,
        reached_goal=goal is not None,
        time_to_goal_s=float(times_s[goal] - times_s[0]) if goal is not None else None,
        success=is_success(mdb, dy),
    )
