"""The live view, out of the control process's way.

The loop's observer (:meth:`LiveViewer.put`) turns each tick into one flat float64 row and puts it on
a bounded ``multiprocessing`` queue; a viewer *process* batches the rows (every ``batch_s`` of wall
time, or ``max_batch`` ticks) and sends each batch through the same view builder as replay. A thread
was tried first: its ~10 ms of Python per 0.15 s batch (some 50 ``send_columns`` calls) holds the
GIL, and one 2 × 10 s measurement showed the loop's p99 wake-up lateness going from 0.6 to 2.6 ms
(measured with the bench of the time). With the process, the HIL lateness benchmark
(``bench/hil_lateness.py``) finds no difference beyond its noise between logging + view and nothing attached.

``put`` and ``event`` never block (unless ``lossless``, for lock-step runs whose clock is simulated,
as the recorder does): when the queue is full the record is dropped and counted; the count is logged
at ``close``. The process is started with ``spawn`` (no fork of a process with running threads).
"""

from __future__ import annotations

import contextlib
import logging
import multiprocessing
import queue
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from salamander_rt.config import Calibration
from salamander_rt.control.gait import GaitParams, stance_mask
from salamander_rt.record.recorder import LOG_INFO
from salamander_rt.record.series import RUN_PHASES, series_from_rows, tick_row
from salamander_rt.record.tick import TickRecord
from salamander_rt.sim.kinematics import Kinematics
from salamander_rt.sim.terrain import Ground
from salamander_rt.viz.blueprint import run_blueprint
from salamander_rt.viz.builder import REAL, log_series, log_torso_path
from salamander_rt.viz.recording import Sink, close_recording, open_recording
from salamander_rt.viz.replay import log_static_scene, standing_pose_m

log = logging.getLogger(__name__)

DEFAULT_QUEUE = 4096
CLOSE_TIMEOUT_S = 60.0
TRAIL_EVERY_TICKS = 10
TRAIL_POINTS = 3000
"""The live torso track keeps the last 3000 points at 10 Hz (5 minutes); replay draws all of it."""

_STOP = "stop"


