"""One test per emulator fault: the backend's reaction seen from outside.

Each starts the emulator with one ``--fault``, runs the real CLI against it, and checks the exit
code, the one-line message (never a traceback) and what the emulator saw.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from tests.hil import EmulatorProcess, run_cli


def hil(tmp_path: Path, fault: str, duration_s: float = 3.0) -> tuple[Any, dict[str, Any], dict[str, Any] | None]:
    with EmulatorProcess(tmp_path, "--physics", "--fault", fault) as emulator:
        out = tmp_path / "run.json"
        done = run_cli(
            "run",
            "--backend",
            "dynamixel",
            "--port",
            str(emulator.link),
            "--duration",
            str(duration_s),
            "--json",
            str(out),
        )
        journal = emulator.stop()
    assert "Traceback" not in done.stderr, done.stderr
    return done, journal, json.loads(out.read_text()) if out.exists() else None


def assert_safe_stop(journal: dict[str, Any], except_ids: tuple[int, ...] = ()) -> None:
    for servo in journal["servos"]:
        if servo["id"] not in except_ids:
            assert not servo["torque_enabled"], servo
            assert servo["torque_disable_writes"] >= 1, servo


def assert_never_armed(journal: dict[str, Any]) -> None:
    assert not any(s["torque_ever_enabled"] for s in journal["servos"])


@pytest.mark.parametrize("fault", ["drop:5", "corrupt:5"])
def test_lost_or_damaged_replies_are_retried_and_the_run_completes(tmp_path: Path, fault: str) -> None:
    done, journal, result = hil(tmp_path, fault)
    assert done.returncode == 0, done.stderr
    assert result is not None and result["backend"]["retries"] > 0
    assert result["backend"]["failed_transactions"] > 0
    assert_safe_stop(journal)


def test_a_servo_silent_past_the_stale_budget_stops_the_robot(tmp_path: Path) -> None:
    done, journal, _ = hil(tmp_path, "silence:3@1.0")
    assert done.returncode == 3
    assert "servo 3 (RF_protraction" in done.stderr and "no reply for 6 ticks" in done.stderr
    assert_safe_stop(journal)  # it still hears the bus: the torque-off reached it too


def test_replies_delayed_past_the_timeout_count_as_stale(tmp_path: Path) -> None:
    done, journal, _ = hil(tmp_path, "delay:20:5@1.0")
    assert done.returncode == 3
    assert "servo 5 (LH_protraction" in done.stderr and "no reply" in done.stderr
    assert_safe_stop(journal)


def test_a_servo_alarm_stops_the_robot_with_its_name(tmp_path: Path) -> None:
    done, journal, _ = hil(tmp_path, "alarm:4@1.0:overload")
    assert done.returncode == 3
    assert "servo 4 (RF_elevation, XL-320)" in done.stderr and "overload" in done.stderr
    assert_safe_stop(journal)


def test_an_ax12a_alarm_is_seen_in_its_error_byte(tmp_path: Path) -> None:
    done, journal, _ = hil(tmp_path, "alarm:10@1.0:overheating")
    assert done.returncode == 3
    assert "servo 10 (spine, AX-12A)" in done.stderr and "overheating" in done.stderr
    assert_safe_stop(journal)


def test_a_voltage_sag_below_the_limit_stops_the_robot(tmp_path: Path) -> None:
    done, journal, _ = hil(tmp_path, "sag:5.5@1.0")
    assert done.returncode == 3
    assert "input voltage" in done.stderr
    assert_safe_stop(journal)


def test_an_unplugged_adapter_is_one_clear_message(tmp_path: Path) -> None:
    done, journal, _ = hil(tmp_path, "unplug@1.0")
    assert done.returncode == 3
    assert "the adapter is gone (unplugged?)" in done.stderr
    assert journal["unplugged_at_s"] == pytest.approx(1.0, abs=0.2)


def test_an_id_answering_twice_is_refused_before_torque(tmp_path: Path) -> None:
    done, journal, _ = hil(tmp_path, "duplicate:4")
    assert done.returncode == 3
    assert "arming refused, torque stays off" in done.stderr and "two servos share id 4" in done.stderr
    assert_never_armed(journal)


def test_a_wrong_model_number_is_refused_before_torque(tmp_path: Path) -> None:
    done, journal, _ = hil(tmp_path, "model:5=1060")
    assert done.returncode == 3
    assert "model number 1060 answered, expected 350 (XL-320)" in done.stderr
    assert_never_armed(journal)


def test_a_missing_servo_is_refused_before_torque(tmp_path: Path) -> None:
    done, journal, _ = hil(tmp_path, "missing:7")
    assert done.returncode == 3
    assert "servo 7 (RH_protraction, XL-320)" in done.stderr and "did not answer" in done.stderr
    assert_never_armed(journal)


def test_a_malformed_fault_spec_is_a_clear_error() -> None:
    done = run_cli("emulate", "--link", "/tmp/never", "--fault", "alarm:3")
    assert done.returncode == 2
    assert "alarm:3" in done.stderr and "needs a time" in done.stderr
