"""Wiring a run to its MCAP log: file name, metadata, robot description, stance and kinematics."""

from __future__ import annotations

import datetime as dt
import importlib.metadata
import platform
import subprocess
from pathlib import Path

from salamander_rt import __version__
from salamander_rt.config import Calibration
from salamander_rt.control.gait import GaitParams, stance_mask
from salamander_rt.control.policy import OnnxPolicy
from salamander_rt.record.recorder import Recorder
from salamander_rt.sim.kinematics import Kinematics
from salamander_rt.sim.urdf import build_urdf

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
) -> Recorder:
    """The run's recorder; a ``policy`` is described in the ``policy`` metadata record and its
    faults go to ``/events``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    gait = GaitParams.from_config(calibration.robot.gait)
    recorder = Recorder(
        path,
        calibration.robot,
        clock_now_s=clock_now_s,
        metadata=run_metadata(calibration, backend_name, spine_name, extra, policy.describe() if policy else None),
        robot_description=build_urdf(calibration),
        stance=lambda phase: [bool(s) for s in stance_mask(phase, gait)],
        kinematics=Kinematics(calibration).frames,
        lossless=lossless,
    )
    if policy is not None:
        policy.events = recorder.event
    return recorder
