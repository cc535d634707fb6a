"""One test per emulator fault: the backend's reaction seen from outside.

Each starts the emulator with one ``--fault``, runs the real CLI against it, and checks the exit
code, the one-line message (never a traceback) and what the emulator saw.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from salamander_rt.config.calibration import Calibration
from tests.conftest import EditFn
from tests.support.emulator_process import EmulatorProcess, run_cli, run_on_emulator


def hil(
    tmp_path: Path, fault: str, duration_s: float = 3.0, config: Path | None = None, *more_faults: str
) -> tuple[Any, dict[str, Any], dict[str, Any] | None]:
    faults = [arg for spec in (fault, *more_faults) for arg in ("--fault", spec)]
    with EmulatorProcess(tmp_path, "--physics", *faults) as emulator:
        out = tmp_path / "run.json"
        extra = ("--config", str(config)) if config is not None else ()
        done = run_on_emulator(emulator.link, "--duration", str(duration_s), "--json", str(out), *extra)
        journal = emulator.stop()
    assert "Traceback" not in done.stderr, done.stderr
    return done, journal, json.loads(out.read_text()) if out.exists() else None


def assert_safe_stop(journal: dict[str, Any]) -> None:
    for servo in journal["servos"]:
        assert not servo["torque_enabled"], servo
        assert servo["torque_disable_writes"] >= 1, servo


@pytest.mark.parametrize("fault", ["drop:5", "corrupt:5"])
def test_lost_or_damaged_replies_are_retried_and_the_run_completes(tmp_path: Path, fault: str) -> None:
    done, journal, result = hil(tmp_path, fault)
    assert done.returncode == 0, done.stderr
    assert result is not None and result["backend"]["retries"] > 0
    assert result["backend"]["failed_transactions"] > 0
    assert_safe_stop(journal)


# the fault, what the one-line message must say; each stops a walking robot: exit 3, every servo torque off
# (robot.toml's budgets: "{budget}" is its [dynamixel] stale_budget_ticks)
STOPS = {
    "a servo silent past the stale budget": (
        "silence:3@1.0",
        ("servo 3 (RF_protraction", "no reply for {over} ticks in a row (budget {budget})"),
    ),
    "replies delayed past the timeout count as stale": ("delay:20:5@1.0", ("5 (LH_protraction", "no reply")),
    "an XL-320 alarm, by name": ("alarm:4@1.0:overload", ("servo 4 (RF_elevation, XL-320)", "overload")),
    "an AX-12A alarm, in its error byte": ("alarm:10@1.0:overheating", ("servo 10 (spine, AX-12A)", "overheating")),
    "a voltage sag below the limit": ("sag:5.5@1.0", ("input voltage",)),
}


@pytest.mark.parametrize(("fault", "says"), STOPS.values(), ids=STOPS.keys())
def test_a_fault_while_walking_stops_the_robot_with_one_clear_line(
    tmp_path: Path, calibration: Calibration, fault: str, says: tuple[str, ...]
) -> None:
    budget = calibration.robot.dynamixel.stale_budget_ticks
    done, journal, _ = hil(tmp_path, fault)
    assert done.returncode == 3, done.stderr
    lines = [text.format(budget=budget, over=budget + 1) for text in says]
    assert all(text in done.stderr for text in lines), done.stderr
    assert_safe_stop(journal)  # it still hears the bus: the torque-off reached it too


def test_servos_silent_past_the_budget_in_the_same_tick_are_all_named(tmp_path: Path, calibration: Calibration) -> None:
    budget = calibration.robot.dynamixel.stale_budget_ticks
    done, journal, _ = hil(tmp_path, "silence:3@1.0", 3.0, None, "silence:4@1.0")
    assert done.returncode == 3, done.stderr
    named = "servos 3 (RF_protraction, XL-320), 4 (RF_elevation, XL-320) on "
    assert named in done.stderr, done.stderr
    assert f"gave no reply for {budget + 1} ticks in a row (budget {budget})" in done.stderr, done.stderr
    assert_safe_stop(journal)


def test_a_brown_out_is_named_and_the_rest_of_the_robot_stops(tmp_path: Path, hil_edit: EditFn) -> None:
    # reboot:5: servo 5 silent for its boot time, then back with its RAM at the power-on defaults. With
    # the backend's budget above the boot time (a robot.toml may have one), the servo answers while the
    # robot is still armed: the read-back finds its torque off and the supervisor's reboot check reacts
    # ([safety] reboot_reaction, safe_stop); with robot.toml's 5 ticks the silence stops it first (above)
    config = hil_edit("robot.toml", "stale_budget_ticks = 5 ", "stale_budget_ticks = 100 ", 1)
    done, journal, _ = hil(tmp_path, "reboot:5@1.0", duration_s=4.0, config=config)
    assert done.returncode == 5, done.stderr
    assert "safety trip: reboot LH_protraction: servo 5 answered again with its torque off" in done.stderr
    assert "-> safe_stop; the run stopped: ramped to rest; torque is off" in done.stderr
    rebooted = next(s for s in journal["servos"] if s["id"] == 5)
    assert rebooted["brown_outs"] == 1
    assert_safe_stop(journal)  # the others ramped to rest; all torque off (the rebooted one hears it again)


def test_an_unplugged_adapter_is_one_clear_message(tmp_path: Path) -> None:
    done, journal, _ = hil(tmp_path, "unplug@1.0")
    assert done.returncode == 3, done.stderr  # the run (4 s) did not finish: the unplug came while it walked
    assert "the adapter is gone (unplugged?)" in done.stderr
    # the fault clock never fires early (how late it fires is the emulator's scheduling, not the host's
    # reaction; a loaded machine makes it later, and the exit code above says it still came mid-run)
    assert journal["unplugged_at_s"] is not None and journal["unplugged_at_s"] >= 1.0


# the fault, what the message must say; each is refused at arming: exit 3, torque never enabled
REFUSALS = {
    "an id answering twice": ("duplicate:4", ("arming refused, torque stays off", "two servos share id 4")),
    "a wrong model number": ("model:5=1060", ("model number 1060 answered, expected 350 (XL-320)",)),
    "a missing servo": ("missing:7", ("servo 7 (RH_protraction, XL-320)", "did not answer")),
}


@pytest.mark.parametrize(("fault", "says"), REFUSALS.values(), ids=REFUSALS.keys())
def test_a_bad_bus_is_refused_before_torque(tmp_path: Path, fault: str, says: tuple[str, ...]) -> None:
    done, journal, _ = hil(tmp_path, fault)
    assert done.returncode == 3, done.stderr
    assert all(text in done.stderr for text in says), done.stderr
    assert not any(s["torque_ever_enabled"] for s in journal["servos"])


def test_a_malformed_fault_spec_is_a_clear_error() -> None:
    done = run_cli("emulate", "--link", "/tmp/never", "--fault", "alarm:3")
    assert done.returncode == 2
    assert "alarm:3" in done.stderr and "needs a time" in done.stderr
