"""How low the in-process loop's cost over raw ``mj_step`` can go in Python: a flat tick as the floor.

``bench/sim_speed.py`` compares the lock-step loop with raw ``mj_step`` replaying the loop's goals. This
measures two things beside it, in the same process and alternating round by round:

- **the flat tick**: the same per-tick work as the sim backend and the loop (gather position, speed and
  motor torque; round the three registers as one block; the torso pose's two copies; the gait's 8
  targets; the joint limits; the quantized goal into ``data.ctrl``; keep what an observer keeps), as one
  function with no layers, checks, records or observers — code written for speed alone, which the
  project would not ship;
- **uniform work**: a fixed Python loop that takes the same time as the flat tick does when nothing
  else runs, done beside ``mj_step`` in the same way. It shows what is lost by interleaving with MuJoCo:
  varied code (many different numpy calls) comes back to cold caches after each ``mj_step``; a tight
  loop of one operation does not.

Each is timed over a walk from the same reset state and compared with raw ``mj_step`` replaying the
controls that walk set. Run: ``python -m bench.sim_floor [--quick]``.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import mujoco
import numpy as np

from bench.common import Section, main, median
from salamander_rt.backends.sim import SimBackend
from salamander_rt.config.calibration import Calibration, load_calibration
from salamander_rt.control.gait import leg_targets

Tick = Callable[[int], None]


@dataclass(frozen=True)
class Floor:
    raw_us: float
    flat_us: float
    """The flat tick's cost over raw ``mj_step`` per tick (µs)."""
    flat_alone_us: float
    """The flat tick without ``mj_step`` (hot caches)."""
    uniform_us: float
    """Uniform work of the same hot duration, beside ``mj_step``, over raw."""

    @property
    def flat_ratio(self) -> float:
        return (self.raw_us + self.flat_us) / self.raw_us


class FlatTick:
    """The sim backend's and the loop's per-tick arithmetic, flattened (see the module docstring)."""

    def __init__(self, calibration: Calibration) -> None:
        self.backend = SimBackend(calibration, spine_locked=True)
        self.backend.open()
        self.backend.enable_torque()
        twin = self.backend.twin
        self.model, self.data = twin.model, twin.data
        self.start = mujoco.MjData(self.model)
        mujoco.mj_copyData(self.start, self.model, self.data)
        self.qpos, self.dof = twin._qpos, twin._dof  # a diagnostic of the internals
        self.emf, self.stall = twin._active_emf, self.backend._stall
        self.registers = self.backend._registers
        self.ticks = self.backend._quantizer.ticks_from_centre
        robot = calibration.robot
        self.gait, self.period_s = robot.gait, robot.control_period_s
        self.low = np.array([j.min_rad for j in robot.joints])
        self.high = np.array([j.max_rad for j in robot.joints])
        self.pose = np.zeros(len(robot.joints))
        self.goal = np.empty(len(robot.joints))
        self.substeps = self.backend.substeps
        self.kept: list[object] = []

    def reset(self) -> None:
        mujoco.mj_copyData(self.data, self.model, self.start)
        self.kept.clear()

    def work(self, tick: int) -> None:
        """One tick's arithmetic, without the physics."""
        data = self.data
        block = np.empty((3, len(self.pose)))
        block[0] = data.qpos[self.qpos]
        block[1] = data.qvel[self.dof]
        np.multiply(self.emf, block[1], out=block[2])
        np.subtract(data.actuator_force[: len(self.pose)], block[2], out=block[2])
        np.divide(block[2], self.stall, out=block[2])
        self.registers.apply(block)
        torso = (data.xpos[1].copy(), data.xquat[1].copy())
        leg_targets((tick * self.period_s * self.gait.frequency_hz) % 1.0, self.gait, out=self.pose[:8])
        safe = np.maximum(self.pose, self.low)
        np.minimum(safe, self.high, out=safe)
        data.ctrl[: len(self.pose)] = self.ticks.apply(safe, out=self.goal)
        self.kept.append((block, torso, safe))

    def walk(self, ticks: int, work: Tick | None) -> tuple[float, list[np.ndarray]]:
        """Wall time of ``ticks`` ticks of ``work`` + ``mj_step`` (``None``: the flat tick), and the controls."""
        self.reset()
        work = work or self.work
        controls = []
        model, data, substeps = self.model, self.data, self.substeps
        start = time.perf_counter()
        for tick in range(ticks):
            work(tick)
            mujoco.mj_step(model, data, nstep=substeps)
            controls.append(data.ctrl)  # a view: copied after the timing
        elapsed = time.perf_counter() - start
        return elapsed, controls

    def replay(self, controls: list[np.ndarray]) -> float:
        self.reset()
        model, data, substeps = self.model, self.data, self.substeps
        start = time.perf_counter()
        for ctrl in controls:
            data.ctrl[:] = ctrl
            mujoco.mj_step(model, data, nstep=substeps)
        return time.perf_counter() - start


