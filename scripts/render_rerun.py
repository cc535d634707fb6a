"""Screenshots of the Rerun views for the docs: a headless viewer (software Vulkan is enough) opens an
``.rrd`` (or receives a live run), the time cursor is put at a chosen time, and the viewer saves its
window through its control API (``rerun.experimental.ViewerClient``).

Run: ``.venv/bin/python scripts/render_rerun.py`` makes ``docs/img/rerun-{live,replay,compare}.png``;
``.venv/bin/python scripts/render_rerun.py RRD PNG [--time S]`` shoots one file. Needs a Vulkan
driver (Debian's ``mesa-vulkan-drivers``). Not used by the tests, which read the ``.rrd`` back instead.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rerun.experimental import ViewerClient

RERUN = str(Path(sys.executable).with_name("rerun"))
CLI = str(Path(sys.executable).with_name("salamander-rt"))
REPO = Path(__file__).resolve().parents[1]
CALIBRATION, IMG = REPO / "calibration", REPO / "docs" / "img"
LOAD_TIMEOUT_S = 60.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class HeadlessViewer:
    """``rerun --headless`` on a free loopback port, in its own process group (the Python wrapper
    leaves its native child running when killed alone)."""

    def __init__(self, size: str = "1600x1000") -> None:
        self.port = _free_port()
        self.url = f"rerun+http://127.0.0.1:{self.port}/proxy"
        cmd = [RERUN, "--headless", "--hide-welcome-screen", "--window-size", size, "--bind", "127.0.0.1"]
        self.proc = subprocess.Popen(
            [*cmd, "--port", str(self.port)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        self.client = _connect(self.url)

    def wait_loaded(self) -> None:
        deadline = time.monotonic() + LOAD_TIMEOUT_S
        while time.monotonic() < deadline:  # the viewer says when it has everything
            state = self.client.get_state()
            if not state.loading and state.recordings:
                return
            time.sleep(0.2)

    def shoot(self, png: Path, time_s: float | None = None) -> None:
        if time_s is not None:
            self.client.set_time("time", duration=time_s, play_state="paused")
        for _ in range(3):  # a few frames so that every view has laid itself out
            self.client.get_state()
            time.sleep(0.5)
        png.parent.mkdir(parents=True, exist_ok=True)
        self.client.save_screenshot(str(png.resolve()))

    def close(self) -> None:
        os.killpg(self.proc.pid, signal.SIGTERM)
        self.proc.wait(timeout=20)


def screenshot(rrd: Path, png: Path, *, time_s: float | None = None, size: str = "1600x1000") -> None:
    viewer = HeadlessViewer(size)
    try:
        viewer.client.open(str(rrd.resolve()))
        viewer.wait_loaded()
        viewer.shoot(png, time_s)
    finally:
        viewer.close()


def live_screenshot(png: Path, log_dir: Path, after_s: float = 6.0) -> None:
    """A real-time sim run streaming to the viewer (``--rerun connect:``), shot while it walks."""
    viewer = HeadlessViewer()
    run = [CLI, "run", "--backend", "sim", "--spine", "sine", "--duration", "12", "--realtime"]
    proc = subprocess.Popen(
        [*run, "--log", str(log_dir), "--rerun", f"connect:{viewer.url}"], stdout=subprocess.DEVNULL
    )
    try:
        time.sleep(after_s)  # a docs picture, not a test: "some seconds into the walk" is what is wanted
        viewer.client.set_time("time", play_state="following")
        viewer.shoot(png)
    finally:
        proc.wait(timeout=60)
        viewer.close()


def perturbed_log(folder: Path, scale: float) -> Path:
    """A 12 s sim log made by a twin with foot friction and XL-320 P gain × ``scale``."""
    config = folder / "calibration"
    shutil.copytree(CALIBRATION, config)
    twin = config / "twin.toml"
    text = twin.read_text().replace("foot_friction = 0.9 ", f"foot_friction = {0.9 * scale:.3f} ")
    twin.write_text(text.replace("p_gain = 32                   # factory", f"p_gain = {round(32 * scale)}  # factory"))
    run = [CLI, "run", "--backend", "sim", "--spine", "sine", "--duration", "12", "--config", str(config)]
    subprocess.run([*run, "--log", str(folder)], check=True, capture_output=True)
    [path] = folder.glob("*.mcap")
    return path


def docs() -> None:
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        live_screenshot(IMG / "rerun-live.png", folder / "live")
        [log] = (folder / "live").glob("*.mcap")
        subprocess.run([CLI, "replay", str(log), "--save", str(folder / "replay.rrd")], check=True)
        screenshot(folder / "replay.rrd", IMG / "rerun-replay.png", time_s=9.0)
        perturbed = perturbed_log(folder / "perturbed", 0.6)
        cmd = [CLI, "compare", str(perturbed), "--save", str(folder / "compare.rrd")]
        subprocess.run(cmd, check=True)
        screenshot(folder / "compare.rrd", IMG / "rerun-compare.png", time_s=10.0)
    print(f"wrote {IMG}/rerun-live.png, rerun-replay.png, rerun-compare.png")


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
    parser.add_argument("rrd", type=Path, nargs="?", help="one recording to shoot (default: the docs pictures)")
    parser.add_argument("png", type=Path, nargs="?")
    parser.add_argument("--time", type=float, default=None, metavar="S", help="time cursor (s since the first tick)")
    parser.add_argument("--size", default="1600x1000")
    args = parser.parse_args()
    if args.rrd is None:
        docs()
        return
    screenshot(args.rrd, args.png or args.rrd.with_suffix(".png"), time_s=args.time, size=args.size)
    print(f"wrote {args.png}")


if __name__ == "__main__":
    main()
