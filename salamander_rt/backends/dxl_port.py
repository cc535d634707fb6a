"""The serial port under dynamixel-sdk: a monotonic clock, a timeout that matches the adapter, and
the FTDI latency-timer check.

The stock ``PortHandler`` times packets with ``time.time()`` (jumps with NTP) and allows
``2 × 16 ms + 2 ms`` for every reply because it assumes the FTDI default latency timer of 16 ms, so
one missing reply costs ≈ 34 ms. This subclass uses ``time.monotonic()`` and
``bytes × byte time + 2 × latency_timer_ms + replies × return delay + margin_ms`` with the latency
timer the port really has and the servos' Return Delay Time (the maximum, 508 µs, until arming has set
it). The margin covers the host's and the emulator's scheduling jitter.
"""

from __future__ import annotations

import os
import select
import time
from pathlib import Path

from dynamixel_sdk import PortHandler

SYSFS_USB_SERIAL = Path("/sys/bus/usb-serial/devices")
DEFAULT_LATENCY_TIMER_MS = 1.0
TIMEOUT_MARGIN_MS = 1.5
MAX_RETURN_DELAY_MS = 0.508
MIN_STATUS_BYTES = 17
"""A status packet carrying the 6-byte feedback block; used to estimate how many replies a timeout covers."""


def latency_timer_ms(port: str, sysfs: Path = SYSFS_USB_SERIAL) -> float | None:
    """The FTDI latency timer of ``port`` (symlinks such as /dev/u2d2 resolved), or ``None`` when the
    port is not a USB-serial device (e.g. a pty)."""
    tty = Path(os.path.realpath(port)).name
    try:
        return float((sysfs / tty / "latency_timer").read_text().strip())
    except (OSError, ValueError):
        return None


class MonotonicPortHandler(PortHandler):  # type: ignore[misc]
    """``PortHandler`` with a monotonic clock and a packet timeout for a given latency timer."""

    def __init__(
        self, port_name: str, latency_ms: float = DEFAULT_LATENCY_TIMER_MS, margin_ms: float = TIMEOUT_MARGIN_MS
    ) -> None:
        super().__init__(port_name)
        self.latency_ms = latency_ms
        self.margin_ms = margin_ms
        self.return_delay_ms = MAX_RETURN_DELAY_MS

    def readPort(self, length: int) -> bytes:
        """Like the stock method, but when nothing has arrived it blocks on the port (``select``) until
        bytes arrive or the packet timeout ends, instead of letting the SDK's receive loop spin a core."""
        data: bytes = self.ser.read(length)
        if data:
            return data
        remaining_ms = self.packet_timeout - self.getTimeSinceStart()
        if remaining_ms > 0:
            select.select([self.ser.fileno()], [], [], remaining_ms / 1000.0)
            data = self.ser.read(length)
        return data

    def getCurrentTime(self) -> float:
        return time.monotonic() * 1000.0

    def setPacketTimeout(self, packet_length: int) -> None:
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.timeout_ms(packet_length)

    def timeout_ms(self, reply_bytes: int) -> float:
        """What :meth:`setPacketTimeout` allows for ``reply_bytes``."""
        replies = max(1, round(reply_bytes / MIN_STATUS_BYTES))
        wire = self.tx_time_per_byte * reply_bytes + replies * self.return_delay_ms
        return float(wire + 2.0 * self.latency_ms + self.margin_ms)
