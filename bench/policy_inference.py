"""Policy inference cost per tick: the ONNX spine policy against the analytic sine, side by side.

Two figures, both measured in this run:

1. ``decide()`` alone, called once per control tick as the loop does (a model run every 4th tick at
   25 Hz, the held action otherwise): p50 / p99 / max over ``--ticks`` ticks.
2. The loop's own per-tick compute (read → targets → safety → write, the sim step included) with
   ``--spine policy`` minus the same with ``--spine sine``, per percentile, alternating rounds.

Goal (issue 5): inference adds at most 50 µs per tick at p99.
Run: ``.venv/bin/python bench/policy_inference.py [--policy FILE]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from salamander_rt.backends.sim import SimBackend
from salamander_rt.config import load_calibration
from salamander_rt.control.policy import DEFAULT_POLICY, OnnxPolicy
from salamander_rt.control.spine import SpineInput, make_spine_controller
from salamander_rt.eval.walk import run_walk


def decide_cost_us(calibration, policy_path: Path, ticks: int) -> np.ndarray:  # type: ignore[no-untyped-def]
    policy = OnnxPolicy(policy_path, calibration.robot, (2.0, 0.0))
    backend = SimBackend(calibration)
    with backend:
        frame, mocap = backend.read(), backend.mocap().latest()
        inputs = [SpineInput((i % 167) / 167, frame, mocap) for i in range(167)]
        costs = np.empty(ticks)
        for i in range(ticks):
            start = time.perf_counter()
            policy.decide(inputs[i % 167])
            costs[i] = time.perf_counter() - start
    return costs * 1e6


def loop_compute_us(calibration, spine_name: str, policy_path: Path, duration_s: float) -> tuple[float, float]:  # type: ignore[no-untyped-def]
    spine = make_spine_controller(spine_name, calibration.robot, policy=policy_path)
    result = run_walk(calibration, SimBackend(calibration), spine, duration_s)
    return result.report.timing.compute_p50_us, result.report.timing.compute_p99_us


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--policy", type=Path, default=DEFAULT_POLICY)
    parser.add_argument("--ticks", type=int, default=100_000)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--duration", type=float, default=24.0)
    args = parser.parse_args()
    calibration = load_calibration()
    costs = decide_cost_us(calibration, args.policy, args.ticks)
    p50, p99 = np.percentile(costs, [50, 99])
    print(f"policy inference, {args.policy.name}, {args.ticks} ticks at 100 Hz (a model run every 4th):")
    print(f"  {'figure':<48}{'p50':>9}{'p99':>9}{'max':>9}  goal")
    print(f"  {'decide() per tick (us)':<48}{p50:>9.1f}{p99:>9.1f}{costs.max():>9.1f}  p99 <= 50")
    runs = costs.reshape(-1, 4)[:, 0] if args.ticks % 4 == 0 else costs[::4]
    r50, r99 = np.percentile(runs, [50, 99])
    print(f"  {'decide() on a decision tick (model run, us)':<48}{r50:>9.1f}{r99:>9.1f}{runs.max():>9.1f}")
    deltas50, deltas99 = [], []
    for _ in range(args.rounds):
        sine = loop_compute_us(calibration, "sine", args.policy, args.duration)
        policy = loop_compute_us(calibration, "policy", args.policy, args.duration)
        deltas50.append(policy[0] - sine[0])
        deltas99.append(policy[1] - sine[1])
    print(
        f"  {'loop compute, policy − sine (us, median of rounds)':<48}{statistics.median(deltas50):>9.1f}"
        f"{statistics.median(deltas99):>9.1f}{'':>9}  p99 <= 50"
    )


if __name__ == "__main__":
    main()
