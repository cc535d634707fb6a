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


MCL_CURRENT, MCL_FUTURE = 1, 2


def lock_memory() -> bool:
    """``mlockall(MCL_CURRENT | MCL_FUTURE)``: no page faults in the loop. Needs root or ``LimitMEMLOCK``."""
    import ctypes
    import ctypes.util

    libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        errno = ctypes.get_errno()
        log.warning("mlockall not permitted (%s); memory may be paged (set LimitMEMLOCK=infinity)", os.strerror(errno))
        return False
    log.info("memory locked (mlockall)")
    return True


def pin_thread(cpus: tuple[int, ...], what: str) -> bool:
    """Restrict the calling thread to ``cpus``; a CPU that does not exist is a warning."""
    try:
        os.sched_setaffinity(0, cpus)
    except (OSError, ValueError) as exc:
        log.warning("CPU affinity %s for the %s not possible (%s); any CPU", cpus, what, exc)
        return False
    log.info("%s pinned to CPU(s) %s", what, ",".join(map(str, cpus)))
    return True


CPU_DMA_LATENCY = "/dev/cpu_dma_latency"
_latency_requests: list[int] = []
"""Open ``/dev/cpu_dma_latency`` descriptors: the kernel honours a request while its file stays open."""


def limit_cpu_wakeup_latency(max_us: int, device: str = CPU_DMA_LATENCY) -> bool:
    """Ask the kernel (PM QoS) to keep every CPU out of idle states that take longer than ``max_us`` to
    leave, for the rest of the process. A halted CPU (a deep C-state, or a VM's halt-poll idle) wakes
    slowly and cold; on the 2-core bench VM this cut the loop's compute per tick from ≈ 150 to ≈ 40 µs
    at 100 Hz (``bench/loop_effects.py``). It costs idle power. Needs write access to the device (root,
    or a udev rule); otherwise logs a warning."""
    try:
        fd = os.open(device, os.O_WRONLY)
    except OSError as exc:
        log.warning("%s not writable (%s); CPU idle states stay as they are", device, exc)
        return False
    os.write(fd, max_us.to_bytes(4, "little", signed=True))
    _latency_requests.append(fd)
    log.info("CPU wake-up latency limited to %d us (%s held open)", max_us, device)
    return True


def release_cpu_wakeup_latency() -> None:
    """Drop every request made by :func:`limit_cpu_wakeup_latency` (the benchmarks switch it off and on)."""
    while _latency_requests:
        os.close(_latency_requests.pop())
