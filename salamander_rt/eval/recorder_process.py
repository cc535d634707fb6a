"""The MCAP recorder in a process of its own, so its encoding never holds the control process's GIL.

The control thread's part of a tick is :func:`salamander_rt.record.tickrow.encode` (one flat row) and
a ``put_nowait`` on a bounded ``multiprocessing`` queue; the writer process turns each row back into
the :class:`TickRecord` and hands it to an ordinary :class:`Recorder` (same topics, same chunking,
same crash behaviour). With the writer as a thread, the loop's compute per tick at p99 carried the
writer's Python (``bench/loop_effects.py`` measures both).

Start-up waits until the writer has created the file, so a log that cannot be written is an error
before anything is energised. Shutdown: :meth:`RecorderProcess.close` sends the run summary and waits
for the finished file. The writer ignores SIGINT (Ctrl-C reaches the whole process group; the control
process stops the run and closes the log), takes SIGTERM (systemd signals the whole unit) as "finish
within ``TERM_GRACE_S`` unless the control process closes the log first", and finishes the file by
itself when the control process dies (even by SIGKILL), with everything that reached the queue.
"""

from __future__ import annotations

import logging
import multiprocessing
import queue
import signal
import time
from dataclasses import dataclass, field
from typing import Any

from salamander_rt.errors import SalamanderError
from salamander_rt.eval.logging_session import LogSpec, build_recorder
from salamander_rt.record.recorder import DEFAULT_QUEUE, Event
from salamander_rt.record.tick import TickRecord
from salamander_rt.record.tickrow import decode, encode

log = logging.getLogger(__name__)

START_TIMEOUT_S = 60.0
CLOSE_TIMEOUT_S = 60.0
TERM_GRACE_S = 10.0
"""After SIGTERM the writer keeps logging this long (the control process's safe-stop ramp), then finishes."""
POLL_S = 0.2


@dataclass(frozen=True)
class _Stop:
    dropped: int
    summary: dict[str, str] = field(default_factory=dict)


class RecorderProcess:
    """:class:`salamander_rt.record.recorder.Recorder`'s interface, the work in a child process."""

    def __init__(self, spec: LogSpec, queue_size: int = DEFAULT_QUEUE) -> None:
        self.path = spec.path
        self.dropped = 0
        self.written = 0
        context = multiprocessing.get_context("spawn")
        self._queue: Any = context.Queue(maxsize=queue_size)
        self._replies: Any = context.Queue()
        self._process = context.Process(
            target=_writer_main, args=(spec, self._queue, self._replies), name="mcap-writer", daemon=True
        )
        self._process.start()
        self._closed = False
        status, detail = self._wait_for_start()
        if status != "ready":
            self._process.join(timeout=5)
            raise SalamanderError(f"cannot write the log {spec.path}: {detail}")

    def _wait_for_start(self) -> tuple[str, str]:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            try:
                status, detail = self._replies.get(timeout=POLL_S)
                return str(status), str(detail)
            except queue.Empty:
                if not self._process.is_alive():
                    return "error", f"the writer process ended at start-up (exit code {self._process.exitcode})"
        return "error", f"the writer process did not start within {START_TIMEOUT_S:g} s"

    # -- the loop's side: never blocks ---------------------------------------------------------------
    def put(self, record: TickRecord) -> None:
        try:
            self._queue.put_nowait(encode(record))
        except queue.Full:
            self.dropped += 1

    def event(self, time_s: float, level: int, text: str) -> None:
        try:
            self._queue.put_nowait(Event(time_s, level, text))
        except queue.Full:
            self.dropped += 1

    def close(self, summary: dict[str, str] | None = None) -> None:
        """Send the run summary, wait for the writer to finish the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        stop = _Stop(self.dropped, summary or {})
        deadline = time.monotonic() + CLOSE_TIMEOUT_S
        while self._process.is_alive() and time.monotonic() < deadline:
            try:
                self._queue.put(stop, timeout=POLL_S)
                break
            except queue.Full:
                continue
        try:
            self.written, self.dropped = self._replies.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            log.error("the MCAP writer process did not finish %s; a recovery read gets what it wrote", self.path)
        self._process.join(timeout=5)
        if self._process.is_alive():
            self._process.kill()
        if self.dropped:
            log.warning("recorder dropped %d record(s): the writer could not keep up", self.dropped)


def _writer_main(spec: LogSpec, items: Any, replies: Any) -> None:
    """The writer process: rows in, a finished MCAP out."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    terminated: list[float] = []
    signal.signal(signal.SIGTERM, lambda *_: terminated.append(time.monotonic()))
    try:
        recorder = build_recorder(spec, lossless=True)
    except Exception as exc:
        replies.put(("error", f"{type(exc).__name__}: {exc}"))
        return
    replies.put(("ready", ""))
    parent = multiprocessing.parent_process()
    stop = _Stop(0, {"outcome": "the control process ended without closing the log"})
    while True:
        try:
            item = items.get(timeout=POLL_S)
        except queue.Empty:
            if parent is not None and not parent.is_alive():
                stop = _Stop(0, {"outcome": "the control process died; the writer finished the log"})
                break
            if terminated and time.monotonic() - terminated[0] > TERM_GRACE_S:
                stop = _Stop(0, {"outcome": f"SIGTERM, and no close within {TERM_GRACE_S:g} s"})
                break
            continue
        if isinstance(item, _Stop):
            stop = item
            break
        if isinstance(item, Event):
            recorder.event(item.time_s, item.level, item.text)
        else:
            recorder.put(decode(item))
    recorder.dropped += stop.dropped
    recorder.close(stop.summary)
    replies.put((recorder.written, recorder.dropped))
