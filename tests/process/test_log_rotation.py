"""A daemon's log over days: rotation by time and size, every file finished and readable alone, a set
read back as one run, pruning past a budget, and a full disk that costs records but never the loop."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from salamander_rt.config.calibration import Calibration
from salamander_rt.core.errors import SalamanderError
from salamander_rt.core.frames import JointCommand, SensorFrame
from salamander_rt.core.tick import TickRecord
from salamander_rt.record.inspect import inspect_set
from salamander_rt.record.reader import read_series
from salamander_rt.record.rotation import RotatingRecorder, Rotation
from salamander_rt.record.spec import LogSpec
from salamander_rt.runtime.control_socket import request
from tests.support.daemon_process import DaemonProcess
from tests.support.emulator_process import run_cli

PERIOD_S = 0.01


RNG = np.random.default_rng(0)


def record(tick: int) -> TickRecord:
    """A tick with measured values that compress like real ones do (not at all)."""
    n = 9
    position, velocity, load = RNG.normal(size=(3, n))
    frame = SensorFrame(tick * PERIOD_S, position, velocity, load, np.zeros(n, dtype=bool))
    return TickRecord(tick, "walk", tick * PERIOD_S, tick * PERIOD_S, 0.0, frame, None, JointCommand(position))


def spec(calibration: Calibration, folder: Path) -> LogSpec:
    path = folder / "20261217T080000Z-daemon-replay.mcap"
    return LogSpec(path, calibration, "replay", "off", 0.0, time.time_ns(), {"mode": "daemon"})


def test_rotation_by_time_finishes_every_file_and_the_set_counts_every_tick_once(
    calibration: Calibration, tmp_path: Path
) -> None:
    recorder = RotatingRecorder(spec(calibration, tmp_path), Rotation(rotate_s=1.0))
    for tick in range(350):
        recorder.put(record(tick))
    recorder.close({"outcome": "completed"})
    files = sorted(tmp_path.glob("*.mcap"))
    assert [f.name.split(".")[1] for f in files] == ["0000", "0001", "0002", "0003"]
    result = inspect_set(files[::-1])  # any order
    assert all(r.finished for r in result.files) and [r.sequence for r in result.files] == [0, 1, 2, 3]
    assert [r.ticks for r in result.files] == [100, 100, 100, 50]
    assert result.ticks == 350 and result.duplicates == 0 and result.missing_sequences == []
    assert len({r.run_id for r in result.files}) == 1 and result.files[0].run_id
    for r in result.files:  # each file opens alone: config, URDF, its own summary
        assert "config" in r.metadata and "/robot_description" in {t.topic for t in r.topics}
        assert r.metadata["run_summary"]["outcome"] == ("completed" if r.sequence == 3 else "rotated")
    assert result.files[-1].metadata["run_summary"]["set_ticks"] == "350"
    series, _ = read_series(files)
    assert len(series) == 350 and np.all(np.diff(series.time_s) > 0)
    alone, _ = read_series(files[2])
    assert len(alone) == 100


def test_rotation_by_size_and_the_budget_prunes_the_oldest(calibration: Calibration, tmp_path: Path) -> None:
    mine = tmp_path / "20260101T000000Z-sim.mcap"  # a person's run in the same folder is never pruned
    mine.write_bytes(b"x" * 1000)
    recorder = RotatingRecorder(spec(calibration, tmp_path), Rotation(rotate_bytes=150_000, budget_bytes=400_000))
    for tick in range(3000):  # the rotating recorder writes in the caller's thread: nothing to wait for
        recorder.put(record(tick))
    recorder.close({"outcome": "completed"})
    files = sorted(tmp_path.glob("*-daemon-*.mcap"))
    assert mine.exists() and recorder.pruned > 0 and recorder.sequence + 1 == len(files) + recorder.pruned
    assert sum(f.stat().st_size for f in files) <= 400_000 + 200_000  # the budget, plus the file being written
    result = inspect_set(files)
    assert result.missing_sequences == [] and result.files[0].sequence == recorder.pruned
    assert result.ticks == int(result.files[-1].metadata["run_summary"]["set_ticks"]) - _pruned_ticks(recorder)
    done = run_cli("log", "info", *map(str, files))
    assert done.returncode == 0 and f"set of {len(files)} file(s)" in done.stdout


def _pruned_ticks(recorder: RotatingRecorder) -> int:
    return recorder.ticks - sum(r.ticks for r in inspect_set(list(recorder.files[recorder.pruned :])).files)


def _privileged(command: list[str]) -> list[str]:
    """``command`` as root: itself when we are root, else through ``sudo -n`` (never a password prompt)."""
    return command if os.geteuid() == 0 else ["sudo", "-n", *command]


@contextlib.contextmanager
def small_tmpfs(folder: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` on ``folder``, owned by us: mounted as root, or through ``sudo -n`` on a machine
    (a CI runner) where the tests run as a user with sudo. Skips only where neither can mount."""
    folder.mkdir()
    options = f"size={size},uid={os.getuid()},gid={os.getgid()},mode=0755"
    mount = _privileged(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)])
    try:
        done = subprocess.run(mount, capture_output=True)
    except FileNotFoundError as missing:  # no sudo on a non-root machine
        pytest.skip(f"cannot mount a tmpfs here ({missing}); the full-disk test needs root or sudo")
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({done.stderr.decode().strip()}); the full-disk test needs one")
    try:
        yield folder
    finally:
        subprocess.run(_privileged(["umount", "-l", str(folder)]), check=False, capture_output=True)


