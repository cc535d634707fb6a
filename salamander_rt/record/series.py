"""A run as arrays over time: what the viewers draw and ``compare`` measures.

Built from the loop's :class:`~salamander_rt.record.tick.TickRecord` objects (live view) or read back
from a run's MCAP (:mod:`salamander_rt.record.reader`); the same type either way, so one view builder
serves both. Times are seconds since the run's first tick.

======================  ==========  =====  ==============================================
field                   shape       unit   source
======================  ==========  =====  ==============================================
``time_s``              (N,)        s      tick time (``/joint_states`` log time)
``position_rad``        (N, J)      rad    measured joint angle, joint-table order
``velocity_rad_s``      (N, J)      rad/s  measured joint speed
``load``                (N, J)      1      load estimate, fraction of the servo's maximum
``command_rad``         (N, J)      rad    commanded angle after safety (``/joint_commands``)
``gait_phase``          (N,)        1      gait phase 0…1 (``/gait``)
``stance``              (N, L)      bool   the gait's stance flag per leg, ``LEGS`` order
``run_phase``           (N,)        str    settle / walk / stop
``torso_time_s``        (M,)        s      when the torso pose arrived (mocap or twin)
``torso_m``             (M, 3)      m      torso position, world frame (x forward, z up)
``torso_wxyz``          (M, 4)      1      torso orientation quaternion (w, x, y, z)
``timing_time_s``       (K,)        s      loop-timing samples (every tick live, every
                                           ``/diagnostics`` message in a log)
``lateness_us``         (K,)        µs     wake-up lateness (max over the interval in a log)
``overruns``            (K,)        1      overruns so far
``events``              list               (time s, ``rcl_interfaces/Log`` level, text)
======================  ==========  =====  ==============================================
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from salamander_rt.config import LEGS
from salamander_rt.record.tick import TickRecord

F64 = NDArray[np.float64]


def _empty(*shape: int) -> F64:
    return np.zeros(shape, dtype=np.float64)


@dataclass
class RunSeries:
    joint_names: tuple[str, ...]
    time_s: F64
    position_rad: F64
    velocity_rad_s: F64
    load: F64
    command_rad: F64
    gait_phase: F64
    stance: NDArray[np.bool_]
    run_phase: NDArray[np.str_]
    torso_time_s: F64 = field(default_factory=lambda: _empty(0))
    torso_m: F64 = field(default_factory=lambda: _empty(0, 3))
    torso_wxyz: F64 = field(default_factory=lambda: _empty(0, 4))
    timing_time_s: F64 = field(default_factory=lambda: _empty(0))
    lateness_us: F64 = field(default_factory=lambda: _empty(0))
    overruns: F64 = field(default_factory=lambda: _empty(0))
    events: list[tuple[float, int, str]] = field(default_factory=list)
    legs: tuple[str, ...] = LEGS

    def __len__(self) -> int:
        return int(self.time_s.size)

    def torso_at_ticks(self, default_m: Sequence[float]) -> tuple[F64, F64]:
        """Torso pose at each tick: the latest pose that had arrived by then (the first one before any
        arrived); ``default_m`` with identity orientation when the run has no torso pose at all."""
        n = len(self)
        if self.torso_time_s.size == 0:
            return np.tile(np.asarray(default_m, dtype=np.float64), (n, 1)), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        index = np.clip(np.searchsorted(self.torso_time_s, self.time_s, side="right") - 1, 0, None)
        return self.torso_m[index], self.torso_wxyz[index]

    def window(self, start_s: float | None, end_s: float | None) -> RunSeries:
        """The part of the run with ``start_s <= t <= end_s`` (either bound may be open)."""
        lo = -np.inf if start_s is None else start_s
        hi = np.inf if end_s is None else end_s

        def keep(t: F64) -> NDArray[np.bool_]:
            return (t >= lo) & (t <= hi)

        k, m, d = keep(self.time_s), keep(self.torso_time_s), keep(self.timing_time_s)
        return RunSeries(
            self.joint_names,
            self.time_s[k],
            self.position_rad[k],
            self.velocity_rad_s[k],
            self.load[k],
            self.command_rad[k],
            self.gait_phase[k],
            self.stance[k],
            self.run_phase[k],
            self.torso_time_s[m],
            self.torso_m[m],
            self.torso_wxyz[m],
            self.timing_time_s[d],
            self.lateness_us[d],
            self.overruns[d],
            [e for e in self.events if lo <= e[0] <= hi],
            self.legs,
        )


StanceFn = Callable[[float], Sequence[bool]]

RUN_PHASES = ("settle", "walk", "stop")
"""Run phases by code in a tick row (the loop's ``RUN_PHASES``; this layer does not import the loop)."""
HEAD = 13
"""Width of a tick row before the joint columns."""


def tick_row(record: TickRecord) -> F64:
    """One tick as a flat float64 row (cheap to pickle across a process boundary):

    ``[time_s, gait_phase, run_phase code, lateness_s, overruns, torso valid, x, y, z, qw, qx, qy, qz,
    position (J), velocity (J), load (J), command (J)]`` — ``HEAD + 4 J`` wide."""
    f, m = record.frame, record.mocap
    code = RUN_PHASES.index(record.run_phase) if record.run_phase in RUN_PHASES else -1
    valid = m is not None and m.valid
    head = [record.time_s, record.gait_phase, code, record.lateness_s, record.overruns, float(valid)]
    pose = np.concatenate([m.position_m, m.quaternion_wxyz]) if m is not None and valid else np.zeros(7)
    return np.concatenate([head, pose, f.position_rad, f.velocity_rad_s, f.load_estimate, record.command.position_rad])


def series_from_rows(
    rows: F64,
    joint_names: tuple[str, ...],
    stance: StanceFn,
    origin_s: float,
    events: Sequence[tuple[float, int, str]] = (),
) -> RunSeries:
    """Stack :func:`tick_row` rows (N, W); times relative to ``origin_s``, the loop clock time of the
    run's first tick. ``stance`` is applied while walking; outside the walk every leg is in stance, as
    the recorder logs it."""
    j = len(joint_names)
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, HEAD + 4 * j)
    time_s = rows[:, 0] - origin_s
    phase = rows[:, 1]
    codes = rows[:, 2].astype(int)
    run_phase = np.array([RUN_PHASES[c] if 0 <= c < len(RUN_PHASES) else "?" for c in codes], dtype=np.str_)
    stances = np.ones((len(rows), len(LEGS)), dtype=bool)
    for i in np.flatnonzero(run_phase == "walk"):
        stances[i] = stance(float(phase[i]))
    tracked = rows[:, 5] > 0
    joints = rows[:, HEAD:].reshape(len(rows), 4, j)
    return RunSeries(
        joint_names,
        time_s,
        joints[:, 0].copy(),
        joints[:, 1].copy(),
        joints[:, 2].copy(),
        joints[:, 3].copy(),
        phase.copy(),
        stances,
        run_phase,
        time_s[tracked],
        rows[tracked, 6:9],
        rows[tracked, 9:13],
        time_s.copy(),
        rows[:, 3] * 1e6,
        rows[:, 4].copy(),
        [(t - origin_s, level, text) for t, level, text in events],
    )


def series_from_ticks(
    records: Sequence[TickRecord],
    joint_names: tuple[str, ...],
    stance: StanceFn,
    origin_s: float,
    events: Sequence[tuple[float, int, str]] = (),
) -> RunSeries:
    """:func:`series_from_rows` of the records' rows."""
    rows = np.array([tick_row(r) for r in records]) if records else np.zeros((0, HEAD + 4 * len(joint_names)))
    return series_from_rows(rows, joint_names, stance, origin_s, events)
