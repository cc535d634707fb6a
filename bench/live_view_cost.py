"""What the live Rerun view costs the loop: wake-up lateness of a 100 Hz real-time sim run with and
without ``--rerun save:`` (the viewer thread batching into an ``.rrd``), alternating rounds, plus the
ticks the view dropped. Run: ``.venv/bin/python bench/live_view_cost.py [--seconds S] [--rounds N]``.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

import numpy as np

from salamander_rt.backends.sim import SimBackend
from salamander_rt.config import Calibration, load_calibration
from salamander_rt.control.spine import make_spine_controller
from salamander_rt.eval.walk import run_walk
from salamander_rt.record.tick import TickRecord
from salamander_rt.runtime.clock import MonotonicClock
from salamander_rt.viz.live import LiveViewer
from salamander_rt.viz.recording import Sink


def realtime_run(calibration: Calibration, seconds: float, rrd: Path | None) -> tuple[list[float], int]:
    """Lateness samples (µs) of a real-time run, and the live view's drop count (0 without one)."""
    spine = make_spine_controller("sine", calibration.robot)
    lateness: list[float] = []
    viewer = LiveViewer(calibration, Sink("save", str(rrd))) if rrd is not None else None

    def observe(record: TickRecord) -> None:
        lateness.append(record.lateness_s * 1e6)
        if viewer is not None:
            viewer.put(record)

    backend = SimBackend(calibration)
    run_walk(calibration, backend, spine, seconds, clock=MonotonicClock(), observers=[observe])
    if viewer is None:
        return lateness, 0
    viewer.close()
    return lateness, viewer.dropped


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    calibration = load_calibration()
    figures: dict[str, dict[str, list[float]]] = {m: {"p50": [], "p99": [], "max": []} for m in ("off", "on")}
    dropped = 0
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.rounds):
            for mode in ("off", "on"):
                rrd = Path(tmp) / f"live{r}.rrd" if mode == "on" else None
                lateness, drops = realtime_run(calibration, args.seconds, rrd)
                dropped += drops
                for key, q in (("p50", 50), ("p99", 99), ("max", 100)):
                    figures[mode][key].append(float(np.percentile(lateness, q)))
    print(f"loop lateness at 100 Hz, real-time sim, {args.rounds} x {args.seconds:g} s per mode (medians, us):")
    print(f"  {'figure':<30}{'no view':>12}{'--rerun save:':>14}")
    for key in ("p50", "p99", "max"):
        off, on = statistics.median(figures["off"][key]), statistics.median(figures["on"][key])
        print(f"  {'wake-up lateness ' + key:<30}{off:>12.1f}{on:>14.1f}")
    print(f"  {'ticks the live view dropped':<30}{dropped:>26}")


if __name__ == "__main__":
    main()
