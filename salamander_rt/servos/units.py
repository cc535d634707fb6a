"""Unit conversions between servo ticks and SI joint angles.

``angle_rad = sign * (tick - 512) * RAD_PER_TICK + zero_offset_rad`` where ``sign`` and
``zero_offset_rad`` come from the joint's calibration. Works on scalars and numpy arrays.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from salamander_rt.servos.specs import CENTER_TICK, POSITION_TICKS, RAD_PER_TICK


def ticks_to_rad(ticks: ArrayLike, sign: ArrayLike = 1.0, zero_offset_rad: ArrayLike = 0.0) -> NDArray[np.float64]:
    """Servo position ticks → calibrated joint angle in rad."""
    t = np.asarray(ticks, dtype=np.float64)
    offset = np.asarray(zero_offset_rad, dtype=np.float64)
    return np.asarray(np.asarray(sign, dtype=np.float64) * (t - CENTER_TICK) * RAD_PER_TICK + offset)


def rad_to_ticks(angle_rad: ArrayLike, sign: ArrayLike = 1.0, zero_offset_rad: ArrayLike = 0.0) -> NDArray[np.int64]:
    """Calibrated joint angle in rad → nearest servo position tick, clipped to 0–1023."""
    a = np.asarray(angle_rad, dtype=np.float64) - np.asarray(zero_offset_rad, dtype=np.float64)
    t = np.rint(a / (np.asarray(sign, dtype=np.float64) * RAD_PER_TICK)) + CENTER_TICK
    return np.asarray(np.clip(t, 0, POSITION_TICKS - 1), dtype=np.int64)


def quantize_rad(angle_rad: ArrayLike, sign: ArrayLike = 1.0, zero_offset_rad: ArrayLike = 0.0) -> NDArray[np.float64]:
    """Round an angle to what the servo can represent (one tick ≈ 0.293°)."""
    return ticks_to_rad(rad_to_ticks(angle_rad, sign, zero_offset_rad), sign, zero_offset_rad)
