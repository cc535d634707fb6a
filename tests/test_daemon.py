"""The daemon's states, requests and the supervisor's reactions, in-process on the sim backend."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from salamander_rt.backends.frames import SensorFrame
from salamander_rt.config import Calibration
from salamander_rt.runtime.sdnotify import SdNotify
from tests.daemon_helpers import NotifyReceiver
from tests.daemon_sim import FakeTorso, LateClock, running_daemon


def test_arm_walk_stop_disarm_and_refusals(calibration: Calibration) -> None:
    with running_daemon(calibration) as run:
        assert run.send("status")["state"] == "disarmed" and not run.send("status")["torque"]
        refused = run.send("walk")
        assert (refused["ok"], refused["error"], refused["state"]) == (False, "disarmed; send arm first", "disarmed")
        reply = run.send("arm")
        assert reply["ok"] and reply["state"] == "armed" and reply["torque"]
        assert run.send("arm")["error"] == "already armed"
        assert run.send("walk")["state"] == "walking"
        refused = run.send("set", key="frequency_hz", value=0.9)
        assert not refused["ok"] and "while walking" in refused["error"] and refused["gait"]["frequency_hz"] == 0.6
        assert run.send("stop")["state"] == "armed"
        assert run.send("set", key="frequency_hz", value=0.9)["gait"]["frequency_hz"] == 0.9
        assert run.daemon.loop.gait.frequency_hz == 0.9
        reply = run.send("disarm")
        assert reply["state"] == "disarmed" and not reply["torque"]
        assert run.daemon.loop.backend.state.name == "INACTIVE"


@pytest.mark.parametrize(
    ("message", "error"),
    [
        ({"cmd": "jump"}, "unknown command 'jump'"),
        ({"cmd": "set", "key": "duty_factor", "value": 2.0}, "duty_factor = 2.0 is out of range"),
        ({"cmd": "set", "key": "frequency_hz", "value": 0}, "frequency_hz = 0 is out of range"),
        ({"cmd": "set", "key": "frequency_hz", "value": "fast"}, "'fast' is not a number"),
        ({"cmd": "set", "key": "control_rate_hz", "value": 500}, "cannot set 'control_rate_hz'"),
    ],
)
def test_bad_requests_are_refused_and_change_nothing(
    calibration: Calibration, message: dict[str, Any], error: str
) -> None:
    with running_daemon(calibration) as run:
        run.send("arm")
        before = run.send("status")
        reply = run.daemon.submit(message)
        assert not reply["ok"] and error in reply["error"]
        after = run.send("status")
        assert (after["state"], after["gait"], after["torque"]) == (before["state"], before["gait"], before["torque"])


def test_ready_comes_once_the_start_up_state_is_reached(calibration: Calibration, tmp_path: Path) -> None:
    rx = NotifyReceiver(tmp_path / "notify")
    notify = SdNotify({"NOTIFY_SOCKET": str(rx.path)})
    with running_daemon(calibration, notify=notify, autostart=True) as run:
        assert rx.wait_for(lambda m: any("READY" in f for _, f in m))
        ready = next(f for _, f in rx.messages if "READY" in f)
        assert ready["STATUS"] == "armed" and run.send("status")["torque"]
    rx.close()


def test_a_stalled_loop_stops_the_watchdog_pings(calibration: Calibration, tmp_path: Path) -> None:
    watchdog_s = 0.4
    rx = NotifyReceiver(tmp_path / "notify")
    notify = SdNotify({"NOTIFY_SOCKET": str(rx.path), "WATCHDOG_USEC": str(int(watchdog_s * 1e6))})
    with running_daemon(calibration, notify=notify) as run:
        run.send("arm")
        assert rx.wait_for(lambda m: sum("WATCHDOG" in f for _, f in m) >= 3)
        run.backend.stall.set()  # the next read blocks, as a hung driver would
        assert run.backend.stalled.wait(10)
        late = run.backend.stalled_at_s + watchdog_s
        assert not rx.wait_for(lambda m: any(t > late and "WATCHDOG" in f for t, f in m), timeout_s=2 * watchdog_s)
        pings = rx.times("WATCHDOG")
        assert pings[-1] <= late, "the last ping must come within one interval of the stall"
        run.backend.release.set()
        assert rx.wait_for(lambda m: any(t > late and "WATCHDOG" in f for t, f in m)), "pings resume with the loop"
    rx.close()


def with_values(field: str, index: int, value: float) -> Callable[[SensorFrame], SensorFrame]:
    def inject(frame: SensorFrame) -> SensorFrame:
        array = getattr(frame, field)
        array = (np.zeros(9) if array is None else array.astype(float)).copy()
        array[index] = value
        if field == "stale":
            return dataclasses.replace(frame, stale=array.astype(bool))
        return dataclasses.replace(frame, **{field: array})

    return inject


# check, [safety] settings, the fault, the state it must end in
REACTIONS: list[tuple[str, dict[str, Any], str, str]] = [
    ("position", {"position_reaction": "hold"}, "position_rad", "armed"),
    ("velocity", {"velocity_reaction": "safe_stop"}, "velocity_rad_s", "disarmed"),
    ("load", {"load_reaction": "torque_off", "load_window_s": 0.05}, "load_estimate", "disarmed"),
    ("stale", {"stale_reaction": "safe_stop", "stale_budget_ticks": 2}, "stale", "disarmed"),
    ("alarm", {"alarm_reaction": "hold"}, "temperature_c", "armed"),
    ("tilt", {"tilt_reaction": "torque_off"}, "mocap", "disarmed"),
    ("overrun", {"overrun_reaction": "safe_stop", "overrun_streak_ticks": 3}, "clock", "disarmed"),
    ("rate", {"rate_reaction": "warn", "max_rate_rad_s": 0.2}, "none", "walking"),
]
FAULT_VALUES = {"position_rad": 2.0, "velocity_rad_s": 30.0, "load_estimate": 1.0, "stale": 1.0, "temperature_c": 90.0}


@pytest.mark.parametrize(("check", "safety", "fault", "final"), REACTIONS, ids=[r[0] for r in REACTIONS])
def test_each_check_trips_on_sim_with_its_configured_reaction(
    calibration: Calibration, check: str, safety: dict[str, Any], fault: str, final: str
) -> None:
    torso, clock = FakeTorso(), LateClock()
    with running_daemon(calibration, safety=safety, mocap=torso, clock=clock) as run:
        run.send("arm")
        assert run.send("walk")["state"] == "walking"
        assert fault == "none" or run.send("status")["trips"] == 0
        if fault in FAULT_VALUES:
            run.backend.inject = with_values(fault, 3, FAULT_VALUES[fault])
        elif fault == "mocap":
            half = math.radians(80) / 2
            torso.quaternion_wxyz = np.array([math.cos(half), 0.0, math.sin(half), 0.0])
        elif fault == "clock":
            clock.late = True
        status = run.wait_status(lambda s: s["trips"] > 0 and (final == "walking" or s["state"] != "walking"))
        clock.late = False
        assert status["state"] == final, status
        assert status["torque"] == (final != "disarmed")
        reaction = safety[f"{check}_reaction"]
        trip_writes, trip = next((w, t) for t, w in run.events if t.startswith(f"safety trip: {check}"))
        assert trip.endswith(f"-> {reaction}"), trip
        if reaction in ("safe_stop", "torque_off"):
            off_writes = next(w for text, w in run.events if text.startswith("torque off (safety"))
            ramp_ticks = off_writes - trip_writes
            assert (ramp_ticks > 1) if reaction == "safe_stop" else (ramp_ticks <= 1), ramp_ticks


def test_the_log_is_thinned_while_disarmed(calibration: Calibration) -> None:
    with running_daemon(calibration) as run:
        run.wait_status(lambda s: s["tick"] >= 40)
        run.send("arm")
        start = run.send("status")["tick"]
        run.wait_status(lambda s: s["tick"] >= start + 20)
    idle = [r.tick for r in run.records if r.run_phase == "disarmed"]
    armed = [r.tick for r in run.records if r.run_phase == "armed"]
    assert idle and all(tick % 10 == 0 for tick in idle) and len(idle) <= 1 + max(idle) // 10
    assert len(armed) >= 15 and armed == list(range(armed[0], armed[0] + len(armed))), "armed ticks: every one"


def test_real_time_settings_degrade_with_a_warning(caplog: pytest.LogCaptureFixture) -> None:
    from salamander_rt.realtime import pin_thread, use_realtime_priority

    assert not pin_thread((4096,), "control thread")
    assert not use_realtime_priority(1000, "control thread")
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert any("CPU affinity (4096,) for the control thread not possible" in w for w in warnings), warnings
    assert any("SCHED_FIFO 1000 for the control thread not permitted" in w for w in warnings), warnings


def test_the_cpu_wakeup_latency_request_is_held_while_asked_for(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    from salamander_rt.realtime import cpu_wakeup_latency_limited, limit_cpu_wakeup_latency

    device = tmp_path / "cpu_dma_latency"  # the kernel's device takes a 32-bit value the same way
    device.write_bytes(b"")
    with cpu_wakeup_latency_limited(0, str(device)) as granted:
        assert granted
        assert device.read_bytes() == (0).to_bytes(4, "little")
    assert limit_cpu_wakeup_latency(0, str(tmp_path / "missing" / "cpu_dma_latency")) is None
    assert any("not writable" in r.getMessage() for r in caplog.records if r.levelname == "WARNING")


def test_set_target_steers_a_policy_spine_and_is_refused_without_one(calibration: Calibration, tmp_path: Path) -> None:
    from salamander_rt.control.policy import OnnxPolicy, PolicySpine
    from tests.policy_models import write_policy

    with running_daemon(calibration) as run:
        refused = run.send("set", key="target_x_m", value=3.0)
        assert not refused["ok"] and "has no target" in refused["error"] and refused["target_xy_m"] is None
    policy = OnnxPolicy(write_policy(tmp_path / "p.onnx"), calibration.robot, (2.0, 0.0))
    with running_daemon(calibration, spine=PolicySpine(policy)) as run:
        run.send("arm")
        run.send("walk")
        reply = run.send("set", key="target_y_m", value=0.5)  # allowed while walking
        assert reply["ok"] and tuple(reply["target_xy_m"]) == (2.0, 0.5)
        assert policy.builder.target_xy_m == (2.0, 0.5)
        far = run.send("set", key="target_x_m", value=99.0)
        assert not far["ok"] and "out of range" in far["error"] and tuple(far["target_xy_m"]) == (2.0, 0.5)
