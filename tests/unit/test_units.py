"""Tick ↔ rad conversions with calibration sign and offset."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from salamander_rt.servos.specs import RAD_PER_TICK, SPEED_RAD_S_PER_UNIT
from salamander_rt.servos.units import (
    FeedbackDecoder,
    JointQuantizer,
    TickEncoder,
    baud_from_register,
    baud_to_register,
    decode_signed_10bit,
    encode_signed_10bit,
    load_estimate_to_raw,
    load_raw_to_estimate,
    quantize_rad,
    rad_to_ticks,
    speed_rad_s_to_raw,
    speed_raw_to_rad_s,
    temperature_raw_to_c,
    ticks_to_rad,
    voltage_raw_to_v,
    voltage_v_to_raw,
)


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


def test_joint_quantizer_equals_quantize_rad_bit_for_bit() -> None:
    rng = np.random.default_rng(1)
    sign = np.array([1, -1, 1, -1, 1, -1, 1, -1, 1])
    offset = rng.uniform(-0.3, 0.3, 9)
    quantizer = JointQuantizer(sign, offset)
    half_ticks = (np.arange(-520, 520) + 0.5) * RAD_PER_TICK  # (near-)ties, and past both ends
    for angle in [*rng.uniform(-3.0, 3.0, (500, 9)), *np.resize(half_ticks, (len(half_ticks) // 9, 9))]:
        out = np.empty(9)
        assert quantizer.quantize(angle, out=out) is out
        np.testing.assert_array_equal(out, quantize_rad(angle, sign, offset), strict=True)
        assert quantizer.quantize(angle.copy(), out=angle) is angle  # in place
        np.testing.assert_array_equal(angle, out)


def test_tick_encoder_equals_rad_to_ticks() -> None:
    rng = np.random.default_rng(2)
    sign = np.array([1, -1, 1, -1, 1, -1, 1, -1, 1])
    offset = rng.uniform(-0.3, 0.3, 9)
    encoder = TickEncoder(sign, offset)
    half_ticks = (np.arange(-520, 520) + 0.5) * RAD_PER_TICK  # ties (Python rounds half to even, as rint), both ends
    for angle in [*rng.uniform(-3.0, 3.0, (500, 9)), *np.resize(half_ticks + 0.3, (len(half_ticks) // 9, 9))]:
        ticks = encoder.ticks(angle.tolist())
        assert ticks == rad_to_ticks(angle, sign, offset).tolist()
        assert all(type(t) is int for t in ticks)
    assert encoder.unclipped([10.0] * 9)[0] > 1023  # a reading that adds noise clips after it


def test_feedback_decoder_equals_the_unit_functions_for_every_register_value() -> None:
    sign = np.array([1.0, -1.0, 1.0])
    offset = np.array([0.0, 0.25, -0.1])
    decoder = FeedbackDecoder(sign, offset)
    positions, signed = np.arange(1024), np.arange(2048)
    for raw in range(0, 2048, 7):
        values = [(int(positions[(raw + k) % 1024]), int(signed[(raw + 3 * k) % 2048]), raw) for k in range(3)]
        position, speed, load = decoder.decode(values)
        column = np.array(values)
        np.testing.assert_array_equal(position, ticks_to_rad(column[:, 0], sign, offset), strict=True)
        np.testing.assert_array_equal(speed, speed_raw_to_rad_s(column[:, 1], sign), strict=True)
        np.testing.assert_array_equal(load, load_raw_to_estimate(column[:, 2], sign), strict=True)


def test_sign_flips_direction() -> None:
    assert rad_to_ticks(0.1, sign=-1) < 512 < rad_to_ticks(0.1, sign=1)


@given(st.integers(-1023, 1023))
def test_signed_10bit_round_trip(value: int) -> None:
    raw = encode_signed_10bit(value)
    assert 0 <= raw <= 2047
    assert decode_signed_10bit(raw) == value


def test_direction_bit_means_clockwise() -> None:
    assert decode_signed_10bit(1024 + 100) == -100
    assert decode_signed_10bit(100) == 100
    assert encode_signed_10bit(-5000) == 2047  # saturates


@given(st.floats(-11.8, 11.8), st.sampled_from([-1, 1]))  # 1023 units ≈ 11.9 rad/s
def test_speed_round_trip_within_one_unit(speed: float, sign: int) -> None:
    back = speed_raw_to_rad_s(speed_rad_s_to_raw(speed, sign), sign)
    assert abs(back - speed) <= SPEED_RAD_S_PER_UNIT / 2 + 1e-12


@given(st.floats(-1.0, 1.0), st.sampled_from([-1, 1]))
def test_load_estimate_round_trip(load: float, sign: int) -> None:
    assert abs(load_raw_to_estimate(load_estimate_to_raw(load, sign), sign) - load) <= 0.0005 + 1e-12


def test_voltage_and_temperature() -> None:
    assert voltage_raw_to_v(74) == pytest.approx(7.4)
    assert voltage_v_to_raw(11.1) == 111
    assert temperature_raw_to_c(45) == 45.0


def test_baud_registers_of_both_models() -> None:
    assert baud_to_register("XL-320", 1_000_000) == 3 and baud_from_register("XL-320", 3) == 1_000_000
    assert baud_to_register("AX-12A", 1_000_000) == 1 and baud_from_register("AX-12A", 1) == 1_000_000
    assert baud_from_register("AX-12A", baud_to_register("AX-12A", 57600)) == pytest.approx(57600, rel=0.01)
    with pytest.raises(ValueError, match="XL-320 runs at"):
        baud_to_register("XL-320", 500_000)
