"""One test per class of configuration error; each checks the message names the key and the value."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from salamander_rt.config import JOINT_NAMES, load_calibration
from salamander_rt.errors import ConfigError
from tests.conftest import EditFn


def _error(path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        load_calibration(path)
    return str(info.value)


def test_shipped_calibration_loads_frozen(calibration):  # type: ignore[no-untyped-def]
    assert set(calibration.robot.joint_names) == set(JOINT_NAMES)
    assert calibration.robot.control_period_s == pytest.approx(0.01)
    with pytest.raises(dataclasses.FrozenInstanceError):
        calibration.robot.name = "x"


def test_config_accepts_robot_toml_path_beside_twin_toml(calibration_copy: Path) -> None:
    loaded = load_calibration(calibration_copy / "robot.toml")
    assert loaded.twin.source == calibration_copy / "twin.toml"


def test_missing_key_names_the_key(edit: EditFn) -> None:
    message = _error(edit("robot.toml", "frequency_hz = 0.6\n", "", 1))
    assert "gait.frequency_hz" in message and "missing" in message


def test_wrong_type_names_key_value_and_expected_type(edit: EditFn) -> None:
    message = _error(edit("robot.toml", "control_rate_hz = 100.0", 'control_rate_hz = "fast"', 1))
    assert "robot.control_rate_hz" in message and "'fast'" in message and "a number" in message


def test_out_of_range_names_key_value_and_range(edit: EditFn) -> None:
    message = _error(edit("robot.toml", "duty_factor = 0.75", "duty_factor = 0.4", 1))
    assert "gait.duty_factor" in message and "0.4" in message and "out of range" in message


def test_id_out_of_range_for_the_model(edit: EditFn) -> None:
    message = _error(edit("robot.toml", "id = 3\n", "id = 300\n", 1))
    assert "joints[2].id" in message and "300" in message and "0 to 252" in message


def test_duplicate_servo_id_names_both_joints(edit: EditFn) -> None:
    message = _error(edit("robot.toml", "id = 3\n", "id = 1\n", 1))
    assert "joints[2].id" in message and "duplicate servo id" in message and "LF_protraction" in message


def test_unknown_servo_model_lists_known_models(edit: EditFn) -> None:
    message = _error(edit("robot.toml", 'servo = "AX-12A"', 'servo = "MX-28"', 1))
    assert "joints[8].servo" in message and "'MX-28'" in message and "XL-320" in message and "AX-12A" in message


def test_ax12a_at_id_253_is_refused_with_the_reason(edit: EditFn) -> None:
    message = _error(edit("robot.toml", "id = 10\n", "id = 253\n", 1))
    assert "joints[8].id" in message and "253" in message and "Protocol 2.0 header" in message


def test_mixed_protocols_on_a_bus_that_forbids_sharing(edit: EditFn) -> None:
    message = _error(edit("robot.toml", "mixed_protocols = true", "mixed_protocols = false", 1))
    assert "joints[8].bus" in message and "mixed_protocols = false" in message and "Protocol 1" in message


def test_unknown_key_is_a_typo_not_a_default(edit: EditFn) -> None:
    message = _error(edit("robot.toml", "duty_factor = 0.75", "duty_factor = 0.75\nduty_facter = 0.7", 1))
    assert "gait.duty_facter" in message and "unknown key" in message


def test_missing_joint_lists_what_is_missing(edit: EditFn) -> None:
    message = _error(edit("robot.toml", 'name = "spine"', 'name = "LF_protraction"', 1))
    assert "joints[8].name" in message and "twice" in message


def test_rest_pose_outside_limits(edit: EditFn) -> None:
    message = _error(edit("robot.toml", "rest_rad = 0.0\n", "rest_rad = 1.5\n", 1))
    assert "joints[0].rest_rad" in message and "1.5" in message


def test_sign_must_be_plus_or_minus_one(edit: EditFn) -> None:
    message = _error(edit("robot.toml", "sign = 1\n", "sign = 0\n", 1))
    assert "joints[0].sign" in message


def test_toml_syntax_error_names_the_file(edit: EditFn) -> None:
    path = edit("twin.toml", "[physics]", "[physics", 1)
    message = _error(path)
    assert "twin.toml" in message and "not valid TOML" in message


def test_missing_file_says_how_to_fix(tmp_path: Path) -> None:
    (tmp_path / "robot.toml").write_text("")
    message = _error(tmp_path / "nowhere")
    assert "nowhere" in message and "calibration folder" in message


def test_twin_servo_model_must_be_known(edit: EditFn) -> None:
    message = _error(edit("twin.toml", '[servos."AX-12A"]', '[servos."AX-18"]', 1))
    assert "servos.AX-18" in message and "unknown servo model" in message


def test_twin_bool_is_not_a_number(edit: EditFn) -> None:
    message = _error(edit("twin.toml", "timestep_s = 0.002", "timestep_s = true", 1))
    assert "physics.timestep_s" in message and "boolean" in message