class LiveViewer:
    """Streams a run to Rerun from a viewer process; ``put`` is the loop's observer, ``event`` its events."""

    def __init__(
        self,
        calibration: Calibration,
        sink: Sink,
        *,
        batch_s: float = 0.15,
        max_batch: int = 2000,
        queue_size: int = DEFAULT_QUEUE,
        lossless: bool = False,
        ground: Ground | None = None,
    ) -> None:
        self.lossless = lossless
        self.dropped = 0
        context = multiprocessing.get_context("spawn")
        self._queue: Any = context.Queue(maxsize=queue_size)
        self._process = context.Process(
            target=_viewer_main,
            args=(calibration, sink, self._queue, batch_s, max_batch, ground or Ground()),
            name="rerun-viewer",
            daemon=True,
        )
        self._process.start()
        self._closed = False

    # -- the loop's side: never blocks -------------------------------------------------------------
    def put(self, record: TickRecord) -> None:
        row = tick_row(record)
        try:
            if self.lossless:
                self._put_waiting(row)
            else:
                self._queue.put_nowait(row)
        except queue.Full:
            self.dropped += 1

    def _put_waiting(self, item: Any) -> None:
        """Lock-step runs: wait for room, but not on a viewer process that has died."""
        while True:
            try:
                self._queue.put(item, timeout=0.5)
                return
            except queue.Full:
                if not self._process.is_alive():
                    raise

    def event(self, time_s: float, level: int, text: str) -> None:
        try:
            self._queue.put_nowait((time_s, level, text))
        except queue.Full:
            self.dropped += 1

    def close(self) -> None:
        """Let the viewer process send what is queued and flush the sink (idempotent)."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(queue.Full):  # the viewer process is gone: nothing to stop
            self._put_waiting(_STOP)
        self._process.join(timeout=CLOSE_TIMEOUT_S)
        if self._process.is_alive():
            log.warning("live view did not finish within %.0f s; stopping it", CLOSE_TIMEOUT_S)
            self._process.terminate()
        if self.dropped:
            log.warning("live view dropped %d record(s): the viewer could not keep up", self.dropped)
        elif self._process.exitcode not in (0, None):
            log.warning("live view process ended with exit code %s", self._process.exitcode)


def _viewer_main(
    calibration: Calibration, sink: Sink, rows: Any, batch_s: float, max_batch: int, ground: Ground
) -> None:
    """The viewer process: batch what arrives, send each batch, flush at the stop marker."""
    view = LiveView(calibration, sink, ground)
    batch: list[NDArray[np.float64]] = []
    events: list[tuple[float, int, str]] = []
    next_send = time.monotonic() + batch_s
    stopping = False
    try:
        while not stopping:
            try:
                item = rows.get(timeout=max(0.001, next_send - time.monotonic()))
            except queue.Empty:
                item = None
            if isinstance(item, str) and item == _STOP:
                stopping = True
            elif isinstance(item, np.ndarray):
                batch.append(item)
            elif item is not None:
                events.append(item)
            due = stopping or time.monotonic() >= next_send or len(batch) >= max_batch
            if due and (batch or events):
                try:
                    view.send(np.array(batch), events)
                except Exception:  # a bad batch must not end the view
                    log.exception("live view could not send a batch")
                batch, events = [], []
            if due:
                next_send = time.monotonic() + batch_s
    finally:
        view.close()


class LiveView:
    """Turns batches of tick rows into the run view (inside the viewer process)."""

    def __init__(self, calibration: Calibration, sink: Sink, ground: Ground | None = None) -> None:
        self.calibration = calibration
        self._kinematics = Kinematics(calibration)
        gait = GaitParams.from_config(calibration.robot.gait)
        self._stance = lambda phase: [bool(s) for s in stance_mask(phase, gait)]
        self._names = calibration.robot.joint_names
        self._origin_s: float | None = None
        self._run_phase = ""
        self._previous_stance: NDArray[np.bool_] | None = None
        self._first_torso_m: NDArray[np.float64] | None = None
        self._trail: list[NDArray[np.float64]] = []
        self._rec = open_recording(sink, run_blueprint(self._names))
        log_static_scene(self._rec, calibration, self._kinematics, (REAL,), ground)

    def send(self, rows: NDArray[np.float64], events: list[tuple[float, int, str]]) -> None:
        rows = rows.reshape(len(rows), -1)
        if self._origin_s is None:
            self._origin_s = min(([float(rows[0, 0])] if len(rows) else []) + [e[0] for e in events])
        for t, code in zip(rows[:, 0], rows[:, 2].astype(int), strict=True):  # the recorder's state events
            phase = RUN_PHASES[code] if 0 <= code < len(RUN_PHASES) else "?"
            if phase != self._run_phase:
                self._run_phase = phase
                events.append((float(t), LOG_INFO, f"state: {phase}"))
        events.sort(key=lambda e: e[0])
        series = series_from_rows(rows, self._names, self._stance, self._origin_s, events)
        if series.torso_m.size and self._first_torso_m is None:
            self._first_torso_m = series.torso_m[0].copy()
        log_series(
            self._rec,
            series,
            self._kinematics,
            REAL,
            standing_m=standing_pose_m(self.calibration),
            previous_stance=self._previous_stance,
            first_torso_m=self._first_torso_m,
        )
        if len(series):
            self._previous_stance = series.stance[-1].copy()
        self._extend_trail(series.torso_m[:: max(1, TRAIL_EVERY_TICKS)])

    def _extend_trail(self, points: NDArray[np.float64]) -> None:
        self._trail.extend(points)
        if len(self._trail) > TRAIL_POINTS:
            del self._trail[: len(self._trail) - TRAIL_POINTS]
        log_torso_path(self._rec, REAL, np.array(self._trail).reshape(-1, 3), every=1)

    def close(self) -> None:
        close_recording(self._rec)
