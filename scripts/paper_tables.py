"""Regenerate the paper's tables with the evaluation harness and put them into docs/results.md.

Runs ``salamander-rt eval`` for: flat ground (Hildebrand, sine, learned spine: the headline), the
8-joint table (Hildebrand, RL, RL* with the spine locked), the 9-joint table (hybrid, RL, RL*) and
rough terrain (easy, hard). Each run's full output (Markdown, CSV, plots) goes to
``docs/results/<name>/``; the tables are pasted between the ``<!-- paper tables -->`` markers of
``docs/results.md`` with the command that produced each.

Run: ``.venv/bin/python scripts/paper_tables.py [--episodes 20 --seeds 5 --rough-episodes 10 --workers 2]``
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
CLI = str(Path(sys.executable).with_name("salamander-rt"))
BASE = "policies/baselines"
RL8 = ["--policy", f"rl={BASE}/rl8_sac.onnx", "--policy", f"rl-star={BASE}/rlstar8_sac.onnx"]
RL9 = ["--policy", f"rl={BASE}/rl9_sac.onnx", "--policy", f"rl-star={BASE}/rlstar9_sac.onnx"]
MARK = "<!-- paper tables -->"


def runs(episodes: int, seeds: int, rough_episodes: int) -> list[tuple[str, str, list[str]]]:
    full = ["--episodes", str(episodes), "--seeds", str(seeds)]
    rough = ["--episodes", str(rough_episodes), "--seeds", str(seeds)]
    table = [
        (
            "flat",
            "Flat ground: the gait alone, with the sine spine, with the learned spine",
            ["--method", "hildebrand,hybrid-sine,hybrid-policy", *full, "--stamp-policy"],
        ),
        (
            "8-joint",
            "8-joint (spine locked): the paper's first table",
            ["--method", "hildebrand,rl,rl-star", *RL8, *full],
        ),
        (
            "9-joint",
            "9-joint (spine free): the paper's second table",
            ["--method", "hybrid-policy,rl,rl-star", *RL9, *full],
        ),
    ]
    for terrain in ("easy", "hard"):
        table.append(
            (
                f"{terrain}-8",
                f"Rough terrain ({terrain}): 8-joint and the hybrid",
                [
                    "--method",
                    "hildebrand,hybrid-policy,rl,rl-star",
                    *RL8,
                    *rough,
                    "--terrain",
                    terrain,
                    "--stamp-policy",
                ],
            )
        )
        table.append(
            (
                f"{terrain}-9",
                f"Rough terrain ({terrain}): 9-joint RL baselines",
                ["--method", "rl,rl-star", *RL9, *rough, "--terrain", terrain],
            )
        )
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--rough-episodes", type=int, default=10)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--only", default=None, help="comma-separated run names")
    args = parser.parse_args()
    sections = []
    for name, title, options in runs(args.episodes, args.seeds, args.rough_episodes):
        out = f"docs/results/{name}"
        if args.only and name not in args.only.split(","):
            existing = REPO / out / "results.md"
            if existing.exists():
                sections.append((name, title, existing.read_text()))
            continue
        command = ["eval", *options, "--workers", str(args.workers), "--out", out, "--no-progress"]
        start = time.perf_counter()
        print(f"[{name}] salamander-rt {' '.join(command)}", flush=True)
        subprocess.run([CLI, *command], cwd=REPO, check=True)
        print(f"[{name}] {time.perf_counter() - start:.0f} s", flush=True)
        sections.append((name, title, (REPO / out / "results.md").read_text()))
    text = "\n".join(
        f"### {title}\n\n"
        + re.sub(r"^# .*\n\n", "", body)
        + f"\nPlots: [displacement](results/{name}/displacement.png), "
        f"[trajectories](results/{name}/trajectories.png); "
        f"every episode: [episodes.csv](results/{name}/episodes.csv).\n"
        for name, title, body in sections
    )
    results = REPO / "docs" / "results.md"
    doc = results.read_text()
    if MARK in doc:
        head, _, rest = doc.partition(MARK)
        _, _, tail = rest.partition(MARK)
        doc = f"{head}{MARK}\n{text}\n{MARK}{tail}"
    else:
        doc += f"\n{MARK}\n{text}\n{MARK}\n"
    results.write_text(doc)
    print(f"wrote {len(sections)} tables into {results}")


if __name__ == "__main__":
    main()
