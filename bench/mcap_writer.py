"""What logging costs the loop: wake-up lateness at 100 Hz with and without the MCAP recorder, and
how far the writer outpaces the run's message rate. Measured side by side in one run (alternating
rounds). Run: ``.venv/bin/python bench/logging_cost.py [--seconds S] [--rounds N]``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from salamander_rt.backends.sim import SimBackend
from salamander_rt.config import load_calibration
from salamander_rt.control.spine import make_spine_controller
from salamander_rt.eval.logging_session import open_recorder
from salamander_rt.eval.walk import run_walk
from salamander_rt.record.tick import TickRecord
from salamander_rt.runtime.clock import MonotonicClock


def realtime_run(calibration, seconds: float, log_dir: Path | None) -> tuple[np.ndarray, float]:  # type: ignore[no-untyped-def]
    """Lateness samples (µs) of a real-time sim run; messages per second written if logging."""
    spine = make_spine_controller("off", calibration.robot)
    lateness: list[float] = []
    clock = MonotonicClock()
    recorder = None
    if log_dir is not None:
        recorder = open_recorder(log_dir / f"r{time.monotonic_ns()}.mcap", calibration, "sim", "off", clock.now(), {})

    def observe(record: TickRecord) -> None:
        lateness.append(record.lateness_s * 1e6)
        if recorder is not None:
            recorder.put(record)

    started = time.perf_counter()
    run_walk(calibration, SimBackend(calibration, spine_locked=True), spine, seconds, clock=clock, observers=[observe])
    elapsed = time.perf_counter() - started
    rate = 0.0
    if recorder is not None:
        recorder.close()
        rate = recorder.written / elapsed
        assert recorder.dropped == 0, f"{recorder.dropped} records dropped"
    return np.asarray(lateness), rate


def writer_throughput(calibration, seconds: float, log_dir: Path) -> float:  # type: ignore[no-untyped-def]
    """Messages per second the writer sustains: the tick records of a lock-step run, captured first,
    then fed to a recorder as fast as it takes them (the loop's own cost is not the writer's)."""
    spine = make_spine_controller("off", calibration.robot)
    records: list[TickRecord] = []
    run_walk(calibration, SimBackend(calibration, spine_locked=True), spine, seconds, observers=[records.append])
    recorder = open_recorder(log_dir / "throughput.mcap", calibration, "sim", "off", 0.0, {}, lossless=True)
    started = time.perf_counter()
    for record in records:
        recorder.put(record)
    recorder.close()
    return recorder.written / (time.perf_counter() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    calibration = load_calibration()
    p99 = {"off": [], "on": []}  # type: dict[str, list[float]]
    p50 = {"off": [], "on": []}  # type: dict[str, list[float]]
    rates = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.rounds):
            for mode in ("off", "on"):
                lateness, rate = realtime_run(calibration, args.seconds, Path(tmp) if mode == "on" else None)
                p99[mode].append(float(np.percentile(lateness, 99)))
                p50[mode].append(float(np.percentile(lateness, 50)))
                if rate:
                    rates.append(rate)
        throughput = writer_throughput(calibration, 20.0, Path(tmp))
    off99, on99 = statistics.median(p99["off"]), statistics.median(p99["on"])
    run_rate = statistics.median(rates)
    print(f"loop lateness at 100 Hz, real-time sim, {args.rounds} x {args.seconds:g} s per mode (medians):")
    print(f"  {'figure':<46}{'no logging':>12}{'logging':>12}")
    off50, on50 = statistics.median(p50["off"]), statistics.median(p50["on"])
    print(f"  {'wake-up lateness p50 (us)':<46}{off50:>12.1f}{on50:>12.1f}")
    print(f"  {'wake-up lateness p99 (us)':<46}{off99:>12.1f}{on99:>12.1f}")
    print(f"  {'p99 increase (us)':<46}{on99 - off99:>24.1f}   (goal <= 100)")
    print(f"  {'run message rate (msg/s)':<46}{run_rate:>24.0f}")
    print(f"  {'writer throughput, records fed at once (msg/s)':<46}{throughput:>24.0f}")
    print(f"  {'throughput / run rate':<46}{throughput / run_rate:>24.1f}   (goal >= 20)")


if __name__ == "__main__":
    main()
