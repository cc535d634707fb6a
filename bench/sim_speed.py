"""In-process sim speed: × real time, and the loop's cost relative to raw ``mj_step``.

Both are measured side by side in one run, alternating, and the median of the rounds is printed, so
machine noise affects both alike. Run: ``make bench`` or ``.venv/bin/python bench/sim_speed.py``.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np

from salamander_rt.backends.sim import SimBackend
from salamander_rt.config import load_calibration
from salamander_rt.control.spine import make_spine_controller
from salamander_rt.eval.walk import run_walk
from salamander_rt.sim.twin import Twin


def time_loop(calibration, duration_s: float) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    spine = make_spine_controller("off", calibration.robot)
    backend = SimBackend(calibration, spine_locked=True)
    result = run_walk(calibration, backend, spine, duration_s)
    return result.report.sim_time_s, result.report.wall_time_s


def time_raw(calibration, ticks: int, substeps: int) -> float:  # type: ignore[no-untyped-def]
    twin = Twin(calibration)
    twin.reset(np.zeros(len(twin.joint_names)))
    twin.set_spine_locked(True)
    start = time.perf_counter()
    for _ in range(ticks):
        mujoco.mj_step(twin.model, twin.data, nstep=substeps)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--duration", type=float, default=24.0, help="walking time per round (s)")
    args = parser.parse_args()
    calibration = load_calibration()
    period = calibration.robot.control_period_s
    substeps = round(period / calibration.twin.timestep_s)
    speed, ratio = [], []
    for _ in range(args.rounds):
        sim_s, loop_wall = time_loop(calibration, args.duration)
        raw_wall = time_raw(calibration, round(sim_s / period), substeps)
        speed.append(sim_s / loop_wall)
        ratio.append(loop_wall / raw_wall)
    print(f"in-process sim, {args.rounds} rounds of {args.duration:g} s walking, {substeps} substeps/tick:")
    print(f"  {'figure':<44}{'median':>10}{'min':>10}{'max':>10}  goal")
    spread = f"{min(speed):>10.1f}{max(speed):>10.1f}"
    print(f"  {'sim speed (x real time)':<44}{statistics.median(speed):>10.1f}{spread}  >= 50")
    print(
        f"  {'loop wall time / raw mj_step wall time':<44}{statistics.median(ratio):>10.2f}"
        f"{min(ratio):>10.2f}{max(ratio):>10.2f}  (<= 1.5, issue 8)"
    )


if __name__ == "__main__":
    main()