def fill(folder: Path) -> Path:
    """Write a file until the disk is full."""
    filler = folder / "filler"
    with contextlib.suppress(OSError), filler.open("wb") as f:
        while True:
            f.write(b"\0" * 65536)
            f.flush()
    return filler


Status = dict[str, Any]
WAIT_S = 30.0
"""How long a status may take to come true; it ends a test whose daemon is stuck (a slow machine only
makes the waits longer)."""


def wait_status(sock: Path, predicate: Callable[[Status], bool], timeout_s: float = WAIT_S) -> Status:
    """The first status (polled every 0.1 s) for which ``predicate`` holds; the last one at the deadline."""
    deadline = time.monotonic() + timeout_s
    while not sock.exists() and time.monotonic() < deadline:  # the daemon is starting
        time.sleep(0.1)
    while True:
        status = request(sock, {"cmd": "status"})
        if predicate(status) or time.monotonic() > deadline:
            return status
        time.sleep(0.1)


def ticks_after(status: Status, ticks: int) -> Callable[[Status], bool]:
    """``ticks`` loop slots after ``status`` (the daemon's ``tick`` is its slot counter)."""
    return lambda now: int(now["tick"]) >= int(status["tick"]) + ticks


@pytest.mark.slow  # a wall-clock bound (the overruns while the disk is full), the margin stated at the assert
def test_a_full_disk_drops_and_counts_records_and_the_loop_keeps_its_rate(tmp_path: Path) -> None:
    with small_tmpfs(tmp_path / "logs", "3m") as logs:
        with DaemonProcess(tmp_path, "--backend", "replay", "--log", str(logs)) as daemon:
            sock = daemon.socket
            assert wait_status(sock, lambda s: True)["state"] == "disarmed"  # the socket answers
            request(sock, {"cmd": "arm"})
            walking = request(sock, {"cmd": "walk"})
            assert walking["state"] == "walking"
            before = wait_status(sock, ticks_after(walking, 100))  # a second of walking, logged
            assert before["log"]["writing"] and before["log"]["dropped"] == 0, before
            filler = fill(logs)
            failing = wait_status(sock, lambda s: not s["log"]["writing"])
            assert not failing["log"]["writing"] and "No space left" in failing["log"]["error"], failing
            full = wait_status(sock, ticks_after(failing, 200))  # two seconds of walking on a full disk
            assert ticks_after(failing, 200)(full) and full["log"]["dropped"] > 0 and full["state"] == "walking"
            filler.unlink()
            back = wait_status(sock, lambda s: s["log"]["writing"])
            assert back["log"]["writing"], back
            assert ticks_after(back, 50)(wait_status(sock, ticks_after(back, 50)))  # logged again a while
            assert daemon.terminate() == 0, daemon.log()
        # The loop never waits for the log (the writer process drops what it cannot write), so the slots
        # it missed while the disk was full are the machine's, not the disk's: on an idle machine none,
        # and 10 % is the goal (a bench figure). The bound is what a loop blocked on a full disk would
        # break at once, a missed deadline for every tick it ran; a loaded machine would have to make
        # the loop miss every other deadline for two seconds to break it.
        slots = int(full["tick"]) - int(before["tick"])
        missed = int(full["overruns"]) - int(before["overruns"])
        assert missed < slots / 2, (before, full)
        out = daemon.log()
        assert "log: cannot write" in out and "log: writing again" in out
        files = sorted(logs.glob("*.mcap"))
        result = inspect_set(files)
    assert len(files) >= 2 and result.files[-1].finished and result.files[0].sequence == 0
    assert result.dropped_ticks is not None and result.dropped_ticks > 0
    assert result.accounted, (result.ticks, result.dropped_ticks, result.offered_ticks)
    print(json.dumps({"ticks": result.ticks, "dropped": result.dropped_ticks, "offered": result.offered_ticks}))


