"""The learning curve of a policy trained in two stages: the first stage's curve up to the point it
exported, then the fine-tune's (``train spine --init``) from there, on one wall-time axis.

Run: ``.venv/bin/python scripts/stage_curve.py FIRST.train.json TUNED.train.json OUT.png [--title T]``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from salamander_rt.train.curve_plot import plot_curve


def joined(first: dict[str, object], tuned: dict[str, object]) -> tuple[list[dict[str, float]], float]:
    """The first stage's rows to its exported step, the fine-tune's after them; and where the second starts (s)."""
    step = int(first["selected_step"])  # type: ignore[call-overload]
    rows = [r for r in first["learning_curve"] if int(r["steps"]) <= step]  # type: ignore[attr-defined]
    start_s = float(rows[-1]["wall_s"])
    later = [
        {**r, "steps": step + r["steps"], "wall_s": start_s + r["wall_s"]}
        for r in tuned["learning_curve"]  # type: ignore[attr-defined]
    ]
    return [*rows, *later], start_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", type=Path)
    parser.add_argument("tuned", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--title", default="spine policy: first stage, then the fine-tune")
    args = parser.parse_args()
    rows, start_s = joined(json.loads(args.first.read_text()), json.loads(args.tuned.read_text()))
    plot_curve(rows, args.out, title=args.title, goal_ratio=1.38, marks=[(start_s, "fine-tune (--init) from here")])
    print(f"wrote {args.out}: {len(rows)} points, the fine-tune from {start_s / 60:.1f} min")


if __name__ == "__main__":
    main()
