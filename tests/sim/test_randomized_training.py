"""Randomised training reaches the episodes: the curriculum set by the training callback is the one the
training env draws its twins with (through SB3's ``Monitor`` wrapper)."""

from __future__ import annotations

from pathlib import Path

from stable_baselines3 import SAC

from salamander_rt.config.calibration import load_calibration
from salamander_rt.train.env import SalamanderEnv
from salamander_rt.train.randomize import load_randomization
from salamander_rt.train.sac import CURRICULUM_EVERY, CurveCallback, TrainConfig

CAL = load_calibration()


def test_the_callbacks_curriculum_reaches_the_training_episodes(tmp_path: Path) -> None:
    randomization = load_randomization("wide", CAL)
    config = TrainConfig(steps=2 * CURRICULUM_EVERY, randomization=randomization, eval_every=10**9)
    env = SalamanderEnv(CAL, config.method_spec(), policy_rate_hz=config.policy_rate_hz, randomization=randomization)
    env.curriculum = 0.0  # as train() starts it
    model = SAC("MlpPolicy", env, device="cpu", buffer_size=1000, learning_starts=10**9)
    callback = CurveCallback(config, CAL, tmp_path / "p.onnx", baseline_m=1.0)
    callback.init_callback(model)
    env.reset(seed=5)
    assert env.twin_values == {name: randomization.centre.get(name, 1.0) for name in randomization.ranges}

    model.num_timesteps = CURRICULUM_EVERY  # half the ramp (0.5 of 2 × CURRICULUM_EVERY steps): full strength
    callback.on_step()
    assert env.curriculum == 1.0
    env.reset(seed=5)
    moved = [name for name, value in env.twin_values.items() if value != randomization.centre.get(name, 1.0)]
    assert len(moved) == len(randomization.ranges)
    for name, value in env.twin_values.items():
        low, high = randomization.ranges[name]
        assert low <= value <= high
