"""``eval --plant``'s episodes: when a servo of the plant shuts down, the episode ends there as a failure
with its cause, the evaluation goes on, and the report says how many episodes an alarm ended; and an
episode's figures do not depend on the episodes its worker ran before it."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from salamander_rt.config.calibration import load_calibration
from salamander_rt.eval.harness import EpisodeJob, EpisodeResult, EvalSpec, _init_worker, evaluate, run_episode
from salamander_rt.eval.report import write_outputs
from salamander_rt.plant.config import load_plant
from tests.support.plants import BENCH_ROBOT, edited_plant


def hot_spine_plant(folder: Path) -> Path:
    """bench-robot.toml with a spine winding that reaches its 70 °C limit within seconds of walking."""
    hot: dict[str, object] = {"thermal_time_constant_s": 0.5, "thermal_resistance_k_per_w": 400.0}
    return edited_plant(folder / "hot.toml", {"servos.AX-12A": hot})


def test_a_servo_alarm_ends_the_episode_as_a_failure_and_the_evaluation_goes_on(tmp_path: Path) -> None:
    plants = {
        "hot": load_plant(hot_spine_plant(tmp_path)),
        "stock": load_plant(BENCH_ROBOT),
    }
    results = list(
        evaluate((EvalSpec("hybrid-sine"),), episodes=2, seeds=1, budget_s=4.0, plants=plants, progress=False)
    )
    by_plant = {name: [r for r in results if r.variant == name] for name in plants}
    assert len(by_plant["hot"]) == len(by_plant["stock"]) == 2  # every episode ran, on both plants
    for r in by_plant["hot"]:
        assert "servo 10 (spine, AX-12A) on the plant raised an alarm: overheating after" in r.alarm, r.alarm
        assert not r.success
    assert all(r.alarm == "" for r in by_plant["stock"])
    write_outputs(results, tmp_path / "out", title="t", command="c")
    text = (tmp_path / "out" / "results.md").read_text()
    assert "| hot | hybrid-sine | 2 of 2 | seed 0, episode 0: servo 10 (spine, AX-12A)" in text
    assert "| stock |" not in text.split("## Episodes ended by a servo alarm")[1]
    assert "overheating after" in (tmp_path / "out" / "episodes.csv").read_text()


@pytest.mark.parametrize("plant_file", ["bench-robot.toml", "bench-robot-bullet.toml"])
def test_an_episode_on_the_plant_does_not_depend_on_the_episodes_before_it(plant_file: str) -> None:
    """A worker reuses one plant for its episodes; an episode's figures must come from its own seed (the
    sensor noise, the body), not from which episodes that worker happened to run first."""
    plant = load_plant(BENCH_ROBOT.with_name(plant_file))
    calibration = load_calibration()
    spec = EvalSpec("hybrid-sine")

    def worker_runs(*episodes: int) -> EpisodeResult:
        _init_worker({"p": calibration}, "flat", (spec,), {}, {"p": plant})
        results = [run_episode(EpisodeJob("p", spec.method, 0, e, 3.0)) for e in episodes]
        return results[-1]

    alone, after_another = worker_runs(1), worker_runs(0, 1)
    for field in dataclasses.fields(EpisodeResult):
        a, b = getattr(alone, field.name), getattr(after_another, field.name)
        assert np.array_equal(a, b) if isinstance(a, np.ndarray) else a == b, field.name
