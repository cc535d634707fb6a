"""The one ramp shape used for slow moves (settle, safe stop, pose): a half cosine, zero speed at both ends."""

from __future__ import annotations

import math


def smooth_step(fraction: float) -> float:
    """0 at ``fraction ≤ 0``, 1 at ``fraction ≥ 1``, ``½ − ½ cos(π·fraction)`` in between."""
    return 0.5 - 0.5 * math.cos(math.pi * min(1.0, max(0.0, fraction)))
