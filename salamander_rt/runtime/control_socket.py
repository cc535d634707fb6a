"""The daemon's local control socket: a Unix stream socket speaking JSON lines.

One request per line, one reply per line::

    → {"cmd": "status"}                      ← {"ok": true, "state": "armed", ...}
    → {"cmd": "set", "key": "frequency_hz", "value": 0.8}
    → not json                               ← {"ok": false, "error": "malformed JSON: ..."}

The socket file gets ``mode`` (default 0660) right after ``bind`` and before ``listen``, inside a
directory the service manager creates (``RuntimeDirectory=``), so only the daemon's user and group
can connect; there is no network listener. Each client has its own thread, so several can be
connected at once; every request is handed to ``handler`` (the daemon's queue) and changes nothing
unless it is well-formed. A line longer than ``max_line`` bytes is refused and the connection closed.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import struct
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

MAX_LINE = 4096
"""Longest request line in bytes (requests are a few dozen)."""


def peer_uid(conn: socket.socket) -> int:
    """The connecting process's user id (``SO_PEERCRED``), for the log."""
    creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    return int(struct.unpack("3i", creds)[1])


def parse_request(line: bytes) -> tuple[dict[str, Any] | None, str | None]:
    """``(request, None)`` for a JSON object with a string ``cmd``; ``(None, error)`` otherwise."""
    try:
        message = json.loads(line.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        return None, f"malformed JSON: {exc}"
    if not isinstance(message, dict) or not isinstance(message.get("cmd"), str):
        return None, 'a request is a JSON object with a string "cmd", e.g. {"cmd": "status"}'
    return message, None


class ControlSocket:
    """Listens on ``path`` until :meth:`close`; ``handler`` turns a request into a reply."""

    def __init__(
        self,
        path: Path,
        handler: Callable[[dict[str, Any]], dict[str, Any]],
        *,
        mode: int = 0o660,
        max_line: int = MAX_LINE,
    ) -> None:
        self.path = path
        self.handler = handler
        self.mode = mode
        self.max_line = max_line
        self._sock: socket.socket | None = None
        self._threads: list[threading.Thread] = []
        self._closed = threading.Event()

    def start(self) -> None:
        """Bind (replacing a stale socket file), set the mode, listen, accept in a thread."""
        self.path.parent.mkdir(parents=True, exist_ok=True, mode=0o750)
        if self.path.is_socket():
            self.path.unlink()
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
        old_umask = os.umask(0o177)  # the file is never wider than 0600 between bind and chmod
        try:
            sock.bind(str(self.path))
        finally:
            os.umask(old_umask)
        os.chmod(self.path, self.mode)
        sock.listen(8)
        self._sock = sock
        thread = threading.Thread(target=self._accept, name="control-socket", daemon=True)
        thread.start()
        self._threads.append(thread)
        log.info("control socket %s (mode %04o)", self.path, self.mode)

    def close(self) -> None:
        self._closed.set()
        if self._sock is not None:
            with contextlib.suppress(OSError):
                self._sock.shutdown(socket.SHUT_RDWR)
            self._sock.close()
            self._sock = None
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()

    def _accept(self) -> None:
        assert self._sock is not None
        sock = self._sock
        while not self._closed.is_set():
            try:
                conn, _ = sock.accept()
            except OSError:
                return
            thread = threading.Thread(target=self._serve, args=(conn,), name="control-client", daemon=True)
            thread.start()

    def _serve(self, conn: socket.socket) -> None:
        with conn:
            uid = peer_uid(conn)
            buffer = b""
            while not self._closed.is_set():
                try:
                    chunk = conn.recv(4096)
                except OSError:
                    return
                if not chunk:
                    return
                buffer += chunk
                while b"\n" in buffer:
                    line, buffer = buffer.split(b"\n", 1)
                    if len(line) > self.max_line:
                        self._send(conn, {"ok": False, "error": f"request line longer than {self.max_line} bytes"})
                        return
                    if line.strip():
                        self._send(conn, self._answer(line, uid))
                if len(buffer) > self.max_line:
                    self._send(conn, {"ok": False, "error": f"request line longer than {self.max_line} bytes"})
                    return

    def _answer(self, line: bytes, uid: int) -> dict[str, Any]:
        message, error = parse_request(line)
        if message is None:
            log.warning("control socket: refused a request from uid %d: %s", uid, error)
            return {"ok": False, "error": error}
        log.info("control socket: %s from uid %d", message.get("cmd"), uid)
        return self.handler(message)

    @staticmethod
    def _send(conn: socket.socket, reply: dict[str, Any]) -> None:
        with contextlib.suppress(OSError):
            conn.sendall(json.dumps(reply).encode() + b"\n")


def request(path: Path, message: dict[str, Any], timeout_s: float = 20.0) -> dict[str, Any]:
    """Client side (``salamander-rt ctl``): send one request, return the reply."""
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(timeout_s)
        sock.connect(str(path))
        sock.sendall(json.dumps(message).encode() + b"\n")
        data = b""
        while not data.endswith(b"\n"):
            chunk = sock.recv(65536)
            if not chunk:
                break
            data += chunk
    reply: dict[str, Any] = json.loads(data.decode("utf-8"))
    return reply
