"""Helpers shared by the command-line modules."""

from __future__ import annotations

import argparse

from salamander_rt.config import Calibration
from salamander_rt.errors import ConfigError


def positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be greater than 0")
    return value


def host_port(spec: str, option: str) -> tuple[str, int]:
    host, _, port = spec.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ConfigError(option, spec, "expected HOST:PORT, e.g. 127.0.0.1:1511")
    return host, int(port)


def with_torque_limit(calibration: Calibration, fraction: float | None) -> Calibration:
    """``--torque-limit``: every servo's Torque Limit capped at arming (first motion on a new robot)."""
    if fraction is None:
        return calibration
    from dataclasses import replace

    if not 0.0 < fraction <= 1.0:
        raise ConfigError(
            "--torque-limit", str(fraction), "out of range; allowed: greater than 0 up to 1 (fraction of max torque)"
        )
    robot = calibration.robot
    return replace(calibration, robot=replace(robot, dynamixel=replace(robot.dynamixel, torque_limit=fraction)))
