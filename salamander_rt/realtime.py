"""Real-time scheduling for the calling thread, degrading with a warning where it is not permitted."""

from __future__ import annotations

import logging
import os

log = logging.getLogger(__name__)


def use_realtime_priority(priority: int, what: str) -> bool:
    """SCHED_FIFO at ``priority`` for the calling thread only (threads started earlier keep theirs).

    Needs root or ``LimitRTPRIO``; otherwise logs a warning and leaves normal scheduling."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (PermissionError, OSError) as exc:
        log.warning("SCHED_FIFO %d for the %s not permitted (%s); normal scheduling", priority, what, exc)
        return False
    log.info("%s runs at SCHED_FIFO priority %d", what, priority)
    return True
