"""In-process sim speed: × real time, and what the loop costs over raw ``mj_step`` (issue 8).

The loop is the lock-step walk (``SimBackend`` + ``ControlLoop`` via ``run_walk``, spine ``off``, spine
locked). Its baseline is raw ``mujoco.mj_step`` on the same model and substeps *replaying the goals the
loop sent*, from the same initial state: the same physics work, with nothing per tick but copying the
goal into ``data.ctrl`` (the replay must end in the loop's final state bit for bit, or the bench
fails). Loop and replay alternate round by round; medians are reported.

The effects compare this revision with the tick before it was rewritten without temporaries: this
revision runs in a subprocess (``bench/sim_speed_worker.py``) that times walks and counts the numpy
array buffers one tick allocates; the revision before is the recorded figures
(``bench/baselines.json``), or with ``--against REV`` a second worker on that revision's files,
walks alternating between the two.

Run: ``python -m bench.sim_speed [--quick] [--against REV]`` from the repository root.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass, replace
from pathlib import Path

from bench.common import REPO, Before, Effect, Row, Section, before, main, median
from bench.sim_floor import FLOOR_PLANS, floor_note, measure_floor
from bench.sim_speed_worker import record_walk, time_loop, time_replay
from salamander_rt.config.calibration import Calibration, load_calibration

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


@dataclass(frozen=True)
class TickFigures:
    loop_us: float
    """Loop wall time per tick (µs)."""
    python_us: float
    """Loop minus its raw replay per tick (µs): the Python over the physics."""
    allocations: float
    """numpy array buffers allocated per tick."""


def worker_figures(workers: list[Worker], plan: Plan) -> list[TickFigures]:
    """Each worker's median figures, its walks alternating with the others'."""
    walk = f"walk {plan.walk_s:g}"
    for worker in workers:
        worker.ask(walk)  # warm-up: imports, the recording of the goals, first calls
    answers: list[list[dict[str, float]]] = [[] for _ in workers]
    for _ in range(plan.rounds):
        for worker, mine in zip(workers, answers, strict=True):
            mine.append(worker.ask(walk))
    allocations = [w.ask(f"allocations {plan.allocation_walk_s:g}")["per_tick"] for w in workers]
    return [
        TickFigures(
            median([a["loop_s"] / a["ticks"] * 1e6 for a in mine]),
            median([(a["loop_s"] - a["raw_s"]) / a["ticks"] * 1e6 for a in mine]),
            count,
        )
        for mine, count in zip(answers, allocations, strict=True)
    ]


def old_versus_new(plan: Plan, period_s: float) -> list[Effect]:
    with before() as off:
        workers = [Worker(REPO)] + ([Worker(off.tree)] if off.tree is not None else [])
        try:
            figures = worker_figures(workers, plan)
        finally:
            for worker in workers:
                worker.close()
    new = figures[0]
    old = figures[1] if len(figures) > 1 else recorded_tick_figures(off)
    how = (
        f"median of {plan.rounds} alternating walks of {plan.walk_s:g} s in two subprocesses"
        if off.tree is not None
        else f"this revision: median of {plan.rounds} walks of {plan.walk_s:g} s"
    )
    return [
        Effect(
            change="allocation-free tick (this revision vs the revision before issue 8)",
            figure="lock-step loop, µs per tick (× real time)",
            off=f"{old.loop_us:.0f} µs ({period_s * 1e6 / old.loop_us:.0f} ×)",
            on=f"{new.loop_us:.0f} µs ({period_s * 1e6 / new.loop_us:.0f} ×)",
            effect=f"{1 - new.loop_us / old.loop_us:.0%} less per tick ({old.loop_us / new.loop_us:.2f}× as fast)",
            note=(
                f"Python over the physics (each walk minus its raw replay, same process): {old.python_us:.0f} → "
                f"{new.python_us:.0f} µs per tick ({1 - new.python_us / old.python_us:.0%} less); {how}; "
                f"off = {off.label()}"
            ),
        ),
        Effect(
            change="no allocation on the hot path",
            figure="numpy array buffers allocated per tick (loop, sim backend, gait, safety, run_walk's observer)",
            off=f"{old.allocations:.1f}",
            on=f"{new.allocations:.1f}",
            effect=f"{old.allocations - new.allocations:.0f} fewer per tick",
            note=(
                "counted by a numpy memory handler; what is left is what observers keep (the frame's block, "
                "the torso pose's two copies, the command) and two gathers from MuJoCo's state (an indexed "
                f"copy is faster than np.take into a buffer); off = {off.label()}"
            ),
        ),
    ]


def recorded_tick_figures(off: Before) -> TickFigures:
    f = off.figures
    return TickFigures(
        f["sim_loop_us_per_tick"], f["sim_python_over_physics_us_per_tick"], f["sim_allocations_per_tick"]
    )


def measure(quick: bool) -> Section:
    plan = PLANS[quick]
    calibration = load_calibration()
    section = Section("in-process sim speed")
    measured = loop_versus_raw(calibration, plan)
    row = speed_row(measured)
    if measured.ratio > RATIO_GOAL:  # how far Python can go at all, on this machine now
        floor = measure_floor(calibration, *FLOOR_PLANS[quick])
        row = replace(row, note=f"{row.note}; {floor_note(floor, RATIO_GOAL)}")
    section.rows.append(row)
    section.effects.extend(old_versus_new(plan, calibration.robot.control_period_s))
    section.notes.append(
        f"{plan.rounds} alternating rounds of {plan.walk_s:g} s walking ({measured.ticks} ticks of "
        f"{calibration.robot.control_period_s * 1e3:g} ms, spine off and locked); the raw replay retraced "
        "the loop's final state bit for bit"
    )
    return section


if __name__ == "__main__":
    main(measure, "in-process sim speed")
