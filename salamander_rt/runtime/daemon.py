"""The long-lived control daemon: states, commands at tick boundaries, sd_notify, the supervisor's reactions.

States::

    DISARMED ──arm──▶ ARMED (holding rest) ──walk──▶ WALKING
        ▲                │  ▲                          │
        └────disarm──────┘  └─────────stop─────────────┘       any ──SIGTERM──▶ STOPPING → exit 0

The control thread (:meth:`Daemon.run`) owns the backend: it opens it (the arming checks), ticks the
:class:`ControlLoop` at the control rate in every state (a torque-off read-only tick while DISARMED),
and applies requests from other threads (:meth:`submit`, via a queue) only between ticks.
``WATCHDOG=1`` is sent from the tick itself (``ControlLoop.after_tick``), so a stalled loop stops
the pings; after a backend fault it stops pinging too, brings the robot to a safe stop and returns the
error's exit code (systemd restarts the service, which comes up DISARMED). Supervisor trips do not
end the process: their reaction (hold, safe stop, torque off) leaves the daemon ARMED or DISARMED.
"""

from __future__ import annotations

import contextlib
import dataclasses
import enum
import gc
import logging
import math
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from salamander_rt.backends.base import State
from salamander_rt.config_daemon import DaemonConfig
from salamander_rt.control.supervisor import Reaction, Supervisor, Trip
from salamander_rt.errors import SalamanderError
from salamander_rt.realtime import pin_thread, use_realtime_priority
from salamander_rt.record.tick import TickRecord
from salamander_rt.runtime.loop import LOG_ERROR, LOG_INFO, ControlLoop
from salamander_rt.runtime.sdnotify import SdNotify

log = logging.getLogger(__name__)

LOG_WARN = 30
REPLY_TIMEOUT_S = 15.0
"""How long :meth:`Daemon.submit` waits for the control thread (an ``arm`` includes the settle ramp)."""

SETTABLE = {
    "frequency_hz": (0.0, 5.0),
    "duty_factor": (0.5, 0.95),
    "protraction_amplitude_rad": (0.0, 1.2),
    "protraction_bias_rad": (-0.6, 0.6),
    "elevation_amplitude_rad": (0.0, 1.2),
    "stance_elevation_rad": (-0.6, 0.6),
}
"""Gait parameters ``set`` may change (exclusive lower bound for frequency and duty factor)."""

TARGET_KEYS = {"target_x_m": 0, "target_y_m": 1}
TARGET_RANGE_M = 20.0
"""``set target_x_m=…`` / ``target_y_m=…``: where the policy spine steers (mocap frame, m); any time."""

COMMANDS = ("status", "arm", "walk", "stop", "disarm", "set")


class DaemonState(enum.Enum):
    DISARMED = "disarmed"
    ARMED = "armed"
    WALKING = "walking"
    STOPPING = "stopping"


class _TorqueOffNow(Exception):
    """A torque-off trip in the middle of a ramp: leave the ramp, torque goes off at once."""


@dataclass
class _Request:
    message: dict[str, Any]
    done: threading.Event = field(default_factory=threading.Event)
    reply: dict[str, Any] = field(default_factory=dict)


