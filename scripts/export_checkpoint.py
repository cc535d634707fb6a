"""Export one checkpoint of a training (``<out>.step<N>.zip``, written every 20 000 steps) as the policy,
with that training's metadata: ``selected_step`` becomes N and ``selection`` says why.

A training exports the curve point its validation ranks best; a checkpoint is exported by hand when a
later, wider validation (``eval --variants FILE --first-seed S``: walks the reported tables never saw)
ranks another point higher. The export is checked against the checkpoint's ``predict`` as training does.

Run: ``.venv/bin/python scripts/export_checkpoint.py RUN.step20000.zip RUN.train.json OUT.onnx --why TEXT``
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

from stable_baselines3 import SAC

from salamander_rt.config.calibration import load_calibration
from salamander_rt.eval.methods import make_method
from salamander_rt.train.env import SalamanderEnv
from salamander_rt.train.sac import export_checked


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint", type=Path)
    parser.add_argument("record", type=Path, help="the training's .train.json")
    parser.add_argument("out", type=Path)
    parser.add_argument("--why", required=True, help="the selection, recorded in the metadata")
    args = parser.parse_args()
    found = re.search(r"\.step(\d+)\.zip$", args.checkpoint.name)
    if found is None:
        raise SystemExit(f"{args.checkpoint}: not a checkpoint (<out>.step<N>.zip)")
    record = json.loads(args.record.read_text())
    record.pop("export_error_rad", None)
    env = SalamanderEnv(load_calibration(), make_method(record["method"], joints=record["joints"]))
    model = SAC.load(args.checkpoint, env=env, device="cpu")
    metadata = {**record, "selected_step": int(found.group(1)), "selection": args.why}
    error = export_checked(model, env, args.out, metadata)
    print(f"wrote {args.out} (step {metadata['selected_step']}), export error {error:.2g} rad")


if __name__ == "__main__":
    main()
