"""How hard a randomisation's twins are: a trained policy's validation success on them, whole and one
range at a time.

``python scripts/validation_twins.py MODEL.zip --config DIR [--randomize identified] [--method hybrid-cpg]
[--episodes 16] [--out FILE]``

The check is the training's own (``train/sac.py``'s ``validation_success``): goal walks from the
validation seeds (20001 on), each on its own twin drawn from the ranges, success = goal reached, no fall,
DY ≤ 0.05 m. It runs the policy (an SB3 checkpoint, the ``.zip`` beside a trained ``.onnx``) on the
calibration's twin without randomisation, with the whole randomisation, with its mocap noise and
dropouts alone, and with each of its ranges alone (the mocap noise kept). A policy that walks its own
twin well but fails on the randomised ones shows how much of a training's low validation score is the
ranges' doing, and which range does it.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from stable_baselines3 import SAC

from salamander_rt.config.calibration import load_calibration
from salamander_rt.eval.methods import make_method
from salamander_rt.train.env import SalamanderEnv
from salamander_rt.train.randomize import Randomization, load_randomization
from salamander_rt.train.sac import VALIDATION_BUDGET_S, VALIDATION_SEED_BASE, validation_success


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("model", type=Path, help="SB3 checkpoint (.zip)")
    parser.add_argument("--config", type=Path, default=None, help="calibration folder (default: the shipped one)")
    parser.add_argument("--randomize", default="identified", help="preset or TOML file, as train --randomize")
    parser.add_argument("--method", default="hybrid-cpg")
    parser.add_argument("--episodes", type=int, default=16)
    parser.add_argument("--out", type=Path, default=None, help="also write the table here")
    args = parser.parse_args()

    model = SAC.load(args.model, device="cpu")
    calibration = load_calibration(args.config)
    whole = load_randomization(args.randomize, calibration)
    seeds = tuple(range(VALIDATION_SEED_BASE, VALIDATION_SEED_BASE + args.episodes))
    cases: list[tuple[str, Randomization | None]] = [
        ("none (the calibration's twin, clean mocap)", None),
        ("all ranges", whole),
        ("the mocap noise alone, no range", dataclasses.replace(whole, ranges={})),
    ]
    for name, span in whole.ranges.items():
        cases.append((f"{name} {span[0]:.3g}–{span[1]:.3g} alone", dataclasses.replace(whole, ranges={name: span})))

    lines = [
        f"# Validation success of {args.model.name} ({args.method}) on {args.config or 'the shipped calibration'}'s "
        f"twins, randomisation {whole.name!r}",
        "",
        f"`python scripts/validation_twins.py {args.model} --config {args.config} --randomize {args.randomize} "
        f"--episodes {args.episodes}`: {args.episodes} goal walks (seeds {seeds[0]}–{seeds[-1]}) per row.",
        "",
        "| twins | validation success |",
        "|---|---|",
    ]
    print("\n".join(lines), flush=True)
    started = time.perf_counter()
    for label, randomization in cases:
        env = SalamanderEnv(
            calibration,
            make_method(args.method),
            episode_s=VALIDATION_BUDGET_S,
            randomization=randomization,
        )
        row = f"| {label} | {100 * validation_success(env, model, seeds):.0f} % |"  # type: ignore[arg-type]
        lines.append(row)
        print(row, flush=True)
    lines += ["", f"{time.perf_counter() - started:.0f} s."]
    print(lines[-1])
    if args.out is not None:
        args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
