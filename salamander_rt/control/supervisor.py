"""The safety supervisor: :class:`Safety`'s limits plus checks on what the robot measures.

It sits where the tick makes commands safe (``command = safety.apply(target, frame, mocap)``). Each
check is a small function of the tick's data returning the trips it found; a trip names the check,
the joint, the value that tripped it, the limit and the configured reaction. Trips are edge-triggered
(reported when a check starts failing, again only after it has passed once) and collected by the
daemon at the tick boundary, which applies the most severe reaction.

==========  ===========================================================  ======================
check       trips when                                                   limit (``[safety]``)
==========  ===========================================================  ======================
position    measured angle outside ``[min_rad − m, max_rad + m]``        ``position_margin_rad``
velocity    ``|measured speed|`` above the limit                         ``max_velocity_rad_s``
rate        commanded change per second above the limit (also clipped)   ``max_rate_rad_s``
            (per the time between the two frames, at most 3 periods)
load        mean ``|load_estimate|`` over the window above the limit     ``max_load``, ``load_window_s``
stale       a joint without fresh data for more ticks than the budget    ``stale_budget_ticks``
tilt        torso up-axis more than the limit from vertical (mocap)      ``max_tilt_deg``
overrun     this many consecutive ticks each missed their deadline       ``overrun_streak_ticks``
alarm       polled temperature above / voltage below the model's range   servo datasheet limits
==========  ===========================================================  ======================
"""

from __future__ import annotations

import enum
import logging
import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from salamander_rt.backends.frames import JointCommand, SensorFrame
from salamander_rt.config import RobotConfig
from salamander_rt.control.safety import Safety
from salamander_rt.mocap.base import MocapPose
from salamander_rt.servos.specs import OPERATING_LIMITS

log = logging.getLogger(__name__)

TRIP_HISTORY = 1000
MAX_RATE_TICKS = 3
"""The rate limit allows for at most this many periods between two commands (after overruns)."""


class Reaction(enum.IntEnum):
    """What the daemon does on a trip, in increasing severity."""

    WARN = 0
    HOLD = 1
    SAFE_STOP = 2
    TORQUE_OFF = 3

    @classmethod
    def named(cls, name: str) -> Reaction:
        return cls[name.upper()]

    @property
    def label(self) -> str:
        return self.name.lower()


@dataclass(frozen=True)
class Trip:
    """One check that failed: ``value`` tripped ``limit`` (both in ``unit``)."""

    check: str
    joint: str | None
    value: float
    limit: float
    unit: str
    reaction: Reaction

    def text(self) -> str:
        where = f" {self.joint}" if self.joint else ""
        return (
            f"safety trip: {self.check}{where} = {self.value:.4g} {self.unit} (limit {self.limit:.4g} {self.unit}) "
            f"-> {self.reaction.label}"
        )


def tilt_deg(pose: MocapPose) -> float:
    """Angle between the body's z axis and the world's vertical, from the quaternion (w, x, y, z)."""
    _, x, y, _ = pose.quaternion_wxyz
    cos_tilt = float(np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0))
    return math.degrees(math.acos(cos_tilt))


