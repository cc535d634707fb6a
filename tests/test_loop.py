"""The control loop: deadlines and overruns, lifecycle rules, the one error path."""

from __future__ import annotations

import numpy as np
import pytest

from salamander_rt.backends.base import State
from salamander_rt.backends.frames import JointCommand, SensorFrame, all_finite
from salamander_rt.backends.sim import SimBackend
from salamander_rt.control.spine import OffSpine
from salamander_rt.errors import BackendError, LifecycleError
from salamander_rt.record.tick import TickRecord
from salamander_rt.runtime.clock import MonotonicClock, SimClock
from salamander_rt.runtime.loop import ControlLoop
from salamander_rt.runtime.timing import TickTimer


def test_on_time_ticks_follow_the_absolute_grid() -> None:
    timer = TickTimer(0.01, origin_s=5.0)
    slot = 0
    for _ in range(100):
        slot = timer.finish_tick(slot, 0.0, 0.001, now_s=timer.deadline(slot) + 0.002)
    assert slot == 100 and timer.deadline(slot) == pytest.approx(6.0)
    assert timer.overruns == 0


def test_overrun_is_counted_and_the_loop_re_phases_onto_the_grid() -> None:
    timer = TickTimer(0.01)
    # the tick due at 0.0 ends at 0.035: deadlines 0.01, 0.02, 0.03 were missed
    nxt = timer.finish_tick(0, 0.0, 0.035, now_s=0.035)
    assert timer.overruns == 3
    assert nxt == 4 and timer.deadline(nxt) == pytest.approx(0.04)


class FaultyBackend(SimBackend):
    """The twin, but the bus dies at the given read."""

    def __init__(self, *args, fail_at: int, **kwargs) -> None:  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        self.fail_at = fail_at
        self.reads = 0
        self.writes_after_fault: list[JointCommand] = []

    def _read(self) -> SensorFrame:
        self.reads += 1
        if self.reads == self.fail_at:
            raise BackendError("servo 7 did not answer")
        return super()._read()

    def _write(self, command: JointCommand) -> None:
        if self.reads >= self.fail_at:
            self.writes_after_fault.append(command)
        super()._write(command)


def test_a_fault_goes_to_safe_stop_then_torque_off(calibration) -> None:  # type: ignore[no-untyped-def]
    backend = FaultyBackend(calibration, spine_locked=True, fail_at=120)
    backend.open()
    loop = ControlLoop(backend, SimClock(), calibration.robot, OffSpine())
    with pytest.raises(BackendError, match="servo 7"):
        loop.run(5.0)
    assert backend.state is State.INACTIVE and not backend.twin.torque_enabled
    ramp = [c.position_rad for c in backend.writes_after_fault]
    assert len(ramp) == round(calibration.robot.gait.stop_ramp_s / calibration.robot.control_period_s)
    np.testing.assert_allclose(ramp[-1], 0.0)  # ended at the rest pose
    backend.close()
    assert backend.state is State.CLOSED


def test_write_needs_torque_on(calibration) -> None:  # type: ignore[no-untyped-def]
    backend = SimBackend(calibration)
    with pytest.raises(LifecycleError, match="read\\(\\) needs state CONFIGURED"):
        backend.read()
    backend.open()
    with pytest.raises(LifecycleError, match="write\\(\\) needs state ACTIVE"):
        backend.write(JointCommand(np.zeros(9)))
    backend.close()


def test_backend_refuses_a_malformed_command(calibration) -> None:  # type: ignore[no-untyped-def]
    with SimBackend(calibration) as backend:
        backend.enable_torque()
        with pytest.raises(BackendError, match="9 finite angles"):
            backend.write(JointCommand(np.array([np.nan] * 9)))
        with pytest.raises(BackendError):
            backend.write(JointCommand(np.zeros(8)))
    assert backend.state is State.CLOSED and not backend.twin.torque_enabled


def test_run_phases_and_safety_limits(calibration) -> None:  # type: ignore[no-untyped-def]
    records: list[TickRecord] = []
    with SimBackend(calibration, spine_locked=True) as backend:
        loop = ControlLoop(backend, SimClock(), calibration.robot, OffSpine(), observer=records.append)
        report = loop.run(2.0)
    phases = [r.run_phase for r in records]
    assert phases.count("settle") == 50 and phases.count("walk") == 200 and phases.count("stop") == 50
    assert report.ticks == 300 and report.sim_time_s == pytest.approx(3.0)
    first = records[0]
    np.testing.assert_allclose(first.command.position_rad, first.frame.position_rad, atol=0.01)  # from where it is
    settle_end = [r for r in records if r.run_phase == "settle"][-1]
    np.testing.assert_allclose(settle_end.command.position_rad, 0.0, atol=1e-12)  # to the rest pose
    np.testing.assert_allclose(records[-1].command.position_rad, 0.0, atol=1e-12)  # and last
    lows = np.array([j.min_rad for j in calibration.robot.joints])
    highs = np.array([j.max_rad for j in calibration.robot.joints])
    for r in records:
        assert np.all(r.command.position_rad >= lows) and np.all(r.command.position_rad <= highs)


def test_kept_records_are_not_overwritten_by_later_ticks(calibration) -> None:  # type: ignore[no-untyped-def]
    """The tick reuses its buffers; what it hands to observers must stay as it was (the recorder keeps it)."""
    records: list[TickRecord] = []
    snapshots = []

    def keep(record: TickRecord) -> None:
        records.append(record)
        frame, pose = record.frame, record.mocap
        assert pose is not None
        arrays = (frame.position_rad, frame.velocity_rad_s, frame.load_estimate, record.command.position_rad)
        snapshots.append([a.copy() for a in (*arrays, pose.position_m, pose.quaternion_wxyz)])

    with SimBackend(calibration, spine_locked=True) as backend:
        ControlLoop(backend, SimClock(), calibration.robot, OffSpine(), observer=keep).run(1.0)
    for record, snapshot in zip(records, snapshots, strict=True):
        frame, pose = record.frame, record.mocap
        assert pose is not None
        kept = (frame.position_rad, frame.velocity_rad_s, frame.load_estimate, record.command.position_rad)
        for now, then in zip((*kept, pose.position_m, pose.quaternion_wxyz), snapshot, strict=True):
            np.testing.assert_array_equal(now, then)
    assert not records[0].frame.stale.flags.writeable  # shared by every frame, so nobody may write it


def test_all_finite_agrees_with_isfinite() -> None:
    for bad in (np.nan, np.inf, -np.inf):
        for i in range(9):
            values = np.zeros(9)
            values[i] = bad
            assert not all_finite(values)
    assert all_finite(np.full(9, 1e308))  # the sum overflows; the elementwise test decides
    assert all_finite(np.linspace(-3.0, 3.0, 9))


def test_realtime_run_keeps_the_schedule(calibration) -> None:  # type: ignore[no-untyped-def]
    clock = MonotonicClock()
    with SimBackend(calibration, spine_locked=True) as backend:
        start = clock.now()
        report = ControlLoop(backend, clock, calibration.robot, OffSpine()).run(0.5)
        elapsed = clock.now() - start
    assert report.ticks + report.overruns == 150
    assert elapsed >= 1.49  # absolute deadlines: never early
