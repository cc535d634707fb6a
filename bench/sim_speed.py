"""In-process sim speed: × real time, and what the loop costs over raw ``mj_step`` (issue 8).

The loop is the lock-step walk (``SimBackend`` + ``ControlLoop`` via ``run_walk``, spine ``off``, spine
locked). Its baseline is raw ``mujoco.mj_step`` on the same model and substeps *replaying the goals the
loop sent*, from the same initial state: the same physics work, with nothing per tick but copying the
goal into ``data.ctrl`` (the replay must end in the loop's final state bit for bit, or the bench
fails). Loop and replay alternate round by round; medians are reported.

The effects compare this revision with :data:`BASE_REVISION`, the tick before it was rewritten
without temporaries: each runs in its own subprocess (``bench/sim_speed_worker.py``; the old one from
a ``git archive`` of that revision in a temporary directory), walks alternate between them, and both
count the numpy array buffers one tick allocates.

Run: ``python -m bench.sim_speed [--quick]`` from the repository root.
"""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import tarfile
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from bench.common import REPO, Effect, Row, Section, main, median
from bench.sim_speed_worker import record_walk, time_loop, time_replay
from salamander_rt.config import Calibration, load_calibration

BASE_REVISION = "9e3b034"
"""main before the tick was made allocation-free (the commit that added ``bench/common.py``)."""

WORKER = Path(__file__).with_name("sim_speed_worker.py")
SPEED_GOAL = 100.0
"""× real time."""
RATIO_GOAL = 1.5
"""Loop wall time over raw ``mj_step`` wall time."""


@dataclass(frozen=True)
class Plan:
    walk_s: float
    """Walking time of each round (the loop adds the settle and stop ramps)."""
    rounds: int
    """Loop/replay rounds in this process, and old/new walks in the subprocesses."""
    allocation_walk_s: float


PLANS = {
    True: Plan(walk_s=6.0, rounds=5, allocation_walk_s=4.0),
    False: Plan(walk_s=12.0, rounds=25, allocation_walk_s=12.0),
}
"""Short rounds, many of them: a loop round and its replay run seconds apart, so load from other
processes on the machine tends to hit both."""


@dataclass(frozen=True)
class LoopVersusRaw:
    sim_s: float
    ticks: int
    loop_s: list[float]
    raw_s: list[float]

    @property
    def speed(self) -> float:
        return self.sim_s / median(self.loop_s)

    @property
    def raw_speed(self) -> float:
        return self.sim_s / median(self.raw_s)

    @property
    def ratio(self) -> float:
        return median([loop / raw for loop, raw in zip(self.loop_s, self.raw_s, strict=True)])

    def per_tick_us(self, wall_s: list[float]) -> float:
        return median(wall_s) / self.ticks * 1e6


def loop_versus_raw(calibration: Calibration, plan: Plan) -> LoopVersusRaw:
    recording = record_walk(calibration, plan.walk_s)
    loop_s, raw_s = [], []
    for _ in range(plan.rounds):
        loop_s.append(time_loop(calibration, plan.walk_s))
        raw_s.append(time_replay(calibration, recording))
    return LoopVersusRaw(recording.sim_s, len(recording.goals), loop_s, raw_s)


def speed_row(measured: LoopVersusRaw) -> Row:
    speed, raw_speed, ratio = measured.speed, measured.raw_speed, measured.ratio
    loop_us, raw_us = measured.per_tick_us(measured.loop_s), measured.per_tick_us(measured.raw_s)
    misses = []
    if ratio > RATIO_GOAL:
        misses.append(
            f"the loop costs {ratio:.2f} × raw, {ratio / RATIO_GOAL - 1:.1%} over the goal: {loop_us - raw_us:.0f} µs "
            f"of Python per tick (reading and rounding the registers, the quantized write, gait, safety and "
            f"the tick's records) on {raw_us:.0f} µs of physics"
        )
    if speed < SPEED_GOAL:
        misses.append(
            f"{speed:.0f} × real time is {1 - speed / SPEED_GOAL:.0%} short of 100 ×: raw mj_step alone runs at "
            f"{raw_speed:.0f} × on this machine now, and 100 × at this ratio needs {SPEED_GOAL * ratio:.0f} ×"
        )
    return Row(
        figure="in-process sim speed (× real time)",
        value=f"{speed:.0f} × real time ({loop_us:.0f} µs per 10 ms tick)",
        baseline=f"raw mj_step, same model and substeps: {raw_speed:.0f} × ({raw_us:.0f} µs per tick)",
        ratio=f"loop {ratio:.2f} × raw",
        goal=f">= {SPEED_GOAL:g} × real time; loop <= {RATIO_GOAL:g} × raw",
        met=not misses,
        note="; ".join(misses),
    )


