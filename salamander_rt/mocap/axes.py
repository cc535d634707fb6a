"""Axis conventions: Motive streams Y-up; the robot's world is Z-up (x forward, y left).

The change of basis is a +90° rotation about x: ``(x, y, z)_robot = (x, -z, y)_motive``. Positions
map by that rotation; orientations by conjugation (``q_robot = r ⊗ q_motive ⊗ r⁻¹``), so both the world
and the rigid body's own axes follow the same convention. Quaternions are (w, x, y, z).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

_H = math.sqrt(0.5)
Y_UP_TO_Z_UP = np.array([_H, _H, 0.0, 0.0])
"""The rotation (w, x, y, z) that takes Motive's Y-up axes to the robot's Z-up axes."""


def quat_multiply(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    aw, ax, ay, az = np.asarray(a, dtype=np.float64)
    bw, bx, by, bz = np.asarray(b, dtype=np.float64)
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_conjugate(q: ArrayLike) -> NDArray[np.float64]:
    w, x, y, z = np.asarray(q, dtype=np.float64)
    return np.array([w, -x, -y, -z])


def rotate(q: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """Rotate vector ``v`` by unit quaternion ``q``."""
    p = np.concatenate([[0.0], np.asarray(v, dtype=np.float64)])
    return quat_multiply(quat_multiply(q, p), quat_conjugate(q))[1:]


def y_up_to_z_up(position: ArrayLike, quat_wxyz: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A Motive (Y-up) pose in the robot's Z-up world."""
    r = Y_UP_TO_Z_UP
    return rotate(r, position), quat_multiply(quat_multiply(r, quat_wxyz), quat_conjugate(r))


def z_up_to_y_up(position: ArrayLike, quat_wxyz: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The inverse: a robot-frame pose as Motive would stream it (used by the emulator)."""
    r = quat_conjugate(Y_UP_TO_Z_UP)
    return rotate(r, position), quat_multiply(quat_multiply(r, quat_wxyz), quat_conjugate(r))