class Supervisor(Safety):
    """Position clipping and NaN hold (from :class:`Safety`), rate limiting, and the checks above."""

    def __init__(self, robot: RobotConfig) -> None:
        super().__init__(robot)
        self.config = config = robot.safety
        self.names = robot.joint_names
        self.period_s = robot.control_period_s
        n = len(robot.joints)
        margin = config.position_margin_rad
        self.low_rad, self.high_rad = self.min_rad - margin, self.max_rad + margin
        self.window_ticks = max(1, round(config.load_window_s / self.period_s))
        self.max_temperature_c = np.array([OPERATING_LIMITS[j.servo.name].temperature_limit_c for j in robot.joints])
        self.min_voltage_v = np.array([OPERATING_LIMITS[j.servo.name].min_voltage_v for j in robot.joints])
        self.reactions = {
            check: Reaction.named(getattr(config, f"{check}_reaction"))
            for check in ("position", "velocity", "rate", "load", "stale", "tilt", "overrun", "alarm")
        }
        self._load = np.zeros((self.window_ticks, n))
        self._stale_run = np.zeros(n, dtype=np.int64)
        self._overrun_streak = 0
        self._overruns_seen = 0
        self._prev: NDArray[np.float64] | None = None
        self._prev_stamp_s: float | None = None
        self._active: set[tuple[str, str | None]] = set()
        self._pending: list[Trip] = []
        self._ticks = 0
        self.trips: deque[Trip] = deque(maxlen=TRIP_HISTORY)
        """The latest trips, in order (``trip_count`` counts all since start-up)."""
        self.trip_count = 0

    # -- the tick's call ----------------------------------------------------------------------------
    def apply(
        self, target_rad: NDArray[np.float64], frame: SensorFrame | None = None, mocap: MocapPose | None = None
    ) -> JointCommand:
        command = super().apply(target_rad).position_rad
        found: list[Trip] = []
        elapsed_s = self.period_s
        if frame is not None:
            # after an overrun the loop skips slots, so the command moves further in one tick: allow
            # for the time that really passed (capped, so a long stall does not permit a jump)
            if self._prev_stamp_s is not None:
                elapsed_s = min(max(frame.stamp_s - self._prev_stamp_s, self.period_s), MAX_RATE_TICKS * self.period_s)
            self._prev_stamp_s = frame.stamp_s
        if self._prev is not None:
            step = command - self._prev
            max_step = self.config.max_rate_rad_s * elapsed_s
            too_fast = np.abs(step) > max_step + 1e-12
            self._edge(found, "rate", too_fast, np.abs(step) / elapsed_s, self.config.max_rate_rad_s, "rad/s")
            command = self._prev + np.clip(step, -max_step, max_step)
        self._prev = command
        if frame is not None:
            self._check_frame(found, frame)
        if mocap is not None and mocap.valid:
            tilt = tilt_deg(mocap)
            self._edge_one(found, "tilt", None, tilt > self.config.max_tilt_deg, tilt, self.config.max_tilt_deg, "deg")
        self._record(found)
        return JointCommand(command)

    def observe_overruns(self, total_overruns: int) -> None:
        """After each tick: the loop's overrun counter (a streak is consecutive ticks that each missed)."""
        missed = total_overruns > self._overruns_seen
        self._overruns_seen = total_overruns
        self._overrun_streak = self._overrun_streak + 1 if missed else 0
        found: list[Trip] = []
        limit = self.config.overrun_streak_ticks
        streak = self._overrun_streak
        self._edge_one(found, "overrun", None, streak >= limit, float(streak), float(limit), "ticks")
        self._record(found)

    def collect(self) -> list[Trip]:
        """The trips since the last call (the daemon applies the most severe reaction)."""
        pending, self._pending = self._pending, []
        return pending

    def reset(self, position_rad: NDArray[np.float64], overruns: int = 0) -> None:
        """At arming: the rate limit starts from the measured pose, windows and streaks start empty
        (``overruns`` is the loop's counter now, so misses while disarmed do not count)."""
        self._prev = np.clip(position_rad, self.min_rad, self.max_rad)
        self._prev_stamp_s = None
        self._overruns_seen = overruns
        self._load[:] = 0.0
        self._stale_run[:] = 0
        self._overrun_streak = 0
        self._active.clear()
        self._ticks = 0

    def limits_table(self) -> list[str]:
        """The effective limits, one line each, for the start-up log."""
        c, r = self.config, self.reactions
        lines = [
            f"position  within joint limits ± {c.position_margin_rad:g} rad  -> {r['position'].label}",
            f"velocity  |speed| ≤ {c.max_velocity_rad_s:g} rad/s  -> {r['velocity'].label}",
            f"rate      |command change| ≤ {c.max_rate_rad_s:g} rad/s (clipped)  -> {r['rate'].label}",
            f"load      mean |load| ≤ {c.max_load:g} over {c.load_window_s:g} s  -> {r['load'].label}",
            f"stale     ≤ {c.stale_budget_ticks} ticks without fresh data  -> {r['stale'].label}",
            f"tilt      torso tilt ≤ {c.max_tilt_deg:g} deg  -> {r['tilt'].label}",
            f"overrun   < {c.overrun_streak_ticks} missed deadlines in a row  -> {r['overrun'].label}",
            f"alarm     temperature/voltage within each servo's datasheet range  -> {r['alarm'].label}",
        ]
        for j, low, high in zip(self.names, self.low_rad, self.high_rad, strict=True):
            lines.append(f"  {j:<16} position {low:+.3f} … {high:+.3f} rad")
        return lines

    # -- the checks -----------------------------------------------------------------------------------
    def _check_frame(self, found: list[Trip], frame: SensorFrame) -> None:
        c = self.config
        pos, vel = frame.position_rad, frame.velocity_rad_s
        fresh = ~frame.stale
        outside = fresh & ((pos < self.low_rad) | (pos > self.high_rad))
        bound = np.where(pos < self.low_rad, self.low_rad, self.high_rad)
        self._edge(found, "position", outside, pos, bound, "rad")
        self._edge(found, "velocity", fresh & (np.abs(vel) > c.max_velocity_rad_s), vel, c.max_velocity_rad_s, "rad/s")
        self._load[self._ticks % self.window_ticks] = np.abs(frame.load_estimate)
        self._ticks += 1
        mean = self._load.mean(axis=0)
        full = self._ticks >= self.window_ticks
        self._edge(found, "load", (mean > c.max_load) & full, mean, c.max_load, "")
        self._stale_run = np.where(frame.stale, self._stale_run + 1, 0)
        budget = c.stale_budget_ticks
        self._edge(found, "stale", self._stale_run > budget, self._stale_run.astype(float), float(budget), "ticks")
        if frame.temperature_c is not None:
            temp = frame.temperature_c
            hot = np.isfinite(temp) & (temp > self.max_temperature_c)
            self._edge(found, "alarm", hot, temp, self.max_temperature_c, "°C")
        if frame.voltage_v is not None:
            volts = frame.voltage_v
            low = np.isfinite(volts) & (volts < self.min_voltage_v)
            self._edge(found, "alarm", low, volts, self.min_voltage_v, "V", key="voltage")

    def _edge(
        self,
        found: list[Trip],
        check: str,
        failing: NDArray[np.bool_],
        value: NDArray[np.float64],
        limit: float | NDArray[np.float64],
        unit: str,
        key: str = "",
    ) -> None:
        limits = np.broadcast_to(np.asarray(limit, dtype=float), failing.shape)
        for i, name in enumerate(self.names):
            self._edge_one(found, check, name, bool(failing[i]), float(value[i]), float(limits[i]), unit, key)

    def _edge_one(
        self,
        found: list[Trip],
        check: str,
        joint: str | None,
        failing: bool,
        value: float,
        limit: float,
        unit: str,
        key: str = "",
    ) -> None:
        ident = (check + key, joint)
        if not failing:
            self._active.discard(ident)
        elif ident not in self._active:
            self._active.add(ident)
            found.append(Trip(check, joint, value, limit, unit, self.reactions[check]))

    def _record(self, found: list[Trip]) -> None:
        for trip in found:
            (log.warning if trip.reaction is Reaction.WARN else log.error)("%s", trip.text())
        self._pending.extend(found)
        self.trips.extend(found)
        self.trip_count += len(found)
