"""``NAME=NUMBER`` overrides (``--reward``, ``--sac``): values parsed, mistakes named with their fix."""

from __future__ import annotations

import pytest

from salamander_rt.core.assignments import parse_assignments
from salamander_rt.core.errors import ConfigError
from salamander_rt.train.reward import RewardWeights, parse_weights


def test_assignments_parse_to_numbers_by_name() -> None:
    assert parse_assignments("--sac", ["learning_rate=1e-3", "tau=0.02"], ("learning_rate", "tau"), "NAME=VALUE") == {
        "learning_rate": 0.001,
        "tau": 0.02,
    }
    assert parse_weights(["lateral=80"]) == RewardWeights(**{**RewardWeights().as_dict(), "lateral": 80.0})


@pytest.mark.parametrize(
    ("entry", "named"),
    [
        ("learning_rat=1", "NAME one of learning_rate, tau"),
        ("tau", "NAME one of"),
        ("tau=fast", "value must be a number"),
    ],
)
def test_a_bad_assignment_names_the_option_the_entry_and_the_fix(entry: str, named: str) -> None:
    with pytest.raises(ConfigError) as error:
        parse_assignments("--sac", [entry], ("learning_rate", "tau"), "NAME=VALUE")
    assert str(error.value).startswith(f"--sac: {entry}: ") and named in str(error.value)
