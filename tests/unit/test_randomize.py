"""Domain randomisation files (``train spine --randomize FILE``): presets as a base, focus corners, and
refusals that name the key."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from salamander_rt.config.calibration import Calibration, load_calibration
from salamander_rt.core.errors import ConfigError
from salamander_rt.train.randomize import load_randomization, wide

REPO = Path(__file__).resolve().parents[2]
WEAK_CORNER = REPO / "calibration" / "randomize" / "weak-corner.toml"


@pytest.fixture(scope="module")
def calibration() -> Calibration:
    return load_calibration()


def _inside(values: dict[str, float], ranges: dict[str, tuple[float, float]]) -> bool:
    return all(low <= values[name] <= high for name, (low, high) in ranges.items())


def test_the_weak_corner_file_is_wide_plus_its_focus(calibration: Calibration) -> None:
    found = load_randomization(str(WEAK_CORNER), calibration)
    assert found.ranges == wide(calibration).ranges
    assert found.mocap == wide(calibration).mocap
    (focus,) = found.focus
    assert focus.name == "weak-servo" and focus.share == pytest.approx(0.3)
    for name, (low, high) in focus.ranges.items():  # a corner of wide, not new territory
        outer_low, outer_high = found.ranges[name]
        assert outer_low <= low <= high <= outer_high, name


def test_a_focus_takes_its_share_of_the_episodes(calibration: Calibration) -> None:
    found = load_randomization(str(WEAK_CORNER), calibration)
    (focus,) = found.focus
    rng = np.random.default_rng(7)
    draws = [found.sample(rng) for _ in range(3000)]
    in_corner = np.mean([_inside(d, focus.ranges) for d in draws])
    rng = np.random.default_rng(7)
    by_chance = np.mean([_inside(wide(calibration).sample(rng), focus.ranges) for _ in range(3000)])
    # the focus's 30 % plus what the other 70 % put there by chance (about 1 %)
    assert 0.27 < in_corner < 0.34
    assert by_chance < 0.03
    assert all(_inside(d, found.ranges) for d in draws)


def test_the_curriculum_shrinks_a_focus_towards_the_calibration_twin(calibration: Calibration) -> None:
    found = load_randomization(str(WEAK_CORNER), calibration)
    assert found.at(0.0).focus[0].ranges["XL-320.stall"] == pytest.approx((1.0, 1.0))
    low, high = found.at(0.5).focus[0].ranges["XL-320.stall"]
    assert 0.5 < low < high < 1.0
    assert found.at(1.0) is found


def test_a_file_without_focus_samples_exactly_as_its_ranges_did(tmp_path: Path, calibration: Calibration) -> None:
    file = tmp_path / "plain.toml"
    file.write_text("[ranges]\nmass = [0.8, 1.2]\nlatency_s = [0.0, 0.02]\n")
    found = load_randomization(str(file), calibration)
    assert not found.focus
    first = found.sample(np.random.default_rng(3))
    rng = np.random.default_rng(3)
    expected_mass = float(np.exp(rng.uniform(np.log(0.8), np.log(1.2))))
    assert first["mass"] == pytest.approx(expected_mass)
    assert first["latency_s"] == pytest.approx(rng.uniform(0.0, 0.02))


@pytest.mark.parametrize(
    ("text", "names"),
    [
        ('base = "narrow"\n', ("base", "'narrow'", "wide")),
        ("[mocap]\nnoise_m = 0.001\n", ("ranges", "base")),
        (
            'base = "wide"\n[[focus]]\nname = "a"\nshare = 0.7\n[focus.ranges]\nmass = [0.8, 0.9]\n'
            '[[focus]]\nname = "b"\nshare = 0.5\n[focus.ranges]\nmass = [1.1, 1.2]\n',
            ("focus", "1.2"),
        ),
        ('base = "wide"\n[[focus]]\nname = "a"\nshare = 0.3\n[focus.ranges]\nstal = [0.5, 0.7]\n', ("stal",)),
        ('base = "wide"\n[[focus]]\nname = "a"\nshare = 0\n[focus.ranges]\nmass = [0.8, 0.9]\n', ("share",)),
        ('base = "wide"\n[[focus]]\nname = "a"\nshare = 0.3\n[focus.ranges]\nmass = [0.9, 0.8]\n', ("mass",)),
        ('base = "wide"\n[[focus]]\nname = "a"\nshare = 0.3\nranges = {}\n', ("ranges", "empty")),
        (
            'base = "wide"\n[[focus]]\nname = "a"\nshare = 0.3\nweight = 2\n[focus.ranges]\nmass = [0.8, 0.9]\n',
            ("weight", "unknown"),
        ),
    ],
)
def test_a_bad_file_is_refused_naming_the_key(
    tmp_path: Path, calibration: Calibration, text: str, names: tuple[str, ...]
) -> None:
    file = tmp_path / "bad.toml"
    file.write_text(text)
    with pytest.raises(ConfigError) as caught:
        load_randomization(str(file), calibration)
    message = str(caught.value)
    assert str(file) in message or "bad.toml" in message
    for name in names:
        assert name in message, (name, message)


def test_a_fitted_value_varies_at_least_by_its_floor_however_small_its_std(calibration: Calibration) -> None:
    from dataclasses import replace

    from salamander_rt.train.randomize import identified

    tiny = {"foot_friction": 1.5e-4, "latency_s": 6e-6, "XL-320.stall": 2e-4, "mocap_offset_x_m": 1e-6}
    twin = replace(calibration.twin, fit_std=tiny, foot_friction=0.656, command_latency_s=0.0235)
    ranges = identified(Calibration(calibration.robot, twin)).ranges
    assert ranges["foot_friction"] == pytest.approx((0.656 * 0.95, 0.656 * 1.05))
    assert ranges["latency_s"] == pytest.approx((0.0215, 0.0255))
    assert ranges["XL-320.stall"] == pytest.approx((0.95, 1.05))
    assert ranges["mocap_offset_x_m"] == pytest.approx((-0.005, 0.005))
    wide_std = replace(twin, fit_std={"foot_friction": 0.05})  # a std wider than the floor is kept
    assert identified(Calibration(calibration.robot, wide_std)).ranges["foot_friction"] == pytest.approx((0.556, 0.756))
