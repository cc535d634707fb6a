"""The MCAP recorder in a process of its own, so its encoding never holds the control process's GIL.

The control thread's part of a tick is :func:`salamander_rt.record.tickrow.pack` (one flat row, a few
µs) and one non-blocking ``write`` on a pipe: no feeder thread, no pickling, nothing that waits. A
frame is ``length (4 bytes) | kind (1 byte) | payload``; a tick or event frame is at most
``PIPE_BUF`` bytes, so its write is atomic: it goes in whole or not at all (the pipe is full: the
record is dropped and counted). The pipe holds ``PIPE_BYTES`` (several seconds of ticks). The writer
process turns each frame back into the :class:`TickRecord` or event and hands it to an ordinary
:class:`Recorder` (same topics, same chunking, same crash behaviour).

Start-up waits until the writer has created the file, so a log that cannot be written is an error
before anything is energised. Shutdown: :meth:`RecorderProcess.close` sends the run summary and waits
for the finished file. The writer ignores SIGINT (Ctrl-C reaches the whole process group; the control
process stops the run and closes the log), takes SIGTERM (systemd signals the whole unit) as "finish
within ``TERM_GRACE_S`` unless the control process closes the log first", and finishes the file by
itself when the control process dies (even by SIGKILL), with everything that reached the pipe.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import multiprocessing
import os
import select
import signal
import struct
import time
from multiprocessing.connection import Connection

from salamander_rt.errors import SalamanderError
from salamander_rt.eval.logging_session import LogSpec, build_recorder
from salamander_rt.record.recorder import Recorder
from salamander_rt.record.tick import TickRecord
from salamander_rt.record.tickrow import pack, unpack

log = logging.getLogger(__name__)

START_TIMEOUT_S = 60.0
CLOSE_TIMEOUT_S = 60.0
TERM_GRACE_S = 10.0
"""After SIGTERM the writer keeps logging this long (the control process's safe-stop ramp), then finishes."""
POLL_S = 0.05
"""How often the writer process looks at the pipe (and the control process at its replies)."""
PIPE_BYTES = 1 << 20
"""Requested pipe capacity (``F_SETPIPE_SZ``): ≈ 15 s of 100 Hz ticks; the kernel may grant less."""
MAX_EVENT_TEXT = 2048
"""Bytes of an event's text: every tick and event frame stays below ``PIPE_BUF`` (an atomic write)."""
TICK, EVENT, STOP = b"T", b"E", b"S"
_HEADER = struct.Struct("<I")
_EVENT = struct.Struct("<di")


class RecorderProcess:
    """:class:`salamander_rt.record.recorder.Recorder`'s interface, the work in a child process."""

    def __init__(self, spec: LogSpec) -> None:
        self.path = spec.path
        self.dropped = 0
        self.written = 0
        context = multiprocessing.get_context("spawn")
        frames_in, frames_out = context.Pipe(duplex=False)
        self._replies, replies_out = context.Pipe(duplex=False)
        with contextlib.suppress(OSError):  # a smaller pipe only means drops come sooner
            fcntl.fcntl(frames_out.fileno(), fcntl.F_SETPIPE_SZ, PIPE_BYTES)
        self._process = context.Process(
            target=_writer_main, args=(spec, frames_in, replies_out), name="mcap-writer", daemon=True
        )
        self._process.start()
        frames_in.close()
        replies_out.close()
        self._frames = frames_out
        self._fd = frames_out.fileno()
        os.set_blocking(self._fd, False)
        self._closed = False
        status, detail = self._wait_for_start()
        if status != "ready":
            self._process.join(timeout=5)
            raise SalamanderError(f"cannot write the log {spec.path}: {detail}")

    def _wait_for_start(self) -> tuple[str, str]:
        deadline = time.monotonic() + START_TIMEOUT_S
        while time.monotonic() < deadline:
            if self._replies.poll(POLL_S):
                status, detail = self._replies.recv()
                return str(status), str(detail)
            if not self._process.is_alive():
                return "error", f"the writer process ended at start-up (exit code {self._process.exitcode})"
        return "error", f"the writer process did not start within {START_TIMEOUT_S:g} s"

    # -- the loop's side: never blocks ---------------------------------------------------------------
    def _send(self, kind: bytes, payload: bytes) -> bool:
        """One frame into the pipe, or ``False`` when it is full (or the writer is gone)."""
        try:
            os.write(self._fd, _HEADER.pack(1 + len(payload)) + kind + payload)  # ≤ PIPE_BUF: atomic
        except (BlockingIOError, BrokenPipeError):
            return False
        return True

    def _send_whole(self, frame: bytes, deadline: float) -> None:
        """The stop frame, of any length, waiting for room (nothing else writes once closed)."""
        while frame and self._process.is_alive() and time.monotonic() < deadline:
            if not select.select([], [self._fd], [], POLL_S)[1]:
                continue  # the pipe is full: the writer is still catching up
            try:
                frame = frame[os.write(self._fd, frame) :]
            except BlockingIOError:
                continue
            except BrokenPipeError:
                return

    def put(self, record: TickRecord) -> None:
        if self._closed or not self._send(TICK, pack(record)):
            self.dropped += 1

    def event(self, time_s: float, level: int, text: str) -> None:
        if self._closed or not self._send(EVENT, _EVENT.pack(time_s, level) + text.encode()[:MAX_EVENT_TEXT]):
            self.dropped += 1

    def close(self, summary: dict[str, str] | None = None) -> None:
        """Send the run summary, wait for the writer to finish the file (idempotent)."""
        if self._closed:
            return
        self._closed = True
        stop = json.dumps({"dropped": self.dropped, "summary": summary or {}}).encode()
        deadline = time.monotonic() + CLOSE_TIMEOUT_S
        self._send_whole(_HEADER.pack(1 + len(stop)) + STOP + stop, deadline)
        finished = False
        while time.monotonic() < deadline and (self._process.is_alive() or self._replies.poll(0)):
            if self._replies.poll(POLL_S):
                self.written, self.dropped = self._replies.recv()
                finished = True
                break
        if not finished:
            log.error("the MCAP writer process did not finish %s; a recovery read gets what it wrote", self.path)
        self._frames.close()
        self._process.join(timeout=5)
        if self._process.is_alive():
            self._process.kill()
        if self.dropped:
            log.warning("recorder dropped %d record(s): the writer could not keep up", self.dropped)


class _Frames:
    """Reads the length-prefixed frames of the pipe every ``POLL_S``, never on each write: a reader
    blocked on the pipe would be woken by every tick's write, and the scheduler tends to run the woken
    reader on the writer's CPU, in the middle of the control thread's tick (measured: +100 µs at p50)."""

    def __init__(self, connection: Connection) -> None:
        self.fd = connection.fileno()
        os.set_blocking(self.fd, False)
        self.buffer = bytearray()

    def read(self) -> list[bytes] | None:
        """The whole frames that arrived since the last call; ``None`` once the pipe is closed and empty."""
        closed = False
        while True:
            try:
                chunk = os.read(self.fd, 1 << 16)
            except BlockingIOError:
                break
            if not chunk:
                closed = True
                break
            self.buffer += chunk
        frames = []
        while len(self.buffer) >= _HEADER.size:
            (length,) = _HEADER.unpack_from(self.buffer)
            if len(self.buffer) < _HEADER.size + length:
                break
            frames.append(bytes(self.buffer[_HEADER.size : _HEADER.size + length]))
            del self.buffer[: _HEADER.size + length]
        return None if closed and not frames else frames


def _writer_main(spec: LogSpec, frames_in: Connection, replies: Connection) -> None:
    """The writer process: frames in, a finished MCAP out."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    terminated: list[float] = []
    signal.signal(signal.SIGTERM, lambda *_: terminated.append(time.monotonic()))
    try:
        recorder = build_recorder(spec, lossless=True)
    except Exception as exc:
        replies.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    replies.send(("ready", ""))
    dropped, summary = _write_until_stopped(recorder, _Frames(frames_in), terminated)
    recorder.dropped += dropped
    recorder.close(summary)
    with contextlib.suppress(OSError):  # the control process may be gone
        replies.send((recorder.written, recorder.dropped))


def _write_until_stopped(recorder: Recorder, frames: _Frames, terminated: list[float]) -> tuple[int, dict[str, str]]:
    """Hand every frame to ``recorder`` until the stop frame, the end of the pipe or the SIGTERM grace;
    returns the control process's drop count and the run summary."""
    while True:
        time.sleep(POLL_S)
        batch = frames.read()
        if batch is None:  # every writer end is closed: the control process is gone
            return 0, {"outcome": "the control process ended without closing the log; the writer finished it"}
        for frame in batch:
            kind, payload = frame[:1], frame[1:]
            if kind == TICK:
                recorder.put(unpack(payload))
            elif kind == EVENT:
                time_s, level = _EVENT.unpack_from(payload)
                recorder.event(time_s, level, payload[_EVENT.size :].decode(errors="replace"))
            elif kind == STOP:
                stop = json.loads(payload)
                return int(stop["dropped"]), {str(k): str(v) for k, v in stop["summary"].items()}
        if terminated and time.monotonic() - terminated[0] > TERM_GRACE_S:
            return 0, {"outcome": f"SIGTERM, and no close within {TERM_GRACE_S:g} s"}
