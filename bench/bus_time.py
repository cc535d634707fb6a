"""Bus time per tick on the dynamixel backend against the pty emulator, beside the bus plan's figure.

Starts ``salamander-rt emulate --physics`` (wire-time model: 10 bits/byte at 1 Mbps, Return Delay 0
after arming, 1 ms USB latency timer), arms the robot, and times ``read()`` + ``write()`` for
``--ticks`` ticks at 100 Hz. The theoretical figure is the bus plan in docs/architecture.md:
227 bytes on the wire (2.27 ms) plus one latency-timer wait per read transaction (2 × 1 ms).
Run: ``.venv/bin/python bench/bus_time.py``.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from salamander_rt.backends.dynamixel import DynamixelBackend
from salamander_rt.backends.frames import JointCommand
from salamander_rt.config import load_calibration
from salamander_rt.runtime.clock import MonotonicClock

BUS_PLAN_BYTES = 38 + 11 + 158 + 20
READ_TRANSACTIONS = 2
LATENCY_MS = 1.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--ticks", type=int, default=2000)
    args = parser.parse_args()
    calibration = load_calibration()
    with tempfile.TemporaryDirectory() as tmp:
        link = Path(tmp) / "u2d2"
        cli = str(Path(sys.executable).with_name("salamander-rt"))
        emulator = subprocess.Popen(
            [cli, "emulate", "--link", str(link), "--static"],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        assert emulator.stdout is not None
        while not emulator.stdout.readline().startswith("ready:"):
            pass
        try:
            backend = DynamixelBackend(calibration, port=str(link))
            backend.open()
            backend.enable_torque()
            clock, period = MonotonicClock(), calibration.robot.control_period_s
            goal = JointCommand(np.zeros(9))
            times, start = [], clock.now()
            for k in range(args.ticks):
                clock.wait_until(start + k * period)
                t0 = time.perf_counter()
                backend.read()
                backend.write(goal)
                times.append(time.perf_counter() - t0)
            stats = backend.stats()
            backend.close()
        finally:
            emulator.send_signal(signal.SIGTERM)
            emulator.wait(timeout=20)
    ms = np.asarray(times) * 1000
    wire_ms = BUS_PLAN_BYTES * 10 / 1e6 * 1000
    theory_ms = wire_ms + READ_TRANSACTIONS * LATENCY_MS
    p50, p99 = np.percentile(ms, 50), np.percentile(ms, 99)
    print(f"dynamixel backend on the pty emulator, {args.ticks} ticks at 100 Hz (health poll every 10 ticks included):")
    print(f"  {'figure':<44}{'value':>10}")
    print(f"  {'bus plan: bytes per tick':<44}{BUS_PLAN_BYTES:>10d}")
    print(f"  {'bus plan: wire time (ms)':<44}{wire_ms:>10.2f}")
    print(f"  {'bus plan: + 2 x 1 ms latency timer (ms)':<44}{theory_ms:>10.2f}")
    print(f"  {'measured read+write per tick p50 (ms)':<44}{p50:>10.2f}")
    print(f"  {'measured read+write per tick p99 (ms)':<44}{p99:>10.2f}")
    print(f"  {'ratio p50 / theoretical':<44}{p50 / theory_ms:>10.2f}   (goal <= 1.2, issue 8)")
    print(f"  {'retries / failed transactions':<44}{stats['retries']!s:>5} / {stats['failed_transactions']!s}")


if __name__ == "__main__":
    main()
