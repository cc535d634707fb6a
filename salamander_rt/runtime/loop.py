"""The fixed-rate control loop.

One tick (see ``docs/architecture.md#the-tick``)::

    lateness = clock.wait_until(deadline)          absolute deadline; overruns counted, re-phased
    frame    = backend.read()                      SensorFrame
    mocap    = mocap.latest()                      torso pose at capture time (may be None)
    legs     = leg_targets(phase, gait)            pure function of phase
    spine    = spine.target(SpineInput(...))       off / sine / policy
    command  = safety.apply(targets)               limits → JointCommand
    backend.write(command)                         one batch per bus
    observer(TickRecord(...))                      must not block

A run is: torque on → hold the rest pose for ``settle_s`` → walk for the requested duration (the
gait amplitude ramps in over ``ramp_in_s``) → ramp back to rest over ``stop_ramp_s`` → torque off.
Any exception inside the run goes to the one error path: safe stop (ramp to rest if the backend
still answers, then torque off), then re-raise. The loop never imports a vendor SDK or MuJoCo.
"""

from __future__ import annotations

import gc
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from salamander_rt.backends.base import Backend
from salamander_rt.backends.frames import JointCommand, SensorFrame
from salamander_rt.config import GaitConfig, RobotConfig
from salamander_rt.control.gait import LEG_JOINT_ORDER, GaitParams, leg_targets
from salamander_rt.control.ramp import smooth_step
from salamander_rt.control.safety import Safety
from salamander_rt.control.spine import JointTargets, SpineController, SpineInput
from salamander_rt.errors import SalamanderError
from salamander_rt.mocap.base import MocapPose, MocapSource
from salamander_rt.record.tick import TickRecord
from salamander_rt.runtime.clock import Clock
from salamander_rt.runtime.timing import TickTimer, TimingSummary

log = logging.getLogger(__name__)

RUN_PHASES = ("settle", "walk", "stop")
LOG_INFO, LOG_ERROR = 20, 40
"""``rcl_interfaces/msg/Log`` levels of the events the loop emits."""


@dataclass
class RunReport:
    """What the loop measured about itself."""

    ticks: int = 0
    overruns: int = 0
    walk_ticks: int = 0
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    timing: TimingSummary = field(default_factory=TimingSummary)