class Worker:
    """``bench/sim_speed_worker.py`` in a subprocess, measuring the ``salamander_rt`` found in ``tree``."""

    def __init__(self, tree: Path) -> None:
        self.process = subprocess.Popen(
            [sys.executable, str(WORKER)],
            cwd=tree,
            env={**os.environ, "PYTHONPATH": str(tree)},
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )

    def ask(self, command: str) -> dict[str, float]:
        assert self.process.stdin is not None and self.process.stdout is not None
        self.process.stdin.write(command + "\n")
        self.process.stdin.flush()
        answer = self.process.stdout.readline()
        if not answer:
            raise RuntimeError(f"the sim-speed worker exited ({self.process.wait()}) on {command!r}")
        return json.loads(answer)  # type: ignore[no-any-return]

    def close(self) -> None:
        assert self.process.stdin is not None
        self.process.stdin.close()
        self.process.wait(timeout=30)


@contextmanager
def revision_tree(revision: str) -> Iterator[Path]:
    """The files of ``revision`` in a temporary directory (``git archive``: no worktree to clean up)."""
    archive = subprocess.run(["git", "archive", revision], cwd=REPO, capture_output=True, check=True).stdout
    with tempfile.TemporaryDirectory(prefix="sim-speed-base-") as tmp:
        with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
            tar.extractall(tmp, filter="data")
        yield Path(tmp)


@contextmanager
def old_and_new_workers() -> Iterator[tuple[Worker, Worker]]:
    with revision_tree(BASE_REVISION) as old_tree:
        old, new = Worker(old_tree), Worker(REPO)
        try:
            yield old, new
        finally:
            old.close()
            new.close()


def old_versus_new(plan: Plan, period_s: float) -> list[Effect]:
    with old_and_new_workers() as (old, new):
        walk = f"walk {plan.walk_s:g}"
        old.ask(walk), new.ask(walk)  # warm-up: imports, the recording of the goals, first calls
        answers: dict[str, list[dict[str, float]]] = {"old": [], "new": []}
        for _ in range(plan.rounds):
            answers["old"].append(old.ask(walk))
            answers["new"].append(new.ask(walk))
        allocations = f"allocations {plan.allocation_walk_s:g}"
        old_allocations, new_allocations = old.ask(allocations)["per_tick"], new.ask(allocations)["per_tick"]
    old_tick, new_tick = (median([a["loop_s"] / a["ticks"] * 1e6 for a in answers[k]]) for k in ("old", "new"))
    old_python, new_python = (
        median([(a["loop_s"] - a["raw_s"]) / a["ticks"] * 1e6 for a in answers[k]]) for k in ("old", "new")
    )
    return [
        Effect(
            change=f"allocation-free tick (this revision vs {BASE_REVISION})",
            figure="lock-step loop, µs per tick (× real time)",
            off=f"{old_tick:.0f} µs ({period_s * 1e6 / old_tick:.0f} ×)",
            on=f"{new_tick:.0f} µs ({period_s * 1e6 / new_tick:.0f} ×)",
            effect=f"{1 - new_tick / old_tick:.0%} less per tick ({old_tick / new_tick:.2f}× as fast)",
            note=(
                f"Python over the physics (each walk minus its raw replay, same process): {old_python:.0f} → "
                f"{new_python:.0f} µs per tick ({1 - new_python / old_python:.0%} less); median of {plan.rounds} "
                f"alternating walks of {plan.walk_s:g} s in two subprocesses"
            ),
        ),
        Effect(
            change="no allocation on the hot path",
            figure="numpy array buffers allocated per tick (loop, sim backend, gait, safety, run_walk's observer)",
            off=f"{old_allocations:.1f}",
            on=f"{new_allocations:.1f}",
            effect=f"{old_allocations - new_allocations:.0f} fewer per tick",
            note=(
                "counted by a numpy memory handler; what is left is what observers keep (the frame's block, "
                "the torso pose's two copies, the command) and two gathers from MuJoCo's state (an indexed "
                "copy is faster than np.take into a buffer)"
            ),
        ),
    ]


def measure(quick: bool) -> Section:
    plan = PLANS[quick]
    calibration = load_calibration()
    section = Section("in-process sim speed")
    measured = loop_versus_raw(calibration, plan)
    section.rows.append(speed_row(measured))
    section.effects.extend(old_versus_new(plan, calibration.robot.control_period_s))
    section.notes.append(
        f"{plan.rounds} alternating rounds of {plan.walk_s:g} s walking ({measured.ticks} ticks of "
        f"{calibration.robot.control_period_s * 1e3:g} ms, spine off and locked); the raw replay retraced "
        "the loop's final state bit for bit"
    )
    return section


if __name__ == "__main__":
    main(measure, "in-process sim speed")
