"""Tick ↔ rad conversions with calibration sign and offset."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from salamander_rt.servos.specs import RAD_PER_TICK
from salamander_rt.servos.units import quantize_rad, rad_to_ticks, ticks_to_rad


def test_centre_and_ends() -> None:
    assert ticks_to_rad(512) == pytest.approx(0.0)
    assert ticks_to_rad(1023) - ticks_to_rad(0) == pytest.approx(np.radians(300))
    assert rad_to_ticks(10.0) == 1023 and rad_to_ticks(-10.0) == 0


@given(st.integers(0, 1023), st.sampled_from([-1, 1]), st.floats(-0.5, 0.5))
def test_ticks_round_trip(tick: int, sign: int, offset: float) -> None:
    assert rad_to_ticks(ticks_to_rad(tick, sign, offset), sign, offset) == tick


@given(st.floats(-2.5, 2.5))
def test_quantization_error_is_at_most_half_a_tick(angle: float) -> None:
    assert abs(quantize_rad(angle) - angle) <= RAD_PER_TICK / 2 + 1e-12


def test_sign_flips_direction() -> None:
    assert rad_to_ticks(0.1, sign=-1) < 512 < rad_to_ticks(0.1, sign=1)
