"""The daemon in-process on the ``sim`` backend, with hooks to inject faults into what it reads."""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np

from salamander_rt.backends.frames import JointCommand, SensorFrame
from salamander_rt.backends.sim import SimBackend
from salamander_rt.config import Calibration
from salamander_rt.config_daemon import DaemonConfig
from salamander_rt.control.spine import OffSpine, SpineController
from salamander_rt.control.supervisor import Supervisor
from salamander_rt.mocap.base import MocapPose, MocapSource
from salamander_rt.record.tick import TickRecord
from salamander_rt.runtime.clock import MonotonicClock
from salamander_rt.runtime.daemon import Daemon
from salamander_rt.runtime.loop import ControlLoop
from salamander_rt.runtime.sdnotify import SdNotify


class InjectingBackend(SimBackend):
    """The twin; ``inject`` rewrites each frame read, ``stall`` makes the next read block until ``release``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.inject: Callable[[SensorFrame], SensorFrame] | None = None
        self.writes = 0
        self.stall = threading.Event()
        self.stalled = threading.Event()
        self.stalled_at_s = 0.0
        self.release = threading.Event()

    def _read(self) -> SensorFrame:
        if self.stall.is_set():
            self.stalled_at_s = time.monotonic()
            self.stalled.set()
            self.release.wait(60)
            self.stall.clear()
        frame = super()._read()
        return self.inject(frame) if self.inject is not None else frame

    def _write(self, command: JointCommand) -> None:
        self.writes += 1
        super()._write(command)


class LateClock(MonotonicClock):
    """Wall time; while ``late`` each wake-up comes 25 ms (2.5 periods) late: every tick overruns."""

    late = False

    def wait_until(self, deadline_s: float) -> float:
        lateness = super().wait_until(deadline_s)
        if self.late:
            time.sleep(0.025)
        return lateness


class FakeTorso(MocapSource):
    def __init__(self) -> None:
        self.quaternion_wxyz = np.array([1.0, 0.0, 0.0, 0.0])

    def latest(self) -> MocapPose:
        return MocapPose("torso", time.monotonic(), np.zeros(3), self.quaternion_wxyz.copy())


@dataclasses.dataclass
class Running:
    daemon: Daemon
    backend: InjectingBackend
    events: list[tuple[str, int]]
    """``(text, backend writes so far)`` of every event."""
    records: list[TickRecord]
    """What reached the log (the daemon thins it while disarmed)."""

    def send(self, cmd: str, **fields: Any) -> dict[str, Any]:
        return self.daemon.submit({"cmd": cmd, **fields})

    def wait_status(self, predicate: Callable[[dict[str, Any]], bool], polls: int = 1000) -> dict[str, Any]:
        """Ask for the status (answered at each tick boundary) until ``predicate`` holds."""
        for _ in range(polls):
            status = self.send("status")
            if predicate(status):
                return status
        raise AssertionError(f"status never matched; last {status}")


def fast_calibration(calibration: Calibration, **safety: Any) -> Calibration:
    robot = calibration.robot
    gait = dataclasses.replace(robot.gait, settle_s=0.05, stop_ramp_s=0.05, ramp_in_s=0.2)
    robot = dataclasses.replace(robot, gait=gait, safety=dataclasses.replace(robot.safety, **safety))
    return dataclasses.replace(calibration, robot=robot)


@contextmanager
def running_daemon(
    calibration: Calibration,
    *,
    safety: dict[str, Any] | None = None,
    notify: SdNotify | None = None,
    mocap: MocapSource | None = None,
    clock: MonotonicClock | None = None,
    autostart: bool = False,
    spine: SpineController | None = None,
) -> Iterator[Running]:
    calib = fast_calibration(calibration, **(safety or {}))
    robot = calib.robot
    backend = InjectingBackend(calib, spine_locked=True)
    events: list[tuple[str, int]] = []
    records: list[TickRecord] = []
    supervisor = Supervisor(robot)
    loop = ControlLoop(
        backend,
        clock or MonotonicClock(),
        robot,
        spine or OffSpine(),
        mocap=mocap,
        safety=supervisor,
        observer=records.append,
        events=lambda t, level, text: events.append((text, backend.writes)),
    )
    daemon = Daemon(loop, supervisor, DaemonConfig(autostart=autostart, gc_freeze=False), notify or SdNotify({}))
    codes: list[int] = []
    thread = threading.Thread(target=lambda: codes.append(daemon.run()), name="control")
    thread.start()
    assert daemon.ready.wait(30)
    try:
        yield Running(daemon, backend, events, records)
    finally:
        backend.release.set()
        daemon.request_stop()
        thread.join(30)
    assert codes == [0], daemon.error
