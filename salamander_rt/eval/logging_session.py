"""Wiring a run to its MCAP log: file name, metadata, robot description, stance and kinematics."""

from __future__ import annotations

import datetime as dt
import importlib.metadata
import platform
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from salamander_rt import __version__
from salamander_rt.config import Calibration
from salamander_rt.control.gait import GaitParams, stance_mask
from salamander_rt.control.policy import OnnxPolicy
from salamander_rt.record.recorder import Recorder
from salamander_rt.sim.kinematics import Kinematics
from salamander_rt.sim.urdf import build_urdf

if TYPE_CHECKING:
    from salamander_rt.eval.recorder_process import RecorderProcess

VERSIONED = ("mujoco", "numpy", "dynamixel-sdk", "mcap", "mcap-ros2-support", "onnxruntime", "rerun-sdk")


def default_log_path(log_dir: Path, backend_name: str, now: dt.datetime | None = None) -> Path:
    """``<log_dir>/<UTC timestamp>-<backend>.mcap``, e.g. ``logs/20261213T081500Z-sim.mcap``."""
    stamp = (now or dt.datetime.now(dt.UTC)).strftime("%Y%m%dT%H%M%SZ")
    return log_dir / f"{stamp}-{backend_name}.mcap"


def _git_commit() -> str:
    try:
        done = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent, capture_output=True, text=True, timeout=5
        )
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return done.stdout.strip() if done.returncode == 0 else ""


def run_metadata(
    calibration: Calibration,
    backend_name: str,
    spine_name: str,
    extra: dict[str, str],
    policy: dict[str, str] | None = None,
) -> dict[str, dict[str, str]]:
    versions = {"salamander-rt": __version__, "python": platform.python_version()}
    for name in VERSIONED:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            versions[name] = "not installed"
    commit = _git_commit()
    return {
        "run": {"backend": backend_name, "spine": spine_name, "git_commit": commit or "none", **extra},
        "config": {
            "robot.toml": calibration.robot.source.read_text(encoding="utf-8"),
            "twin.toml": calibration.twin.source.read_text(encoding="utf-8"),
        },
        "calibration": {
            j.name: f"id={j.servo_id} sign={j.sign} zero_offset_rad={j.zero_offset_rad}"
            for j in calibration.robot.joints
        },
        "versions": versions,
        "policy": {"controller": spine_name, **(policy or {"sha256": "none"})},
    }


@dataclass(frozen=True)
class LogSpec:
    """Everything a run's recorder is built from; picklable, so a writer process can build it too."""

    path: Path
    calibration: Calibration
    backend_name: str
    spine_name: str
    clock_now_s: float
    epoch_ns: int
    """Wall-clock time at ``clock_now_s``: the log's timeline starts where the run did, not where the
    writer happened to start."""
    extra: dict[str, str]
    policy: dict[str, str] | None = None
    """:meth:`OnnxPolicy.describe` of the policy spine, for the ``policy`` metadata record."""


def build_recorder(spec: LogSpec, *, lossless: bool) -> Recorder:
    """The in-process recorder (writer thread) of ``spec``."""
    spec.path.parent.mkdir(parents=True, exist_ok=True)
    gait = GaitParams.from_config(spec.calibration.robot.gait)
    return Recorder(
        spec.path,
        spec.calibration.robot,
        clock_now_s=spec.clock_now_s,
        epoch_ns=spec.epoch_ns,
        metadata=run_metadata(spec.calibration, spec.backend_name, spec.spine_name, spec.extra, spec.policy),
        robot_description=build_urdf(spec.calibration),
        stance=lambda phase: [bool(s) for s in stance_mask(phase, gait)],
        kinematics=Kinematics(spec.calibration).frames,
        lossless=lossless,
    )


def open_recorder(
    path: Path,
    calibration: Calibration,
    backend_name: str,
    spine_name: str,
    clock_now_s: float,
    extra: dict[str, str],
    *,
    lossless: bool = False,
    policy: OnnxPolicy | None = None,
    process: bool = False,
) -> Recorder | RecorderProcess:
    """The run's recorder; a ``policy`` is described in the ``policy`` metadata record and its
    faults go to ``/events``. ``process`` puts the MCAP encoding in a process of its own (real-time
    runs: the writer thread's Python would hold the GIL the control thread needs); lock-step runs
    keep the thread (``lossless``: their simulated clock can wait for it)."""
    description = policy.describe() if policy else None
    spec = LogSpec(path, calibration, backend_name, spine_name, clock_now_s, time.time_ns(), extra, description)
    if process and lossless:
        raise ValueError("a lossless recorder waits for its writer: that is the in-process one")
    if process:
        from salamander_rt.eval.recorder_process import RecorderProcess

        recorder: Recorder | RecorderProcess = RecorderProcess(spec)
    else:
        recorder = build_recorder(spec, lossless=lossless)
    if policy is not None:
        policy.events = recorder.event
    return recorder
