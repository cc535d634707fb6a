"""Tick records → ROS 2 message dicts (the encoders of ``mcap-ros2-support`` take dicts).

Vector tables of the messages are in ``docs/architecture.md#mcap-channels``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from salamander_rt.mocap.base import MocapPose

LOAD_NOTE = "effort = load estimate (fraction of max torque, from motor current; not a torque sensor)"


def stamp(time_ns: int) -> dict[str, int]:
    return {"sec": time_ns // 1_000_000_000, "nanosec": time_ns % 1_000_000_000}


def header(time_ns: int, frame_id: str = "") -> dict[str, object]:
    return {"stamp": stamp(time_ns), "frame_id": frame_id}


def joint_state(
    time_ns: int,
    names: Sequence[str],
    position: np.ndarray,
    velocity: np.ndarray | None = None,
    effort: np.ndarray | None = None,
) -> dict[str, object]:
    return {
        "header": header(time_ns),
        "name": list(names),
        "position": position.tolist(),
        "velocity": [] if velocity is None else velocity.tolist(),
        "effort": [] if effort is None else effort.tolist(),
    }


def pose_stamped(time_ns: int, pose: MocapPose, frame_id: str = "world") -> dict[str, object]:
    w, x, y, z = (float(v) for v in pose.quaternion_wxyz)
    px, py, pz = (float(v) for v in pose.position_m)
    return {
        "header": header(time_ns, frame_id),
        "pose": {"position": {"x": px, "y": py, "z": pz}, "orientation": {"x": x, "y": y, "z": z, "w": w}},
    }


def transform(time_ns: int, parent: str, child: str, t: Sequence[float], q_wxyz: Sequence[float]) -> dict[str, object]:
    return {
        "header": header(time_ns, parent),
        "child_frame_id": child,
        "transform": {
            "translation": {"x": t[0], "y": t[1], "z": t[2]},
            "rotation": {"x": q_wxyz[1], "y": q_wxyz[2], "z": q_wxyz[3], "w": q_wxyz[0]},
        },
    }


def log_message(time_ns: int, level: int, name: str, text: str) -> dict[str, object]:
    return {"stamp": stamp(time_ns), "level": level, "name": name, "msg": text, "file": "", "function": "", "line": 0}


def _fmt(value: float) -> str:
    return "nan" if math.isnan(value) else f"{value:.3f}"


def diagnostic_status(name: str, level: int, message: str, values: dict[str, float | int | str]) -> dict[str, object]:
    return {
        "level": level,
        "name": name,
        "message": message,
        "hardware_id": "",
        "values": [{"key": k, "value": _fmt(v) if isinstance(v, float) else str(v)} for k, v in values.items()],
    }