def test_files_of_two_runs_are_not_one_set(calibration: Calibration, tmp_path: Path) -> None:
    for name in ("a", "b"):
        folder = tmp_path / name
        folder.mkdir()
        recorder = RotatingRecorder(spec(calibration, folder), Rotation(rotate_s=0.5))
        for tick in range(60):
            recorder.put(record(tick))
        recorder.close({"outcome": "completed"})
    mixed = [*sorted((tmp_path / "a").glob("*.mcap")), *sorted((tmp_path / "b").glob("*.mcap"))[:1]]
    with pytest.raises(SalamanderError, match="2 different runs"):
        inspect_set(mixed)
    with pytest.raises(SalamanderError, match="one rotated run"):
        read_series(mixed)
    done = run_cli("replay", *map(str, sorted((tmp_path / "a").glob("*.mcap"))), "--save", str(tmp_path / "a.rrd"))
    assert done.returncode == 0 and "60 ticks" in done.stdout, done.stderr


def test_a_log_folder_that_goes_away_costs_records_until_it_is_back(calibration: Calibration, tmp_path: Path) -> None:
    folder = tmp_path / "logs"
    statuses: list[dict[str, object]] = []
    clock = [0.0]
    recorder = RotatingRecorder(
        spec(calibration, folder), Rotation(rotate_s=1.0), on_status=statuses.append, clock=lambda: clock[0]
    )
    for tick in range(150):  # 0000 finished at 1 s, 0001 open (written in this thread, as each put returns)
        recorder.put(record(tick))
    assert recorder.status()["files"] == 2 and recorder.ticks == 100
    moved = tmp_path / "moved"
    folder.rename(moved)  # the folder is gone, and a file now sits where it was: nothing can be opened there
    folder.write_text("not a folder")
    for tick in range(150, 260):  # 0001 lives on (its file is open); the next one cannot be made
        recorder.put(record(tick))
        clock[0] += 0.01
    assert not recorder.status()["writing"] and "cannot open a new log" in str(recorder.status()["error"])
    assert recorder.dropped_ticks > 0
    folder.unlink()
    folder.mkdir()
    clock[0] += 2.0  # the next retry is due
    for tick in range(260, 300):
        recorder.put(record(tick))
    recorder.close({"outcome": "completed"})
    assert any(s["writing"] for s in statuses[-2:]) and recorder.status()["error"] is None
    files = sorted(moved.glob("*.mcap")) + sorted(folder.glob("*.mcap"))
    result = inspect_set(files)
    assert all(f.finished for f in result.files)
    assert result.ticks + recorder.dropped_ticks == 300 and result.duplicates == 0