class ControlLoop:
    """Runs the tick at ``robot.control_rate_hz`` against any backend and clock."""

    def __init__(
        self,
        backend: Backend,
        clock: Clock,
        robot: RobotConfig,
        spine: SpineController,
        *,
        gait: GaitParams | None = None,
        observer: Callable[[TickRecord], None] | None = None,
        events: Callable[[float, int, str], None] | None = None,
        mocap: MocapSource | None = None,
        safety: Safety | None = None,
        override: JointTargets | None = None,
    ) -> None:
        self.backend = backend
        self.clock = clock
        self.robot = robot
        self.schedule: GaitConfig = robot.gait
        self.gait = gait or GaitParams.from_config(robot.gait)
        self.spine = spine
        self.safety = safety if safety is not None else Safety(robot)
        self.after_tick: Callable[[], None] | None = None
        """Called at the end of every tick (the daemon pings the watchdog and checks trips here)."""
        self.observer = observer
        self.period_s = robot.control_period_s
        names = robot.joint_names
        self._legs = np.array([names.index(n) for n in LEG_JOINT_ORDER])
        self._spine = names.index("spine")
        self.override = override
        self._override = np.array([names.index(n) for n in override.joint_names]) if override else None
        self._rest = np.array([joint.rest_rad for joint in robot.joints])
        self._pose = self._rest.copy()
        """The walking pose; the joints no controller drives are never written and stay at rest."""
        self._leg_pose = np.empty(len(LEG_JOINT_ORDER))
        self._target = np.empty(len(names))
        """The blended target handed to safety (which returns a new array: commands are kept)."""
        self._weight = np.empty(())
        """The blend weight as a 0-d array: a Python float in a ufunc call would be converted each tick."""
        self._mocap = mocap if mocap is not None else backend.mocap()
        self._events = events
        self._last_command = JointCommand(self._rest.copy())
        self._timer = TickTimer(self.period_s)
        self._tick = 0
        self._slot = 0
        self._stopping = False
        self._last_frame: SensorFrame | None = None

    def run(self, walk_duration_s: float) -> RunReport:
        """Settle, walk for ``walk_duration_s``, stop safely; torque is off when this returns or raises."""
        wall_start = time.perf_counter()
        gc.collect()
        gc.freeze()  # start-up objects are permanent; collections in the loop stay short
        self.backend.enable_torque()
        try:
            measured = self.backend.read().position_rad
            self._timer.origin_s = self.clock.now()  # the grid starts once the robot is armed
            self._event(LOG_INFO, "armed: torque on")
            self._settle(measured)
            self._walk(walk_duration_s)
            self._ramp_to_rest()
        except BaseException as exc:
            self._on_error(exc)
            raise
        finally:
            self.backend.disable_torque()
            self._event(LOG_INFO, "torque off")
        report = RunReport(
            ticks=self._tick,
            overruns=self._timer.overruns,
            walk_ticks=round(walk_duration_s / self.period_s),
            sim_time_s=self._slot * self.period_s,
            wall_time_s=time.perf_counter() - wall_start,
            timing=self._timer.summary(),
        )
        return report

    # -- run phases ---------------------------------------------------------------------------
    def walk_phase(self, walk_time_s: float) -> float:
        """Gait phase ``walk_time_s`` into the walk."""
        return (walk_time_s * self.gait.frequency_hz) % 1.0

    def _due(self, duration_s: float) -> Iterator[tuple[int, int]]:
        """``(index, count)`` of each slot of the next ``duration_s`` still due; each ``_step`` moves on
        at least one slot, and slots lost to an overrun are skipped, not run late."""
        start, count = self._slot, max(1, round(duration_s / self.period_s))
        while self._slot < start + count:
            yield self._slot - start, count

    def _settle(self, measured_rad: NDArray[np.float64]) -> None:
        """From wherever the joints are to the rest pose, a cosine ramp over ``settle_s``."""
        start = np.clip(measured_rad, self.safety.min_rad, self.safety.max_rad)
        for index, count in self._due(self.schedule.settle_s):
            self._step("settle", weight=1.0 - smooth_step(2.0 * (index + 1) / count), hold=start)

    def _walk(self, duration_s: float) -> None:
        for index, _ in self._due(duration_s):
            self.walk_tick(index * self.period_s)

    def _ramp_to_rest(self) -> None:
        start = self._last_command.position_rad.copy()
        for index, count in self._due(self.schedule.stop_ramp_s):
            self._step("stop", weight=1.0 - smooth_step((index + 1) / count), hold=start)

    def _on_error(self, exc: BaseException) -> None:
        """The one error path: log, try to bring the robot to rest, leave torque off to the caller.

        During the ramp a failing read no longer stops anything: the last frame stands in for it, so
        the servos that still listen get their rest pose."""
        log.error("control loop stopped by %s: %s — safe stop", type(exc).__name__, exc)
        self._event(LOG_ERROR, f"fault: {type(exc).__name__}: {exc}; safe stop (ramp to rest, torque off)")
        self._stopping = True
        try:
            self._ramp_to_rest()
        except Exception as again:  # the backend may be gone; torque off still follows
            log.error("safe-stop ramp failed (%s); turning torque off", again)

    # -- driven tick by tick (the daemon) --------------------------------------------------------
    @property
    def slot(self) -> int:
        """The deadline-grid slot of the next tick (slots lost to overruns are skipped)."""
        return self._slot

    def restart_grid(self) -> None:
        """Put the next tick's deadline at now (after a pause, e.g. while disarmed the daemon idles)."""
        self._timer.origin_s = self.clock.now() - self._slot * self.period_s

    def arm(self) -> NDArray[np.float64]:
        """Torque on and read; returns the measured pose (then :meth:`settle` from it)."""
        self._stopping = False
        self.backend.enable_torque()
        measured = self.backend.read().position_rad
        self.restart_grid()
        self._event(LOG_INFO, "armed: torque on")
        return measured

    def settle(self, measured_rad: NDArray[np.float64]) -> None:
        self._settle(measured_rad)

    def walk_tick(self, walk_time_s: float) -> None:
        """One walking tick at ``walk_time_s`` into the walk (the amplitude ramps in over ``ramp_in_s``)."""
        ramp_s = self.schedule.ramp_in_s
        weight = 1.0 if ramp_s <= 0.0 else min(1.0, walk_time_s / ramp_s)
        self._step("walk", weight=weight, walk_time_s=walk_time_s)

    def hold_tick(self, pose_rad: NDArray[np.float64], run_phase: str = "hold") -> None:
        self._step(run_phase, weight=1.0, hold=pose_rad)

    def idle_tick(self, run_phase: str = "disarmed") -> None:
        """A tick that only reads (torque off): the command logged is the measured pose, nothing is written."""
        self._step(run_phase, weight=1.0, hold=self._rest, write=False)

    def ramp_to_rest(self) -> None:
        self._ramp_to_rest()

    def safe_stop(self, exc: BaseException) -> None:
        """The one error path (ramp to rest if the backend answers); torque off is the caller's next call."""
        self._on_error(exc)

    @property
    def last_command(self) -> JointCommand:
        return self._last_command

    @property
    def overruns(self) -> int:
        return self._timer.overruns

    def timing(self) -> TimingSummary:
        """Lateness and compute percentiles of the ticks so far (the last ``HISTORY_TICKS``)."""
        return self._timer.summary()

    def event(self, level: int, text: str) -> None:
        """An ``/events`` entry stamped with the loop clock."""
        self._event(level, text)

    # -- the tick -------------------------------------------------------------------------------
    def _step(
        self,
        run_phase: str,
        *,
        weight: float,
        walk_time_s: float = 0.0,
        hold: NDArray[np.float64] | None = None,
        write: bool = True,
    ) -> None:
        """One tick. The target is ``rest + weight · (pose − rest)`` where the pose is ``hold`` or, when
        walking, the gait and spine pose at ``walk_time_s``; ``write=False`` only reads (torque off)."""
        lateness = self.clock.wait_until(self._timer.deadline(self._slot))
        tick_time = self.clock.now()
        work_start = time.perf_counter()
        frame = self._read()
        mocap = self._mocap.latest() if self._mocap is not None else None
        phase = self.walk_phase(walk_time_s) if hold is None else 0.0
        pose = hold if hold is not None else self._walking_pose(phase, frame, mocap)
        if write:
            command = self.safety.apply(self._blend(pose, weight), frame, mocap)
            self.backend.write(command)
            self._last_command = command
        else:
            command = JointCommand(frame.position_rad)
        if self.observer is not None:
            self.observer(
                TickRecord(
                    self._tick,
                    run_phase,
                    tick_time,
                    walk_time_s,
                    phase,
                    frame,
                    mocap,
                    command,
                    lateness,
                    self._timer.overruns,
                )
            )
        self._tick += 1
        self._slot = self._timer.finish_tick(self._slot, lateness, time.perf_counter() - work_start, self.clock.now())
        if self.after_tick is not None:
            self.after_tick()

    def _event(self, level: int, text: str) -> None:
        if self._events is not None:
            self._events(self.clock.now(), level, text)

    def _read(self) -> SensorFrame:
        try:
            self._last_frame = self.backend.read()
        except SalamanderError:
            if not self._stopping or self._last_frame is None:
                raise
        return self._last_frame

    def _blend(self, pose: NDArray[np.float64], weight: float) -> NDArray[np.float64]:
        """``rest + weight · (pose − rest)``, in the loop's target buffer."""
        target = self._target
        np.subtract(pose, self._rest, out=target)
        self._weight[()] = weight
        np.multiply(target, self._weight, out=target)
        np.add(target, self._rest, out=target)
        return target

    def _walking_pose(self, phase: float, frame: SensorFrame, mocap: MocapPose | None) -> NDArray[np.float64]:
        """Gait, spine and override targets at ``phase``, in the loop's pose buffer."""
        pose = self._pose
        pose[self._legs] = leg_targets(phase, self.gait, out=self._leg_pose)
        tick = SpineInput(phase, frame, mocap)
        pose[self._spine] = self.spine.target(tick)
        if self.override is not None:
            pose[self._override] = self.override.targets(tick)
        return pose
