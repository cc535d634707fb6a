"""The interface every motion-capture source offers: the latest rigid-body pose.

Poses are in the robot's world frame (x forward at the start, y left, z up), metres and a unit
quaternion ``(w, x, y, z)``; ``capture_time_s`` is when the pose was captured, on the host clock.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from salamander_rt.frozen import direct_init


@direct_init
@dataclass(frozen=True)
class MocapPose:
    """One rigid-body pose; ``valid`` is false when the body was not tracked in that frame."""

    body: str
    capture_time_s: float
    position_m: NDArray[np.float64]
    quaternion_wxyz: NDArray[np.float64]
    valid: bool = True
    error_m: float = 0.0

    @property
    def yaw_rad(self) -> float:
        """Heading about the vertical axis (rad, + = left turn)."""
        return float(heading_rad(self.quaternion_wxyz))


def heading_rad(quaternion_wxyz: NDArray[np.float64]) -> NDArray[np.float64]:
    """Heading about the vertical axis (rad, + = left turn) of one quaternion ``(w, x, y, z)`` or of an
    ``(n, 4)`` array of them (numpy's ``arctan2``, vectorised or not, gives the same bits)."""
    w, x, y, z = quaternion_wxyz.T
    return np.asarray(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


class MocapSource(ABC):
    """A stream of poses for one body; :meth:`latest` never blocks."""

    @abstractmethod
    def latest(self) -> MocapPose | None:
        """The most recent pose, or ``None`` if none has arrived yet."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release sockets or files; the default has nothing to release."""
