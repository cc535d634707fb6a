"""The live view: the loop's observer puts each tick on a bounded queue; a viewer thread batches them
(every ``batch_s`` of wall time, or ``max_batch`` ticks) and sends each batch through the same view
builder as replay.

``put`` and ``event`` never block (unless ``lossless``, for lock-step runs whose clock is simulated,
as the recorder does): when the viewer thread falls behind, records are dropped and counted; the
count is logged at ``close``.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from typing import Any

import numpy as np
from numpy.typing import NDArray

from salamander_rt.config import Calibration
from salamander_rt.control.gait import GaitParams, stance_mask
from salamander_rt.record.recorder import LOG_INFO
from salamander_rt.record.series import series_from_ticks
from salamander_rt.record.tick import TickRecord
from salamander_rt.sim.kinematics import Kinematics
from salamander_rt.viz.blueprint import run_blueprint
from salamander_rt.viz.builder import REAL, log_series, log_torso_path
from salamander_rt.viz.recording import Sink, close_recording, open_recording
from salamander_rt.viz.replay import log_static_scene, standing_pose_m

log = logging.getLogger(__name__)

DEFAULT_QUEUE = 4096
TRAIL_EVERY_TICKS = 10
TRAIL_POINTS = 3000
"""The live torso track keeps the last 3000 points at 10 Hz (5 minutes); replay draws all of it."""

_STOP = object()


class LiveViewer:
    """Streams a run to Rerun from its own thread; ``put`` is the loop's observer, ``event`` its events."""

    def __init__(
        self,
        calibration: Calibration,
        sink: Sink,
        *,
        batch_s: float = 0.15,
        max_batch: int = 2000,
        queue_size: int = DEFAULT_QUEUE,
        lossless: bool = False,
    ) -> None:
        self.calibration = calibration
        self.batch_s = batch_s
        self.max_batch = max_batch
        self.lossless = lossless
        self.dropped = 0
        self.sent_ticks = 0
        self.batches = 0
        self._queue: queue.Queue[Any] = queue.Queue(maxsize=queue_size)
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
        log_static_scene(self._rec, calibration, self._kinematics, (REAL,))
        self._thread = threading.Thread(target=self._run, name="rerun-viewer", daemon=True)
        self._thread.start()
        self._closed = False

    # -- the loop's side: never blocks -------------------------------------------------------------
    def put(self, record: TickRecord) -> None:
        try:
            self._queue.put(record, block=self.lossless)
        except queue.Full:
            self.dropped += 1

    def event(self, time_s: float, level: int, text: str) -> None:
        try:
            self._queue.put_nowait((time_s, level, text))
        except queue.Full:
            self.dropped += 1

    def close(self) -> None:
        """Send what is queued, flush the sink (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._queue.put(_STOP)
        self._thread.join()
        log_torso_path(self._rec, REAL, np.array(self._trail).reshape(-1, 3))
        close_recording(self._rec)
        if self.dropped:
            log.warning("live view dropped %d record(s): the viewer thread could not keep up", self.dropped)

    # -- the viewer thread -------------------------------------------------------------------------
    def _run(self) -> None:
        records: list[TickRecord] = []
        events: list[tuple[float, int, str]] = []
        next_send = time.monotonic() + self.batch_s
        stopping = False
        while not stopping:
            try:
                item = self._queue.get(timeout=max(0.0, next_send - time.monotonic()))
            except queue.Empty:
                item = None
            if item is _STOP:
                stopping = True
            elif isinstance(item, TickRecord):
                records.append(item)
            elif item is not None:
                events.append(item)
            due = stopping or time.monotonic() >= next_send or len(records) >= self.max_batch
            if due and (records or events):
                try:
                    self._send(records, events)
                except Exception:  # a bad batch must not end the view
                    log.exception("live view could not send a batch")
                records, events = [], []
            if due:
                next_send = time.monotonic() + self.batch_s

    def _send(self, records: list[TickRecord], events: list[tuple[float, int, str]]) -> None:
        if self._origin_s is None:
            self._origin_s = min([r.time_s for r in records[:1]] + [e[0] for e in events])
        for r in records:  # the same state events the recorder writes, so live and replay agree
            if r.run_phase != self._run_phase:
                self._run_phase = r.run_phase
                events.append((r.time_s, LOG_INFO, f"state: {r.run_phase}"))
        events.sort(key=lambda e: e[0])
        series = series_from_ticks(records, self._names, self._stance, self._origin_s, events)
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
        self._log_trail(records)
        self.sent_ticks += len(records)
        self.batches += 1

    def _log_trail(self, records: list[TickRecord]) -> None:
        for r in records:
            if r.mocap is not None and r.mocap.valid and r.tick % TRAIL_EVERY_TICKS == 0:
                self._trail.append(r.mocap.position_m.copy())
        if len(self._trail) > TRAIL_POINTS:
            del self._trail[: len(self._trail) - TRAIL_POINTS]
        log_torso_path(self._rec, REAL, np.array(self._trail).reshape(-1, 3), every=1)
