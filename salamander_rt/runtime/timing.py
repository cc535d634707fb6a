"""Per-tick timing: absolute deadlines, overrun counting with re-phasing, and statistics."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

log = logging.getLogger(__name__)

WARN_INTERVAL_S = 1.0
"""At most one overrun warning per this many seconds of loop time."""


@dataclass(frozen=True)
class TimingSummary:
    """Wake-up lateness and work time per tick, in microseconds."""

    lateness_p50_us: float = 0.0
    lateness_p99_us: float = 0.0
    lateness_max_us: float = 0.0
    compute_p50_us: float = 0.0
    compute_p99_us: float = 0.0
    compute_max_us: float = 0.0


class TickTimer:
    """Keeps the deadline schedule ``next = previous + period`` and counts what it misses.

    A tick that ends after the next deadline is an overrun; the missed deadlines are skipped (counted
    as overruns) so the loop re-phases onto the original grid instead of bursting to catch up.
    """

    def __init__(self, period_s: float) -> None:
        self.period_s = period_s
        self.overruns = 0
        self._lateness: list[float] = []
        self._compute: list[float] = []
        self._last_warning_s = -math.inf
        self._unreported = 0

    def finish_tick(self, deadline_s: float, lateness_s: float, compute_s: float, now_s: float) -> float:
        """Record one tick; return the next deadline."""
        self._lateness.append(lateness_s)
        self._compute.append(compute_s)
        next_deadline = deadline_s + self.period_s
        if now_s > next_deadline:
            missed = math.ceil((now_s - next_deadline) / self.period_s)
            self.overruns += missed
            self._unreported += missed
            next_deadline += missed * self.period_s
            if now_s - self._last_warning_s >= WARN_INTERVAL_S:
                log.warning("missed %d tick(s) at %.0f Hz (total %d)", self._unreported, 1.0 / self.period_s, self.overruns)
                self._last_warning_s = now_s
                self._unreported = 0
        return next_deadline

    def summary(self) -> TimingSummary:
        if not self._lateness:
            return TimingSummary()
        lateness = np.asarray(self._lateness) * 1e6
        compute = np.asarray(self._compute) * 1e6
        return TimingSummary(
            lateness_p50_us=float(np.percentile(lateness, 50)),
            lateness_p99_us=float(np.percentile(lateness, 99)),
            lateness_max_us=float(lateness.max()),
            compute_p50_us=float(np.percentile(compute, 50)),
            compute_p99_us=float(np.percentile(compute, 99)),
            compute_max_us=float(compute.max()),
        )