def time_alone(work: Tick, ticks: int) -> float:
    """Wall time per call (µs) of ``ticks`` calls of ``work`` with no physics between them."""
    start = time.perf_counter()
    for tick in range(ticks):
        work(tick)
    return (time.perf_counter() - start) / ticks * 1e6


def uniform_work(iterations: int) -> Tick:
    def work(tick: int) -> None:
        total = 0.0
        for i in range(iterations):
            total += i * 0.5

    return work


def matched_iterations(target_us: float) -> int:
    """Iterations of :func:`uniform_work` that take ``target_us`` on hot caches."""
    probe = 1000
    probe_us = min(time_alone(uniform_work(probe), 200) for _ in range(5))
    return max(1, round(probe * target_us / probe_us))


def measure_floor(calibration: Calibration, ticks: int, rounds: int) -> Floor:
    flat = FlatTick(calibration)
    flat.walk(ticks, None)  # warm-up
    alone = min(time_alone(flat.work, ticks) for _ in range(5))
    flat.kept.clear()
    uniform = uniform_work(matched_iterations(alone))
    raw, over_flat, over_uniform = [], [], []
    for _ in range(rounds):
        seconds, controls = flat.walk(ticks, None)
        controls = [c.copy() for c in controls]
        replay = flat.replay(controls)
        uniform_s, uniform_controls = flat.walk(ticks, uniform)
        uniform_replay = flat.replay([c.copy() for c in uniform_controls])
        raw.append(replay / ticks * 1e6)
        over_flat.append((seconds - replay) / ticks * 1e6)
        over_uniform.append((uniform_s - uniform_replay) / ticks * 1e6)
    return Floor(median(raw), median(over_flat), alone, median(over_uniform))


def floor_note(floor: Floor, goal_ratio: float) -> str:
    return (
        f"the floor: a flat tick of the same arithmetic, written for speed alone (bench/sim_floor.py), costs "
        f"{floor.flat_us:.0f} µs over {floor.raw_us:.0f} µs of raw mj_step ({floor.flat_ratio:.2f} × raw; the goal "
        f"{goal_ratio:g} × allows {floor.raw_us * (goal_ratio - 1):.0f} µs); alone, on hot caches, it takes "
        f"{floor.flat_alone_us:.0f} µs, and a uniform Python loop of that duration costs {floor.uniform_us:.0f} µs "
        "beside mj_step: what the interleaving costs is varied code meeting cold caches after each mj_step"
    )


FLOOR_PLANS = {True: (600, 3), False: (1300, 9)}
"""Ticks per walk and rounds, quick and full."""


def measure(quick: bool) -> Section:
    ticks, rounds = FLOOR_PLANS[quick]
    section = Section("in-process sim floor")
    section.notes.append(floor_note(measure_floor(load_calibration(), ticks, rounds), 1.5))
    return section


if __name__ == "__main__":
    main(measure, "in-process sim floor")
