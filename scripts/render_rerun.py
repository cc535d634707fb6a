"""Screenshots of Rerun views for the docs: a headless viewer (software Vulkan is enough) opens an
``.rrd``, the time cursor is put at a chosen time, and the viewer saves the window.

Run: ``.venv/bin/python scripts/render_rerun.py RRD PNG [--time S] [--size 1600x1000]``; needs a
Vulkan driver (Debian's ``mesa-vulkan-drivers``). ``scripts/render_docs.py --rerun`` makes the three
pictures in ``docs/img``. Not used by the tests, which read the ``.rrd`` back instead.
"""

from __future__ import annotations

import argparse
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from rerun.experimental import ViewerClient

RERUN = str(Path(sys.executable).with_name("rerun"))
LOAD_TIMEOUT_S = 60.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def screenshot(rrd: Path, png: Path, *, time_s: float | None = None, size: str = "1600x1000") -> None:
    port = _free_port()
    cmd = [RERUN, "--headless", "--hide-welcome-screen", "--window-size", size, "--bind", "127.0.0.1"]
    viewer = subprocess.Popen(
        [*cmd, "--port", str(port)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True
    )
    try:
        client = _connect(f"rerun+http://127.0.0.1:{port}/proxy")
        client.open(str(rrd.resolve()))
        deadline = time.monotonic() + LOAD_TIMEOUT_S
        while time.monotonic() < deadline:  # the viewer says when it has everything
            state = client.get_state()
            if not state.loading and state.recordings:
                break
            time.sleep(0.2)
        if time_s is not None:
            client.set_time("time", duration=time_s, play_state="paused")
        for _ in range(3):  # a few frames so that every view has laid itself out
            client.get_state()
            time.sleep(0.5)
        png.parent.mkdir(parents=True, exist_ok=True)
        client.save_screenshot(str(png.resolve()))
    finally:
        os.killpg(viewer.pid, signal.SIGTERM)  # the wrapper leaves its native child otherwise
        viewer.wait(timeout=20)


def _connect(url: str) -> ViewerClient:
    deadline = time.monotonic() + LOAD_TIMEOUT_S
    while True:
        try:
            client = ViewerClient.connect(url)
            client.get_state()
            return client
        except Exception:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rrd", type=Path)
    parser.add_argument("png", type=Path)
    parser.add_argument("--time", type=float, default=None, metavar="S", help="time cursor (s since the first tick)")
    parser.add_argument("--size", default="1600x1000")
    args = parser.parse_args()
    screenshot(args.rrd, args.png, time_s=args.time, size=args.size)
    print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