class Daemon:
    """Drives ``loop`` (whose backend is not yet open) until :meth:`request_stop` or a fault."""

    def __init__(
        self,
        loop: ControlLoop,
        supervisor: Supervisor,
        config: DaemonConfig,
        notify: SdNotify | None = None,
    ) -> None:
        self.loop = loop
        self.supervisor = supervisor
        self.config = config
        self.notify = notify or SdNotify()
        self.state = DaemonState.DISARMED
        self.error: SalamanderError | None = None
        self.ready = threading.Event()
        self._stop = threading.Event()
        self._requests: queue.Queue[_Request] = queue.Queue()
        self._healthy = True
        self._pinging = False
        watchdog_s = self.notify.watchdog_s
        self.ping_interval_s = watchdog_s * config.watchdog_fraction if watchdog_s else math.inf
        self._last_ping_s = -math.inf
        self._rest = np.array([j.rest_rad for j in loop.robot.joints])
        self._hold = self._rest.copy()
        self._walk_start_slot = 0
        self._worst: Reaction | None = None
        self._last_trip: Trip | None = None
        self.pings = 0
        loop.after_tick = self._after_tick
        record = loop.observer
        if record is not None and config.idle_log_every_ticks > 1:
            every = config.idle_log_every_ticks

            def thinned(tick: TickRecord) -> None:
                if tick.run_phase != "disarmed" or tick.tick % every == 0:
                    record(tick)

            loop.observer = thinned

    # -- other threads --------------------------------------------------------------------------------
    def submit(self, message: dict[str, Any]) -> dict[str, Any]:
        """Queue a request for the next tick boundary and wait for its reply (a JSON-able dict)."""
        request = _Request(message)
        self._requests.put(request)
        if not request.done.wait(REPLY_TIMEOUT_S):
            return {"ok": False, "error": f"the control loop did not answer within {REPLY_TIMEOUT_S:g} s"}
        return request.reply

    def request_stop(self) -> None:
        """SIGTERM/SIGINT: ramp to rest, torque off, return 0 (safe to call from a signal handler)."""
        self._stop.set()

    # -- the control thread ----------------------------------------------------------------------------
    def run(self) -> int:
        """The control thread's body; returns the exit code (0, or the fault's)."""
        self._thread_settings()
        backend = self.loop.backend
        try:
            backend.open()
            if self.config.gc_freeze:
                gc.collect()
                gc.freeze()  # start-up objects are permanent; collections in the loop stay short
                log.info("gc.freeze(): %d objects frozen", gc.get_freeze_count())
            self._pinging = True
            if self.config.autostart and not self._stop.is_set():
                self._arm()
            self.notify.ready(self.state.value)
            self.ready.set()
            self.loop.restart_grid()
            while not self._stop.is_set():
                self._boundary()
                with contextlib.suppress(_TorqueOffNow):  # the reaction follows at the boundary
                    self._tick()
            self._shutdown()
            return 0
        except SalamanderError as exc:
            self.error = exc
            self._fault(exc)
            return exc.exit_code
        except BaseException as exc:
            self._fault(exc)
            raise
        finally:
            backend.close()
            self._drain(f"the daemon has stopped ({self.state.value})")
            self.ready.set()

    def _thread_settings(self) -> None:
        if self.config.cpu_affinity:
            pin_thread(self.config.cpu_affinity, "control thread")
        if self.config.realtime_priority:
            use_realtime_priority(self.config.realtime_priority, "control thread")
        else:
            log.info("control thread: normal scheduling (daemon.realtime_priority = 0)")

    def _tick(self) -> None:
        if self.state is DaemonState.WALKING:
            self.loop.walk_tick((self.loop.slot - self._walk_start_slot) * self.loop.period_s)
        elif self.state is DaemonState.ARMED:
            self.loop.hold_tick(self._hold, "armed")
        else:
            self.loop.idle_tick()

    def _after_tick(self) -> None:
        """End of every tick, in the control thread: watchdog ping, overrun streak, torque-off trips."""
        now = time.monotonic()
        if (
            self._pinging
            and self._healthy
            and self.notify.watchdog_s
            and now - self._last_ping_s >= self.ping_interval_s
        ):
            self.notify.watchdog()
            self.pings += 1
            self._last_ping_s = now
        if self.state is not DaemonState.DISARMED:
            self.supervisor.observe_overruns(self.loop.overruns)
        for trip in self.supervisor.collect():
            self._last_trip = trip
            self._event(LOG_WARN if trip.reaction is Reaction.WARN else LOG_ERROR, trip.text())
            if self._worst is None or trip.reaction > self._worst:
                self._worst = trip.reaction
        if self._worst is Reaction.TORQUE_OFF and self.loop.backend.state is State.ACTIVE:
            raise _TorqueOffNow

    def _boundary(self) -> None:
        """Between ticks: first the supervisor's reaction, then the queued requests."""
        self._react()
        while True:
            try:
                request = self._requests.get_nowait()
            except queue.Empty:
                return
            try:
                request.reply = self._handle(request.message)
            except _TorqueOffNow:
                self._react()
                request.reply = {"ok": False, "error": "a safety trip turned torque off", **self.status()}
            finally:
                request.done.set()

    def _react(self) -> None:
        worst, self._worst = self._worst, None
        if worst is None or worst is Reaction.WARN:
            return
        if worst is Reaction.TORQUE_OFF:
            self._torque_off("safety: torque off")
        elif worst is Reaction.SAFE_STOP and self.state is not DaemonState.DISARMED:
            self._guarded(self.loop.ramp_to_rest)
            self._torque_off("safety: safe stop")
        elif worst is Reaction.HOLD and self.state is DaemonState.WALKING:
            self._hold = self.loop.last_command.position_rad.copy()
            self._set_state(DaemonState.ARMED, "safety: holding the pose")

    # -- requests ----------------------------------------------------------------------------------------
    def _handle(self, message: dict[str, Any]) -> dict[str, Any]:
        cmd = message.get("cmd")
        if cmd not in COMMANDS:
            return {"ok": False, "error": f"unknown command {cmd!r}; allowed: {', '.join(COMMANDS)}"}
        state = self.state
        if cmd == "arm":
            if state is not DaemonState.DISARMED:
                return self._refuse(f"already {state.value}")
            self._arm()
        elif cmd == "walk":
            if state is DaemonState.DISARMED:
                return self._refuse("disarmed; send arm first")
            if state is DaemonState.ARMED:
                self._guarded(lambda: self.loop.settle(self.loop.last_command.position_rad))
                self._walk_start_slot = self.loop.slot
                self.loop.spine.reset()  # a new walk: a policy forgets its velocity history
                self._set_state(DaemonState.WALKING)
        elif cmd == "stop":
            if state is not DaemonState.DISARMED:  # walking, or holding where a trip stopped it
                self._guarded(self.loop.ramp_to_rest)
                self._hold = self._rest.copy()
                if self.state is not DaemonState.DISARMED:
                    self._set_state(DaemonState.ARMED)
        elif cmd == "disarm":
            if state is not DaemonState.DISARMED:
                self._guarded(self.loop.ramp_to_rest)
                self._torque_off("disarmed on request")
        elif cmd == "set":
            problem = self._set(message.get("key"), message.get("value"))
            if problem:
                return self._refuse(problem)
        return {"ok": True, **self.status()}

    def _refuse(self, problem: str) -> dict[str, Any]:
        return {"ok": False, "error": problem, **self.status()}

    def _set(self, key: object, value: object) -> str | None:
        if key not in SETTABLE and key not in TARGET_KEYS:
            return f"cannot set {key!r}; settable: {', '.join([*SETTABLE, *TARGET_KEYS])}"
        assert isinstance(key, str)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            return f"{key} = {value!r} is not a number"
        if key in TARGET_KEYS:
            return self._set_target(key, float(value))
        low, high = SETTABLE[key]
        exclusive = key in ("frequency_hz", "duty_factor")
        if value > high or value < low or (exclusive and value == low):
            return f"{key} = {value!r} is out of range; allowed: {low:g} {'<' if exclusive else '≤'} value ≤ {high:g}"
        if self.state is DaemonState.WALKING:
            return f"cannot change {key} while walking (the gait phase would jump); send stop first"
        self.loop.gait = dataclasses.replace(self.loop.gait, **{key: float(value)})
        self._event(LOG_INFO, f"set {key} = {value}")
        return None

    def _set_target(self, key: str, value_m: float) -> str | None:
        if abs(value_m) > TARGET_RANGE_M:
            return f"{key} = {value_m!r} is out of range; allowed: |value| ≤ {TARGET_RANGE_M:g} m"
        target = self.loop.spine.target_xy_m
        if target is None:
            return f"the {self.loop.spine.name} spine has no target; only --spine policy steers to one"
        xy = list(target)
        xy[TARGET_KEYS[key]] = value_m
        self.loop.spine.set_target((xy[0], xy[1]))
        self._event(LOG_INFO, f"set {key} = {value_m}")
        return None

    def status(self) -> dict[str, Any]:
        trip = self._last_trip
        return {
            "state": self.state.value,
            "torque": self.loop.backend.state is State.ACTIVE,
            "tick": self.loop.slot,
            "overruns": self.loop.overruns,
            "watchdog_pings": self.pings,
            "trips": self.supervisor.trip_count,
            "last_trip": trip.text() if trip is not None else None,
            "gait": {k: getattr(self.loop.gait, k) for k in SETTABLE},
            "target_xy_m": self.loop.spine.target_xy_m,
        }

    # -- transitions ---------------------------------------------------------------------------------
    def _arm(self) -> None:
        self._set_state(DaemonState.ARMED, "arming")
        measured = self.loop.arm()
        self.supervisor.reset(measured, self.loop.overruns)
        self._hold = self._rest.copy()
        self._guarded(lambda: self.loop.settle(measured))
        if self.state is DaemonState.ARMED:
            self._set_state(DaemonState.ARMED)

    def _guarded(self, ramp: Callable[[], None]) -> None:
        """Run a multi-tick ramp; a torque-off trip inside it ends it (torque off follows in ``_react``)."""
        try:
            ramp()
        except _TorqueOffNow:
            self._worst = Reaction.TORQUE_OFF
            self._react()

    def _torque_off(self, why: str) -> None:
        self.loop.backend.disable_torque()
        self._event(LOG_INFO, f"torque off ({why})")
        self._set_state(DaemonState.DISARMED, why)
        self.loop.restart_grid()

    def _shutdown(self) -> None:
        self.notify.stopping("stopping: ramp to rest, torque off")
        was = self.state
        self.state = DaemonState.STOPPING
        self._event(LOG_INFO, "stop requested (signal): ramp to rest, torque off")
        if was is not DaemonState.DISARMED:
            self._guarded(self.loop.ramp_to_rest)
        self.loop.backend.disable_torque()
        self._event(LOG_INFO, "torque off; exiting")

    def _fault(self, exc: BaseException) -> None:
        self._healthy = False  # no more watchdog pings: the loop is not healthy
        self.notify.status(f"fault: {exc}")
        if self.loop.backend.state is State.ACTIVE:
            self.loop.safe_stop(exc)
        else:
            self._event(LOG_ERROR, f"fault: {type(exc).__name__}: {exc}")
        self.notify.stopping(f"fault: {exc}")
        self.state = DaemonState.STOPPING

    def _set_state(self, state: DaemonState, note: str = "") -> None:
        self.state = state
        status = state.value + (f" ({note})" if note else "")
        self.notify.status(status)
        self._event(LOG_INFO, f"state: {status}")

    def _event(self, level: int, text: str) -> None:
        self.loop.event(level, text)

    def _drain(self, why: str) -> None:
        while True:
            try:
                request = self._requests.get_nowait()
            except queue.Empty:
                return
            request.reply = {"ok": False, "error": why}
            request.done.set()
